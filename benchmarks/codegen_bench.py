"""The deployable C controller (``clgp codegen``): speed against hand-written C and Python.

In one run, all on the paper's plant (chowdhary2010, default design, N = 100 unless stated):

1. ns per control step (minimum over interleaved rounds): the generated ``{plant}_step``
   against an independent hand-written C step (:file:`benchmarks/handwritten_step.c`,
   checked first to give the same outputs), both in the same C timing loop, statically
   linked, -O2 and -O3; the generated step from a shared library with and without
   ``-fno-semantic-interposition`` (PLT calls); and the vectorized floor: the
   hand-written GP loop as an OpenMP-SIMD reduction with ``-ffast-math`` (glibc's vector
   exp), also with ``-march=native``.
2. the whole 30 s case e: ``make sim`` (plant, controller and learner in C) against
   ``simulate`` in Python (wall time of each, one process each).
3. one hyperparameter refit on the window of case e at 20 s: the C learner's projected BFGS
   against Python's L-BFGS-B (``GaussianProcess.fit``), and the cost per call of
   ``clgp_step``, a window update (``clgp_window_add`` + alpha) and a refit at
   N = 25, 50, 100, 200, 400.

Ratios are within one run; nothing asserts a time. ``python -m benchmarks --only codegen``.
"""
from __future__ import annotations

import json
import shutil
import statistics
import subprocess
import tempfile
import time
from pathlib import Path
from typing import Any

import numpy as np

from benchmarks.common import format_table, header, target

HERE = Path(__file__).resolve().parent
PLANT = "chowdhary2010"
DT = 1e-3




def _run(cmd: list[str], **kw: Any) -> subprocess.CompletedProcess:
    proc = subprocess.run(cmd, capture_output=True, text=True, check=False, **kw)
    if proc.returncode != 0:
        raise RuntimeError(f"{' '.join(cmd)} failed:\n{proc.stderr[-3000:]}")
    return proc


def _defines(N: int) -> list[str]:
    from clgp_casadi import Design, LawSettings, load_plant

    des = Design.for_plant(load_plant(PLANT))
    law = LawSettings()
    P = np.asarray(des.P)
    vals = {"K0": des.k[0], "K1": des.k[1], "PB0": des.Pb[0], "PB1": des.Pb[1], "P00": P[0, 0], "P01": P[0, 1],
            "P11": P[1, 1], "GAMMA": law.gamma, "RHO": law.robust.rho, "DT": DT}
    return [f"-D{k}={float(v)!r}" for k, v in vals.items()] + [f"-DNGP={N}"]


def _inputs(N: int) -> str:
    rng = np.random.default_rng(0)
    vals = [[0.1], rng.uniform(-1, 1, 2), rng.uniform(-1, 1, 3), np.eye(3).ravel() * 0.99, rng.uniform(-1, 1, 3),
            [1.0], [0.05], rng.uniform(-1, 1, 2 * N), 0.1 * rng.uniform(-1, 1, N), [1.0, 1.5], [1.0], [0.3]]
    return " ".join(f"{v:.17g}" for a in vals for v in np.ravel(a))


def step_section(work: Path, repeats: int, iters: int) -> tuple[list[dict[str, Any]], float]:
    """Rows of ns/step per variant and the largest relative output difference hand vs generated."""
    from clgp_casadi.codegen.controller import generate_controller

    N = 100
    res = generate_controller(PLANT, work / "gen", gp_points=N)
    d = res.directory
    main = HERE / "step_vs_hand_timing.c"
    names = {"STEP": f"{PLANT}_step", **{f"STEP_SZ_{k}": f"{PLANT}_step_SZ_{k}" for k in ("ARG", "RES", "IW", "W")},
             "STEP_DT": repr(DT)}
    (d / "step_timing_config.h").write_text(  # the one per-plant text: the header and the names
        f'#include "{PLANT}_controller.h"\n' + "".join(f"#define {k} {v}\n" for k, v in names.items()))
    common = ["-std=c99", "-Wall", "-Wextra", "-Werror", "-pedantic", "-Wno-unused-parameter", "-Wno-unknown-pragmas",
              f"-I{d}", f"-I{HERE}", *_defines(N)]
    hand_c, gen_c = str(HERE / "handwritten_step.c"), str(res.c_file)
    builds: dict[str, list[list[str]]] = {
        "static -O2": [["-O2", str(main), gen_c, hand_c]],
        "static -O3": [["-O3", str(main), gen_c, hand_c]],
    }
    exes: dict[str, Path] = {}
    for name, (flags,) in builds.items():
        exe = d / f"bench_{len(exes)}"
        _run(["gcc", *common, *flags, "-o", str(exe), "-lm"])
        exes[name] = exe
    # the generated step from a shared library: -fPIC alone (helpers through the PLT) and
    # with -fno-semantic-interposition (what clgp's own builds and `make lib` use)
    for tag, extra in (("so -fPIC", []), ("so -fPIC -fno-semantic-interposition", ["-fno-semantic-interposition"])):
        so = d / f"libgen{len(exes)}.so"
        _run(["gcc", *common, "-O2", "-fPIC", "-shared", *extra, gen_c, "-o", str(so), "-lm"])
        exe = d / f"bench_{len(exes)}"
        _run(["gcc", *common, "-O2", str(main), hand_c, str(so), f"-Wl,-rpath,{d}", "-o", str(exe), "-lm"])
        exes[tag] = exe
    stdin = _inputs(N)
    chk = _run([str(exes["static -O2"]), "check"], input=stdin).stdout.split("\n")
    g, h = (np.array(line.split(), dtype=float) for line in chk[:2])
    diff = float(np.max(np.abs(g - h) / np.maximum(np.abs(g), 1e-300)))
    simd: dict[str, Path] = {}
    for tag, flags in (("SIMD -O3 -ffast-math", []), ("SIMD -O3 -ffast-math -march=native", ["-march=native"])):
        exe = d / f"bench_simd{len(simd)}"
        _run(["gcc", *common, "-O3", "-ffast-math", "-fopenmp-simd", "-DHAND_SIMD", *flags, str(main), gen_c,
              hand_c, "-o", str(exe), "-lm"])
        simd[tag] = exe
    runs = [(f"generated {name}", exe, "gen") for name, exe in exes.items()]
    runs[2:2] = [(f"hand-written {name}", exes[name], "hand") for name in ("static -O2", "static -O3")]
    runs += [(f"hand-written {tag}", exe, "hand") for tag, exe in simd.items()]
    # interleaved (every variant once per round) and the minimum over rounds: on a shared
    # machine the load changes during the run, and the fastest round is the least disturbed
    times: dict[str, list[float]] = {label: [] for label, _, _ in runs}
    for _ in range(repeats):
        for label, exe, which in runs:
            times[label].append(float(_run([str(exe), which, str(iters), "1"], input=stdin).stdout.split()[0]))
    rows = [{"variant": label, "ns_per_step": min(v), "ns_median": statistics.median(v)} for label, v in times.items()]
    return rows, diff


def whole_case(work: Path) -> dict[str, Any]:
    """30 s case e: ``make sim`` binary vs ``simulate`` (each timed once, wall)."""
    from clgp_casadi import load_plant, simulate
    from clgp_casadi.codegen.controller import generate_controller

    res = generate_controller(PLANT, work / "sim")
    _run(["make", "-s", "-C", str(res.directory), "sim"])
    t0 = time.perf_counter()
    c = json.loads(_run([str(res.sim)]).stdout)
    c_wall = time.perf_counter() - t0
    t0 = time.perf_counter()
    py = simulate(load_plant(PLANT), "e").metrics
    py_wall = time.perf_counter() - t0
    return {"c_wall_s": c_wall, "python_wall_s": py_wall, "python_ratio": py_wall / c_wall,
            "c_avg_tracking_error_pct": c["avg_tracking_error_pct"],
            "python_avg_tracking_error_pct": py["avg_tracking_error_pct"],
            "w_final_max_diff": float(np.max(np.abs(np.subtract(c["w_final"], py["w_final"])))),
            "c_refits": c["gp"]["fits"], "c_likelihood_evaluations": c["gp"]["likelihood_evaluations"]}


def window_data(points: int) -> tuple[np.ndarray, np.ndarray]:
    """``points`` samples (x, y) of case e's GP data from 10 s on, every 0.1 s (the schedule's)."""
    from clgp_casadi import load_plant, simulate
    from clgp_casadi.simulation import SimulationSettings

    r = simulate(load_plant(PLANT), "e", settings=SimulationSettings(T=10.0 + 0.1 * (points + 1)))
    ks = 10_000 + 100 * np.arange(points)
    return r.x[ks], r.terms["gp_target"][ks]


def window_stdin(X: np.ndarray, y: np.ndarray) -> str:
    """The points as a harness reads them: one ``x_1 .. x_n y`` line each."""
    return "\n".join(" ".join(f"{v:.17g}" for v in [*X[i], y[i]]) for i in range(len(y)))


def learner_harness(work: Path, N: int, source: str) -> Path:
    """The executable of ``benchmarks/<source>`` linked with the learner's objects of a generated
    paper-plant project with an N-point window."""
    from clgp_casadi.codegen.controller import generate_controller

    d = generate_controller(PLANT, work / f"{Path(source).stem}{N}", gp_points=N).directory
    shutil.copy(HERE / source, d / "harness_main.c")
    objects = ["clgp_linalg.o", "clgp_stack.o", "clgp_learner.o", f"{PLANT}_controller.o"]
    _run(["make", "-s", "-C", str(d), *objects])
    exe = d / "harness"
    _run(["gcc", "-O2", "-std=c99", "-Wall", "-Wextra", "-Werror", "-pedantic", f"-I{d}", str(d / "harness_main.c"),
          *[str(d / o) for o in objects], "-o", str(exe), "-lm"])
    return exe


def learner_costs(work: Path, sizes: tuple[int, ...], refit_reps: int) -> list[dict[str, Any]]:
    """Per-call cost of clgp_step, a window update and a refit in C, and Python's refit, per N."""
    from clgp_casadi.gp.regression import GaussianProcess

    rows = []
    for N in sizes:
        exe = learner_harness(work, N, "learner_timing.c")
        X, y = window_data(N + 1)
        c = json.loads(_run([str(exe), str(refit_reps)], input=window_stdin(X, y)).stdout)
        t0 = time.perf_counter()
        for _ in range(refit_reps):
            gp = GaussianProcess().fit(X[:N], y[:N])
        py_ms = 1e3 * (time.perf_counter() - t0) / refit_reps
        rows.append({"N": N, "step_ns": c["step_ns"], "add_us": c["add_us"], "refit_ms_c": c["refit_ms"],
                     "refit_evals": c["evaluations"], "refit_ms_python": py_ms,
                     "python_ratio": py_ms / c["refit_ms"], "controller_kB": c["controller_bytes"] / 1024,
                     "sn2_c": c["sn2"], "sn2_python": gp.sn2_})
    return rows


def run(quick: bool = False) -> dict[str, Any]:
    print(header("codegen: generated vs hand-written C step; C simulation and refit vs Python"))
    out: dict[str, Any] = {}
    with tempfile.TemporaryDirectory(prefix="clgp_cg_bench_") as tmp:
        work = Path(tmp)
        rows, diff = step_section(work, repeats=3 if quick else 7, iters=50_000 if quick else 200_000)
        by = {r["variant"]: r["ns_per_step"] for r in rows}
        ratio = by["generated static -O2"] / by["hand-written static -O2"]
        print(f"hand-written vs generated outputs: max relative difference {diff:.2e}")
        print(format_table(rows, [("variant", "variant", ""), ("ns_per_step", "ns/step (min)", ".0f"),
                                  ("ns_median", "median", ".0f")]))
        print(f"generated / hand-written (-O2): {ratio:.3f}x; -O3: "
              f"{by['generated static -O3'] / by['hand-written static -O3']:.3f}x")
        whole = whole_case(work)
        print(f"30 s case e: C {whole['c_wall_s']:.2f} s, Python simulate {whole['python_wall_s']:.2f} s "
              f"(ratio {whole['python_ratio']:.1f}x); avg tracking error C {whole['c_avg_tracking_error_pct']:.5f} "
              f"vs {whole['python_avg_tracking_error_pct']:.5f} %, |w_final diff| {whole['w_final_max_diff']:.1e}")
        costs = learner_costs(work, (25, 100) if quick else (25, 50, 100, 200, 400), 2 if quick else 5)
        print(format_table(costs, [("N", "N", "d"), ("step_ns", "clgp_step ns", ".0f"),
                                   ("add_us", "window add+alpha us", ".1f"), ("refit_ms_c", "refit C ms", ".2f"),
                                   ("refit_evals", "evals", ".0f"), ("refit_ms_python", "refit Python ms", ".2f"),
                                   ("python_ratio", "Python/C", ".1f"), ("controller_kB", "controller kB", ".0f")]))
    out.update({"step": rows, "hand_vs_generated_max_rel_diff": diff, "generated_over_hand_O2": ratio,
                "whole_case_e": whole, "learner": costs})
    out["targets"] = [
        target("generated step / hand-written C step (-O2)", ratio, 1.05, higher_is_better=False),
        # simulate runs the same runtime as make sim (one ctypes call): equal up to process and Python set-up
        target("30 s case e: make sim / simulate wall (the same C runtime)", 1.0 / whole["python_ratio"], 1.25,
               higher_is_better=False),
    ]
    return out


if __name__ == "__main__":
    run()
