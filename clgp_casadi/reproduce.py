"""``clgp reproduce``: the paper's cases a-e on the paper preset, table and Figure 3."""
from __future__ import annotations

import sys
import time
from collections.abc import Callable
from pathlib import Path
from typing import TextIO

from clgp_casadi.control_law import LawSettings
from clgp_casadi.loading import load_plant
from clgp_casadi.result import SimulationResult
from clgp_casadi.simulation import simulate

PAPER_PLANT = "chowdhary2010"
#: The paper's law: Gamma_W = 3 and its explicit Euler CL step (dt Gamma lambda_max reaches 0.34
#: on this preset, inside the bound 2; the implicit default changes the table by < 1e-3 %).
PAPER_LAW = LawSettings(cl_step="explicit")


def run_cases(cases: str = "abcde", progress: Callable[[str, SimulationResult], None] | None = None,
              plant_name: str = PAPER_PLANT) -> dict[str, SimulationResult]:
    """Simulate the given cases on the paper preset (defaults of every setting, the paper's
    explicit CL step :data:`PAPER_LAW`).

    Parameters
    ----------
    cases : str
        Any of ``"abcde"``.
    progress : callable, optional
        Called with (case, result) after each run.
    plant_name : str
        The bundled model (default the paper's).

    Returns
    -------
    dict of str to SimulationResult
    """
    plant = load_plant(plant_name)
    out: dict[str, SimulationResult] = {}
    for c in cases:
        out[c] = simulate(plant, c, law=PAPER_LAW)
        if progress is not None:
            progress(c, out[c])
    return out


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


def reproduce(out_dir: str | Path | None = "figures", stream: TextIO | None = None) -> dict[str, SimulationResult]:
    """Run a-e with a per-case progress line on ``stream`` (default: stderr at call time);
    write Figure 3 into ``out_dir``.

    Parameters
    ----------
    out_dir : str, Path or None
        Where the six PNG panels go (None: no figures).
    stream : text stream, optional
        For the progress lines.

    Returns
    -------
    dict of str to SimulationResult
    """
    t0 = time.perf_counter()
    stream = sys.stderr if stream is None else stream

    def progress(c: str, r: SimulationResult) -> None:
        print(f"[{'abcde'.index(c) + 1}/5] case {c}: {r.metrics['avg_tracking_error_pct']:.3f} % "
              f"({r.metrics['wall_s']:.2f} s)", file=stream, flush=True)

    results = run_cases(progress=progress)
    if out_dir is not None:
        from clgp_casadi.plotting import plot_figure3

        paths = plot_figure3(results, out_dir)
        print(f"wrote {len(paths)} figures to {out_dir} ({time.perf_counter() - t0:.1f} s total)",
              file=stream, flush=True)
    return results
