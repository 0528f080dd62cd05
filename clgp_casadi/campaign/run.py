"""Running a campaign: each run simulates and verifies, on dask.distributed or local processes.

A TOML file (``clgp campaign CONFIG``) names the plants and the swept values; the run
list is the Cartesian product, in this order (the run id is the position)::

    plants x cases x gains x gamma x rho x robust_mode x disturbance_scale
           x amplitude x omega x seeds

Each run simulates its case (metrics of ``clgp simulate --json``), runs the static and
pointwise checks of :func:`clgp_casadi.verification.verify` (``verify_samples`` points,
default 1e4) and the trajectory check on its own simulated run.  The seed drives
everything random: the verification samples and, if ``x0_spread > 0``, the initial state
``x0 ~ U[-x0_spread, x0_spread]^n``.  Rows are sorted by run id, so every executor
(``dask``, ``process``, ``serial``) gives the same table except the timing columns
(:data:`TIMING_COLUMNS`).  See docs/verification.md for the file format.
"""
from __future__ import annotations

import contextlib
import csv
import json
import os
import sys
import time
import warnings
from collections.abc import Iterator, Sequence
from concurrent.futures import ProcessPoolExecutor, as_completed
from concurrent.futures.process import BrokenProcessPool
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from clgp_casadi.campaign.config import CampaignConfig, Executor, RunSpec
from clgp_casadi.errors import ClgpError, SimulationDiverged

if TYPE_CHECKING:
    pass

# -- one run --------------------------------------------------------------------------
#: BLAS thread settings of every campaign worker.  The GP hyperparameter fit's last digits
#: depend on the BLAS thread count; dask's nanny starts workers with these same values.
SINGLE_THREAD_ENV = {"OMP_NUM_THREADS": "1", "OPENBLAS_NUM_THREADS": "1", "MKL_NUM_THREADS": "1"}


@contextlib.contextmanager
def _single_threaded_blas() -> Iterator[None]:
    """Limit BLAS to one thread in this process if threadpoolctl is importable (it is not a
    dependency; without it the serial executor may differ from the others in the last digits)."""
    try:
        from threadpoolctl import threadpool_limits
    except ImportError:
        yield
        return
    with threadpool_limits(limits=1):
        yield


def execute_run(spec: RunSpec) -> dict[str, Any]:
    """Simulate and verify one run; returns its table row (never raises for a failed run)."""
    with _single_threaded_blas():
        return _execute_run(spec)


def _execute_run(spec: RunSpec) -> dict[str, Any]:
    from clgp_casadi.design import design
    from clgp_casadi.loading import load_plant
    from clgp_casadi.reference import Reference
    from clgp_casadi.simulation import RankConditionWarning, simulate
    from clgp_casadi.verification.checks import trajectory_check, verify

    row: dict[str, Any] = {
        "run_id": spec.run_id, "plant": spec.plant, "case": spec.case,
        "gains": ";".join(f"{v:.10g}" for v in spec.gains), "gamma": spec.law.gamma, "rho": spec.law.robust.rho,
        "robust_mode": spec.law.robust.mode, "disturbance_scale": spec.settings.disturbance_scale,
        "amplitude": spec.amplitude, "omega": spec.omega, "seed": spec.seed, "status": "ok", "message": "",
    }
    try:
        plant = load_plant(spec.plant)
        des = design(plant, gains=list(spec.gains))
        rng = np.random.default_rng(spec.seed)
        x0 = tuple(rng.uniform(-spec.x0_spread, spec.x0_spread, plant.order)) if spec.x0_spread > 0 else None
        settings = replace(spec.settings, x0=x0)
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always")
            res = simulate(plant, spec.case, design=des, reference=Reference.sinusoid(spec.amplitude, spec.omega),
                           law=spec.law, settings=settings)
        row["rank_warning"] = any(issubclass(w.category, RankConditionWarning) for w in caught)
        row.update(_metric_columns(res.metrics))
        rep = verify(plant, des, samples=spec.verify_samples, box=spec.box, law=spec.law, seed=spec.seed,
                     trajectories=False)
        if spec.verify_trajectories:
            tc = trajectory_check(res, spec.law.gamma, settings.learning_end, spec.floor_factor)
            rep = replace(rep, trajectories=(tc,))
            row["composite_fraction"] = tc.composite_fraction
        j = rep.to_json()
        row.update({k: j[k] for k in ("passed", "hurwitz", "p_min_eig", "lyap_residual", "samples", "violations",
                                      "max_vdot_over_e2", "trajectory_decrease_fraction")})
        row["verify_wall_s"] = rep.wall_s
    except SimulationDiverged as exc:
        row.update(status="diverged", message=str(exc), passed=False)
    except Exception as exc:  # noqa: BLE001 - a failed run is a row of the table, not a crashed campaign
        row.update(status="error", message=f"{type(exc).__name__}: {exc}", passed=False)
    return row


def _metric_columns(m: dict[str, Any]) -> dict[str, Any]:
    out = {"avg_tracking_error_pct": m["avg_tracking_error_pct"]}
    out.update({f"tracking_error_pct_{k}": v for k, v in m["phase_tracking_error_pct"].items()})
    out.update({"param_error_pct_end_of_learning": m["param_error_pct_end_of_learning"],
                "stack_size": m["stack"]["size"], "stack_rank": m["stack"]["rank"],
                "stack_lambda_min": m["stack"]["lambda_min"], "stack_time_constant_s": m["stack"]["time_constant_s"],
                "mean_abs_u_gp_last_phase": m["mean_abs_u_gp_last_phase"],
                "mean_abs_u_rob_last_phase": m["mean_abs_u_rob_last_phase"],
                "w_final": json.dumps(m["w_final"]), "sim_wall_s": m["wall_s"]})
    return out


# -- execution ------------------------------------------------------------------------
class _Progress:
    """A plain-text progress bar on stderr."""

    def __init__(self, total: int, enabled: bool) -> None:
        self.total, self.enabled, self.done, self.t0 = total, enabled, 0, time.perf_counter()

    def step(self) -> None:
        self.done += 1
        if self.enabled:
            frac = self.done / max(self.total, 1)
            bar = "#" * int(30 * frac)
            el = time.perf_counter() - self.t0
            sys.stderr.write(f"\r[{bar:<30}] {self.done}/{self.total} runs, {el:.1f} s")
            if self.done == self.total:
                sys.stderr.write("\n")
            sys.stderr.flush()


def dask_available() -> bool:
    try:
        import distributed  # noqa: F401
    except ImportError:
        return False
    return True


def _run_dask(runs: Sequence[RunSpec], workers: int, scheduler: str | None, bar: _Progress) -> list[dict[str, Any]]:
    from distributed import Client, LocalCluster
    from distributed import as_completed as dask_completed

    cluster = None
    if scheduler is None:
        cluster = LocalCluster(n_workers=workers, threads_per_worker=1, processes=True, dashboard_address=None)
        client = Client(cluster)
    else:
        client = Client(scheduler)
    try:
        futures = client.map(execute_run, list(runs), pure=False)
        rows = []
        for fut in dask_completed(futures):
            rows.append(fut.result())
            bar.step()
        return rows
    finally:
        client.close()
        if cluster is not None:
            cluster.close()


def _run_process(runs: Sequence[RunSpec], workers: int, bar: _Progress) -> list[dict[str, Any]]:
    import multiprocessing

    rows = []
    saved = {k: os.environ.get(k) for k in SINGLE_THREAD_ENV}
    os.environ.update(SINGLE_THREAD_ENV)  # inherited by the spawned workers at start-up
    try:
        with ProcessPoolExecutor(max_workers=workers, mp_context=multiprocessing.get_context("spawn")) as pool:
            for fut in as_completed([pool.submit(execute_run, r) for r in runs]):
                rows.append(fut.result())
                bar.step()
    except BrokenProcessPool:
        raise ClgpError("executor", "a worker process died; spawned workers re-import the main module, so a "
                        "script must guard its entry point with `if __name__ == '__main__':` "
                        "(or use --executor serial)") from None
    finally:
        for k, v in saved.items():
            if v is None:
                os.environ.pop(k, None)
            else:
                os.environ[k] = v
    return rows


@dataclass(frozen=True)
class CampaignResult:
    """The table (rows sorted by run id) and how it was produced."""

    name: str
    rows: tuple[dict[str, Any], ...]
    executor: str
    workers: int
    wall_s: float
    columns: tuple[str, ...] = field(default=())

    @property
    def all_passed(self) -> bool:
        return all(r.get("status") == "ok" and r.get("passed") for r in self.rows)

    @property
    def runs_per_minute(self) -> float:
        return 60.0 * len(self.rows) / self.wall_s if self.wall_s > 0 else float("nan")

    def worst_first(self) -> list[dict[str, Any]]:
        """Failed runs first, then most violations, lowest trajectory fraction, largest error."""
        def key(r: dict[str, Any]) -> tuple[Any, ...]:
            frac = r.get("trajectory_decrease_fraction")
            return (r.get("status") == "ok", bool(r.get("passed")), -(r.get("violations") or 0),
                    1.0 if frac is None else frac, -(r.get("avg_tracking_error_pct") or 0.0), r["run_id"])
        return sorted(self.rows, key=key)

    def summary_text(self, top: int = 10) -> str:
        n_fail = sum(1 for r in self.rows if not (r.get("status") == "ok" and r.get("passed")))
        head = (f"campaign {self.name}: {len(self.rows)} runs, {n_fail} failed or unverified; "
                f"{self.executor} executor, {self.workers} workers, {self.wall_s:.1f} s "
                f"({self.runs_per_minute:.1f} runs/min)")
        cols = ["run_id", "plant", "case", "gains", "gamma", "rho", "disturbance_scale", "amplitude", "omega",
                "seed", "status", "violations", "max_vdot_over_e2", "trajectory_decrease_fraction",
                "avg_tracking_error_pct"]
        lines = [head, "", "worst runs first:", "", "| " + " | ".join(cols) + " |", "|" + "---|" * len(cols)]
        for r in self.worst_first()[:top]:
            lines.append("| " + " | ".join(_fmt(r.get(c)) for c in cols) + " |")
        return "\n".join(lines)


def _fmt(v: Any) -> str:
    if isinstance(v, float):
        return f"{v:.4g}"
    return "" if v is None else str(v)


def run_campaign(config: CampaignConfig, *, executor: Executor | None = None, workers: int | None = None,
                 scheduler: str | None = None, progress: bool = True) -> CampaignResult:
    """Execute every run of ``config``; ``executor`` defaults to dask when it is installed."""
    if scheduler is not None and executor not in (None, "dask"):
        raise ClgpError("scheduler", f"needs the dask executor, got --executor {executor}")
    chosen = executor or ("dask" if dask_available() else "process")
    if chosen not in ("dask", "process", "serial"):
        raise ClgpError("executor", f"must be dask, process or serial, got {chosen!r}")
    if chosen == "dask" and not dask_available():
        raise ClgpError("executor", "dask.distributed is not installed: pip install 'clgp-casadi[distributed]', "
                        "or use --executor process")
    n_workers = int(workers) if workers is not None else (os.cpu_count() or 1)
    if n_workers < 1:
        raise ClgpError("workers", f"must be >= 1, got {workers}")
    bar = _Progress(len(config.runs), progress)
    t0 = time.perf_counter()
    if chosen == "serial":
        rows = []
        for r in config.runs:
            rows.append(execute_run(r))
            bar.step()
    elif chosen == "process":
        rows = _run_process(config.runs, n_workers, bar)
    else:
        rows = _run_dask(config.runs, n_workers, scheduler, bar)
    wall = time.perf_counter() - t0
    rows.sort(key=lambda r: r["run_id"])
    return CampaignResult(name=config.name, rows=tuple(rows), executor=chosen,
                          workers=1 if chosen == "serial" else n_workers, wall_s=wall, columns=_columns(rows))


def _columns(rows: Sequence[dict[str, Any]]) -> tuple[str, ...]:
    first = list(rows[0]) if rows else []
    rest = sorted({k for r in rows for k in r} - set(first))
    return tuple(first + rest)


def write_outputs(result: CampaignResult, out_dir: str | Path) -> list[Path]:
    """results.csv (all rows, by run id; floats at full precision), summary.md, and
    results.parquet when pyarrow happens to be importable."""
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    csv_path = out / "results.csv"
    with csv_path.open("w", newline="") as fh:
        writer = csv.DictWriter(fh, fieldnames=list(result.columns))
        writer.writeheader()
        for r in result.rows:
            writer.writerow({k: ("" if r.get(k) is None else repr(r[k]) if isinstance(r.get(k), float) else r[k])
                             for k in result.columns})
    md = out / "summary.md"
    md.write_text(result.summary_text(top=len(result.rows)) + "\n")
    paths = [csv_path, md]
    try:
        import pyarrow as pa
        import pyarrow.parquet as pq
    except ImportError:
        return paths
    pq.write_table(pa.Table.from_pylist([{k: r.get(k) for k in result.columns} for r in result.rows]),
                   out / "results.parquet")
    return paths + [out / "results.parquet"]
