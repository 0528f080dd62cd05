"""Integral concurrent learning and the acceleration observer (no x_n' sensor)."""
from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import scipy.signal as sig

from clgp_casadi import SimulationSettings, load_plant, simulate
from clgp_casadi.integral_cl import IntegralCLState, integral_cl_function
from clgp_casadi.sensing import SensorSettings, observer_function, observer_matrices

THIRD_ORDER = str(Path(__file__).parent / "plants" / "third_order.py")


def test_integral_pairs_satisfy_the_integrated_dynamics() -> None:
    """On an exact trajectory of x2' = w*^T phi(x) + g(x) u: y = w*^T Z up to quadrature error.

    The input u_k = (-sin t_k - w*^T phi(x_k)) / g(x_k) (x near [sin t, cos t]) is held per
    sample (ZOH) and the plant integrated with RK4 on a 10x finer grid (error ~1e-16).
    Trapezoid in phi and g over dt = 1e-3: error ~ dt^2/12 |(g u)''| per unit time, ~1e-7 on
    window averages of size ~1; 1e-5 is far below a wrong g (O(1)) or a one-sample index slip (O(dt) = 1e-3).
    """
    w_star = np.array([1.0, -0.5])
    phi = lambda x: np.array([np.sin(x[0]), x[1] * x[0]])  # noqa: E731
    g = lambda x: 2.0 + np.cos(x[0])  # noqa: E731
    dt, N, K = 1e-3, 100, 300
    m = 2
    f = integral_cl_function(m, N, dt)
    # the held input over [t_k, t_k+1): u_k from the law at t_k; x2 integrated finely with it
    fine = 10
    x = np.array([0.0, 1.0])  # x(0) = [sin 0, cos 0]
    layout = IntegralCLState(m, N)
    state = layout.initial(phi(x), g(x), x[1])
    u_prev = 0.0
    for k in range(K):
        state, Z, y = (np.asarray(v).ravel() for v in f(state, phi(x), g(x), u_prev, x[1]))
        if k >= N:
            assert y[0] == pytest.approx(float(w_star @ Z), abs=1e-5)
        u = float(-np.sin(k * dt) - w_star @ phi(x)) / g(x)  # drives x2' ~ -sin t
        h = dt / fine

        def rhs(z: np.ndarray, u: float = u) -> np.ndarray:
            return np.array([z[1], w_star @ phi(z) + g(z) * u])

        for _ in range(fine):  # RK4 of x' = [x2, w*^T phi + g u] with u held
            k1 = rhs(x)
            k2 = rhs(x + h / 2 * k1)
            k3 = rhs(x + h / 2 * k2)
            k4 = rhs(x + h * k3)
            x = x + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
        u_prev = u


def test_observer_poles_and_noise_gain_match_the_design() -> None:
    """Both discrete poles at exp(-omega dt); the DC gain from x_n,meas slope to r_hat is 1
    (a ramp x_n = c t with known = 0 gives r_hat -> c); the white-noise gain of x_n,meas
    -> r_hat is sqrt(dt omega^3 / 4) (continuous approximation, exact to O(omega dt))."""
    omega, dt = 50.0, 1e-3
    Ad, Bd = observer_matrices(omega, dt)
    np.testing.assert_allclose(np.linalg.eigvals(Ad), [np.exp(-omega * dt)] * 2, rtol=1e-6)
    f = observer_function(omega, dt)
    z = np.zeros(2)
    for k in range(2000):  # 2 s = 100 / omega: transients gone
        z, r = (np.asarray(v).ravel() for v in f(z, 0.7 * (k + 1) * dt, 0.0))
    # at the sample instants the held staircase input leaves a ripple of relative size ~ (omega dt)^2
    # (measured 2e-4); a wrong gain or pole would be O(1)
    assert r[0] == pytest.approx(0.7, rel=1e-3)
    # noise gain from the discrete system's H2 norm
    sysd = sig.StateSpace(Ad, Bd[:, :1], np.array([[0.0, 1.0]]), np.zeros((1, 1)), dt=dt)
    _, h = sig.dimpulse(sysd, n=5000)
    gain = float(np.sqrt(np.sum(np.asarray(h[0]).ravel() ** 2)))
    assert gain == pytest.approx(np.sqrt(dt * omega**3 / 4), rel=0.1)  # O(omega dt) = 5 % discretization


def test_estimated_accel_without_noise_matches_measured_learning() -> None:
    """Without noise, integral CL learns w* as well as CL with a measured x_n' (case b)."""
    p = load_plant("chowdhary2010")
    r = simulate(p, "b", settings=SimulationSettings(T=10.0, sensors=SensorSettings(accel="estimated")))
    assert r.metrics["param_error_pct_end_of_learning"] < 0.2
    assert r.metrics["settings"]["accel"] == "estimated"


@pytest.fixture(scope="module")
def third_order_noisy_estimated():  # type: ignore[no-untyped-def]
    p = load_plant(THIRD_ORDER)
    st = SimulationSettings(sensors=SensorSettings(accel="estimated", meas_noise=(1e-3,)))
    return {c: simulate(p, c, settings=st).metrics for c in "bce"}


def test_third_order_noisy_estimated_learns_and_compensates(third_order_noisy_estimated) -> None:  # type: ignore[no-untyped-def]
    """The real-loop target on phi = [x1 x2, sin x3, x1^2, x2^3]: no x_n' sensor, noise 1e-3."""
    m = third_order_noisy_estimated
    # the parameter error under noise is a random variable of the seed: the target holds for
    # its mean over six seeds (measured 0.83-2.31 %, mean 1.71 %; one seed alone is no test of
    # a noise-driven error -- with the stack rule of the time the same six seeds gave 0.82-1.99 %)
    errs = []
    for seed in range(6):
        st = SimulationSettings(T=10.0, sensors=SensorSettings(accel="estimated", meas_noise=(1e-3,), seed=seed))
        errs.append(simulate(load_plant(THIRD_ORDER), "b", settings=st).metrics["param_error_pct_end_of_learning"])
    assert np.mean(errs) < 2.0 and max(errs) < 3.0
    c_last, e_last = (m[k]["phase_tracking_error_pct"]["20-30"] for k in "ce")
    assert e_last * 5 <= c_last
