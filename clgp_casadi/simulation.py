"""Closed-loop simulation: sampled controller (zero-order hold) on the true plant.

Each sample k (period dt): the fused step Function evaluates the controller
(:mod:`clgp_casadi.controller`) and integrates the true plant
``x' = A x + b (u + w*^T phi(x) + d)`` over [t_k, t_k + dt] with RK4 (``substeps``
steps), all in one CasADi call through ``Function.buffer()`` (no per-call Python
overhead).  Between samples Python only records and handles events: history-stack
recording during learning, GP data every ``sample_period`` and GP refits.
"""
from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any, Union, get_args

import casadi as ca
import numpy as np

from clgp_casadi.actuator import ActuatorSettings, actuator_step, gated_update
from clgp_casadi.blas_threads import single_threaded_blas
from clgp_casadi.cases import Ablation, Case, get_case
from clgp_casadi.choices import Backend
from clgp_casadi.concurrent_learning import EXPLICIT_STABILITY_BOUND, HistoryStack, StackSettings
from clgp_casadi.control_law import ControlLaw, LawSettings
from clgp_casadi.controller import ControllerSymbols, plug_compensator
from clgp_casadi.design import Design
from clgp_casadi.diagnostics import (
    PREDICTED_ERROR_LIMIT_PCT,
    ConvergenceWarning,
    ExplicitStepWarning,
    InputGainWarning,
    RankConditionWarning,
    SaturationWarning,
    WarningLog,
    convergence_remedy,
    predicted_error_pct,
)
from clgp_casadi.errors import ClgpError, SimulationDiverged, check_types, finite_vector, positive_scalar
from clgp_casadi.gp.compensator import Compensator, compensator_function
from clgp_casadi.gp.schedule import GPSchedule, OnlineGP
from clgp_casadi.integral_cl import IntegralCLState, integral_cl_step
from clgp_casadi.integration import rk4
from clgp_casadi.jit import compile_function
from clgp_casadi.plant import Plant
from clgp_casadi.reference import ReferenceSpec, as_reference
from clgp_casadi.result import LOG_FIELDS, SimulationResult
from clgp_casadi.sensing import SensorSettings, observer_step

#: ``"casadi"``: the fused step in CasADi's VM; ``"compiled"``: the same step as gcc-built C.


__all__ = ["Backend", "RankConditionWarning", "SaturationWarning", "SimulationSettings", "build_simulation_step",
           "simulate"]

#: Largest run accepted, in samples T / dt (1e8: ~30 min of the fused step at 20 us).
MAX_STEPS = 1e8
#: Share of the physical memory a run's time series may take.
MEMORY_FRACTION = 0.5


def run_memory_bytes(steps: float, n: int, m: int) -> float:
    """Bytes of the recorded time series of ``steps`` samples, float64.

    x, w (K+1 rows), log and phi (K rows):
    ``8 (K + 1) (n + m) + 8 K (len(LOG_FIELDS) + m)``.

    Parameters
    ----------
    steps : float
        K = T / dt (float: it may be huge).
    n : int
        Plant order.
    m : int
        Number of weights.

    Returns
    -------
    float
        The size in bytes.
    """
    return 8.0 * (steps + 1) * (n + m) + 8.0 * steps * (len(LOG_FIELDS) + m)


def physical_memory_bytes() -> float:
    """Physical memory of this machine (``os.sysconf``); 8 GiB where it is unknown."""
    import os
    try:
        return float(os.sysconf("SC_PAGE_SIZE") * os.sysconf("SC_PHYS_PAGES"))
    except (ValueError, OSError, AttributeError):
        return 8.0 * 2 ** 30


def format_bytes(v: float) -> str:
    """``1.5e10`` -> ``"14 GiB"``.

    Parameters
    ----------
    v : float
        A size in bytes.

    Returns
    -------
    str
        Three significant digits and a binary unit (B to PiB).
    """
    for unit in ("B", "KiB", "MiB", "GiB", "TiB", "PiB"):
        if v < 1024 or unit == "PiB":
            return f"{v:.3g} {unit}"
        v /= 1024
    return f"{v:.3g} PiB"


@dataclass(frozen=True)
class SimulationSettings:
    """Run settings (defaults: the paper preset).

    T, dt : duration and control sample time (s).  substeps : RK4 steps per sample.
    learning_end : CL runs for t < learning_end.  disturbance_start, disturbance_scale :
    d acts as ``scale * d(x, t)`` from that time.  divergence_bound : stop when
    ``max |x_i|`` exceeds it.
    """

    T: float = 30.0
    dt: float = 1e-3
    substeps: int = 1
    x0: tuple[float, ...] | None = None
    learning_end: float = 10.0
    disturbance_start: float = 10.0
    disturbance_scale: float = 1.0
    divergence_bound: float = 1e6
    stack: StackSettings = field(default_factory=StackSettings)
    gp: GPSchedule = field(default_factory=GPSchedule)
    sensors: SensorSettings = field(default_factory=SensorSettings)
    actuator: ActuatorSettings = field(default_factory=ActuatorSettings)

    def __post_init__(self) -> None:
        positive_scalar("T", self.T)
        positive_scalar("dt", self.dt)
        if self.dt > self.T:
            raise ClgpError("dt", f"must be <= T = {self.T}, got {self.dt}")
        if not isinstance(self.substeps, int) or self.substeps < 1:
            raise ClgpError("substeps", f"must be an integer >= 1, got {self.substeps!r}")
        positive_scalar("learning_end", self.learning_end, allow_zero=True)
        positive_scalar("disturbance_start", self.disturbance_start, allow_zero=True)
        finite_vector("disturbance_scale", self.disturbance_scale, length=1)
        positive_scalar("divergence_bound", self.divergence_bound)
        if not self.T / self.dt <= MAX_STEPS:  # before steps(): T / dt may overflow to inf
            self.check_size(1, 1)
        if self.actuator.delay >= self.steps():
            raise ClgpError("delay", f"must be shorter than the run ({self.steps()} samples), "
                            f"got {self.actuator.delay}")
        if self.sensors.accel == "estimated" and self.sensors.icl_window < self.dt:
            raise ClgpError("icl_window", f"must be at least one sample (dt = {self.dt:g} s), "
                            f"got {self.sensors.icl_window:g} s")

    def steps(self) -> int:
        """Number of samples K = round(T / dt)."""
        return int(round(self.T / self.dt))

    def check_size(self, n: int, m: int) -> None:
        """Raise a :class:`ClgpError` if the time series of a run would not fit in memory.

        The series are T / dt samples of the state, weights, log and regressor
        (:func:`run_memory_bytes`); the limits are :data:`MAX_STEPS` samples and
        :data:`MEMORY_FRACTION` of the physical memory.

        Parameters
        ----------
        n : int
            Plant order.
        m : int
            Number of weights.

        Raises
        ------
        ClgpError
            ``T`` (or ``dt`` when dt < 1e-6) when a limit is exceeded.
        """
        K = self.T / self.dt
        need = run_memory_bytes(K, n, m)
        have = physical_memory_bytes()
        if K > MAX_STEPS or need > MEMORY_FRACTION * have:
            field_name = "dt" if self.dt < 1e-6 else "T"
            raise ClgpError(field_name, f"T / dt = {K:.3g} samples need {format_bytes(need)} of memory for the "
                            f"time series (limit {MAX_STEPS:.0e} samples and {MEMORY_FRACTION:.0%} of "
                            f"{format_bytes(have)}); use a shorter T or a larger dt")

    def index(self, t: float) -> int:
        """Sample index of time t (rounded to the grid).

        Parameters
        ----------
        t : float
            Time in s.

        Returns
        -------
        int
            ``round(t / dt)``.
        """
        return int(round(t / self.dt))


def build_simulation_step(law: ControlLaw, dt: float, substeps: int, N: int,
                          sensors: SensorSettings = SensorSettings(),
                          actuator: ActuatorSettings = ActuatorSettings(),
                          compensator: ca.Function | None = None) -> ca.Function:
    """``sim_step(t, x, w, cl_M, Zty, learn, m_rob, <slot>, d_scale, robust_on, gp_sign,
    phi_last, noise, act, sense) -> (x_next, w_next, log, phi, act_next, sense_next, stack_phi)``.

    ``<slot>`` is the u_GP slot: the online GP's window ``X_gp, alpha_gp, ell_gp, sf2_gp``
    (N points) or, with ``compensator`` (a Function ``x -> u_gp``), ``gp_on`` and
    u_GP = C(x_meas) while gp_on (:func:`~clgp_casadi.controller.plug_compensator`).
    ``x_next`` solves the true plant ``x' = plant.rhs(t, x, u_k, d_scale)`` under the held
    applied input (RK4, ``substeps`` steps).

    ``x`` is the true state; the controller sees ``x_meas = x + noise[:n]`` and the free
    acceleration ``a`` of :mod:`clgp_casadi.sensing` (measured with ``noise[n]``, or the
    observer's estimate).  The command passes the actuator (:mod:`clgp_casadi.actuator`,
    state ``act``) before the plant integration; the weight update pauses on saturated
    samples.  ``sense`` is the observer and integral-CL state (empty when x_n' is measured).
    ``log`` holds :data:`LOG_FIELDS`: the terms of u, s, V, a, the GP target
    y = gp_sign (a - w^T phi), the stack novelty, the next robust gain, the applied u, the
    saturation flag and the stack target; ``(stack_phi, stack_y)`` is the pair the history
    stack may record (phi(x_meas), a; or the integral-CL window averages).

    Parameters
    ----------
    law : ControlLaw
        The symbolic law (plant, regressor, gains, settings).
    dt : float
        Sample time in s.
    substeps : int
        RK4 steps per sample.
    N : int
        GP window size of the ``X_gp`` slot.
    sensors : SensorSettings, optional
        Noise inputs and whether x_n' is measured or estimated (default: the paper's exact
        sensors).
    actuator : ActuatorSettings, optional
        Delay, rate limit and saturation (default: the ideal actuator).
    compensator : casadi.Function or None, optional
        A fixed compensator ``x -> u_gp`` replacing the GP window slot.

    Returns
    -------
    casadi.Function
        ``sim_step`` with the named inputs and outputs above.
    """
    n, m = law.n, law.m
    ctrl = ControllerSymbols(law, dt, N, window=compensator is None)
    plant = law.plant
    ts, xs, us, ds = ca.SX.sym("ts"), ca.SX.sym("xs", n), ca.SX.sym("us"), ca.SX.sym("ds")
    f = ca.Function("plant", [ts, xs, us, ds], [plant.rhs(ts, xs, us, ds)])
    d_scale, robust_on, gp_sign = ca.SX.sym("d_scale"), ca.SX.sym("robust_on"), ca.SX.sym("gp_sign")
    phi_last = ca.SX.sym("phi_last", m)
    noise = ca.SX.sym("noise", n + 1)
    act = ca.SX.sym("act", actuator.state_size)
    estimated = sensors.accel == "estimated"
    icl = IntegralCLState(m, max(int(round(sensors.icl_window / dt)), 1))
    sense = ca.SX.sym("sense", (2 + icl.size) if estimated else 0)
    # the controller's view: every law expression evaluated at the measured state
    a_sym = ca.SX.sym("a_in")
    ctrl_fn = ca.Function("ctrl", [*ctrl.inputs, ctrl.a_meas],
                          [ctrl.u, ctrl.w_next, ctrl.u_gp, ctrl.u_rob, law.s, law.V, ctrl.m_next,
                           law.u_fbl, law.u_sfb, law.u_ref, law.phi, ctrl.w_phi])
    x_true = law.x
    x_meas = x_true + noise[:n]
    inputs = [law.t, x_true, *ctrl.inputs[2:]]
    (u, w_next, u_gp, u_rob, s, V, m_next, u_fbl, u_sfb, u_ref, phi, w_phi) = ctrl_fn(
        law.t, x_meas, *ctrl.inputs[2:], a_sym)
    u_prev = act[0]
    g_meas = plant.gain(x_meas)  # the known input gain, as the controller evaluates it
    if estimated:
        z_next = observer_step(sense[:2], x_meas[n - 1], w_phi + g_meas * u_prev,
                               sensors.observer_bandwidth, dt)
        a = w_phi + z_next[1]
        icl_next, stack_phi, stack_y = integral_cl_step(sense[2:], phi, g_meas, u_prev, x_meas[n - 1], icl, dt)
        sense_next = ca.vertcat(z_next, icl_next)
    else:
        # x_n'(t_k^-) + n_a - g(x_meas) u_(k-1) = a(x) + (g(x) - g(x_meas)) u_(k-1) + n_a
        a = plant.free_acceleration(law.t, x_true, d_scale) + (plant.gain(x_true) - g_meas) * u_prev + noise[n]
        stack_phi, stack_y, sense_next = phi, a, sense
    m_next = robust_on * ca.substitute(m_next, a_sym, a)
    u_app, act_next, saturated = actuator_step(u, act, actuator, dt)
    if not actuator.ideal:  # no learning from saturated samples (the update is gated as a whole)
        w_next = gated_update(law.w, w_next, saturated)
    x_next = rk4(f, law.t, x_true, u_app, dt, substeps, d_scale)
    dphi = stack_phi - phi_last
    norm_phi = ca.norm_2(stack_phi)
    novelty = ca.if_else(norm_phi > 0, ca.dot(dphi, dphi) / norm_phi, 0)
    gp_target = gp_sign * (a - w_phi)
    values = {"u": u, "u_fbl": u_fbl, "u_sfb": u_sfb, "u_ref": u_ref, "u_gp": u_gp,
              "u_rob": u_rob, "s": s, "V": V, "a": a, "gp_target": gp_target,
              "novelty": novelty, "m_next": m_next, "u_applied": u_app, "saturated": saturated,
              "stack_y": stack_y}
    # dense: a term that is structurally zero (u_ref of a constant reference) keeps its slot
    log = ca.densify(ca.vertcat(*[values[k] for k in LOG_FIELDS]))
    step = ca.Function(
        "sim_step", inputs + [d_scale, robust_on, gp_sign, phi_last, noise, act, sense],
        [x_next, w_next, log, phi, act_next, sense_next, stack_phi],
        [*ctrl.input_names, "d_scale", "robust_on", "gp_sign", "phi_last", "noise", "act", "sense"],
        ["x_next", "w_next", "log", "phi", "act_next", "sense_next", "stack_phi"],
    )
    if compensator is None:
        return step
    # the compensator sees what the controller sees: the measured state
    return plug_compensator(step, compensator, gate=True, state=lambda v: v["x"] + v["noise"][:n])


class _LearningMonitor:
    """Stack statistics along the learning phase: int lambda_min dt and the explicit-step number."""

    def __init__(self, law: LawSettings, dt: float) -> None:
        self.law, self.dt = law, dt
        self.t_last, self.lam_min, self.integral = 0.0, 0.0, 0.0
        self.step_number = 0.0  # max dt Gamma lambda_max
        self.t_unstable: float | None = None  # first t it passed the bound
        self.lam_max, self.lam_max_cross = 0.0, 0.0

    def stack_changed(self, t: float, stack: HistoryStack) -> None:
        self.integral += self.lam_min * (t - self.t_last)
        self.t_last = t
        self.lam_min, lam_max = stack.eigen_extremes()
        number = self.dt * self.law.gamma * lam_max
        if number > self.step_number:
            self.step_number, self.lam_max = number, lam_max
        if self.t_unstable is None and number >= EXPLICIT_STABILITY_BOUND:
            self.t_unstable, self.lam_max_cross = t, lam_max

    def finish(self, t_end: float) -> float:
        """int_0^t_end lambda_min dt (lambda_min piecewise constant between stack changes)."""
        return self.integral + self.lam_min * max(t_end - self.t_last, 0.0)

    def explicit_unstable(self) -> bool:
        return self.law.cl_step == "explicit" and self.t_unstable is not None

    def explicit_message(self, diverged: bool = False) -> str:
        """The stability bound that was passed and the remedies (after divergence, lambda_max of
        the points recorded while diverging is meaningless: quote the one at the crossing)."""
        lam = self.lam_max_cross if diverged else self.lam_max
        g_max = EXPLICIT_STABILITY_BOUND / (self.dt * lam)
        dt_max = EXPLICIT_STABILITY_BOUND / (self.law.gamma * lam)
        reached = (f"passed {EXPLICIT_STABILITY_BOUND:g} at t = {self.t_unstable:.4f} s (lambda_max {lam:.4g}; "
                   "w then grows by |1 - dt*gamma*lambda_max| per sample)" if diverged else
                   f"reached {self.step_number:.3g} >= {EXPLICIT_STABILITY_BOUND:g} (lambda_max {lam:.4g}, "
                   f"first at t = {self.t_unstable:.4f} s)")
        fix = (f"a gamma and dt with dt*gamma*lambda_max < {EXPLICIT_STABILITY_BOUND:g} for lambda_max >= {lam:.4g}"
               if diverged else f"gamma < {g_max:.3g} or dt < {dt_max:.3g} s")
        return (f"explicit CL step outside its stability bound: dt*gamma*lambda_max(Z^T Z) {reached}; "
                f"use the implicit step (cl_step='implicit', --cl-step implicit), or {fix} "
                "(lambda_max grows with the stack and the signal amplitude)")


def simulate(
    plant: Plant,
    case: str | Case = "e",
    *,
    design: Design | None = None,
    reference: ReferenceSpec = None,
    law: LawSettings = LawSettings(),
    settings: SimulationSettings = SimulationSettings(),
    ablation: Ablation = "none",
    w0: np.ndarray | None = None,
    backend: Backend = "casadi",
    compensator: Compensator | ca.Function | None = None,
) -> SimulationResult:
    """Simulate one case (``"a"``..``"e"`` or a :class:`Case`) of the method on ``plant``.

    The sampled loop (period dt, zero-order hold): at t_k the controller computes

        u_k = -w_k^T phi(x_k) + k e_k + r^(n)(t_k) - u_GP,k - u_rob,k,

    the true plant ``x' = A x + b (w*^T phi(x) + g u_k + d_scale d(x, t))`` is integrated
    over [t_k, t_k+1] (RK4), and CL updates w (explicit Euler) while learning.

    Parameters
    ----------
    plant : Plant
    case : str or Case
        ``"a"``..``"e"`` (the paper's cases, docs/theory.md) or a :class:`Case`.
    design : Design, optional
        Gains and P (default ``Design.for_plant(plant)``, the defaults of :func:`design`).
    reference : Reference or callable, optional
        r(t) (default 0.5 sin t).
    law, settings : LawSettings, SimulationSettings
    ablation : {"none", "gp-only", "robust-only"}
        Applied to a case given by name; with a :class:`Case` it must be ``"none"``.
    w0 : array, optional
        Initial weights (default: the case's).
    backend : {"casadi", "compiled"}
        ``"compiled"`` evaluates the same fused step as C compiled with gcc and loaded
        with ``ca.external`` (:func:`clgp_casadi.jit.compile_function`, cached by
        source hash; a build counts in ``wall_s``).
    compensator : Compensator or casadi.Function, optional
        Replaces the online GP in the u_GP slot: ``u_GP = C(x_meas)`` from the schedule's
        ``compensate_start`` on (when the online GP would start).  Any of the forms of
        :mod:`clgp_casadi.gp.compensator`, or a Function ``x[n] -> u_gp``.

    Returns
    -------
    SimulationResult

    Raises
    ------
    ClgpError
        Bad input (the field is named), an ablation with a Case object, or a compensator
        for a case without GP compensation.
    SimulationDiverged
        With the time and state, if ``max |x_i|`` exceeds ``settings.divergence_bound``.

    Notes
    -----
    BLAS runs single-threaded during the run (small matrices; see ``blas_threads``).
    """
    check_types(plant=(plant, Plant), case=(case, (str, Case)), design=(design, (Design, type(None))),
                law=(law, LawSettings), settings=(settings, SimulationSettings))
    if ablation not in ("none", "gp-only", "robust-only"):
        raise ClgpError("ablation", f"must be none, gp-only or robust-only, got {ablation!r}")
    settings.check_size(plant.order, plant.m)
    if backend not in get_args(Backend):
        raise ClgpError("backend", f"must be one of {', '.join(get_args(Backend))}, got {backend!r}")
    if isinstance(case, Case):
        if ablation != "none":
            raise ClgpError("ablation", f"applies to a case given by name, not to the Case object {case.name!r}; "
                            "use get_case(name, ablation)")
        case_obj = case
    else:
        case_obj = get_case(case, ablation)
    comp = None
    if compensator is not None:
        if not case_obj.gp:
            raise ClgpError("compensator", f"case {case_obj.name} has no u_GP slot (gp=False); "
                            "use a case with GP compensation (d, e) or ablation='gp-only'")
        comp = compensator_function(compensator, plant.order)
    with single_threaded_blas():
        return _simulate(plant, case_obj, design=design, reference=reference, law=law, settings=settings,
                         w0=w0, backend=backend, compensator=comp)


class _Loop:
    """The buffered step and its input/output arrays, by name (CasADi is column-major:
    matrices are passed flattened in F order)."""

    def __init__(self, step: ca.Function, initial: dict[str, np.ndarray]) -> None:
        self.buf, self.trigger = step.buffer()
        self.args = {name: np.zeros(step.nnz_in(i)) for i, name in enumerate(step.name_in())}
        for name, value in initial.items():
            self.args[name][:] = value
        # casadi's stub wants a size argument and numpy's arrays are buffers only at run time:
        for i, name in enumerate(step.name_in()):
            self.buf.set_arg(i, memoryview(self.args[name]))  # type: ignore[call-arg, arg-type]
        self.out = {name: np.zeros(step.nnz_out(i)) for i, name in enumerate(step.name_out())}
        for i, name in enumerate(step.name_out()):
            self.buf.set_res(i, memoryview(self.out[name]))  # type: ignore[call-arg, arg-type]


class _WindowSlot:
    """The online GP in the u_GP slot (or nothing, for a case without GP: alpha = 0)."""

    def __init__(self, gp: OnlineGP | None) -> None:
        self.gp = gp

    def on_sample(self, k: int, x_meas: np.ndarray, target: float, args: dict[str, np.ndarray]) -> None:
        if self.gp is not None and self.gp.on_sample(k, x_meas, target):
            args["X_gp"][:], args["alpha_gp"][:], args["ell_gp"][:], args["sf2_gp"][:] = self.gp.mean_parameters()

    def summary(self) -> dict[str, Any] | None:
        return self.gp.summary() if self.gp is not None else None


class _FunctionSlot:
    """A compensator Function in the u_GP slot, switched on from sample ``k_on``."""

    def __init__(self, k_on: int) -> None:
        self.k_on = k_on

    def on_sample(self, k: int, x_meas: np.ndarray, target: float, args: dict[str, np.ndarray]) -> None:
        if k + 1 == self.k_on:
            args["gp_on"][0] = 1.0

    def summary(self) -> dict[str, Any] | None:
        return None  # no online GP ran: the compensator is the caller's


_Slot = Union[_WindowSlot, _FunctionSlot]


def _prepare(plant: Plant, case: Case, cl: ControlLaw, settings: SimulationSettings, w0: np.ndarray | None,
             backend: Backend, compensator: ca.Function | None,
             noise: np.ndarray | None) -> tuple[_Loop, _Slot]:
    """Build the step Function, its buffers with the initial inputs, and the u_GP slot."""
    n, m, dt = plant.order, plant.m, settings.dt
    sens, actu = settings.sensors, settings.actuator
    N = settings.gp.window if case.gp else 1
    step = build_simulation_step(cl, dt, settings.substeps, N, sens, actu, compensator)
    if backend == "compiled":
        step = compile_function(step)
    x0 = np.zeros(n) if settings.x0 is None else finite_vector("x0", settings.x0, length=n)
    w_init = case.initial_weights(plant.w_star) if w0 is None else finite_vector("w0", w0, length=m)
    initial = {"x": x0, "w": w_init, "cl_M": _stack_matrix(cl, dt)(np.zeros((m, m))),
               "robust_on": np.array([1.0 if case.robust else 0.0]),
               "gp_sign": np.array([1.0 if settings.gp.target == "corrected" else -1.0]),
               "sense": _initial_sensor_state(plant, sens, x0 + (noise[0, :n] if noise is not None else 0.0), dt)}
    k_comp = settings.index(settings.gp.compensate_start)
    slot: _Slot
    if compensator is None:
        initial.update({"ell_gp": np.ones(n), "sf2_gp": np.ones(1)})
        slot = _WindowSlot(OnlineGP(settings.gp, n, dt) if case.gp else None)
    else:
        initial["gp_on"] = np.array([1.0 if k_comp <= 0 else 0.0])
        slot = _FunctionSlot(k_comp)
    return _Loop(step, initial), slot


def _stack_matrix(cl: ControlLaw, dt: float) -> Callable[[np.ndarray], np.ndarray]:
    """``ZtZ -> cl_M`` flattened column-major (the step's stack input, recomputed on change)."""
    cl_matrix = ControllerSymbols(cl, dt, 1).cl_matrix_function()
    return lambda ZtZ: np.asarray(cl_matrix(ZtZ), dtype=float).ravel(order="F")


def _simulate(plant: Plant, case: Case, *, design: Design | None, reference: ReferenceSpec,
              law: LawSettings, settings: SimulationSettings, w0: np.ndarray | None,
              backend: Backend, compensator: ca.Function | None) -> SimulationResult:
    des = design if design is not None else Design.for_plant(plant)
    ref = as_reference(reference)
    cl = ControlLaw(plant, des, ref, law)
    n, m, K, dt = plant.order, plant.m, settings.steps(), settings.dt
    wall0 = time.perf_counter()
    noise = settings.sensors.noise_samples(K, n) if settings.sensors.noisy else None
    loop, slot = _prepare(plant, case, cl, settings, w0, backend, compensator, noise)
    X = np.zeros((K + 1, n))
    X[0] = loop.args["x"]
    W = np.zeros((K + 1, m))
    W[0] = loop.args["w"]
    LOG = np.zeros((K, len(LOG_FIELDS)))
    PHI = np.zeros((K, m))
    stack = HistoryStack(m, settings.stack)
    monitor = _LearningMonitor(law, dt)
    stack_info = _run(loop, slot, stack, monitor, _stack_matrix(cl, dt), case, settings, noise, X, W, LOG, PHI)
    wall = time.perf_counter() - wall0
    log = WarningLog()
    if case.learning:
        stack_info = _learning_diagnostics(stack_info, monitor, law, settings, K, m, log)
    msg = _saturation_note(LOG, dt)
    if msg:
        log.warn(SaturationWarning, msg, stacklevel=3)
    msg = _gain_sign_note(plant, X, dt)
    if msg:
        log.warn(InputGainWarning, msg, stacklevel=3)
    return SimulationResult.build(
        plant=plant, case=case, design=des, reference=ref, settings=settings, law=law,
        X=X, W=W, LOG=LOG, PHI=PHI, stack=stack_info, gp=slot.summary(), wall_s=wall,
        warnings=log.messages,
    )


def _learning_diagnostics(stack_info: dict[str, Any], monitor: _LearningMonitor, law: LawSettings,
                          settings: SimulationSettings, K: int, m: int, log: WarningLog) -> dict[str, Any]:
    """The predicted parameter error, and the rank / convergence / explicit-step warnings."""
    dt = settings.dt
    t_learn = min(settings.index(settings.learning_end), K) * dt
    predicted = predicted_error_pct(law.gamma, monitor.finish(t_learn))
    stack_info = {**stack_info, "predicted_param_error_pct": predicted}
    if stack_info["rank"] < m:
        log.warn(RankConditionWarning,
                 f"history stack reached rank {stack_info['rank']} < m = {m} during learning: "
                 "the rank condition fails and w cannot converge to w*", stacklevel=4)
    elif predicted > PREDICTED_ERROR_LIMIT_PCT:
        g_max = (EXPLICIT_STABILITY_BOUND / (dt * monitor.lam_max)
                 if law.cl_step == "explicit" and monitor.lam_max > 0 else None)
        log.warn(ConvergenceWarning, convergence_remedy(predicted, law.gamma, float(stack_info["lambda_min"]),
                                                        t_learn, g_max), stacklevel=4)
    if monitor.explicit_unstable():
        log.warn(ExplicitStepWarning, monitor.explicit_message(), stacklevel=4)
    return stack_info


def _run(loop: _Loop, slot: _Slot, stack: HistoryStack, monitor: _LearningMonitor,
         stack_matrix: Callable[[np.ndarray], np.ndarray], case: Case, settings: SimulationSettings,
         noise: np.ndarray | None, X: np.ndarray, W: np.ndarray, LOG: np.ndarray,
         PHI: np.ndarray) -> dict[str, Any]:
    """The per-sample loop: one fused call, then the events (stack, u_GP slot, divergence).

    Returns the history-stack summary at the end of learning (or of the run).
    """
    K, n, dt, args, out = LOG.shape[0], X.shape[1], settings.dt, loop.args, loop.out
    out_x, out_w, out_log, out_phi = out["x_next"], out["w_next"], out["log"], out["phi"]
    out_act, out_sense, out_zphi = out["act_next"], out["sense_next"], out["stack_phi"]
    k_learn_end = settings.index(settings.learning_end) if case.learning else 0
    k_dist = settings.index(settings.disturbance_start) if case.disturbance else K + 1
    i_nov, i_target, i_m, i_ys = (LOG_FIELDS.index(k) for k in ("novelty", "gp_target", "m_next", "stack_y"))
    t_arr, x_arr, w_arr, m_arr = args["t"], args["x"], args["w"], args["m_rob"]
    noise_arr, act_arr, sense_arr = args["noise"], args["act"], args["sense"]
    args["learn"][0] = 1.0 if k_learn_end > 0 else 0.0
    # integral CL: a pair is valid once its window [t - Dt, t] lies inside the run
    sens = settings.sensors
    k_stack_from = max(int(round(sens.icl_window / dt)), 1) if sens.accel == "estimated" else 0
    stack_at_learning_end = None
    check_every = 100
    for k in range(K):
        t_arr[0] = k * dt
        if k == k_learn_end:
            args["learn"][0] = 0.0
        if k == k_dist:
            args["d_scale"][0] = settings.disturbance_scale
        if noise is not None:
            noise_arr[:] = noise[k]
        loop.trigger()
        X[k + 1] = out_x
        W[k + 1] = out_w
        LOG[k] = out_log
        PHI[k] = out_phi
        x_arr[:] = out_x
        w_arr[:] = out_w
        m_arr[0] = out_log[i_m]
        act_arr[:] = out_act
        sense_arr[:] = out_sense
        if k_stack_from <= k < k_learn_end and out_log[i_nov] >= settings.stack.eps_rec:
            if stack.consider(out_zphi, out_log[i_ys]):
                args["cl_M"][:] = stack_matrix(stack.ZtZ)
                args["Zty"][:] = stack.Zty
                args["phi_last"][:] = stack.phi_last
                monitor.stack_changed((k + 1) * dt, stack)
        if k + 1 == k_learn_end:
            stack_at_learning_end = stack.summary(monitor.law.gamma)
        x_meas = X[k] + noise[k, :n] if noise is not None else X[k]
        try:
            slot.on_sample(k, x_meas, out_log[i_target], args)
        except ClgpError:  # the GP refused non-finite data: report the divergence if that is why
            _raise_if_diverged(k, x_meas, X, out_log[i_target], dt, settings.divergence_bound)
            raise
        if (k + 1) % check_every == 0 or k + 1 == K:
            try:
                _check_divergence(X, k + 1, check_every, dt, settings.divergence_bound)
            except SimulationDiverged as exc:  # name the causes and the remedies in the one error line
                notes = [_saturation_note(LOG[: k + 1], dt)]
                if monitor.explicit_unstable():
                    notes.append(f"cause: {monitor.explicit_message(diverged=True)}")
                raise SimulationDiverged(exc.t, exc.x, exc.bound, "; ".join(n for n in notes if n)) from None
    return stack_at_learning_end if stack_at_learning_end is not None else stack.summary(monitor.law.gamma)


def _gain_sign_note(plant: Plant, X: np.ndarray, dt: float) -> str:
    """A warning if the known input gain g(x) changed sign along the run ("" otherwise).

    Where g changes sign it passes through zero: there u = v / g(x) is unbounded and the
    input acts the wrong way round, so the loop has left the region where the law is defined.
    """
    if not plant.has_input_gain:
        return ""
    g = np.asarray(plant.input_gain_function().map(X.shape[0])(X.T)).ravel()
    flipped = np.sign(g) != np.sign(g[0])
    if not flipped.any():
        return ""
    k = int(np.argmax(flipped))
    return (f"input gain g(x) changed sign at t = {k * dt:.3f} s (x = {np.round(X[k], 4).tolist()}): "
            "the loop left the region where the law u = v / g(x) is defined")


#: Saturated fraction of the last second above which a run is reported as not held by its actuator.
HELD_LIMIT = 0.5


def _saturation_note(LOG: np.ndarray, dt: float) -> str:
    """The saturation warning for the samples logged so far ("" if the actuator never limited u).

    It also says so when the actuator is saturated in more than half of the last second: then
    the loop is not holding the reference (the state may be drifting off without yet
    reaching the divergence bound).
    """
    saturated = LOG[:, LOG_FIELDS.index("saturated")]
    if not saturated.any():
        return ""
    msg = (f"actuator limited u in {100 * float(saturated.mean()):.1f} % of the samples "
           "(learning paused there; see saturated_fraction)")
    last = saturated[-max(int(round(1.0 / dt)), 1):]
    if last.mean() > HELD_LIMIT:
        msg += (f", and in {100 * float(last.mean()):.0f} % of the last second: the actuator is not holding "
                "the loop (raise --u-max / --rate-max or ask less of the reference)")
    return msg


def _initial_sensor_state(plant: Plant, sens: SensorSettings, x_meas0: np.ndarray, dt: float) -> np.ndarray:
    """Observer [xh, rh] = [x_n,meas(0), 0] and the integral-CL state at k = 0 (empty if measured)."""
    if sens.accel != "estimated":
        return np.zeros(0)
    n = plant.order
    phi0 = np.asarray(plant.regressor_function()(x_meas0)).ravel()
    icl = IntegralCLState(plant.m, max(int(round(sens.icl_window / dt)), 1))
    return np.concatenate([[x_meas0[n - 1], 0.0], icl.initial(phi0, 1.0, float(x_meas0[n - 1]))])


def _raise_if_diverged(k: int, x_meas: np.ndarray, X: np.ndarray, target: float, dt: float, bound: float) -> None:
    """Raise :class:`SimulationDiverged` if the state so far, the measurement or the GP target
    of sample k is not finite (or the state left the bound)."""
    _check_divergence(X, k + 1, k + 1, dt, bound)
    if not np.isfinite(target) or not np.all(np.isfinite(x_meas)):
        raise SimulationDiverged(k * dt, X[k], bound)


def _check_divergence(X: np.ndarray, upto: int, block: int, dt: float, bound: float) -> None:
    seg = X[max(upto - block, 0): upto + 1]
    bad = ~np.isfinite(seg).all(axis=1) | (np.abs(np.nan_to_num(seg, nan=np.inf)).max(axis=1) > bound)
    if bad.any():
        i = int(np.argmax(bad)) + max(upto - block, 0)
        raise SimulationDiverged(i * dt, X[i], bound)
