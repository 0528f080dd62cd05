"""The symbolic law: its terms and signs, and the CL update (the loop: test_closed_loop.py)."""
from __future__ import annotations

import numpy as np

from clgp_casadi import LawSettings, Plant, Reference, design
from clgp_casadi.control_law import ControlLaw


def _law(plant: Plant) -> ControlLaw:
    return ControlLaw(plant, design(plant), Reference.sinusoid(0.5, 1.0), LawSettings())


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
