"""The simulation result: time series, metrics, and the JSON of docs/reference/json.md."""
from __future__ import annotations

import copy
from dataclasses import dataclass
from typing import Any, NotRequired, TypedDict, cast

import numpy as np

from clgp_casadi.cases import Case
from clgp_casadi.control_law import LawSettings
from clgp_casadi.design import Design
from clgp_casadi.diagnostics import per_weight_error_pct
from clgp_casadi.plant import Plant
from clgp_casadi.reference import Reference
from clgp_casadi.versions import plain_json

#: Per-sample quantities logged by the simulation step, in this order.
LOG_FIELDS = ("u", "u_fbl", "u_sfb", "u_ref", "u_gp", "u_rob", "s", "V", "a", "gp_target", "novelty", "m_next",
              "u_applied", "saturated", "stack_y")


def log_terms(LOG: np.ndarray, channels: int = 1) -> dict[str, np.ndarray]:
    """The logged terms by name: column ``i`` of ``LOG`` is ``LOG_FIELDS[i]`` (one channel), or
    columns ``i*channels .. i*channels + channels - 1`` its channels.

    Parameters
    ----------
    LOG : numpy.ndarray
        K x (len(LOG_FIELDS) channels), column-major as the run records it.
    channels : int, optional
        The plant's channels (default 1).

    Returns
    -------
    dict of str to numpy.ndarray
        Views, not copies: length K for one channel, K x channels otherwise (``V`` is then the
        channels' V_i; ``novelty`` repeats the one value in every column).
    """
    if channels == 1:
        return {name: LOG[:, i] for i, name in enumerate(LOG_FIELDS)}
    return {name: LOG[:, i * channels:(i + 1) * channels] for i, name in enumerate(LOG_FIELDS)}


class StackMetrics(TypedDict):
    """The history stack at the end of learning (``metrics["stack"]``)."""

    size: int
    lambda_min: float
    rank: int
    time_constant_s: float | None
    predicted_param_error_pct: float | None
    noise_floor_pct: float | None


class GPHyperparameters(TypedDict):
    """The last refit's hyperparameters."""

    ell: list[float]
    sf2: float
    sn2: float


class GPMetrics(TypedDict):
    """The online GP window of a run (``metrics["gp"]``, None without one)."""

    fits: int
    window_updates: int
    fit_time_s: float
    update_time_s: float
    window_size: int
    likelihood_evaluations: int
    hyperparameters: GPHyperparameters | None
    hyperparameters_by_channel: NotRequired[list[GPHyperparameters] | None]


class RunSettingsMetrics(TypedDict):
    """What made the run (``metrics["settings"]``): the common fields flat, and ``law`` and
    ``simulation`` complete (every field of :class:`~clgp_casadi.control_law.LawSettings` and
    :class:`~clgp_casadi.settings.SimulationSettings`, nested)."""

    T: float
    dt: float
    gains: list[float] | list[list[float]]
    gamma: float
    cl_step: str
    rho: float
    robust_mode: str
    delta: float
    reference: str
    stack_capacity: int
    eps_rec: float
    gp_target: str
    x0: list[float] | None
    meas_noise: list[float]
    seed: int
    accel: str
    u_max: float | None
    rate_max: float | None
    delay: int
    law: dict[str, Any]
    simulation: dict[str, Any]


class Metrics(TypedDict):
    """The metrics of one run: the simulate JSON of docs/reference/json.md (without
    ``versions``, which :meth:`SimulationResult.to_json` adds).  A multi-input plant adds the
    ``_by_channel`` keys; ``avg_tracking_error_pct`` and ``phase_tracking_error_pct`` are then
    the means over channels."""

    plant: str
    case: str
    order: int | tuple[int, ...]
    avg_tracking_error_pct: float
    phase_tracking_error_pct: dict[str, float | None]
    avg_tracking_error_pct_by_channel: NotRequired[list[float]]
    phase_tracking_error_pct_by_channel: NotRequired[list[dict[str, float | None]]]
    w_final: list[float]
    w_true: list[float]
    param_error_pct_end_of_learning: float
    param_error_per_weight_pct: list[float]
    stack: StackMetrics
    reference: str
    warnings: list[str]
    mean_abs_u_gp_last_phase: float
    mean_abs_u_rob_last_phase: float
    wall_s: float
    settings: RunSettingsMetrics
    gp: GPMetrics | None
    saturated_fraction: float


def _phase_label(t0: float, t1: float) -> str:
    return f"{t0:g}-{t1:g}"


@dataclass(frozen=True)
class SimulationResult:
    """Time series of one run and its metrics.

    ``t`` (K+1), ``x``, ``x_ref``, ``e`` (K+1 x n), ``w`` (K+1 x m); per sample (K):
    ``u`` and its terms ``terms[name]``, ``V``, ``s = b^T P e``, ``phi``.
    ``metrics`` is the JSON dictionary of docs/reference/json.md; ``law``, ``settings`` and
    ``reference`` are what made the run.
    """

    plant: Plant
    case: Case
    design: Design
    t: np.ndarray
    x: np.ndarray
    x_ref: np.ndarray
    e: np.ndarray
    w: np.ndarray
    terms: dict[str, np.ndarray]
    phi: np.ndarray
    phases: tuple[tuple[float, float], ...]
    metrics: Metrics
    #: What made the run: the law settings, the run settings and r(t) (so callers need not re-thread them).
    law: LawSettings | None = None
    settings: Any = None  # a SimulationSettings (a higher floor: not imported here)
    reference: Reference | None = None

    @property
    def u(self) -> np.ndarray:
        """The commanded control u_k at every sample (length K)."""
        return self.terms["u"]

    @property
    def V(self) -> np.ndarray:
        """The Lyapunov function V_k = e_k^T P e_k at every sample (length K; the sum of the channels' V_i)."""
        V = self.terms["V"]
        return V if V.ndim == 1 else V.sum(axis=1)

    def to_json(self) -> dict[str, Any]:
        """The simulate JSON (docs/reference/json.md) (plain Python types only): the metrics and
        ``"versions"`` (:func:`clgp_casadi.versions.versions`)."""
        from clgp_casadi.versions import versions

        return {**copy.deepcopy(self.metrics), "versions": versions()}

    @classmethod
    def build(cls, *, plant: Plant, case: Case, design: Design, reference: Reference, settings: Any,
              law: Any, X: np.ndarray, W: np.ndarray, LOG: np.ndarray, PHI: np.ndarray, XREF: np.ndarray,
              stack: dict[str, Any], gp: GPMetrics | None, wall_s: float,
              warnings: list[str] | None = None) -> SimulationResult:
        """The result of a run from its recorded time series: derived signals and the metrics.

        With t_k = k dt and x_ref from ``reference``, ``e = x_ref - x``; the tracking error in % is
        ``100 |e_1| / max |r|`` (averaged over the run and per phase, the phases bounded by
        0, ``disturbance_start``, ``gp.compensate_start`` and ``max(T, compensate_start, 30)``);
        the parameter error at the end of learning is ``100 ||w - w*|| / ||w*||`` at
        t = ``learning_end`` (t = 0 when the case does not learn).

        Parameters
        ----------
        plant : Plant
            The plant (name, order, w*).
        case : Case
            The case run.
        design : Design
            Its gains enter the metrics' settings.
        reference : Reference
            r(t).
        settings : SimulationSettings
            The run settings.
        law : LawSettings
            The law settings (gamma, cl_step, robust).
        X : numpy.ndarray
            True states, (K + 1) x n.
        W : numpy.ndarray
            Weights, (K + 1) x m.
        LOG : numpy.ndarray
            K x len(LOG_FIELDS) logged terms, one column per :data:`LOG_FIELDS` entry.
        PHI : numpy.ndarray
            Regressor phi(x_meas) per sample, K x m.
        XREF : numpy.ndarray
            The reference state x_ref(t_k) = (r, r', ..., r^(n-1)), (K + 1) x n, as the run
            evaluated it (the generated ``{plant}_reference``).
        stack : dict[str, Any]
            History-stack summary: ``size``, ``lambda_min``, ``rank``, ``time_constant_s`` and
            optionally ``predicted_param_error_pct``.
        gp : GPMetrics or None
            GP summary for the JSON, or None.
        wall_s : float
            Wall time of the run in s.
        warnings : list[str] or None, optional
            The run's warning messages, in order.

        Returns
        -------
        SimulationResult
            The time series, ``phases`` and ``metrics`` (the simulate JSON).
        """
        K = LOG.shape[0]
        dt = settings.dt
        t = np.arange(K + 1) * dt
        x_ref = XREF
        e = x_ref - X
        nu = plant.channels
        # views of the columns (contiguous: the run records LOG column-major), not copies
        terms = log_terms(LOG, nu)
        outputs = np.cumsum((0,) + plant.orders[:-1])  # y_i: the first state of each chain
        t_end = t[-1]
        phases = settings.phases()  # "20-30" for T <= 30
        last_end = phases[-1][1]
        by_channel: list[dict[str, float | None]] = []
        avg_by_channel: list[float] = []
        for j in outputs:
            amplitude = float(np.max(np.abs(x_ref[:, j]))) or 1.0
            track = 100.0 * np.abs(e[:, j]) / amplitude
            avg_by_channel.append(float(np.mean(track)))
            phase_j: dict[str, float | None] = {}
            for a, b in phases:
                sel = (t >= a - 1e-12) & ((t < b - 1e-12) if b < last_end else (t <= b + 1e-12))
                phase_j[_phase_label(a, b)] = float(np.mean(track[sel])) if sel.any() and a < t_end else None
            by_channel.append(phase_j)
        # the mean over channels (one channel: its own numbers, exactly: the mean of one value is it)
        phase_err: dict[str, float | None] = {
            label: (None if any(c[label] is None for c in by_channel)
                    else float(np.mean([cast(float, c[label]) for c in by_channel])))
            for label in by_channel[0]}
        last = (t[:-1] >= settings.gp.compensate_start - 1e-12)
        k_learn = min(int(round(settings.learning_end / dt)), K) if case.learning else 0
        w_end = W[k_learn]
        w_star = plant.w_star
        nrm = float(np.linalg.norm(w_star)) or 1.0
        gains = design.k.tolist() if nu == 1 else [c.k.tolist() for c in design.channel_designs]
        metrics: Metrics = {
            "plant": plant.name, "case": case.name, "order": plant.orders[0] if nu == 1 else plant.orders,
            "avg_tracking_error_pct": float(np.mean(avg_by_channel)),
            "phase_tracking_error_pct": phase_err,
            "w_final": W[-1].tolist(), "w_true": w_star.tolist(),
            "param_error_pct_end_of_learning": 100.0 * float(np.linalg.norm(w_end - w_star)) / nrm,
            "param_error_per_weight_pct": per_weight_error_pct(w_end, w_star),
            "stack": {"size": int(stack["size"]), "lambda_min": float(stack["lambda_min"]),
                      "rank": int(stack["rank"]), "time_constant_s": _finite_or_none(stack["time_constant_s"]),
                      "predicted_param_error_pct": _finite_or_none(stack.get("predicted_param_error_pct",
                                                                             float("nan"))),
                      # the measurement-noise part of the prediction (0 with exact sensors)
                      "noise_floor_pct": _finite_or_none(stack.get("noise_floor_pct", float("nan")))},
            "reference": reference.label,
            "warnings": list(warnings or []),
            "mean_abs_u_gp_last_phase": float(np.mean(np.abs(terms["u_gp"][last]))) if last.any() else 0.0,
            "mean_abs_u_rob_last_phase": float(np.mean(np.abs(terms["u_rob"][last]))) if last.any() else 0.0,
            "wall_s": float(wall_s),
            "settings": {"T": settings.T, "dt": dt, "gains": gains,
                         "gamma": law.gamma,
                         "cl_step": law.cl_step,
                         "rho": law.robust.rho, "robust_mode": law.robust.mode, "delta": law.robust.delta,
                         "reference": reference.label,
                         "stack_capacity": settings.stack.capacity, "eps_rec": settings.stack.eps_rec,
                         "gp_target": settings.gp.target, "x0": None if settings.x0 is None else list(settings.x0),
                         "meas_noise": list(settings.sensors.meas_noise), "seed": settings.sensors.seed,
                         "accel": settings.sensors.accel, "u_max": settings.actuator.u_max,
                         "rate_max": settings.actuator.rate_max, "delay": settings.actuator.delay,
                         # complete: every field of the law and run settings (nested dataclasses)
                         "law": plain_json(law), "simulation": plain_json(settings)},
            "gp": gp,
            # fraction of samples where the actuator applied something else than the (delayed) command
            # (with channels: samples where any channel's input was limited)
            "saturated_fraction": float(np.mean(terms["saturated"] if nu == 1 else terms["saturated"].max(axis=1)))
            if K else 0.0,
        }
        if nu > 1:
            metrics["avg_tracking_error_pct_by_channel"] = avg_by_channel
            metrics["phase_tracking_error_pct_by_channel"] = by_channel
        return cls(plant=plant, case=case, design=design, t=t, x=X, x_ref=x_ref, e=e, w=W, terms=terms,
                   phi=PHI, phases=phases, metrics=metrics, law=law, settings=settings, reference=reference)


def _finite_or_none(v: float) -> float | None:
    return float(v) if np.isfinite(v) else None
