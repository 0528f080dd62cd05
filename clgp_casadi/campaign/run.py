"""Running a campaign: each run simulates and verifies, on dask.distributed or local processes.

The run list comes from :mod:`clgp_casadi.campaign.config`. Each worker simulates its run's
case (the metrics of ``clgp simulate --json``), runs the static and pointwise checks of
:func:`clgp_casadi.verification.checks.verify` and the trajectory and sampled-loop checks on
its own simulated run. Rows are sorted by run id, so every executor (``dask``, ``process``,
``serial``) gives the same table except the timing columns (``TIMING_COLUMNS``); a ``sink``
receives each row as it finishes (``clgp campaign`` appends it to ``results.jsonl``).
"""
from __future__ import annotations

import contextlib
import json
import os
import time
import warnings
from collections.abc import Callable, Sequence
from concurrent.futures import ProcessPoolExecutor, as_completed
from concurrent.futures.process import BrokenProcessPool
from dataclasses import replace
from pathlib import Path
from typing import Any

import numpy as np

from clgp_casadi.blas_threads import single_threaded_blas
from clgp_casadi.campaign.config import CampaignConfig, RunSpec
from clgp_casadi.campaign.interrupt import CampaignInterrupt, raise_if_interrupted, sigint_blocked, sigint_ignored
from clgp_casadi.campaign.outputs import RESULT_FILES, CampaignResult, check_parquet, table_columns, write_outputs
from clgp_casadi.campaign.scheduler import DEFAULT_SCHEDULER_TIMEOUT, check_scheduler
from clgp_casadi.campaign.summary import run_settings
from clgp_casadi.choices import Executor, check_choice
from clgp_casadi.errors import ClgpError, SimulationDiverged, positive_scalar
from clgp_casadi.progress import Progress
from clgp_casadi.result import Metrics
from clgp_casadi.signals import ignore_sigint
from clgp_casadi.versions import versions

__all__ = ["DEFAULT_SCHEDULER_TIMEOUT", "LARGE_CAMPAIGN_RUNS", "RESULT_FILES", "CampaignResult", "LargeCampaignWarning",
           "check_parquet", "check_scheduler", "estimate_seconds", "execute_run", "large_campaign_message",
           "pool_start_method", "run_campaign", "write_outputs"]


class LargeCampaignWarning(UserWarning):
    """The campaign has more than :data:`LARGE_CAMPAIGN_RUNS` runs."""


# -- one run --------------------------------------------------------------------------
def execute_run(spec: RunSpec) -> dict[str, Any]:
    """Simulate and verify one run; returns its table row (never raises for a failed run).

    BLAS runs on one thread inside (:func:`clgp_casadi.blas_threads.single_threaded_blas`,
    threadpoolctl at run time), in every executor alike: the GP fit's last digits depend on
    the BLAS thread count, so serial, process and dask runs give the same table.

    Parameters
    ----------
    spec : RunSpec
        The run: plant, case, gains, law, simulation and verification settings.

    Returns
    -------
    dict of str to Any
        The run's row: its parameters, ``status`` and the results (or the failure).
    """
    with single_threaded_blas():
        return _execute_run(spec)


def _execute_run(spec: RunSpec) -> dict[str, Any]:
    from clgp_casadi.design import design
    from clgp_casadi.loading import load_plant
    from clgp_casadi.reference import default_reference
    from clgp_casadi.simulation import RankConditionWarning, simulate
    from clgp_casadi.verification.checks import verify
    from clgp_casadi.verification.sampled_loop import sampled_loop_check
    from clgp_casadi.verification.trajectory import trajectory_check

    row: dict[str, Any] = {
        "run_id": spec.run_id, "plant": Path(spec.plant).stem, "plant_source": spec.plant, "case": spec.case,
        "gains": ";".join(f"{v:.10g}" for v in spec.gains), "gamma": spec.law.gamma, "rho": spec.law.robust.rho,
        "robust_mode": spec.law.robust.mode, "disturbance_scale": spec.settings.disturbance_scale,
        "amplitude": spec.amplitude, "omega": spec.omega, "seed": spec.seed, "status": "ok", "message": "",
    }
    x0, channels = None, 1
    try:
        plant = load_plant(spec.plant)
        row["plant"], channels = plant.name, plant.channels  # by name; a plant file's path is plant_source
        des = design(plant, gains=list(spec.gains))  # Design.k's layout, one channel after the other
        rng = np.random.default_rng(spec.seed)
        x0 = tuple(rng.uniform(-spec.x0_spread, spec.x0_spread, plant.n)) if spec.x0_spread > 0 else None
        settings = replace(spec.settings, x0=x0)
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always")
            res = simulate(plant, spec.case, design=des, law=spec.law, settings=settings,
                           reference=default_reference(plant.channels, spec.amplitude, spec.omega))
        row["rank_warning"] = any(issubclass(w.category, RankConditionWarning) for w in caught)
        row.update(_metric_columns(res.metrics))
        rep = verify(plant, des, samples=spec.verify_samples, box=spec.box, law=spec.law, seed=spec.seed,
                     trajectories=False)
        if spec.verify_trajectories:
            tc = trajectory_check(res, spec.law.gamma, settings.learning_end, spec.floor_factor)
            sampled = sampled_loop_check((res,), settings=settings)
            rep = replace(rep, trajectories=(tc,), sampled_loop=sampled)
            row["composite_fraction"] = tc.composite_fraction
            row["ultimate_bound_e"] = sampled.ultimate_bound_e
            row["sampled_loop_passed"] = sampled.passed
        j = rep.to_json()
        row.update({k: j[k] for k in ("passed", "hurwitz", "p_min_eig", "lyap_residual", "samples", "violations",
                                      "max_vdot_over_e2", "trajectory_decrease_fraction")})
        row["verify_wall_s"] = rep.wall_s
    except SimulationDiverged as exc:
        raise_if_interrupted()
        row.update(status="diverged", message=str(exc), passed=False)
    except Exception as exc:  # noqa: BLE001 - a failed run is a row of the table, not a crashed campaign
        raise_if_interrupted()  # a Ctrl-C that CasADi turned into another error is still a Ctrl-C
        row.update(status="error", message=f"{type(exc).__name__}: {exc}", passed=False)
    row.update(settings=run_settings(spec, x0, channels), versions=versions())
    raise_if_interrupted()  # one that CasADi dropped: the run's result may be incomplete
    return row


def _metric_columns(m: Metrics) -> dict[str, Any]:
    out: dict[str, Any] = {"avg_tracking_error_pct": m["avg_tracking_error_pct"]}
    out.update({f"tracking_error_pct_{k}": v for k, v in m["phase_tracking_error_pct"].items()})
    out.update({"param_error_pct_end_of_learning": m["param_error_pct_end_of_learning"],
                "stack_size": m["stack"]["size"], "stack_rank": m["stack"]["rank"],
                "stack_lambda_min": m["stack"]["lambda_min"], "stack_time_constant_s": m["stack"]["time_constant_s"],
                "mean_abs_u_gp_last_phase": m["mean_abs_u_gp_last_phase"],
                "mean_abs_u_rob_last_phase": m["mean_abs_u_rob_last_phase"],
                "w_final": json.dumps(m["w_final"]), "sim_wall_s": m["wall_s"]})
    return out


# -- execution ------------------------------------------------------------------------
def dask_available() -> bool:
    """True when dask.distributed is importable (the ``distributed`` extra)."""
    try:
        import distributed  # noqa: F401
    except ImportError:
        return False
    return True


#: Campaigns with more runs than this print a warning with the estimated time first.
LARGE_CAMPAIGN_RUNS = 10_000
#: Estimate of the cost of a run: seconds per simulated sample (paper preset: ~1 s for
#: 30000 samples of case e, GP refits included) and per pointwise verification sample.
SECONDS_PER_STEP = 3.3e-5
SECONDS_PER_VERIFY_SAMPLE = 1e-6
#: Called with each row as its run finishes (``write_outputs`` of a partial table, a log).
RowSink = Callable[[dict[str, Any]], None]


def estimate_seconds(runs: Sequence[RunSpec], workers: int) -> float:
    """Rough wall time of ``runs`` on ``workers``: :data:`SECONDS_PER_STEP` per simulated
    sample plus :data:`SECONDS_PER_VERIFY_SAMPLE` per pointwise sample.

    ``T = sum_runs (steps SECONDS_PER_STEP + verify_samples SECONDS_PER_VERIFY_SAMPLE) / workers``.

    Parameters
    ----------
    runs : sequence of RunSpec
        The runs.
    workers : int
        Parallel workers (at least 1 is assumed).

    Returns
    -------
    float
        The estimate [s].
    """
    total = sum(r.settings.steps() * SECONDS_PER_STEP + r.verify_samples * SECONDS_PER_VERIFY_SAMPLE for r in runs)
    return total / max(workers, 1)


def large_campaign_message(config: CampaignConfig, workers: int) -> str | None:
    """The warning for a campaign of more than :data:`LARGE_CAMPAIGN_RUNS` runs (else None).

    Parameters
    ----------
    config : CampaignConfig
        The campaign.
    workers : int
        Parallel workers, for :func:`estimate_seconds`.

    Returns
    -------
    str or None
        The message with the run count and estimated duration, or None for a small campaign.
    """
    if len(config.runs) <= LARGE_CAMPAIGN_RUNS:
        return None
    eta = estimate_seconds(config.runs, workers)
    return (f"campaign {config.name} has {len(config.runs)} runs (more than {LARGE_CAMPAIGN_RUNS}): estimated "
            f"{_format_duration(eta)} on {workers} worker(s); finished runs are kept if you stop it with Ctrl-C")


def _format_duration(s: float) -> str:
    if s < 120:
        return f"{s:.0f} s"
    if s < 7200:
        return f"{s / 60:.0f} min"
    if s < 2 * 86400:
        return f"{s / 3600:.1f} h"
    return f"{s / 86400:.1f} days"


def _run_dask(runs: Sequence[RunSpec], workers: int, scheduler: str | None, bar: Progress,
              rows: list[dict[str, Any]], sink: RowSink | None, timeout: float) -> None:
    from distributed import Client, LocalCluster
    from distributed import as_completed as dask_completed

    cluster = None
    if scheduler is None:
        with sigint_ignored():  # the workers never see Ctrl-C: the parent stops them
            cluster = LocalCluster(n_workers=workers, threads_per_worker=1, processes=True, dashboard_address=None)
        client = Client(cluster)
    else:
        try:
            client = Client(scheduler, timeout=f"{timeout}s")
        except (OSError, TimeoutError) as exc:
            raise ClgpError("scheduler", f"cannot connect to {scheduler} within {timeout:g} s: "
                            f"{type(exc).__name__}: {exc}") from None
    try:
        futures = client.map(execute_run, list(runs), pure=False)
        for fut in dask_completed(futures):
            _collect(fut.result(), rows, sink, bar)
    except KeyboardInterrupt:
        if cluster is not None:
            _kill_local_workers(cluster)  # their runs are dropped now, not finished before closing
        raise
    finally:
        client.close(timeout=2)
        if cluster is not None:
            cluster.close(timeout=2)


def _collect(row: dict[str, Any], rows: list[dict[str, Any]], sink: RowSink | None, bar: Progress) -> None:
    rows.append(row)
    if sink is not None:
        sink(row)
    bar.advance()


def pool_start_method() -> str:
    """How the process executor starts its workers: ``"fork"`` on Linux when this process runs
    no other thread, else ``"spawn"``.

    A forked worker starts with everything this process imported (CasADi, the simulation, the
    checks) and its loaded compiled functions; a spawned one starts a new interpreter and
    imports them again.  ``fork`` copies only the calling thread, so a lock another thread holds
    (logging, a Jupyter kernel's I/O) would stay locked in the worker: with another thread, and
    on macOS, whose system libraries are not fork-safe, the workers are spawned.

    Returns
    -------
    str
        ``"fork"`` or ``"spawn"``.
    """
    import multiprocessing
    import sys
    import threading

    fork = (sys.platform.startswith("linux") and "fork" in multiprocessing.get_all_start_methods()
            and threading.active_count() == 1)
    return "fork" if fork else "spawn"


def _run_process(runs: Sequence[RunSpec], workers: int, bar: Progress, rows: list[dict[str, Any]],
                 sink: RowSink | None) -> None:
    import multiprocessing

    method = pool_start_method()
    pool = ProcessPoolExecutor(max_workers=workers, mp_context=multiprocessing.get_context(method),
                               initializer=ignore_sigint)
    try:
        with sigint_blocked():  # the workers start here and inherit the blocked SIGINT
            futures = [pool.submit(execute_run, r) for r in runs]
        for fut in as_completed(futures):
            _collect(fut.result(), rows, sink, bar)
        pool.shutdown(wait=True)
    except KeyboardInterrupt:
        _terminate_workers(pool)  # their current runs are dropped now, not waited for at exit
        raise
    except BrokenProcessPool:
        guard = ("; spawned workers re-import the main module, so a script must guard its entry point with "
                 "`if __name__ == '__main__':`") if method == "spawn" else ""
        raise ClgpError("executor", f"a worker process died{guard} (or use --executor serial)") from None
    finally:
        pool.shutdown(wait=False, cancel_futures=True)  # on Ctrl-C: drop the queued runs, keep the rows


def _kill_local_workers(cluster: Any) -> None:
    """SIGKILL the worker processes of a LocalCluster (nanny -> worker process -> pid, read defensively)."""
    import signal

    for nanny in list(getattr(cluster, "workers", {}).values()):
        pid = getattr(getattr(getattr(nanny, "process", None), "process", None), "pid", None)
        if isinstance(pid, int):
            with contextlib.suppress(OSError):  # already gone
                os.kill(pid, signal.SIGKILL)


def _terminate_workers(pool: ProcessPoolExecutor) -> None:
    """SIGTERM every worker process of ``pool`` (a private attribute, read defensively)."""
    for proc in list((getattr(pool, "_processes", None) or {}).values()):
        with contextlib.suppress(OSError, AttributeError):  # already gone: nothing to stop
            proc.terminate()


def run_campaign(config: CampaignConfig, *, executor: Executor | None = None, workers: int | None = None,
                 scheduler: str | None = None, progress: bool = True, sink: RowSink | None = None,
                 scheduler_timeout: float = DEFAULT_SCHEDULER_TIMEOUT) -> CampaignResult:
    """Execute every run of ``config``; ``executor`` defaults to dask when it is installed.

    ``sink(row)`` is called as each run finishes (rows arrive in completion order), so a
    caller can write results incrementally.  Ctrl-C (KeyboardInterrupt) stops the campaign
    and returns the rows finished so far (``result.interrupted``).  A ``scheduler`` address
    is checked first (:func:`check_scheduler`, ``scheduler_timeout`` seconds).  Above
    :data:`LARGE_CAMPAIGN_RUNS` runs a warning with :func:`estimate_seconds` comes first.

    Parameters
    ----------
    config : CampaignConfig
        The campaign (:func:`~clgp_casadi.campaign.config.load_config`).
    executor : {"dask", "process", "serial"}, optional
        Default: ``"dask"`` if dask.distributed is installed, else ``"process"``.
    workers : int, optional
        Parallel workers (default ``os.cpu_count()``); ignored for ``"serial"``.
    scheduler : str, optional
        Address of a running dask scheduler (dask executor only).
    progress : bool, optional
        Show a progress bar on stderr when it is a terminal (default True; never in a log).
    sink : callable, optional
        ``sink(row)`` for each finished run.
    scheduler_timeout : float, optional
        Timeout [s] of the scheduler check (default :data:`DEFAULT_SCHEDULER_TIMEOUT`).

    Returns
    -------
    CampaignResult
        The rows sorted by run id, with executor, workers and wall time.

    Warns
    -----
    LargeCampaignWarning
        For more than :data:`LARGE_CAMPAIGN_RUNS` runs.

    Raises
    ------
    ClgpError
        If ``config`` is not a CampaignConfig, ``scheduler`` is given with a non-dask
        executor, the executor is unknown or dask is not installed for it, ``workers < 1``,
        ``scheduler_timeout`` is not positive, or the scheduler check fails.
    """
    if not isinstance(config, CampaignConfig):
        raise ClgpError("config", f"must be a CampaignConfig (load_config(path)), got {type(config).__name__}")
    if scheduler is not None and executor not in (None, "dask"):
        raise ClgpError("scheduler", f"needs the dask executor, got --executor {executor}")
    chosen = executor or ("dask" if dask_available() else "process")
    check_choice("executor", chosen, Executor)
    if chosen == "dask" and not dask_available():
        raise ClgpError("executor", "dask.distributed is not installed: pip install 'clgp-casadi[distributed]', "
                        "or use --executor process")
    n_workers = int(workers) if workers is not None else (os.cpu_count() or 1)
    if n_workers < 1:
        raise ClgpError("workers", f"must be >= 1, got {workers}")
    timeout = positive_scalar("scheduler timeout", scheduler_timeout)
    if scheduler is not None:
        scheduler = check_scheduler(scheduler, timeout)
    message = large_campaign_message(config, 1 if chosen == "serial" else n_workers)
    if message is not None:
        warnings.warn(message, LargeCampaignWarning, stacklevel=2)
    bar = Progress("campaign", total=len(config.runs), unit="runs", enabled=progress, keep=True)
    t0 = time.perf_counter()
    rows: list[dict[str, Any]] = []
    with bar, CampaignInterrupt() as stop:  # Ctrl-C stops the campaign: the finished rows are kept
        try:
            if chosen == "serial":
                for r in config.runs:
                    _collect(execute_run(r), rows, sink, bar)
            elif chosen == "process":
                _run_process(config.runs, n_workers, bar, rows, sink)
            else:
                _run_dask(config.runs, n_workers, scheduler, bar, rows, sink, timeout)
        except KeyboardInterrupt:
            stop.acknowledge()  # CampaignResult.interrupted tells it
    wall = time.perf_counter() - t0
    rows.sort(key=lambda r: r["run_id"])
    return CampaignResult(name=config.name, rows=tuple(rows), executor=chosen,
                          workers=1 if chosen == "serial" else n_workers, wall_s=wall, columns=table_columns(rows),
                          planned=len(config.runs))
