"""Gaussian-process regression with the squared-exponential kernel of :mod:`gp_kernel`.

Model (zero prior mean, Rasmussen & Williams ch. 2 and 5)::

    y = f(x) + eps,   f ~ GP(0, k),   eps ~ N(0, sn2)
    k(x, x') = sf2 exp(-1/2 sum_i z_i^2),   z_i = (x_i - x'_i) / ell_i

The kernel values come from the one CasADi kernel executed on numpy arrays
(:mod:`clgp_casadi.gp.kernel_matrix`), the posterior algebra from
:mod:`clgp_casadi.gp.posterior`, the settings from :mod:`clgp_casadi.gp.fit_settings`;
here is the fit (type-II maximum likelihood, L-BFGS-B from data-derived starts).
"""
from __future__ import annotations

import dataclasses
from typing import Any

import casadi as ca
import numpy as np
import scipy.linalg as sla
from scipy.optimize import minimize

from clgp_casadi.blas_threads import single_threaded_blas
from clgp_casadi.errors import ClgpError
from clgp_casadi.gp.fit_settings import GPMeanParameters, GPSettings
from clgp_casadi.gp.kernel import gp_mean_function
from clgp_casadi.gp.kernel_matrix import pair_kernel, se_kernel_diag, se_kernel_matrix
from clgp_casadi.gp.posterior import as_test_points, cholesky_with_jitter, posterior

_LOG_2PI = float(np.log(2.0 * np.pi))
#: A fitted log-hyperparameter this close to a bound sits on it (the optimum lies outside the box).
BOUND_TOLERANCE = 1e-3


def _warn_on_bounds(theta: np.ndarray, lo: np.ndarray, hi: np.ndarray) -> None:
    """Warn (:class:`~clgp_casadi.diagnostics.GPBoundWarning`) if a length scale or sf2 ends on
    its bound: the data's scale is outside the box (standardize X and y, or widen the bounds).
    sn2 at its lower bound is not warned about: noise-free data puts it there by design."""
    from clgp_casadi.diagnostics import GPBoundWarning

    on = [(i, "low" if theta[i] - lo[i] < BOUND_TOLERANCE else "high") for i in range(theta.size - 1)
          if theta[i] - lo[i] < BOUND_TOLERANCE or hi[i] - theta[i] < BOUND_TOLERANCE]
    if theta[-1] > hi[-1] - BOUND_TOLERANCE:
        on.append((theta.size - 1, "high"))
    if on:
        names = ["ell" if i < theta.size - 2 else ("sf2" if i == theta.size - 2 else "sn2") for i, _ in on]
        import warnings

        warnings.warn(f"GP fit: {', '.join(f'{n} at its {b} bound' for n, (_, b) in zip(names, on))}: the data's "
                      "scale lies outside GPSettings' bounds; standardize X and y or widen the bounds",
                      GPBoundWarning, stacklevel=3)


def _as_training_data(X: object, y: object) -> tuple[np.ndarray, np.ndarray]:
    """Validate training inputs: X (N x n) and y (N,), finite, N >= 2."""
    for name, v in (("X", X), ("y", y)):
        kind = np.asarray(v).dtype.kind
        if kind not in "biuf" or kind == "b":  # strings, objects, bools: not numbers
            raise ClgpError(name, f"must be an array of numbers, got dtype {np.asarray(v).dtype}")
    try:
        Xa, ya = np.asarray(X, dtype=float), np.asarray(y, dtype=float)
    except (TypeError, ValueError):
        raise ClgpError("X", "X and y must be arrays of numbers") from None
    if Xa.ndim == 1:
        Xa = Xa[:, None]
    if Xa.ndim != 2 or Xa.shape[1] < 1:
        raise ClgpError("X", f"must be a 2-D array (N x n), got shape {Xa.shape}")
    if ya.ndim == 2 and ya.shape[1] == 1:
        ya = ya[:, 0]
    if ya.ndim != 1 or ya.shape[0] != Xa.shape[0]:
        raise ClgpError("y", f"must have shape ({Xa.shape[0]},) to match X, got {ya.shape}")
    if Xa.shape[0] < 2:
        raise ClgpError("X", f"needs at least 2 points, got {Xa.shape[0]}")
    for name, arr in (("X", Xa), ("y", ya)):
        if not np.all(np.isfinite(arr)):
            raise ClgpError(name, "must be finite (found NaN or inf)")
    return Xa, ya


class GaussianProcess:
    """GP regression ``y = f(x) + eps`` with the SE kernel and Gaussian noise ``sn2``.

    Hyperparameters ``theta = [log ell_1..log ell_n (one if isotropic), log sf2, log sn2]``
    maximize the log marginal likelihood (Rasmussen & Williams eq. 2.30 and 5.9)::

        log p(y | X, theta) = -1/2 y^T alpha - sum_i log L_ii - N/2 log(2 pi),
        d/dtheta_j = 1/2 tr((alpha alpha^T - Ky^-1) dKy/dtheta_j),

    with ``Ky = K + (sn2 + jitter) I = L L^T`` and ``alpha = Ky^-1 y``. ``dK/dtheta`` is
    the CasADi AD gradient of the one kernel expression, so the gradient is exact. The
    search is scipy's L-BFGS-B: the problem is small (n + 2 variables) and dense, the
    gradient is analytic and cheap next to the Cholesky factor, and the log-hyperparameters
    have box bounds, which L-BFGS-B handles natively. Restarts are drawn log-uniformly in
    the data-derived starts from ``numpy.random.default_rng(random_state)`` (see
    :class:`GPSettings`); the best start wins.

    Cost per likelihood evaluation: the kernel over the N(N+1)/2 pairs, one Cholesky
    factorization (with jitter retries, never a NaN), and ``Ky^-1`` by LAPACK ``dpotri``
    for the gradient's trace terms -- the last dominates at N = 100.

    Parameters
    ----------
    settings : a :class:`GPSettings`; keyword arguments override its fields, e.g.
        ``GaussianProcess(isotropic=True, n_restarts=2)``.

    Attributes (after ``fit``)
    ------------------------
    X_train_, y_train_, ell_, sf2_, sn2_, theta_, L_, alpha_, jitter_,
    log_marginal_likelihood_value_.
    """

    def __init__(self, settings: GPSettings | None = None, **overrides: Any) -> None:
        try:
            self.settings = dataclasses.replace(settings or GPSettings(), **overrides)
        except TypeError as exc:
            raise ClgpError("settings", str(exc)) from None
        self._fitted = False

    # ------------------------------------------------------------------ fitting
    def fit(self, X: object, y: object) -> GaussianProcess:
        """Fit the hyperparameters (unless ``optimize=False``) and factor ``Ky``; returns self.

        Maximizes ``log p(y | X, theta)`` (see the class docstring) with L-BFGS-B from the
        data-derived starts and ``n_restarts`` perturbations, keeps the best finite optimum, and
        stores ``Ky = K + (sn2 + jitter) I = L L^T`` and ``alpha = Ky^-1 y``.  BLAS runs
        single-threaded during the fit (see :mod:`clgp_casadi.blas_threads`).

        Parameters
        ----------
        X : array_like
            Training inputs, N x n (a 1-D array is N points of dimension 1), finite, N >= 2.
        y : array_like
            Training targets, shape (N,) or (N, 1), finite.

        Returns
        -------
        GaussianProcess
            ``self``, fitted.

        Raises
        ------
        ClgpError
            If ``X``/``y`` are not numeric arrays of matching shapes, are not finite or have
            fewer than 2 points; if ``ell`` has neither 1 nor n (1 if isotropic) entries; if
            the given ``ell``/``sf2``/``sn2`` lie outside their bounds (with ``optimize=True``);
            if no start gives a finite log marginal likelihood; or if the kernel matrix is not
            finite.
        """
        with single_threaded_blas():
            return self._fit(X, y)

    def _fit(self, X: object, y: object) -> GaussianProcess:
        X, y = _as_training_data(X, y)
        N, n = X.shape
        s = self.settings
        n_ell = 1 if s.isotropic else n
        if s.ell is not None and np.asarray(s.ell).size not in (1, n_ell):
            raise ClgpError("ell", f"must have 1 or {n_ell} entries, got {np.size(s.ell)}")
        self._pk = pair_kernel(n)
        iu = np.triu_indices(N)  # the pairs a <= b: K is symmetric
        self._D = (X[iu[0]] - X[iu[1]]).T
        self._w = np.where(iu[0] == iu[1], 1.0, 2.0)  # off-diagonal pairs count twice
        self._upper, self._lower = iu[0] * N + iu[1], iu[1] * N + iu[0]  # flat indices
        self._pairs = iu
        self.X_train_, self.y_train_ = X, y
        lo, hi = self._log_bounds(n_ell)
        theta0 = self._initial_theta(X, y, n_ell, lo, hi)
        if s.optimize:
            starts = self._starts(theta0, lo, hi)
            best = None
            for start in starts:
                res = minimize(self._negative_lml, start, jac=True, method="L-BFGS-B",
                               bounds=list(zip(lo, hi)), options={"maxiter": s.maxiter})
                if np.isfinite(res.fun) and (best is None or res.fun < best.fun):
                    best = res
            if best is None:  # no start gave a finite likelihood (e.g. y^T alpha overflows)
                raise ClgpError("y", "gives a non-finite log marginal likelihood from every start; "
                                "are the targets too large?")
            theta0 = np.clip(best.x, lo, hi)
            _warn_on_bounds(theta0, lo, hi)
        self._set_theta(theta0, n)
        return self

    def _starts(self, theta0: np.ndarray, lo: np.ndarray, hi: np.ndarray) -> list[np.ndarray]:
        """The data-derived start, its noise-free twin (sn2 at the lower bound, unless sn2 was
        given) and ``n_restarts`` perturbations."""
        s = self.settings
        quiet = theta0.copy()
        if s.sn2 is None:
            quiet[-1] = lo[-1]
        starts = [theta0] + ([quiet] if s.sn2 is None else [])
        rng = np.random.default_rng(s.random_state)
        for _ in range(s.n_restarts):
            th = theta0 + np.concatenate([rng.uniform(-2.0, 2.0, theta0.size - 1), [0.0]])
            th[-1] = rng.uniform(lo[-1], max(theta0[-1], lo[-1]))
            starts.append(np.clip(th, lo, hi))
        return starts

    def _log_bounds(self, n_ell: int) -> tuple[np.ndarray, np.ndarray]:
        s = self.settings
        b = [s.ell_bounds] * n_ell + [s.sf2_bounds, s.sn2_bounds]
        return np.log([p[0] for p in b]), np.log([p[1] for p in b])

    def _initial_theta(self, X: np.ndarray, y: np.ndarray, n_ell: int,
                       lo: np.ndarray, hi: np.ndarray) -> np.ndarray:
        s = self.settings
        std = X.std(axis=0)
        guess_ell = np.where(std > 0, std, 1.0)
        guess_ell = np.full(1, guess_ell.mean()) if n_ell == 1 else guess_ell
        sf2_guess = float(np.mean(y ** 2)) or 1.0
        guess = np.log(np.concatenate([guess_ell, [sf2_guess, 1e-2 * sf2_guess]]))
        given = [s.ell, s.sf2, s.sn2]
        theta = np.clip(guess, lo, hi)  # data-derived guesses are clipped into the bounds
        parts = [np.broadcast_to(np.log(np.asarray(v, float)), (m,)) if v is not None
                 else theta[a:a + m]
                 for v, a, m in zip(given, (0, n_ell, n_ell + 1), (n_ell, 1, 1))]
        theta = np.concatenate(parts)
        if s.optimize and np.any((theta < lo - 1e-12) | (theta > hi + 1e-12)):
            raise ClgpError("settings", "initial ell/sf2/sn2 lie outside their bounds")
        return theta

    def _negative_lml(self, theta: np.ndarray) -> tuple[float, np.ndarray]:
        lml, grad = self._lml(theta, True)
        return -lml, -grad

    def _lml(self, theta: np.ndarray, want_grad: bool) -> tuple[float, np.ndarray]:
        """Log marginal likelihood at ``theta`` and (if asked) its exact gradient."""
        return self._evaluate(theta, want_grad)[:2]

    def _evaluate(self, theta: np.ndarray, want_grad: bool
                  ) -> tuple[float, np.ndarray, np.ndarray, np.ndarray, float]:
        """``(lml, grad, L, alpha, jitter)`` on the training data at ``theta``."""
        theta = np.asarray(theta, dtype=float)
        ell, log_sf2, sn2 = np.exp(theta[:-2]), theta[-2], float(np.exp(theta[-1]))
        N, n = self.X_train_.shape
        Z = self._D / ell[:, None] if ell.size == n else self._D / ell[0]
        if want_grad:
            k, dk_dz, dk_dlog_sf2 = self._pk.value_grad(Z, log_sf2)
        else:
            k = self._pk.value(Z, log_sf2)
        K = np.empty(N * N)
        K[self._upper] = k
        K[self._lower] = k
        jitter = self.settings.jitter
        K[::N + 1] += sn2 + jitter
        # K is symmetric, so its transpose is the Fortran-ordered matrix: no copy for LAPACK
        L, info = sla.lapack.dpotrf(K.reshape(N, N).T, lower=1, clean=1, overwrite_a=1)
        if info != 0:  # rare: retry with growing jitter, as in cholesky_with_jitter
            K[self._upper] = k
            K[self._lower] = k
            L, jitter = cholesky_with_jitter(K.reshape(N, N), sn2, jitter)
        alpha, _ = sla.lapack.dpotrs(L, self.y_train_, lower=1)
        lml = (-0.5 * float(self.y_train_ @ alpha) - float(np.sum(np.log(L.diagonal())))
               - 0.5 * N * _LOG_2PI)
        if not want_grad:
            return lml, np.empty(0), L, alpha, jitter
        Kinv, _ = sla.lapack.dpotri(L, lower=1, overwrite_c=1)  # lower triangle of Ky^-1
        a, b = self._pairs
        # (alpha alpha^T - Ky^-1) over the pairs; Fortran-flat (b, a) = C-flat (a, b)
        v = (alpha[a] * alpha[b] - Kinv.ravel(order="F").take(self._upper)) * self._w
        grad_ell = -0.5 * ((Z * dk_dz) @ v)  # dk/dlog ell_i = -z_i dk/dz_i
        if ell.size != n:
            grad_ell = np.sum(grad_ell, keepdims=True)
        grad_sf2 = 0.5 * float(dk_dlog_sf2 @ v)
        grad_sn2 = 0.5 * sn2 * (float(alpha @ alpha) - float(Kinv.diagonal().sum()))
        return lml, np.concatenate([grad_ell, [grad_sf2, grad_sn2]]), L, alpha, jitter

    def _set_theta(self, theta: np.ndarray, n: int) -> None:
        self.theta_ = np.asarray(theta, dtype=float).copy()
        self.ell_ = np.broadcast_to(np.exp(self.theta_[:-2]), (n,)).copy()
        self.sf2_, self.sn2_ = float(np.exp(self.theta_[-2])), float(np.exp(self.theta_[-1]))
        lml, _, L, alpha, jitter = self._evaluate(self.theta_, False)
        self.L_, self.alpha_, self.jitter_ = np.ascontiguousarray(L), alpha, jitter
        self.log_marginal_likelihood_value_ = lml
        self._fitted = True

    # --------------------------------------------------------------- inference
    def _check_fitted(self) -> None:
        if not self._fitted:
            raise ClgpError("GaussianProcess", "is not fitted: call fit(X, y) first")

    def log_marginal_likelihood(self, theta: object = None, eval_gradient: bool = False
                                ) -> float | tuple[float, np.ndarray]:
        """``log p(y | X, theta)`` on the training data (and its gradient in ``theta``).

        ``theta = [log ell (n, or 1 if isotropic), log sf2, log sn2]``; None means the
        fitted ``theta_``. The matrix factorized is ``K + (sn2 + jitter) I``::

            log p(y | X, theta) = -1/2 y^T alpha - sum_i log L_ii - N/2 log(2 pi)
            d/dtheta_j = 1/2 tr((alpha alpha^T - Ky^-1) dKy/dtheta_j)

        Parameters
        ----------
        theta : array_like, optional
            Log-hyperparameters, as many as ``theta_``; None (default) uses ``theta_``.
        eval_gradient : bool, optional
            Also return the gradient (default False).

        Returns
        -------
        float or tuple of (float, ndarray)
            The log marginal likelihood, and with ``eval_gradient=True`` also its gradient
            with respect to ``theta`` (same shape as ``theta``).

        Raises
        ------
        ClgpError
            If the GP is not fitted, if ``theta`` does not have ``theta_.size`` finite entries,
            or if the kernel matrix is not finite.
        """
        self._check_fitted()
        if theta is None:
            theta = self.theta_
        theta = np.asarray(theta, dtype=float).reshape(-1)
        if theta.size != self.theta_.size or not np.all(np.isfinite(theta)):
            raise ClgpError("theta", f"must be {self.theta_.size} finite numbers")
        lml, grad = self._lml(theta, eval_gradient)
        return (lml, grad) if eval_gradient else lml

    def _check_x(self, X: object) -> np.ndarray:
        self._check_fitted()
        return as_test_points(X, self.X_train_.shape[1])

    def predict(self, X: object, return_std: bool = False, include_noise: bool = False
                ) -> np.ndarray | tuple[np.ndarray, np.ndarray]:
        """Posterior mean ``mu(x) = k(x, X)^T alpha`` and optionally the standard deviation.

        The std is that of the latent ``f(x)``: ``sqrt(sf2 - v^T v)``, ``v = L^-1 k(X, x)``.
        With ``include_noise=True`` it is that of a new observation, ``sqrt(var_f + sn2)``,
        which is what scikit-learn returns when its kernel contains a ``WhiteKernel``.

        Parameters
        ----------
        X : array_like
            Test inputs, M x n; a scalar or, for n = 1, a 1-D array of M points, or for n > 1
            a 1-D array of length n (one point).
        return_std : bool, optional
            Also return the standard deviation (default False).
        include_noise : bool, optional
            Add ``sn2`` to the latent variance (default False).

        Returns
        -------
        ndarray or tuple of (ndarray, ndarray)
            The mean, shape (M,), and with ``return_std=True`` also the std, shape (M,).

        Raises
        ------
        ClgpError
            If the GP is not fitted, or ``X`` is not numeric, has not n columns or is not finite.
        """
        Xa = self._check_x(X)
        Ks = se_kernel_matrix(Xa, self.X_train_, self.ell_, self.sf2_)
        if not return_std:
            return posterior(self.L_, self.alpha_, Ks, None)[0]
        mean, var = posterior(self.L_, self.alpha_, Ks, se_kernel_diag(Xa, self.sf2_))
        return mean, np.sqrt(var + (self.sn2_ if include_noise else 0.0))

    def mean_parameters(self) -> GPMeanParameters:
        """``(X, alpha, ell, sf2)``: ``gp_mean_function(n, N)(x, *gp.mean_parameters())``."""
        self._check_fitted()
        return GPMeanParameters(self.X_train_.copy(), self.alpha_.copy(),
                                self.ell_.copy(), self.sf2_)

    def casadi_function(self, name: str = "gp_mean") -> ca.Function:
        """CasADi Function ``x[n] -> mu`` with the window, alpha and hyperparameters embedded.

        ``mu(x) = sum_j alpha_j k(x, X_j)``, via :func:`gp_kernel.gp_mean_function`.

        Parameters
        ----------
        name : str, optional
            Name of the Function (default ``"gp_mean"``).

        Returns
        -------
        casadi.Function
            MX Function with input ``x`` (n) and output ``mu`` (scalar).

        Raises
        ------
        ClgpError
            If the GP is not fitted.
        """
        X, alpha, ell, sf2 = self.mean_parameters()
        x = ca.MX.sym("x", X.shape[1])
        mu = gp_mean_function(X.shape[1], X.shape[0])(x, X, alpha, ell, sf2)
        return ca.Function(name, [x], [mu], ["x"], ["mu"])
