"""Section ``process``: start-up and the whole job as operating-system processes.

* start-up: ``clgp --help`` and ``clgp models`` against ``python -c "import casadi"``
  (the floor: the package cannot start faster than CasADi imports); target <= 2x;
* the whole job: ``clgp reproduce --out DIR`` (five cases, the table and the six panels
  of Figure 3) against ``python -m benchmarks.baseline`` (the numpy / Python RK4 /
  scikit-learn baseline, five cases, no figures); target >= 10x.

Each command runs ``repeats`` times, interleaved; the medians (and the minima) of wall time
and of the child's CPU time (user + sys, less sensitive to other load on a shared machine)
are compared. ``--tree DIR`` (``python -m benchmarks.process_bench --tree DIR``) runs the
clgp commands on another checkout (PYTHONPATH=DIR), e.g. an older commit, in the same run.
"""
from __future__ import annotations

import argparse
import os
import resource
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

from benchmarks.common import format_target, header, target

TARGET_STARTUP = 2.0
TARGET_WHOLE = 10.0
ROOT = Path(__file__).resolve().parent.parent


def _run(cmd: list[str], env: dict[str, str]) -> tuple[float, float]:
    """(wall s, CPU s of the child and its waited-for children, e.g. forked workers) of
    one run of ``cmd``; raises if it fails.  It runs in the directory first on its
    PYTHONPATH: ``python -m`` puts the working directory first on ``sys.path``, so from
    ROOT a ``--tree`` run would import this checkout's package, not the tree's."""
    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    t0 = time.perf_counter()
    cwd = env.get("PYTHONPATH", str(ROOT)).split(os.pathsep)[0] or str(ROOT)
    proc = subprocess.run(cmd, env=env, cwd=cwd, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
    wall = time.perf_counter() - t0
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    if proc.returncode != 0:
        raise RuntimeError(f"{' '.join(cmd)} failed: {proc.stderr.strip()[-400:]}")
    return wall, (after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime)


def _medians(cmds: dict[str, tuple[list[str], dict[str, str]]], repeats: int) -> dict[str, dict[str, float]]:
    walls: dict[str, list[float]] = {k: [] for k in cmds}
    cpus: dict[str, list[float]] = {k: [] for k in cmds}
    for _ in range(repeats):
        for k, (cmd, env) in cmds.items():
            w, c = _run(cmd, env)
            walls[k].append(w)
            cpus[k].append(c)
    return {k: {"wall_s": statistics.median(walls[k]), "cpu_s": statistics.median(cpus[k]),
                "wall_s_min": min(walls[k]), "cpu_s_min": min(cpus[k])} for k in cmds}


def _ratios(base: dict[str, float], cand: dict[str, float]) -> dict[str, float]:
    """base / cand of the medians and of the minima, wall and CPU."""
    return {"wall": base["wall_s"] / cand["wall_s"], "cpu": base["cpu_s"] / cand["cpu_s"],
            "wall_min": base["wall_s_min"] / cand["wall_s_min"], "cpu_min": base["cpu_s_min"] / cand["cpu_s_min"]}


def _envs(tree: Path | None) -> tuple[dict[str, str], dict[str, str]]:
    base = {**os.environ, "PYTHONPATH": str(ROOT)}
    clgp = {**os.environ, "PYTHONPATH": str(tree.resolve())} if tree is not None else base
    return base, clgp


def run(quick: bool = False, tree: Path | None = None) -> dict[str, Any]:
    print(header("process: start-up (clgp --help, clgp models vs import casadi) and clgp reproduce vs "
                 "the baseline process"))
    py = sys.executable
    base_env, clgp_env = _envs(tree)
    clgp = [py, "-m", "clgp_casadi.cli"]
    startup = _medians({"import casadi": ([py, "-c", "import casadi"], clgp_env),
                        "clgp --help": ([*clgp, "--help"], clgp_env),
                        "clgp models": ([*clgp, "models"], clgp_env)}, repeats=3 if quick else 7)
    floor = startup["import casadi"]
    out: dict[str, Any] = {"tree": str(tree) if tree else None, "startup": startup, "targets": []}
    for name in ("clgp --help", "clgp models"):
        ratios = _ratios(startup[name], floor)
        r_wall, r_cpu = ratios["wall"], ratios["cpu"]
        print(f"{name}: wall {startup[name]['wall_s']:.3f} s, CPU {startup[name]['cpu_s']:.3f} s; "
              f"import casadi: wall {floor['wall_s']:.3f} s, CPU {floor['cpu_s']:.3f} s -> "
              f"{r_wall:.2f}x wall, {r_cpu:.2f}x CPU")
        out[f"{name} ratio"] = ratios
        out["targets"].append(target(f"{name} / import casadi (wall)", r_wall, TARGET_STARTUP,
                                     higher_is_better=False))
    with tempfile.TemporaryDirectory() as tmp:
        whole = _medians({"baseline": ([py, "-m", "benchmarks.baseline"], base_env),
                          "clgp reproduce": ([*clgp, "reproduce", "--out", tmp], clgp_env)},
                         repeats=1 if quick else 3)
    whole_ratio = _ratios(whole["baseline"], whole["clgp reproduce"])
    r_wall, r_cpu = whole_ratio["wall"], whole_ratio["cpu"]
    pkg = whole["clgp reproduce"]
    print(f"clgp reproduce: wall {pkg['wall_s']:.2f} s, CPU {pkg['cpu_s']:.2f} s; "
          f"baseline process: wall {whole['baseline']['wall_s']:.2f} s, CPU {whole['baseline']['cpu_s']:.2f} s -> "
          f"{r_wall:.2f}x wall, {r_cpu:.2f}x CPU")
    out.update(whole=whole, whole_ratio=whole_ratio)
    out["targets"].append(target("baseline process / clgp reproduce process (wall)", r_wall, TARGET_WHOLE))
    for t in out["targets"]:
        print(format_target(t))
    return out


if __name__ == "__main__":
    p = argparse.ArgumentParser(prog="python -m benchmarks.process_bench", description=__doc__.split("\n\n")[0])
    p.add_argument("--quick", action="store_true")
    p.add_argument("--tree", type=Path, help="run the clgp commands on this checkout (PYTHONPATH)")
    a = p.parse_args()
    run(quick=a.quick, tree=a.tree)
