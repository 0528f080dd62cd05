"""The predicted parameter error with measurement noise (docs/theory.md, "Measurement noise"):
the formula against a Monte-Carlo least-squares reference, and the prediction against the
actual end-of-learning error of noisy runs over seeds."""
from __future__ import annotations

import math
import sys
import warnings
from pathlib import Path

import numpy as np
import pytest

from clgp_casadi import Plant, load_plant
from clgp_casadi.diagnostics import (
    PREDICTED_ERROR_LIMIT_PCT,
    convergence_remedy,
    noise_error,
    predicted_error_pct,
)
from clgp_casadi.metrics import noise_error_of_run
from clgp_casadi.result import SimulationResult
from clgp_casadi.runtime.routines import CStack
from clgp_casadi.sensing import SensorSettings
from clgp_casadi.simulation import SimulationSettings, simulate

sys.path.insert(0, str(Path(__file__).parent / "plants"))
import third_order  # noqa: E402

W_STAR = np.array([1.0, -1.0, 0.5])


def _toy_plant() -> Plant:
    """phi = [x1, x2, x1 x2] (noise-free mean: E[(x1 + n1)(x2 + n2)] = x1 x2), g = 1 + 0.5 x1^2."""
    return Plant(name="toy", order=2, regressor=lambda x: [x[0], x[1], x[0] * x[1]], w_true=W_STAR.tolist(),
                 input_gain=lambda x: 1 + 0.5 * x[0] ** 2)


def test_noise_error_matches_monte_carlo_least_squares() -> None:
    """Measured x_n': every sample a stack pair, z = phi(x + n), y = w*^T phi(x) + (g(x) - g(x + n)) u
    + n_a; the least-squares estimate over 4000 noise draws has the predicted mean offset
    (errors-in-variables bias) and spread (variance term)."""
    plant = _toy_plant()
    K = 200
    tk = np.linspace(0, 2 * np.pi, K, endpoint=False)
    x = np.c_[0.8 * np.sin(tk), 0.8 * np.cos(2 * tk)]
    u = 2.0 * np.cos(tk)
    sig = np.array([0.05, 0.05, 0.02])  # x1, x2, x_n'
    sens = SensorSettings(meas_noise=tuple(sig))
    phi = np.c_[x[:, 0], x[:, 1], x[:, 0] * x[:, 1]]
    g = 1 + 0.5 * x[:, 0] ** 2
    rng = np.random.default_rng(1)
    est = []
    for _ in range(4000):
        n = rng.standard_normal((K, 3)) * sig
        xm = x + n[:, :2]
        z = np.c_[xm[:, 0], xm[:, 1], xm[:, 0] * xm[:, 1]]
        y = phi @ W_STAR + (g - (1 + 0.5 * xm[:, 0] ** 2)) * u + n[:, 2]
        est.append(np.linalg.lstsq(z, y, rcond=None)[0])
    est = np.array(est)
    ZtZ = phi.T @ phi
    ne = noise_error(plant, x, u, W_STAR, sensors=sens, dt=1e-3, lambda_min=float(np.linalg.eigvalsh(ZtZ)[0]),
                     size=K, ZtZ=ZtZ)
    scale = 100 / np.linalg.norm(W_STAR)
    bias_mc = scale * np.linalg.norm(est.mean(axis=0) - W_STAR)
    spread_mc = scale * math.sqrt(np.mean(np.sum((est - est.mean(axis=0)) ** 2, axis=1)))
    # first order in sigma: the neglected terms are O(sigma^2) relative (sigma = 0.05 -> ~5 %), and
    # the Monte-Carlo mean of 4000 draws has a standard error of spread / sqrt(4000) = 1.6 % of the spread
    assert bias_mc > 5 * spread_mc / math.sqrt(4000)  # the bias is resolved by the sample
    assert ne.bias_pct == pytest.approx(bias_mc, rel=0.15)
    assert ne.variance_pct == pytest.approx(spread_mc, rel=0.1)
    # without Z^T Z the lambda_min forms: a lower bound of the variance term, an upper bound of the bias
    lam = noise_error(plant, x, u, W_STAR, sensors=sens, dt=1e-3, lambda_min=float(np.linalg.eigvalsh(ZtZ)[0]),
                      size=K)
    assert lam.variance_pct <= ne.variance_pct and lam.bias_pct >= ne.bias_pct


def test_noise_free_prediction_is_unchanged() -> None:
    assert noise_error(_toy_plant(), np.zeros((5, 2)), np.zeros(5), W_STAR, sensors=SensorSettings(), dt=1e-3,
                       lambda_min=1.0, size=5).pct == 0.0
    assert predicted_error_pct(3.0, 1.0) == pytest.approx(100 * math.exp(-3.0))
    assert predicted_error_pct(3.0, 1.0, noise_pct=4.0) == pytest.approx(math.hypot(100 * math.exp(-3.0), 4.0))


def test_integral_cl_target_noise_is_the_difference_of_two_samples() -> None:
    """accel estimated: y = (x_n(t) - x_n(t - Dt) - int g u) / Dt, so its noise is sqrt(2) sigma_n / Dt
    (the regressor and g terms are averaged over N samples: zero here, phi has no x_n dependence
    and g = 1)."""
    plant = Plant(name="lin", order=2, regressor=lambda x: [x[0]], w_true=[1.0])
    sens = SensorSettings(meas_noise=(1e-3,), accel="estimated", icl_window=0.1)
    ne = noise_error(plant, np.ones((10, 2)), np.zeros(10), [2.0], sensors=sens, dt=1e-3, lambda_min=4.0, size=50)
    q = (100 - 0.5) / 100**2  # the trapezoidal average over N = 100 samples
    assert ne.target_sigma == pytest.approx(math.sqrt(2e-6 / 0.01 + q * (2.0 * 1e-3) ** 2))
    assert ne.variance_pct == pytest.approx(100 * ne.target_sigma / math.sqrt(4.0) / 2.0)


def test_the_remedy_names_the_noise_when_it_dominates() -> None:
    msg = convergence_remedy(2.0, 3.0, 0.5, 10.0, None, noise_pct=1.8)
    assert "measurement noise alone leaves 1.8 %" in msg and "lengthen" not in msg
    msg = convergence_remedy(5.0, 3.0, 0.5, 10.0, None, noise_pct=0.6)
    # decay part sqrt(25 - 0.36) = 4.964 must fall to sqrt(1 - 0.36) = 0.8: tau ln(6.2) = 0.667 * 1.825 s
    assert "by about 1.22 s" in msg


def _stack_ZtZ(result: SimulationResult, settings: SimulationSettings) -> np.ndarray:
    """Z^T Z at the end of learning of a measured-x_n' run, rebuilt by the stack rule from the
    logged regressors (at x_meas), targets and novelty (the pairs the run offered its stack).

    The rule is the runtime's C stack (``CStack``; tests/test_runtime.py checks it against the
    numpy oracle decision by decision): the oracle in Python took 85 s for the 10 000 candidates
    of the six noisy 1e-2 runs, the C stack a fraction of a second."""
    stack = CStack(result.plant.m, settings.stack.capacity)
    k_end = int(round(settings.learning_end / settings.dt))
    nov, ys = result.terms["novelty"], result.terms["stack_y"]
    for k in range(k_end):
        if nov[k] >= settings.stack.eps_rec:
            stack.consider(result.phi[k], ys[k], settings.stack.eps_rec)
    Z = stack.Z
    return Z.T @ Z


SEEDS = range(6)
RUNS = [("third_order", "estimated", 1e-3), ("third_order", "measured", 1e-3),
        ("chowdhary2010", "measured", 1e-2), ("chowdhary2010", "estimated", 1e-3)]


@pytest.mark.parametrize(("name", "accel", "sigma"), RUNS)
def test_prediction_within_a_factor_3_of_the_actual_error_over_seeds(name: str, accel: str, sigma: float) -> None:
    """Case b, T = 10 s, six seeds: the RMS over seeds of the actual end-of-learning error and the
    mean prediction agree within a factor 3 (the issue's target). The actual error of one seed is
    the norm of a random vector, so per-seed ratios spread more (measured: 0.24-0.51 % against
    0.18 % predicted on the measured 3rd-order plant); the RMS is what the variance term
    predicts.  Measured RMS actual / predicted: 1.54 / 1.88, 0.39 / 0.18, 1.7 / 1.15, 1.4 / 1.5."""
    plant = third_order.make_plant() if name == "third_order" else load_plant(name)
    actual, predicted = [], []
    for seed in SEEDS:
        sens = SensorSettings(meas_noise=(sigma,), seed=seed, accel=accel)
        settings = SimulationSettings(T=10.0, sensors=sens)
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")  # the ConvergenceWarning is not what is tested here
            res = simulate(plant, "b", settings=settings)
        ZtZ = _stack_ZtZ(res, settings) if accel == "measured" else None
        if ZtZ is not None:  # the rebuilt stack is the run's: same lambda_min
            assert np.linalg.eigvalsh(ZtZ)[0] == pytest.approx(res.metrics["stack"]["lambda_min"], rel=1e-9)
        ne = noise_error_of_run(res, sens, settings.learning_end, ZtZ=ZtZ)
        decay = res.metrics["stack"]["predicted_param_error_pct"]  # today's noise-free prediction
        predicted.append(math.hypot(decay, ne.pct))
        actual.append(res.metrics["param_error_pct_end_of_learning"])
    rms = math.sqrt(np.mean(np.square(actual)))
    assert 1 / 3 <= float(np.mean(predicted)) / rms <= 3, (actual, predicted)
    if name == "third_order" and accel == "estimated":  # the run: above 1 %, so it must warn
        assert min(predicted) > PREDICTED_ERROR_LIMIT_PCT
