"""Section 5, memory: peak resident set size of ``clgp reproduce`` and of a 1e5-sample
``clgp verify``, against a bare ``python -c "import clgp_casadi"``.

Each command runs in a fresh child of a small wrapper process, which reports
``resource.getrusage(RUSAGE_CHILDREN).ru_maxrss`` after the child exits (KiB on Linux):
the wrapper has exactly one child, so the figure is that child's peak and no earlier run
can mask it.
"""
from __future__ import annotations

import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

from benchmarks.common import format_table, header

_WRAPPER = ("import resource, subprocess, sys\n"
            "rc = subprocess.run(sys.argv[1:], stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL).returncode\n"
            "print(rc, resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss)\n")


def peak_rss_kib(cmd: list[str], cwd: Path) -> tuple[int, int, float]:
    """(exit status, peak RSS in KiB, wall s) of ``cmd`` run in a fresh process."""
    root = str(Path(__file__).resolve().parent.parent)  # the checkout, in case it is not installed
    env = dict(os.environ, PYTHONPATH=os.pathsep.join(filter(None, [root, os.environ.get("PYTHONPATH")])))
    t0 = time.perf_counter()
    out = subprocess.run([sys.executable, "-c", _WRAPPER, *cmd], capture_output=True, text=True,
                         cwd=cwd, env=env, check=True).stdout.split()
    return int(out[0]), int(out[1]), time.perf_counter() - t0


def run(quick: bool = False) -> dict[str, Any]:
    print(header("5. memory: peak RSS (ru_maxrss of a fresh child process)"))
    py = sys.executable
    clgp = [py, "-m", "clgp_casadi.cli"]
    with tempfile.TemporaryDirectory(prefix="clgp_bench_mem_") as tmp:
        cmds = {
            "python -c 'import clgp_casadi' (baseline)": [py, "-c", "import clgp_casadi"],
            "clgp reproduce --out DIR": [*clgp, "reproduce", "--out", str(Path(tmp) / "figs")],
            "clgp verify chowdhary2010 --samples 100000": [*clgp, "verify", "chowdhary2010", "--samples", "100000"],
            "clgp verify chowdhary2010 --samples 100000 --no-trajectories":
                [*clgp, "verify", "chowdhary2010", "--samples", "100000", "--no-trajectories"],
        }
        rows = []
        for name, cmd in cmds.items():
            rc, kib, wall = peak_rss_kib(cmd, Path(tmp))
            rows.append({"command": name, "exit": rc, "peak_rss_mib": kib / 1024, "wall_s": wall})
    base = rows[0]["peak_rss_mib"]
    for r in rows:
        r["vs_import"] = r["peak_rss_mib"] / base
        r["above_import_mib"] = r["peak_rss_mib"] - base
    print(format_table(rows, [("command", "command", ""), ("exit", "exit", "d"),
                              ("peak_rss_mib", "peak RSS MiB", ".1f"), ("vs_import", "vs import", ".2f"),
                              ("above_import_mib", "+MiB", ".1f"), ("wall_s", "wall s", ".1f")]))
    return {"rows": rows, "targets": []}
