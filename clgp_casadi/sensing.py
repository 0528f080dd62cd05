"""What the controller measures: noisy state, and x_n' measured or estimated.

Measurement model at sample k (white, Gaussian, reproducible from ``seed``):

    x_meas,k = x_k + n_k,              n_k ~ N(0, diag(sigma_1^2 .. sigma_n^2))
    a_meas,k = x_n'(t_k^-) + n_a,k - g(x_meas,k) u_(k-1)      (``accel="measured"``)

a = x_n' - g u is the free acceleration the robust gain and the GP target need (it does not
depend on u).  With ``accel="estimated"`` x_n' is not measured: a model-aided extended
state observer (ESO) estimates the residual r = a - w^T phi(x) from x_n,meas alone,

    xh' = w^T phi(x) + g(x) u + rh + 2 omega (x_n,meas - xh),     rh' = omega^2 (x_n,meas - xh)

(both observer poles at -omega), discretized exactly for a zero-order-hold input, and
``a_hat = w^T phi + rh``.  The history stack then learns from integrals instead
(:mod:`clgp_casadi.integral_cl`).  Why this estimator: docs/theory.md, "Real sensors and
actuators".
"""
from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import casadi as ca
import numpy as np

from clgp_casadi.choices import AccelMode, check_choice
from clgp_casadi.errors import ClgpError, positive_scalar, real_number


@dataclass(frozen=True)
class SensorSettings:
    """Sensors of the loop (default: the paper's exact full-state and x_n' measurement).

    meas_noise : standard deviation of the white measurement noise: one value (every state
        and x_n'), n values (one per state; x_n' gets sigma_n) or n + 1 (the last for x_n').
    seed : noise seed; a run is reproducible from it.
    accel : ``"measured"`` (x_n' measured, the paper) or ``"estimated"`` (integral CL and
        the observer above).
    observer_bandwidth : omega of the ESO, rad/s (default 50: see docs/theory.md).
    icl_window : Delta t of integral concurrent learning, s (default 0.1).
    """

    meas_noise: tuple[float, ...] = (0.0,)
    seed: int = 0
    accel: AccelMode = "measured"
    observer_bandwidth: float = 50.0
    icl_window: float = 0.1

    def __post_init__(self) -> None:
        try:
            entries = np.atleast_1d(np.asarray(self.meas_noise, dtype=object))
            if entries.ndim != 1:
                raise ValueError
            noise = tuple(real_number("meas-noise", v) for v in entries)  # a bool or a string is no deviation
        except (TypeError, ValueError):
            raise ClgpError("meas-noise", f"must be numbers, got {self.meas_noise!r}") from None
        if not noise:
            raise ClgpError("meas-noise", "needs at least one standard deviation")
        for v in noise:
            if not np.isfinite(v) or v < 0:
                raise ClgpError("meas-noise", f"standard deviations must be finite and >= 0, got {v}")
        object.__setattr__(self, "meas_noise", noise)
        if isinstance(self.seed, bool) or not isinstance(self.seed, (int, np.integer)) or self.seed < 0:
            raise ClgpError("seed", f"must be an integer >= 0, got {self.seed!r}")
        check_choice("accel", self.accel, AccelMode)
        positive_scalar("observer_bandwidth", self.observer_bandwidth)
        positive_scalar("icl_window", self.icl_window)

    @property
    def noisy(self) -> bool:
        """True when some measurement has a positive noise standard deviation."""
        return any(v > 0 for v in self.meas_noise)

    def noise_std(self, n: int, last: Sequence[int] | None = None) -> np.ndarray:
        """Standard deviations of [x_1 .. x_n, x_n'] (length n + 1); with channels of
        [x_1 .. x_n, y_1^(n_1) .. y_m^(n_m)] (length n + m).

        Parameters
        ----------
        n : int
            Plant order (state dimension).
        last : sequence of int, optional
            Index in x of each channel's last state y_i^(n_i - 1) (default ``[n - 1]``: one channel).

        Returns
        -------
        numpy.ndarray
            ``sigma_1 .. sigma_n, sigma_a``: one value repeated, n values with each channel's
            acceleration given the sigma of its last state, or the n + m values as given.

        Raises
        ------
        ClgpError
            ``meas-noise`` when it has neither 1, n nor n + m values.
        """
        lasts = [n - 1] if last is None else [int(i) for i in last]
        c = len(lasts)
        s = self.meas_noise
        if len(s) == 1:
            return np.full(n + c, s[0])
        if len(s) == n:
            return np.array([*s, *(s[i] for i in lasts)])
        if len(s) == n + c:
            return np.array(s)
        what = "x_n'" if c == 1 else "each channel's y_i^(n_i)"
        raise ClgpError("meas-noise", f"needs 1, {n} (one per state) or {n + c} (and {what}) values, got {len(s)}")

    def noise_samples(self, K: int, n: int, last: Sequence[int] | None = None) -> np.ndarray:
        """K x (n + m) noise of [x, the channels' accelerations] per sample, from
        ``numpy.random.default_rng(seed)`` (m = 1: [x, x_n']).

        Parameters
        ----------
        K : int
            Number of samples.
        n : int
            Plant order.
        last : sequence of int, optional
            As :meth:`noise_std`.

        Returns
        -------
        numpy.ndarray
            Shape (K, n + m): standard normal draws times :meth:`noise_std` column-wise.

        Raises
        ------
        ClgpError
            As :meth:`noise_std`.
        """
        std = self.noise_std(n, last)
        return np.random.default_rng(self.seed).standard_normal((K, std.size)) * std


def observer_matrices(omega: float, dt: float) -> tuple[np.ndarray, np.ndarray]:
    """Exact ZOH discretization (Ad, Bd) of the ESO ``z' = A_o z + B_o [x_n,meas; known]``.

    z = [xh, rh], ``A_o = [[-2 omega, 1], [-omega^2, 0]]``, ``B_o = [[2 omega, 1], [omega^2, 0]]``
    (``known`` = w^T phi + g u, the modelled part of x_n'); Ad = e^(A_o dt),
    Bd = int_0^dt e^(A_o s) ds B_o, both from one matrix exponential.

    Parameters
    ----------
    omega : float
        Observer bandwidth in rad/s (both poles at -omega).
    dt : float
        Sample time in s.

    Returns
    -------
    Ad : numpy.ndarray
        2 x 2 state matrix.
    Bd : numpy.ndarray
        2 x 2 input matrix (columns: x_n,meas, known).
    """
    A = np.array([[-2 * omega, 1.0], [-omega**2, 0.0]])
    B = np.array([[2 * omega, 1.0], [omega**2, 0.0]])
    M = np.zeros((4, 4))
    M[:2, :2], M[:2, 2:] = A, B
    import scipy.linalg  # here, not at import: only the observer needs it (scipy costs 0.2 s to import)

    E = scipy.linalg.expm(M * dt)
    return E[:2, :2], E[:2, 2:]


def observer_step(z: ca.SX, xn_meas: ca.SX, known: ca.SX, omega: float, dt: float) -> ca.SX:
    """z_k = Ad z_(k-1) + Bd [x_n,meas,k; known_k]: the ESO over one sample.

    Parameters
    ----------
    z : casadi.SX
        Observer state [xh, rh] of the previous sample (2).
    xn_meas : casadi.SX
        Measured x_n at this sample.
    known : casadi.SX
        ``w_k^T phi(x_meas,k) + g(x_meas,k) u_(k-1)``: the modelled part of x_n' at this
        sample's measurement and weights, with the input held over the last interval.
    omega : float
        Observer bandwidth in rad/s.
    dt : float
        Sample time in s.

    Returns
    -------
    casadi.SX
        The next observer state z_k (2); z_k[1] is the residual estimate rh.
    """
    Ad, Bd = observer_matrices(omega, dt)
    return ca.DM(Ad) @ z + ca.DM(Bd) @ ca.vertcat(xn_meas, known)


def observer_function(omega: float, dt: float) -> ca.Function:
    """``accel_observer(z, xn_meas, known) -> (z_next, r_hat)``: one ESO sample (for code generation).

    ``known`` = w^T phi(x_meas) + g(x_meas) u_(k-1); the free-acceleration estimate is
    ``a_hat = w^T phi + r_hat``.

    Parameters
    ----------
    omega : float
        Observer bandwidth in rad/s.
    dt : float
        Sample time in s.

    Returns
    -------
    casadi.Function
        :func:`observer_step` as a function, with ``r_hat = z_next[1]``.
    """
    z, xn, known = ca.SX.sym("z", 2), ca.SX.sym("xn_meas"), ca.SX.sym("known")
    z_next = observer_step(z, xn, known, omega, dt)
    return ca.Function("accel_observer", [z, xn, known], [z_next, z_next[1]],
                       ["z", "xn_meas", "known"], ["z_next", "r_hat"])


def noise_boundary_layer(Pb: np.ndarray, sensors: SensorSettings, factor: float = 3.0) -> float:
    """Boundary-layer width ``delta = factor * sigma_s`` sized from the state noise.

    ``s = b^T P e`` sees the state noise n through ``(P b)^T n``, whose standard deviation is
    ``sigma_s = sqrt(sum_i (P b)_i^2 sigma_i^2)``; a layer a few sigma_s wide keeps
    ``sat(s / delta)`` from switching on noise (docs/theory.md, "Measurement noise").

    Parameters
    ----------
    Pb : numpy.ndarray
        The vector P b of the design (n).
    sensors : SensorSettings
        Supplies sigma_1 .. sigma_n (:meth:`SensorSettings.noise_std`).
    factor : float, optional
        Width in units of sigma_s (default 3).

    Returns
    -------
    float
        delta.

    Raises
    ------
    ClgpError
        ``delta`` when the sensors are noise-free (there is no noise level to size it from);
        ``boundary-layer factor`` when ``factor`` is not > 0; ``meas-noise`` as
        :meth:`SensorSettings.noise_std`.
    """
    pb = np.asarray(Pb, dtype=float).ravel()
    sigma = sensors.noise_std(pb.size)[: pb.size]
    sigma_s = float(np.sqrt(np.sum((pb * sigma) ** 2)))
    if sigma_s <= 0:
        raise ClgpError("delta", "auto sizes the boundary layer from the state noise: give --meas-noise > 0")
    return positive_scalar("boundary-layer factor", factor) * sigma_s
