"""Metrics once: a recorded run of the runtime becomes the one :class:`~clgp_casadi.result.SimulationResult`.

:func:`result_of_run` is what ``simulate`` does after its one call of the runtime, and what
``clgp report`` does with the run a generated project's ``make sim`` wrote
(:func:`load_run`): the stack summary at the end of learning, the learning monitor from the
stack events, the warnings, the GP summary and the metrics of :meth:`SimulationResult.build`.
A run that stopped early raises the one error naming why (divergence, a fault, the learner).
"""
from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from clgp_casadi.cases import Case
from clgp_casadi.concurrent_learning import stack_summary
from clgp_casadi.control_law import LawSettings
from clgp_casadi.design import Design
from clgp_casadi.diagnostics import InputGainWarning, NoiseError, SaturationWarning, WarningLog, noise_error
from clgp_casadi.errors import ClgpError, SimulationDiverged
from clgp_casadi.plant import Plant
from clgp_casadi.reference import Reference
from clgp_casadi.result import LOG_FIELDS, GPHyperparameters, GPMetrics, SimulationResult, log_terms
from clgp_casadi.run_report import LearningMonitor, gain_sign_note, learning_diagnostics, saturation_note
from clgp_casadi.runtime.binding import RUN_FAULT, RUN_LEARNER, RunArrays, summary_of
from clgp_casadi.runtime.config import Schedule
from clgp_casadi.sensing import SensorSettings
from clgp_casadi.settings import SimulationSettings


def result_of_run(plant: Plant, case: Case, *, design: Design, reference: Reference, law: LawSettings,
                  settings: SimulationSettings, run: RunArrays, wall_s: float, online_gp: bool = True,
                  noisy: bool = False) -> SimulationResult:
    """The result of one recorded run (``simulate``'s and ``clgp report``'s).

    Parameters
    ----------
    plant, case, design, reference, law, settings
        What made the run.
    run : RunArrays
        The recorded run.
    wall_s : float
        Its wall time [s].
    online_gp : bool, optional
        The online window ran in the u_GP slot (False: a compensator of the caller's).
    noisy : bool, optional
        The run had measurement noise (for the cause named on a fault).

    Returns
    -------
    SimulationResult
        The time series and the metrics (the simulate JSON).

    Raises
    ------
    SimulationDiverged
        If the run stopped at a divergence or a fault (naming the non-finite quantity).
    ClgpError
        If the learner failed (a refit).
    """
    dt, m = settings.dt, plant.m
    monitor = LearningMonitor(law, dt)
    for k, (lo, hi) in zip(run.events_k, run.events_lambda):
        monitor.stack_changed(k * dt, float(lo), float(hi))
    if run.status != 0:
        _raise_stopped(run, monitor, noisy, dt, settings, plant.channels)
    size, recorded, replaced = run.stack_end
    rows = size * plant.channels  # a stored sample holds one row per channel
    stack_info = {**stack_summary(run.Z_end[:rows], recorded, replaced, law.gamma), "size": size}  # samples
    log = WarningLog()
    if case.learning:
        K = Schedule.of(case, settings).K
        noise_pct = 0.0
        # the noise floor of the stack's estimate (docs/theory.md; its prediction is single-input)
        if settings.sensors.noisy and size and plant.channels == 1:
            k = min(settings.index(settings.learning_end), K)
            Z = run.Z_end[:size]
            noise_pct = noise_error(plant, run.X[:k], run.LOG[:k, LOG_FIELDS.index("u_applied")], run.W[k],
                                    sensors=settings.sensors, dt=dt, lambda_min=float(stack_info["lambda_min"]),
                                    size=size, ZtZ=Z.T @ Z).pct
        stack_info = learning_diagnostics(stack_info, monitor, law, settings, K, m, log, noise_pct)
    msg = saturation_note(log_terms(run.LOG, plant.channels)["saturated"], dt)
    if msg:
        log.warn(SaturationWarning, msg, stacklevel=3)
    msg = gain_sign_note(plant, run.X, dt)
    if msg:
        log.warn(InputGainWarning, msg, stacklevel=3)
    gp: GPMetrics | None = None
    if case.gp and online_gp:
        s = run.summary
        hyper: GPHyperparameters | None = None
        if s["fits"]:
            hyper = {"ell": list(s["ell"]), "sf2": s["sf2"], "sn2": s["sn2"]}
        gp = {"fits": s["fits"], "window_updates": s["window_updates"], "fit_time_s": run.refit_seconds,
              "update_time_s": run.update_seconds, "window_size": s["window_size"],
              "likelihood_evaluations": s["likelihood_evaluations"], "hyperparameters": hyper}
        if plant.channels > 1:  # one window per channel, each with its own hyperparameters
            gp["hyperparameters_by_channel"] = ([{"ell": list(c["ell"]), "sf2": float(c["sf2"]), "sn2": float(c["sn2"])}
                                                 for c in s.get("channels", [])] or None) if s["fits"] else None
    return SimulationResult.build(
        plant=plant, case=case, design=design, reference=reference, settings=settings, law=law,
        X=run.X, W=run.W, LOG=run.LOG, PHI=run.PHI, XREF=run.XREF, stack=stack_info, gp=gp, wall_s=wall_s,
        warnings=log.messages,
    )


def load_run(directory: Path) -> RunArrays:
    """The run a generated project's ``<plant>_sim --run DIR`` wrote (.npy arrays and run.json).

    Parameters
    ----------
    directory : Path
        The ``--run`` directory.

    Returns
    -------
    RunArrays
        As :meth:`~clgp_casadi.runtime.binding.RuntimeLibrary.run` returns it.

    Raises
    ------
    ClgpError
        If a file is missing or unreadable, naming it.
    """
    d = Path(directory)
    try:
        a = {k: np.load(d / f"{k}.npy") for k in ("X", "W", "LOG", "PHI", "XREF", "EV", "Z", "Y")}
        meta = json.loads((d / "run.json").read_text())
    except (OSError, ValueError) as exc:
        raise ClgpError("run", f"cannot read the run in {d}: {exc}") from None
    nu = max(int(a["LOG"].shape[1]) // len(LOG_FIELDS), 1)  # the channels: LOG has CLGP_NLOG columns per channel
    summary = summary_of(list(meta["summary"]), a["X"].shape[1], nu)
    ev = a["EV"].reshape(-1, 3)
    return RunArrays(X=a["X"], W=a["W"], LOG=a["LOG"], PHI=a["PHI"], XREF=a["XREF"], events_k=ev[:, 0].astype(int),
                     events_lambda=ev[:, 1:], Z_end=a["Z"], y_end=a["Y"].ravel(),
                     stack_end=tuple(int(v) for v in meta["stack_end"]),  # type: ignore[arg-type]
                     summary=summary, refit_seconds=float(meta["refit_seconds"]),
                     update_seconds=float(meta["update_seconds"]), status=int(meta["status"]),
                     k_stop=int(meta["k_stop"]), fault="", wall_s=float(meta.get("wall_s", 0.0)), nu=nu)


def _raise_stopped(run: RunArrays, monitor: LearningMonitor, noisy: bool, dt: float,
                   settings: SimulationSettings, channels: int) -> None:
    """The one error of a run that stopped early: divergence, a fault or the learner's failure."""
    k = run.k_stop
    if run.status == RUN_LEARNER:
        raise ClgpError("gp window", f"the online GP refit failed at t = {k * dt:g} s "
                        "(fewer than 2 window points, or a kernel matrix that is not finite)")
    notes = [saturation_note(log_terms(run.LOG[:k], channels)["saturated"], dt)]
    fault = ""
    if run.status == RUN_FAULT:
        cause = "the plant or the reference" if not noisy else "the measurement noise, the plant or the reference"
        fault = f"{run.fault} became non-finite at sample {k} (likely cause: {cause})"
    if monitor.explicit_unstable():
        notes.append(f"cause: {monitor.explicit_message(diverged=True)}")
    raise SimulationDiverged(k * dt, run.X[min(k, len(run.X) - 1)], settings.divergence_bound,
                             "; ".join(nt for nt in notes if nt), fault=fault)


def noise_error_of_run(result: SimulationResult, sensors: SensorSettings, learning_end: float = 10.0,
                       ZtZ: np.ndarray | None = None) -> NoiseError:
    """:func:`noise_error` of a finished run, from its time series and stack summary.

    The learning window is the samples t_k < ``learning_end``; ``w`` is the estimate there,
    ``lambda_min`` and ``size`` the stack's (``metrics["stack"]``); u is the applied input.

    Parameters
    ----------
    result : SimulationResult
        The run (a learning case).
    sensors : SensorSettings
        The run's sensors (``settings.sensors``).
    learning_end : float, optional
        End of learning in s (default 10, the paper's).
    ZtZ : numpy.ndarray, optional
        The stack's Z^T Z at the end of learning, when known.

    Returns
    -------
    NoiseError
        As :func:`noise_error`.
    """
    dt = float(result.t[1] - result.t[0])
    k = min(int(round(learning_end / dt)), result.u.size)
    stack = result.metrics["stack"]
    return noise_error(result.plant, result.x[:k], result.terms["u_applied"][:k], result.w[k], sensors=sensors,
                       dt=dt, lambda_min=float(stack["lambda_min"]), size=int(stack["size"]), ZtZ=ZtZ)
