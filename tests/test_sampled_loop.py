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
from clgp_casadi.cli import main
from clgp_casadi.verification.sampled_loop import DEFAULT_BOUND_TOLERANCE, sampled_case, sampled_loop_check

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
    # measured: 5.9e-3 against 2.75e-5 (about 200x); "several times" with a wide margin
    assert sl["ultimate_bound_e"] > 5 * paper["ultimate_bound_e"]
    assert "OUTSIDE" in capsys.readouterr().out
