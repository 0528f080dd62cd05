"""Gains, Hurwitz check and the Lyapunov matrix P against scipy and by residual."""
from __future__ import annotations

import numpy as np
import pytest
import scipy.linalg as sla

from clgp_casadi import ClgpError, design
from clgp_casadi.design import integrator_chain, lyapunov_function_of_gains


@pytest.mark.parametrize("n", [1, 2, 3, 4, 6, 8])
def test_P_residual_and_scipy(n: int) -> None:
    d = design(n)
    assert np.all(d.poles.real < 0)
    scale = np.linalg.norm(d.S) * (1 + np.linalg.norm(d.P))
    # residual relative to the problem scale: a backward-stable solver gives ~1e-13
    assert d.lyapunov_residual() / scale < 1e-10
    P_scipy = sla.solve_continuous_lyapunov(d.A_cl.T, -d.S)
    np.testing.assert_allclose(d.P, P_scipy, rtol=1e-8, atol=1e-10 * np.abs(P_scipy).max())
    assert np.linalg.eigvalsh(d.P).min() > 0
    np.testing.assert_allclose(d.P, d.P.T, rtol=0, atol=0)


def test_paper_design() -> None:
    d = design(2)
    np.testing.assert_array_equal(d.k, [20.0, 20.0])
    np.testing.assert_allclose(np.sort(d.poles.real), np.sort(np.roots([1, 20, 20]).real), rtol=1e-12)


@pytest.mark.parametrize("n", [1, 2, 3, 4, 8])
def test_symbolic_P_matches_numeric(n: int) -> None:
    d = design(n)
    P_sym = np.asarray(lyapunov_function_of_gains(n, d.Q, d.R)(d.k))
    # same linear system, different elimination: agree to rounding amplified by cond(P)
    np.testing.assert_allclose(P_sym, d.P, rtol=1e-7, atol=1e-9 * np.abs(d.P).max())


def test_symbolic_P_derivative_by_finite_differences() -> None:
    import casadi as ca

    f = lyapunov_function_of_gains(3)
    k = ca.MX.sym("k", 3)
    J = ca.Function("J", [k], [ca.jacobian(ca.vec(f(k)), k)])
    k0 = design(3).k
    h = 1e-6
    def vecP(k: np.ndarray) -> np.ndarray:
        return np.asarray(f(k)).ravel(order="F")

    fd = np.column_stack([(vecP(k0 + h * e) - vecP(k0 - h * e)) / (2 * h) for e in np.eye(3)])
    # central differences: O(h^2) truncation + O(eps/h) rounding ~ 1e-8 relative
    np.testing.assert_allclose(np.asarray(J(k0)), fd, rtol=1e-5, atol=1e-7)


def test_pole_placement_and_lqr() -> None:
    d = design(3, poles=[-1, -2, -5])
    np.testing.assert_allclose(np.sort(d.poles.real), [-5, -2, -1], rtol=1e-10)
    import control as ct

    A, b = integrator_chain(3)
    K, _, _ = ct.lqr(A, b, np.eye(3), 1.0)
    np.testing.assert_allclose(design(3, lqr=(None, 1.0)).k, np.ravel(K), rtol=1e-12)


@pytest.mark.parametrize(
    "kwargs, match",
    [
        (dict(gains=[-1.0, 2.0]), "not Hurwitz"),
        (dict(gains=[1.0, 0.0]), "not Hurwitz"),
        (dict(gains=[1.0]), "length 2"),
        (dict(gains=[1.0, 2.0], Q=np.diag([1.0, -1.0])), "Q: must be positive definite"),
        (dict(gains=[1.0, 2.0], Q=np.array([[1.0, 2.0], [0.0, 1.0]])), "Q: must be symmetric"),
        (dict(gains=[1.0, 2.0], R=0.0), "R: must be positive definite"),
        (dict(poles=[1.0, -2.0]), "negative real part"),
        (dict(gains=[1.0, 2.0], poles=[-1, -2]), "only one"),
    ],
)
def test_design_errors(kwargs: dict, match: str) -> None:
    with pytest.raises(ClgpError, match=match):
        design(2, **kwargs)


def test_pole_placement_matches_python_control_acker() -> None:
    """k from the characteristic polynomial equals python-control's Ackermann formula."""
    import control as ct

    from clgp_casadi.design import gains_from_poles, integrator_chain

    rng = np.random.default_rng(11)
    for n in (1, 2, 3, 5):
        re = -rng.uniform(0.5, 5.0, n)
        poles = list(re.astype(complex))
        if n >= 2:  # one conjugate pair
            poles[0], poles[1] = complex(re[0], 1.5), complex(re[0], -1.5)
        A, b = integrator_chain(n)
        want = np.asarray(ct.acker(A, b, poles), dtype=float).ravel()
        # both expand the same polynomial: agreement to rounding of O(10^n) coefficients
        np.testing.assert_allclose(gains_from_poles(n, poles), want, rtol=1e-10)


@pytest.mark.parametrize("n", [1, 3, 4, 5, 6, 7, 8])
def test_default_P_is_normalized_and_well_conditioned(n: int) -> None:
    """The documented rule: Q = I/c, R = 1/c makes ||P||_2 = 1 (the Q = I, R = 1 solution / c)."""
    d = design(n)
    raw = sla.solve_continuous_lyapunov(d.A_cl.T, -(np.eye(n) + np.outer(d.k, d.k)))
    c = np.linalg.eigvalsh(raw)[-1]
    np.testing.assert_allclose(d.P, raw / c, rtol=1e-7, atol=1e-9)  # cond(P) <= 7e7: ~1e-9 relative
    lam = np.linalg.eigvalsh(d.P)
    assert lam[-1] == pytest.approx(1.0, rel=1e-9) and lam[-1] / lam[0] < 1e8
    np.testing.assert_allclose(d.S, d.Q + d.R * np.outer(d.k, d.k), rtol=1e-15)


def test_paper_design_keeps_Q_identity_R_one() -> None:
    d = design(2)
    np.testing.assert_array_equal(d.Q, np.eye(2))
    assert d.R == 1.0


@pytest.mark.parametrize(("n", "match"), [(10, "P: is ill-conditioned"), (16, "P: is not positive definite"),
                                          (50, "P: is not positive definite")])
@pytest.mark.filterwarnings("ignore::RuntimeWarning")  # the solver may warn on the n = 50 equation
def test_unusable_P_is_refused_in_one_line(n: int, match: str) -> None:
    with pytest.raises(ClgpError, match=match) as err:
        design(n)
    assert "\n" not in str(err.value) and len(str(err.value)) < 400
