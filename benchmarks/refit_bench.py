"""Section ``refit``: the C learner's GP refit against scikit-learn's fit, N = 25 .. 500.

The window is case e's GP data of the paper plant from 10 s on (a point every 0.1 s, as the
schedule takes them). ``benchmarks/refit_lml.c``, linked with a generated project, refits it
three ways (each timed from the same state): **cold** (no previous fit: the two data-derived
starts), **warm** (the window moved by 10 points, one start from the cold fit: what the
schedule does once a second) and **moved** (the moved window, cold).

scikit-learn's ``GaussianProcessRegressor`` fits the same window from its default start (every
hyperparameter 1, one start, ``n_restarts_optimizer=0``) with the same kernel family
(``C * RBF(ARD) + White``), the learner's bounds and its jitter as ``alpha``, on one BLAS
thread (its optimizer's path depends on the last digits of BLAS); and once more from the C
cold refit's optimum (**polished**: whether L-BFGS-B finds more LML next to it).

The data are nearly noise-free, so the kernel matrix is nearly singular and the LML in double
precision is uncertain by more than the fits differ: every LML compared here is evaluated by
:func:`lml_extended` (kernel matrix, Cholesky factor and solve in ``numpy.longdouble``, 64-bit
significand on x86-64) at each fit's hyperparameters; :func:`lml`, the same in double, gives
the round-off columns.  Targets, with 0.01 as "the same LML": the cold refit's LML at least
scikit-learn's at every N, the warm refit's the moved window's cold one, and at most about 30
LML evaluations per warm refit.
"""
from __future__ import annotations

import argparse
import json
import subprocess
import tempfile
import time
import warnings
from pathlib import Path
from typing import Any

import numpy as np

from benchmarks.codegen_bench import learner_harness, window_data, window_stdin
from benchmarks.common import format_table, format_target, header, target

#: New window points between two refits (1 s of the schedule's 0.1 s data period).
SHIFT = 10
SIZES = (25, 50, 100, 200, 400, 500)


def lml(X: np.ndarray, y: np.ndarray, ell: np.ndarray, sf2: float, sn2: float, jitter: float) -> float:
    """``log p(y | X) = -y^T K^-1 y / 2 - log|K| / 2 - N log(2 pi) / 2`` with
    ``K = sf2 exp(-|(x - x') / ell|^2 / 2) + (sn2 + jitter) I``, in double precision."""
    Z = X / ell
    sq = np.sum(Z ** 2, axis=1)
    K = sf2 * np.exp(-0.5 * np.maximum(sq[:, None] + sq[None, :] - 2.0 * Z @ Z.T, 0.0))
    K[np.diag_indices_from(K)] += sn2 + jitter
    L = np.linalg.cholesky(K)
    a = np.linalg.solve(L, y)
    return float(-0.5 * a @ a - np.sum(np.log(np.diag(L))) - 0.5 * len(y) * np.log(2 * np.pi))


#: Whether ``numpy.longdouble`` has more significand than double (x86-64: 64 bits; not on
#: every platform, where :func:`lml_extended` is then :func:`lml`'s precision).
EXTENDED = bool(np.finfo(np.longdouble).eps < 1e-18)


def lml_extended(X: np.ndarray, y: np.ndarray, ell: np.ndarray, sf2: float, sn2: float, jitter: float) -> float:
    """:func:`lml` with the kernel matrix, its Cholesky factor (outer-product form), the
    triangular solve and the sums in ``numpy.longdouble``; the hyperparameters and data are the
    doubles given.  Returns NaN if the matrix is not positive definite at that precision."""
    ld = np.longdouble
    Z = np.asarray(X, ld) / np.asarray(ell, ld)
    K = ld(sf2) * np.exp(-0.5 * np.sum((Z[:, None, :] - Z[None, :, :]) ** 2, axis=2))
    K[np.diag_indices_from(K)] += ld(sn2) + ld(jitter)
    n = len(y)
    logdet = ld(0)
    for j in range(n):  # K := its Cholesky factor, column by column (lower triangle)
        if not K[j, j] > 0:
            return float("nan")
        r = np.sqrt(K[j, j])
        logdet += np.log(r)
        K[j, j] = r
        K[j + 1:, j] /= r
        K[j + 1:, j + 1:] -= np.outer(K[j + 1:, j], K[j + 1:, j])
    a = np.zeros(n, ld)
    yl = np.asarray(y, ld)
    for i in range(n):
        a[i] = (yl[i] - K[i, :i] @ a[:i]) / K[i, i]
    return float(-0.5 * (a @ a) - logdet - 0.5 * n * np.log(2 * np.pi, dtype=ld))


def _sklearn_fit(X: np.ndarray, y: np.ndarray, bounds: dict[str, list[float]], jitter: float,
                 start: tuple[np.ndarray, float, float] | None = None) -> tuple[Any, float]:
    """scikit-learn's fit from ``start`` (ell, sf2, sn2; default: every hyperparameter 1)."""
    from sklearn.gaussian_process import GaussianProcessRegressor
    from sklearn.gaussian_process.kernels import RBF, ConstantKernel, WhiteKernel

    e = {k: tuple(float(np.exp(v)) for v in b) for k, b in bounds.items()}
    ell, sf2, sn2 = start if start is not None else (np.ones(X.shape[1]), 1.0, 1.0)
    kernel = (ConstantKernel(float(np.clip(sf2, *e["log_sf2"])), e["log_sf2"])
              * RBF(np.clip(ell, *e["log_ell"]), e["log_ell"])
              + WhiteKernel(float(np.clip(sn2, *e["log_sn2"])), e["log_sn2"]))
    t0 = time.perf_counter()
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # ConvergenceWarning at a bound
        gpr = GaussianProcessRegressor(kernel, alpha=jitter, n_restarts_optimizer=0).fit(X, y)
    return gpr, time.perf_counter() - t0


def _hyper(gpr: Any) -> tuple[np.ndarray, float, float]:
    k = gpr.kernel_
    return np.atleast_1d(k.k1.k2.length_scale).astype(float), float(k.k1.k1.constant_value), float(k.k2.noise_level)


def _row(work: Path, N: int, reps: int) -> dict[str, Any]:
    from clgp_casadi.blas_threads import single_threaded_blas

    exe = learner_harness(work, N, "refit_lml.c")
    X, y = window_data(N + SHIFT)
    c = json.loads(subprocess.run([str(exe), str(reps), str(SHIFT)], input=window_stdin(X, y), capture_output=True,
                                  text=True, check=True).stdout)
    jitter = c["cold"]["jitter"]
    windows = {"cold": (X[:N], y[:N]), "warm": (X[SHIFT:], y[SHIFT:]), "moved": (X[SHIFT:], y[SHIFT:])}
    hyper = {k: (np.array(c[k]["ell"]), c[k]["sf2"], c[k]["sn2"]) for k in windows}
    with single_threaded_blas():
        gpr, sk_s = _sklearn_fit(X[:N], y[:N], c["bounds"], jitter)
        windows["sklearn"], hyper["sklearn"] = windows["cold"], _hyper(gpr)
        polished, _ = _sklearn_fit(X[:N], y[:N], c["bounds"], jitter, start=hyper["cold"])  # from the C optimum
        windows["polished"], hyper["polished"] = windows["cold"], _hyper(polished)
        at = {k: lml_extended(*windows[k], *hyper[k], jitter) for k in windows}
        double = {k: lml(*windows[k], *hyper[k], jitter) for k in ("cold", "sklearn")}
    return {"N": N, "cold_ms": c["cold"]["ms"], "cold_evals": c["cold"]["evaluations"],
            "warm_ms": c["warm"]["ms"], "warm_evals": c["warm"]["evaluations"],
            "moved_evals": c["moved"]["evaluations"],
            "sklearn_ms": 1e3 * sk_s, "lml_cold": at["cold"], "lml_sklearn": at["sklearn"],
            "lml_cold_double": double["cold"], "lml_sklearn_double": double["sklearn"],
            "lml_sklearn_own": float(gpr.log_marginal_likelihood_value_),
            "cold_minus_sklearn": at["cold"] - at["sklearn"], "warm_minus_moved": at["warm"] - at["moved"],
            "polish_gain": at["polished"] - at["cold"],
            "sn2_cold": c["cold"]["sn2"], "sn2_sklearn": hyper["sklearn"][2]}


def run(quick: bool = False) -> dict[str, Any]:
    print(header(f"refit: the C learner's refit (cold, warm after {SHIFT} new points) vs scikit-learn, "
                 f"N = {SIZES[0]}..{SIZES[-1]}"))
    sizes = (25, 100) if quick else SIZES
    with tempfile.TemporaryDirectory(prefix="clgp_refit_bench_") as tmp:
        rows = [_row(Path(tmp), N, 1 if N >= 200 or quick else 3) for N in sizes]
    print(format_table(rows, [("N", "N", "d"), ("cold_ms", "cold ms", ".2f"), ("cold_evals", "evals", ".0f"),
                              ("warm_ms", "warm ms", ".2f"), ("warm_evals", "evals", ".0f"),
                              ("sklearn_ms", "sklearn ms", ".1f"), ("lml_cold", "LML C", ".3f"),
                              ("lml_sklearn", "LML sklearn", ".3f"), ("cold_minus_sklearn", "C - sklearn", ".2e"),
                              ("warm_minus_moved", "warm - cold", ".2e")]))
    targets = [target("refit: min over N of LML C cold - LML sklearn (default start)",
                      min(r["cold_minus_sklearn"] for r in rows), -0.01, unit=""),
               target("refit: min over N of LML warm - LML cold on the moved window",
                      min(r["warm_minus_moved"] for r in rows), -0.01, unit=""),
               target("refit: max over N of LML evaluations per warm refit", max(r["warm_evals"] for r in rows), 30,
                      higher_is_better=False, unit="")]
    for t in targets:
        print(format_target(t))
    return {"rows": rows, "shift": SHIFT, "targets": targets, "lml_precision": "extended" if EXTENDED else "double"}


if __name__ == "__main__":
    p = argparse.ArgumentParser(prog="python -m benchmarks.refit_bench", description=__doc__.split("\n\n")[0])
    p.add_argument("--quick", action="store_true")
    run(quick=p.parse_args().quick)
