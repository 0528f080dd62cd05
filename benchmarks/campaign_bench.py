"""Section ``campaign``: a 16-run sweep on the machine's cores, serial against the process
executor and against Dask, as whole ``clgp campaign`` processes.

The sweep is ``examples/campaign.toml`` (two plants x two gammas x two rhos x two seeds of
case e, each run simulated and verified).  Per interleaved round:

* ``serial``: ``--executor serial`` (the baseline);
* ``process``: ``--executor process --workers W``, workers forked for this campaign;
* ``dask, persistent cluster``: ``--scheduler ADDRESS`` of a ``dask scheduler`` and W
  single-threaded ``dask worker --preload clgp_casadi.campaign.worker`` processes
  (:mod:`benchmarks.dask_cluster`), started once before the rounds and warmed by one campaign,
  as a cluster that outlives campaigns is used;
* ``dask, LocalCluster``: ``--executor dask --workers W``, a cluster started and stopped by
  each campaign (reported; its start-up is most of a sweep this short).

In the same rounds, a CPU-bound Python loop in one process and in W processes at once
(:func:`benchmarks.processes.spin_commands`) measures what the host gives W processes of that
kind of work: a reference for the executors' ratios (a 2-vCPU virtual machine gives less than
2), not a bound (a campaign's runs spend much of their time in compiled code, which a shared
core may serve differently).

The compile cache is warm (a first serial campaign fills it) and the package byte-compiled.
Every executor's table must equal the serial one but for the timing columns, or the section
fails.  Targets: the process
executor and the persistent cluster at least 1.6x serial (medians of the wall time).
"""
from __future__ import annotations

import argparse
import json
import os
import sys
import tempfile
from pathlib import Path
from typing import Any

from benchmarks.common import format_target, header, target
from benchmarks.dask_cluster import local_cluster
from benchmarks.processes import (
    ROOT,
    Command,
    byte_compiled,
    interleaved,
    parallel_capacity,
    ratios,
    run_command,
    spin_commands,
)

TARGET = 1.6
CONFIG = ROOT / "examples" / "campaign.toml"


def _rows(out: Path) -> list[dict[str, Any]]:
    from clgp_casadi.campaign.config import TIMING_COLUMNS

    rows = [json.loads(line) for line in (out / "results.jsonl").read_text().splitlines()]
    return sorted(({k: v for k, v in r.items() if k not in TIMING_COLUMNS} for r in rows), key=lambda r: r["run_id"])


def run(quick: bool = False) -> dict[str, Any]:
    workers = min(2, os.cpu_count() or 1)
    print(header(f"campaign: {CONFIG.name} (16 runs) on {workers} workers, serial vs process and Dask executors"))
    with tempfile.TemporaryDirectory() as tmp_name:
        tmp = Path(tmp_name)
        env = {**os.environ, "PYTHONPATH": str(ROOT), "CLGP_CACHE_DIR": os.environ.get("CLGP_CACHE_DIR")
               or str(tmp / "cache")}

        def campaign(name: str, *args: str) -> Command:
            return ([sys.executable, "-m", "clgp_casadi.cli", "campaign", str(CONFIG), "--out", str(tmp / name),
                     "--force", "--no-progress", *args], env)

        cmds = {"serial": campaign("serial", "--executor", "serial"),
                "process": campaign("process", "--executor", "process", "--workers", str(workers))}
        byte_compiled(ROOT)
        run_command(*cmds["serial"])  # fills the compile cache
        with local_cluster(workers, env, tmp, preload="clgp_casadi.campaign.worker") as address:
            cmds["dask, persistent cluster"] = campaign("dask_persistent", "--scheduler", address)
            run_command(*cmds["dask, persistent cluster"])  # the workers load their libraries once
            cmds["dask, LocalCluster"] = campaign("dask_local", "--executor", "dask", "--workers", str(workers))
            spin = spin_commands(workers, env)
            times = interleaved({**cmds, **spin}, repeats=2 if quick else 5)
        expected = _rows(tmp / "serial")
        identical = {k: _rows(tmp / cmd[0][cmd[0].index("--out") + 1]) == expected for k, cmd in cmds.items()}
    if not all(identical.values()):
        raise RuntimeError(f"an executor's table differs from serial's: {identical}")
    capacity = parallel_capacity(times, workers)
    out: dict[str, Any] = {"workers": workers, "runs": len(expected), "times": times, "identical": identical,
                           "ratio": {}, "capacity": capacity, "targets": []}
    base = times["serial"]
    print(f"serial: wall {base['wall_s']:.2f} s median, {base['wall_s_min']:.2f} s min")
    print(f"the host's parallel capacity ({workers} spinning processes against 1): {capacity['wall']:.2f}x (medians)")
    for k in cmds:
        if k == "serial":
            continue
        r = out["ratio"][k] = ratios(base, times[k])
        r["of_capacity"] = r["wall"] / capacity["wall"]
        print(f"{k}: wall {times[k]['wall_s']:.2f} s median, {times[k]['wall_s_min']:.2f} s min -> "
              f"{r['wall']:.2f}x (medians), {r['wall_min']:.2f}x (minima) serial, {r['of_capacity']:.0%} of the "
              f"host's capacity; table identical to serial's")
        if k != "dask, LocalCluster":
            out["targets"].append(target(f"serial / {k} (wall, medians)", r["wall"], TARGET))
    for t in out["targets"]:
        print(format_target(t))
    return out


if __name__ == "__main__":
    p = argparse.ArgumentParser(prog="python -m benchmarks.campaign_bench", description=__doc__.split("\n\n")[0])
    p.add_argument("--quick", action="store_true")
    run(quick=p.parse_args().quick)
