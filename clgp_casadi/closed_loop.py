"""The closed loop, derived once: the true plant under the control law.

From the plant's right-hand side (:meth:`~clgp_casadi.plant.Plant.chain_rhs`) and the
law's u (:class:`~clgp_casadi.control_law.ControlLaw`), with the free acceleration
``a = x_n' - g u`` as a symbol,

    x' = A x + b (a + g u(t, x, w, u_GP, m_rob))
    e  = x_ref(t) - x,          e' = de/dt along x'      (total time derivative)
    r  = b^T (e' - A_cl e)                                (the residual, a scalar)
    V  = e^T P e,               V' = dV/dt along x'

by differentiation (``jacobian``/``jtimes``) and substitution only; nothing is retyped.
Two substitutions of ``a`` give the two uses:

* the truth, ``a = w*^T phi(x) + d`` (:meth:`ClosedLoop.truth`, with the disturbance
  value ``d`` a symbol): the continuous-time argument of docs/theory.md, verified
  pointwise in :mod:`clgp_casadi.verification.pointwise`;
* a measurement ``a = a_meas``: the V' the controller can evaluate from its own signals
  (:func:`clgp_casadi.codegen.controller.lyapunov_dot_function`); w* and d stay out.

For the paper's law, r works out to ``w~^T phi - d + u_GP + u_rob`` (``w~ = w - w*``),
and the off-chain part ``(I - b b^T)(e' - A_cl e)`` vanishes; tests check both against
independent numbers, and a perturbed law makes the verification fail.
"""
from __future__ import annotations

import casadi as ca

from clgp_casadi.control_law import ControlLaw
from clgp_casadi.robustness import robust_gain


class ClosedLoop:
    """Symbolic closed loop of one :class:`~clgp_casadi.control_law.ControlLaw` on its plant.

    Parameters
    ----------
    law : ControlLaw
        The law as the controller computes it; its ``plant`` supplies the right-hand side.

    Attributes
    ----------
    a : SX
        Symbol of the free acceleration ``a = x_n' - g u``.
    d : SX
        Symbol of the disturbance value acting on x_n' (used by :meth:`truth`).
    x_dot, e_dot : SX
        ``x' = A x + b (a + g u)`` and ``e' = de/dt`` along it.
    residual : SX
        ``r = b^T (e' - A_cl e)`` (one per channel).
    chain_defect : SX
        ``(I - b b^T)(e' - A_cl e)``, the part of the error dynamics off the input
        channel; zero for a feedback-linearizing law (n entries).
    V, V_dot : SX
        ``V = e^T P e`` and ``V' = dV/dt`` along the loop.
    m_measured : SX
        The robust gain ``m = (1 + rho) |a - w^T phi(x) - u_GP|`` the controller computes
        from the measured ``a`` (:func:`~clgp_casadi.robustness.robust_gain`).
    """

    def __init__(self, law: ControlLaw) -> None:
        self.law = law
        plant, des = law.plant, law.design
        nu = law.channels
        self.a, self.d = ca.SX.sym("a", nu), ca.SX.sym("d", nu)
        self.x_dot = plant.chain_rhs(law.x, law.u, self.a)
        self.e_dot = self.time_derivative(law.e)
        defect = self.e_dot - ca.DM(des.A_cl) @ law.e
        b = ca.DM(des.b)
        if nu == 1:
            self.residual = ca.dot(b, defect)
            self.chain_defect = defect - b * self.residual
        else:  # one residual per channel: r_i = b_i^T (e' - A_cl e)
            self.residual = ca.mtimes(b.T, defect)
            self.chain_defect = defect - ca.mtimes(b, self.residual)
        self.V = law.V
        self.V_dot = self.time_derivative(law.V)
        self.m_measured = robust_gain(self.a, law.w_phi, law.u_gp, law.settings.robust.rho)

    def time_derivative(self, expr: ca.SX) -> ca.SX:
        """``d expr/dt = d expr/dt|_ref + (d expr/dx) x'`` with w, u_GP, m_rob held.

        Parameters
        ----------
        expr : SX
            An expression of the law's ``t``, ``x`` (and reference symbols).

        Returns
        -------
        SX
            Its time derivative along the closed loop (in terms of the symbol ``a``).
        """
        law = self.law
        return law.reference.time_derivative(expr) + ca.jtimes(expr, law.x, self.x_dot)

    def truth(self, expr: ca.SX) -> ca.SX:
        """``expr`` with the true free acceleration ``a = w*^T phi(x) + d`` substituted.

        Parameters
        ----------
        expr : SX
            An expression of the loop's symbols (``a`` among them).

        Returns
        -------
        SX
            The same expression in ``t, x, w, u_gp, m_rob`` and the disturbance value ``d``
            (w* enters from the plant, which alone knows it).
        """
        law = self.law
        a_true = law.plant.free_acceleration(law.t, law.x, 0.0) + self.d
        return ca.substitute(expr, self.a, a_true)

    def function(self, name: str = "closed_loop") -> ca.Function:
        """``closed_loop(t, x, w, u_gp, m_rob, a) -> (x_dot, e_dot, residual, V, V_dot)``.

        Parameters
        ----------
        name : str
            The Function's name.

        Returns
        -------
        casadi.Function
            The loop in terms of the free acceleration ``a`` (no w*, no d).
        """
        law = self.law
        return ca.Function(name, [law.t, law.x, law.w, law.u_gp, law.m_rob, self.a],
                           [self.x_dot, self.e_dot, self.residual, self.V, self.V_dot],
                           ["t", "x", "w", "u_gp", "m_rob", "a"],
                           ["x_dot", "e_dot", "residual", "V", "V_dot"])
