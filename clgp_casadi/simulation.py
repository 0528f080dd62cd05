"""Closed-loop simulation: the deployed controller and learner on the true plant, compiled.

``simulate`` builds the law (:class:`~clgp_casadi.control_law.ControlLaw`), collects its
generated Functions and the true plant's (:mod:`clgp_casadi.runtime.functions`), compiles
them with the runtime written once in C (:mod:`clgp_casadi.runtime.binding`, cached by
content) and runs the whole loop in one call: per sample the generated ``clgp_step``
(sensing, law, actuator, gate, novelty, GP target), one RK4 step of the plant, and
``clgp_learn`` (history stack, GP window, refits). The recorded arrays become the
:class:`~clgp_casadi.result.SimulationResult` (metrics once, :mod:`clgp_casadi.result`).
"""
from __future__ import annotations

import time
from typing import Any, get_args

import casadi as ca
import numpy as np

from clgp_casadi.blas_threads import single_threaded_blas
from clgp_casadi.cases import Ablation, Case, get_case
from clgp_casadi.choices import Backend
from clgp_casadi.control_law import ControlLaw, LawSettings
from clgp_casadi.design import Design
from clgp_casadi.diagnostics import RankConditionWarning, SaturationWarning
from clgp_casadi.errors import ClgpError, check_types, finite_vector
from clgp_casadi.gp.compensator import Compensator, compensator_function
from clgp_casadi.metrics import result_of_run
from clgp_casadi.plant import Plant
from clgp_casadi.reference import ReferenceSpec, as_reference
from clgp_casadi.result import SimulationResult
from clgp_casadi.runtime.config import Schedule, config_values
from clgp_casadi.runtime.library import law_library
from clgp_casadi.settings import (
    MAX_STEPS,
    MEMORY_FRACTION,
    SimulationSettings,
    format_bytes,
    physical_memory_bytes,
    run_memory_bytes,
)

__all__ = ["MAX_STEPS", "MEMORY_FRACTION", "Backend", "RankConditionWarning", "SaturationWarning",
           "SimulationSettings", "format_bytes", "physical_memory_bytes", "run_memory_bytes", "simulate"]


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
    backend: Backend = "compiled",
    compensator: Compensator | ca.Function | None = None,
) -> SimulationResult:
    """Simulate one case (``"a"``..``"e"`` or a :class:`Case`) of the method on ``plant``.

    The sampled loop (period dt, zero-order hold): at t_k the controller computes

        u_k = -w_k^T phi(x_k) + k e_k + r^(n)(t_k) - u_GP,k - u_rob,k,

    the true plant ``x' = A x + b (w*^T phi(x) + g u_k + d_scale d(x, t))`` is integrated
    over [t_k, t_k+1] (RK4), and CL updates w while learning.  The whole loop runs in one
    call of the runtime (``clgp_sim_run``: the deployed ``clgp_step`` and ``clgp_learn`` with
    the generated plant step), exactly the learner a generated project runs.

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
    backend : {"compiled"}
        The loop always runs the compiled runtime (the learner in C, the law and the plant
        generated from the symbolic expressions; built once per law and cached by content, a
        build counts in ``wall_s``). ``"casadi"``, the former CasADi-VM loop, is refused.
    compensator : Compensator or casadi.Function, optional
        Replaces the online GP in the u_GP slot: ``u_GP = C(x_meas)`` from the schedule's
        ``compensate_start`` on (when the online GP would start).  Any of the forms of
        :mod:`clgp_casadi.gp.compensator`, or a Function ``x[n] -> u_gp``. The slow path: it
        is called back from the compiled loop once per sample.

    Returns
    -------
    SimulationResult

    Raises
    ------
    ClgpError
        Bad input (the field is named), an ablation with a Case object, a compensator
        for a case without GP compensation, or a control-only plant (``w_true=None``).
    SimulationDiverged
        With the time and state, if ``max |x_i|`` exceeds ``settings.divergence_bound``.

    Notes
    -----
    BLAS runs single-threaded during the run (small matrices; see ``blas_threads``).
    """
    check_types(plant=(plant, Plant), case=(case, (str, Case)), design=(design, (Design, type(None))),
                law=(law, LawSettings), settings=(settings, SimulationSettings))
    plant.require_true("simulate")
    if ablation not in ("none", "gp-only", "robust-only"):
        raise ClgpError("ablation", f"must be none, gp-only or robust-only, got {ablation!r}")
    settings.check_size(plant.n, plant.m)
    if backend not in get_args(Backend):
        raise ClgpError("backend", f"must be 'compiled' (the loop runs the compiled runtime), got {backend!r}")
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
        comp = compensator_function(compensator, plant.n, plant.channels)
    with single_threaded_blas():
        return _simulate(plant, case_obj, design=design, reference=reference, law=law, settings=settings,
                         w0=w0, compensator=comp)



def _simulate(plant: Plant, case: Case, *, design: Design | None, reference: ReferenceSpec,
              law: LawSettings, settings: SimulationSettings, w0: np.ndarray | None,
              compensator: ca.Function | None) -> SimulationResult:
    des = design if design is not None else Design.for_plant(plant)
    ref = as_reference(reference, plant.channels)
    settings.sensors.noise_std(plant.n, plant.last_states)  # a noise list of the wrong count is refused, even all zeros
    cl = ControlLaw(plant, des, ref, law)
    n, m = plant.n, plant.m
    sched = Schedule.of(case, settings)
    wall0 = time.perf_counter()
    x0 = np.zeros(n) if settings.x0 is None else finite_vector("x0", settings.x0, length=n)
    w_init = case.initial_weights(plant.w_star) if w0 is None else finite_vector("w0", w0, length=m)
    noise = settings.sensors.noise_samples(sched.K, n, plant.last_states) if settings.sensors.noisy else None
    config = config_values(case, settings, n)
    _check_first_fit(case, compensator, sched)
    callback = None
    if compensator is not None:
        config["gp_on"] = 0  # the slot is the caller's: no online window

        def callback(x: np.ndarray) -> Any:  # u_GP: one number, or one per channel
            v = compensator(x)
            return float(v) if plant.channels == 1 else np.asarray(v, dtype=float).ravel()
    lib = law_library(cl, settings)
    run = lib.run(config, K=sched.K, x0=x0, w0=w_init, d_scale=float(settings.disturbance_scale),
                  k_dist=sched.k_dist, bound=float(settings.divergence_bound), noise=noise, compensator=callback)
    wall = time.perf_counter() - wall0
    if run.status != 0:
        # r, ..., r^(n) enter every sample's command: a run that completed used a finite reference
        # at each of them; one that stopped may have met a non-finite one -- then name its first
        # bad time (the check costs a pass over the grid, so it runs only here)
        ref.check_over(settings.T, settings.dt, plant.orders)
    return result_of_run(plant, case, design=des, reference=ref, law=law, settings=settings, run=run,
                         wall_s=wall, online_gp=compensator is None, noisy=noise is not None)


def _check_first_fit(case: Case, compensator: ca.Function | None, sched: Schedule) -> None:
    """Refuse a GP schedule whose first refit (within the run) would see fewer than 2 points."""
    if not case.gp or compensator is not None or not 0 < sched.k_gp_comp <= sched.K:
        return
    last = sched.k_gp_comp - 1  # the refit follows sample k_comp - 1
    count = (last - sched.k_gp_data) // sched.gp_every + 1 if last >= sched.k_gp_data else 0
    if count < 2:
        raise ClgpError("gp window", f"has {count} points at t = {sched.k_gp_comp * sched.dt:g} s; the fit needs "
                        ">= 2 (is data_start before compensate_start?)")
