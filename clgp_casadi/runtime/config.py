"""The runtime's settings: one typed schedule, the ``clgp_config`` values and the config header.

:class:`Schedule` turns a case and the run settings into sample indices once (when learning
ends, the disturbance starts, the GP collects data, compensates and refits); everything that
needs a sample index reads it from there. :func:`config_values` gives the fields of the C
struct ``clgp_config`` (``clgp_learner.h``): the binding fills the struct with them and
:func:`config_header` compiles them into a generated project as ``CLGP_DEFAULT_CONFIG``,
with the sizes and the names of the generated functions.
"""
from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass

import casadi as ca
import numpy as np

from clgp_casadi.cases import Case
from clgp_casadi.errors import ClgpError
from clgp_casadi.sampling import samples

#: Samples the step can queue for the learner before it drops one.
QUEUE = 64
#: Projected-BFGS limits of a refit: iterations per start, projected-gradient max-norm (scipy
#: L-BFGS-B's pgtol) and relative decrease of -LML (L-BFGS-B's factr = 1e7).
REFIT_MAXITER, REFIT_GTOL, REFIT_FTOL = 200, 1e-5, 2.220446049250313e-09
#: The fields of ``clgp_config`` in declaration order: (name, C type); ``fixed_ell`` has n entries.
CONFIG_FIELDS: tuple[tuple[str, str], ...] = (
    ("k_learn_end", "long"), ("k_stack_from", "long"), ("k_gp_data", "long"), ("gp_every", "long"),
    ("k_gp_comp", "long"), ("gp_refit_every", "long"), ("refit_maxiter", "long"),
    ("robust_on", "int"), ("gp_on", "int"), ("fixed_hyper", "int"), ("warm_start", "int"), ("safe_command", "int"),
    ("gp_sign", "double"), ("eps_rec", "double"),
    ("log_ell_lo", "double"), ("log_ell_hi", "double"), ("log_sf2_lo", "double"), ("log_sf2_hi", "double"),
    ("log_sn2_lo", "double"), ("log_sn2_hi", "double"), ("gp_jitter", "double"), ("refit_gtol", "double"),
    ("refit_ftol", "double"), ("fixed_ell", "double[n]"), ("fixed_sf2", "double"), ("fixed_sn2", "double"),
)


@dataclass(frozen=True)
class Schedule:
    """The sample indices of one run (t_k = k dt), built once from the case and the settings.

    ``K`` samples; CL for k < ``k_learn_end`` (0: no learning) and stack pairs from
    ``k_stack_from`` (integral CL: one window); the disturbance from ``k_dist`` (-1: never);
    GP data every ``gp_every`` from ``k_gp_data``, compensation and refits every
    ``gp_refit_every`` from ``k_gp_comp`` (refits at the samples k + 1 on that grid).
    """

    K: int
    dt: float
    k_learn_end: int
    k_stack_from: int
    k_dist: int
    k_gp_data: int
    gp_every: int
    k_gp_comp: int
    gp_refit_every: int

    @classmethod
    def of(cls, case: Case, settings: object) -> Schedule:
        """The schedule of ``case`` under ``settings`` (a :class:`~clgp_casadi.simulation.SimulationSettings`).

        Parameters
        ----------
        case : Case
            Which parts run (learning, disturbance).
        settings : SimulationSettings
            T, dt, learning_end, disturbance_start, the GP schedule and the sensors.

        Returns
        -------
        Schedule
            ``index(t) = round(t / dt)``; periods are :func:`~clgp_casadi.runtime.functions.samples`.
        """
        s = settings
        dt = float(s.dt)  # type: ignore[attr-defined]
        K = int(round(s.T / dt))  # type: ignore[attr-defined]
        gp = s.gp  # type: ignore[attr-defined]
        sens = s.sensors  # type: ignore[attr-defined]
        return cls(
            K=K, dt=dt,
            k_learn_end=int(round(s.learning_end / dt)) if case.learning else 0,  # type: ignore[attr-defined]
            k_stack_from=samples(sens.icl_window, dt) if sens.accel == "estimated" else 0,
            k_dist=int(round(s.disturbance_start / dt)) if case.disturbance else -1,  # type: ignore[attr-defined]
            k_gp_data=int(round(gp.data_start / dt)), gp_every=samples(gp.sample_period, dt),
            k_gp_comp=int(round(gp.compensate_start / dt)), gp_refit_every=samples(gp.refit_period, dt),
        )


def config_values(case: Case, settings: object, n: int, *, safe_command: int = 0,
                  warm_start: bool = True) -> dict[str, float | int | list]:
    """The fields of ``clgp_config`` for ``case`` under ``settings`` (names of :data:`CONFIG_FIELDS`).

    Parameters
    ----------
    case : Case
        The case (robust term, GP).
    settings : SimulationSettings
        The run settings (stack, GP schedule and fit settings).
    n : int
        State dimension (length of ``fixed_ell``).
    safe_command : int, optional
        0 hold the last finite u on a fault (default), 1 command zero.
    warm_start : bool, optional
        Refits after the first start from the last fit's hyperparameters (default True);
        False runs the two data-derived starts at every refit.

    Returns
    -------
    dict
        Field name to value.

    Raises
    ------
    ClgpError
        For GP fit settings the runtime's refit does not implement (``isotropic``,
        ``n_restarts > 0``), naming the setting.
    """
    sch = Schedule.of(case, settings)
    gps = settings.gp.fit  # type: ignore[attr-defined]
    if gps.isotropic:
        raise ClgpError("gp fit isotropic", "the online GP's refit (the C runtime) fits ARD length scales only; "
                        "use isotropic=False")
    if gps.n_restarts:
        raise ClgpError("gp fit n_restarts", "the online GP's refit runs the two data-derived starts only; "
                        "use n_restarts=0")
    fixed = not gps.optimize
    ell = np.broadcast_to(np.asarray(gps.ell if fixed else 1.0, dtype=float), (n,))
    return {
        "k_learn_end": sch.k_learn_end, "k_stack_from": sch.k_stack_from, "k_gp_data": sch.k_gp_data,
        "gp_every": sch.gp_every, "k_gp_comp": sch.k_gp_comp, "gp_refit_every": sch.gp_refit_every,
        "refit_maxiter": REFIT_MAXITER, "robust_on": int(case.robust), "gp_on": int(case.gp),
        "fixed_hyper": int(fixed), "warm_start": int(warm_start), "safe_command": int(safe_command),
        "gp_sign": 1.0 if settings.gp.target == "corrected" else -1.0,  # type: ignore[attr-defined]
        "eps_rec": float(settings.stack.eps_rec),  # type: ignore[attr-defined]
        "log_ell_lo": float(np.log(gps.ell_bounds[0])), "log_ell_hi": float(np.log(gps.ell_bounds[1])),
        "log_sf2_lo": float(np.log(gps.sf2_bounds[0])), "log_sf2_hi": float(np.log(gps.sf2_bounds[1])),
        "log_sn2_lo": float(np.log(gps.sn2_bounds[0])), "log_sn2_hi": float(np.log(gps.sn2_bounds[1])),
        "gp_jitter": float(gps.jitter), "refit_gtol": REFIT_GTOL, "refit_ftol": REFIT_FTOL,
        "fixed_ell": [float(v) for v in ell], "fixed_sf2": float(gps.sf2) if fixed else 1.0,
        "fixed_sn2": float(gps.sn2) if fixed else 1.0,
    }


def _c(v: float) -> str:
    return repr(float(v))


def _initializer(values: Mapping[str, float | int | list]) -> str:
    parts = []
    for name, ctype in CONFIG_FIELDS:
        v = values[name]
        if isinstance(v, list):
            parts.append("{" + ", ".join(_c(e) for e in v) + "}")
        elif ctype == "long":
            parts.append(f"{int(v)}L")
        elif ctype == "int":
            parts.append(str(int(v)))
        else:
            parts.append(_c(float(v)))
    return "{" + ", ".join(parts) + "}"


@dataclass(frozen=True)
class Structure:
    """What the runtime is compiled for: sizes, the sensing/actuator structure and the names.

    ``functions`` are the generated Functions by component (``step_record``, ``cl_matrix``,
    ...); ``sim_functions`` those of the closed loop (``plant_step``, ``measure``, ``reference``),
    empty when the project has no simulation; ``real`` the C type of every number
    (``clgp_real`` of ``clgp_real.h`` and ``casadi_real``: double, or float); ``nu`` the
    channels (inputs) of a square multi-input plant and ``orders`` their relative degrees
    n_i (sum n; empty: one channel of order n).
    """

    prefix: str
    n: int
    m: int
    gp_points: int
    stack_capacity: int
    dt: float
    accel_estimated: bool
    icl_samples: int
    actuated: bool
    delay: int
    runtime_reference: bool
    functions: Mapping[str, ca.Function]
    sim_functions: Mapping[str, ca.Function]
    real: str = "double"
    nu: int = 1
    orders: tuple[int, ...] = ()


def channels_of(functions: Mapping[str, ca.Function], order: int | Sequence[int]) -> tuple[int, tuple[int, ...]]:
    """The channels of a law: nu = len(u_k) of its generated step and the channels' orders.

    Parameters
    ----------
    functions : mapping of str to casadi.Function
        The generated Functions (``step_record``'s first output is u, one entry per channel).
    order : int or sequence of int
        The plant's order (an int: one channel) or the channels' relative degrees n_i.

    Returns
    -------
    tuple of int and tuple of int
        ``nu`` and the orders n_i (empty when they do not name nu channels: one of order n).
    """
    nu = int(functions["step_record"].numel_out(0))
    orders = tuple(int(o) for o in np.atleast_1d(np.asarray(order, dtype=int)))
    return nu, orders if len(orders) == nu else ()


def sense_size(st: Structure) -> int:
    """Length of the observer and integral-CL state (0 with an x_n' sensor): the generated
    ``sense_init``'s output, so the header and the binding's layout cannot disagree with it.

    Parameters
    ----------
    st : Structure
        The runtime's structure.

    Returns
    -------
    int
        ``CLGP_NSENSE`` before its floor of 1.
    """
    return int(st.functions["sense_init"].numel_out(0)) if st.accel_estimated else 0


def _work_sizes(fns: Sequence[ca.Function]) -> dict[str, int]:
    return {k: max([getattr(f, f"sz_{k.lower()}")() for f in fns] + [1]) for k in ("ARG", "RES", "IW", "W")}


@dataclass(frozen=True)
class SimValues:
    """The compiled-in closed loop of a generated project's ``make sim`` (``CLGP_SIM_*``).

    ``K`` samples, initial state ``x0`` and weights ``w0``, the disturbance ``d_scale`` from
    sample ``k_dist`` (-1: never), the divergence ``bound``, the three phases ``(t0, t1)`` of
    the tracking metrics and the plant's and case's names.
    """

    K: int
    x0: tuple[float, ...]
    w0: tuple[float, ...]
    d_scale: float
    k_dist: int
    bound: float
    phases: tuple[tuple[float, float], ...]
    plant: str
    case: str


def _sim_lines(v: SimValues) -> list[str]:
    def arr(values: Sequence[float]) -> str:
        return "{" + ", ".join(_c(e) for e in values) + "}"
    labels = ", ".join(f'"{a:g}-{b:g}"' for a, b in v.phases)
    return ["", "/* the compiled-in run of make sim (clgp_sim_main.c) */",
            f"#define CLGP_SIM_K {int(v.K)}L", f"#define CLGP_SIM_X0 {arr(v.x0)}", f"#define CLGP_SIM_W0 {arr(v.w0)}",
            f"#define CLGP_SIM_D_SCALE {_c(v.d_scale)}", f"#define CLGP_SIM_K_DIST {int(v.k_dist)}L",
            f"#define CLGP_SIM_BOUND {_c(v.bound)}", f"#define CLGP_SIM_PHASE_LO {arr([a for a, _ in v.phases])}",
            f"#define CLGP_SIM_PHASE_HI {arr([b for _, b in v.phases])}",
            f"#define CLGP_SIM_PHASE_LABELS {{{labels}}}", f'#define CLGP_SIM_PLANT "{v.plant}"',
            f'#define CLGP_SIM_CASE "{v.case}"']


def config_header(st: Structure, default: Mapping[str, float | int | list], headers: Sequence[str],
                  sim: SimValues | None = None) -> str:
    """``clgp_learner_config.h``: sizes, structure flags, function names, ``CLGP_DEFAULT_CONFIG``.

    Parameters
    ----------
    st : Structure
        Sizes and generated Functions.
    default : mapping
        The :func:`config_values` compiled in as ``CLGP_DEFAULT_CONFIG`` (used by ``clgp_init``).
    headers : sequence of str
        The headers declaring the generated functions (``{plant}_controller.h``, ...).
    sim : SimValues, optional
        The compiled-in run of ``make sim`` (generated projects only).

    Returns
    -------
    str
        The header text.
    """
    p = st.prefix
    n_sense = sense_size(st)
    fns = st.functions
    lines = [
        f"/* clgp_learner_config.h: the {p} learner's sizes, structure and compiled-in settings.",
        " * Generated by clgp_casadi; do not edit. */",
        "#ifndef CLGP_LEARNER_CONFIG_H", "#define CLGP_LEARNER_CONFIG_H", "",
        *[f'#include "{h}"' for h in headers], "",
        f"#define CLGP_NX {st.n}  /* state dimension n */",
        f"#define CLGP_NW {st.m}  /* regressor length m */",
        f"#define CLGP_NU {st.nu}  /* channels (inputs) */",
        f"#define CLGP_ORDERS {{{', '.join(str(o) for o in (st.orders or (st.n,)))}}}  /* each channel's order n_i */",
        f"#define CLGP_NGP {st.gp_points}  /* GP window N */",
        f"#define CLGP_NSTACK {st.stack_capacity}  /* history-stack capacity p */",
        f"#define CLGP_QUEUE {QUEUE}  /* samples queued from clgp_step to clgp_learn */",
        f"#define CLGP_DT {_c(st.dt)}  /* sample time (s) */",
        f"#define CLGP_REAL_FLOAT {int(st.real == 'float')}  /* 1: clgp_real is float (clgp_real.h) */",
        f"#define CLGP_RUNTIME_REFERENCE {int(st.runtime_reference)}  /* 1: clgp_step takes r_ref[n + nu], not t */",
        f"#define CLGP_ACCEL_ESTIMATED {int(st.accel_estimated)}  /* 1: no x_n' sensor: observer + integral CL */",
        f"#define CLGP_NSENSE {max(n_sense, 1)}  /* observer and integral-CL state */",
        f"#define CLGP_ACTUATED {int(st.actuated)}  /* 1: clgp_step limits u, pauses CL if saturated */",
        f"#define CLGP_DELAY {int(st.delay) if st.actuated else 0}  /* the actuator's transport delay, in samples */",
        "",
        "/* the settings clgp_init compiles in (clgp_config, in declaration order) */",
        f"#define CLGP_DEFAULT_CONFIG {_initializer(default)}",
        "", "/* the generated functions (every one from the CasADi expressions) */",
        f"#define CLGP_STEP_RECORD {p}_step_record",
        f"#define CLGP_CL_MATRIX {p}_cl_matrix",
        f"#define CLGP_KERNEL {p}_gp_kernel",
        f"#define CLGP_GP_MEAN_BLOCK {p}_gp_mean_block",
        f"#define CLGP_GP_BLOCK {fns['gp_mean_block'].size1_in(2)}  /* window points per CLGP_GP_MEAN_BLOCK call */",
        f"#define CLGP_KERNEL_GRAD {p}_gp_kernel_grad",
    ]
    optional = {"sense": "CLGP_SENSE", "sense_init": "CLGP_SENSE_INIT", "actuator": "CLGP_ACTUATOR",
                "gate": "CLGP_GATE"}
    lines += [f"#define {macro} {p}_{comp}" for comp, macro in optional.items() if comp in fns]
    lines += ["/* work sizes: the largest over the learner's functions */"]
    lines += [f"#define CLGP_SZ_{k} {v}" for k, v in _work_sizes(list(fns.values())).items()]
    sim_values = sim
    if st.sim_functions:
        sim_fns = st.sim_functions
        lines += ["", "/* the closed loop (clgp_sim.c): the true plant */",
                  f"#define CLGP_PLANT_STEP {p}_plant_step", f"#define CLGP_MEASURE {p}_measure",
                  f"#define CLGP_REFERENCE {p}_reference",
                  f"#define CLGP_SIM_DELAY {int(st.delay)}  /* the plant side's transport delay */"]
        lines += [f"#define CLGP_SIM_SZ_{k} {v}" for k, v in _work_sizes(list(sim_fns.values())).items()]
    if sim_values is not None:
        lines += _sim_lines(sim_values)
    lines += ["", "#endif /* CLGP_LEARNER_CONFIG_H */", ""]
    return "\n".join(lines)
