"""The verification box: the ranges of tracking error, state, weight error, disturbance, u_GP
and r^(n) that the pointwise check samples (docs/theory.md, section 6)."""
from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from clgp_casadi.errors import ClgpError, finite_vector


def _half_widths(name: str, value: float | Sequence[float], size: int) -> np.ndarray:
    arr = finite_vector(f"box {name}", value)
    if arr.size == 1:
        arr = np.full(size, float(arr[0]))
    if arr.size != size:
        raise ClgpError(f"box {name}", f"needs 1 or {size} half-widths, got {arr.size}")
    if np.any(arr < 0):
        raise ClgpError(f"box {name}", f"half-widths must be >= 0, got {arr.tolist()}")
    if name == "e" and np.any(arr == 0):
        raise ClgpError("box e", f"half-widths must be > 0 (at e = 0, V' = 0 proves nothing), got {arr.tolist()}")
    return arr


def _interval(name: str, value: Sequence[float]) -> tuple[float, float]:
    arr = finite_vector(f"box {name}", value, length=2)
    if arr[0] > arr[1]:
        raise ClgpError(f"box {name}", f"range must be (low, high) with low <= high, got {arr.tolist()}")
    return float(arr[0]), float(arr[1])


@dataclass(frozen=True)
class VerificationBox:
    """The region the pointwise test samples (uniformly, independently per coordinate).

    e, x, w_tilde : half-widths (scalar for all components, or one per component):
        ``|e_i| <= e``, ``|x_i| <= x``, ``|w~_j| <= w_tilde``.
    d, u_gp, u_ref : (low, high) ranges of the disturbance, of the GP compensation and
        of the reference's n-th derivative r^(n).
    small_e_fraction : this fraction of the e samples is shrunk by a factor
        ``10^U(-small_e_decades, 0)``, so that small errors (where the robust term
        matters most relative to ``e^T S e``) are well represented.
    Defaults: e in [-1, 1]^n, x in [-2, 2]^n, w~ in [-1, 1]^m, d, u_GP, r^(n) in [-2, 2],
    half the e samples spread over 6 decades.
    """

    e: float | tuple[float, ...] = 1.0
    x: float | tuple[float, ...] = 2.0
    w_tilde: float | tuple[float, ...] = 1.0
    d: tuple[float, float] = (-2.0, 2.0)
    u_gp: tuple[float, float] = (-2.0, 2.0)
    u_ref: tuple[float, float] = (-2.0, 2.0)
    small_e_fraction: float = 0.5
    small_e_decades: float = 6.0

    def __post_init__(self) -> None:
        for name in ("e", "x", "w_tilde"):
            value = getattr(self, name)
            _half_widths(name, value, 1 if np.ndim(value) == 0 else len(value))
        _interval("d", self.d)
        _interval("u_gp", self.u_gp)
        _interval("u_ref", self.u_ref)
        for name in ("small_e_fraction", "small_e_decades"):
            finite_vector(f"box {name}", getattr(self, name), length=1)
        if not 0.0 <= float(self.small_e_fraction) <= 1.0:
            raise ClgpError("box small_e_fraction", f"must be in [0, 1], got {self.small_e_fraction}")
        if not float(self.small_e_decades) >= 0.0:
            raise ClgpError("box small_e_decades", f"must be >= 0, got {self.small_e_decades}")

    def sample(self, n: int, m: int, N: int, rng: np.random.Generator, channels: int = 1) -> dict[str, np.ndarray]:
        """N samples: ``e, x`` (n x N), ``w_tilde`` (m x N), ``d, u_gp, u_ref`` (channels x N).

        Each coordinate is uniform in its box (``|e_i| <= e``, ``|x_i| <= x``, ``|w~_j| <=
        w_tilde``, the (low, high) ranges of d, u_GP, r^(n)); a ``small_e_fraction`` of the e
        samples is then scaled by ``10^U(-small_e_decades, 0)``.

        Parameters
        ----------
        n : int
            Plant order (length of e and x).
        m : int
            Regressor length (length of w~).
        N : int
            Number of samples.
        rng : numpy.random.Generator
            The random source.
        channels : int, optional
            The plant's channels (rows of d, u_gp and u_ref; default 1).

        Returns
        -------
        dict of str to ndarray
            Keys ``e``, ``x``, ``w_tilde``, ``d``, ``u_gp`` and ``u_ref``.

        Raises
        ------
        ClgpError
            If a half-width has neither 1 nor the needed number of entries.
        """
        be, bx, bw = (_half_widths(k, getattr(self, k), s) for k, s in (("e", n), ("x", n), ("w_tilde", m)))
        e = rng.uniform(-1.0, 1.0, (n, N)) * be[:, None]
        small = rng.random(N) < self.small_e_fraction
        e[:, small] *= 10.0 ** rng.uniform(-self.small_e_decades, 0.0, small.sum())
        return {
            "e": e,
            "x": rng.uniform(-1.0, 1.0, (n, N)) * bx[:, None],
            "w_tilde": rng.uniform(-1.0, 1.0, (m, N)) * bw[:, None],
            "d": rng.uniform(*_interval("d", self.d), (channels, N)),
            "u_gp": rng.uniform(*_interval("u_gp", self.u_gp), (channels, N)),
            "u_ref": rng.uniform(*_interval("u_ref", self.u_ref), (channels, N)),
        }

    def x_grid(self, n: int, per_axis: int = 11, max_points: int = 100_000) -> np.ndarray:
        """A regular grid of the x box (n x G; ``per_axis`` points per axis, corners included),
        thinned to 3 points per axis when it would exceed ``max_points`` (empty beyond that).

        Parameters
        ----------
        n : int
            Plant order.
        per_axis : int, optional
            Points per axis (default 11).
        max_points : int, optional
            Largest grid size G allowed (default 100000).

        Returns
        -------
        ndarray
            The grid, n x G with G = per_axis^n, 3^n or 0.

        Raises
        ------
        ClgpError
            If the x half-widths have neither 1 nor n entries.
        """
        bx = _half_widths("x", self.x, n)
        k = next((k for k in (per_axis, 3) if k**n <= max_points), 0)
        if k == 0:
            return np.zeros((n, 0))
        axes = [np.linspace(-b, b, k) for b in bx]
        return np.stack([g.ravel() for g in np.meshgrid(*axes, indexing="ij")])

    def to_json(self) -> dict[str, Any]:
        """The box as plain JSON values."""
        return {"e": np.asarray(self.e, float).tolist(), "x": np.asarray(self.x, float).tolist(),
                "w_tilde": np.asarray(self.w_tilde, float).tolist(), "d": list(map(float, self.d)),
                "u_gp": list(map(float, self.u_gp)), "u_ref": list(map(float, self.u_ref)),
                "small_e_fraction": float(self.small_e_fraction),
                "small_e_decades": float(self.small_e_decades)}
