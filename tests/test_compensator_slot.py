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


def _oracle(plant: Plant, w: np.ndarray) -> ca.Function:
    """The true residual y = a - w^T phi = d(x) - (w - w*)^T phi(x) for the frozen weights w.

    This is what the GP learns (docs/theory.md, the corrected GP target): with it in the slot
    the residual r = y - u_GP vanishes at every sample (d of this plant has no t).
    """
    assert not ca.depends_on(plant.d, plant.t)
    return ca.Function("oracle", [plant.x], [plant.d - ca.dot(ca.DM(w - plant.w_star), plant.phi)])


def _residual(res, k0: int) -> np.ndarray:  # type: ignore[no-untyped-def]
    """r_k = (a_k - w_k^T phi(x_k)) - u_GP,k from k0 on: what the compensator leaves uncancelled."""
    return res.terms["gp_target"][k0:] - res.terms["u_gp"][k0:]


def _sklearn_regressor(plant: Plant) -> GaussianProcessRegressor:
    """A GP fitted offline on the residual y = a - w*^T phi = d(x) sampled on the reference's range."""
    rng = np.random.default_rng(0)
    X = rng.uniform(-0.7, 0.7, (150, plant.order))
    y = np.asarray(plant.disturbance_function().map(X.shape[0])(X.T, 0.0)).ravel()
    return GaussianProcessRegressor(RBF(1.0), alpha=1e-8, optimizer=None).fit(X, y)


def test_three_compensators_run_case_e(paper_plant: Plant) -> None:
    default = simulate(paper_plant, "e", settings=SETTINGS)
    # w is frozen after learning (10 s) and the three loops are identical before 20 s, so the
    # default run's final weights are the weights every run holds while compensating.
    w = np.asarray(default.metrics["w_final"])
    sk = simulate(paper_plant, "e", settings=SETTINGS,
                  compensator=CallbackCompensator(_sklearn_regressor(paper_plant), paper_plant.order))
    oracle = simulate(paper_plant, "e", settings=SETTINGS, compensator=_oracle(paper_plant, w))
    k20 = int(round(20.0 / SETTINGS.dt))
    for res in (default, sk, oracle):
        assert np.all(np.isfinite(res.x))
        # the slot is off before compensate_start and on after it
        assert np.all(res.terms["u_gp"][:k20] == 0.0) and np.any(res.terms["u_gp"][k20:] != 0.0)
        np.testing.assert_array_equal(res.w[-1], w)
    # Before 20 s the three runs are the same loop (u_GP = 0): identical to the last bit.
    np.testing.assert_array_equal(default.x[:k20], oracle.x[:k20])
    np.testing.assert_array_equal(default.x[:k20], sk.x[:k20])
    # The oracle cancels the residual exactly (to round-off of |a| ~ 1: 1e-12); the online GP
    # leaves its fit error (measured ~1e-5), the offline scikit-learn fit of d alone leaves
    # w~^T phi as well.
    r_oracle, r_gp, r_sk = (np.abs(_residual(r, k20)) for r in (oracle, default, sk))
    assert r_oracle.max() < 1e-12
    assert r_oracle.mean() < r_gp.mean() and r_oracle.mean() < r_sk.mean()
    # So the oracle tracks at least as well as the online GP in the last phase (both sit at the
    # robust term's sampled chattering floor; measured 0.058985 % vs 0.059012 %).
    assert _last(oracle) <= _last(default)
    # The offline-fitted regressor is within a small factor of the oracle, and far below no
    # compensation (case c, ~10 %).
    assert _last(sk) <= 3 * _last(oracle)
    assert _last(sk) < 1.0 and _last(oracle) < 1.0


def test_compensator_input_errors(paper_plant: Plant) -> None:
    x = ca.SX.sym("x", 3)
    with pytest.raises(ClgpError, match="compensator"):
        simulate(paper_plant, "e", settings=SimulationSettings(T=0.01), compensator=ca.Function("f", [x], [x[0]]))
    with pytest.raises(ClgpError, match="compensator"):
        simulate(paper_plant, "e", settings=SimulationSettings(T=0.01), compensator="gp")  # type: ignore[arg-type]
    with pytest.raises(ClgpError, match="no u_GP slot"):
        simulate(paper_plant, "c", settings=SimulationSettings(T=0.01),
                 compensator=_oracle(paper_plant, paper_plant.w_star))
