"""Gains of the integrator chain's state feedback: the paper's, by pole placement, by LQR.

The chain ``x' = A x + b v`` (:func:`integrator_chain`) under ``v = -k x`` has the
characteristic polynomial ``s^n + k_n s^(n-1) + ... + k_1``; :mod:`clgp_casadi.design` turns
the gains into the closed-loop matrix and the Lyapunov pair (P, S).
"""
from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from clgp_casadi.errors import ClgpError, finite_vector

#: Default closed-loop pole for orders other than 2 (all n poles there), in rad/s.
DEFAULT_POLE = -3.0
#: The paper's gains for order 2.
PAPER_GAINS = (20.0, 20.0)

def integrator_chain(n: int) -> tuple[np.ndarray, np.ndarray]:
    """A (shift matrix, n x n) and b = e_n (n x 1) of the n-th order integrator chain.

    Parameters
    ----------
    n : int
        The order.

    Returns
    -------
    A, b : ndarray
        ``x' = A x + b v``: A_ij = 1 for j = i + 1, b = e_n.
    """
    A = np.eye(n, k=1)
    b = np.zeros((n, 1))
    b[-1, 0] = 1.0
    return A, b


def default_gains(n: int) -> np.ndarray:
    """The paper's k = [20, 20] for n = 2; otherwise all n poles at ``DEFAULT_POLE``.

    Parameters
    ----------
    n : int
        The order.

    Returns
    -------
    ndarray
        k with ``s^n + k_n s^(n-1) + ... + k_1 = (s + 3)^n`` for n != 2.
    """
    if n == 2:
        return np.array(PAPER_GAINS)
    return gains_from_poles(n, [DEFAULT_POLE] * n)


def gains_from_poles(n: int, poles: Sequence[complex]) -> np.ndarray:
    """k such that eig(A - b k) = poles.

    For the integrator chain (companion form, b = e_n) the last row of A - b k is
    ``-[k_1 .. k_n]``, so ``det(sI - A + b k) = s^n + k_n s^(n-1) + ... + k_1``: k is the
    reversed tail of the coefficients of ``prod_i (s - p_i)`` (Ackermann's formula for
    this pair; tests compare with python-control's ``acker``).  k is real, so complex
    poles must come in conjugate pairs (``-1+2j, -1-2j``); an unpaired complex pole is an
    error, never silently dropped to its real part.

    Parameters
    ----------
    n : int
        The order.
    poles : sequence of complex
        The n closed-loop poles p_1 .. p_n (real part < 0).

    Returns
    -------
    ndarray
        k = [k_1 .. k_n] (real, length n).

    Raises
    ------
    ClgpError
        Not a list of numbers, wrong count, non-finite poles, a pole with real part >= 0,
        or an unpaired complex pole.
    """
    if isinstance(poles, (str, bytes)):
        raise ClgpError("poles", f"must be a list of numbers, got {poles!r}")
    try:
        p = np.asarray(poles, dtype=complex).ravel()
    except (TypeError, ValueError):
        raise ClgpError("poles", f"must be a list of numbers, got {poles!r}") from None
    if p.size != n:
        raise ClgpError("poles", f"need {n} poles for order {n}, got {p.size}")
    if not np.all(np.isfinite(p)):
        raise ClgpError("poles", f"must be finite, got {p.tolist()}")
    if np.any(p.real >= 0):
        raise ClgpError("poles", f"must all have negative real part, got {p.tolist()}")
    # Conjugate pairing: the multiset of poles equals that of their conjugates.  Sorting both
    # by (real, imag) and comparing entrywise is exact for poles typed as a +- bj.
    key = np.lexsort((p.imag, p.real))
    keyc = np.lexsort((-p.imag, p.real))
    if not np.allclose(p[key], np.conj(p[keyc]), rtol=1e-12, atol=0.0):
        unpaired = [complex(v) for v in p if v.imag != 0 and not np.any(np.isclose(p, np.conj(v), rtol=1e-12, atol=0))]
        raise ClgpError("poles", f"complex poles must come in conjugate pairs (a+bj with a-bj), "
                        f"unpaired: {unpaired or p.tolist()}")
    return np.ascontiguousarray(np.poly(p).real[1:][::-1], dtype=float)


def gains_from_lqr(n: int, Q_lqr: np.ndarray | None = None, R_lqr: float = 1.0) -> np.ndarray:
    """k = R^-1 b^T X from the continuous LQR of the chain (python-control ``lqr``).

    Parameters
    ----------
    n : int
        The order.
    Q_lqr, R_lqr : array, float
        Weights of ``int x^T Q_lqr x + R_lqr v^2 dt`` (default I, 1).

    Returns
    -------
    ndarray
        k = R^-1 b^T X, X the stabilizing solution of the Riccati equation.

    Raises
    ------
    ClgpError
        Q_lqr or R_lqr not symmetric positive definite.
    """
    A, b = integrator_chain(n)
    Qm = positive_definite("Q_lqr", np.eye(n) if Q_lqr is None else Q_lqr, n)
    Rm = positive_definite("R_lqr", R_lqr, 1)
    import control as ct  # python-control loads scipy.signal and matplotlib: only when asked

    K, _, _ = ct.lqr(A, b, Qm, Rm)
    return np.asarray(K, dtype=float).ravel()


def gain_row(gains: object, n: int) -> np.ndarray:
    """k from a length-n sequence or a (1, n) array (what ``ct.place`` and ``ct.lqr`` return).

    Parameters
    ----------
    gains : sequence of float or array
        k_1 .. k_n, flat or as one row.
    n : int
        The order.

    Returns
    -------
    numpy.ndarray
        k (length n, finite).

    Raises
    ------
    ClgpError
        ``gains``: not numbers, another 2-D shape, the wrong length or not finite.
    """
    try:
        arr = np.asarray(gains, dtype=float)
    except (TypeError, ValueError):
        raise ClgpError("gains", f"must be a list of numbers, got {gains!r}") from None
    if arr.ndim == 2 and arr.shape[0] == 1:
        arr = arr[0]
    elif arr.ndim > 1:
        raise ClgpError("gains", f"must be k = [k_1..k_n] of shape ({n},) or (1, {n}) (as ct.place and "
                        f"ct.lqr return it), got shape {arr.shape}")
    return finite_vector("gains", arr, length=n)


def positive_definite(name: str, M: object, n: int) -> np.ndarray:
    """``M`` as an n x n symmetric positive definite matrix, or one error naming ``name``.

    Parameters
    ----------
    name : str
        The field, for the error (``Q``, ``R``, ``Q_lqr``).
    M : array-like
        The matrix (a number for n = 1).
    n : int
        Its size.

    Returns
    -------
    numpy.ndarray
        n x n.

    Raises
    ------
    ClgpError
        ``name``: wrong shape, not finite, not symmetric or not positive definite.
    """
    arr = np.atleast_2d(np.asarray(M, dtype=float))
    if arr.shape != (n, n):
        raise ClgpError(name, f"must be {n} x {n}, got shape {arr.shape}")
    if not np.all(np.isfinite(arr)):
        raise ClgpError(name, "must be finite")
    if not np.allclose(arr, arr.T, rtol=1e-12, atol=1e-12):
        raise ClgpError(name, "must be symmetric")
    lam = np.linalg.eigvalsh(arr)
    if lam.min() <= 0:
        raise ClgpError(name, f"must be positive definite, smallest eigenvalue {lam.min():.3g}")
    return arr
