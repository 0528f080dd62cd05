"""The settings of a GP fit (bounds, starts, optimizer) and the published mean parameters."""
from __future__ import annotations

from dataclasses import dataclass
from typing import NamedTuple

import numpy as np

from clgp_casadi.errors import ClgpError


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
