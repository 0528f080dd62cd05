"""The default GP fit on the real in-loop data: the 100-point window of the first fit (data every
0.1 s from 10 s to 20 s) of cases d and e of every bundled model reaches a log marginal
likelihood at least scikit-learn's default with restarts (a multi-input model: each channel's
window, its own GP as the runtime fits it)."""
from __future__ import annotations

import math

import numpy as np
import pytest

from clgp_casadi import bundled_models, load_plant, simulate
from clgp_casadi.gp.fit_settings import GPSettings
from clgp_casadi.gp.regression import GaussianProcess
from clgp_casadi.simulation import SimulationSettings

sk_gp = pytest.importorskip("sklearn.gaussian_process")


def first_fit_window(name: str, case: str) -> tuple[np.ndarray, np.ndarray]:
    """(X, y) of the first in-loop fit: samples k = 10000, 10100, ..., 19900 (dt = 1 ms)."""
    res = simulate(load_plant(name), case, settings=SimulationSettings(T=20.0))
    ks = np.arange(10_000, 20_000, 100)
    return res.x[ks], res.terms["gp_target"][ks]


@pytest.mark.parametrize("case", ["d", "e"])
@pytest.mark.parametrize("name", bundled_models())
def test_default_fit_reaches_sklearn_default_with_restarts(name: str, case: str) -> None:
    X, Y = first_fit_window(name, case)
    for y in Y.reshape(len(X), -1).T:  # one window per channel
        ours = GaussianProcess().fit(X, y)
        # scikit-learn's default model: ConstantKernel * RBF, noise fixed at alpha = 1e-10, 5 restarts
        sk = sk_gp.GaussianProcessRegressor(n_restarts_optimizer=5, random_state=0).fit(X, y)
        # Tolerance: our noise is sn2 + jitter >= 1e-14 + 1e-10, sklearn's exactly 1e-10, which can cost
        # at most N/2 log(1 + 1e-4) = 0.005 in LML; plus the optimizers' relative stopping tolerance ~1e-6.
        N = y.size
        tol = 0.5 * N * math.log1p(GPSettings().sn2_bounds[0] / 1e-10) + 1e-6 * abs(sk.log_marginal_likelihood_value_)
        assert ours.log_marginal_likelihood_value_ >= sk.log_marginal_likelihood_value_ - tol
