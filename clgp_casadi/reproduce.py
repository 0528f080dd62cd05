"""``clgp reproduce``: the paper's cases a-e on the paper preset, table and Figure 3."""
from __future__ import annotations

import contextlib
import dataclasses
import gc
import multiprocessing
import sys
import time
from collections.abc import Callable
from concurrent.futures import Future, ProcessPoolExecutor
from pathlib import Path
from typing import Any, TextIO

from clgp_casadi.cases import CASES
from clgp_casadi.control_law import LawSettings
from clgp_casadi.cpus import usable_cpus
from clgp_casadi.loading import load_plant
from clgp_casadi.plant import Plant
from clgp_casadi.reference import Reference, as_reference
from clgp_casadi.result import SimulationResult
from clgp_casadi.signals import ignore_sigint
from clgp_casadi.simulation import SimulationSettings, simulate

PAPER_PLANT = "chowdhary2010"
#: The paper's law: Gamma_W = 3 and its explicit Euler CL step (dt Gamma lambda_max reaches 0.34
#: on this preset, inside the bound 2; the implicit default changes the table by < 1e-3 %).
PAPER_LAW = LawSettings(cl_step="explicit")


def preset_settings() -> dict[str, Any]:
    """The settings every reproduced case runs with, as JSON (the ``"settings"`` of ``clgp reproduce --json``).

    Returns
    -------
    dict[str, Any]
        ``plant``, ``T``, ``dt``, ``seed``, ``reference``, and the whole :data:`PAPER_LAW`
        (``law``) and default :class:`~clgp_casadi.simulation.SimulationSettings`
        (``simulation``).
    """
    from clgp_casadi.reference import as_reference
    from clgp_casadi.versions import plain_json

    s = SimulationSettings()
    return {"plant": PAPER_PLANT, "T": s.T, "dt": s.dt, "seed": s.sensors.seed, "reference": as_reference(None).label,
            "law": plain_json(PAPER_LAW), "simulation": plain_json(s)}


def run_cases(cases: str = "abcde", progress: Callable[[str, SimulationResult], None] | None = None,
              plant_name: str = PAPER_PLANT, parallel: bool | None = None,
              while_waiting: Callable[[], None] | None = None) -> dict[str, SimulationResult]:
    """Simulate the given cases on the paper preset (defaults of every setting, the paper's
    explicit CL step :data:`PAPER_LAW`).

    Parameters
    ----------
    cases : str
        Any of ``"abcde"``.
    progress : callable, optional
        Called with (case, result) after each run, in the order of ``cases``.
    plant_name : str
        The bundled model (default the paper's).
    parallel : bool, optional
        Simulate the cases with a GP (their refits make them the longest: d and e) in a
        process forked after the first case (its compiled functions warm) while this one
        runs the others (default: if this process may use two CPUs and can fork).  The runs
        are independent and deterministic, so the results are the same; if the worker
        fails or cannot be forked, its cases are simulated here.
    while_waiting : callable, optional
        Called once, when this process has run its own cases and waits for the worker's
        (``clgp reproduce`` imports matplotlib there); right after the last case without a
        worker.

    Returns
    -------
    dict of str to SimulationResult
    """
    plant = load_plant(plant_name)
    reference = as_reference(None, plant.channels)  # one object: the worker's results get this one
    if parallel is None:
        parallel = usable_cpus() >= 2
    offload = _offloaded_cases(cases) if parallel and "fork" in multiprocessing.get_all_start_methods() else ""
    out: dict[str, SimulationResult] = {}
    with _Offloaded(plant, reference, offload) as worker:
        for i, c in enumerate(cases):
            if c in offload and while_waiting is not None:
                while_waiting()
                while_waiting = None
            out[c] = worker.result(c) if c in offload else simulate(plant, c, law=PAPER_LAW, reference=reference)
            if i == 0:
                worker.start()
            if progress is not None:
                progress(c, out[c])
    if while_waiting is not None:
        while_waiting()
    return out


def _offloaded_cases(cases: str) -> str:
    """The cases a forked worker simulates: those with a GP after the first case, or the
    last one if none has a GP (none with fewer than three cases: the fork would cost more)."""
    if len(cases) < 3:
        return ""
    gp = "".join(c for c in cases[1:] if c in CASES and CASES[c].gp)
    return gp if 0 < len(gp) < len(cases) - 1 else cases[-1]


#: What a forked case worker simulates with (set before the fork: nothing is pickled in).
_FORKED: dict[str, Any] = {}


def _simulate_fields(case: str) -> dict[str, Any]:
    """In the worker: the result's fields but the plant and the reference (they hold
    closures and CasADi expressions; the parent attaches its own, the ones the worker was
    forked with)."""
    res = simulate(_FORKED["plant"], case, law=PAPER_LAW, reference=_FORKED["reference"])
    return {f.name: getattr(res, f.name) for f in dataclasses.fields(res) if f.name not in _ATTACHED}


#: The fields of a SimulationResult the parent attaches instead of receiving them.
_ATTACHED = ("plant", "reference")


class _Offloaded:
    """Cases simulated one after the other in a forked process (``cases`` empty: none)."""

    def __init__(self, plant: Plant, reference: Reference, cases: str) -> None:
        self.plant, self.reference, self.cases = plant, reference, cases
        self.pool: ProcessPoolExecutor | None = None
        self.futures: dict[str, Future[dict[str, Any]]] = {}

    def __enter__(self) -> _Offloaded:
        return self

    def start(self) -> None:
        """Fork the worker and hand it the cases."""
        if self.cases and self.pool is None:
            _FORKED.update(plant=self.plant, reference=self.reference)
            gc.freeze()  # the child's collections leave the inherited objects (and their pages) alone
            try:
                self.pool = ProcessPoolExecutor(1, mp_context=multiprocessing.get_context("fork"),
                                                initializer=ignore_sigint)
                self.futures = {c: self.pool.submit(_simulate_fields, c) for c in self.cases}
            except OSError:  # fork failed: simulated in this process by result()
                self.futures = {}
            finally:
                gc.unfreeze()
                _FORKED.clear()  # the child has its copy

    def result(self, case: str) -> SimulationResult:
        """The worker's result for ``case`` (simulated here if the worker failed)."""
        future = self.futures.get(case)
        if future is not None:
            # a worker that raised or died: run again here, where a real error is raised properly
            with contextlib.suppress(Exception):
                return SimulationResult(plant=self.plant, reference=self.reference, **future.result())
        return simulate(self.plant, case, law=PAPER_LAW, reference=self.reference)

    def __exit__(self, *exc: object) -> None:
        if self.pool is not None:
            self.pool.shutdown(wait=True, cancel_futures=True)


def format_table(results: dict[str, SimulationResult]) -> str:
    """The reproduction table: average and per-phase tracking error, weights, parameter error.

    Parameters
    ----------
    results : dict of str to SimulationResult

    Returns
    -------
    str
        The table, one line per case.
    """
    head = (f"{'case':<5} {'avg %':>8} {'0-10 %':>8} {'10-20 %':>8} {'20-30 %':>8}  "
            f"{'w_final':<28} {'param err %':>11} {'|u_GP|':>7} {'|u_rob|':>8}")
    lines = [head, "-" * len(head)]
    for c, r in results.items():
        m = r.metrics
        ph = m["phase_tracking_error_pct"]
        fmt = lambda v: f"{v:8.3f}" if v is not None else f"{'-':>8}"  # noqa: E731
        w = "[" + ", ".join(f"{v:.3f}" for v in m["w_final"]) + "]"
        lines.append(f"{c:<5} {m['avg_tracking_error_pct']:8.3f} {fmt(ph['0-10'])} {fmt(ph['10-20'])} "
                     f"{fmt(ph['20-30'])}  {w:<28} {m['param_error_pct_end_of_learning']:11.3f} "
                     f"{m['mean_abs_u_gp_last_phase']:7.3f} {m['mean_abs_u_rob_last_phase']:8.4f}")
    w_star = next(iter(results.values())).metrics["w_true"] if results else []
    lines.append(f"w* = {w_star}; |u_GP|, |u_rob|: means over 20-30 s")
    return "\n".join(lines)


def reproduce(out_dir: str | Path | None = "figures", stream: TextIO | None = None,
              on_results: Callable[[dict[str, SimulationResult]], None] | None = None
              ) -> dict[str, SimulationResult]:
    """Run a-e with a per-case progress line on ``stream`` (default: stderr at call time);
    write Figure 3 into ``out_dir``.

    Parameters
    ----------
    out_dir : str, Path or None
        Where the six PNG panels go (None: no figures).
    stream : text stream, optional
        For the progress lines.
    on_results : callable, optional
        Called with the results before the figures are drawn (``clgp reproduce`` prints the
        table and writes the JSON there, so an interrupt while drawing loses no result).

    Returns
    -------
    dict of str to SimulationResult
    """
    t0 = time.perf_counter()
    stream = sys.stderr if stream is None else stream

    def progress(c: str, r: SimulationResult) -> None:
        print(f"[{'abcde'.index(c) + 1}/5] case {c}: {r.metrics['avg_tracking_error_pct']:.3f} % "
              f"({r.metrics['wall_s']:.2f} s)", file=stream, flush=True)

    from clgp_casadi.plotting import preload

    # matplotlib is imported while the GP cases finish in their worker, not after them
    results = run_cases(progress=progress, while_waiting=preload if out_dir is not None else None)
    if on_results is not None:
        on_results(results)
    if out_dir is not None:
        from clgp_casadi.figure3 import plot_figure3

        paths = plot_figure3(results, out_dir)
        print(f"wrote {len(paths)} figures to {out_dir} ({time.perf_counter() - t0:.1f} s total)",
              file=stream, flush=True)
    return results
