"""The symbolic law: error dynamics derived numerically, CL update, V."""
from __future__ import annotations

import casadi as ca
import numpy as np

from clgp_casadi import LawSettings, Plant, Reference, design
from clgp_casadi.control_law import ControlLaw, lyapunov_derivative


def _law(plant: Plant) -> ControlLaw:
    return ControlLaw(plant, design(plant), Reference.sinusoid(0.5, 1.0), LawSettings())


def test_error_dynamics_at_random_points(plant: Plant) -> None:
    """e' = (A - b k) e + b (w~^T phi - d + u_GP + u_rob), from the law and the true plant."""
    law = _law(plant)
    n, m = plant.order, plant.m
    f_law = law.control_law_function()
    f_phi = plant.regressor_function()
    f_d = plant.disturbance_function()
    ref = law.reference.function(n + 1)  # x_ref' = [r', ..., r^(n)]
    rng = np.random.default_rng(1)
    for _ in range(50):
        t = rng.uniform(0, 30)
        x = rng.uniform(-1, 1, n)
        w = rng.uniform(-2, 2, m)
        u_gp, m_rob = rng.uniform(-1, 1), rng.uniform(0, 2)
        u, _, _, _, u_rob, e, _ = (np.asarray(v).ravel() for v in f_law(t, x, w, u_gp, m_rob))
        phi = np.asarray(f_phi(x)).ravel()
        d = float(f_d(x, t))
        x_dot = np.append(x[1:], plant.w_star @ phi + u[0] + d)
        xr_dot = np.asarray(ref(t)[0]).ravel()[1:]
        e_dot = xr_dot - x_dot
        w_tilde = w - plant.w_star
        predicted = law.design.A_cl @ e + law.design.b.ravel() * (w_tilde @ phi - d + u_gp + u_rob[0])
        # both sides are sums of O(10) terms of size O(10^2) (gains): rounding ~1e-12
        np.testing.assert_allclose(e_dot, predicted, rtol=1e-10, atol=1e-10)


def test_law_terms_sum_and_signs(paper_plant: Plant) -> None:
    law = _law(paper_plant)
    f = law.control_law_function()
    x, w = np.array([0.1, -0.2]), np.array([0.3, 0.2, -0.1])
    u, u_fbl, u_sfb, u_ref, u_rob, e, s = (float(v) if v.numel() == 1 else np.asarray(v).ravel()
                                           for v in f(0.4, x, w, 0.25, 0.5))
    assert u == u_fbl + u_sfb + u_ref - 0.25 - u_rob
    phi = np.asarray(paper_plant.regressor_function()(x)).ravel()
    assert u_fbl == -w @ phi
    assert u_rob == -0.5 * np.sign(s)
    np.testing.assert_allclose(e, [0.5 * np.sin(0.4) - 0.1, 0.5 * np.cos(0.4) + 0.2], rtol=1e-14)


def test_cl_update_uses_recorded_regressors(paper_plant: Plant) -> None:
    """sum_j phi(x_j) eps_j vanishes at w = w* (recorded phi_j, not phi(x))."""
    law = _law(paper_plant)
    f = law.cl_update_function()
    rng = np.random.default_rng(0)
    Z = rng.normal(size=(7, 3))
    y = Z @ paper_plant.w_star
    t = 0.0
    x = np.array([0.0, 0.5])  # on the reference at t = 0: e = 0, so only the stack term acts
    w_dot = np.asarray(f(t, x, paper_plant.w_star, Z.T @ Z, Z.T @ y)).ravel()
    np.testing.assert_allclose(w_dot, 0.0, atol=1e-12)
    w = np.array([0.2, 0.1, 0.0])
    w_dot = np.asarray(f(t, x, w, Z.T @ Z, Z.T @ y)).ravel()
    expected = -3.0 * sum(Z[j] * (w @ Z[j] - y[j]) for j in range(7))
    np.testing.assert_allclose(w_dot, expected, rtol=1e-12)


def test_lyapunov_derivative_expression(paper_plant: Plant) -> None:
    des = design(paper_plant)
    e, r = ca.SX.sym("e", 2), ca.SX.sym("r")
    f = ca.Function("vdot", [e, r], [lyapunov_derivative(des, e, r)])
    rng = np.random.default_rng(3)
    for _ in range(20):
        ev, rv = rng.normal(size=2), rng.normal()
        s = des.Pb @ ev
        expected = -ev @ des.S @ ev + 2 * s * rv  # V' = -e^T S e + 2 s r, evaluated independently
        # sums of a few O(10) products: agreement to ~1e-13 relative
        assert abs(float(f(ev, rv)) - expected) <= 1e-10 * (1 + abs(expected))
