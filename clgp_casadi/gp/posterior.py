"""GP posterior algebra on a factored training matrix: the jittered Cholesky factor, the
posterior mean and variance, and the validation of test points (Rasmussen & Williams, alg. 2.1).
"""
from __future__ import annotations

from typing import overload

import numpy as np
import scipy.linalg as sla

from clgp_casadi.errors import ClgpError


def cholesky_with_jitter(K: np.ndarray, noise: float, jitter: float) -> tuple[np.ndarray, float]:
    """Lower Cholesky factor ``L`` of ``K + (noise + j) I`` and the jitter ``j`` it needed.

    Starts at ``j = jitter`` and multiplies ``j`` by 10 while LAPACK's ``dpotrf`` fails
    (never returning a NaN factor); once ``j`` is comparable to ``max(diag K)`` the matrix is
    well conditioned, so the loop ends for any finite symmetric positive semidefinite ``K``.

    Parameters
    ----------
    K : ndarray
        Symmetric kernel matrix, N x N.
    noise : float
        Noise variance sn2 added to the diagonal.
    jitter : float
        First jitter tried (negative values are treated as 0).

    Returns
    -------
    L : ndarray
        Lower-triangular factor with ``L L^T = K + (noise + j) I``, N x N.
    j : float
        The jitter that was added.

    Raises
    ------
    ClgpError
        If ``K`` is not finite, or (for a matrix that is not positive semidefinite) if no
        jitter up to 10 max(diag K) makes it factorizable.
    """
    if not np.all(np.isfinite(K)):
        raise ClgpError("kernel matrix", "is not finite (check the hyperparameters)")
    diag = K.diagonal()
    scale = max(float(np.max(np.abs(diag))), 1e-300)
    j = max(jitter, 0.0)
    while True:
        Ky = K.T.copy(order="F")  # K is symmetric: Fortran order saves LAPACK a copy
        np.fill_diagonal(Ky, diag + (noise + j))
        L, info = sla.lapack.dpotrf(Ky, lower=1, clean=1, overwrite_a=1)
        if info == 0:
            return L, j
        if j > 10.0 * scale:  # pragma: no cover - unreachable for a finite PSD matrix
            raise ClgpError("kernel matrix", "is not positive semidefinite")
        j = max(10.0 * j, 1e-12 * scale)



def as_test_points(X: object, n: int) -> np.ndarray:
    """Test inputs as an M x n array, read as :meth:`GaussianProcess.fit` reads its X.

    A scalar is one point; a 1-D X is M points of dimension 1 when n = 1 (a column) and, for
    n > 1, one point of length n (a row).

    Parameters
    ----------
    X : array_like
        The test inputs.
    n : int
        The input dimension of the training data.

    Returns
    -------
    ndarray
        ``X`` as a finite M x n float array.

    Raises
    ------
    ClgpError
        If ``X`` is not numeric, has not n columns or is not finite.
    """
    try:
        Xa = np.asarray(X, dtype=float)
    except (TypeError, ValueError):
        raise ClgpError("X", "must be an array of numbers") from None
    if Xa.ndim == 0:
        Xa = Xa.reshape(1, 1)
    elif Xa.ndim == 1:
        Xa = Xa[:, None] if n == 1 else Xa[None, :]
    if Xa.shape[-1] != n or Xa.ndim != 2:
        raise ClgpError("X", f"must have {n} columns (input dimension), got {Xa.shape}")
    if not np.all(np.isfinite(Xa)):
        raise ClgpError("X", "must be finite (found NaN or inf)")
    return Xa


@overload
def posterior(L: np.ndarray, alpha: np.ndarray, Ks: np.ndarray, kss: np.ndarray) -> tuple[np.ndarray, np.ndarray]: ...
@overload
def posterior(L: np.ndarray, alpha: np.ndarray, Ks: np.ndarray, kss: None) -> tuple[np.ndarray, None]: ...
@overload
def posterior(L: np.ndarray, alpha: np.ndarray, Ks: np.ndarray, kss: np.ndarray | None
              ) -> tuple[np.ndarray, np.ndarray | None]: ...
def posterior(L: np.ndarray, alpha: np.ndarray, Ks: np.ndarray, kss: np.ndarray | None
              ) -> tuple[np.ndarray, np.ndarray | None]:
    """Posterior mean ``Ks alpha`` and latent variance ``kss - diag(Ks (L L^T)^-1 Ks^T)``.

    ``L`` is the lower Cholesky factor of ``K + sn2 I``; ``Ks`` (M x N) the cross-covariance;
    with ``kss=None`` only the mean is computed. Round-off negatives of the variance
    (a few ulp of sf2) are set to 0, as scikit-learn does (Rasmussen & Williams eq. 2.25-2.26).

    Parameters
    ----------
    L : ndarray
        Lower Cholesky factor of ``Ky = K + sn2 I`` on the training points, N x N.
    alpha : ndarray
        ``Ky^-1 y``, shape (N,).
    Ks : ndarray
        Cross-covariance ``k(x_test, X_train)``, M x N.
    kss : ndarray or None
        Prior variances ``k(x, x)`` of the test points, shape (M,); None skips the variance.

    Returns
    -------
    mean : ndarray
        ``Ks alpha``, shape (M,).
    var : ndarray or None
        Latent variance, clipped at 0, shape (M,); None when ``kss`` is None.
    """
    mean = Ks @ alpha
    if kss is None:
        return mean, None
    v = sla.solve_triangular(L, Ks.T, lower=True, check_finite=False)
    return mean, np.maximum(kss - np.einsum("ij,ij->j", v, v), 0.0)
