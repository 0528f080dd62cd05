"""The default GP fit on the real in-loop data: the 100-point window of the first fit (data every
0.1 s from 10 s to 20 s) of cases d and e of every bundled model reaches a log marginal
likelihood at least scikit-learn's default with restarts."""
from __future__ import annotations

import math

import numpy as np
import pytest

from clgp_casadi import bundled_models, load_plant, simulate
from clgp_casadi.gp.fit_settings import GPSettings
from clgp_casadi.gp.regression import GaussianProcess
from clgp_casadi.simulation import SimulationSettings

sk_gp = pytest.importorskip("sklearn.gaussian_process")


def first_fit_window(name: str, case: str, channel: int = 0) -> tuple[np.ndarray, np.ndarray]:
    """(X, y) of the first in-loop fit: samples k = 10000, 10100, ..., 19900 (dt = 1 ms); a
    multi-input plant's window of ``channel`` (one GP per channel, on the same inputs)."""
    res = simulate(load_plant(name), case, settings=SimulationSettings(T=20.0))
    ks = np.arange(10_000, 20_000, 100)
    y = res.terms["gp_target"]
    return res.x[ks], (y[ks] if y.ndim == 1 else y[ks, channel])


#: Every single-input model in cases d and e; each channel of the multi-input ones in case e.
WINDOWS = [(name, case, 0) for name in bundled_models() if load_plant(name).channels == 1 for case in "de"] + [
    (name, "e", ch) for name in bundled_models() for ch in range(load_plant(name).channels)
    if load_plant(name).channels > 1]


@pytest.mark.parametrize(("name", "case", "channel"), WINDOWS)
def test_default_fit_reaches_sklearn_default_with_restarts(name: str, case: str, channel: int) -> None:
    X, y = first_fit_window(name, case, channel)
    ours = GaussianProcess().fit(X, y)
    # scikit-learn's default model: ConstantKernel * RBF, noise fixed at alpha = 1e-10, 5 restarts
    sk = sk_gp.GaussianProcessRegressor(n_restarts_optimizer=5, random_state=0).fit(X, y)
    # Tolerance: our noise is sn2 + jitter >= 1e-14 + 1e-10, sklearn's exactly 1e-10, which can cost
    # at most N/2 log(1 + 1e-4) = 0.005 in LML; plus the optimizers' relative stopping tolerance ~1e-6.
    N = y.size
    tol = 0.5 * N * math.log1p(GPSettings().sn2_bounds[0] / 1e-10) + 1e-6 * abs(sk.log_marginal_likelihood_value_)
    assert ours.log_marginal_likelihood_value_ >= sk.log_marginal_likelihood_value_ - tol
