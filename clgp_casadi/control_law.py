"""The feedback-linearizing tracking law, built once as CasADi expressions.

    u     = (u_FBL + u_SFB + u_ref - u_GP - u_rob) / g(x)      (g: the known input gain, default 1)
    u_FBL = -w^T phi(x),  u_SFB = k e,  u_ref = r^(n)(t),  u_GP = mu(x),
    u_rob = -m sgn(b^T P e)                       e = x_ref(t) - x

With channels (docs/theory.md section 9) every term is a vector, one entry per channel:
``u = G(x)^-1 (-phi^T w + K e + u_ref - u_GP - u_rob)``, ``s = (P b)^T e`` and
``w' = -Gamma (phi s + Z^T Z w - Z^T y)`` with phi the m x channels regressor.

:class:`ControlLaw` holds only what the controller knows (the regressor structure phi,
the design, the reference, the estimate w); the true plant (w*, d) is not in it.  The
closed loop, its error dynamics, residual and V' are derived from this u and the
plant's right-hand side in :mod:`clgp_casadi.closed_loop`; every Function (simulation
step, generated C, verification) comes from these expressions.
"""
from __future__ import annotations

from dataclasses import dataclass, field

import casadi as ca
import numpy as np

from clgp_casadi.concurrent_learning import CL_STEPS, CLStep, cl_update
from clgp_casadi.design import Design
from clgp_casadi.errors import ClgpError, check_types, positive_scalar
from clgp_casadi.plant import Plant
from clgp_casadi.reference import FreeReference, Reference
from clgp_casadi.robustness import RobustSettings, robust_term


@dataclass(frozen=True)
class LawSettings:
    """Settings of the adaptive law.

    gamma : Gamma = gamma I (paper: Gamma_W = 3).  robust : the robust term.
    cl_step : discretization of the CL update over a sample: ``"implicit"`` (default,
        backward Euler on the stack term, stable for every dt Gamma lambda_max(Z^T Z)) or
        ``"explicit"`` (the paper's Euler step, stable while dt Gamma lambda_max < 2).
    """

    gamma: float = 3.0
    robust: RobustSettings = field(default_factory=RobustSettings)
    cl_step: CLStep = "implicit"

    def __post_init__(self) -> None:
        positive_scalar("gamma", self.gamma)
        check_types(robust=(self.robust, RobustSettings))
        if self.cl_step not in CL_STEPS:
            raise ClgpError("cl_step", f"must be one of {', '.join(CL_STEPS)}, got {self.cl_step!r}")


class ControlLaw:
    """Symbolic control law, CL update and Lyapunov function for one plant and design.

    From ``plant`` it uses only what the controller knows: the order n, the regressor
    phi(x), the known input gain g(x) and the name.  ``reference`` is a :class:`~clgp_casadi.reference.Reference`
    or, for verification, a :class:`~clgp_casadi.reference.FreeReference`.

    Symbols: ``t``, ``x`` (n), ``w`` (m), ``u_gp``, ``m_rob`` (robust gain m),
    ``ZtZ`` (m x m), ``Zty`` (m).  Expressions: ``phi``, ``x_ref``, ``u_ref``, ``e``,
    ``s = b^T P e``, ``w_phi = w^T phi`` (one per channel; the observer, the robust gain and
    the GP target use it too), the terms of u (``u_fbl = -w_phi``), ``v`` (their sum, the
    demanded g u), ``u = v / g(x)``, ``w_dot`` and ``V = e^T P e``.
    """

    def __init__(self, plant: Plant, design: Design, reference: Reference | FreeReference,
                 settings: LawSettings = LawSettings()) -> None:
        n, m, nu = plant.n, plant.m, plant.channels
        if design.n != n or design.orders != plant.orders:
            raise ValueError(f"design is for order {design.orders}, plant has order {plant.orders}")
        if reference.channels != nu:
            raise ClgpError("reference", f"needs one formula per channel ({nu}, separated by ';'), got "
                            f"{reference.channels}: {reference.label!r}")
        self.plant, self.design, self.reference, self.settings = plant, design, reference, settings
        self.n, self.m, self.channels = n, m, nu
        self.x = plant.x
        self.t = reference.t
        self.w = ca.SX.sym("w", m)
        self.u_gp, self.m_rob = ca.SX.sym("u_gp", nu), ca.SX.sym("m_rob", nu)
        self.ZtZ = ca.SX.sym("ZtZ", m, m)
        self.Zty = ca.SX.sym("Zty", m)
        self.x_ref, self.u_ref = reference.targets(plant.orders)
        self.phi = plant.phi
        self.e = self.x_ref - self.x
        P = ca.DM(design.P)
        if nu == 1:
            self.s = ca.dot(ca.DM(design.Pb), self.e)
            self.w_phi = ca.dot(self.w, self.phi)
            self.u_sfb = ca.dot(ca.DM(design.k), self.e)
        else:  # per channel: s_i = b_i^T P e, w^T phi_i, u_SFB,i = k_i^T e_i
            self.s = ca.mtimes(ca.DM(design.Pb).T, self.e)
            self.w_phi = ca.mtimes(self.phi.T, self.w)
            self.u_sfb = ca.mtimes(ca.DM(design.K), self.e)
        self.u_fbl = -self.w_phi
        self.u_rob = robust_term(self.s, self.m_rob, settings.robust)
        # v: the acceleration the law asks for; the known input gain turns it into u (g u = v)
        self.v = self.u_fbl + self.u_sfb + self.u_ref - self.u_gp - self.u_rob
        if not plant.has_input_gain:
            self.u = self.v
        elif nu == 1:
            self.u = self.v / plant.gain(self.x)
        else:
            self.u = ca.solve(plant.gain(self.x), self.v)  # u = G(x)^-1 v
        self.w_dot = cl_update(self.phi, self.s, self.w, self.ZtZ, self.Zty, settings.gamma)
        self.V = ca.bilin(P, self.e, self.e)
        #: V_i = e_i^T P_i e_i per channel (their sum is V; V itself for one channel)
        self.V_channels = self.V if nu == 1 else ca.vertcat(*[
            ca.bilin(ca.DM(d.P), self.e[i0:i0 + d.n], self.e[i0:i0 + d.n])
            for d, i0 in zip(design.channel_designs, np.cumsum((0,) + design.orders[:-1]))])

    # -- Functions ---------------------------------------------------------------------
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
