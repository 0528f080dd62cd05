"""``python -m benchmarks [--quick] [--only SECTION ...]``: print the tables, write results.json.

Sections: ``whole`` (run_cases vs a numpy/scikit-learn baseline), ``gp`` (fit, predict,
window update vs scikit-learn), ``step`` (one control step: generated C, compiled library,
CasADi VM, numpy; achieved GFLOP/s), ``scaling`` (wall time vs T, n, m, N), ``memory``
(peak RSS), ``learning`` (implicit vs explicit CL step, cost of ``--reference auto``),
``process`` (start-up of ``clgp --help``/``clgp models`` vs ``import casadi``, and
``clgp reproduce`` vs the baseline as whole processes),
``interface`` (cost of noise, ``--accel estimated`` and the actuator options),
``loop`` (``simulate`` per sample, compiled runtime vs the Python loop of git ref 22a63bb, and
the first-run compile overhead), ``gp_mean`` (the runtime step's GP mean: generated blocks vs a
kernel call per point, -O2 and -O3), ``user_loop`` (``Controller.step`` in a 1 kHz Python loop: median,
p99, max),
``mcu`` (flash, RAM and instructions per clgp_step / refit on an emulated Cortex-M4F and M7),
``campaign`` (a 16-run sweep: serial vs the process executor and Dask, as whole processes),
``refit`` (the C learner's cold and warm refits against scikit-learn's fit, N = 25..500).
Every figure is a ratio against a baseline measured in the same run; nothing
asserts a wall time. With ``--only``, the other sections of an existing results.json are
kept, so a section can be rerun when the machine is quieter.
"""
from __future__ import annotations

import argparse
import datetime as dt
import importlib
import json
import sys
import time
from pathlib import Path
from typing import Any

from benchmarks.common import format_target, load, machine

SECTIONS = {"whole": "benchmarks.whole_job", "gp": "benchmarks.gp_bench", "step": "benchmarks.step_bench",
            "scaling": "benchmarks.scaling", "memory": "benchmarks.memory", "learning": "benchmarks.learning_bench",
            "process": "benchmarks.process_bench",
            "codegen": "benchmarks.codegen_bench", "interface": "benchmarks.interface_bench",
            "loop": "benchmarks.loop_bench", "gp_mean": "benchmarks.gp_mean_bench",
            "user_loop": "benchmarks.user_loop_bench", "mcu": "benchmarks.mcu_bench",
            "campaign": "benchmarks.campaign_bench", "refit": "benchmarks.refit_bench"}
RESULTS = Path(__file__).with_name("results.json")


def _jsonable(obj: Any) -> Any:
    if isinstance(obj, dict):
        return {str(k): _jsonable(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [_jsonable(v) for v in obj]
    if hasattr(obj, "item") and getattr(obj, "ndim", 1) == 0:  # numpy scalar
        return obj.item()
    if hasattr(obj, "tolist"):
        return obj.tolist()
    if isinstance(obj, float) and obj != obj:
        return None
    return obj


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="python -m benchmarks", description=__doc__.split("\n\n")[0])
    p.add_argument("--quick", action="store_true", help="fewer repeats and sizes (about two minutes instead of three)")
    p.add_argument("--only", action="append", choices=sorted(SECTIONS), metavar="SECTION",
                   help=f"run only this section (repeatable): {', '.join(SECTIONS)}")
    p.add_argument("--out", type=Path, default=RESULTS, help=f"results file (default {RESULTS})")
    args = p.parse_args(argv)
    chosen = args.only or list(SECTIONS)
    results: dict[str, Any] = {}
    if args.only and args.out.exists():
        try:
            results = json.loads(args.out.read_text())
        except json.JSONDecodeError:
            results = {}
    results.setdefault("sections", {})
    results["machine"] = None
    info = results["machine"] = machine()
    print(f"machine: {info['cpu']}, nproc {info['nproc']}, python {info['python']}, numpy {info['numpy']}, "
          f"casadi {info['casadi']}, BLAS {info['blas']}")
    t_all = time.perf_counter()
    for name in chosen:
        module = importlib.import_module(SECTIONS[name])
        t0, load0 = time.perf_counter(), load()
        out = module.run(quick=args.quick)
        out.update({"wall_s": time.perf_counter() - t0, "quick": args.quick, "loadavg_start": load0,
                    "loadavg_end": load(), "date": dt.datetime.now().isoformat(timespec="seconds"),
                    "machine": info})
        results["sections"][name] = _jsonable(out)
        args.out.write_text(json.dumps(results, indent=1, allow_nan=False) + "\n")
    print("\n== targets ==")
    for name in chosen:
        for t in results["sections"][name].get("targets", []):
            print(f"[{name}] " + format_target(t))
    print(f"\nwrote {args.out} ({time.perf_counter() - t_all:.0f} s); docs/performance.md: python -m benchmarks.report")
    return 0


if __name__ == "__main__":
    sys.exit(main())
