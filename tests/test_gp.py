"""GaussianProcess against scikit-learn's GaussianProcessRegressor as an oracle."""
from __future__ import annotations

import casadi as ca
import numpy as np
import pytest

from clgp_casadi.errors import ClgpError
from clgp_casadi.gp.fit_settings import GPSettings
from clgp_casadi.gp.kernel import gp_mean_function, se_kernel_function
from clgp_casadi.gp.kernel_matrix import se_kernel_matrix
from clgp_casadi.gp.regression import GaussianProcess

sk_gp = pytest.importorskip("sklearn.gaussian_process")
sk_k = pytest.importorskip("sklearn.gaussian_process.kernels")


def data(N: int = 60, n: int = 2, seed: int = 0, noise: float = 0.05):
    rng = np.random.default_rng(seed)
    X = rng.uniform(-2.0, 2.0, (N, n))
    y = np.sin(X[:, 0]) + 0.5 * X[:, -1] ** 2 + noise * rng.standard_normal(N)
    return X, y


def sklearn_gp(n: int, restarts: int = 0, seed: int = 0, optimizer: str | None = "fmin_l_bfgs_b",
               sf2: float = 1.0, ell=1.0, sn2: float = 1.0):
    kernel = (sk_k.ConstantKernel(sf2) * sk_k.RBF(np.broadcast_to(ell, (n,)).astype(float))
              + sk_k.WhiteKernel(sn2))
    return sk_gp.GaussianProcessRegressor(kernel, n_restarts_optimizer=restarts,
                                          random_state=seed, optimizer=optimizer)


def sklearn_hyper(reg):
    """(ell, sf2, sn2) of a fitted C * RBF + White regressor."""
    k = reg.kernel_
    return k.k1.k2.length_scale, k.k1.k1.constant_value, k.k2.noise_level


def test_kernel_matrix_is_the_casadi_kernel():
    rng = np.random.default_rng(3)
    X1, X2 = rng.standard_normal((4, 3)), rng.standard_normal((5, 3))
    ell, sf2 = np.array([0.7, 1.3, 2.0]), 1.7
    f = se_kernel_function(3)
    ref = np.array([[float(f(a, b, ell, sf2)) for b in X2] for a in X1])
    # Same operations in the same order; only libm vs numpy exp may differ by an ulp.
    np.testing.assert_allclose(se_kernel_matrix(X1, X2, ell, sf2), ref, rtol=1e-14, atol=0)


@pytest.mark.parametrize("seed", [0, 1])
def test_fixed_hyperparameters_match_sklearn(seed):
    X, y = data(seed=seed)
    reg = sklearn_gp(2, seed=seed).fit(X, y)
    ell, sf2, sn2 = sklearn_hyper(reg)
    gp = GaussianProcess(optimize=False, ell=tuple(ell), sf2=sf2, sn2=sn2).fit(X, y)
    Xs = np.random.default_rng(seed + 10).uniform(-2.5, 2.5, (25, 2))
    m_sk, s_sk = reg.predict(Xs, return_std=True)
    m, s_noisy = gp.predict(Xs, return_std=True, include_noise=True)
    _, s_latent = gp.predict(Xs, return_std=True)
    # Same matrix (both add 1e-10 to the diagonal), same algorithm: only round-off remains.
    np.testing.assert_allclose(m, m_sk, rtol=0, atol=1e-8)
    np.testing.assert_allclose(s_noisy, s_sk, rtol=0, atol=1e-8)  # sklearn's std includes sn2
    np.testing.assert_allclose(s_latent ** 2 + sn2, s_sk ** 2, rtol=0, atol=1e-8)
    theta_sk = reg.kernel_.theta  # [log sf2, log ell..., log sn2]
    ours = np.r_[theta_sk[1:-1], theta_sk[0], theta_sk[-1]]
    # LML of the same matrix: round-off of a log-determinant of a 60 x 60 matrix.
    assert gp.log_marginal_likelihood(ours) == pytest.approx(
        reg.log_marginal_likelihood(theta_sk), abs=1e-8)


@pytest.mark.parametrize("seed,restarts", [(0, 0), (1, 2), (2, 2)])
def test_fitted_lml_at_least_sklearns(seed, restarts):
    X, y = data(N=80, seed=seed)
    reg = sklearn_gp(2, restarts=restarts, seed=seed).fit(X, y)
    gp = GaussianProcess(n_restarts=restarts, random_state=seed,
                         sn2_bounds=(1e-5, 1e5)).fit(X, y)  # sklearn's WhiteKernel bounds
    # Both stop on L-BFGS-B's relative-reduction test (~2e-9 * |LML|); 1e-6 is the brief's.
    assert gp.log_marginal_likelihood_value_ >= reg.log_marginal_likelihood_value_ - 1e-6
    # and the number reported is the LML of the hyperparameters returned
    assert gp.log_marginal_likelihood() == pytest.approx(gp.log_marginal_likelihood_value_,
                                                         abs=1e-12)


@pytest.mark.parametrize("isotropic", [False, True])
def test_lml_gradient_matches_finite_differences(isotropic):
    X, y = data(N=40, n=3, seed=4, noise=0.2)
    gp = GaussianProcess(optimize=False, isotropic=isotropic, ell=1.0, sf2=1.0,
                         sn2=0.1).fit(X, y)
    theta = gp.theta_ + np.linspace(-0.3, 0.4, gp.theta_.size)
    _, grad = gp.log_marginal_likelihood(theta, eval_gradient=True)
    h = 1e-5
    fd = np.array([(gp.log_marginal_likelihood(theta + h * e)
                    - gp.log_marginal_likelihood(theta - h * e)) / (2 * h)
                   for e in np.eye(theta.size)])
    # Central differences: truncation ~h^2 |f'''| ~ 1e-9, round-off ~eps |f| / h ~ 1e-10.
    np.testing.assert_allclose(grad, fd, rtol=1e-6, atol=1e-6)


def test_isotropic_ties_length_scales():
    X, y = data(N=40, seed=5)
    gp = GaussianProcess(isotropic=True).fit(X, y)
    assert gp.theta_.size == 3 and gp.ell_[0] == gp.ell_[1]


def test_noise_free_and_duplicate_points_fit_without_nan():
    x = np.linspace(0.0, 2.0 * np.pi, 40)
    X = np.r_[x, x[:10]][:, None]  # ten exact duplicates: K is singular without noise
    y = np.sin(X[:, 0])
    gp = GaussianProcess(n_restarts=1).fit(X, y)
    assert np.all(np.isfinite(gp.L_)) and np.isfinite(gp.log_marginal_likelihood_value_)
    mean, std = gp.predict(X, return_std=True)
    assert np.all(np.isfinite(mean)) and np.all(np.isfinite(std))
    # noise-free data is interpolated: residual far below the signal amplitude 1
    assert np.max(np.abs(mean - y)) < 1e-3
    # fixed, absurdly small noise on the same data still factorizes (jitter grows)
    fixed = GaussianProcess(optimize=False, ell=1.0, sf2=1.0, sn2=1e-300, jitter=0.0).fit(X, y)
    assert fixed.jitter_ > 0 and np.all(np.isfinite(fixed.predict(X)))


def test_casadi_function_and_mean_parameters_match_predict():
    X, y = data(N=30, seed=6, noise=0.1)
    gp = GaussianProcess().fit(X, y)
    Xs = np.random.default_rng(7).uniform(-2, 2, (8, 2))
    f = gp.casadi_function()
    g = gp_mean_function(2, 30)
    params = gp.mean_parameters()
    scale = np.abs(se_kernel_matrix(Xs, X, gp.ell_, gp.sf2_)) @ np.abs(gp.alpha_)
    for x, m, s in zip(Xs, gp.predict(Xs), scale):
        # different summation order only: eps * sum_j |alpha_j k_j| bounds the difference
        assert float(f(x)) == pytest.approx(m, abs=1e-13 * s + 1e-15)
        assert float(g(x, *params)) == pytest.approx(m, abs=1e-13 * s + 1e-15)
    xs = ca.MX.sym("x", 2)
    assert ca.Function("j", [xs], [ca.jacobian(f(xs), xs)])(Xs[0]).shape == (1, 2)


@pytest.mark.parametrize("X,y,field", [
    (np.zeros((5, 2)), np.zeros(4), "y"),
    (np.zeros((1, 2)), np.zeros(1), "X"),
    (np.array([[0.0, np.nan], [1.0, 1.0]]), np.zeros(2), "X"),
    (np.zeros((3, 2)), np.array([0.0, np.inf, 1.0]), "y"),
    (np.zeros((2, 2, 2)), np.zeros(2), "X"),
])
def test_bad_training_data(X, y, field):
    with pytest.raises(ClgpError) as err:
        GaussianProcess().fit(X, y)
    assert err.value.field == field


def test_non_finite_likelihood_names_y():
    X = np.linspace(0.0, 1.0, 10)[:, None]
    with np.errstate(all="ignore"), pytest.raises(ClgpError) as err:  # y^T alpha overflows
        GaussianProcess(n_restarts=1).fit(X, 1e300 * np.sin(np.arange(10.0)))
    assert err.value.field == "y"


def test_bad_usage_errors():
    with pytest.raises(ClgpError, match="not fitted"):
        GaussianProcess().predict(np.zeros((1, 2)))
    gp = GaussianProcess().fit(*data(N=10))
    with pytest.raises(ClgpError) as err:
        gp.predict(np.zeros((1, 3)))
    assert err.value.field == "X"
    for kwargs, field in [({"optimize": False}, "ell"), ({"ell_bounds": (2.0, 1.0)}, "ell_bounds"),
                          ({"sn2": -1.0}, "sn2"), ({"n_restarts": -1}, "n_restarts"),
                          ({"bogus": 1}, "settings")]:
        with pytest.raises(ClgpError) as err:
            GaussianProcess(**kwargs)
        assert err.value.field == field
    with pytest.raises(ClgpError) as err:
        gp.log_marginal_likelihood([0.0])
    assert err.value.field == "theta"
    assert isinstance(GaussianProcess(GPSettings(n_restarts=1)).settings, GPSettings)


def test_numpy_program_rejects_unknown_operations() -> None:
    import casadi as ca

    from clgp_casadi.gp.kernel_matrix import numpy_program

    x = ca.SX.sym("x")
    with pytest.raises(ValueError, match="no numpy counterpart"):
        numpy_program(ca.Function("f", [x], [ca.atan(x)]))


def test_fit_refuses_strings_and_warns_on_a_bound() -> None:
    from clgp_casadi.diagnostics import GPBoundWarning

    with pytest.raises(ClgpError, match="X: must be an array of numbers"):
        GaussianProcess().fit([["1", "2"], ["3", "4"]], [1.0, 2.0])
    # X ~ 1e-9, y ~ 1e12: far outside the default bounds of ell and sf2 (1e-5 .. 1e5)
    X = np.linspace(0.0, 1e-9, 30)[:, None]
    with pytest.warns(GPBoundWarning, match="bound"):
        GaussianProcess().fit(X, 1e12 * np.sin(X[:, 0] * 1e9))
