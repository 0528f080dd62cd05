"""Gaussian-process regression with the squared-exponential kernel of :mod:`gp_kernel`.

Model (zero prior mean, Rasmussen & Williams ch. 2 and 5)::

    y = f(x) + eps,   f ~ GP(0, k),   eps ~ N(0, sn2)
    k(x, x') = sf2 exp(-1/2 sum_i z_i^2),   z_i = (x_i - x'_i) / ell_i

Every kernel value used here -- training matrix, hyperparameter gradient, prediction
cross-covariances -- comes from *executing the CasADi SX algorithm* of
:func:`clgp_casadi.gp.kernel.se_kernel` and of its CasADi AD gradient on numpy arrays: one
vectorized numpy call per CasADi instruction, over all point pairs at once
(:class:`_PairKernel`). Only the pairwise scaled differences ``z`` are formed in numpy.
There is no second, hand-written kernel formula, and the numbers are the CasADi
expression's, without CasADi's per-pair virtual-machine overhead (which would make the
fit slower than scikit-learn's).
"""
from __future__ import annotations

import dataclasses
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from functools import lru_cache
from typing import Any, NamedTuple, overload

import casadi as ca
import numpy as np
import scipy.linalg as sla
from scipy.optimize import minimize

from clgp_casadi.blas_threads import single_threaded_blas
from clgp_casadi.errors import ClgpError
from clgp_casadi.gp.kernel import gp_mean_function, se_kernel

_LOG_2PI = float(np.log(2.0 * np.pi))
_BINARY: dict[int, Callable[[Any, Any], Any]] = {
    ca.OP_ADD: np.add, ca.OP_SUB: np.subtract, ca.OP_MUL: np.multiply, ca.OP_DIV: np.divide,
}
_UNARY: dict[int, Callable[[Any], Any]] = {
    ca.OP_ASSIGN: lambda a: a, ca.OP_NEG: np.negative, ca.OP_TWICE: lambda a: 2.0 * a,
    ca.OP_SQ: np.square, ca.OP_EXP: np.exp, ca.OP_SQRT: np.sqrt, ca.OP_LOG: np.log,
    ca.OP_INV: np.reciprocal,
}


def numpy_program(f: ca.Function) -> Callable[[list[Any]], list[list[Any]]]:
    """Replay the SX algorithm of ``f`` on numpy arrays (elementwise over a batch).

    ``run(inputs)`` takes, per input of ``f``, a sequence indexed by nonzero whose items are
    floats or equally shaped arrays, and returns per output the list of its nonzeros. Each
    CasADi instruction (``@2 = exp(@1)``, ...) becomes one numpy call on whole arrays.

    Parameters
    ----------
    f : casadi.Function
        An SX Function whose instructions are constants, inputs, outputs and the binary
        (add, sub, mul, div) and unary (assign, neg, twice, sq, exp, sqrt, log, inv)
        operations of the replay table.

    Returns
    -------
    callable
        ``run(inputs: list) -> list[list]``: per output of ``f``, the list of its nonzeros
        evaluated on ``inputs``.

    Raises
    ------
    ValueError
        If ``f`` uses a CasADi operation that has no numpy counterpart in the replay table.
    """
    # (kind, constant or numpy function, instruction inputs, instruction outputs)
    program: list[tuple[int, Any, Sequence[int], Sequence[int]]] = []
    for i in range(f.n_instructions()):
        op, ins, out = f.instruction_id(i), f.instruction_input(i), f.instruction_output(i)
        if op == ca.OP_CONST:
            program.append((0, f.instruction_constant(i), (), out))
        elif op in (ca.OP_INPUT, ca.OP_OUTPUT):
            program.append((1 if op == ca.OP_INPUT else 2, None, ins, out))
        elif op in _BINARY:
            program.append((3, _BINARY[op], ins, out))
        elif op in _UNARY:
            program.append((4, _UNARY[op], ins, out))
        else:  # the SE kernel and its gradient use only the operations above
            raise ValueError(f"numpy_program: CasADi operation {op} in {f.name()} has no numpy "
                             f"counterpart in the replay table; add it to _BINARY or _UNARY")
    sizes = [f.nnz_out(j) for j in range(f.n_out())]

    def run(inputs: list[Any]) -> list[list[Any]]:
        w: dict[int, Any] = {}
        outputs: list[list[Any]] = [[None] * s for s in sizes]
        for kind, fn, ins, out in program:
            if kind == 3:
                w[out[0]] = fn(w[ins[0]], w[ins[1]])
            elif kind == 4:
                w[out[0]] = fn(w[ins[0]])
            elif kind == 1:
                w[out[0]] = inputs[ins[0]][ins[1]]
            elif kind == 2:
                outputs[out[0]][out[1]] = w[ins[0]]
            else:
                w[out[0]] = fn
        return outputs

    return run


class _PairKernel:
    """``k = se_kernel(z, 0, 1, exp(log_sf2))`` and ``dk/d[z, log_sf2]`` over many pairs.

    ``z`` holds the scaled differences ``(x - x') / ell`` (n x P). The hyperparameter
    gradient follows by the chain rule through that scaling:
    ``dk/dlog ell_i = -z_i dk/dz_i``, ``dk/dlog sf2`` is CasADi's.
    """

    def __init__(self, n: int) -> None:
        z, log_sf2 = ca.SX.sym("z", n), ca.SX.sym("log_sf2")
        k = se_kernel(z, ca.SX.zeros(n), ca.SX.ones(n), ca.exp(log_sf2))
        grad = ca.gradient(k, ca.vertcat(z, log_sf2))
        self.n = n
        self._value = numpy_program(ca.Function("k", [z, log_sf2], [k]))
        self._value_grad = numpy_program(ca.Function("k_grad", [z, log_sf2], [k, grad]))

    def value(self, Z: np.ndarray, log_sf2: float) -> np.ndarray:
        """k for the scaled differences ``Z`` (n x P), as an array of length P."""
        (k,), = self._value([list(Z), [float(log_sf2)]])
        return np.broadcast_to(k, Z.shape[1:]).astype(float)

    def value_grad(self, Z: np.ndarray, log_sf2: float
                   ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """k (P,), dk/dz (n x P) and dk/dlog sf2 (P,) for scaled differences ``Z``."""
        (k,), grad = self._value_grad([list(Z), [float(log_sf2)]])
        shape = Z.shape[1:]
        dz = np.empty(Z.shape)
        for i in range(self.n):
            dz[i] = grad[i]
        return (np.broadcast_to(k, shape).astype(float), dz,
                np.broadcast_to(grad[self.n], shape))


@lru_cache(maxsize=32)
def _pair_kernel(n: int) -> _PairKernel:
    return _PairKernel(n)


def se_kernel_matrix(X1: np.ndarray, X2: np.ndarray, ell: np.ndarray, sf2: float) -> np.ndarray:
    """Cross-covariance ``K[a, b] = k(X1[a], X2[b])`` (M x N) from the CasADi kernel.

    ``k(x, x') = sf2 exp(-1/2 sum_i (x_i - x'_i)^2 / ell_i^2)``; ``X1`` is M x n, ``X2`` N x n.

    Parameters
    ----------
    X1 : ndarray
        First points, M x n (a 1-D array is one point).
    X2 : ndarray
        Second points, N x n (a 1-D array is one point).
    ell : ndarray
        Length scales ell_i, shape (n,) (or one value broadcast to all inputs).
    sf2 : float
        Signal variance sf2 > 0.

    Returns
    -------
    ndarray
        K, shape (M, N).
    """
    X1, X2 = np.atleast_2d(X1), np.atleast_2d(X2)
    ell = np.asarray(ell, dtype=float).reshape(-1, 1)
    Z = (X1[:, None, :] - X2[None, :, :]).reshape(-1, X1.shape[1]).T / ell
    k = _pair_kernel(X1.shape[1]).value(Z, float(np.log(sf2)))
    return k.reshape(X1.shape[0], X2.shape[0])


def se_kernel_diag(X: np.ndarray, sf2: float) -> np.ndarray:
    """Prior variances ``k(x, x)`` (= sf2) for the rows of ``X``, from the CasADi kernel.

    Parameters
    ----------
    X : ndarray
        Points, M x n (a 1-D array is one point).
    sf2 : float
        Signal variance sf2 > 0.

    Returns
    -------
    ndarray
        ``k(x_a, x_a)`` for every row, shape (M,).
    """
    X = np.atleast_2d(X)
    return _pair_kernel(X.shape[1]).value(np.zeros((X.shape[1], X.shape[0])),
                                          float(np.log(sf2)))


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


class GPMeanParameters(NamedTuple):
    """Inputs ``(X, alpha, ell, sf2)`` of ``gp_mean_function(n, N)`` after ``x``."""

    X: np.ndarray
    alpha: np.ndarray
    ell: np.ndarray
    sf2: float


@dataclass(frozen=True)
class GPSettings:
    """Settings of :class:`GaussianProcess`; every bound is on the hyperparameter itself.

    Attributes
    ----------
    isotropic : one length scale shared by all inputs (default False: ARD, one per input).
    optimize : maximize the log marginal likelihood (default True). With False, ``ell``,
        ``sf2`` and ``sn2`` are used as given and must all be set.
    ell, sf2, sn2 : initial (optimize=True) or fixed (optimize=False) hyperparameters.
        None (optimize=True) means data-derived starts: ell_i = std of column i,
        sf2 = mean(y^2), and two noise levels, sn2 = 1e-2 sf2 (noisy data) and sn2 at its
        lower bound (noise-free data: simulated windows interpolate), each clipped into its
        bounds; the better optimum wins.
    ell_bounds, sf2_bounds : (1e-5, 1e5), scikit-learn's defaults for RBF / ConstantKernel.
    sn2_bounds : (1e-14, 1e5); the lower end lets sn2 + jitter reach scikit-learn's fixed
        ``alpha = 1e-10`` (its default model, no WhiteKernel), so noise-free data gets the same
        likelihood; ``jitter`` keeps it factorizable.
    jitter : 1e-10, added to the diagonal of every factorized matrix (as scikit-learn's
        ``alpha``) and multiplied by 10 until the Cholesky factorization succeeds.
    n_restarts : extra optimizer starts around the data-derived one (default 0; the two
        data-derived starts reach scikit-learn's default-with-restarts likelihood on the
        in-loop windows of every bundled model, and the C learner runs exactly those): log ell and
        log sf2 perturbed uniformly by +-2, log sn2 uniform between its lower bound and the
        noisy start.
    random_state : seed of the numpy Generator drawing the restarts (default 0).
    maxiter : L-BFGS-B iteration limit per start (default 1000).
    """

    isotropic: bool = False
    optimize: bool = True
    ell: float | tuple[float, ...] | None = None
    sf2: float | None = None
    sn2: float | None = None
    ell_bounds: tuple[float, float] = (1e-5, 1e5)
    sf2_bounds: tuple[float, float] = (1e-5, 1e5)
    sn2_bounds: tuple[float, float] = (1e-14, 1e5)
    jitter: float = 1e-10
    n_restarts: int = 0
    random_state: int | None = 0
    maxiter: int = 1000

    def __post_init__(self) -> None:
        for field in ("ell_bounds", "sf2_bounds", "sn2_bounds"):
            lo, hi = getattr(self, field)
            if not (np.isfinite(lo) and np.isfinite(hi) and 0 < lo <= hi):
                raise ClgpError(field, f"must satisfy 0 < low <= high < inf, got {(lo, hi)}")
        if not (np.isfinite(self.jitter) and self.jitter >= 0):
            raise ClgpError("jitter", f"must be finite and >= 0, got {self.jitter}")
        if int(self.n_restarts) != self.n_restarts or self.n_restarts < 0:
            raise ClgpError("n_restarts", f"must be an integer >= 0, got {self.n_restarts}")
        if int(self.maxiter) != self.maxiter or self.maxiter < 1:
            raise ClgpError("maxiter", f"must be an integer >= 1, got {self.maxiter}")
        for field in ("ell", "sf2", "sn2"):
            value = getattr(self, field)
            if value is None:
                if not self.optimize:
                    raise ClgpError(field, "must be given when optimize=False")
                continue
            arr = np.asarray(value, dtype=float)
            if arr.ndim > 1 or arr.size == 0 or not np.all(np.isfinite(arr)) or np.any(arr <= 0):
                raise ClgpError(field, f"must be finite and > 0, got {value!r}")
            if field != "ell" and arr.ndim != 0:
                raise ClgpError(field, f"must be a scalar, got {value!r}")
        if self.isotropic and self.ell is not None and np.ptp(np.asarray(self.ell, float)) > 0:
            raise ClgpError("ell", "must be one value when isotropic=True")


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
        self._pk = _pair_kernel(n)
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
