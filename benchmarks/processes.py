"""Whole commands as operating-system processes: wall and CPU time, interleaved rounds, ratios.

The CPU time is the child's and its waited-for children's (forked or spawned workers) user +
sys time, less sensitive to other load on a shared machine than the wall time.
"""
from __future__ import annotations

import compileall
import os
import resource
import statistics
import subprocess
import time
from pathlib import Path
from typing import Any

ROOT = Path(__file__).resolve().parent.parent
#: A command and its environment.
Command = tuple[list[str], dict[str, str]]


def byte_compiled(*trees: Path) -> None:
    """Write the bytecode of each tree's ``clgp_casadi`` and ``benchmarks`` packages (``compileall``),
    so the timed processes load it as from an installed package (pip compiles at install) instead
    of compiling the sources in every process, as a checkout does under PYTHONDONTWRITEBYTECODE."""
    for tree in trees:
        for package in ("clgp_casadi", "benchmarks"):
            if (tree / package).is_dir():
                compileall.compile_dir(str(tree / package), quiet=1)


def run_command(cmd: list[str], env: dict[str, str]) -> tuple[float, float]:
    """(wall s, CPU s of the child and its waited-for children) of one run of ``cmd``; raises
    if it fails.  It runs in the directory first on its PYTHONPATH: ``python -m`` puts the
    working directory first on ``sys.path``, so from ROOT a run on another checkout would
    import this checkout's package, not that one's."""
    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    t0 = time.perf_counter()
    cwd = env.get("PYTHONPATH", str(ROOT)).split(os.pathsep)[0] or str(ROOT)
    proc = subprocess.run(cmd, env=env, cwd=cwd, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
    wall = time.perf_counter() - t0
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    if proc.returncode != 0:
        raise RuntimeError(f"{' '.join(cmd)} failed: {proc.stderr.strip()[-400:]}")
    return wall, (after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime)


def interleaved(cmds: dict[str, Command], repeats: int) -> dict[str, dict[str, Any]]:
    """``repeats`` rounds, each running every command once in turn: per command the median and
    the minimum of wall and CPU time (``wall_s``, ``cpu_s``, ``wall_s_min``, ``cpu_s_min``)
    and every round's times (``walls``, ``cpus``)."""
    walls: dict[str, list[float]] = {k: [] for k in cmds}
    cpus: dict[str, list[float]] = {k: [] for k in cmds}
    for _ in range(repeats):
        for k, (cmd, env) in cmds.items():
            w, c = run_command(cmd, env)
            walls[k].append(w)
            cpus[k].append(c)
    return {k: {"wall_s": statistics.median(walls[k]), "cpu_s": statistics.median(cpus[k]),
                "wall_s_min": min(walls[k]), "cpu_s_min": min(cpus[k]), "walls": walls[k], "cpus": cpus[k]}
            for k in cmds}


def ratios(base: dict[str, float], cand: dict[str, float]) -> dict[str, float]:
    """base / cand of the medians and of the minima, wall and CPU."""
    return {"wall": base["wall_s"] / cand["wall_s"], "cpu": base["cpu_s"] / cand["cpu_s"],
            "wall_min": base["wall_s_min"] / cand["wall_s_min"], "cpu_min": base["cpu_s_min"] / cand["cpu_s_min"]}


def spin_commands(workers: int, env: dict[str, str], iterations: int = 8_000_000) -> dict[str, Command]:
    """Two commands for :func:`interleaved` that measure the host's parallel capacity: the same
    CPU-bound loop (:mod:`benchmarks.spin`) in one process (``"spin, 1 process"``) and in ``workers`` processes at once
    (``"spin, W processes"``); see :func:`parallel_capacity`."""
    import sys

    spin = [sys.executable, "-m", "benchmarks.spin"]
    return {"spin, 1 process": ([*spin, "1", str(iterations)], env),
            f"spin, {workers} processes": ([*spin, str(workers), str(iterations)], env)}


def parallel_capacity(times: dict[str, dict[str, Any]], workers: int) -> dict[str, float]:
    """The throughput of ``workers`` CPU-bound Python processes against one, from
    :func:`spin_commands`' times: ``workers * t(1 process) / t(workers processes)`` of the
    medians (``workers`` on a host that gives every process its own core).  A reference for a
    parallel executor's speed-up over serial on the same host, not a bound: other work shares a
    core differently.  Minima are not compared: a lucky single run would put the ratio above
    ``workers``."""
    one, many = times["spin, 1 process"], times[f"spin, {workers} processes"]
    return {"wall": workers * one["wall_s"] / many["wall_s"]}
