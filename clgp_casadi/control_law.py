"""The feedback-linearizing tracking law, built once as CasADi expressions.

    u     = u_FBL + u_SFB + u_ref - u_GP - u_rob
    u_FBL = -w^T phi(x),  u_SFB = k e,  u_ref = r^(n)(t),  u_GP = mu(x),
    u_rob = -m sgn(b^T P e)                       e = x_ref(t) - x

With w~ = w - w* this gives ``e' = (A - b k) e + b (w~^T phi - d + u_GP + u_rob)``.
:class:`ControlLaw` holds the symbols and expressions; every Function (simulation
step, generated C, verification) is derived from them.
"""
from __future__ import annotations

from dataclasses import dataclass, field

import casadi as ca

from clgp_casadi.concurrent_learning import cl_update
from clgp_casadi.design import Design
from clgp_casadi.errors import positive_scalar
from clgp_casadi.plant import Plant
from clgp_casadi.reference import Reference
from clgp_casadi.robustness import RobustSettings, robust_term


@dataclass(frozen=True)
class LawSettings:
    """Settings of the adaptive law: Gamma = gamma I (paper: Gamma_W = 3) and the robust term."""

    gamma: float = 3.0
    robust: RobustSettings = field(default_factory=RobustSettings)

    def __post_init__(self) -> None:
        positive_scalar("gamma", self.gamma)


class ControlLaw:
    """Symbolic control law, CL update and Lyapunov function for one plant and design.

    Symbols: ``t``, ``x`` (n), ``w`` (m), ``u_gp``, ``m_rob`` (robust gain m),
    ``ZtZ`` (m x m), ``Zty`` (m).  Expressions: ``phi``, ``x_ref``, ``u_ref``, ``e``,
    ``s = b^T P e``, the terms of u, ``u``, ``w_dot`` and ``V = e^T P e``.
    """

    def __init__(self, plant: Plant, design: Design, reference: Reference,
                 settings: LawSettings = LawSettings()) -> None:
        n, m = plant.order, plant.m
        if design.n != n:
            raise ValueError(f"design is for order {design.n}, plant has order {n}")
        self.plant, self.design, self.reference, self.settings = plant, design, reference, settings
        self.n, self.m = n, m
        self.x = plant.x
        self.t = reference.t
        self.w = ca.SX.sym("w", m)
        self.u_gp = ca.SX.sym("u_gp")
        self.m_rob = ca.SX.sym("m_rob")
        self.ZtZ = ca.SX.sym("ZtZ", m, m)
        self.Zty = ca.SX.sym("Zty", m)
        ders = reference.derivatives(n)
        self.x_ref = ca.vertcat(*ders[:n])
        self.u_ref = ders[n]
        self.phi = plant.phi
        self.e = self.x_ref - self.x
        P = ca.DM(design.P)
        self.s = ca.dot(ca.DM(design.Pb), self.e)
        self.u_fbl = -ca.dot(self.w, self.phi)
        self.u_sfb = ca.dot(ca.DM(design.k), self.e)
        self.u_rob = robust_term(self.s, self.m_rob, settings.robust)
        self.u = self.u_fbl + self.u_sfb + self.u_ref - self.u_gp - self.u_rob
        self.w_dot = cl_update(self.phi, self.s, self.w, self.ZtZ, self.Zty, settings.gamma)
        self.V = ca.bilin(P, self.e, self.e)

    # -- Functions ---------------------------------------------------------------------
    def regressor_function(self) -> ca.Function:
        """``regressor(x) -> phi``."""
        return ca.Function("regressor", [self.x], [self.phi], ["x"], ["phi"])

    def fbl_function(self) -> ca.Function:
        """``fbl(x, w) -> u_fbl = -w^T phi(x)``."""
        return ca.Function("fbl", [self.x, self.w], [self.u_fbl], ["x", "w"], ["u_fbl"])

    def control_law_function(self) -> ca.Function:
        """``control_law(t, x, w, u_gp, m_rob) -> (u, u_fbl, u_sfb, u_ref, u_rob, e, s)``."""
        return ca.Function(
            "control_law",
            [self.t, self.x, self.w, self.u_gp, self.m_rob],
            [self.u, self.u_fbl, self.u_sfb, self.u_ref, self.u_rob, self.e, self.s],
            ["t", "x", "w", "u_gp", "m_rob"],
            ["u", "u_fbl", "u_sfb", "u_ref", "u_rob", "e", "s"],
        )

    def cl_update_function(self) -> ca.Function:
        """``cl_update(t, x, w, ZtZ, Zty) -> w_dot``."""
        return ca.Function(
            "cl_update", [self.t, self.x, self.w, self.ZtZ, self.Zty], [self.w_dot],
            ["t", "x", "w", "ZtZ", "Zty"], ["w_dot"],
        )

    def lyapunov_function(self) -> ca.Function:
        """``lyapunov(t, x) -> (V, e)``, V = e^T P e."""
        return ca.Function("lyapunov", [self.t, self.x], [self.V, self.e], ["t", "x"], ["V", "e"])

    def plant_rhs(self, x: ca.SX, u: ca.SX, t: ca.SX, dist_on: ca.SX) -> ca.SX:
        """True plant x' = A x + b (u + w*^T phi(x) + dist_on d(x, t)) (simulator only)."""
        f = ca.Function("f_true", [self.plant.x, self.plant.t],
                        [ca.dot(ca.DM(self.plant.w_star), self.plant.phi), self.plant.d])
        wphi, d = f(x, t)
        a = wphi + dist_on * d
        return ca.vertcat(x[1:], u + a) if self.n > 1 else u + a

    def free_acceleration(self, x: ca.SX, t: ca.SX, dist_on: ca.SX) -> ca.SX:
        """a = x_n' - u = w*^T phi(x) + d(x, t): the measured free acceleration (simulator)."""
        return self.plant_rhs(x, ca.SX(0), t, dist_on)[-1]


def error_dynamics(design: Design, e: ca.SX, residual: ca.SX) -> ca.SX:
    """e' = (A - b k) e + b r with r = w~^T phi - d + u_GP + u_rob."""
    return ca.DM(design.A_cl) @ e + ca.DM(design.b) * residual


def lyapunov_derivative(design: Design, e: ca.SX, residual: ca.SX) -> ca.SX:
    """V' = dV/de . e' = -e^T S e + 2 (b^T P e) r, derived symbolically from V = e^T P e."""
    V = ca.bilin(ca.DM(design.P), e, e)
    return ca.jtimes(V, e, error_dynamics(design, e, residual))


