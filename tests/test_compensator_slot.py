"""The u_GP slot takes any compensator: the online GP (default), a CallbackCompensator
around a scikit-learn regressor, and an oracle ca.Function of the true disturbance."""
from __future__ import annotations

import casadi as ca
import numpy as np
import pytest
from sklearn.gaussian_process import GaussianProcessRegressor
from sklearn.gaussian_process.kernels import RBF

from clgp_casadi import CallbackCompensator, ClgpError, Plant, SimulationSettings, simulate

# The paper's schedule (learning to 10 s, d from 10 s, u_GP from 20 s) cut at 23 s: three
# seconds of compensation are enough to compare the slots and keep the callback's 3000
# scikit-learn predictions (~0.5 ms each) within a test budget.
SETTINGS = SimulationSettings(T=23.0)


def _last(res) -> float:  # type: ignore[no-untyped-def]
    return res.metrics["phase_tracking_error_pct"]["20-30"]


def _oracle(plant: Plant) -> ca.Function:
    """u_GP = d(x): the residual the GP learns once w = w* (d of this plant has no t)."""
    assert not ca.depends_on(plant.d, plant.t)
    return ca.Function("oracle", [plant.x], [plant.d])


def _sklearn_regressor(plant: Plant) -> GaussianProcessRegressor:
    """A GP fitted offline on the residual y = a - w*^T phi = d(x) sampled on the reference's range."""
    rng = np.random.default_rng(0)
    X = rng.uniform(-0.7, 0.7, (150, plant.order))
    y = np.asarray(plant.disturbance_function().map(X.shape[0])(X.T, 0.0)).ravel()
    return GaussianProcessRegressor(RBF(1.0), alpha=1e-8, optimizer=None).fit(X, y)


def test_three_compensators_run_case_e(paper_plant: Plant) -> None:
    default = simulate(paper_plant, "e", settings=SETTINGS)
    sk = simulate(paper_plant, "e", settings=SETTINGS,
                  compensator=CallbackCompensator(_sklearn_regressor(paper_plant), paper_plant.order))
    oracle = simulate(paper_plant, "e", settings=SETTINGS, compensator=_oracle(paper_plant))
    for res in (default, sk, oracle):
        assert np.all(np.isfinite(res.x))
        k20 = int(round(20.0 / SETTINGS.dt))
        # the slot is off before compensate_start and on after it
        assert np.all(res.terms["u_gp"][:k20] == 0.0) and np.any(res.terms["u_gp"][k20:] != 0.0)
    # Before 20 s the three runs are the same loop (u_GP = 0): identical to the last bit.
    np.testing.assert_array_equal(default.x[:k20], oracle.x[:k20])
    np.testing.assert_array_equal(default.x[:k20], sk.x[:k20])
    # The oracle cancels d exactly (residual w~^T phi only); the online GP absorbs w~^T phi too, so
    # a well-fitted GP can beat it slightly (measured: 0.0590 % vs the oracle's 0.0592 %, both at
    # the robust term's chattering floor): the oracle is within 5 % of the online GP or better.
    assert _last(oracle) <= 1.05 * _last(default)
    # The offline-fitted regressor is within a small factor of the oracle (both near the
    # robust term's chattering floor), and far below no compensation (case c, ~10 %).
    assert _last(sk) <= 3 * _last(default)
    assert _last(sk) < 1.0 and _last(oracle) < 1.0


def test_compensator_input_errors(paper_plant: Plant) -> None:
    x = ca.SX.sym("x", 3)
    with pytest.raises(ClgpError, match="compensator"):
        simulate(paper_plant, "e", settings=SimulationSettings(T=0.01), compensator=ca.Function("f", [x], [x[0]]))
    with pytest.raises(ClgpError, match="compensator"):
        simulate(paper_plant, "e", settings=SimulationSettings(T=0.01), compensator="gp")  # type: ignore[arg-type]
    with pytest.raises(ClgpError, match="no u_GP slot"):
        simulate(paper_plant, "c", settings=SimulationSettings(T=0.01), compensator=_oracle(paper_plant))
