"""Section ``process``: start-up and the whole job as operating-system processes.

* start-up: ``clgp --help`` and ``clgp models`` against ``python -c "import casadi"``
  (the floor: the package cannot start faster than CasADi imports); target <= 2x;
* the whole job: ``clgp reproduce --out DIR`` (five cases, the table and the six panels
  of Figure 3) against ``python -m benchmarks.baseline`` (the numpy / Python RK4 /
  scikit-learn baseline, five cases, no figures); target >= 10x;
* the profile of ``clgp reproduce`` (:mod:`benchmarks.reproduce_profile`): its stages in fresh
  processes, the exit with and without ``gc.freeze()``, each panel's CPU and the PNG levels.

Both trees are byte-compiled first (:func:`benchmarks.processes.byte_compiled`), as an
installed package is. Each command runs ``repeats`` times (7 for the whole job), interleaved;
the medians (and the minima) of wall time and of the child's CPU time (user + sys, less
sensitive to other load on a shared machine) are compared. ``--tree DIR``
(``python -m benchmarks.process_bench --tree DIR``) runs the clgp commands on another
checkout (PYTHONPATH=DIR), e.g. an older commit, in the same run.
"""
from __future__ import annotations

import argparse
import os
import sys
import tempfile
from pathlib import Path
from typing import Any

from benchmarks import reproduce_profile
from benchmarks.common import format_target, header, target
from benchmarks.processes import ROOT, byte_compiled, interleaved, ratios

TARGET_STARTUP = 2.0
TARGET_WHOLE = 10.0


def _envs(tree: Path | None) -> tuple[dict[str, str], dict[str, str]]:
    base = {**os.environ, "PYTHONPATH": str(ROOT)}
    clgp = {**os.environ, "PYTHONPATH": str(tree.resolve())} if tree is not None else base
    return base, clgp


def run(quick: bool = False, tree: Path | None = None) -> dict[str, Any]:
    print(header("process: start-up (clgp --help, clgp models vs import casadi) and clgp reproduce vs "
                 "the baseline process"))
    py = sys.executable
    base_env, clgp_env = _envs(tree)
    byte_compiled(ROOT, *((tree.resolve(),) if tree is not None else ()))
    clgp = [py, "-m", "clgp_casadi.cli"]
    startup = interleaved({"import casadi": ([py, "-c", "import casadi"], clgp_env),
                           "clgp --help": ([*clgp, "--help"], clgp_env),
                           "clgp models": ([*clgp, "models"], clgp_env)}, repeats=3 if quick else 7)
    floor = startup["import casadi"]
    out: dict[str, Any] = {"tree": str(tree) if tree else None, "startup": startup, "targets": []}
    for name in ("clgp --help", "clgp models"):
        rs = ratios(startup[name], floor)
        r_wall, r_cpu = rs["wall"], rs["cpu"]
        print(f"{name}: wall {startup[name]['wall_s']:.3f} s, CPU {startup[name]['cpu_s']:.3f} s; "
              f"import casadi: wall {floor['wall_s']:.3f} s, CPU {floor['cpu_s']:.3f} s -> "
              f"{r_wall:.2f}x wall, {r_cpu:.2f}x CPU")
        out[f"{name} ratio"] = rs
        out["targets"].append(target(f"{name} / import casadi (wall)", r_wall, TARGET_STARTUP,
                                     higher_is_better=False))
    with tempfile.TemporaryDirectory() as tmp:
        whole = interleaved({"baseline": ([py, "-m", "benchmarks.baseline"], base_env),
                             "clgp reproduce": ([*clgp, "reproduce", "--out", tmp], clgp_env)},
                            repeats=1 if quick else 7)
    whole_ratio = ratios(whole["baseline"], whole["clgp reproduce"])
    r_wall, r_cpu = whole_ratio["wall"], whole_ratio["cpu"]
    pkg = whole["clgp reproduce"]
    print(f"clgp reproduce: wall {pkg['wall_s']:.2f} s, CPU {pkg['cpu_s']:.2f} s; "
          f"baseline process: wall {whole['baseline']['wall_s']:.2f} s, CPU {whole['baseline']['cpu_s']:.2f} s -> "
          f"{r_wall:.2f}x wall, {r_cpu:.2f}x CPU")
    out.update(whole=whole, whole_ratio=whole_ratio)
    out["targets"].append(target("baseline process / clgp reproduce process (wall)", r_wall, TARGET_WHOLE))
    out["profile"] = reproduce_profile.stages(repeats=2 if quick else 5)
    out["panels"] = reproduce_profile.panels()
    prof = out["profile"]["median"]
    print(f"profile of clgp reproduce (medians): total {prof['total_wall_s']:.2f} s, exit {prof['exit_wall_s']:.3f} s "
          f"(plain sys.exit: {out['profile']['plain_exit_median']['exit_wall_s']:.3f} s); panels warm "
          f"{out['panels']['panels_cpu_s']:.2f} s CPU")
    for t in out["targets"]:
        print(format_target(t))
    return out


if __name__ == "__main__":
    p = argparse.ArgumentParser(prog="python -m benchmarks.process_bench", description=__doc__.split("\n\n")[0])
    p.add_argument("--quick", action="store_true")
    p.add_argument("--tree", type=Path, help="run the clgp commands on this checkout (PYTHONPATH)")
    a = p.parse_args()
    run(quick=a.quick, tree=a.tree)
