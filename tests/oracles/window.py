"""Oracle (tests only; the package runs ``clgp_learner.c``): the online sliding window of GP
training points with an O(N^2) Cholesky factor update.

Between hyperparameter refits the window keeps the lower Cholesky factor ``L`` of

    Ky = K(X, X) + (sn2 + jitter) I = L L^T

for its points in arrival order, and changes it in O(N^2) per point instead of
refactoring in O(N^3):

* append ``x``:   ``L+ = [[L, 0], [l^T, d]]`` with ``l = L^-1 k(X, x)`` (one triangular
  solve) and ``d = sqrt(k(x, x) + sn2 + jitter - l^T l)``;
* drop the oldest point: with ``L = [[l11, 0], [l21, L22]]`` the remaining block is
  ``Ky22 = L22 L22^T + l21 l21^T``, so its factor is a rank-one *update* of ``L22``
  (:func:`cholesky_update`).

Both are numerically stable: the rank-one update adds a positive semidefinite term (its
rotations have ``c >= 1``, no cancellation), unlike a downdate, which subtracts one and can
lose accuracy; the appended pivot is at least ``sn2 + jitter`` in exact arithmetic, and a
computed pivot below half of that triggers a full refactorization instead.
"""
from __future__ import annotations

import dataclasses
from typing import Any

import numpy as np
import scipy.linalg as sla

from clgp_casadi.errors import ClgpError, finite_vector
from clgp_casadi.gp.fit_settings import GPMeanParameters, GPSettings
from clgp_casadi.gp.kernel_matrix import se_kernel_diag, se_kernel_matrix
from clgp_casadi.gp.posterior import as_test_points, cholesky_with_jitter, posterior
from clgp_casadi.gp.regression import GaussianProcess


def cholesky_update(L: np.ndarray, v: np.ndarray) -> np.ndarray:
    """Lower Cholesky factor of ``L L^T + v v^T`` in O(N^2) (returns a new array).

    ``L L^T + v v^T = R^T R`` with R the triangular factor of the QR decomposition of
    ``[L^T; v^T]``. L^T is already triangular, so inserting the row v^T into the QR pair
    ``(I, L^T)`` is one sweep of N Givens rotations (LAPACK, via ``scipy.linalg.qr_insert``);
    the rows of R are then flipped to give a positive diagonal. This is an *update*, which
    is numerically stable (unlike a downdate).

    Parameters
    ----------
    L : ndarray
        Lower Cholesky factor, N x N.
    v : ndarray
        Update vector, shape (N,).

    Returns
    -------
    ndarray
        Lower-triangular L+ with positive diagonal and ``L+ L+^T = L L^T + v v^T``, N x N.
    """
    U = np.asarray(L, dtype=float).T
    N = U.shape[0]
    _, R = sla.qr_insert(np.eye(N), U, np.asarray(v, dtype=float), N, which="row", check_finite=False)
    R = R[:N]
    R *= np.where(np.diag(R) < 0, -1.0, 1.0)[:, None]
    return np.ascontiguousarray(R.T)


class GPWindow:
    """The last ``capacity`` points ``(x, y)`` and the GP posterior over them.

    Hyperparameters stay fixed between calls of :meth:`refit` (which re-optimizes them on
    the current window with :class:`GaussianProcess`) or :meth:`set_hyperparameters`;
    :meth:`add` then updates the factor in O(N^2). Before the first refit, points are only
    stored.

    Parameters
    ----------
    capacity : window length N (default 100, the paper's), at least 2.
    settings : :class:`GPSettings` used by :meth:`refit`; keyword overrides allowed.
    """

    def __init__(self, capacity: int = 100, settings: GPSettings | None = None,
                 **overrides: Any) -> None:
        if int(capacity) != capacity or capacity < 2:
            raise ClgpError("capacity", f"must be an integer >= 2, got {capacity!r}")
        try:
            self.settings = dataclasses.replace(settings or GPSettings(), **overrides)
        except TypeError as exc:
            raise ClgpError("settings", str(exc)) from None
        self.capacity = int(capacity)
        self._X: np.ndarray | None = None
        self._y = np.empty(0)
        self._L: np.ndarray | None = None
        self._alpha: np.ndarray | None = None
        self._hyper: tuple[np.ndarray, float, float] | None = None
        self._jitter = self.settings.jitter

    # ----------------------------------------------------------- properties
    @property
    def size(self) -> int:
        """Number of points currently in the window."""
        return int(self._y.size)

    @property
    def X(self) -> np.ndarray:
        """Window inputs, oldest first (size x n)."""
        return np.empty((0, 0)) if self._X is None else self._X.copy()

    @property
    def y(self) -> np.ndarray:
        """Window targets, oldest first."""
        return self._y.copy()

    @property
    def L(self) -> np.ndarray:
        """Lower Cholesky factor of ``K + (sn2 + jitter) I`` over the window."""
        return self._require_factor().copy()

    @property
    def jitter(self) -> float:
        """Diagonal jitter included in the factor (grows only if a factorization failed)."""
        return self._jitter

    @property
    def hyperparameters(self) -> tuple[np.ndarray, float, float] | None:
        """``(ell, sf2, sn2)`` in use, or None before the first refit."""
        return None if self._hyper is None else (self._hyper[0].copy(), *self._hyper[1:])

    @property
    def alpha(self) -> np.ndarray:
        """``alpha = (K + (sn2 + jitter) I)^-1 y`` by two O(N^2) triangular solves."""
        L = self._require_factor()
        if self._alpha is None:
            self._alpha = sla.cho_solve((L, True), self._y)
        return self._alpha.copy()

    # ------------------------------------------------------------ updating
    def add(self, x: object, y: object) -> None:
        """Append ``(x, y)``; when the window is full, first drop the oldest point.

        Once hyperparameters are set, the factor follows in O(N^2): the oldest point is dropped
        by a rank-one update of ``L22`` and the new one appended as ``L+ = [[L, 0], [l^T, d]]``,
        ``l = L^-1 k(X, x)``, ``d = sqrt(k(x, x) + sn2 + jitter - l^T l)`` (refactoring in full
        when ``d^2 < (sn2 + jitter) / 2``).  Before that the point is only stored.

        Parameters
        ----------
        x : array_like
            GP input, n values (n is fixed by the first point).
        y : float
            Target.

        Raises
        ------
        ClgpError
            If ``x`` or ``y`` is not finite or ``x`` has not the window's n entries.
        """
        n = None if self._X is None else self._X.shape[1]
        xv = finite_vector("x", x, n)
        yv = finite_vector("y", y, 1)[0]
        if self._X is None:
            self._X = np.empty((0, xv.size))
        if self.size == self.capacity:
            self._drop_oldest()
        if self._L is not None:
            self._append_factor(xv)
        self._X = np.vstack([self._X, xv])
        self._y = np.append(self._y, yv)
        self._alpha = None

    def _drop_oldest(self) -> None:
        if self._L is not None:
            self._L = cholesky_update(self._L[1:, 1:], self._L[1:, 0])
        self._X, self._y = self._points()[1:], self._y[1:]

    def _append_factor(self, x: np.ndarray) -> None:
        ell, sf2, sn2 = self._hyperparameters()
        noise = sn2 + self._jitter
        kss = float(se_kernel_diag(x, sf2)[0])
        if self.size == 0:
            self._L = np.array([[np.sqrt(kss + noise)]])
            return
        X, L_old = self._points(), self._require_factor()
        k = se_kernel_matrix(X, x, ell, sf2)[:, 0]
        l = sla.solve_triangular(L_old, k, lower=True, check_finite=False)
        d2 = kss + noise - float(l @ l)
        if not d2 >= 0.5 * noise:  # exact pivot >= noise: accuracy lost, refactor
            self._factor(np.vstack([X, x]))
            return
        N = self.size
        L = np.zeros((N + 1, N + 1))
        L[:N, :N] = L_old
        L[N, :N] = l
        L[N, N] = np.sqrt(d2)
        self._L = L

    def _factor(self, X: np.ndarray) -> None:
        """Full O(N^3) factorization (refits and the rare accuracy fallback)."""
        ell, sf2, sn2 = self._hyperparameters()
        self._L, self._jitter = cholesky_with_jitter(
            se_kernel_matrix(X, X, ell, sf2), sn2, self._jitter)

    def set_hyperparameters(self, ell: object, sf2: float, sn2: float) -> None:
        """Fix ``(ell, sf2, sn2)`` and refactor the current window (O(N^3)).

        Parameters
        ----------
        ell : array_like
            Length scales: 1 (shared) or n positive values.
        sf2 : float
            Signal variance, finite and > 0.
        sn2 : float
            Noise variance, finite and > 0.

        Raises
        ------
        ClgpError
            If the window has no points yet, if ``ell`` has neither 1 nor n positive finite
            entries, or if ``sf2``/``sn2`` is not finite and > 0.
        """
        if self._X is None:
            raise ClgpError("GPWindow", "has no points yet: add points first")
        n = self._X.shape[1]
        ell_v = finite_vector("ell", ell)
        if ell_v.size not in (1, n) or np.any(ell_v <= 0):
            raise ClgpError("ell", f"must be 1 or {n} positive numbers, got {ell_v.tolist()}")
        for name, val in (("sf2", sf2), ("sn2", sn2)):
            if not (np.isfinite(val) and val > 0):
                raise ClgpError(name, f"must be finite and > 0, got {val}")
        self._hyper = (np.broadcast_to(ell_v, (n,)).copy(), float(sf2), float(sn2))
        self._jitter, self._L, self._alpha = self.settings.jitter, None, None
        if self.size:
            self._factor(self._X)

    def refit(self) -> GaussianProcess:
        """Re-optimize the hyperparameters on the current window and refactor; returns the GP."""
        if self.size < 2:
            raise ClgpError("GPWindow", f"needs at least 2 points to fit, has {self.size}")
        gp = GaussianProcess(self.settings).fit(self._X, self._y)
        self._hyper = (gp.ell_.copy(), gp.sf2_, gp.sn2_)
        self._L, self._jitter, self._alpha = gp.L_.copy(), gp.jitter_, None
        return gp

    # ------------------------------------------------------------ inference
    def _points(self) -> np.ndarray:
        """The window inputs; None only before the first :meth:`add`."""
        if self._X is None:
            raise ClgpError("GPWindow", "has no points yet: add points first")
        return self._X

    def _hyperparameters(self) -> tuple[np.ndarray, float, float]:
        """``(ell, sf2, sn2)``; None only before the first refit or set_hyperparameters."""
        if self._hyper is None:
            raise ClgpError("GPWindow", "has no hyperparameters: call refit() (or set_hyperparameters())")
        return self._hyper

    def _require_factor(self) -> np.ndarray:
        if self._hyper is None or self._L is None or self.size == 0:
            raise ClgpError("GPWindow", "has no fitted posterior: add >= 2 points and "
                            "call refit() (or set_hyperparameters())")
        return self._L

    def predict(self, X: object, return_std: bool = False
                ) -> np.ndarray | tuple[np.ndarray, np.ndarray]:
        """Posterior mean ``k(x, X) alpha`` (and latent std, noise excluded) at rows of ``X``.

        ``std = sqrt(sf2 - v^T v)``, ``v = L^-1 k(X_window, x)`` (see :func:`posterior`).

        Parameters
        ----------
        X : array_like
            Test points, M x n, read as :func:`~clgp_casadi.gp.posterior.as_test_points`
            reads them (as ``GaussianProcess.predict`` does).
        return_std : bool, optional
            Also return the latent standard deviation (default False).

        Returns
        -------
        ndarray or tuple of (ndarray, ndarray)
            The mean, shape (M,), and with ``return_std=True`` also the std, shape (M,).

        Raises
        ------
        ClgpError
            If the window has no fitted posterior (no hyperparameters or no points), or ``X``
            is not finite with n columns.
        """
        L = self._require_factor()
        ell, sf2, _ = self._hyperparameters()
        Xw = self._points()
        Xa = as_test_points(X, Xw.shape[1])
        Ks = se_kernel_matrix(Xa, Xw, ell, sf2)
        if not return_std:
            return posterior(L, self.alpha, Ks, None)[0]
        mean, var = posterior(L, self.alpha, Ks, se_kernel_diag(Xa, sf2))
        return mean, np.sqrt(var)

    def mean_parameters(self, N: int | None = None) -> GPMeanParameters:
        """``(X, alpha, ell, sf2)`` padded to N rows (default capacity) for ``gp_mean_function``.

        Padding rows have ``X = 0`` and ``alpha = 0``, so they add nothing to
        ``mu(x) = sum_j alpha_j k(x, X_j)``.

        Parameters
        ----------
        N : int, optional
            Number of rows, an integer >= the window size; None (default) means ``capacity``.

        Returns
        -------
        GPMeanParameters
            ``X`` (N x n), ``alpha`` (N,), ``ell`` (n,) and ``sf2``.

        Raises
        ------
        ClgpError
            If the window has no fitted posterior, or ``N`` is not an integer >= the window size.
        """
        N = self.capacity if N is None else N
        alpha = self.alpha
        if int(N) != N or N < self.size:
            raise ClgpError("N", f"must be an integer >= the window size {self.size}, got {N}")
        Xw = self._points()
        X = np.zeros((int(N), Xw.shape[1]))
        X[:self.size] = Xw
        a = np.zeros(int(N))
        a[:self.size] = alpha
        ell, sf2, _ = self._hyperparameters()
        return GPMeanParameters(X, a, ell.copy(), sf2)
