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

from collections.abc import Callable

import casadi as ca

from clgp_casadi.concurrent_learning import cl_step, cl_step_matrix
from clgp_casadi.control_law import ControlLaw
from clgp_casadi.gp.kernel import gp_mean_expression
from clgp_casadi.robustness import robust_gain

STEP_OUTPUTS = ["u", "w_next", "u_gp", "u_rob", "s", "V", "m_next"]


class ControllerSymbols:
    """Symbols and expressions of one controller step.

    The u_GP slot is either the online GP's window of N points (``window=True``, inputs
    ``X_gp, alpha_gp, ell_gp, sf2_gp``: u_GP = mu(x); with channels one window per channel on
    the same X, alpha N x channels, ell n x channels, sf2 per channel) or, for a compensator given as a
    Function, an input ``u_gp_in`` (``window=False``; :func:`plug_compensator` then
    replaces it by ``C(x)``).
    """

    def __init__(self, law: ControlLaw, dt: float, N: int, *, window: bool = True) -> None:
        n, nu = law.n, law.channels
        self.law, self.dt, self.N = law, dt, N
        self.learn = ca.SX.sym("learn")
        self.a_meas = ca.SX.sym("a_meas", nu)
        if window and nu > 1:  # one window per channel on the same inputs X: alpha, ell and sf2 per channel
            self.X_gp = ca.SX.sym("X_gp", N, n)
            self.alpha_gp = ca.SX.sym("alpha_gp", N, nu)
            self.ell_gp = ca.SX.sym("ell_gp", n, nu)
            self.sf2_gp = ca.SX.sym("sf2_gp", nu)
            mu = ca.vertcat(*[gp_mean_expression(law.x, self.X_gp, self.alpha_gp[:, i], self.ell_gp[:, i],
                                                 self.sf2_gp[i]) for i in range(nu)])
            self.slot_inputs = [self.X_gp, self.alpha_gp, self.ell_gp, self.sf2_gp]
            self.slot_names = ["X_gp", "alpha_gp", "ell_gp", "sf2_gp"]
        elif window:
            self.X_gp = ca.SX.sym("X_gp", N, n)
            self.alpha_gp = ca.SX.sym("alpha_gp", N)
            self.ell_gp = ca.SX.sym("ell_gp", n)
            self.sf2_gp = ca.SX.sym("sf2_gp")
            mu = gp_mean_expression(law.x, self.X_gp, self.alpha_gp, self.ell_gp, self.sf2_gp)
            self.slot_inputs = [self.X_gp, self.alpha_gp, self.ell_gp, self.sf2_gp]
            self.slot_names = ["X_gp", "alpha_gp", "ell_gp", "sf2_gp"]
        else:
            mu = law.u_gp
            self.slot_inputs, self.slot_names = [law.u_gp], ["u_gp_in"]
        self.u_gp = mu
        self.u = ca.substitute(law.u, law.u_gp, mu)
        self.u_rob = law.u_rob
        method = law.settings.cl_step
        self.cl_M_expr = cl_step_matrix(law.w_dot, law.w, dt, method)
        self.cl_M = ca.SX.sym("cl_M", law.m, law.m)
        self.w_next = law.w + self.learn * (cl_step(law.w_dot, law.w, self.cl_M, dt, method) - law.w)
        self.w_phi = law.w_phi
        self.m_next = robust_gain(self.a_meas, self.w_phi, mu, law.settings.robust.rho)
        self.inputs = [law.t, law.x, law.w, self.cl_M, law.Zty, self.learn, law.m_rob, *self.slot_inputs]
        self.input_names = ["t", "x", "w", "cl_M", "Zty", "learn", "m_rob", *self.slot_names]

    def step_function(self, name: str = "step") -> ca.Function:
        """``step(t, x, w, cl_M, Zty, learn, m_rob, <slot>, a_meas) -> (u, w_next, u_gp, u_rob, s, V, m_next)``.

        ``m_next`` is the ``m_rob`` of the next sample, ``<slot>`` is ``X_gp, alpha_gp, ell_gp,
        sf2_gp`` or ``u_gp_in``. It evaluates the sampled law of the module docstring:
        ``u_k = -w_k^T phi(x_k) + k e_k + r^(n)(t_k) - u_GP,k - u_rob,k``,
        ``w_k+1 = w_k + learn (cl_step(w_k) - w_k)`` and
        ``m_k+1 = (1 + rho) |a_k - w_k^T phi(x_k) - u_GP,k|``.

        Parameters
        ----------
        name : str, optional
            Name of the CasADi function (default ``"step"``).

        Returns
        -------
        casadi.Function
            The fused step, with named inputs and the outputs of ``STEP_OUTPUTS``.
        """
        law = self.law
        return ca.Function(name, [*self.inputs, self.a_meas],
                           [self.u, self.w_next, self.u_gp, self.u_rob, law.s, law.V, self.m_next],
                           [*self.input_names, "a_meas"], STEP_OUTPUTS)

    def cl_matrix_function(self, name: str = "cl_matrix") -> ca.Function:
        """``cl_matrix(ZtZ) -> cl_M``: the step's stack matrix, evaluated when the stack changes.

        implicit: ``(I + dt Gamma Z^T Z)^-1``; explicit: ``-Gamma Z^T Z``.

        Parameters
        ----------
        name : str, optional
            Name of the CasADi function (default ``"cl_matrix"``).

        Returns
        -------
        casadi.Function
            ZtZ (m x m) -> cl_M (m x m).
        """
        return ca.Function(name, [self.law.ZtZ], [self.cl_M_expr], ["ZtZ"], ["cl_M"])

    def robust_gain_function(self, name: str = "robust_gain") -> ca.Function:
        """``robust_gain(a_meas, x, w, <slot>) -> m``: ``m = (1 + rho) |a_meas - w^T phi(x) - u_GP(x)|``.

        Parameters
        ----------
        name : str, optional
            Name of the CasADi function (default ``"robust_gain"``).

        Returns
        -------
        casadi.Function
            The robust gain of the next sample (:func:`~clgp_casadi.robustness.robust_gain`).
        """
        return ca.Function(
            name, [self.a_meas, self.law.x, self.law.w, *self.slot_inputs],
            [self.m_next], ["a_meas", "x", "w", *self.slot_names], ["m"],
        )


def plug_compensator(f: ca.Function, compensator: ca.Function, *, gate: bool = False,
                     state: Callable[[dict[str, ca.MX]], ca.MX] | None = None) -> ca.Function:
    """``f`` with its input ``u_gp_in`` replaced by ``compensator(x)`` (an MX Function).

    Parameters
    ----------
    f : casadi.Function
        Has inputs named ``x`` and ``u_gp_in`` (a step built with ``window=False``).
    compensator : casadi.Function
        ``x[n] -> u_gp`` (any kind: SX, MX, ``ca.external``, a Callback).
    gate : bool
        If True, ``u_gp = compensator(x)`` if ``gp_on`` else 0 (short-circuit: C is not
        evaluated while off), with a new input ``gp_on`` in the place of ``u_gp`` (the
        simulator switches the slot on at the schedule's start).
    state : callable, optional
        The compensator's argument from ``f``'s inputs by name (default: input ``x``; the
        simulator passes the measured state ``x + noise``).

    Returns
    -------
    casadi.Function
        Same name, outputs and input order, ``u_gp_in`` removed (or replaced by ``gp_on``).
    """
    names = list(f.name_in())
    mx = [ca.MX.sym(nm, f.sparsity_in(i)) for i, nm in enumerate(names)]
    i_u = names.index("u_gp_in")
    x = state(dict(zip(names, mx))) if state is not None else mx[names.index("x")]
    u_gp = compensator(ca.reshape(x, compensator.size_in(0)))
    if gate:
        mx[i_u] = ca.MX.sym("gp_on")
        names[i_u] = "gp_on"
        u_gp = ca.if_else(mx[i_u] != 0, u_gp, 0, True)
    args = list(mx)
    args[i_u] = u_gp
    keep = [i for i in range(len(names)) if gate or i != i_u]
    return ca.Function(f.name(), [mx[i] for i in keep], f.call(args), [names[i] for i in keep], f.name_out())
