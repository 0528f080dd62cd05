"""The GP mean in the runtime's step: blocks of the generated ``gp_mean_block`` vs a call per point.

``python -m benchmarks --only gp_mean``. ``clgp_step`` evaluates u_GP = sf2 sum_j alpha_j
exp(sum_i c_i (x_i - X_ji)^2) over the published window. The runtime calls the generated
``{plant}_gp_mean_block`` (the kernel's mean expression over 8 points, c_i and sf2 formed
once per block); the form it replaced called the generated kernel once per point. Both are
generated from the one kernel expression (:mod:`clgp_casadi.gp.kernel`) and timed in one C
program (:file:`benchmarks/gp_mean_timing.c`, rounds interleaved) linked with a generated
project's runtime (``clgp_window_mean`` itself), all built at ``-O2`` and at ``-O3`` (the
runtime's own level), for the paper plant's n = 2 and the chain's n = 8, at N = 25, 50, 100,
200. The figures are ns per mean (min and median over the
rounds) and their ratio; the program also reports the largest relative difference of the two
forms over 64 test points of a well-conditioned window (weights of one sign), and the cost of
libm's ``exp`` alone in the same rounds: the floor of any scalar form, one exp per point.
"""
from __future__ import annotations

import json
import subprocess
import tempfile
from pathlib import Path
from typing import Any

from benchmarks.common import format_table, header, target
from benchmarks.plants import chain_plant
from clgp_casadi import load_plant
from clgp_casadi.c_compiler import require_compiler
from clgp_casadi.codegen.controller import generate_controller
from clgp_casadi.runtime.functions import GP_MEAN_BLOCK

HERE = Path(__file__).resolve().parent
SIZES = (25, 50, 100, 200)


def _build(tmp: Path, plant: Any, level: str) -> Path:
    """The timing program linked with a generated project's runtime objects, built at ``level``."""
    res = generate_controller(plant, tmp / f"{plant.name}{level}", gp_points=max(SIZES))
    d = res.directory
    objects = ["clgp_linalg.o", "clgp_stack.o", "clgp_learner.o", f"{plant.name}_controller.o"]
    subprocess.run(["make", "-s", "-C", str(d), f"CFLAGS={level}", *objects], check=True, capture_output=True)
    exe = d / "gp_mean_timing"
    subprocess.run([require_compiler(), level, "-std=c99", "-Wall", "-Wextra", "-Werror", "-pedantic",
                    "-Wno-unused-parameter", f"-I{d}", str(HERE / "gp_mean_timing.c"), *[str(d / o) for o in objects],
                    "-o", str(exe), "-lm"], check=True)
    return exe


def _measure(quick: bool) -> list[dict[str, Any]]:
    rows: list[dict[str, Any]] = []
    with tempfile.TemporaryDirectory(prefix="clgp-gp-mean-") as tmp:
        for plant in (load_plant("chowdhary2010"), chain_plant(8)):
            n = plant.n
            for level in ("-O2", "-O3"):
                exe = _build(Path(tmp), plant, level)
                for N in ((50, 100) if quick else SIZES):
                    calls = max(2000, 2_000_000 // (N * n)) // (4 if quick else 1)
                    out = json.loads(subprocess.run([str(exe), str(N), str(calls)], check=True, capture_output=True,
                                                    text=True).stdout)
                    pp, bl, ex = out["per_point_ns"], out["blocked_ns"], out["exp_ns"]
                    rows.append({"n": n, "opt": level, "N": N, "per_point_ns_min": pp[0], "per_point_ns_median": pp[1],
                                 "blocked_ns_min": bl[0], "blocked_ns_median": bl[1], "ratio_min": pp[0] / bl[0],
                                 "ratio_median": pp[1] / bl[1], "max_rel_diff": out["max_rel_diff"],
                                 "exp_ns_median": ex[1], "blocked_ns_per_point_median": bl[1] / N})
    return rows


def run(quick: bool = False) -> dict[str, Any]:
    """ns per GP mean of both forms per n, N and -O level; print the table; the targets at N = 100.

    Parameters
    ----------
    quick : bool
        N = 50 and 100 only, a quarter of the calls.

    Returns
    -------
    dict
        ``rows`` (one per n, level and N), ``block`` and ``targets``.
    """
    print(header("GP mean in the runtime step: generated blocks vs a kernel call per point"))
    rows = _measure(quick)
    print(format_table(rows, [("n", "n", "d"), ("opt", "opt", ""), ("N", "N", "d"),
                              ("per_point_ns_median", "per point ns (median)", ".0f"),
                              ("blocked_ns_median", "blocks ns (median)", ".0f"),
                              ("ratio_min", "ratio (min)", ".2f"), ("ratio_median", "ratio (median)", ".2f"),
                              ("max_rel_diff", "max rel. diff", ".1e"),
                              ("blocked_ns_per_point_median", "blocks ns/point", ".1f"),
                              ("exp_ns_median", "libm exp ns", ".1f")]))
    at = {(r["n"], r["opt"]): r for r in rows if r["N"] == 100}
    return {"rows": rows, "block": GP_MEAN_BLOCK, "targets": [
        target("GP mean N=100, paper plant (n=2), -O2: blocks vs a kernel call per point (median)",
               at[(2, "-O2")]["ratio_median"], 1.6),
        target("GP mean N=100, chain (n=8), -O2: blocks vs a kernel call per point (median)",
               at[(8, "-O2")]["ratio_median"], 1.6),
        target("GP mean: largest relative difference of the two forms (well-conditioned windows)",
               max(r["max_rel_diff"] for r in rows), 1e-12, higher_is_better=False, unit="")]}


if __name__ == "__main__":
    run()
