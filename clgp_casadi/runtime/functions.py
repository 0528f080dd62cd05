"""The CasADi Functions the C runtime calls, every one derived from the one symbolic law.

:func:`runtime_functions` collects, for one law and its sensing/actuator structure:

- ``{p}_step_record``: the fused controller step with the u_GP slot as an input, returning
  also phi(x_k), w_k^T phi(x_k) and the law's terms u_FBL, u_SFB, u_ref (the log);
- ``{p}_gp_mean_block``: the GP mean mu(x) = sf2 sum_j alpha_j exp(sum_i c_i (x_i - X_ji)^2)
  over a block of :data:`GP_MEAN_BLOCK` window points (``gp_mean_function(..., transposed=True)``,
  the form with c and sf2 formed once); the runtime loops over the published window's blocks, so the code
  stays one block long for any N, and each block is straight-line code with no call per point;
- ``{p}_cl_matrix``: ZtZ -> cl_M of the CL step;
- ``{p}_gp_kernel`` and ``{p}_gp_kernel_grad``: the SE kernel and its gradient in the
  log-hyperparameters (the marginal-likelihood gradient of the refit);
- without an x_n' sensor ``{p}_sense`` / ``{p}_sense_init`` (observer + integral CL), with
  actuator limits ``{p}_actuator`` / ``{p}_gate``;

and :func:`plant_functions` the true plant of the closed loop (``{p}_plant_step``, RK4 with
u held; ``{p}_measure``, the measured free acceleration; ``{p}_reference``).
"""
from __future__ import annotations

import casadi as ca

from clgp_casadi.actuator import ActuatorSettings, actuator_functions
from clgp_casadi.control_law import ControlLaw
from clgp_casadi.controller import STEP_OUTPUTS, ControllerSymbols
from clgp_casadi.errors import ClgpError
from clgp_casadi.gp.kernel import gp_mean_function, se_kernel, se_kernel_function
from clgp_casadi.integral_cl import IntegralCLState, integral_cl_step
from clgp_casadi.integration import rk4
from clgp_casadi.reference import FreeReference, Reference
from clgp_casadi.sampling import samples
from clgp_casadi.sensing import SensorSettings, observer_step

#: Window points per call of ``{p}_gp_mean_block`` (``CLGP_GP_BLOCK``). Of 4, 8, 16 and 32, tried on
#: the paper plant (n = 2) and the 8-state chain at N = 100, 8 was the fastest or within the noise of
#: it, and it keeps the generated block small for any n.
GP_MEAN_BLOCK = 8

#: Outputs of ``{p}_step_record``, in order.
RECORD_OUTPUTS: tuple[str, ...] = (*STEP_OUTPUTS, "phi", "w_phi", "u_fbl", "u_sfb", "u_ref", "x_ref")


def step_record_function(cl: ControlLaw, dt: float, name: str, runtime_reference: bool = False) -> ca.Function:
    """``step_record(t, x, w, cl_M, Zty, learn, m_rob, u_gp_in, a_meas) -> RECORD_OUTPUTS``.

    The sampled law of :class:`~clgp_casadi.controller.ControllerSymbols` with the u_GP slot
    as an input, after common-subexpression elimination (``ca.cse``): ``u_k = u_FBL + u_SFB +
    u_ref - u_GP - u_rob``, ``w_k+1 = w_k + learn (cl_step(w_k) - w_k)``, ``m_k+1 = (1 + rho)
    |a_k - w_k^T phi(x_k) - u_GP|``. With ``runtime_reference`` the first input is ``r_ref =
    [r, r', ..., r^(n)]`` at the sample instead of ``t`` (the law built on a
    :class:`~clgp_casadi.reference.FreeReference`).

    Parameters
    ----------
    cl : ControlLaw
        The symbolic law.
    dt : float
        Sample time of the CL step [s].
    name : str
        Name of the Function.
    runtime_reference : bool, optional
        Take ``r_ref`` at run time instead of ``t`` (default False).

    Returns
    -------
    casadi.Function
        The step, outputs :data:`RECORD_OUTPUTS`.
    """
    first_name = "t"
    if runtime_reference:
        free = FreeReference(cl.plant.orders)
        cl = ControlLaw(cl.plant, cl.design, free, cl.settings)
        first_name = "r_ref"
    ctrl = ControllerSymbols(cl, dt, 1, window=False)
    # with channels: V per channel (V_i = e_i^T P_i e_i) and phi as the channels x m matrix Phi
    outs = ca.cse([ctrl.u, ctrl.w_next, ctrl.u_gp, ctrl.u_rob, cl.s, cl.V_channels, ctrl.m_next,
                   cl.phi if cl.channels == 1 else cl.phi.T, ctrl.w_phi, cl.u_fbl, cl.u_sfb, cl.u_ref, cl.x_ref])
    first = free.xi if runtime_reference else ctrl.inputs[0]
    return ca.Function(name, [first, *ctrl.inputs[1:], ctrl.a_meas], [ca.densify(o) for o in outs],
                       [first_name, *ctrl.input_names[1:], "a_meas"], list(RECORD_OUTPUTS))


def kernel_gradient_function(n: int, name: str) -> ca.Function:
    """``kernel_grad(d[n], ell[n], sf2) -> (k, dk/d[log_ell, log_sf2])``.

    k = se_kernel(d, 0, ell, sf2) for the difference d = x_a - x_b, and its CasADi gradient
    with respect to the log-hyperparameters theta = (log ell, log sf2) by the chain rule
    dk/dlog(v) = v dk/dv: the dK/dtheta of the marginal-likelihood gradient. The inputs are
    the hyperparameters themselves (one exp per kernel entry; the caller takes exp(theta)
    once per likelihood evaluation, not once per pair).

    Parameters
    ----------
    n : int
        Input dimension.
    name : str
        Name of the Function.

    Returns
    -------
    casadi.Function
        Inputs ``d``, ``ell``, ``sf2``; outputs ``k`` and ``dk_dtheta`` (n + 1).
    """
    d, ell, sf2 = ca.SX.sym("d", n), ca.SX.sym("ell", n), ca.SX.sym("sf2")
    k = se_kernel(d, ca.SX.zeros(n), ell, sf2)
    dk = ca.vertcat(ca.gradient(k, ell) * ell, ca.gradient(k, sf2) * sf2)
    return ca.Function(name, [d, ell, sf2], [k, dk], ["d", "ell", "sf2"], ["k", "dk_dtheta"])


def sense_functions(cl: ControlLaw, sensors: SensorSettings, dt: float) -> dict[str, ca.Function]:
    """Without an x_n' sensor (``accel="estimated"``): the observer and integral-CL state.

    ``{p}_sense(sense, x, w, u_prev) -> (sense_next, a, stack_phi, stack_y)``: one sample of
    the acceleration observer (:func:`~clgp_casadi.sensing.observer_step`; ``a = w^T phi +
    r_hat``) and of integral CL (:func:`~clgp_casadi.integral_cl.integral_cl_step`; the
    stack pair is the window average); ``{p}_sense_init(x0) -> sense0``, the state at k = 0.

    Parameters
    ----------
    cl : ControlLaw
        The symbolic control law.
    sensors : SensorSettings
        Observer bandwidth and integral-CL window.
    dt : float
        Sample time [s].

    Returns
    -------
    dict of str to casadi.Function
        Keys ``sense`` and ``sense_init``.
    """
    if cl.channels > 1:
        return _sense_functions_channels(cl, sensors, dt)
    p, n, m = cl.plant.name, cl.n, cl.m
    icl = IntegralCLState(m, samples(sensors.icl_window, dt))
    sense, u_prev, x0 = ca.SX.sym("sense", 2 + icl.size), ca.SX.sym("u_prev"), ca.SX.sym("x0", n)
    x, w, phi = cl.x, cl.w, cl.phi
    g = cl.plant.gain(x)
    w_phi = cl.w_phi
    z_next = observer_step(sense[:2], x[n - 1], w_phi + g * u_prev, sensors.observer_bandwidth, dt)
    icl_next, Z, y = integral_cl_step(sense[2:], phi, g, u_prev, x[n - 1], icl, dt)
    phi0 = ca.substitute(phi, x, x0)
    row = ca.vertcat(ca.SX.zeros(m + 1), x0[n - 1])
    init = ca.vertcat(x0[n - 1], 0.0, ca.SX.zeros(m + 1), phi0, 1.0, *([row] * icl.N))
    return {
        "sense": ca.Function(f"{p}_sense", [sense, x, w, u_prev],
                             [ca.vertcat(z_next, icl_next), w_phi + z_next[1], Z, y],
                             ["sense", "x", "w", "u_prev"], ["sense_next", "a", "stack_phi", "stack_y"]),
        "sense_init": ca.Function(f"{p}_sense_init", [x0], [init], ["x0"], ["sense0"]),
    }


def _sense_functions_channels(cl: ControlLaw, sensors: SensorSettings, dt: float) -> dict[str, ca.Function]:
    """:func:`sense_functions` of a multi-input law: one observer and one integral-CL block per channel.

    ``sense = [z_1, .., z_m, icl_1, .., icl_m]``: channel i's ESO on its last state y_i^(n_i-1)
    with the modelled part ``phi_i^T w + [G(x) u_(k-1)]_i``, ``a_i = phi_i^T w + r_hat_i``, and
    its integral-CL block on phi_i, the row i of G and y_i^(n_i-1); the stack pair is the
    channels x m matrix of the window averages of phi_i^T and their targets.
    """
    p, n, m, nu = cl.plant.name, cl.n, cl.m, cl.channels
    icl = IntegralCLState(m, samples(sensors.icl_window, dt), nu)
    sense, u_prev, x0 = ca.SX.sym("sense", 2 * nu + icl.size), ca.SX.sym("u_prev", nu), ca.SX.sym("x0", n)
    x, w, phi = cl.x, cl.w, cl.phi
    G = cl.plant.gain(x)
    w_phi = cl.w_phi
    Gu = ca.mtimes(G, u_prev)
    lasts = cl.plant.last_states
    z_next, icl_next, Zs, ys, a = [], [], [], [], []
    for i, L in enumerate(lasts):
        z_i = observer_step(sense[2 * i:2 * i + 2], x[L], w_phi[i] + Gu[i], sensors.observer_bandwidth, dt)
        block = sense[2 * nu + i * icl.block:2 * nu + (i + 1) * icl.block]
        nxt, Z, y = integral_cl_step(block, phi[:, i], G[i, :].T, u_prev, x[L], icl, dt)
        z_next.append(z_i)
        icl_next.append(nxt)
        Zs.append(Z)
        ys.append(y)
        a.append(w_phi[i] + z_i[1])
    phi0 = ca.substitute(phi, x, x0)
    G0 = ca.substitute(ca.SX(G), x, x0)
    init = [ca.vertcat(x0[L], 0.0) for L in lasts]
    for i, L in enumerate(lasts):
        row = ca.vertcat(ca.SX.zeros(m + 1), x0[L])
        init.append(ca.vertcat(ca.SX.zeros(m + 1), phi0[:, i], G0[i, :].T, *([row] * icl.N)))
    return {
        "sense": ca.Function(f"{p}_sense", [sense, x, w, u_prev],
                             [ca.vertcat(*z_next, *icl_next), ca.vertcat(*a), ca.densify(ca.horzcat(*Zs).T),
                              ca.vertcat(*ys)],
                             ["sense", "x", "w", "u_prev"], ["sense_next", "a", "stack_phi", "stack_y"]),
        "sense_init": ca.Function(f"{p}_sense_init", [x0], [ca.vertcat(*init)], ["x0"], ["sense0"]),
    }


def runtime_functions(cl: ControlLaw, dt: float, sensors: SensorSettings, actuator: ActuatorSettings,
                      runtime_reference: bool = False) -> dict[str, ca.Function]:
    """The Functions the learner (``clgp_learner.c``) calls, by component (module docstring).

    Parameters
    ----------
    cl : ControlLaw
        The symbolic control law.
    dt : float
        Sample time [s].
    sensors : SensorSettings
        Whether x_n' is measured (``accel``) and the observer/integral-CL settings.
    actuator : ActuatorSettings
        The device's limits (functions only when not ideal).
    runtime_reference : bool, optional
        The step takes ``r_ref`` instead of ``t`` (default False).

    Returns
    -------
    dict of str to casadi.Function
        ``step_record``, ``cl_matrix``, ``gp_kernel``, ``gp_mean_block``, ``gp_kernel_grad`` and, as the structure
        needs them, ``sense``, ``sense_init``, ``actuator``, ``gate``.
    """
    p, n = cl.plant.name, cl.n
    kern = se_kernel_function(n)
    out = {
        "step_record": step_record_function(cl, dt, f"{p}_step_record", runtime_reference),
        "cl_matrix": ControllerSymbols(cl, dt, 1, window=False).cl_matrix_function(f"{p}_cl_matrix"),
        "gp_kernel": ca.Function(f"{p}_gp_kernel", kern.sx_in(), kern.call(kern.sx_in()),
                                 kern.name_in(), kern.name_out()),
        "gp_mean_block": gp_mean_function(n, GP_MEAN_BLOCK, f"{p}_gp_mean_block", transposed=True),
        "gp_kernel_grad": kernel_gradient_function(n, f"{p}_gp_kernel_grad"),
    }
    if sensors.accel == "estimated":
        out.update(sense_functions(cl, sensors, dt))
    if not actuator.ideal:
        out.update(actuator_functions(actuator, dt, cl.m, p, cl.channels))
    return out


def plant_functions(cl: ControlLaw, dt: float, substeps: int = 1) -> dict[str, ca.Function]:
    """The true plant of the closed loop, by component.

    ``{p}_plant_step(x, u, t, d_scale) -> x_next`` (RK4 of ``x' = plant.rhs(t, x, u, d_scale)``
    with u held, ``substeps`` steps), ``{p}_measure(x, x_meas, u_prev, t, d_scale) -> a`` (the
    free acceleration a sensor of x_n' gives the controller: ``x_n'(t^-) - g(x_meas) u_prev =
    a(x) + (g(x) - g(x_meas)) u_prev``, before the sensor's noise) and ``{p}_reference(t) ->
    r_ref = [r, r', ..., r^(n)]``.

    Parameters
    ----------
    cl : ControlLaw
        The law; its plant and reference r(t) are used.
    dt : float
        Sample time [s].
    substeps : int, optional
        RK4 substeps per sample (default 1).

    Returns
    -------
    dict of str to casadi.Function
        ``plant_step``, ``measure`` and ``reference``.

    Raises
    ------
    ClgpError
        If the law's reference is not a :class:`~clgp_casadi.reference.Reference` (a free one).
    """
    p, plant, nu = cl.plant.name, cl.plant, cl.channels
    x, xm, t, ds = ca.SX.sym("x", cl.n), ca.SX.sym("x_meas", cl.n), ca.SX.sym("t"), ca.SX.sym("d_scale")
    u, u_prev = ca.SX.sym("u", nu), ca.SX.sym("u_prev", nu)
    f = ca.Function("plant", [t, x, u, ds], [plant.rhs(t, x, u, ds)])
    if not isinstance(cl.reference, Reference):
        raise ClgpError("reference", "the closed loop needs a reference r(t) (a Reference), not a free one")
    gain_error = plant.gain(x) - plant.gain(xm)
    a = plant.free_acceleration(t, x, ds) + (gain_error * u_prev if nu == 1 else ca.mtimes(gain_error, u_prev))
    return {
        "plant_step": ca.Function(f"{p}_plant_step", [x, u, t, ds], [rk4(f, t, x, u, dt, substeps, ds)],
                                  ["x", "u", "t", "d_scale"], ["x_next"]),
        "measure": ca.Function(f"{p}_measure", [x, xm, u_prev, t, ds], [ca.densify(a)],
                               ["x", "x_meas", "u_prev", "t", "d_scale"], ["a"]),
        "reference": ca.Function(f"{p}_reference", [t], [ca.densify(ca.substitute(
            cl.reference.stacked(plant.orders), cl.reference.t, t))], ["t"], ["r_ref"]),
    }
