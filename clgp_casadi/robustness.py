"""The robustness term of the tracking law (docs/theory.md section 6; the paper's robust term).

    u_rob = -m sgn(b^T P e)            (default)  or  -m sat(b^T P e / delta)
    m     = (1 + rho) |a - w^T phi(x) - u_GP|,     a = x_n'_meas - u

a, the measured free acceleration, does not depend on u, and
``a - w^T phi - u_GP = -(w~^T phi - d + u_GP)``, so m bounds the residual the term must
dominate without knowing w* or d.  What is proven (docs/theory.md): in continuous time,
with u acting continuously and m computed from the *current* a, the sign mode gives, for
V = e^T P e, ``V' <= -e^T S e + 2 |b^T P e| (|w~^T phi - d + u_GP| - m) <= -e^T S e < 0``
for e != 0 and rho > 0 (the boundary layer only outside |b^T P e| < delta).  The deployed
controller holds u over a sample and takes m from the previous sample's measurement, so
near e = 0 the bound can fail; how far it holds is measured, not proven, by
:mod:`clgp_casadi.verification.sampled_loop`.
"""
from __future__ import annotations

from dataclasses import dataclass

import casadi as ca

from clgp_casadi.choices import RobustMode, check_choice
from clgp_casadi.errors import ClgpError, positive_scalar, real_number


@dataclass(frozen=True)
class RobustSettings:
    """Robust term settings.

    rho : margin of the gain over the measured residual (paper: 0.01).
    mode : ``"sign"`` (the paper's sgn) or ``"boundary_layer"`` (sat(s / delta)).
    delta : boundary-layer width in units of b^T P e (only for ``"boundary_layer"``).
    """

    rho: float = 0.01
    mode: RobustMode = "sign"
    delta: float = 0.01

    def __post_init__(self) -> None:
        rho = real_number("rho", self.rho)
        if rho != rho or abs(rho) == float("inf"):
            raise ClgpError("rho", f"must be finite, got {rho}")
        if rho <= -1:
            raise ClgpError("rho", f"must be > -1 (gain (1 + rho) must be positive), got {rho}")
        check_choice("robust mode", self.mode, RobustMode)
        positive_scalar("delta", self.delta)


def robust_gain(a: ca.SX, w_phi: ca.SX, u_gp: ca.SX, rho: float) -> ca.SX:
    """m = (1 + rho) |a - w^T phi - u_GP| (``w_phi`` = w^T phi(x)).

    Parameters
    ----------
    a : SX
        The measured free acceleration a = x_n' - g u.
    w_phi : SX
        w^T phi(x).
    u_gp : SX
        The GP compensation.
    rho : float
        The margin (> -1).

    Returns
    -------
    SX
        m; ``a - w^T phi - u_GP = -(w~^T phi - d + u_GP)``, the residual the term dominates.
    """
    return (1.0 + rho) * ca.fabs(a - w_phi - u_gp)


def robust_term(s: ca.SX, m: ca.SX, settings: RobustSettings) -> ca.SX:
    """u_rob = -m sgn(s) or -m sat(s / delta), with s = b^T P e.

    Parameters
    ----------
    s : SX
        b^T P e.
    m : SX
        The robust gain.
    settings : RobustSettings
        Mode (sign or boundary layer) and delta.

    Returns
    -------
    SX
        u_rob (the law subtracts it: ``u = ... - u_rob``).
    """
    if settings.mode == "sign":
        return -m * ca.sign(s)
    return -m * ca.fmin(1.0, ca.fmax(-1.0, s / settings.delta))
