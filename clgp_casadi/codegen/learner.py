"""The online learner and the closed-loop simulation in C: the Functions and the files.

:func:`learner_functions` collects what the C learner (:mod:`clgp_casadi.codegen.learner_c`)
calls, all derived from the one symbolic law: the fused step with the regressor and
``w^T phi`` as extra outputs (for the stack and the GP target), the SE kernel and its
gradient in the log-hyperparameters (for the window and the refit). :func:`plant_functions`
collects the true plant for ``make sim``: one RK4 sample of ``x' = A x + b (u + w*^T phi(x)
+ d)`` (the simulator's own integrator), the measured free acceleration and the reference.
:func:`learner_files` writes ``clgp_learner_config.h``, ``clgp_learner.h/.c`` and
``{plant}_sim.c``.
"""
from __future__ import annotations

from dataclasses import dataclass

import casadi as ca
import numpy as np

from clgp_casadi.cases import Case
from clgp_casadi.codegen.learner_c import LEARNER_C, LEARNER_H
from clgp_casadi.concurrent_learning import StackSettings
from clgp_casadi.control_law import ControlLaw
from clgp_casadi.controller import STEP_OUTPUTS, ControllerSymbols
from clgp_casadi.errors import ClgpError
from clgp_casadi.gp.kernel import se_kernel, se_kernel_function
from clgp_casadi.gp.regression import GPSettings
from clgp_casadi.gp.schedule import GPSchedule
from clgp_casadi.integral_cl import IntegralCLState, integral_cl_step
from clgp_casadi.integration import rk4
from clgp_casadi.reference import FreeReference, Reference
from clgp_casadi.sensing import SensorSettings, observer_step
from clgp_casadi.simulation import SimulationSettings

#: Samples the step can queue for the learner before it drops one.
QUEUE = 64


def step_record_function(ctrl: ControllerSymbols, name: str, r_ref: ca.SX | None = None) -> ca.Function:
    """``step_record(<step inputs>) -> (<step outputs>, phi, w_phi)``: the fused step that also
    returns the regressor phi(x_k) (history stack) and w_k^T phi(x_k) (the GP target), after
    common-subexpression elimination (``ca.cse``).

    With ``r_ref`` (the ``xi`` of a law built on a :class:`~clgp_casadi.reference.FreeReference`),
    the first input is ``r_ref = [r, r', ..., r^(n)]`` at the sample instead of ``t``: the
    reference is a run-time input.

    Parameters
    ----------
    ctrl : ControllerSymbols
        The controller's symbols (law, step inputs and outputs).
    name : str
        Name of the Function.
    r_ref : SX, optional
        The free reference's symbol, n + 1 entries; None (default) keeps ``t`` as the first
        input.

    Returns
    -------
    casadi.Function
        Inputs: the step's (``t`` or ``r_ref`` first) and ``a_meas``; outputs:
        :data:`~clgp_casadi.controller.STEP_OUTPUTS`, ``phi`` and ``w_phi``.
    """
    law = ctrl.law
    outs = ca.cse([ctrl.u, ctrl.w_next, ctrl.u_gp, ctrl.u_rob, law.s, law.V, ctrl.m_next, law.phi, ctrl.w_phi])
    first, first_name = (ctrl.inputs[0], "t") if r_ref is None else (r_ref, "r_ref")
    return ca.Function(name, [first, *ctrl.inputs[1:], ctrl.a_meas], outs,
                       [first_name, *ctrl.input_names[1:], "a_meas"], [*STEP_OUTPUTS, "phi", "w_phi"])


def kernel_gradient_function(n: int, name: str) -> ca.Function:
    """``kernel_grad(d[n], log_ell[n], log_sf2) -> (k, dk/d[log_ell, log_sf2])``.

    k = se_kernel(d, 0, exp(log_ell), exp(log_sf2)) for the difference d = x_a - x_b, and
    its CasADi gradient: the dK/dtheta of the marginal-likelihood gradient.

    Parameters
    ----------
    n : int
        Input dimension.
    name : str
        Name of the Function.

    Returns
    -------
    casadi.Function
        Inputs ``d``, ``log_ell``, ``log_sf2``; outputs ``k`` and ``dk_dtheta`` (n + 1).
    """
    d, log_ell, log_sf2 = ca.SX.sym("d", n), ca.SX.sym("log_ell", n), ca.SX.sym("log_sf2")
    k = se_kernel(d, ca.SX.zeros(n), ca.exp(log_ell), ca.exp(log_sf2))
    return ca.Function(name, [d, log_ell, log_sf2], [k, ca.gradient(k, ca.vertcat(log_ell, log_sf2))],
                       ["d", "log_ell", "log_sf2"], ["k", "dk_dtheta"])


def learner_functions(law: ControlLaw, dt: float, gp_points: int,
                      runtime_reference: bool = False) -> dict[str, ca.Function]:
    """``{plant}_step_record``, ``{plant}_gp_kernel``, ``{plant}_gp_kernel_grad`` by component.

    (The learner also calls ``{plant}_cl_matrix`` when the stack changes.) With
    ``runtime_reference`` the step_record is built from the same law on a
    :class:`~clgp_casadi.reference.FreeReference` and takes ``r_ref`` instead of ``t``.

    Parameters
    ----------
    law : ControlLaw
        The symbolic control law.
    dt : float
        Sample time of the CL step [s].
    gp_points : int
        GP window size N of the step.
    runtime_reference : bool, optional
        Take ``r_ref`` at run time instead of ``t`` (default False).

    Returns
    -------
    dict of str to casadi.Function
        Keys ``step_record``, ``gp_kernel`` and ``gp_kernel_grad``.
    """
    p, n = law.plant.name, law.n
    if runtime_reference:
        free = FreeReference(n)
        free_law = ControlLaw(law.plant, law.design, free, law.settings)
        record = step_record_function(ControllerSymbols(free_law, dt, gp_points), f"{p}_step_record", free.xi)
    else:
        record = step_record_function(ControllerSymbols(law, dt, gp_points), f"{p}_step_record")
    kern = se_kernel_function(n)
    return {
        "step_record": record,
        "gp_kernel": ca.Function(f"{p}_gp_kernel", kern.sx_in(), kern.call(kern.sx_in()),
                                 kern.name_in(), kern.name_out()),
        "gp_kernel_grad": kernel_gradient_function(n, f"{p}_gp_kernel_grad"),
    }


def sense_functions(law: ControlLaw, sensors: SensorSettings, dt: float) -> dict[str, ca.Function]:
    """Without an x_n' sensor (``accel="estimated"``): the observer and integral-CL state.

    ``{p}_sense(sense, x, w, u_prev) -> (sense_next, a, stack_phi, stack_y)``: one sample of
    the acceleration observer (:func:`~clgp_casadi.sensing.observer_step`; ``a = w^T phi +
    r_hat``) and of integral CL (:func:`~clgp_casadi.integral_cl.integral_cl_step`; the
    stack pair is the window average), exactly as the simulator composes them; and
    ``{p}_sense_init(x0) -> sense0``, the state at k = 0.

    Parameters
    ----------
    law : ControlLaw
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
    p, n, m = law.plant.name, law.n, law.m
    icl = IntegralCLState(m, max(int(round(sensors.icl_window / dt)), 1))
    sense, u_prev, x0 = ca.SX.sym("sense", 2 + icl.size), ca.SX.sym("u_prev"), ca.SX.sym("x0", n)
    x, w, phi = law.x, law.w, law.phi
    g = law.plant.gain(x)
    w_phi = ca.dot(w, phi)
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


def plant_functions(law: ControlLaw, dt: float, substeps: int = 1) -> list[ca.Function]:
    """The true plant of the C simulation: ``{p}_plant_step(x, u, t, d_scale) -> x_next`` (RK4
    with u held), ``{p}_free_acceleration(x, t, d_scale) -> a`` and ``{p}_reference(t) -> r_ref`` (=
    [r, r', ..., r^(n)]: x_ref is its first n entries).

    Parameters
    ----------
    law : ControlLaw
        The law; its plant and reference r(t) are used.
    dt : float
        Sample time [s].
    substeps : int, optional
        RK4 substeps per sample (default 1).

    Returns
    -------
    list of casadi.Function
        ``[plant_step, free_acceleration, reference]``.

    Raises
    ------
    ClgpError
        If the law's reference is not a :class:`~clgp_casadi.reference.Reference` (a free one).
    """
    p = law.plant.name
    x, u, t, ds = ca.SX.sym("x", law.n), ca.SX.sym("u"), ca.SX.sym("t"), ca.SX.sym("d_scale")
    f = ca.Function("plant", [t, x, u, ds], [law.plant.rhs(t, x, u, ds)])
    if not isinstance(law.reference, Reference):
        raise ClgpError("reference", "the C simulation needs a reference r(t) (a Reference), not a free one")
    ref = law.reference.function(law.n)
    return [
        ca.Function(f"{p}_plant_step", [x, u, t, ds], [rk4(f, t, x, u, dt, substeps, ds)],
                    ["x", "u", "t", "d_scale"], ["x_next"]),
        ca.Function(f"{p}_free_acceleration", [x, t, ds], [law.plant.free_acceleration(t, x, ds)],
                    ["x", "t", "d_scale"], ["a"]),
        ca.Function(f"{p}_reference", [t], [ca.vertcat(*ref(t))], ["t"], ["r_ref"]),
    ]


@dataclass(frozen=True)
class LearnerSettings:
    """What the C learner compiles in: the case, stack, GP schedule and the refit.

    ``fixed_hyperparameters = (ell, sf2, sn2)`` replaces the refit by these fixed values
    (a budgeted online GP: each refit is one O(N^3) factorization, no optimizer).
    """

    case: Case
    settings: SimulationSettings
    refit_maxiter: int = 200
    fixed_hyperparameters: tuple[tuple[float, ...], float, float] | None = None
    runtime_reference: bool = False


def _c(v: float) -> str:
    return repr(float(v))


def _array(values: np.ndarray) -> str:
    return "{" + ", ".join(_c(v) for v in np.asarray(values, dtype=float).ravel()) + "}"


def config_header(law: ControlLaw, ls: LearnerSettings, gp_points: int, called: list[ca.Function]) -> str:
    """``clgp_learner_config.h``: sizes, compiled-in settings and the generated functions' names.

    Parameters
    ----------
    law : ControlLaw
        The symbolic control law (plant name, n, m, CL step).
    ls : LearnerSettings
        Case, simulation settings and refit options compiled in.
    gp_points : int
        GP window size N.
    called : list of casadi.Function
        The generated Functions the learner calls; ``CLGP_SZ_*`` is their largest work size.

    Returns
    -------
    str
        The header text.
    """
    p, n, m = law.plant.name, law.n, law.m
    s = ls.settings
    stack: StackSettings = s.stack
    sched: GPSchedule = s.gp
    dt = s.dt
    gps: GPSettings = sched.fit
    case = ls.case
    k_learn_end = s.index(s.learning_end) if case.learning else 0
    k_data = int(round(sched.data_start / dt))
    every = max(int(round(sched.sample_period / dt)), 1)
    k_comp = int(round(sched.compensate_start / dt))
    refit_every = max(int(round(sched.refit_period / dt)), 1)
    sz = {k: max(getattr(f, f"sz_{k.lower()}")() for f in called) for k in ("ARG", "RES", "IW", "W")}
    fixed = ls.fixed_hyperparameters
    sens, act = s.sensors, s.actuator
    estimated = sens.accel == "estimated"
    n_icl = max(int(round(sens.icl_window / dt)), 1)
    n_sense = 2 + IntegralCLState(m, n_icl).size if estimated else 0
    k_stack_from = n_icl if estimated else 0
    lines = [
        f"/* clgp_learner_config.h: the {p} learner's sizes and settings. Generated by clgp_casadi; do not edit. */",
        "#ifndef CLGP_LEARNER_CONFIG_H", "#define CLGP_LEARNER_CONFIG_H", "",
        f'#include "{p}_controller.h"', "",
        f"#define CLGP_NX {n}  /* state dimension n */",
        f"#define CLGP_NW {m}  /* regressor length m */",
        f"#define CLGP_NGP {gp_points}  /* GP window N */",
        f"#define CLGP_NSTACK {stack.capacity}  /* history-stack capacity p */",
        f"#define CLGP_QUEUE {QUEUE}  /* samples queued from clgp_step to clgp_learn */",
        f"#define CLGP_DT {_c(dt)}  /* sample time (s) */", "",
        f"/* case {case.name}: {case.description} */",
        f"#define CLGP_K_LEARN_END {k_learn_end}L  /* CL runs for samples k < this */",
        f"#define CLGP_ROBUST_ON {int(case.robust)}",
        f"#define CLGP_GP_ON {int(case.gp)}",
        f"#define CLGP_GP_SIGN {1.0 if sched.target == 'corrected' else -1.0!r}  /* GP target sign */",
        f"#define CLGP_EPS_REC {_c(stack.eps_rec)}  /* stack novelty threshold */",
        f"#define CLGP_K_GP_DATA {k_data}L  /* first GP data sample */",
        f"#define CLGP_GP_EVERY {every}L  /* samples between GP data points */",
        f"#define CLGP_K_GP_COMP {k_comp}L  /* first refit (compensation starts) */",
        f"#define CLGP_GP_REFIT_EVERY {refit_every}L  /* samples between refits */", "",
        "/* GP refit: bounds on the log-hyperparameters, jitter, projected-BFGS limits */",
        f"#define CLGP_LOG_ELL_LO {_c(np.log(gps.ell_bounds[0]))}",
        f"#define CLGP_LOG_ELL_HI {_c(np.log(gps.ell_bounds[1]))}",
        f"#define CLGP_LOG_SF2_LO {_c(np.log(gps.sf2_bounds[0]))}",
        f"#define CLGP_LOG_SF2_HI {_c(np.log(gps.sf2_bounds[1]))}",
        f"#define CLGP_LOG_SN2_LO {_c(np.log(gps.sn2_bounds[0]))}",
        f"#define CLGP_LOG_SN2_HI {_c(np.log(gps.sn2_bounds[1]))}",
        f"#define CLGP_GP_JITTER {_c(gps.jitter)}",
        f"#define CLGP_REFIT_MAXITER {int(ls.refit_maxiter)}",
        "#define CLGP_REFIT_GTOL 1e-5  /* projected-gradient max-norm (scipy L-BFGS-B's pgtol) */",
        "#define CLGP_REFIT_FTOL 2.220446049250313e-09  /* relative decrease (L-BFGS-B's factr 1e7) */",
        f"#define CLGP_FIXED_HYPER {int(fixed is not None)}",
        f"#define CLGP_RUNTIME_REFERENCE {int(ls.runtime_reference)}  /* 1: clgp_step takes r_ref[n + 1], not t */",
        f"#define CLGP_ACCEL_ESTIMATED {int(estimated)}  /* 1: no x_n' sensor: observer + integral CL */",
        f"#define CLGP_NSENSE {max(n_sense, 1)}  /* observer and integral-CL state */",
        f"#define CLGP_K_STACK_FROM {k_stack_from}L  /* integral CL: first valid stack pair */",
        f"#define CLGP_ACTUATED {int(not act.ideal)}  /* 1: clgp_step limits u, pauses CL if saturated */",
        f"#define CLGP_DELAY {int(act.delay)}  /* the actuator's transport delay, in samples */",
    ]
    if fixed is not None:
        ell = np.broadcast_to(np.asarray(fixed[0], dtype=float), (n,))
        lines += [f"#define CLGP_FIXED_ELL {_array(ell)}", f"#define CLGP_FIXED_SF2 {_c(fixed[1])}",
                  f"#define CLGP_FIXED_SN2 {_c(fixed[2])}"]
    lines += [
        "", "/* the generated functions (every one from the CasADi expressions) */",
        f"#define CLGP_STEP_RECORD {p}_step_record",
        f"#define CLGP_CL_MATRIX {p}_cl_matrix  /* ZtZ -> cl_M of the {law.settings.cl_step} CL step */",
        f"#define CLGP_KERNEL {p}_gp_kernel",
        f"#define CLGP_KERNEL_GRAD {p}_gp_kernel_grad",
        f"#define CLGP_SENSE {p}_sense" if estimated else "",
        f"#define CLGP_SENSE_INIT {p}_sense_init" if estimated else "",
        f"#define CLGP_ACTUATOR {p}_actuator  /* (command, u_prev) -> (u, saturated) */" if not act.ideal else "",
        f"#define CLGP_GATE {p}_gate  /* (w, w_next, saturated) -> w_next: CL paused when saturated */"
        if not act.ideal else "",
        "/* work sizes: the largest over the functions above (at least 1) */",
    ]
    lines += [f"#define CLGP_SZ_{k} {max(v, 1)}" for k, v in sz.items()]
    lines += ["", "#endif /* CLGP_LEARNER_CONFIG_H */", ""]
    return "\n".join(lines)


def sim_main(law: ControlLaw, ls: LearnerSettings, w0: np.ndarray, plant_fns: list[ca.Function]) -> str:
    """``{plant}_sim.c``: the closed loop of case ``ls.case`` in C; prints the simulate JSON keys.

    Parameters
    ----------
    law : ControlLaw
        The symbolic control law.
    ls : LearnerSettings
        Case and simulation settings (x0, disturbance start, horizon).
    w0 : ndarray
        Initial weights w(0), shape (m,).
    plant_fns : list of casadi.Function
        The plant Functions of :func:`plant_functions`.

    Returns
    -------
    str
        The C source.
    """
    p, n = law.plant.name, law.n
    s = ls.settings
    case = ls.case
    x0 = np.zeros(n) if s.x0 is None else np.asarray(s.x0, dtype=float)
    k_dist = s.index(s.disturbance_start) if case.disturbance else -1
    bounds = [0.0, s.disturbance_start, s.gp.compensate_start, max(s.T, s.gp.compensate_start, 30.0)]
    labels = [f"{a:g}-{b:g}" for a, b in zip(bounds[:-1], bounds[1:])]
    sz = {k: max(max(getattr(f, f"sz_{k.lower()}")() for f in plant_fns), 1) for k in ("arg", "res", "iw", "w")}
    return f"""\
/* {p}_sim.c: case {case.name} of the method on the {p} plant, entirely in C.
 * Generated by clgp_casadi; build with `make sim`, run ./{p}_sim [--T seconds].
 * Plant: one RK4 step per sample of the generated {p}_plant_step (the simulator's own
 * integrator, from the same symbolic Plant); controller: clgp_step, learner: clgp_learn
 * called after every sample (no learning latency, as in Python's simulate).
 * stdout: the JSON keys avg_tracking_error_pct, phase_tracking_error_pct, w_final (and the
 * stack and GP counts). Exit status: 0 ok, 1 the learner failed, 2 bad arguments,
 * 3 the loop diverged. */
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "clgp_learner.h"
#include "{p}_plant.h"

static clgp_controller ctl; /* static (its size is printed as controller_bytes), no malloc */
static const double w0[CLGP_NW] = {_array(w0)};
static const double x0[CLGP_NX] = {_array(x0)};
static const double phase_lo[3] = {_array(np.array(bounds[:3]))};
static const double phase_hi[3] = {_array(np.array(bounds[1:]))};
static const char *phase_label[3] = {{"{labels[0]}", "{labels[1]}", "{labels[2]}"}};
#if CLGP_DELAY > 0
static double u_sent[CLGP_DELAY]; /* the actuator's transport delay: u sent, not yet acting (0 before t = 0) */
#endif

static double call1(int (*f)(const casadi_real **, casadi_real **, casadi_int *, casadi_real *, int),
                    const double *a0, const double *a1, const double *a2, const double *a3, double *out) {{
  /* work sizes: the largest of the plant functions' sz_arg, sz_res, sz_iw, sz_w */
  const casadi_real *arg[{max(sz['arg'], 4)}];
  casadi_real *res[{sz['res']}];
  static casadi_int iw[{sz['iw']}];
  static casadi_real w[{sz['w']}];
  arg[0] = a0;
  arg[1] = a1;
  arg[2] = a2;
  arg[3] = a3;
  res[0] = out;
  f(arg, res, iw, w, 0);
  return out[0];
}}

int main(int argc, char **argv) {{
  double T = {_c(s.T)}, dt = CLGP_DT, d_scale = {_c(s.disturbance_scale)}, bound = {_c(s.divergence_bound)};
  double x[CLGP_NX], xn[CLGP_NX], xref[CLGP_NX + 1], t, u, a, ds, amp = 0.0, t_end;
  double e_all = 0.0, e_ph[3] = {{0.0, 0.0, 0.0}};
  long K, k, k_dist = {k_dist}L, n_ph[3] = {{0, 0, 0}};
  int i, ph, rc;
  if (argc == 3 && strcmp(argv[1], "--T") == 0) {{
    char *end;
    T = strtod(argv[2], &end);
    if (*end != '\\0' || !(T >= dt) || !(T < 1e9)) {{
      fprintf(stderr, "{p}_sim: error: --T must be a number >= dt = %g, got %s\\n", dt, argv[2]);
      return 2;
    }}
  }} else if (argc != 1) {{
    fprintf(stderr, "usage: %s [--T seconds]\\n", argv[0]);
    return 2;
  }}
  K = (long)floor(T / dt + 0.5);
  t_end = (double)K * dt;
  clgp_init(&ctl, w0, x0);
  memcpy(x, x0, sizeof(x));
  for (k = 0; k <= K; ++k) {{
    t = (double)k * dt;
    call1({p}_reference, &t, 0, 0, 0, xref);
    if (fabs(xref[0]) > amp) amp = fabs(xref[0]);
    e_all += fabs(xref[0] - x[0]);
    for (ph = 0; ph < 3; ++ph)
      if (t >= phase_lo[ph] - 1e-12 && (ph < 2 ? t < phase_hi[ph] - 1e-12 : t <= phase_hi[ph] + 1e-12)) {{
        e_ph[ph] += fabs(xref[0] - x[0]);
        n_ph[ph] += 1;
      }}
    if (k == K) break;
    ds = (k_dist >= 0 && k >= k_dist) ? d_scale : 0.0;
    call1({p}_free_acceleration, x, &t, &ds, 0, &a);
    rc = clgp_step(&ctl, {"xref" if ls.runtime_reference else "t"}, x, a, &u);
    if (rc) {{
      fprintf(stderr, "{p}_sim: error: the step returned %d at t = %g\\n", rc, t);
      return 1;
    }}
#if CLGP_DELAY > 0
    {{ /* the plant side's delay: the u sent at sample k acts from k + CLGP_DELAY */
      double u_now = u_sent[k % CLGP_DELAY];
      u_sent[k % CLGP_DELAY] = u;
      u = u_now;
    }}
#endif
    call1({p}_plant_step, x, &u, &t, &ds, xn);
    memcpy(x, xn, sizeof(x));
    rc = clgp_learn(&ctl);
    if (rc) {{
      fprintf(stderr, "{p}_sim: error: %s at t = %g\\n", rc == -2 ? "the GP refit needs >= 2 window points"
              : "the GP refit failed (non-finite kernel matrix)", t);
      return 1;
    }}
    for (i = 0; i < CLGP_NX; ++i)
      if (!(fabs(x[i]) <= bound)) {{
        fprintf(stderr, "{p}_sim: error: diverged at t = %g s (|x_%d| > %g)\\n", t + dt, i + 1, bound);
        return 3;
      }}
  }}
  if (amp == 0.0) amp = 1.0;
  printf("{{\\"plant\\": \\"{p}\\", \\"case\\": \\"{case.name}\\", \\"T\\": %.17g,\\n", t_end);
  printf(" \\"avg_tracking_error_pct\\": %.17g,\\n \\"phase_tracking_error_pct\\": {{", 100.0 * e_all / (K + 1) / amp);
  for (ph = 0; ph < 3; ++ph) {{
    printf("%s\\"%s\\": ", ph ? ", " : "", phase_label[ph]);
    if (n_ph[ph] > 0 && phase_lo[ph] < t_end) printf("%.17g", 100.0 * e_ph[ph] / n_ph[ph] / amp);
    else printf("null");
  }}
  printf("}},\\n \\"w_final\\": [");
  for (i = 0; i < CLGP_NW; ++i) printf("%s%.17g", i ? ", " : "", ctl.w[i]);
  printf("],\\n \\"stack\\": {{\\"size\\": %d, \\"lambda_min\\": %.17g, \\"recorded\\": %ld, \\"replaced\\": %ld}},\\n",
         ctl.stack.size, clgp_stack_lambda_min(&ctl.stack), ctl.stack.recorded, ctl.stack.replaced);
  printf(" \\"gp\\": {{\\"fits\\": %ld, \\"window_updates\\": %ld, \\"likelihood_evaluations\\": %ld, "
         "\\"iterations\\": %ld, \\"window_size\\": %d}},\\n", ctl.fits, ctl.updates, ctl.evaluations,
         ctl.iterations, ctl.win.size);
  printf(" \\"saturated_fraction\\": %.17g,\\n", (double)ctl.saturated / (double)K);
  printf(" \\"dropped_samples\\": %ld, \\"controller_bytes\\": %lu}}\\n", ctl.dropped,
         (unsigned long)sizeof(ctl));
  return 0;
}}
"""


def learner_texts(law: ControlLaw, ls: LearnerSettings, gp_points: int, called: list[ca.Function],
                  w0: np.ndarray, plant_fns: list[ca.Function]) -> dict[str, str]:
    """The learner's and the simulation's C files by name.

    Parameters
    ----------
    law : ControlLaw
        The symbolic control law.
    ls : LearnerSettings
        What the learner compiles in.
    gp_points : int
        GP window size N.
    called : list of casadi.Function
        The generated Functions the learner calls (see :func:`config_header`).
    w0 : ndarray
        Initial weights w(0), shape (m,).
    plant_fns : list of casadi.Function
        The plant Functions of :func:`plant_functions`.

    Returns
    -------
    dict of str to str
        ``clgp_learner_config.h``, ``clgp_learner.h``, ``clgp_learner.c`` and
        ``{plant}_sim.c`` to their text.
    """
    return {
        "clgp_learner_config.h": config_header(law, ls, gp_points, called),
        "clgp_learner.h": LEARNER_H,
        "clgp_learner.c": LEARNER_C,
        f"{law.plant.name}_sim.c": sim_main(law, ls, w0, plant_fns),
    }
