"""The refit benchmark's likelihoods: the extended-precision LML against the double one, a
closed form and scikit-learn's, where all are accurate."""
from __future__ import annotations

import math
import sys
from pathlib import Path

import numpy as np
import pytest

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
from benchmarks.refit_bench import lml, lml_extended  # noqa: E402


def _data(n: int, dim: int = 2, seed: int = 3) -> tuple[np.ndarray, np.ndarray]:
    rng = np.random.default_rng(seed)
    X = rng.uniform(-2, 2, (n, dim))
    return X, np.sin(X[:, 0]) + 0.3 * X[:, -1] + 0.05 * rng.standard_normal(n)


def test_one_point_is_the_closed_form() -> None:
    """N = 1: log p(y) = -y^2 / (2 v) - log(v) / 2 - log(2 pi) / 2 with v = sf2 + sn2 + jitter."""
    v = 1.7 + 0.02 + 1e-10
    expected = -0.5 ** 2 / (2 * v) - 0.5 * math.log(v) - 0.5 * math.log(2 * math.pi)
    got = lml_extended(np.array([[0.3, -1.0]]), np.array([0.5]), np.array([0.8, 1.2]), 1.7, 0.02, 1e-10)
    assert got == pytest.approx(expected, rel=1e-15)


@pytest.mark.parametrize("n", [5, 40])
def test_well_conditioned_windows_agree_with_double_and_scikit_learn(n: int) -> None:
    from sklearn.gaussian_process import GaussianProcessRegressor
    from sklearn.gaussian_process.kernels import RBF, ConstantKernel, WhiteKernel

    X, y = _data(n)
    ell, sf2, sn2, jitter = np.array([0.9, 1.4]), 1.3, 0.01, 1e-10
    ext = lml_extended(X, y, ell, sf2, sn2, jitter)
    assert ext == pytest.approx(lml(X, y, ell, sf2, sn2, jitter), rel=1e-12)
    kernel = ConstantKernel(sf2, "fixed") * RBF(ell, "fixed") + WhiteKernel(sn2, "fixed")
    gpr = GaussianProcessRegressor(kernel, alpha=jitter, optimizer=None).fit(X, y)
    assert ext == pytest.approx(gpr.log_marginal_likelihood_value_, rel=1e-12)


def test_a_matrix_singular_at_that_precision_gives_nan() -> None:
    X = np.zeros((3, 1))  # three equal inputs, no noise, no jitter: rank 1
    assert math.isnan(lml_extended(X, np.ones(3), np.ones(1), 1.0, 0.0, 0.0))
