"""The sampled-loop check (the loop as deployed): its definition against a brute-force
reference, NaN never passing, and the fast-disturbance plant against the paper plant."""
from __future__ import annotations

import json
import math
from pathlib import Path
from types import SimpleNamespace
from typing import Any

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from clgp_casadi import load_plant, verify
from clgp_casadi.cases import get_case
from clgp_casadi.cli import main
from clgp_casadi.design import Design
from clgp_casadi.gp.schedule import GPSchedule
from clgp_casadi.simulation import SimulationSettings
from clgp_casadi.verification.sampled_loop import (
    DEFAULT_BOUND_TOLERANCE,
    REFIT_SAMPLES,
    sampled_case,
    sampled_loop_check,
    settling_windows,
    switching_events,
)

PHASES = ((0.0, 1.0), (1.0, 2.0))


def _fake(V: np.ndarray, e_norm: np.ndarray, robust: bool = True) -> Any:
    """A SimulationResult-shaped run: samples at t = 0.1 k, e along the first axis."""
    K = V.size
    return SimpleNamespace(V=V, e=np.c_[e_norm, np.zeros(K)], t=0.1 * np.arange(K + 1), phases=PHASES,
                           case=SimpleNamespace(name="e" if robust else "b", robust=robust),
                           x_ref=np.c_[np.ones(K + 1), np.zeros(K + 1)])


def _brute_force_bound(V: np.ndarray, e_norm: np.ndarray, sel: np.ndarray) -> float:
    """The definition, literally: the smallest r among 0 and the ||e_k|| such that every
    selected step with ||e_k|| > r has V_(k+1) < V_k."""
    for r in sorted({0.0, *e_norm[:-1][sel].tolist()}):
        if all(V[k + 1] < V[k] for k in np.flatnonzero(sel) if e_norm[k] > r):
            return r
    raise AssertionError("unreachable: r = max ||e_k|| always works")


@settings(max_examples=40, derandomize=True, deadline=None)
@given(st.lists(st.tuples(st.floats(0, 10), st.floats(0, 5)), min_size=21, max_size=21))
def test_bound_is_the_definition(pairs: list[tuple[float, float]]) -> None:
    V = np.array([p[0] for p in pairs])
    en = np.array([p[1] for p in pairs])
    c = sampled_case(_fake(V, en))
    t = 0.1 * np.arange(V.size - 1)
    assert c.run_ultimate_bound_e == _brute_force_bound(V, en, np.ones(V.size - 1, bool))
    assert c.final_phase == "1-2"
    assert c.ultimate_bound_e == _brute_force_bound(V, en, t >= 1.0 - 1e-12)
    assert c.decrease_fraction == np.mean(np.diff(V) < 0)


def test_switching_events_of_the_paper_schedule() -> None:
    """Case e: CL off and disturbance on at 10 s, GP on at 20 s, a refit every 1 s after it
    up to T = 30 s (excluded: the run ends there); case b has only the CL switch-off."""
    ev = switching_events(get_case("e"), SimulationSettings())
    assert ev[:3] == ((10.0, "cl_off"), (10.0, "disturbance_on"), (20.0, "gp_on"))
    assert [t for t, k in ev if k == "refit"] == pytest.approx([21.0 + j for j in range(9)], abs=1e-12)
    assert switching_events(get_case("b"), SimulationSettings()) == ((10.0, "cl_off"),)
    short = SimulationSettings(T=25.0, gp=GPSchedule(refit_period=2.0))
    assert [t for t, k in switching_events(get_case("d"), short) if k == "refit"] == [22.0, 24.0]


def test_settling_windows_from_the_poles() -> None:
    """ln(100) / |Re p_slow| for the mode switches: the paper gains s^2 + 20 s + 20 have the slow
    pole -10 + sqrt(80) = -1.0557 (closed form), so 4.362 s; a refit leaves out REFIT_SAMPLES dt."""
    w = settling_windows(Design.for_plant(2).poles, 1e-3)
    assert w["gp_on"] == w["cl_off"] == w["disturbance_on"] == pytest.approx(math.log(100) / (10 - math.sqrt(80)))
    assert w["refit"] == pytest.approx(REFIT_SAMPLES * 1e-3)


def _fake_scheduled(V: np.ndarray, e_norm: np.ndarray) -> Any:
    """A case-e-shaped run at dt = 0.1 s over 0-3 s (phases 0-1, 1-2, 2-3) with the paper gains."""
    K = V.size
    return SimpleNamespace(V=V, e=np.c_[e_norm, np.zeros(K)], t=0.1 * np.arange(K + 1),
                           phases=((0.0, 1.0), (1.0, 2.0), (2.0, 3.0)), case=get_case("e"),
                           design=Design.for_plant(2), x_ref=np.c_[np.ones(K + 1), np.zeros(K + 1)])


@settings(max_examples=40, derandomize=True, deadline=None)
@given(st.lists(st.tuples(st.floats(0, 10), st.floats(0, 5)), min_size=31, max_size=31),
       st.floats(0.05, 0.6))
def test_settled_bound_is_the_definition_outside_the_windows(pairs: list[tuple[float, float]],
                                                              refit_period: float) -> None:
    """GP on at 2 s, refits every ``refit_period``: the settled bound is the brute-force bound over
    the final phase's samples outside [t_ev, t_ev + window); the whole-phase figure is kept too."""
    V = np.array([p[0] for p in pairs])
    en = np.array([p[1] for p in pairs])
    sim = SimulationSettings(T=3.0, dt=0.1, learning_end=1.0, disturbance_start=1.0,
                             gp=GPSchedule(data_start=1.0, compensate_start=2.0, refit_period=refit_period))
    c = sampled_case(_fake_scheduled(V, en), sim)
    t = 0.1 * np.arange(V.size - 1)
    win = settling_windows(Design.for_plant(2).poles, 0.1)
    final = t >= 2.0 - 1e-12
    settled = final.copy()
    for t_ev, kind in switching_events(get_case("e"), sim):
        settled &= ~((t >= t_ev - 1e-12) & (t < t_ev + win[kind] - 1e-12))
    assert c.settled_samples == int(settled.sum())
    assert c.final_phase_ultimate_bound_e == _brute_force_bound(V, en, final)
    expected = _brute_force_bound(V, en, settled) if settled.any() else c.final_phase_ultimate_bound_e
    assert c.ultimate_bound_e == expected
    assert c.ultimate_bound_e <= c.final_phase_ultimate_bound_e


def test_nan_is_never_a_pass() -> None:
    V = np.linspace(1.0, 0.0, 21)
    V[15] = math.nan
    chk = sampled_loop_check([_fake(V, np.full(21, 1e-6))])
    assert chk.passed is False and math.isnan(chk.ultimate_bound_e)  # type: ignore[arg-type]
    assert "not finite" in (chk.reason() or "")


def test_only_cases_with_the_robust_term_decide() -> None:
    V = np.r_[np.linspace(1.0, 0.5, 10), np.linspace(0.5, 1.0, 11)]  # rises in the final phase
    rising = _fake(V, np.full(21, 0.5), robust=False)
    chk = sampled_loop_check([rising])
    assert chk.passed is None and chk.ultimate_bound_e is None
    falling = _fake(np.linspace(1.0, 0.0, 21), np.full(21, 0.5))
    chk = sampled_loop_check([rising, falling])
    assert chk.passed is True and chk.ultimate_bound_e == 0.0


#: The paper plant with 3 sin(500 t) added to its disturbance.
FAST_PLANT_FILE = '''\
import casadi as ca
from clgp_casadi import Plant

def make_plant():
    return Plant(name="fast_disturbance", order=2,
                 regressor=lambda x: [ca.sin(x[0]), ca.fabs(x[1]) * x[0], ca.exp(x[0] * x[1])],
                 w_true=[1.0, -1.0, 0.5], disturbance=lambda x, t: ca.cos(x[0]) + x[1] + 3 * ca.sin(500 * t))
'''


@pytest.fixture(scope="module")
def paper_case_e() -> dict[str, Any]:
    rep = verify(load_plant("chowdhary2010"), samples=2000, cases=("e",))
    return json.loads(json.dumps(rep.to_json()))


def test_paper_plant_passes_the_sampled_loop(paper_case_e: dict[str, Any]) -> None:
    sl = paper_case_e["sampled_loop"]
    assert sl["passed"] is True and paper_case_e["passed"] is True
    assert 0 < sl["ultimate_bound_e"] <= DEFAULT_BOUND_TOLERANCE * 0.5 * math.hypot(1, 1)
    assert set(sl["cases"]["e"]["phase_decrease_fraction"]) == {"0-10", "10-20", "20-30"}


def test_fast_disturbance_bound_is_several_times_the_paper_plants(
        paper_case_e: dict[str, Any], tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    """The verifier judges the loop as deployed: 3 sin(500 t) changes by up to 1.5 per 1 ms
    sample, the one-sample-old robust gain falls short by that much, and V rises in a band
    the continuous-time checks cannot see (they still pass)."""
    plant_file = tmp_path / "fast.py"
    plant_file.write_text(FAST_PLANT_FILE)
    out = tmp_path / "v.json"
    status = main(["verify", str(plant_file), "--samples", "2000", "--cases", "e", "--json", str(out)])
    j = json.loads(out.read_text())
    assert status == 1 and j["passed"] is False
    assert j["violations"] == 0 and j["static"]["passed"]  # the continuous-time checks pass
    sl, paper = j["sampled_loop"], paper_case_e["sampled_loop"]
    assert sl["passed"] is False and any("sampled loop" in r for r in j["reasons"])
    # measured: 6.9e-3 against 2.7e-5 (about 260x, settled bounds); "several times" with a wide margin
    assert sl["ultimate_bound_e"] > 5 * paper["ultimate_bound_e"]
    assert "OUTSIDE" in capsys.readouterr().out


def test_paper_plant_settled_bound_is_linear_in_dt() -> None:
    """Over settled samples the bound is the sampled-loop band of the module docstring, linear in
    dt: at 0.5 / 1 / 2 ms the verdict's bound divided by dt agrees within +-20 % (measured:
    1.34e-5 / 2.68e-5 / 5.37e-5, i.e. within 0.3 %); before the settling windows it was
    6.06e-4 / 1.50e-4 / 1.50e-4, set by the GP switch-on and a refit."""
    paper = load_plant("chowdhary2010")
    per_dt = {}
    for dt in (5e-4, 1e-3, 2e-3):
        rep = verify(paper, samples=100, cases=("d", "e"), settings=SimulationSettings(dt=dt))
        sl = rep.to_json()["sampled_loop"]
        assert sl["passed"] is True
        assert all(c["settled_samples"] > 0 for c in sl["cases"].values())
        per_dt[dt] = sl["ultimate_bound_e"] / dt
    ref = per_dt[1e-3]
    assert all(0.8 <= v / ref <= 1.2 for v in per_dt.values()), per_dt
