"""Where ``clgp reproduce``'s time goes: its stages in fresh processes, and the panels' parts.

``python -m benchmarks.reproduce_profile --stages OUT.json [--plain-exit]`` runs ``clgp reproduce``
in this process with marks around its stages (``run_cases``, the matplotlib preload, the wait
for the forked case worker, the panels) and writes them to OUT.json: the wall time of each mark
since the process started, and this process's and its reaped children's CPU time.
:func:`stages` runs that in fresh processes and adds the exit (from the last mark to the process
reaped), with the ``clgp`` program (:mod:`clgp_casadi.cli.program`: one BLAS thread, ``gc.freeze()``
before the shutdown) and with a plain ``sys.exit(main())`` (``--plain-exit``: BLAS threads as
numpy starts them, no freeze), interleaved.

:func:`panels` draws each Figure 3 panel in a warm process (fastest of three, CPU) and encodes
the six panels' images with the package's encoder and with Pillow's (as matplotlib's PNG).
"""
from __future__ import annotations

import argparse
import functools
import io
import json
import os
import resource
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

from benchmarks.processes import ROOT

#: The marks, in their order in one run, and the stage each one ends.
STAGES = (("imported", "start-up and imports"), ("cases_start", "loading the paper plant"),
          ("preload_start", "cases a, b, c (this process)"),
          ("preload_end", "matplotlib, its default font and mathtext parser (while d, e run in the worker)"),
          ("cases_end", "waiting for the worker's d and e (its CPU is counted here, when it is reaped)"),
          ("panels_start", "the table, the JSON"),
          ("panels_end", "the six panels (two forked workers)"))


def _cpu() -> tuple[float, float]:
    own, children = resource.getrusage(resource.RUSAGE_SELF), resource.getrusage(resource.RUSAGE_CHILDREN)
    return own.ru_utime + own.ru_stime, children.ru_utime + children.ru_stime


def _instrumented(out: Path, plain_exit: bool) -> None:
    """In the profiled process: ``clgp reproduce`` with marks; the marks go to ``out``."""
    started = float(os.environ["CLGP_PROFILE_T0"])  # time.time() of the parent just before the spawn
    marks: dict[str, dict[str, float]] = {}
    from clgp_casadi.cli import program

    if not plain_exit:
        program.one_blas_thread()  # as the program does, before numpy is imported

    def mark(name: str) -> None:
        own, children = _cpu()
        marks[name] = {"wall_s": time.time() - started, "cpu_s": own, "children_cpu_s": children}

    from clgp_casadi import cli, figure3, plotting, reproduce  # after the BLAS setting: they import numpy

    mark("imported")
    preload, plot, cases = plotting.preload, figure3.plot_figure3, reproduce.run_cases

    def timed_preload() -> None:
        if "preload_start" not in marks:
            mark("preload_start")
            preload()
            mark("preload_end")

    def timed_plot(*args: Any, **kwargs: Any) -> Any:
        mark("panels_start")
        paths = plot(*args, **kwargs)
        mark("panels_end")
        return paths

    def timed_cases(*args: Any, **kwargs: Any) -> Any:
        mark("cases_start")
        results = cases(*args, **kwargs)
        mark("cases_end")
        return results

    plotting.preload, figure3.plot_figure3, reproduce.run_cases = timed_preload, timed_plot, timed_cases
    sys.argv = ["clgp", "reproduce", "--out", str(out.parent / "figures"), "--json", str(out.parent / "run.json")]

    def write_marks() -> None:
        mark("end")
        out.write_text(json.dumps(marks))

    if plain_exit:
        status = cli.main()
        write_marks()
        sys.exit(status)
    import atexit

    atexit.register(write_marks)  # run() exits; its gc.freeze() comes before the atexit handlers
    program.run()


def _one(tmp: Path, plain_exit: bool) -> dict[str, float]:
    marks_file = tmp / "marks.json"
    marks_file.unlink(missing_ok=True)
    env = {**os.environ, "PYTHONPATH": str(ROOT), "CLGP_PROFILE_T0": repr(time.time())}
    if plain_exit:
        env.pop("OPENBLAS_NUM_THREADS", None)  # numpy's default thread pool
    cmd = [sys.executable, "-m", "benchmarks.reproduce_profile", "--stages", str(marks_file)]
    proc = subprocess.run([*cmd, *(["--plain-exit"] if plain_exit else [])], env=env, cwd=ROOT,
                          stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
    reaped = time.time() - float(env["CLGP_PROFILE_T0"])
    if proc.returncode != 0:
        raise RuntimeError(f"the profiled reproduce failed: {proc.stderr.strip()[-400:]}")
    marks = json.loads(marks_file.read_text())
    row = {"total_wall_s": reaped, "exit_wall_s": reaped - marks["end"]["wall_s"]}
    previous = {"wall_s": 0.0, "cpu_s": 0.0, "children_cpu_s": 0.0}
    for name, _ in STAGES:
        m = marks[name]
        row[f"{name}_wall_s"] = m["wall_s"] - previous["wall_s"]
        row[f"{name}_cpu_s"] = (m["cpu_s"] - previous["cpu_s"]) + (m["children_cpu_s"] - previous["children_cpu_s"])
        previous = m
    return row


def stages(repeats: int) -> dict[str, Any]:
    """Medians over ``repeats`` interleaved pairs of fresh processes (freeze, plain exit)."""
    runs: dict[str, list[dict[str, float]]] = {"clgp": [], "plain_exit": []}
    with tempfile.TemporaryDirectory() as tmp:
        for _ in range(repeats):
            runs["clgp"].append(_one(Path(tmp), plain_exit=False))
            runs["plain_exit"].append(_one(Path(tmp), plain_exit=True))
    med = {k: {f: statistics.median(r[f] for r in rows) for f in rows[0]} for k, rows in runs.items()}
    return {"median": med["clgp"], "plain_exit_median": med["plain_exit"], "repeats": repeats,
            "labels": dict(STAGES)}


def panels(repeats: int = 3) -> dict[str, Any]:
    """Each panel's CPU time in a warm process (the fastest of ``repeats``), and the zlib
    levels 3 and 6 on the six panels' images (CPU, bytes)."""
    import numpy as np
    from matplotlib.backends.backend_agg import FigureCanvasAgg

    from clgp_casadi import figure3, plotting
    from clgp_casadi.png import encode_png
    from clgp_casadi.reproduce import run_cases

    results = run_cases()
    plotting.preload()
    images: list[Any] = []
    cpu: list[float] = []
    with tempfile.TemporaryDirectory() as tmp, plotting.styled():
        for draw in figure3._PANELS:
            draw(results, Path(tmp))  # warm: the first one builds the caches the process keeps
            times = []
            for _ in range(repeats):
                t0 = time.process_time()
                draw(results, Path(tmp))
                times.append(time.process_time() - t0)
            cpu.append(min(times))
        save = figure3._save

        def keep_image(fig: Any, path: Path) -> Path:
            canvas = FigureCanvasAgg(fig)
            fig.set_dpi(plotting.STYLE["savefig.dpi"])
            canvas.draw()
            images.append(np.asarray(canvas.buffer_rgba()).copy())
            return path
        figure3._save = keep_image
        try:
            for draw in figure3._PANELS:
                draw(results, Path(tmp))
        finally:
            figure3._save = save
    png: dict[str, dict[str, float]] = {}
    encoders = {"package": lambda a: encode_png(a, level=plotting.PNG_COMPRESS_LEVEL),
                **{f"pillow_{level}": functools.partial(_pillow_png, level=level)
                   for level in (plotting.PNG_COMPRESS_LEVEL, 6)}}
    for name, encode in encoders.items():
        best, size = float("inf"), 0
        for _ in range(repeats):
            t0 = time.process_time()
            size = sum(len(encode(a)) for a in images)
            best = min(best, time.process_time() - t0)
        png[name] = {"cpu_s": best, "bytes": size}
    return {"panel_cpu_s": cpu, "panels_cpu_s": sum(cpu), "png": png, "png_level": plotting.PNG_COMPRESS_LEVEL}


def _pillow_png(rgba: Any, level: int) -> bytes:
    """Pillow's PNG of an RGBA raster (its adaptive filters), as matplotlib writes one."""
    from PIL import Image

    buf = io.BytesIO()
    Image.fromarray(rgba).save(buf, format="png", compress_level=level)
    return buf.getvalue()


if __name__ == "__main__":
    p = argparse.ArgumentParser(prog="python -m benchmarks.reproduce_profile", description=__doc__.split("\n\n")[0])
    p.add_argument("--stages", type=Path, help="(in the profiled process) write the marks here")
    p.add_argument("--plain-exit", action="store_true", help="sys.exit(main()) instead of the clgp program")
    a = p.parse_args()
    if a.stages is not None:
        _instrumented(a.stages, a.plain_exit)
    else:
        print(json.dumps({"stages": stages(3), "panels": panels()}, indent=1))
