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
import warnings
from dataclasses import dataclass, field
from typing import Literal

import casadi as ca
import numpy as np

from clgp_casadi.blas_threads import single_threaded_blas
from clgp_casadi.cases import Ablation, Case, get_case
from clgp_casadi.codegen.build import compile_function
from clgp_casadi.concurrent_learning import HistoryStack, StackSettings
from clgp_casadi.control_law import ControlLaw, LawSettings
from clgp_casadi.controller import ControllerSymbols
from clgp_casadi.design import Design
from clgp_casadi.design import design as make_design
from clgp_casadi.errors import ClgpError, SimulationDiverged, finite_vector, positive_scalar
from clgp_casadi.gp.schedule import GPSchedule, OnlineGP
from clgp_casadi.plant import Plant
from clgp_casadi.reference import ReferenceSpec, as_reference
from clgp_casadi.result import LOG_FIELDS, SimulationResult

#: ``"casadi"``: the fused step in CasADi's VM; ``"compiled"``: the same step as gcc-built C.
Backend = Literal["casadi", "compiled"]


class RankConditionWarning(UserWarning):
    """The history stack never reached full rank: the weights cannot converge."""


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

    def steps(self) -> int:
        return int(round(self.T / self.dt))

    def index(self, t: float) -> int:
        """Sample index of time t (rounded to the grid)."""
        return int(round(t / self.dt))


def _rk4(f: ca.Function, x: ca.SX, u: ca.SX, t: ca.SX, dt: float, substeps: int, d_scale: ca.SX) -> ca.SX:
    """Classical RK4 with u held constant over the step."""
    h = dt / substeps
    for i in range(substeps):
        ti = t + i * h
        k1 = f(x, u, ti, d_scale)
        k2 = f(x + h / 2 * k1, u, ti + h / 2, d_scale)
        k3 = f(x + h / 2 * k2, u, ti + h / 2, d_scale)
        k4 = f(x + h * k3, u, ti + h, d_scale)
        x = x + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
    return x


def build_simulation_step(law: ControlLaw, dt: float, substeps: int, N: int) -> ca.Function:
    """``sim_step(t, x, w, ZtZ, Zty, learn, m_rob, X_gp, alpha_gp, ell_gp, sf2_gp, d_scale,
    robust_on, gp_sign, phi_last) -> (x_next, w_next, log, phi)``.

    ``log`` holds :data:`LOG_FIELDS`: the terms of u, s, V, the measured free
    acceleration a = w*^T phi + d, the GP target y = gp_sign (a - w^T phi), the
    history-stack novelty and the next robust gain.
    """
    ctrl = ControllerSymbols(law, dt, N)
    plant = law.plant
    ts, xs, us, ds = ca.SX.sym("ts"), ca.SX.sym("xs", law.n), ca.SX.sym("us"), ca.SX.sym("ds")
    f = ca.Function("plant", [xs, us, ts, ds], [plant.rhs(ts, xs, us, ds)])
    d_scale, robust_on, gp_sign = ca.SX.sym("d_scale"), ca.SX.sym("robust_on"), ca.SX.sym("gp_sign")
    phi_last = ca.SX.sym("phi_last", law.m)
    u = ctrl.u
    x_next = _rk4(f, law.x, u, law.t, dt, substeps, d_scale)
    a = plant.free_acceleration(law.t, law.x, d_scale)
    m_next = robust_on * ca.substitute(ctrl.m_next, ctrl.a_meas, a)
    dphi = law.phi - phi_last
    norm_phi = ca.norm_2(law.phi)
    novelty = ca.if_else(norm_phi > 0, ca.dot(dphi, dphi) / norm_phi, 0)
    gp_target = gp_sign * (a - ctrl.w_phi)
    values = {"u": u, "u_fbl": law.u_fbl, "u_sfb": law.u_sfb, "u_ref": law.u_ref, "u_gp": ctrl.u_gp,
              "u_rob": ctrl.u_rob, "s": law.s, "V": law.V, "a": a, "gp_target": gp_target,
              "novelty": novelty, "m_next": m_next}
    log = ca.vertcat(*[values[k] for k in LOG_FIELDS])
    return ca.Function(
        "sim_step", ctrl.inputs + [d_scale, robust_on, gp_sign, phi_last],
        [x_next, ctrl.w_next, log, law.phi],
    )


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
) -> SimulationResult:
    """Simulate one case (``"a"``..``"e"`` or a :class:`Case`) of the method on ``plant``.

    Raises :class:`SimulationDiverged` (with the time and state) if the loop diverges.
    BLAS runs single-threaded during the run (small matrices; see ``blas_threads``).
    ``backend="compiled"`` evaluates the same fused step as C compiled with gcc and loaded
    with ``ca.external`` (:func:`clgp_casadi.codegen.build.compile_function`, cached by source
    hash; a build counts in ``wall_s``).
    """
    if backend not in ("casadi", "compiled"):
        raise ClgpError("backend", f"must be 'casadi' or 'compiled', got {backend!r}")
    with single_threaded_blas():
        return _simulate(plant, case, design=design, reference=reference, law=law, settings=settings,
                         ablation=ablation, w0=w0, backend=backend)


def _simulate(plant: Plant, case: str | Case, *, design: Design | None, reference: ReferenceSpec,
              law: LawSettings, settings: SimulationSettings, ablation: Ablation,
              w0: np.ndarray | None, backend: Backend = "casadi") -> SimulationResult:
    case_obj = case if isinstance(case, Case) else get_case(case, ablation)
    des = design if design is not None else make_design(plant)
    ref = as_reference(reference)
    cl = ControlLaw(plant, des, ref, law)
    n, m, dt = plant.order, plant.m, settings.dt
    N = settings.gp.window
    wall0 = time.perf_counter()
    step = build_simulation_step(cl, dt, settings.substeps, N if case_obj.gp else 1)
    if backend == "compiled":
        step = compile_function(step)
    buf, trigger = step.buffer()
    K = settings.steps()

    x0 = np.zeros(n) if settings.x0 is None else finite_vector("x0", settings.x0, length=n)
    w_init = case_obj.initial_weights(plant.w_star) if w0 is None else finite_vector("w0", w0, length=m)
    X = np.zeros((K + 1, n))
    X[0] = x0
    W = np.zeros((K + 1, m))
    W[0] = w_init
    LOG = np.zeros((K, len(LOG_FIELDS)))
    PHI = np.zeros((K, m))
    # Input buffers (CasADi is column-major: matrices are passed flattened in F order).
    args = {
        "t": np.zeros(1), "x": x0.copy(), "w": w_init.copy(), "ZtZ": np.zeros(m * m), "Zty": np.zeros(m),
        "learn": np.zeros(1), "m_rob": np.zeros(1),
        "X_gp": np.zeros((N if case_obj.gp else 1) * n), "alpha_gp": np.zeros(N if case_obj.gp else 1),
        "ell_gp": np.ones(n), "sf2_gp": np.ones(1), "d_scale": np.zeros(1),
        "robust_on": np.array([1.0 if case_obj.robust else 0.0]),
        "gp_sign": np.array([1.0 if settings.gp.target == "corrected" else -1.0]),
        "phi_last": np.zeros(m),
    }
    # casadi's stub wants a size argument and numpy's arrays are buffers only at run time:
    for i, key in enumerate(args):
        buf.set_arg(i, memoryview(args[key]))  # type: ignore[call-arg, arg-type]
    out_x, out_w, out_log, out_phi = np.zeros(n), np.zeros(m), np.zeros(len(LOG_FIELDS)), np.zeros(m)
    for i, arr in enumerate((out_x, out_w, out_log, out_phi)):
        buf.set_res(i, memoryview(arr))  # type: ignore[call-arg, arg-type]

    stack = HistoryStack(m, settings.stack)
    k_learn_end = settings.index(settings.learning_end) if case_obj.learning else 0
    k_dist = settings.index(settings.disturbance_start) if case_obj.disturbance else K + 1
    gp = OnlineGP(settings.gp, n, dt) if case_obj.gp else None
    i_nov, i_target, i_m, i_a = (LOG_FIELDS.index(k) for k in ("novelty", "gp_target", "m_next", "a"))
    t_arr, x_arr, w_arr, m_arr = args["t"], args["x"], args["w"], args["m_rob"]
    args["learn"][0] = 1.0 if k_learn_end > 0 else 0.0
    stack_at_learning_end = None
    check_every = 100
    for k in range(K):
        t_arr[0] = k * dt
        if k == k_learn_end:
            args["learn"][0] = 0.0
        if k == k_dist:
            args["d_scale"][0] = settings.disturbance_scale
        trigger()
        X[k + 1] = out_x
        W[k + 1] = out_w
        LOG[k] = out_log
        PHI[k] = out_phi
        x_arr[:] = out_x
        w_arr[:] = out_w
        m_arr[0] = out_log[i_m]
        if k < k_learn_end and out_log[i_nov] >= settings.stack.eps_rec:
            if stack.consider(out_phi, out_log[i_a]):
                args["ZtZ"][:] = stack.ZtZ.ravel(order="F")
                args["Zty"][:] = stack.Zty
                args["phi_last"][:] = stack.phi_last
        if k + 1 == k_learn_end:
            stack_at_learning_end = stack.summary(law.gamma)
        if gp is not None and gp.on_sample(k, X[k], out_log[i_target]):
            args["X_gp"][:], args["alpha_gp"][:], args["ell_gp"][:], args["sf2_gp"][:] = gp.mean_parameters()
        if (k + 1) % check_every == 0 or k + 1 == K:
            _check_divergence(X, k + 1, check_every, dt, settings.divergence_bound)
    if case_obj.learning and stack_at_learning_end is None:
        stack_at_learning_end = stack.summary(law.gamma)
    wall = time.perf_counter() - wall0
    stack_info = stack_at_learning_end if stack_at_learning_end is not None else stack.summary(law.gamma)
    if case_obj.learning and stack_info["rank"] < m:
        warnings.warn(
            f"history stack reached rank {stack_info['rank']} < m = {m} during learning: "
            "the rank condition fails and w cannot converge to w*", RankConditionWarning, stacklevel=2)
    return SimulationResult.build(
        plant=plant, case=case_obj, design=des, reference=ref, settings=settings, law=law,
        X=X, W=W, LOG=LOG, PHI=PHI, stack=stack_info, gp=gp.summary() if gp else None, wall_s=wall,
    )


def _check_divergence(X: np.ndarray, upto: int, block: int, dt: float, bound: float) -> None:
    seg = X[max(upto - block, 0): upto + 1]
    bad = ~np.isfinite(seg).all(axis=1) | (np.abs(np.nan_to_num(seg, nan=np.inf)).max(axis=1) > bound)
    if bad.any():
        i = int(np.argmax(bad)) + max(upto - block, 0)
        raise SimulationDiverged(i * dt, X[i], bound)
