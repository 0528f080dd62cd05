"""Collect the controller's Functions for code generation, every one derived from the one symbolic
:class:`~clgp_casadi.control_law.ControlLaw` (the first of codegen's two steps; the second, emitting
them into C, is :func:`clgp_casadi.codegen.controller.generate_controller`).
"""
from __future__ import annotations

import casadi as ca

from clgp_casadi.actuator import ActuatorSettings
from clgp_casadi.closed_loop import ClosedLoop
from clgp_casadi.control_law import ControlLaw
from clgp_casadi.controller import ControllerSymbols, plug_compensator
from clgp_casadi.gp.kernel import gp_mean_function
from clgp_casadi.runtime.functions import runtime_functions
from clgp_casadi.sensing import SensorSettings

#: Exported components, in the order they are emitted: ``{plant}_{component}``.
COMPONENTS: tuple[str, ...] = ("regressor", "control_law", "cl_update", "cl_matrix", "gp_mean",
                               "lyapunov_dot", "robust_gain", "step", "step_record", "gp_kernel",
                               "gp_mean_block", "gp_kernel_grad")
#: Emitted after them without an x_n' sensor (``accel="estimated"``): observer + integral CL.
SENSE_COMPONENTS: tuple[str, ...] = ("sense", "sense_init")
#: Emitted after them with actuator limits (``--u-max``, ``--rate-max``, ``--delay``).
ACTUATOR_COMPONENTS: tuple[str, ...] = ("actuator", "gate")
#: Components whose Jacobian ``jac_{plant}_{component}`` is emitted too, so the function
#: loaded with ``ca.external`` can be differentiated (sign/fabs-switched ones are not).
JACOBIAN_COMPONENTS: tuple[str, ...] = ("regressor", "control_law", "gp_mean")

# -- the controller: collect -------------------------------------------------------------
def _renamed(f: ca.Function, name: str) -> ca.Function:
    """The same SX expression graph under a new Function name."""
    args = f.sx_in()
    return ca.Function(name, args, f.call(args), f.name_in(), f.name_out())


def _cse(f: ca.Function) -> ca.Function:
    """``f`` after CasADi's common-subexpression elimination (``ca.cse``): the same values,
    each repeated node once (e.g. sin(t) of r and of r'' = -A sin(t))."""
    args = f.sx_in()
    return ca.Function(f.name(), args, ca.cse(f.call(args)), f.name_in(), f.name_out())


def lyapunov_dot_function(law: ControlLaw, name: str = "lyapunov_dot") -> ca.Function:
    """``lyapunov_dot(t, x, w, a_meas, u_gp, m_rob) -> (V, V_dot, r)``, from the closed loop.

    :class:`~clgp_casadi.closed_loop.ClosedLoop` derives, with the measured free
    acceleration ``a_meas = x_n' - g u`` in place of the plant's,

        V = e^T P e,   V' = dV/dt along x' = A x + b (a_meas + g u),   r = b^T (e' - A_cl e),

    which for the paper's law is ``r = w^T phi(x) - a_meas + u_GP + u_rob(t, x, m_rob)``.
    With a measured (or simulated) ``a_meas`` this is the actual V' at the sample; ``m_rob``
    is the robust gain in force (the ``m_rob`` input of ``step``).  No w* or d enters.

    Parameters
    ----------
    law : ControlLaw
        The law whose loop is differentiated.
    name : str
        Name of the Function (``{plant}_lyapunov_dot`` when exported).

    Returns
    -------
    casadi.Function
    """
    loop = ClosedLoop(law)
    return ca.Function(name, [law.t, law.x, law.w, loop.a, law.u_gp, law.m_rob],
                       [loop.V, loop.V_dot, loop.residual],
                       ["t", "x", "w", "a_meas", "u_gp", "m_rob"], ["V", "V_dot", "r"])


def controller_functions(law: ControlLaw, dt: float, gp_points: int,
                         compensator: ca.Function | None = None,
                         runtime_reference: bool = False) -> dict[str, ca.Function]:
    """The exported Functions ``{plant}_{component}`` for :data:`COMPONENTS`, by component.

    All are built from ``law`` (and :class:`~clgp_casadi.controller.ControllerSymbols`
    for the fused step with a GP window of ``gp_points`` points); nothing is re-typed.
    With ``compensator`` (a Function ``x -> u_gp``), ``step`` and ``robust_gain`` take
    u_GP = C(x) instead of the window inputs, and ``gp_mean`` is not exported.

    Parameters
    ----------
    law : ControlLaw
    dt : float
        Sample time of the CL step in ``step`` and ``cl_matrix``.
    gp_points : int
        N, the GP window size (unused with ``compensator``).
    compensator : casadi.Function, optional
        The u_GP slot (see :func:`~clgp_casadi.gp.compensator.compensator_function`).

    Returns
    -------
    dict of str to casadi.Function
    """
    p = law.plant.name
    out = {
        "regressor": law.plant.regressor_function(),
        "control_law": _renamed(law.control_law_function(), f"{p}_control_law"),
        "cl_update": _renamed(law.cl_update_function(), f"{p}_cl_update"),
    }
    if compensator is None:
        ctrl = ControllerSymbols(law, dt, gp_points)
        out["gp_mean"] = gp_mean_function(law.n, gp_points, f"{p}_gp_mean")
        rt = runtime_functions(law, dt, SensorSettings(), ActuatorSettings(), runtime_reference)
        out.update({k: rt[k] for k in ("step_record", "gp_kernel", "gp_mean_block", "gp_kernel_grad")})
        step, gain = _cse(ctrl.step_function(f"{p}_step")), ctrl.robust_gain_function(f"{p}_robust_gain")
    else:
        ctrl = ControllerSymbols(law, dt, 1, window=False)
        step = plug_compensator(ctrl.step_function(f"{p}_step"), compensator)
        gain = plug_compensator(ctrl.robust_gain_function(f"{p}_robust_gain"), compensator)
    out["cl_matrix"] = ctrl.cl_matrix_function(f"{p}_cl_matrix")
    out["lyapunov_dot"] = lyapunov_dot_function(law, f"{p}_lyapunov_dot")
    out["robust_gain"] = gain
    out["step"] = step
    return out


# -- the controller: emit ----------------------------------------------------------------
