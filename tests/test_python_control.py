"""python-control round trips: ct.place / ct.lqr gains into design, the error dynamics as a
StateSpace (against the derived closed loop, feedback of the chain and analytic margins),
and the plant as a NonlinearIOSystem closed with the case-a law (against simulate)."""
from __future__ import annotations

import casadi as ca
import control as ct
import numpy as np
import pytest
import scipy.linalg as sla

from clgp_casadi import ClgpError, Reference, SimulationSettings, design, load_plant, simulate
from clgp_casadi.cases import CASES, Case
from clgp_casadi.closed_loop import ClosedLoop
from clgp_casadi.control_law import ControlLaw
from clgp_casadi.design import gains_from_poles, integrator_chain
from clgp_casadi.law_system import law_nlsys


@pytest.mark.parametrize("n", [1, 2, 3, 5])
def test_place_gains_are_accepted_and_place_the_poles(n: int) -> None:
    A, b = integrator_chain(n)
    poles = -np.linspace(1.0, 4.0, n)  # distinct: ct.place (scipy's place_poles, single input) needs them
    K = ct.place(A, b, poles)
    assert K.shape == (1, n)
    d = design(n, gains=K)
    # two algorithms (place_poles vs the characteristic polynomial) for a polynomial with
    # coefficients up to 4^n / 1: they agree to ~1e-12 relative, eigenvalues to ~1e-9
    np.testing.assert_allclose(d.k, gains_from_poles(n, poles), rtol=1e-9)
    np.testing.assert_allclose(np.sort(d.poles.real), np.sort(poles), rtol=1e-7)
    np.testing.assert_allclose(design(n, gains=K.ravel()).k, d.k, rtol=0)  # (n,) and (1, n) alike


@pytest.mark.parametrize("n", [1, 2, 4])
def test_lqr_gains_match_the_riccati_solution(n: int) -> None:
    A, b = integrator_chain(n)
    Q, R = np.diag(np.arange(1.0, n + 1)), 0.5
    K, _, _ = ct.lqr(A, b, Q, R)
    d = design(n, gains=K)
    # the lqr= path runs the same ct.lqr: identical numbers
    np.testing.assert_array_equal(d.k, design(n, lqr=(Q, R)).k)
    X = sla.solve_continuous_are(A, b, Q, R)  # an independent Riccati solve: k = R^-1 b^T X
    np.testing.assert_allclose(d.k, (b.T @ X / R).ravel(), rtol=1e-9)


@pytest.mark.parametrize("gains", [np.ones((2, 1)), np.ones((2, 2)), np.ones((1, 2, 1)), [[1.0, 2.0], [3.0, 4.0]]])
def test_other_gain_shapes_are_refused_in_one_line(gains: object) -> None:
    with pytest.raises(ClgpError, match=r"^gains: must be k = \[k_1\.\.k_n\] of shape \(2,\) or \(1, 2\)") as err:
        design(2, gains=gains)
    assert "\n" not in str(err.value)


def test_statespace_is_the_derived_error_dynamics(plant) -> None:  # type: ignore[no-untyped-def]
    """e' of the closed loop derived from plant and law equals A e + B v with v = its residual."""
    des = design(plant)
    sys = des.to_statespace()
    assert sys.input_labels == ["v"] and sys.output_labels == [f"e[{i}]" for i in range(plant.order)]
    np.testing.assert_array_equal(sys.C, np.eye(plant.order))
    loop = ClosedLoop(ControlLaw(plant, des, Reference.sinusoid(0.5, 1.0)))
    law = loop.law
    f = ca.Function("f", [law.t, law.x, law.w, law.u_gp, law.m_rob, loop.d],
                    [loop.truth(law.e), loop.truth(loop.e_dot), loop.truth(loop.residual)])
    rng = np.random.default_rng(3)
    for _ in range(20):
        e, e_dot, v = (np.asarray(a, dtype=float).ravel() for a in f(
            rng.uniform(0, 10), rng.uniform(-1, 1, plant.order), rng.uniform(-2, 2, plant.m),
            rng.uniform(-1, 1), rng.uniform(0, 2), rng.uniform(-1, 1)))
        # one matrix-vector product of O(max |k|) entries: rounding ~1e-13 of the terms
        np.testing.assert_allclose(sys.A @ e + sys.B.ravel() * v[0], e_dot, rtol=1e-10,
                                   atol=1e-11 * (1 + np.abs(des.k).max()))


@pytest.mark.parametrize("n", [1, 2, 3, 4])
def test_loop_transfer_closes_into_the_error_dynamics(n: int) -> None:
    des = design(n)
    A, b = integrator_chain(n)
    closed = ct.feedback(ct.ss(A, b, np.eye(n), 0), ct.ss([], [], [], des.k.reshape(1, n)))
    sys = des.to_statespace()
    for M in ("A", "B", "C", "D"):  # the same realization: exact up to one rounding of k
        np.testing.assert_allclose(getattr(closed, M), getattr(sys, M), rtol=1e-15, atol=0)
    # e[0] / v = 1 / (s^n + k_n s^(n-1) + ... + k_1); the step settles at 1 / k_1
    tf = ct.ss2tf(sys[0, 0])
    num, den = np.ravel(tf.num[0][0]), np.ravel(tf.den[0][0])
    np.testing.assert_allclose(den / num[-1], np.r_[1.0, des.k[::-1]], rtol=1e-9)
    assert ct.dcgain(sys[0, 0]) == pytest.approx(1.0 / des.k[0], rel=1e-12)


@pytest.mark.parametrize("k", [(20.0, 20.0), (6.0, 5.0), (1.0, 0.3)])
def test_margins_of_the_loop_match_the_analytic_crossover(k: tuple[float, float]) -> None:
    """L(jw) = -(k_1 + j k_2 w) / w^2: |L| = 1 at w_c^2 = (k_2^2 + sqrt(k_2^4 + 4 k_1^2)) / 2,
    phase margin atan(k_2 w_c / k_1); the phase never crosses -180 deg, so no gain margin."""
    gm, pm, _, wcp = ct.margin(design(2, gains=k).loop_transfer())
    k1, k2 = k
    wc = np.sqrt((k2**2 + np.sqrt(k2**4 + 4 * k1**2)) / 2)
    # python-control solves |L(jw)| = 1 as a polynomial root: measured ~1e-16 relative; 1e-9
    # allows a root refinement in another version without accepting a wrong crossover
    assert wcp == pytest.approx(wc, rel=1e-9)
    assert pm == pytest.approx(np.degrees(np.arctan(k2 * wc / k1)), rel=1e-9)
    assert gm == np.inf


def _sampled_loop(plant, dt: float, T: float, params: dict[str, float]) -> np.ndarray:  # type: ignore[no-untyped-def]
    plant_sys = plant.to_nlsys(dt)
    closed = ct.interconnect([plant_sys, law_nlsys(plant, dt=dt)], inplist=[], outlist=plant_sys.output_labels)
    t = np.arange(int(round(T / dt)) + 1) * dt
    return np.atleast_2d(ct.input_output_response(closed, t, 0, np.zeros(plant.order), params=params).states).T


@pytest.mark.parametrize("name", ["chowdhary2010", "dc_motor_pendulum"])
def test_nlsys_loop_matches_simulate_case_a(name: str) -> None:
    """The sampled plant (the ZOH flow, integrated by CVODES) closed with the case-a law
    reproduces simulate(case="a"), whose plant step is one RK4 step per sample.

    Both hold u_k over [t_k, t_k + dt] and evaluate the law at t_k; the only difference is
    the integrator: RK4's global error (O(dt^4); the regressors' |x| terms are not smooth)
    plus CVODES' (1e-12 per sample).  Measured gap 1.2e-8 (chowdhary2010), 5.8e-9
    (dc_motor_pendulum) at dt = 2e-3 over 2 s; 1e-6, the issue's bound, is two orders above
    it and three below the state's scale."""
    plant = load_plant(name)
    dt, T = 2e-3, 2.0
    X = _sampled_loop(plant, dt, T, {"disturbance_scale": 0.0})
    res = simulate(plant, "a", settings=SimulationSettings(T=T, dt=dt))
    assert np.abs(res.x).max() > 0.1  # the loop moved: the comparison is not of zeros
    np.testing.assert_allclose(X, res.x, rtol=0, atol=1e-6)


def test_nlsys_disturbance_switch_matches_simulate() -> None:
    """The disturbance parameters reproduce simulate's disturbance phase (from t = 1 s, scale 0.7)."""
    plant = load_plant("chowdhary2010")
    dt, T = 2e-3, 2.0
    X = _sampled_loop(plant, dt, T, {"disturbance_scale": 0.7, "disturbance_start": 1.0})
    fixed_with_d = Case("a+d", learning=False, disturbance=True, gp=False, robust=False)
    res = simulate(plant, fixed_with_d, settings=SimulationSettings(T=T, dt=dt, disturbance_start=1.0,
                                                                    disturbance_scale=0.7))
    undisturbed = simulate(plant, "a", settings=SimulationSettings(T=T, dt=dt))
    assert np.abs(res.x - undisturbed.x).max() > 1e-2  # the disturbance changed the run
    np.testing.assert_allclose(X, res.x, rtol=0, atol=1e-6)  # as in the case-a test above


def test_continuous_nlsys_loop_matches_an_independent_rhs() -> None:
    """Continuous time: to_nlsys + law_nlsys interconnected equals the loop written by hand
    (numpy regressor and law), both integrated by solve_ivp at rtol 1e-10."""
    plant = load_plant("chowdhary2010")
    des = design(plant)
    w = CASES["a"].initial_weights(plant.w_star)

    def rhs(t, x, u, params):  # type: ignore[no-untyped-def]
        phi = np.array([np.sin(x[0]), abs(x[1]) * x[0], np.exp(x[0] * x[1])])  # models/chowdhary2010.py
        r = 0.5 * np.sin(t + np.arange(3) * np.pi / 2)  # r, r', r''
        u_law = -w @ phi + des.k @ (r[:2] - x) + r[2]
        return np.array([x[1], plant.w_star @ phi + u_law + np.cos(x[0]) + x[1]])

    t = np.linspace(0.0, 3.0, 301)
    kw = {"solve_ivp_kwargs": {"rtol": 1e-10, "atol": 1e-12}}
    want = ct.input_output_response(ct.nlsys(rhs, None, inputs=0, states=2, outputs=2), t, 0, [0.0, 0.0], **kw)
    plant_sys = plant.to_nlsys()
    closed = ct.interconnect([plant_sys, law_nlsys(plant)], inplist=[], outlist=plant_sys.output_labels)
    got = ct.input_output_response(closed, t, 0, [0.0, 0.0], **kw)  # disturbance on from t = 0 (the default)
    assert np.abs(want.states).max() > 0.1
    # two adaptive runs at rtol 1e-10 on the same ODE: agreement ~1e-9 of the state's scale
    np.testing.assert_allclose(got.states, want.states, rtol=0, atol=1e-7)


def test_nlsys_bad_arguments() -> None:
    plant = load_plant("chowdhary2010")
    with pytest.raises(ClgpError, match="^dt: "):
        plant.to_nlsys(dt=0.0)
    with pytest.raises(ClgpError, match="^w: must have length 3"):
        law_nlsys(plant, w=[1.0, 2.0])
    with pytest.raises(ClgpError, match="^design: is for order 3"):
        law_nlsys(plant, design=design(3))


def _lqr_k(n: int, Q_diag: list[float], R: float) -> np.ndarray:
    A, b = integrator_chain(n)
    return np.ravel(ct.lqr(A, b, np.diag(Q_diag), R)[0])


def test_cli_lqr_gives_the_python_control_gains(tmp_path, capsys) -> None:  # type: ignore[no-untyped-def]
    from clgp_casadi.cli import build_parser, main
    from clgp_casadi.cli.simulate import settings_from_args

    want = _lqr_k(2, [1.0, 2.0], 0.5)
    args = build_parser().parse_args(["simulate", "chowdhary2010", "--case", "a", "--lqr", "1,2,0.5"])
    np.testing.assert_array_equal(settings_from_args(args)["design"].k, want)  # the same ct.lqr call
    out = tmp_path / "v.json"
    assert main(["verify", "chowdhary2010", "--samples", "50", "--no-trajectories", "--lqr", "1,2,0.5",
                 "--json", str(out)]) == 0
    import json
    np.testing.assert_array_equal(json.loads(out.read_text())["gains"], want)
    assert main(["codegen", "chowdhary2010", "--out", str(tmp_path / "c"), "--lqr", "1,2,0.5"]) == 0
    assert f"gains {want.tolist()}" in capsys.readouterr().out


@pytest.mark.parametrize("command", [["simulate", "chowdhary2010", "--case", "a"], ["verify", "chowdhary2010"],
                                     ["codegen", "chowdhary2010", "--out", "OUT"]])
@pytest.mark.parametrize(("extra", "needle"), [
    (["--gains", "20,20", "--lqr", "1,1,1"], "argument --lqr: not allowed with argument --gains"),
    (["--lqr", "1,1,1", "--poles", "-1,-2"], "argument --poles: not allowed with argument --lqr"),
    (["--lqr", "1,1"], "lqr: needs n + 1 = 3 numbers Q1,..,Q2,R for order 2, got 2"),
    (["--lqr", "1,0,1"], "lqr: Q1..Qn and R must be positive and finite"),
])
def test_cli_lqr_errors_are_one_line(command: list[str], extra: list[str], needle: str, tmp_path,  # type: ignore[no-untyped-def]
                                     capsys: pytest.CaptureFixture[str]) -> None:
    from clgp_casadi.cli import main

    try:
        status = main([str(tmp_path / "c") if a == "OUT" else a for a in [*command, *extra]])
    except SystemExit as exc:  # argparse's own usage error
        status = int(exc.code)  # type: ignore[arg-type]
    err = capsys.readouterr().err.strip().splitlines()
    assert status == 2 and len(err) == 1 and needle in err[0], err


@pytest.mark.parametrize("argv", [["--help"], ["models"]])
def test_cli_paths_without_design_do_not_import_python_control(argv: list[str]) -> None:
    """``-X importtime`` lists every module imported: python-control (``control``) is not among them."""
    import subprocess
    import sys

    proc = subprocess.run([sys.executable, "-X", "importtime", "-m", "clgp_casadi.cli", *argv],
                          capture_output=True, text=True, timeout=120)
    assert proc.returncode == 0, proc.stderr[-2000:]
    modules = {line.rsplit("|", 1)[-1].strip() for line in proc.stderr.splitlines() if line.startswith("import time:")}
    assert "clgp_casadi.cli" in modules  # the listing was read (the check below can fail)
    assert not {m for m in modules if m == "control" or m.startswith("control.")}, "python-control was imported"


def test_tutorial_code_runs_and_prints_what_it_shows(capsys: pytest.CaptureFixture[str]) -> None:
    """docs/tutorials/python-control.md: each python block, run in order in one namespace, prints
    exactly the text block that follows it (rounded numbers: no tolerance is needed)."""
    import re
    from pathlib import Path

    text = (Path(__file__).resolve().parent.parent / "docs" / "tutorials" / "python-control.md").read_text()
    blocks = re.findall(r"```(python|text)\n(.*?)```", text, flags=re.S)
    assert [kind for kind, _ in blocks] == ["python", "text"] * 3
    namespace: dict[str, object] = {}
    for (_, code), (_, shown) in zip(blocks[::2], blocks[1::2]):
        exec(compile(code, "python-control.md", "exec"), namespace)
        assert capsys.readouterr().out == shown
