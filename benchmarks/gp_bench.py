"""Section 2, the GP: hyperparameter fit, one-point prediction and the window update.

* **Fit**: ``GaussianProcess().fit`` against scikit-learn's ``GaussianProcessRegressor``
  with the same kernel family ``ConstantKernel * RBF(ARD) + WhiteKernel``, the same initial
  hyperparameters (the package's data-derived guesses), the same bounds, the same jitter
  (``alpha = 1e-10``) and the same number of restarts. Data: 2-D inputs uniform in
  [-0.6, 0.6]^2 (the paper's state range), y = cos x1 + x2 + 0.5 sin x1 - 0.3 |x2| x1
  plus Gaussian noise of std 0.01 (an interior likelihood optimum), and one noise-free set
  at N = 100 like the in-loop data. Reported: time ratio and the log marginal likelihood
  difference (package - scikit-learn, each at its own optimum); the package's LML is also
  evaluated at scikit-learn's optimum as a check that both maximize the same function.
  Two BLAS settings: one thread for both (threadpoolctl), and the default (the package
  limits BLAS to one thread inside ``fit`` itself; scikit-learn then runs with all threads).
* **Predict one point**: the CasADi-compiled mean (``gp.casadi_function()`` through
  ``codegen.build_library`` + ``load_external``, called through ``Function.buffer()``)
  against scikit-learn ``predict``; also the package's numpy ``predict`` and the CasADi VM.
* **In-loop windows**: the first fit's window of cases d and e of every bundled model, the
  package's default fit against scikit-learn's default model with 5 restarts (and with an
  ARD RBF): LML and fit time.
* **Window update**: the runtime's C window (``clgp_window_add`` through
  :class:`clgp_casadi.runtime.routines.CWindow`) on a full window (drop the oldest, append one,
  fixed hyperparameters, O(N^2)) against a fixed-hyperparameter refit of the same window (a
  fresh O(N^3) factorization) and against a cold hyperparameter refit, all in C.
"""
from __future__ import annotations

import cProfile
import pstats
import tempfile
import time
import warnings
from contextlib import nullcontext
from pathlib import Path
from typing import Any

import numpy as np

from benchmarks.common import (
    format_table,
    format_target,
    header,
    median_times,
    per_call_ns,
    single_threaded_blas,
    target,
)

FIT_TARGET, PREDICT_TARGET = 5.0, 50.0
#: LML tolerance of "likelihood >= scikit-learn's": both optimizers stop at a relative
#: gradient tolerance, which leaves ~1e-6 relative in the optimum value.
LML_RTOL = 1e-6
#: Skip the larger sizes of a BLAS setting once one fit took longer than this (s): a loaded
#: machine can make multi-threaded OpenBLAS 100x slower, and the run must stay short.
FIT_BUDGET_S = 20.0


def make_data(N: int, noise: float = 0.01, seed: int = 0) -> tuple[np.ndarray, np.ndarray]:
    """N points of the 2-D benchmark function (see the module docstring)."""
    rng = np.random.default_rng(seed + N)
    X = rng.uniform(-0.6, 0.6, (N, 2))
    y = np.cos(X[:, 0]) + X[:, 1] + 0.5 * np.sin(X[:, 0]) - 0.3 * np.abs(X[:, 1]) * X[:, 0]
    return X, y + noise * rng.standard_normal(N)


def sklearn_gp(X: np.ndarray, y: np.ndarray, restarts: int) -> Any:
    """scikit-learn GPR with the package's kernel family, start point, bounds and jitter."""
    from sklearn.gaussian_process import GaussianProcessRegressor
    from sklearn.gaussian_process.kernels import RBF, ConstantKernel, WhiteKernel

    std = X.std(axis=0)
    ell = np.clip(np.where(std > 0, std, 1.0), 1e-5, 1e5)
    sf2 = float(np.clip(np.mean(y ** 2) or 1.0, 1e-5, 1e5))
    kernel = (ConstantKernel(sf2, (1e-5, 1e5)) * RBF(ell, (1e-5, 1e5))
              + WhiteKernel(float(np.clip(1e-2 * sf2, 1e-8, 1e5)), (1e-8, 1e5)))
    return GaussianProcessRegressor(kernel, alpha=1e-10, n_restarts_optimizer=restarts, random_state=0)


def _fit_sklearn(X: np.ndarray, y: np.ndarray, restarts: int) -> Any:
    gpr = sklearn_gp(X, y, restarts)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # ConvergenceWarning at a bound (noise-free data)
        return gpr.fit(X, y)


def _fit_clgp(X: np.ndarray, y: np.ndarray, restarts: int) -> Any:
    from clgp_casadi import GaussianProcess

    return GaussianProcess(n_restarts=restarts).fit(X, y)


def _fit_row(N: int, restarts: int, blas: str, repeats: int, noise: float) -> dict[str, Any]:
    X, y = make_data(N, noise)
    ctx = single_threaded_blas() if blas == "1 thread" else nullcontext()
    with ctx:
        med, _, vals = median_times({"sklearn": lambda: _fit_sklearn(X, y, restarts),
                                     "clgp": lambda: _fit_clgp(X, y, restarts)}, repeats)
    gp, sk = vals["clgp"], vals["sklearn"]
    th = sk.kernel_.theta  # [log sf2, log ell_1..n, log sn2]
    lml_at_sk = gp.log_marginal_likelihood(np.concatenate([th[1:-1], [th[0], th[-1]]]))
    return {"N": N, "data": "noisy" if noise > 0 else "noise-free", "restarts": restarts, "blas": blas,
            "repeats": repeats, "clgp_ms": 1e3 * med["clgp"], "sklearn_ms": 1e3 * med["sklearn"],
            "ratio": med["sklearn"] / med["clgp"],
            "lml_clgp": gp.log_marginal_likelihood_value_, "lml_sklearn": sk.log_marginal_likelihood_value_,
            "lml_diff": gp.log_marginal_likelihood_value_ - sk.log_marginal_likelihood_value_,
            "lml_clgp_at_sklearn_theta_minus_sklearn": lml_at_sk - sk.log_marginal_likelihood_value_}


def fit_section(quick: bool) -> dict[str, Any]:
    sizes = (100, 200) if quick else (100, 200, 400, 800)
    reps = {100: 3, 200: 1} if quick else {100: 7, 200: 3, 400: 2, 800: 1}
    plan = [(N, r, "1 thread", 0.01) for N in sizes for r in ((0, 2) if N <= 200 else (0,))]
    plan += [(100, r, "1 thread", 0.0) for r in (0, 2)]
    plan += [(N, r, "default", 0.01) for N in sizes if N <= 200 for r in ((0, 2) if N == 100 else (0,))]
    rows, over_budget = [], set()
    for N, r, blas, noise in plan:
        if (blas, r) in over_budget:
            rows.append({"N": N, "restarts": r, "blas": blas, "data": "noisy", "note": "skipped (time budget)"})
            continue
        t0 = time.perf_counter()
        row = _fit_row(N, r, blas, reps[N], noise)
        rows.append(row)
        if (time.perf_counter() - t0) / (2 * reps[N]) > FIT_BUDGET_S / 2:
            over_budget.add((blas, r))
    cols = [("N", "N", "d"), ("data", "data", ""), ("restarts", "restarts", "d"), ("blas", "BLAS", ""),
            ("clgp_ms", "clgp ms", ".1f"), ("sklearn_ms", "sklearn ms", ".1f"), ("ratio", "ratio", ".2f"),
            ("lml_clgp", "LML clgp", ".3f"), ("lml_diff", "LML clgp-sk", ".2e"),
            ("lml_clgp_at_sklearn_theta_minus_sklearn", "check", ".1e"), ("note", "note", "")]
    print("GP hyperparameter fit (SE-ARD + noise, 2-D), clgp GaussianProcess vs scikit-learn GPR; "
          "check = clgp LML at sklearn's optimum - sklearn's LML")
    print(format_table(rows, cols))
    targets = []
    # Targets on the single-threaded rows only: with the default (multi-threaded) BLAS the ratio
    # measures how much the machine's load slows scikit-learn's threads down, not the fit.
    for r in rows:
        if r["N"] == 100 and r.get("data") == "noisy" and r["blas"] == "1 thread" and "ratio" in r:
            tol = LML_RTOL * abs(r["lml_sklearn"])
            targets.append(target(f"fit N=100, {r['restarts']} restarts, BLAS {r['blas']}: speed-up",
                                  r["ratio"], FIT_TARGET))
            targets.append(target(f"fit N=100, {r['restarts']} restarts, BLAS {r['blas']}: LML clgp - sklearn "
                                  f"(>= -{tol:.1e})", r["lml_diff"], -tol, unit=""))
    for t in targets:
        print(format_target(t))
    return {"rows": rows, "targets": targets}


def fit_profile(N: int = 100, fits: int = 20) -> dict[str, Any]:
    """cProfile of ``fits`` package fits at N (one BLAS thread): top functions by own time."""
    X, y = make_data(N)
    _fit_clgp(X, y, 0)
    prof = cProfile.Profile()
    with single_threaded_blas():
        t0 = time.perf_counter()
        prof.enable()
        for _ in range(fits):
            gp = _fit_clgp(X, y, 0)
        prof.disable()
        wall = (time.perf_counter() - t0) / fits
    stats = pstats.Stats(prof)
    total = sum(v[2] for v in stats.stats.values())
    top = sorted(stats.stats.items(), key=lambda kv: kv[1][2], reverse=True)[:10]
    rows = [{"function": f"{Path(k[0]).name}:{k[1]}({k[2]})", "calls_per_fit": v[1] / fits,
             "own_ms_per_fit": 1e3 * v[2] / fits, "share": v[2] / total} for k, v in top]
    evals = next((v[1] / fits for k, v in stats.stats.items() if k[2] == "_evaluate"), None)
    print(f"cProfile of the clgp fit at N = {N}: {wall * 1e3:.1f} ms per fit under the profiler, "
          f"{evals:.0f} likelihood evaluations per fit; own time per function:")
    print(format_table(rows, [("function", "function (own time)", ""), ("calls_per_fit", "calls/fit", ".1f"),
                              ("own_ms_per_fit", "ms/fit", ".2f"), ("share", "share", ".1%")]))
    return {"N": N, "fits": fits, "ms_per_fit_profiled": 1e3 * wall, "evaluations_per_fit": evals,
            "top_own_time": rows, "lml": gp.log_marginal_likelihood_value_}


def predict_section() -> dict[str, Any]:
    from clgp_casadi import GaussianProcess
    from clgp_casadi.jit import build_library, load_external

    X, y = make_data(100)
    with single_threaded_blas():
        gp = GaussianProcess().fit(X, y)
        sk = _fit_sklearn(X, y, 0)
        f = gp.casadi_function("bench_gp_mean")
        with tempfile.TemporaryDirectory(prefix="clgp_bench_") as tmp:
            lib = build_library([f], "bench_gp_mean", Path(tmp))
            ext = load_external("bench_gp_mean", lib)
            x = np.array([0.1, -0.2])
            out = np.zeros(1)
            buf, trigger = ext.buffer()
            buf.set_arg(0, memoryview(x))
            buf.set_res(0, memoryview(out))
            trigger()
            ref = float(sk.predict(x[None, :])[0])
            vm_buf, vm_trigger = f.expand().buffer()
            vm_out = np.zeros(1)
            vm_buf.set_arg(0, memoryview(x))
            vm_buf.set_res(0, memoryview(vm_out))
            xs = x[None, :]
            ns = {
                "compiled C, Function.buffer()": per_call_ns(trigger),
                "CasADi VM (SX), Function.buffer()": per_call_ns(vm_trigger),
                "CasADi Function call f(x)": per_call_ns(lambda: f(x)),
                "clgp GaussianProcess.predict": per_call_ns(lambda: gp.predict(xs)),
                "scikit-learn predict": per_call_ns(lambda: sk.predict(xs)),
            }
            agree = abs(out[0] - ref)
    base = ns["scikit-learn predict"]
    rows = [{"implementation": k, "ns": v, "speedup_vs_sklearn": base / v} for k, v in ns.items()]
    print(f"GP mean at one point, N = 100 (|compiled - sklearn| = {agree:.1e}):")
    print(format_table(rows, [("implementation", "implementation", ""), ("ns", "ns/call", ".0f"),
                              ("speedup_vs_sklearn", "vs sklearn", ".1f")]))
    t = target("predict one point: compiled C via buffer vs sklearn predict",
               base / ns["compiled C, Function.buffer()"], PREDICT_TARGET)
    print(format_target(t))
    return {"rows": rows, "abs_diff_vs_sklearn": agree, "targets": [t]}


def _c_window(N: int) -> Any:
    """The runtime's GP window (``clgp_window`` of a paper-plant library with an N-point window)."""
    from dataclasses import replace

    from clgp_casadi import load_plant
    from clgp_casadi.control_law import ControlLaw, LawSettings
    from clgp_casadi.design import Design
    from clgp_casadi.reference import as_reference
    from clgp_casadi.runtime.library import runtime_library, structure_of
    from clgp_casadi.runtime.routines import CWindow
    from clgp_casadi.simulation import SimulationSettings

    plant = load_plant("chowdhary2010")
    settings = SimulationSettings()
    settings = replace(settings, gp=replace(settings.gp, window=N))
    law = ControlLaw(plant, Design.for_plant(plant), as_reference(None), LawSettings())
    return CWindow(runtime_library(structure_of(law, settings)))


def _window_row(N: int, quick: bool) -> dict[str, Any]:
    """The runtime's C window, interleaved: one add (drop the oldest, append: O(N^2)), one
    refactorization with the hyperparameters fixed, and every 10th time a cold refit (the
    two data-derived starts), so that a slow phase of the machine hits all three alike."""
    from clgp_casadi.cases import get_case
    from clgp_casadi.runtime.config import config_values
    from clgp_casadi.simulation import SimulationSettings

    rounds = 30 if quick else 100
    X, y = make_data(N + rounds, seed=1)
    adds, fixed, full = [], [], []
    win = _c_window(N)
    optimize = config_values(get_case("e"), SimulationSettings(), 2)
    for i in range(N):
        win.add(X[i], y[i])
    win.refit(optimize)
    ell, sf2, sn2, _ = win.hyperparameters
    frozen = {**optimize, "fixed_hyper": 1, "fixed_ell": list(ell), "fixed_sf2": sf2, "fixed_sn2": sn2}
    cold = {**optimize, "warm_start": 0}
    for r, i in enumerate(range(N, N + rounds)):
        t0 = time.perf_counter()
        win.add(X[i], y[i])
        adds.append(time.perf_counter() - t0)
        t0 = time.perf_counter()
        win.refit(frozen)
        fixed.append(time.perf_counter() - t0)
        if r % 10 == 0 and (N <= 200 or r == 0):
            t0 = time.perf_counter()
            win.refit(cold)
            full.append(time.perf_counter() - t0)
            win.refit(frozen)  # back to the hyperparameters the adds are timed with
    add_s, fixed_s, full_s = (float(np.median(v)) for v in (adds, fixed, full))
    return {"N": N, "add_us": 1e6 * add_s, "fixed_refit_us": 1e6 * fixed_s, "full_refit_us": 1e6 * full_s,
            "vs_fixed": fixed_s / add_s, "vs_full": full_s / add_s, "full_refits_timed": len(full)}


def window_section(quick: bool) -> dict[str, Any]:
    rows = [_window_row(N, quick) for N in ((100,) if quick else (100, 200, 400))]
    print("GP window update in C (full window: drop oldest + append, fixed hyperparameters) vs refits:")
    print(format_table(rows, [("N", "N", "d"), ("add_us", "add us", ".0f"),
                              ("fixed_refit_us", "fixed-hyp fit us", ".0f"), ("full_refit_us", "full refit us", ".0f"),
                              ("vs_fixed", "fixed/add", ".2f"), ("vs_full", "full/add", ".1f")]))
    targets = []
    for r in rows:
        targets.append(target(f"window add N={r['N']} vs fixed-hyperparameter refactorization", r["vs_fixed"], 1.0))
        targets.append(target(f"window add N={r['N']} vs full refit", r["vs_full"], 10.0))
    for t in targets:
        print(format_target(t))
    return {"rows": rows, "targets": targets}


def in_loop_windows_section(quick: bool) -> dict[str, Any]:
    """The first in-loop fit's window (data every 0.1 s, 10-20 s) of cases d and e of every
    bundled model: the package's default fit against scikit-learn's default model
    (``GaussianProcessRegressor(n_restarts_optimizer=5)``: C * RBF, alpha = 1e-10) and against
    the same with an ARD RBF; LML and fit time, one BLAS thread for both."""
    from sklearn.gaussian_process import GaussianProcessRegressor
    from sklearn.gaussian_process.kernels import RBF, ConstantKernel

    from clgp_casadi import GaussianProcess, bundled_models, load_plant, simulate
    from clgp_casadi.simulation import SimulationSettings

    rows: list[dict[str, Any]] = []
    ks = np.arange(10_000, 20_000, 100)
    for name in bundled_models()[: 2 if quick else None]:
        for case in "de":
            with warnings.catch_warnings():
                warnings.simplefilter("ignore")
                res = simulate(load_plant(name), case, settings=SimulationSettings(T=20.0))
            X, targets = res.x[ks], res.terms["gp_target"][ks].reshape(len(ks), -1)  # one GP per channel
            n = X.shape[1]
            for j in range(targets.shape[1]):
                y = targets[:, j]
                with warnings.catch_warnings(), single_threaded_blas():
                    warnings.simplefilter("ignore")
                    med, _, vals = median_times({
                        "clgp": lambda X=X, y=y: GaussianProcess().fit(X, y),
                        "sk_default": lambda X=X, y=y: GaussianProcessRegressor(
                            n_restarts_optimizer=5, random_state=0).fit(X, y),
                        "sk_ard": lambda X=X, y=y, n=n: GaussianProcessRegressor(
                            ConstantKernel() * RBF(np.ones(n)), n_restarts_optimizer=5, random_state=0).fit(X, y),
                    }, 1 if quick else 3)
                channel = f" channel {j + 1}" if targets.shape[1] > 1 else ""
                rows.append({"window": f"{name} {case}{channel}",
                             "lml_clgp": vals["clgp"].log_marginal_likelihood_value_,
                             "lml_sk_default": vals["sk_default"].log_marginal_likelihood_value_,
                             "lml_sk_ard": vals["sk_ard"].log_marginal_likelihood_value_,
                             "clgp_ms": 1e3 * med["clgp"], "sk_default_ms": 1e3 * med["sk_default"],
                             "sk_ard_ms": 1e3 * med["sk_ard"],
                             "speedup_vs_sk_default": med["sk_default"] / med["clgp"]})
    print(format_table(rows, [("window", "window", ""), ("lml_clgp", "LML clgp", ".1f"),
                              ("lml_sk_default", "LML sklearn default r5", ".1f"),
                              ("lml_sk_ard", "LML sklearn ARD r5", ".1f"), ("clgp_ms", "clgp ms", ".0f"),
                              ("sk_default_ms", "sklearn ms", ".0f"), ("speedup_vs_sk_default", "speed-up", ".1f")]))
    worst = min(r["lml_clgp"] - r["lml_sk_default"] for r in rows)
    targets = [target("in-loop windows: min LML clgp - sklearn default with 5 restarts", worst, -0.01,
                      unit="")]
    for t in targets:
        print(format_target(t))
    return {"rows": rows, "targets": targets}


def run(quick: bool = False) -> dict[str, Any]:
    print(header("2. GP: fit, one-point prediction, window update (clgp vs scikit-learn)"))
    out = {"fit": fit_section(quick), "fit_profile": fit_profile(), "predict": predict_section(),
           "window": window_section(quick), "in_loop_windows": in_loop_windows_section(quick)}
    out["targets"] = (out["fit"]["targets"] + out["predict"]["targets"] + out["window"]["targets"]
                      + out["in_loop_windows"]["targets"])
    return out
