"""The actuator between the control law and the plant: delay, rate limit, saturation.

The law computes the command c_k; the actuator applies, held over [t_k, t_k + dt],

    v_k = c_(k-K)                                           (K samples of input delay)
    u_k = sat_U( u_(k-1) + sat_(R dt)(v_k - u_(k-1)) )      (rate limit R, then |u| <= U)

with sat_L(z) = min(L, max(-L, z)) for a number z and sat_L(NaN) = NaN: CasADi's fmin/fmax
return the other argument for a NaN (IEEE 754 minNum), which would turn a NaN command into
full actuation -L; the limits pass a NaN on instead, so the run's finiteness check sees it.
The actuator state ``[u_(k-1), c_(k-K), ..., c_(k-1)]``
(length K + 1) is carried by the fused simulation step, so the whole chain is one CasADi
expression (and C).  A sample is *saturated* when the applied u_k differs from the
delayed command v_k (by the magnitude or by the rate limit).

What the learning does with a saturated sample (see docs/theory.md, "Real sensors and
actuators"): the targets of the history stack and of the GP, and the robust gain, use the
*applied* u (the actuator model is known, so u_k is known exactly), so they stay exact; the
weight update is paused on saturated samples, because there the tracking error reflects the
actuator limit, not a model error, and the term -Gamma phi b^T P e would wind the weights up.
"""
from __future__ import annotations

from dataclasses import dataclass

import casadi as ca
import numpy as np

from clgp_casadi.errors import ClgpError, positive_scalar


@dataclass(frozen=True)
class ActuatorSettings:
    """Actuator limits: ``u_max`` (|u| <= U), ``rate_max`` (|u'| <= R), ``delay`` (K samples).

    ``None`` means no limit; the default is the paper's ideal actuator.
    """

    u_max: float | None = None
    rate_max: float | None = None
    delay: int = 0

    def __post_init__(self) -> None:
        if self.u_max is not None:
            positive_scalar("u-max", self.u_max)
        if self.rate_max is not None:
            positive_scalar("rate-max", self.rate_max)
        if isinstance(self.delay, bool) or not isinstance(self.delay, (int, np.integer)) or self.delay < 0:
            raise ClgpError("delay", f"must be an integer number of samples >= 0, got {self.delay!r}")

    @property
    def ideal(self) -> bool:
        """True when u is applied instantly and without limit (the paper's actuator)."""
        return self.u_max is None and self.rate_max is None and self.delay == 0

    @property
    def state_size(self) -> int:
        """Length K + 1 of the actuator state [u_(k-1), c_(k-K), ..., c_(k-1)]."""
        return int(self.delay) + 1


def nan_safe_sat(z: ca.SX, limit: ca.SX | float) -> ca.SX:
    """``sat_L(z) = min(L, max(-L, z))``, and NaN for a NaN ``z`` (never +-L).

    ``fmin``/``fmax`` drop a NaN argument, so the plain clamp maps NaN to -L.  Here
    ``|z| <= L ? z : L sign(z)``: a NaN fails the comparison and ``sign(NaN) = NaN``
    (CasADi's sign returns its argument when it is neither < 0 nor > 0), so the NaN
    passes; +-inf gives +-L as the clamp does.

    Parameters
    ----------
    z : casadi.SX
        The value to limit.
    limit : casadi.SX or float
        L > 0.

    Returns
    -------
    casadi.SX
        The clamped value, NaN where ``z`` is NaN.
    """
    return ca.if_else(ca.fabs(z) <= limit, z, limit * ca.sign(z))


def actuator_step(command: ca.SX, state: ca.SX, settings: ActuatorSettings, dt: float
                  ) -> tuple[ca.SX, ca.SX, ca.SX]:
    """Apply one command: ``(u_k, state_next, saturated)`` from c_k and the actuator state.

    ``u_k = sat_U(u_(k-1) + sat_(R dt)(c_(k-K) - u_(k-1)))``; ``state_next`` is
    ``[u_k, c_(k-K+1), ..., c_k]``; ``saturated`` is 1 where u_k != c_(k-K), else 0.

    Parameters
    ----------
    command : casadi.SX
        The law's command c_k (scalar).
    state : casadi.SX
        Actuator state ``[u_(k-1), c_(k-K), ..., c_(k-1)]``, length K + 1
        (``settings.state_size``).
    settings : ActuatorSettings
        Limits U (``u_max``), R (``rate_max``) and delay K (``delay``); a ``None`` limit is
        not applied.
    dt : float
        Sample time in s (the rate limit allows |u_k - u_(k-1)| <= R dt).

    Returns
    -------
    u : casadi.SX
        The applied input u_k.
    state_next : casadi.SX
        ``[u_k, c_(k-K+1), ..., c_k]`` (length K + 1).
    saturated : casadi.SX
        1 where u_k != c_(k-K) (magnitude or rate limit active), else 0.
    """
    K = int(settings.delay)
    u_prev = state[0]
    v = state[1] if K > 0 else command
    u = v
    if settings.rate_max is not None:
        step = float(settings.rate_max) * dt  # v itself when within reach (no rounding of u_prev + (v - u_prev))
        # a NaN v fails the comparison and sign(NaN) = NaN: u = u_prev + step * NaN = NaN
        u = ca.if_else(ca.fabs(v - u_prev) <= step, v, u_prev + step * ca.sign(v - u_prev))
    if settings.u_max is not None:
        u = nan_safe_sat(u, float(settings.u_max))
    queue = [state[i] for i in range(2, K + 1)] + ([command] if K > 0 else [])
    saturated = ca.if_else(u != v, 1, 0)
    return u, ca.vertcat(u, *queue), saturated


def gated_update(w: ca.SX, w_next: ca.SX, saturated: ca.SX) -> ca.SX:
    """The weight update paused on a saturated sample: ``w + (1 - saturated) (w_next - w)``.

    Parameters
    ----------
    w : casadi.SX
        Weights before the step (m).
    w_next : casadi.SX
        Weights after the ungated CL step (m).
    saturated : casadi.SX
        Saturation flag of the sample (0 or 1), from :func:`actuator_step`.

    Returns
    -------
    casadi.SX
        ``w_next`` on an unsaturated sample, ``w`` on a saturated one.
    """
    return w + (1 - saturated) * (w_next - w)


def actuator_functions(settings: ActuatorSettings, dt: float, m: int, prefix: str,
                       channels: int = 1) -> dict[str, ca.Function]:
    """The actuator of a generated controller that sends its command to a device with ``settings``.

    ``{prefix}_actuator(command, u_prev) -> (u, saturated)`` is :func:`actuator_step`
    without the delay (the rate limit and saturation applied to the command, u_prev = the
    last u sent); ``{prefix}_gate(w, w_next, saturated) -> w`` is :func:`gated_update`
    (m weights).  The delay K is the device's transport delay: the u sent at sample j acts
    at j + K, exactly as :func:`actuator_step` with delay K applies the command c_j (the
    limits are time-invariant maps, so limiting before the delay equals limiting after it,
    saturation flag included).

    Parameters
    ----------
    settings : ActuatorSettings
        The device's limits; only ``u_max`` and ``rate_max`` enter the functions.
    dt : float
        Sample time in s.
    m : int
        Number of weights of the gate function.
    prefix : str
        Prefix of the CasADi function names.
    channels : int, optional
        Inputs of the plant (default 1): the same limits act on each; the actuator's inputs and
        outputs are then one per channel, and the gate pauses CL when any channel is limited.

    Returns
    -------
    dict[str, casadi.Function]
        ``{"actuator": {prefix}_actuator, "gate": {prefix}_gate}``.
    """
    limits = ActuatorSettings(settings.u_max, settings.rate_max, 0)
    if channels > 1:  # the same limits on every channel's input; CL pauses when any of them is limited
        command, u_prev = ca.SX.sym("command", channels), ca.SX.sym("u_prev", channels)
        parts = [actuator_step(command[i], ca.vertcat(u_prev[i]), limits, dt) for i in range(channels)]
        u, saturated = ca.vertcat(*[p[0] for p in parts]), ca.vertcat(*[p[2] for p in parts])
        sat = ca.SX.sym("saturated", channels)
        any_sat = ca.if_else(ca.mmax(sat) != 0, 1, 0)
    else:
        command, u_prev = ca.SX.sym("command"), ca.SX.sym("u_prev")
        u, _, saturated = actuator_step(command, u_prev, limits, dt)
        sat = any_sat = ca.SX.sym("saturated")
    w, w_next = ca.SX.sym("w", m), ca.SX.sym("w_next", m)
    return {
        "actuator": ca.Function(f"{prefix}_actuator", [command, u_prev], [u, saturated],
                                ["command", "u_prev"], ["u", "saturated"]),
        "gate": ca.Function(f"{prefix}_gate", [w, w_next, sat], [gated_update(w, w_next, any_sat)],
                            ["w", "w_next", "saturated"], ["w_gated"]),
    }
