"""Discretization of the CL update: the implicit step solves backward Euler, the explicit one is
the paper's Euler step, the implicit one contracts for any dt Gamma lambda_max, and the user
plants that diverged with the explicit step run."""
from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from clgp_casadi import ClgpError, design, load_plant, simulate
from clgp_casadi.control_law import ControlLaw, LawSettings
from clgp_casadi.controller import ControllerSymbols
from clgp_casadi.errors import SimulationDiverged
from clgp_casadi.reference import Reference
from clgp_casadi.simulation import SimulationSettings

EXAMPLES = Path(__file__).resolve().parent.parent / "examples"
DT = 1e-3


def _parts(plant, method, gamma=3.0):  # type: ignore[no-untyped-def]
    law = ControlLaw(plant, design(plant), Reference.sinusoid(), LawSettings(gamma=gamma, cl_step=method))
    ctrl = ControllerSymbols(law, DT, 1)
    import casadi as ca
    step = ca.Function("w_step", [law.t, law.x, law.w, ctrl.cl_M, law.Zty, ctrl.learn], [ctrl.w_next])
    return law.cl_update_function(), ctrl.cl_matrix_function(), step


def _stack(rng: np.random.Generator, m: int, scale: float) -> tuple[np.ndarray, np.ndarray]:
    Z = rng.normal(size=(20, m)) * scale
    return Z.T @ Z, Z.T @ rng.normal(size=20)


def test_explicit_step_is_the_papers_euler_step(paper_plant) -> None:  # type: ignore[no-untyped-def]
    cl_update, cl_matrix, step = _parts(paper_plant, "explicit")
    rng = np.random.default_rng(0)
    ZtZ, Zty = _stack(rng, 3, 1.0)
    t, x, w = 0.3, rng.normal(size=2), rng.normal(size=3)
    np.testing.assert_allclose(np.asarray(cl_matrix(ZtZ)), -3.0 * ZtZ, rtol=1e-15)  # -Gamma Z^T Z exactly
    got = np.asarray(step(t, x, w, cl_matrix(ZtZ), Zty, 1.0)).ravel()
    want = w + DT * np.asarray(cl_update(t, x, w, ZtZ, Zty)).ravel()
    np.testing.assert_allclose(got, want, rtol=1e-13, atol=1e-15)  # same sums regrouped: round-off


def test_implicit_step_solves_backward_euler(paper_plant) -> None:  # type: ignore[no-untyped-def]
    """(w+ - w)/dt = w'(w+): the law evaluated at the new weights (phi s does not depend on w)."""
    cl_update, cl_matrix, step = _parts(paper_plant, "implicit")
    rng = np.random.default_rng(1)
    for scale in (0.1, 10.0, 1e3):  # dt Gamma lambda_max from ~1e-3 to ~1e5
        ZtZ, Zty = _stack(rng, 3, scale)
        M = np.asarray(cl_matrix(ZtZ))
        # inverse of an SPD matrix with condition number 1 + dt Gamma lambda_max <= 1e5: ~1e-11 relative
        np.testing.assert_allclose(M, np.linalg.inv(np.eye(3) + DT * 3.0 * ZtZ), rtol=1e-9, atol=1e-12)
        t, x, w = 0.7, rng.normal(size=2), rng.normal(size=3)
        w_next = np.asarray(step(t, x, w, M, Zty, 1.0)).ravel()
        resid = (w_next - w) / DT - np.asarray(cl_update(t, x, w_next, ZtZ, Zty)).ravel()
        rate = np.abs(np.asarray(cl_update(t, x, w, ZtZ, Zty))).max()
        assert np.abs(resid).max() <= 1e-8 * max(rate, 1.0)
        np.testing.assert_allclose(np.asarray(step(t, x, w, M, Zty, 0.0)).ravel(), w, rtol=0, atol=0)


@settings(max_examples=30, deadline=None)
@given(log_scale=st.floats(-2, 4), seed=st.integers(0, 10_000))
def test_implicit_step_contracts_for_any_step_number(paper_plant, log_scale: float, seed: int) -> None:  # type: ignore[no-untyped-def]
    """With e = 0 and y = Z w*, ||w+ - w*|| <= ||w - w*|| whatever dt Gamma lambda_max (up to ~1e8)."""
    _, cl_matrix, step = _parts(paper_plant, "implicit")
    rng = np.random.default_rng(seed)
    Z = rng.normal(size=(15, 3)) * 10.0**log_scale
    w_star = np.array([1.0, -1.0, 0.5])
    x = np.array([0.0, 0.5])  # on the reference at t = 0: s = 0
    w = rng.normal(size=3) * 5
    w_next = np.asarray(step(0.0, x, w, cl_matrix(Z.T @ Z), Z.T @ (Z @ w_star), 1.0)).ravel()
    # eigenvalues of (I + dt Gamma Z^T Z)^-1 lie in (0, 1]; slack for the rounded inverse
    assert np.linalg.norm(w_next - w_star) <= np.linalg.norm(w - w_star) * (1 + 1e-9)


def test_cl_step_setting_is_validated() -> None:
    with pytest.raises(ClgpError, match="cl_step"):
        LawSettings(cl_step="trapezoid")  # type: ignore[arg-type]


@pytest.mark.parametrize(("plant_file", "amplitude", "omega"), [("pendulum.py", 1.0, 2.0), ("duffing.py", 2.0, 1.0)])
def test_diverging_user_plants_run_case_e_with_the_implicit_step(plant_file: str, amplitude: float,
                                                                 omega: float) -> None:
    """The issue's examples: explicit diverges (with the cause named), implicit runs and learns."""
    plant = load_plant(str(EXAMPLES / plant_file))
    ref = Reference.sinusoid(amplitude, omega)
    with pytest.raises(SimulationDiverged, match="explicit CL step outside its stability bound"):
        simulate(plant, "b", reference=ref, law=LawSettings(cl_step="explicit"), settings=SimulationSettings(T=3.0))
    m = simulate(plant, "e", reference=ref).metrics
    assert np.isfinite(m["avg_tracking_error_pct"]) and m["avg_tracking_error_pct"] < 2.0
    assert max(m["param_error_per_weight_pct"]) < 1.0  # the large signal excites well: w -> w*


def test_per_weight_error_definition() -> None:
    from clgp_casadi.diagnostics import per_weight_error_pct
    got = per_weight_error_pct(np.array([1.1, -0.5, 0.02]), np.array([1.0, -1.0, 0.0]))
    np.testing.assert_allclose(got, [10.0, 50.0, 2.0], rtol=1e-12)  # relative, relative, absolute at w* = 0


def test_slow_learning_warns_with_remedy_and_reports_it() -> None:
    """wing_rock at the default reference: predicted error > 1 % -> a warning in the JSON, and the
    prediction (an upper bound from int lambda_min dt) is not below the measured error."""
    with pytest.warns(UserWarning, match="predicted parameter error") as rec:
        m = simulate(load_plant("wing_rock"), "b", settings=SimulationSettings(T=10.0)).metrics
    # worded for the API (no CLI flag), attributed to this call (not to a package frame or sys:1)
    assert any("`design_reference`" in str(w.message) and "learning window" in str(w.message)
               and "--" not in str(w.message) and w.filename == __file__ for w in rec)
    assert m["warnings"] and m["warnings"][0].startswith("predicted parameter error")
    assert m["stack"]["predicted_param_error_pct"] >= m["param_error_pct_end_of_learning"]
    assert max(m["param_error_per_weight_pct"]) > 100.0  # the small weight 0.0095 is far off: the norm hides it
    assert m["param_error_pct_end_of_learning"] < 20.0
