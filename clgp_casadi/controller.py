"""The sampled controller: one fused step of law, GP compensator and CL update.

At sample k (period dt, zero-order hold):

    u_GP,k = mu(x_k)                                 (GP posterior mean, fixed window N)
    u_k    = -w_k^T phi(x_k) + k e_k + r^(n)(t_k) - u_GP,k - u_rob,k
    w_k+1  = w_k + learn * (cl_step(w_k) - w_k)      (CL update over the sample)
    m_k+1  = (1 + rho) |a_k - w_k^T phi(x_k) - u_GP,k|   (robust gain from the measured a_k)

a_k = x_n'(t_k) - u_(k-1) is the measured free acceleration (it does not depend on u).
The CL step (:func:`~clgp_casadi.concurrent_learning.cl_step`) is the implicit (default)
or the paper's explicit discretization of the law; its stack matrix ``cl_M`` is an input,
recomputed only when the history stack changes by ``cl_matrix(ZtZ) -> cl_M``.
The simulator and code generation (``{plant}_step``) build on these expressions; the
step returns m_k+1 itself, so one call per sample evaluates the GP sum once.
"""
from __future__ import annotations

import casadi as ca

from clgp_casadi.concurrent_learning import cl_step, cl_step_matrix
from clgp_casadi.control_law import ControlLaw
from clgp_casadi.gp.kernel import gp_mean_expression
from clgp_casadi.robustness import robust_gain

STEP_INPUTS = ["t", "x", "w", "cl_M", "Zty", "learn", "m_rob", "X_gp", "alpha_gp", "ell_gp", "sf2_gp", "a_meas"]
STEP_OUTPUTS = ["u", "w_next", "u_gp", "u_rob", "s", "V", "m_next"]


class ControllerSymbols:
    """Symbols and expressions of one controller step for a window of N GP points."""

    def __init__(self, law: ControlLaw, dt: float, N: int) -> None:
        n = law.n
        self.law, self.dt, self.N = law, dt, N
        self.learn = ca.SX.sym("learn")
        self.X_gp = ca.SX.sym("X_gp", N, n)
        self.alpha_gp = ca.SX.sym("alpha_gp", N)
        self.ell_gp = ca.SX.sym("ell_gp", n)
        self.sf2_gp = ca.SX.sym("sf2_gp")
        self.a_meas = ca.SX.sym("a_meas")
        mu = gp_mean_expression(law.x, self.X_gp, self.alpha_gp, self.ell_gp, self.sf2_gp)
        sub = lambda expr: ca.substitute(expr, law.u_gp, mu)  # noqa: E731
        self.u_gp = mu
        self.u = sub(law.u)
        self.u_rob = law.u_rob
        method = law.settings.cl_step
        self.cl_M_expr = cl_step_matrix(law.w_dot, law.w, dt, method)
        self.cl_M = ca.SX.sym("cl_M", law.m, law.m)
        self.w_next = law.w + self.learn * (cl_step(law.w_dot, law.w, self.cl_M, dt, method) - law.w)
        self.w_phi = ca.dot(law.w, law.phi)
        self.m_next = robust_gain(self.a_meas, self.w_phi, mu, law.settings.robust.rho)
        self.inputs = [law.t, law.x, law.w, self.cl_M, law.Zty, self.learn, law.m_rob,
                       self.X_gp, self.alpha_gp, self.ell_gp, self.sf2_gp]

    def step_function(self, name: str = "step") -> ca.Function:
        """``step(t, x, w, cl_M, Zty, learn, m_rob, X_gp, alpha_gp, ell_gp, sf2_gp, a_meas)
        -> (u, w_next, u_gp, u_rob, s, V, m_next)``; ``m_next`` is the ``m_rob`` of the next sample."""
        law = self.law
        return ca.Function(name, [*self.inputs, self.a_meas],
                           [self.u, self.w_next, self.u_gp, self.u_rob, law.s, law.V, self.m_next],
                           STEP_INPUTS, STEP_OUTPUTS)

    def cl_matrix_function(self, name: str = "cl_matrix") -> ca.Function:
        """``cl_matrix(ZtZ) -> cl_M``: the step's stack matrix, evaluated when the stack changes.

        implicit: ``(I + dt Gamma Z^T Z)^-1``; explicit: ``-Gamma Z^T Z``.
        """
        return ca.Function(name, [self.law.ZtZ], [self.cl_M_expr], ["ZtZ"], ["cl_M"])

    def robust_gain_function(self, name: str = "robust_gain") -> ca.Function:
        """``robust_gain(a_meas, x, w, X_gp, alpha_gp, ell_gp, sf2_gp) -> m``."""
        return ca.Function(
            name, [self.a_meas, self.law.x, self.law.w, self.X_gp, self.alpha_gp, self.ell_gp, self.sf2_gp],
            [self.m_next], ["a_meas", "x", "w", "X_gp", "alpha_gp", "ell_gp", "sf2_gp"], ["m"],
        )
