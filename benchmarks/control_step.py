"""ns per full control step (the fused ``{plant}_step``: law + GP mean over N points + CL update).

Four implementations of the same step, same inputs, timed in the same run:

(a) ``c_loop``: the generated C called from a C loop (a timing ``main`` compiled with
    ``gcc -O3``, many iterations per repeat, ``clock_gettime``);
(b) ``compiled_buffer``: the compiled library loaded with ``ca.external``, called from
    Python through ``Function.buffer()`` (what ``simulate(..., backend="compiled")`` does);
(c) ``casadi_vm``: the in-process CasADi Function through ``Function.buffer()``;
(d) ``numpy``: a plain numpy implementation of the same law, written here as the baseline
    (checked to give the same outputs first).

Every loop does what a controller does each sample: t += dt, one step, w <- w_next.
Reported: the median over repeats of ns/step and the speed-up against numpy. Targets:
C loop >= 100x, Python buffer path >= 20x. Nothing asserts a wall time.

    python -m benchmarks.control_step [--orders 1,2,3,4] [--gp-points 100] [--repeats 7]
"""
from __future__ import annotations

import argparse
import statistics
import subprocess
import sys
import tempfile
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import casadi as ca
import numpy as np

from clgp_casadi.c_compiler import BASE_FLAGS, find_compiler
from clgp_casadi.codegen.controller import CodegenResult, generate_controller
from clgp_casadi.control_law import LawSettings
from clgp_casadi.design import design
from clgp_casadi.loading import load_plant

#: The bundled plant used for each order.
ORDER_PLANTS = {1: "speed_drag", 2: "chowdhary2010", 3: "dc_motor_pendulum", 4: "flexible_joint"}
#: phi(x) of those plants in numpy (the baseline must not call CasADi).
NUMPY_REGRESSORS: dict[str, Callable[[np.ndarray], np.ndarray]] = {
    "speed_drag": lambda x: np.array([abs(x[0]) * x[0], x[0], 1.0]),
    "chowdhary2010": lambda x: np.array([np.sin(x[0]), abs(x[1]) * x[0], np.exp(x[0] * x[1])]),
    "dc_motor_pendulum": lambda x: np.array([x[2], np.cos(x[0]) * x[1], x[1], np.sin(x[0])]),
    "flexible_joint": lambda x: np.array([x[1] ** 2 * np.sin(x[0]), np.cos(x[0]) * x[2], x[2], np.sin(x[0])]),
}
TARGETS = {"c_loop": 100.0, "compiled_buffer": 20.0}
HERE = Path(__file__).resolve().parent
DT = 1e-3
AMPLITUDE, OMEGA = 0.5, 1.0  # the default reference r(t) = 0.5 sin(t)



def make_numpy_step(plant: str, k: np.ndarray, P: np.ndarray, gamma: float, rho: float) -> Callable[..., tuple]:
    """The same step in numpy: ``step(t, x, w, cl_M, Zty, learn, m_rob, X_gp, alpha, ell, sf2, a)
    -> (u, w_next, u_gp, u_rob, s, V, m_next)`` with

        u = -w^T phi + k e + r^(n) - mu(x) - u_rob,   e = x_ref - x,   s = (P b)^T e,
        u_rob = -m sgn(s),   mu = sum_j alpha_j sf2 exp(-|(x - X_j) / ell|^2 / 2),
        w_next = w + learn (cl_M (w + dt Gamma (Zty - phi s)) - w),   V = e^T P e,
        m_next = (1 + rho) |a - w^T phi - mu(x)|,

    (the implicit CL step, cl_M = (I + dt Gamma Z^T Z)^-1) and r^(j)(t) = A omega^j
    sin(omega t + j pi / 2) for r = A sin(omega t).
    """
    regressor, Pb = NUMPY_REGRESSORS[plant], P[:, -1].copy()
    n = k.size
    j = np.arange(n + 1)
    scale, phase = AMPLITUDE * OMEGA ** j, j * np.pi / 2

    def step(t: float, x: np.ndarray, w: np.ndarray, cl_M: np.ndarray, Zty: np.ndarray, learn: float,
             m_rob: float, X_gp: np.ndarray, alpha: np.ndarray, ell: np.ndarray, sf2: float,
             a: float) -> tuple:
        phi = regressor(x)
        ders = scale * np.sin(OMEGA * t + phase)
        e = ders[:n] - x
        s = Pb @ e
        z = (x - X_gp) / ell
        u_gp = sf2 * np.exp(-0.5 * np.einsum("ij,ij->i", z, z)) @ alpha
        u_rob = -m_rob * np.sign(s)
        w_phi = w @ phi
        u = -w_phi + k @ e + ders[n] - u_gp - u_rob
        w_next = w + learn * (cl_M @ (w + DT * gamma * (Zty - phi * s)) - w)
        return u, w_next, u_gp, u_rob, s, e @ P @ e, (1 + rho) * abs(a - w_phi - u_gp)

    return step


def _inputs(step: ca.Function, seed: int = 0) -> list[np.ndarray]:
    """Plausible step inputs: GP window in [-1, 1]^n, small alpha, unit hyperparameters."""
    rng = np.random.default_rng(seed)
    values = {"t": [[0.1]], "learn": [[1.0]], "m_rob": [[0.05]], "sf2_gp": [[1.0]], "a_meas": [[0.3]]}
    out = []
    for i, name in enumerate(step.name_in()):
        shape = step.size_in(i)
        if name in values:
            v = np.array(values[name], dtype=float)
        elif name == "ell_gp":
            v = np.ones(shape)
        elif name == "cl_M":
            v = np.eye(shape[0])
        else:
            v = rng.uniform(-1, 1, shape) * (0.1 if name == "alpha_gp" else 1.0)
        out.append(np.asfortranarray(v, dtype=float))
    return out


def _buffer_loop(f: ca.Function, inputs: list[np.ndarray], iters: int, repeats: int) -> list[float]:
    buf, trigger = f.buffer()
    args = [np.array(v, dtype=float).ravel(order="F") for v in inputs]
    outs = [np.zeros(f.nnz_out(i)) for i in range(f.n_out())]
    for i, a in enumerate(args):
        buf.set_arg(i, memoryview(a))
    for i, o in enumerate(outs):
        buf.set_res(i, memoryview(o))
    # memoryview element/slice assignment: ~4x cheaper than numpy indexing for 1-3 numbers
    t, w, w_next = memoryview(args[0]), memoryview(args[2]), memoryview(outs[1])
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter_ns()
        for _ in range(iters):
            t[0] += DT
            trigger()
            w[:] = w_next
        times.append((time.perf_counter_ns() - t0) / iters)
    return times


def _numpy_loop(step: Callable[..., tuple], inputs: list[np.ndarray], iters: int, repeats: int) -> list[float]:
    t, x, w, cl_M, Zty, learn, m_rob, X, alpha, ell, sf2, a = inputs
    t, learn, m_rob, sf2, a = (float(v[0, 0]) for v in (t, learn, m_rob, sf2, a))
    x, w, Zty, alpha, ell = x.ravel(), w.ravel().copy(), Zty.ravel(), alpha.ravel(), ell.ravel()
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter_ns()
        for _ in range(iters):
            t += DT
            w = step(t, x, w, cl_M, Zty, learn, m_rob, X, alpha, ell, sf2, a)[1]
        times.append((time.perf_counter_ns() - t0) / iters)
    return times


def _c_loop(res: CodegenResult, inputs: list[np.ndarray], iters: int, repeats: int, work: Path) -> list[float]:
    p = res.plant
    F = f"{p}_step".upper()
    names = {"STEP": f"{p}_step", **{f"STEP_{k}": f"{p}_step_{k.lower()}" for k in ("INCREF", "CHECKOUT", "RELEASE",
                                                                                      "DECREF")},
             **{f"STEP_{k}": f"{F}_{k}" for k in ("N_IN", "N_OUT", "NNZ_IN", "NNZ_OUT", "NNZ_IN_TOTAL",
                                                  "NNZ_OUT_TOTAL", "SZ_ARG", "SZ_RES", "SZ_IW", "SZ_W")},
             "STEP_DT": repr(DT)}
    (work / "step_timing_config.h").write_text(  # the one per-plant text: includes and names
        f'#include "{p}_controller.h"\n#include "{p}_controller_sizes.h"\n'
        + "".join(f"#define {k} {v}\n" for k, v in names.items()))
    exe = work / f"{p}_timing"
    flags = [f for f in BASE_FLAGS if f not in ("-fPIC", "-shared")]
    cmd = [find_compiler("gcc") or "gcc", *flags, f"-I{work}", f"-I{res.directory}", str(HERE / "step_timing.c"),
           str(res.c_file), "-o", str(exe), "-lm"]
    subprocess.run(cmd, check=True, capture_output=True, text=True)
    stdin = " ".join(f"{v:.17g}" for a in inputs for v in np.asarray(a).ravel(order="F"))
    out = subprocess.run([str(exe), str(iters), str(repeats)], input=stdin, capture_output=True, text=True,
                         check=True)
    return [float(v) for v in out.stdout.split()]


def _check_numpy(step: ca.Function, np_step: Callable[..., tuple], inputs: list[np.ndarray]) -> float:
    """Largest scale-relative difference of the numpy outputs from CasADi's at ``inputs``."""
    t, x, w, cl_M, Zty, learn, m_rob, X, alpha, ell, sf2, a = inputs
    got = np_step(float(t[0, 0]), x.ravel(), w.ravel(), cl_M, Zty.ravel(), float(learn[0, 0]),
                  float(m_rob[0, 0]), X, alpha.ravel(), ell.ravel(), float(sf2[0, 0]), float(a[0, 0]))
    want = step.call(inputs)
    err = 0.0
    for g, v in zip(got, want):
        v = np.array(v, dtype=float).ravel()
        err = max(err, float(np.max(np.abs(np.ravel(g) - v)) / max(np.max(np.abs(v)), 1e-300)))
    return err


def operations(f: ca.Function) -> int:
    """Elementary SX operations of ``f`` (instructions other than inputs, outputs, constants)."""
    skip = {ca.OP_INPUT, ca.OP_OUTPUT, ca.OP_CONST, ca.OP_PARAMETER}
    return sum(1 for i in range(f.n_instructions()) if f.instruction_id(i) not in skip)


def code_sizes(res: CodegenResult) -> dict[str, int]:
    """Bytes of the generated .c/.h and of the compiled .so and of an -O3 / -Os object (text)."""
    sizes = {"c_bytes": res.c_file.stat().st_size, "h_bytes": res.header.stat().st_size}
    if res.library is not None:
        sizes["so_bytes"] = res.library.stat().st_size
    cc = find_compiler("gcc")
    if cc is not None:
        with tempfile.TemporaryDirectory() as tmp:
            for opt in ("-O3", "-Os"):
                obj = Path(tmp) / f"ctrl{opt}.o"
                flags = [f for f in BASE_FLAGS if f not in ("-O3", "-fPIC", "-shared")]
                subprocess.run([cc, opt, *flags, "-c", str(res.c_file), "-o", str(obj)], check=True)
                sizes[f"o_bytes{opt}"] = obj.stat().st_size
                text = subprocess.run(["size", str(obj)], capture_output=True, text=True, check=False).stdout
                if text:
                    sizes[f"o_text_bytes{opt}"] = int(text.splitlines()[1].split()[0])
    return sizes


def run(orders: tuple[int, ...] = (2,), gp_points: int = 100, *, repeats: int = 7,
        c_iters: int = 200_000, py_iters: int = 20_000, np_iters: int = 3_000) -> list[dict[str, Any]]:
    """One row per (order, variant): ns/step (median of ``repeats``) and speed-up vs numpy."""
    if find_compiler("gcc") is None:
        raise RuntimeError("gcc is needed for the generated-C variants")
    rows: list[dict[str, Any]] = []
    with tempfile.TemporaryDirectory(prefix="clgp_bench_") as tmp:
        work = Path(tmp)
        for order in orders:
            name = ORDER_PLANTS[order]
            plant = load_plant(name)
            des = design(plant)
            law = LawSettings()
            res = generate_controller(plant, work / name, design=des, law=law, dt=DT, gp_points=gp_points,
                                      compile=True)
            step = res.functions["step"]
            inputs = _inputs(step)

            np_step = make_numpy_step(name, des.k, des.P, law.gamma, law.robust.rho)
            mismatch = _check_numpy(step, np_step, inputs)
            if mismatch > 1e-10:  # different operation order only; anything larger is a wrong baseline
                raise RuntimeError(f"numpy baseline disagrees with CasADi on {name}: {mismatch:.3g}")
            times = {
                "numpy": _numpy_loop(np_step, inputs, np_iters, repeats),
                "casadi_vm": _buffer_loop(step, inputs, py_iters, repeats),
                "compiled_buffer": _buffer_loop(res.load("step"), inputs, py_iters, repeats),
                "c_loop": _c_loop(res, inputs, c_iters, repeats, work),
            }
            base = statistics.median(times["numpy"])
            sizes = code_sizes(res)
            ops = operations(step)
            for variant, ts in times.items():
                ns = statistics.median(ts)
                speedup = base / ns
                goal = TARGETS.get(variant)
                rows.append({"plant": name, "order": order, "gp_points": gp_points, "variant": variant,
                             "ns_per_step": ns, "ns_all": ts, "speedup_vs_numpy": speedup,
                             "target_speedup": goal, "meets_target": None if goal is None else speedup >= goal,
                             "operations": ops, "gflops": ops / ns, "numpy_mismatch": mismatch, **sizes})
    return rows


def format_rows(rows: list[dict[str, Any]]) -> str:
    """The ns/step table and the code sizes, as plain text."""
    lines = [f"{'plant':<16} {'N':>4} {'variant':<16} {'ns/step':>10} {'vs numpy':>9} {'GFLOP/s':>8}  target"]
    for r in rows:
        goal = "" if r["target_speedup"] is None else (
            f">= {r['target_speedup']:g}x {'met' if r['meets_target'] else 'NOT met'}")
        lines.append(f"{r['plant']:<16} {r['gp_points']:>4} {r['variant']:<16} {r['ns_per_step']:>10.1f} "
                     f"{r['speedup_vs_numpy']:>8.1f}x {r['gflops']:>8.2f}  {goal}")
    seen = set()
    for r in rows:
        if r["plant"] in seen:
            continue
        seen.add(r["plant"])
        sz = ", ".join(f"{k} {v}" for k, v in r.items() if k.endswith("bytes") or "bytes-" in k)
        lines.append(f"{r['plant']} code: {sz}; {r['operations']} operations per step")
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="python -m benchmarks.control_step", description=__doc__.split("\n\n")[0])
    p.add_argument("--orders", default="2", help="comma-separated plant orders (1-4), default 2")
    p.add_argument("--gp-points", type=int, default=100)
    p.add_argument("--repeats", type=int, default=7)
    args = p.parse_args(argv)
    rows = run(tuple(int(v) for v in args.orders.split(",")), args.gp_points, repeats=args.repeats)
    print(format_rows(rows))
    return 0


if __name__ == "__main__":
    sys.exit(main())
