"""Shared helpers of the benchmarks: timing, machine description, tables, targets, fits.

Every figure the benchmarks report is a ratio against a baseline measured in the same run,
from medians of repeated, interleaved runs (baseline, candidate, baseline, ...), so that
slow phases of a shared machine hit both sides alike. Nothing here asserts a wall time.
"""
from __future__ import annotations

import os
import platform
import statistics
import sys
import time
from collections.abc import Callable, Sequence
from typing import Any

import numpy as np


def timed(fn: Callable[[], Any]) -> tuple[float, Any]:
    """Wall time in seconds of one call of ``fn`` and its value."""
    t0 = time.perf_counter()
    value = fn()
    return time.perf_counter() - t0, value


def median_times(fns: dict[str, Callable[[], Any]], repeats: int,
                 warmup: int = 0) -> tuple[dict[str, float], dict[str, list[float]], dict[str, Any]]:
    """Interleaved repeats of several callables: ``(medians, all times, last values)``."""
    for _ in range(warmup):
        for fn in fns.values():
            fn()
    times: dict[str, list[float]] = {k: [] for k in fns}
    values: dict[str, Any] = {}
    for _ in range(repeats):
        for k, fn in fns.items():
            dt, values[k] = timed(fn)
            times[k].append(dt)
    return {k: statistics.median(v) for k, v in times.items()}, times, values


def per_call_ns(fn: Callable[[], Any], target_s: float = 0.05, repeats: int = 7) -> float:
    """Median over ``repeats`` batches of the time per call of ``fn`` in ns.

    The batch size is chosen so that one batch takes about ``target_s``.
    """
    n = 1
    while True:
        t0 = time.perf_counter()
        for _ in range(n):
            fn()
        dt = time.perf_counter() - t0
        if dt >= target_s / 4 or n >= 1 << 24:
            break
        n *= 4
    n = max(1, int(n * target_s / max(dt, 1e-9)))
    batches = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        for _ in range(n):
            fn()
        batches.append((time.perf_counter() - t0) / n)
    return statistics.median(batches) * 1e9


def buffered_call_ns(f: Any, seed: int = 0) -> float:
    """ns per call of CasADi Function ``f`` through ``Function.buffer()`` (as ``simulate`` calls
    its fused step), inputs uniform in [-0.5, 0.5]; :func:`per_call_ns` of the trigger."""
    buf, trigger = f.buffer()
    rng = np.random.default_rng(seed)
    args = [rng.uniform(-0.5, 0.5, f.nnz_in(i)) for i in range(f.n_in())]
    outs = [np.zeros(f.nnz_out(i)) for i in range(f.n_out())]
    for i, a in enumerate(args):
        buf.set_arg(i, memoryview(a))
    for i, o in enumerate(outs):
        buf.set_res(i, memoryview(o))
    return per_call_ns(trigger, target_s=0.05, repeats=5)


def loglog_exponent(xs: Sequence[float], ys: Sequence[float]) -> float:
    """Least-squares slope p of log y = p log x + c."""
    p, _ = np.polyfit(np.log(np.asarray(xs, float)), np.log(np.asarray(ys, float)), 1)
    return float(p)


def machine() -> dict[str, Any]:
    """nproc, CPU model, load, Python/numpy/scipy/casadi versions and BLAS (threadpoolctl)."""
    import casadi
    import scipy

    cpu = platform.processor() or "unknown"
    try:
        with open("/proc/cpuinfo") as fh:
            for line in fh:
                if line.startswith("model name"):
                    cpu = line.split(":", 1)[1].strip()
                    break
    except OSError:
        pass
    info: dict[str, Any] = {
        "nproc": os.cpu_count(), "cpu": cpu, "platform": platform.platform(),
        "python": sys.version.split()[0], "numpy": np.__version__, "scipy": scipy.__version__,
        "casadi": casadi.__version__, "loadavg_1min": load(),
    }
    try:
        import sklearn

        info["scikit-learn"] = sklearn.__version__
    except ImportError:
        info["scikit-learn"] = None
    try:
        from threadpoolctl import threadpool_info

        info["blas"] = [{k: p.get(k) for k in ("internal_api", "version", "num_threads",
                                              "threading_layer", "architecture")}
                        for p in threadpool_info() if p.get("user_api") == "blas"]
    except ImportError:
        info["blas"] = "threadpoolctl not installed"
    return info


def load() -> float | None:
    """1-minute load average (None where unavailable)."""
    try:
        return round(os.getloadavg()[0], 2)
    except OSError:
        return None


def single_threaded_blas() -> Any:
    """threadpoolctl limit of BLAS to one thread (a no-op context without threadpoolctl)."""
    try:
        from threadpoolctl import threadpool_limits
    except ImportError:  # pragma: no cover
        from contextlib import nullcontext

        return nullcontext()
    return threadpool_limits(limits=1, user_api="blas")


def target(name: str, measured: float | None, goal: float, *, higher_is_better: bool = True,
           unit: str = "x") -> dict[str, Any]:
    """A target line: what was measured, the goal, whether it is met and by how much it misses.

    ``unit == "x"`` marks a ratio; the miss is then reported as a factor.
    """
    ok = measured is not None and bool(np.isfinite(measured))
    met = ok and (measured >= goal if higher_is_better else measured <= goal)
    out: dict[str, Any] = {"target": name, "measured": measured if ok else None, "goal": goal,
                           "comparison": ">=" if higher_is_better else "<=", "unit": unit,
                           "met": bool(met)}
    if ok and not met and unit == "x" and measured > 0:
        out["missing_factor"] = goal / measured if higher_is_better else measured / goal
    return out


def format_target(t: dict[str, Any]) -> str:
    """One line: ``target: NAME: measured M, goal >= G -> MET``."""
    u = t["unit"] if t["unit"] in ("x", "") else f" {t['unit']}"
    m = "-" if t["measured"] is None else f"{t['measured']:.3g}{u}"
    miss = f" (misses by a factor {t['missing_factor']:.2f})" if "missing_factor" in t else ""
    return (f"target: {t['target']}: measured {m}, goal {t['comparison']} {t['goal']:.3g}{u} -> "
            f"{'MET' if t['met'] else 'NOT MET'}{miss}")


def format_table(rows: list[dict[str, Any]], columns: list[tuple[str, str, str]]) -> str:
    """Plain-text table: ``columns`` are (key, header, format spec)."""
    cells = [[h for _, h, _ in columns]]
    for r in rows:
        line = []
        for key, _, spec in columns:
            v = r.get(key)
            if v is None:
                line.append("-")
            elif isinstance(v, str):
                line.append(v)
            else:
                line.append(format(v, spec))
        cells.append(line)
    widths = [max(len(c[i]) for c in cells) for i in range(len(columns))]
    out = []
    for j, c in enumerate(cells):
        out.append("  ".join(s.rjust(w) for s, w in zip(c, widths)))
        if j == 0:
            out.append("  ".join("-" * w for w in widths))
    return "\n".join(out)


def header(title: str) -> str:
    return f"\n== {title} ==  (load {load()})"
