"""``make sim``: the closed loop in C (generated plant, C learner) against ``simulate`` in Python,
on every bundled model and a plant written here; the C learner's pieces against Python's."""
from __future__ import annotations

import argparse
import json
import shutil
import subprocess
import textwrap
from concurrent.futures import ThreadPoolExecutor
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from clgp_casadi import bundled_models, load_plant, simulate
from clgp_casadi.actuator import ActuatorSettings
from clgp_casadi.c_compiler import find_compiler
from clgp_casadi.codegen.controller import generate_controller
from clgp_casadi.errors import ClgpError
from clgp_casadi.gp.fit_settings import GPSettings
from clgp_casadi.gp.schedule import GPSchedule
from clgp_casadi.result import LOG_FIELDS, log_terms
from clgp_casadi.sensing import SensorSettings
from clgp_casadi.simulation import SimulationSettings

pytestmark = [
    pytest.mark.skipif(find_compiler("gcc") is None or shutil.which("make") is None, reason="gcc and make needed"),
    # The compressed schedules learn for a few seconds: the predicted-error warning is expected
    # (it is tested in the diagnostics tests); these tests compare C with Python, not learning.
    pytest.mark.filterwarnings("ignore::clgp_casadi.diagnostics.ConvergenceWarning"),
]
USER_PLANT = textwrap.dedent("""\
    import casadi as ca
    from clgp_casadi import Plant

    def make_plant():
        return Plant(name="user_sim3", order=3,
                     regressor=lambda x: [ca.tanh(x[0]), x[1] * x[2], 1.0, ca.cos(x[2])],
                     w_true=[0.5, -0.2, 0.1, 0.3],
                     disturbance=lambda x, t: 0.3 * ca.sin(2 * t) + 0.1 * x[0])
""")
#: Case e on a compressed schedule (all phases; 8 refits of a 20-point window in 8 s), so the
#: comparison covers the stack, the window updates and the refits at a fraction of 30 s.
SHORT = SimulationSettings(T=8.0, learning_end=4.0, disturbance_start=4.0,
                           gp=GPSchedule(data_start=4.0, sample_period=0.05, compensate_start=5.0,
                                         window=20, refit_period=0.4))
PLANTS = bundled_models() + ["user_file"]


@pytest.fixture(scope="module")
def sims(tmp_path_factory):  # type: ignore[no-untyped-def]
    """Generate every plant's C simulation, build them two at a time, run them."""
    root = tmp_path_factory.mktemp("sims")
    plant_file = root / "user_sim3.py"
    plant_file.write_text(USER_PLANT)
    plants = {name: load_plant(plant_file if name == "user_file" else name) for name in PLANTS}
    res = {name: generate_controller(p, root / name, gp_points=SHORT.gp.window, settings=SHORT)
           for name, p in plants.items()}

    def build(name: str) -> dict:
        r = res[name]
        subprocess.run(["make", "-s", "-C", str(r.directory), "sim"], check=True, capture_output=True)
        run = r.directory / "run"
        run.mkdir()
        out = subprocess.run([str(r.sim), "--run", str(run)], check=True, capture_output=True, text=True).stdout
        return {"json": json.loads(out), **{k: np.load(run / f"{k}.npy") for k in ("X", "W", "LOG", "PHI", "XREF")}}

    with ThreadPoolExecutor(2) as pool:
        got = dict(zip(PLANTS, pool.map(build, PLANTS)))
    return {name: (plants[name], res[name], got[name]) for name in PLANTS}


def _metric_tolerance(K: int) -> float:
    """The C sim sums |e_1| sequentially, numpy's mean pairwise: their results may differ by
    the sequential sum's error bound K eps (relative); everything else is the same arithmetic."""
    return K * np.finfo(float).eps


@pytest.mark.parametrize("name", PLANTS)
def test_c_simulation_is_simulate(sims, name: str) -> None:
    plant, _, c = sims[name]
    py = simulate(plant, "e", settings=SHORT)
    # one loop (clgp_sim_run), the same generated functions and runtime files: the recorded
    # runs are bit-identical (gcc -O2 in the Makefile, -O3 in simulate's cache: no fast-math,
    # no contraction, so the same IEEE operations)
    np.testing.assert_array_equal(c["X"], py.x)
    np.testing.assert_array_equal(c["W"], py.w)
    np.testing.assert_array_equal(c["PHI"], py.phi)
    np.testing.assert_array_equal(c["XREF"], py.x_ref)
    c_terms = log_terms(c["LOG"], plant.channels)  # one column per term, or per term and channel
    for key in LOG_FIELDS:
        np.testing.assert_array_equal(c_terms[key], py.terms[key], err_msg=key)
    js, m = c["json"], py.metrics
    tol = _metric_tolerance(len(py.t))
    assert js["avg_tracking_error_pct"] == pytest.approx(m["avg_tracking_error_pct"], rel=tol)
    for k, v in m["phase_tracking_error_pct"].items():
        assert js["phase_tracking_error_pct"][k] == pytest.approx(v, rel=tol), k
    assert js["w_final"] == m["w_final"]
    assert js["stack"]["size"] == m["stack"]["size"]
    assert js["gp"]["fits"] == m["gp"]["fits"] > 0
    assert js["gp"]["window_updates"] == m["gp"]["window_updates"]
    assert js["gp"]["likelihood_evaluations"] == m["gp"]["likelihood_evaluations"]
    assert js["dropped_samples"] == 0 and js["faults"] == 0


def test_paper_case_e_full_length(tmp_path: Path) -> None:
    """The paper's 30 s case e with N = 100, as ``clgp codegen`` writes it by default."""
    res = generate_controller("chowdhary2010", tmp_path)
    subprocess.run(["make", "-s", "-C", str(tmp_path), "sim"], check=True, capture_output=True)
    c = json.loads(subprocess.run([str(res.sim)], check=True, capture_output=True, text=True).stdout)
    py = simulate(load_plant("chowdhary2010"), "e").metrics
    assert c["avg_tracking_error_pct"] == pytest.approx(py["avg_tracking_error_pct"], rel=_metric_tolerance(30001))
    assert c["w_final"] == py["w_final"]
    assert set(c["phase_tracking_error_pct"]) == {"0-10", "10-20", "20-30"}
    # --T shortens the run; a bad value is one error line and exit status 2
    short = json.loads(subprocess.run([str(res.sim), "--T", "12"], check=True, capture_output=True,
                                      text=True).stdout)
    assert short["T"] == 12 and short["phase_tracking_error_pct"]["20-30"] is None
    bad = subprocess.run([str(res.sim), "--T", "x"], capture_output=True, text=True)
    assert bad.returncode == 2 and len(bad.stderr.strip().splitlines()) == 1


@pytest.mark.skipif(shutil.which("valgrind") is None, reason="valgrind not installed")
def test_sim_is_valgrind_clean(sims) -> None:
    _, res, _ = sims["chowdhary2010"]
    proc = subprocess.run(["valgrind", "--error-exitcode=99", "--leak-check=full", "--errors-for-leak-kinds=all",
                           str(res.sim), "--T", "3.5"], capture_output=True, text=True)
    assert proc.returncode == 0, proc.stderr[-2000:]
    assert "ERROR SUMMARY: 0 errors" in proc.stderr


def test_fixed_hyperparameters_match_python(tmp_path: Path) -> None:
    """The budgeted GP, GPSettings(optimize=False): no optimizer in C, each refit only
    refactors the window with the given values, in make sim as in simulate."""
    fit = GPSettings(optimize=False, ell=(1.0, 2.0), sf2=0.5, sn2=1e-4)
    s = replace(SHORT, T=6.0, gp=replace(SHORT.gp, fit=fit))
    res = generate_controller("chowdhary2010", tmp_path, gp_points=20, settings=s)
    subprocess.run(["make", "-s", "-C", str(tmp_path), "sim"], check=True, capture_output=True)
    c = json.loads(subprocess.run([str(res.sim)], check=True, capture_output=True, text=True).stdout)
    py = simulate(load_plant("chowdhary2010"), "e", settings=s).metrics
    assert c["gp"]["fits"] == py["gp"]["fits"] > 0 and c["gp"]["likelihood_evaluations"] == 0
    # no optimizer: each refit is one factorization with the given values; the same loop
    tol = _metric_tolerance(6001)
    assert c["avg_tracking_error_pct"] == pytest.approx(py["avg_tracking_error_pct"], rel=tol)
    for k, v in py["phase_tracking_error_pct"].items():
        assert c["phase_tracking_error_pct"][k] == pytest.approx(v, rel=tol, abs=1e-15), k


def test_runtime_reference_option(tmp_path: Path) -> None:
    """runtime_reference=True: clgp_step takes r_ref = [r, r', r''] (fed by the sim from the
    generated reference) instead of t; the closed loop is the one with r(t) compiled in."""
    s = replace(SHORT, T=6.0)
    res = generate_controller("chowdhary2010", tmp_path, gp_points=20, settings=s, runtime_reference=True)
    assert res.functions["step_record"].name_in()[0] == "r_ref"
    assert res.functions["step_record"].size_in(0) == (3, 1)
    assert "#define CLGP_RUNTIME_REFERENCE 1" in (tmp_path / "clgp_learner_config.h").read_text()
    subprocess.run(["make", "-s", "-C", str(tmp_path), "sim"], check=True, capture_output=True)
    c = json.loads(subprocess.run([str(res.sim)], check=True, capture_output=True, text=True).stdout)
    py = simulate(load_plant("chowdhary2010"), "e", settings=s).metrics
    # r_ref from the generated reference instead of r(t) inside the step: the same values up
    # to round-off of a differently ordered expression graph, which the deterministic loop
    # carries along without amplifying it past 1e-9
    assert c["avg_tracking_error_pct"] == pytest.approx(py["avg_tracking_error_pct"], rel=1e-9)
    np.testing.assert_allclose(c["w_final"], py["w_final"], rtol=1e-9, atol=1e-12)


@pytest.mark.parametrize("name", ["chowdhary2010", "speed_drag"])
def test_estimated_acceleration_path(tmp_path: Path, name: str) -> None:
    """No x_n' sensor (accel="estimated"): the generated observer and integral CL in C
    against simulate with the same sensors; well-conditioned plants, so the targets hold."""
    s = replace(SHORT, T=6.0, sensors=SensorSettings(accel="estimated"))
    res = generate_controller(name, tmp_path, gp_points=20, settings=s)
    assert {"sense", "sense_init"} <= set(res.functions)
    subprocess.run(["make", "-s", "-C", str(tmp_path), "sim"], check=True, capture_output=True)
    c = json.loads(subprocess.run([str(res.sim)], check=True, capture_output=True, text=True).stdout)
    py = simulate(load_plant(name), "e", settings=s).metrics
    assert c["stack"]["size"] == py["stack"]["size"]
    # the same loop and functions: only the metric's summation order differs
    assert c["avg_tracking_error_pct"] == pytest.approx(py["avg_tracking_error_pct"], rel=_metric_tolerance(6001))
    assert c["w_final"] == py["w_final"]


@pytest.mark.parametrize(("delay", "accel"), [(0, "measured"), (2, "measured"), (2, "estimated")])
def test_actuator_limits_match_python(tmp_path: Path, delay: int, accel: str) -> None:
    """--u-max at 0.5x the peak |u| of an unsaturated run and a rate limit (and a plant-side
    delay): clgp_step limits u with the generated actuator, pauses CL on the samples where the
    acting u is limited, and ``make sim`` reproduces simulate with the same actuator. Without
    an x_n' sensor the observer's input u_prev must be the acting (delayed, limited) u."""
    plant = load_plant("chowdhary2010")
    base = replace(SHORT, T=6.0, sensors=SensorSettings(accel=accel))
    u = simulate(plant, "e", settings=base).u
    peak, rate = float(np.max(np.abs(u))), float(np.max(np.abs(np.diff(u)))) / base.dt
    s = replace(base, actuator=ActuatorSettings(u_max=0.5 * peak, rate_max=0.1 * rate, delay=delay))
    res = generate_controller(plant, tmp_path, gp_points=20, settings=s)
    assert {"actuator", "gate"} <= set(res.functions)
    subprocess.run(["make", "-s", "-C", str(tmp_path), "sim"], check=True, capture_output=True)
    c = json.loads(subprocess.run([str(res.sim)], check=True, capture_output=True, text=True).stdout)
    py = simulate(plant, "e", settings=s).metrics
    # the limits bite, on the same samples: the flag is a comparison of the same expression's
    # value, so it matches exactly while the two loops agree to round-off
    assert py["saturated_fraction"] > 0.01
    assert c["saturated_fraction"] == py["saturated_fraction"]
    # the same loop and functions: only the metric's summation order differs
    assert c["avg_tracking_error_pct"] == pytest.approx(py["avg_tracking_error_pct"], rel=_metric_tolerance(6001))
    assert c["w_final"] == py["w_final"]
    assert c["stack"]["size"] == py["stack"]["size"]


def test_measurement_noise_is_refused(tmp_path: Path) -> None:
    """The device's sensors supply the real noise: simulated noise is not generated."""
    s = replace(SHORT, sensors=SensorSettings(meas_noise=1e-3))
    with pytest.raises(ClgpError, match="meas-noise.*sensors supply the real noise"):
        generate_controller("chowdhary2010", tmp_path, gp_points=20, settings=s)


@pytest.mark.parametrize("name", ["chowdhary2010", "user_file"])
def test_report_of_the_c_run_is_the_simulate_json(sims, name: str, capsys) -> None:  # type: ignore[no-untyped-def]
    # clgp report turns the run make sim wrote into the result by the function simulate uses:
    # the same keys and the same values; only the timings are the C run's own
    from clgp_casadi.cli import main
    from clgp_casadi.cli.common import cli_wording

    plant, res, _ = sims[name]
    assert main(["report", str(res.directory)]) == 0
    got = json.loads(capsys.readouterr().out)
    want = simulate(plant, "e", settings=SHORT).to_json()
    want["warnings"] = [cli_wording(w) for w in want["warnings"]]  # the CLI states them in its words
    timings = {"wall_s"}
    assert set(got) == set(want)
    for key in set(want) - timings:
        if key == "gp":
            for k in set(want["gp"]) - {"fit_time_s", "update_time_s"}:
                assert got["gp"][k] == want["gp"][k], k
        else:
            assert got[key] == want[key], key


def test_every_simulate_option_has_its_codegen_twin(tmp_path: Path, capsys) -> None:  # type: ignore[no-untyped-def]
    # the options simulate and codegen share are read by one builder (cli.simulate.settings_from_args):
    # make sim of `clgp codegen OPTS` reports the JSON of `clgp simulate OPTS`
    from clgp_casadi.cli import main

    opts = ["--T", "6", "--dt", "0.002", "--gamma", "2", "--stack-size", "40", "--eps-rec", "1e-3",
            "--gp-target", "paper", "--disturbance-scale", "0.5", "--x0", "0.1,0", "--accel", "estimated",
            "--robust-mode", "boundary_layer", "--delta", "0.01", "--u-max", "20", "--reference", "0.4*sin(1.3*t)"]
    assert main(["codegen", "chowdhary2010", "--out", str(tmp_path), "--gp-points", "20", "--case", "c", *opts]) == 0
    subprocess.run(["make", "-s", "-C", str(tmp_path), "sim"], check=True, capture_output=True)
    (tmp_path / "run").mkdir()
    subprocess.run([str(tmp_path / "chowdhary2010_sim"), "--run", str(tmp_path / "run")], check=True,
                   capture_output=True)
    capsys.readouterr()
    assert main(["report", str(tmp_path)]) == 0
    got = json.loads(capsys.readouterr().out)
    assert main(["simulate", "chowdhary2010", "--case", "c", "--json", str(tmp_path / "sim.json"), *opts]) == 0
    want = json.loads((tmp_path / "sim.json").read_text())
    for key in set(want) - {"wall_s", "settings"}:
        assert got[key] == want[key], key
    # the settings agree but for the GP window the generated project was built with (--gp-points)
    assert got["settings"]["law"] == want["settings"]["law"]
    assert got["settings"]["T"] == want["settings"]["T"] == 6.0


def test_report_refuses_to_overwrite_its_inputs(sims) -> None:  # type: ignore[no-untyped-def]
    from clgp_casadi import ClgpError
    from clgp_casadi.cli.report import cmd_report

    _, res, _ = sims["chowdhary2010"]
    for target in (res.directory / "clgp_run.json", res.directory / "run" / "X.npy"):
        args = argparse.Namespace(directory=str(res.directory), run=None, plant=None, json=str(target))
        with pytest.raises(ClgpError, match="input of this command"):
            cmd_report(args)
