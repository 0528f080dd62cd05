"""GPWindow: O(N^2) updates against from-scratch factorizations and scikit-learn."""
from __future__ import annotations

import numpy as np
import pytest
from oracles.window import GPWindow, cholesky_update

from clgp_casadi.errors import ClgpError
from clgp_casadi.gp.kernel import gp_mean_function
from clgp_casadi.gp.kernel_matrix import se_kernel_matrix
from clgp_casadi.gp.regression import GaussianProcess


def target(x: np.ndarray) -> float:
    return float(np.sin(x[0]) + 0.5 * x[1] ** 2)


def from_scratch(w: GPWindow) -> tuple[np.ndarray, np.ndarray]:
    ell, sf2, sn2 = w.hyperparameters
    Ky = se_kernel_matrix(w.X, w.X, ell, sf2) + (sn2 + w.jitter) * np.eye(w.size)
    return np.linalg.cholesky(Ky), np.linalg.solve(Ky, w.y)


def test_cholesky_update_matches_refactorization():
    rng = np.random.default_rng(0)
    A = rng.standard_normal((12, 12))
    K = A @ A.T + np.eye(12)
    v = rng.standard_normal(12)
    # well-conditioned 12 x 12: the stable update is accurate to a few ulp of |L|
    np.testing.assert_allclose(cholesky_update(np.linalg.cholesky(K), v),
                               np.linalg.cholesky(K + np.outer(v, v)), atol=1e-12)


def test_window_updates_match_from_scratch_over_many_steps():
    rng = np.random.default_rng(1)
    w = GPWindow(capacity=40)
    for _ in range(5):
        x = rng.uniform(-2, 2, 2)
        w.add(x, target(x))
    w.set_hyperparameters([0.8, 1.2], sf2=1.0, sn2=1e-2)
    worst_L = worst_alpha = 0.0
    for step in range(200):  # grows to 40, then 160 add/drop steps
        x = rng.uniform(-2, 2, 2)
        w.add(x, target(x) + 0.01 * rng.standard_normal())
        if step % 20 == 19:
            L, alpha = from_scratch(w)
            worst_L = max(worst_L, np.max(np.abs(w.L - L)))
            worst_alpha = max(worst_alpha, np.max(np.abs(w.alpha - alpha)) / np.max(np.abs(alpha)))
    assert w.size == 40
    # cond(Ky) <= 1 + N sf2 / sn2 = 4e3: eps * cond ~ 1e-12, so 1e-10 leaves 100x margin
    # for error accumulated over 160 updates (an unstable downdate would exceed it).
    assert worst_L < 1e-10 and worst_alpha < 1e-10
    np.testing.assert_array_equal(w.X[-1], x)  # newest last, oldest dropped


def test_refit_predict_matches_gaussian_process_and_sklearn():
    sk_gp = pytest.importorskip("sklearn.gaussian_process")
    sk_k = pytest.importorskip("sklearn.gaussian_process.kernels")
    rng = np.random.default_rng(2)
    w = GPWindow(capacity=30, n_restarts=1)
    for _ in range(45):
        x = rng.uniform(-2, 2, 2)
        w.add(x, target(x) + 0.05 * rng.standard_normal())
    gp = w.refit()
    ell, sf2, sn2 = w.hyperparameters
    kernel = sk_k.ConstantKernel(sf2) * sk_k.RBF(ell) + sk_k.WhiteKernel(sn2)
    reg = sk_gp.GaussianProcessRegressor(kernel, optimizer=None).fit(w.X, w.y)
    Xs = rng.uniform(-2, 2, (10, 2))
    m, s = w.predict(Xs, return_std=True)
    m_sk, s_sk = reg.predict(Xs, return_std=True)
    # same matrices (jitter 1e-10 = sklearn's alpha): round-off only
    np.testing.assert_allclose(m, m_sk, atol=1e-8)
    np.testing.assert_allclose(s ** 2 + sn2, s_sk ** 2, atol=1e-8)  # ours: latent std
    np.testing.assert_allclose(m, gp.predict(Xs), atol=1e-12)  # same factor, same code


def test_mean_parameters_are_padded_for_fixed_size_function():
    rng = np.random.default_rng(3)
    w = GPWindow(capacity=20)
    for _ in range(12):
        x = rng.uniform(-2, 2, 2)
        w.add(x, target(x))
    w.set_hyperparameters(1.0, sf2=1.0, sn2=1e-2)
    params = w.mean_parameters()
    assert params.X.shape == (20, 2) and np.all(params.alpha[12:] == 0.0)
    f = gp_mean_function(2, 20)
    xs = rng.uniform(-2, 2, (5, 2))
    got = np.array([float(f(x, *params)) for x in xs])
    # moderate alpha (sn2 = 1e-2): summation-order differences stay near 1e-15
    np.testing.assert_allclose(got, w.predict(xs), atol=1e-12)


# y = x1 + x2 on three points is linear: its length scales run to their upper bound, which
# the fit rightly warns about; this test is about reading test points
@pytest.mark.filterwarnings("ignore::clgp_casadi.diagnostics.GPBoundWarning")
def test_window_reads_test_points_as_gaussian_process_does():
    """One reading of X for every predict: a 1-D X is M points when n = 1, one point when n > 1."""
    w1 = GPWindow(capacity=10)
    for x in np.linspace(-1.0, 1.0, 8):
        w1.add([x], np.sin(3 * x))
    gp = w1.refit()
    Xs = np.array([-0.3, 0.1, 0.4])
    np.testing.assert_array_equal(w1.predict(Xs), w1.predict(Xs[:, None]))
    np.testing.assert_allclose(w1.predict(Xs), gp.predict(Xs), atol=1e-12)  # same factor, same code
    w2 = GPWindow(capacity=5)
    for x in ([0.0, 1.0], [1.0, 0.0], [0.5, 0.5]):
        w2.add(x, sum(x))
    w2.refit()
    np.testing.assert_array_equal(w2.predict([0.2, 0.3]), w2.predict([[0.2, 0.3]]))
    with pytest.raises(ClgpError) as err:
        w2.predict("not numbers")
    assert err.value.field == "X"


def test_window_errors():
    w = GPWindow(capacity=5)
    with pytest.raises(ClgpError, match="no fitted posterior"):
        w.predict(np.zeros((1, 2)))
    w.add([0.0, 1.0], 1.0)
    with pytest.raises(ClgpError, match="at least 2 points"):
        w.refit()
    with pytest.raises(ClgpError) as err:
        w.add([0.0, 1.0, 2.0], 1.0)
    assert err.value.field == "x"
    with pytest.raises(ClgpError) as err:
        w.add([0.0, 1.0], np.nan)
    assert err.value.field == "y"
    w.add([1.0, 0.0], 0.0)
    w.set_hyperparameters(1.0, 1.0, 0.1)
    with pytest.raises(ClgpError) as err:
        w.mean_parameters(1)
    assert err.value.field == "N"
    with pytest.raises(ClgpError) as err:
        w.predict(np.zeros((1, 3)))
    assert err.value.field == "X"
    with pytest.raises(ClgpError) as err:
        GPWindow(capacity=1)
    assert err.value.field == "capacity"


def test_noise_free_duplicates_in_window_stay_finite():
    w = GPWindow(capacity=30)
    xs = np.linspace(0.0, 3.0, 20)
    for x in xs:
        w.add([x], np.sin(x))
    gp = w.refit()
    assert isinstance(gp, GaussianProcess)
    for x in xs[:15]:  # exact duplicates of stored points: pivot ~ sn2 + jitter
        w.add([x], np.sin(x))
    L, alpha = from_scratch(w)
    assert np.all(np.isfinite(w.L)) and np.all(np.isfinite(w.alpha))
    # relative to |L| ~ sqrt(sf2): the up/downdated factor of an ill-conditioned Ky has a forward
    # error of order N eps cond(Ky) (Stewart 1979); with sn2 -> its 1e-14 floor, cond(Ky) ~ 1e10
    cond = np.linalg.cond(L) ** 2
    assert np.max(np.abs(w.L - L)) < w.size * np.finfo(float).eps * cond * np.max(np.abs(L))
    assert np.max(np.abs(w.L - L)) < 1e-5 * np.max(np.abs(L))  # and small in absolute terms


def test_schedule_passes_its_gp_settings_to_the_in_loop_window() -> None:
    from oracles.schedule import OnlineGP

    from clgp_casadi.gp.fit_settings import GPSettings
    from clgp_casadi.gp.schedule import GPSchedule

    fit = GPSettings(n_restarts=2, jitter=1e-8, sn2_bounds=(1e-6, 1.0), random_state=7)
    online = OnlineGP(GPSchedule(fit=fit), n=2, dt=1e-3)
    assert online.window.settings == fit
    with pytest.raises(ClgpError, match="gp fit"):
        GPSchedule(fit={"n_restarts": 2})  # type: ignore[arg-type]
