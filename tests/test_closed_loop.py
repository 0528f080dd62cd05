"""The derived closed loop: its error dynamics, residual and V' against independent numbers,
and verification that fails when the law is perturbed."""
from __future__ import annotations

from collections.abc import Callable

import casadi as ca
import numpy as np
import pytest

from clgp_casadi import LawSettings, Plant, Reference, design
from clgp_casadi.closed_loop import ClosedLoop
from clgp_casadi.control_law import ControlLaw
from clgp_casadi.verification.pointwise import pointwise_check, verification_loop

SAMPLES = 5_000


def _loop(plant: Plant) -> ClosedLoop:
    return ClosedLoop(ControlLaw(plant, design(plant), Reference.sinusoid(0.5, 1.0), LawSettings()))


def test_error_dynamics_at_random_points(plant: Plant) -> None:
    """The derived e' and r against numpy: x' of the true plant, e' = x_ref' - x', and the
    paper's e' = (A - b k) e + b (w~^T phi - d + u_GP + u_rob)."""
    loop = _loop(plant)
    law = loop.law
    n, m = plant.order, plant.m
    f_law = law.control_law_function()
    f_loop = loop.function()
    f_phi, f_d = plant.regressor_function(), plant.disturbance_function()
    ref = law.reference.function(n + 1)  # x_ref' = [r', ..., r^(n)]
    rng = np.random.default_rng(1)
    for _ in range(50):
        t, x, w = rng.uniform(0, 30), rng.uniform(-1, 1, n), rng.uniform(-2, 2, m)
        u_gp, m_rob = rng.uniform(-1, 1), rng.uniform(0, 2)
        u, _, _, _, u_rob, e, _ = (np.asarray(v).ravel() for v in f_law(t, x, w, u_gp, m_rob))
        phi = np.asarray(f_phi(x)).ravel()
        d = float(f_d(x, t))
        a = plant.w_star @ phi + d
        x_dot = np.append(x[1:], a + float(plant.gain(x)) * u[0])  # x_n' = a + g(x) u
        e_dot = np.asarray(ref(t)[0]).ravel()[1:] - x_dot
        r_paper = (w - plant.w_star) @ phi - d + u_gp + u_rob[0]
        got_x, got_e, got_r, _, _ = (np.asarray(v).ravel() for v in f_loop(t, x, w, u_gp, m_rob, a))
        # sums of O(10) terms of size O(10^2) (gains): rounding ~1e-12
        np.testing.assert_allclose(got_x, x_dot, rtol=1e-10, atol=1e-10)
        np.testing.assert_allclose(got_e, e_dot, rtol=1e-10, atol=1e-10)
        np.testing.assert_allclose(got_e, law.design.A_cl @ e + law.design.b.ravel() * r_paper,
                                   rtol=1e-10, atol=1e-10)
        assert got_r[0] == pytest.approx(r_paper, rel=1e-10, abs=1e-10)


def test_vdot_is_minus_eSe_plus_2sr(plant: Plant) -> None:
    """V' derived by differentiation equals -e^T S e + 2 (b^T P e) r (numpy, from the design)."""
    loop = _loop(plant)
    f = loop.function()
    des = loop.law.design
    rng = np.random.default_rng(3)
    for _ in range(20):
        t, x, w = rng.uniform(0, 30), rng.uniform(-1, 1, plant.order), rng.uniform(-2, 2, plant.m)
        u_gp, m_rob, a = rng.uniform(-1, 1), rng.uniform(0, 2), rng.uniform(-3, 3)
        _, e_dot, r, V, vdot = (np.asarray(v).ravel() for v in f(t, x, w, u_gp, m_rob, a))
        e = np.asarray(loop.law.control_law_function()(t, x, w, u_gp, m_rob)[5]).ravel()
        expected = -e @ des.S @ e + 2 * (des.Pb @ e) * r[0]
        # sums of a few products of size up to ~1e3 (P, S of high-order designs): ~1e-12 relative
        assert vdot[0] == pytest.approx(expected, rel=1e-9, abs=1e-9)
        assert V[0] == pytest.approx(e @ des.P @ e, rel=1e-12)


def test_off_chain_defect_vanishes(plant: Plant) -> None:
    """(I - b b^T)(e' - A_cl e) = 0: the law only acts on the input channel."""
    loop = _loop(plant)
    law = loop.law
    f = ca.Function("defect", [law.t, law.x, law.w, law.u_gp, law.m_rob, loop.a], [loop.chain_defect])
    rng = np.random.default_rng(7)
    for _ in range(10):
        val = np.asarray(f(rng.uniform(0, 30), rng.uniform(-1, 1, plant.order), rng.uniform(-2, 2, plant.m),
                           rng.uniform(-1, 1), rng.uniform(0, 2), rng.uniform(-3, 3))).ravel()
        assert np.max(np.abs(val), initial=0.0) <= 1e-12  # differences of equal sums: exact or one ulp


Perturbation = Callable[[ControlLaw], object]
PERTURBATIONS: dict[str, Perturbation] = {
    "u_gp sign": lambda law: law.u_fbl + law.u_sfb + law.u_ref + law.u_gp - law.u_rob,
    "u_fbl sign": lambda law: -law.u_fbl + law.u_sfb + law.u_ref - law.u_gp - law.u_rob,
    "no u_ref": lambda law: law.u_fbl + law.u_sfb - law.u_gp - law.u_rob,
    "u_rob sign": lambda law: law.u_fbl + law.u_sfb + law.u_ref - law.u_gp + law.u_rob,
}


@pytest.mark.parametrize("name", list(PERTURBATIONS))
def test_perturbed_law_fails_verification(paper_plant: Plant, name: str) -> None:
    """The pointwise check of the derived V' finds the defect of a perturbed u."""
    loop = verification_loop(paper_plant, design(paper_plant))
    assert pointwise_check(loop, samples=SAMPLES).violations == 0
    law = loop.law
    law.u = PERTURBATIONS[name](law)  # the controller computes a wrong u
    bad = pointwise_check(ClosedLoop(law), samples=SAMPLES)
    # each perturbation leaves an O(1) residual the designed m cannot dominate on a large
    # part of the box (measured: thousands of 5000 samples for the u_GP sign)
    assert bad.violations > SAMPLES // 100, (name, bad.violations)
