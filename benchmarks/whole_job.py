"""Section 1, the whole job: ``run_cases()`` (cases a-e of the paper preset) against
:mod:`benchmarks.baseline` (numpy control law per sample, Python RK4, scikit-learn GP).

Both run with BLAS on one thread (the package sets this itself inside ``simulate``; the
baseline gets the same, which is also its fastest setting on this machine: multi-threaded
OpenBLAS on 100 x 100 matrices only adds synchronization). Runs are interleaved and the
medians compared. The two tables must agree: the schedules are the same, only the GP
hyperparameter optimizers differ (scipy L-BFGS-B on the package's exact gradient vs
scikit-learn's), so the tracking errors differ at the level of the optimizers' tolerance.
"""
from __future__ import annotations

import types
from typing import Any

from benchmarks import baseline
from benchmarks.common import format_target, header, median_times, single_threaded_blas, target

TARGET_SPEEDUP = 10.0


def _package_run() -> dict[str, Any]:
    from clgp_casadi.reproduce import run_cases

    return {c: r.metrics for c, r in run_cases().items()}


def _compiled_backend_available() -> bool:
    import inspect

    from clgp_casadi import simulate

    return "backend" in inspect.signature(simulate).parameters


def _compiled_run() -> dict[str, Any]:
    """The same five cases through ``simulate(..., backend="compiled")`` (gcc-built step)."""
    from clgp_casadi import load_plant, simulate
    from clgp_casadi.reproduce import PAPER_PLANT

    plant = load_plant(PAPER_PLANT)
    return {c: simulate(plant, c, backend="compiled").metrics for c in "abcde"}


def _max_rel_diff(a: dict[str, Any], b: dict[str, Any]) -> tuple[float, float]:
    """Max relative difference of the average tracking errors, and of every phase error."""
    avg = max(abs(a[c]["avg_tracking_error_pct"] / b[c]["avg_tracking_error_pct"] - 1) for c in a)
    phase = max(abs(a[c]["phase_tracking_error_pct"][p] / b[c]["phase_tracking_error_pct"][p] - 1)
                for c in a for p in a[c]["phase_tracking_error_pct"])
    return avg, phase


def run(quick: bool = False) -> dict[str, Any]:
    from clgp_casadi.reproduce import format_table

    print(header("1. whole job: run_cases() (cases a-e, 30 s at 1 kHz) vs numpy/RK4/scikit-learn baseline"))
    repeats = 1 if quick else 3
    fns = {"baseline": baseline.run_cases, "clgp": _package_run}
    if _compiled_backend_available():
        _compiled_run()  # builds (or finds cached) the two step libraries outside the timing
        fns["clgp_compiled"] = _compiled_run
    with single_threaded_blas():
        med, times, values = median_times(fns, repeats=repeats)
    base, pkg = values["baseline"], values["clgp"]
    ratio = med["baseline"] / med["clgp"]
    avg_diff, phase_diff = _max_rel_diff(base, pkg)
    as_results = lambda d: {c: types.SimpleNamespace(metrics=m) for c, m in d.items()}  # noqa: E731
    print("clgp_casadi run_cases():")
    print(format_table(as_results(pkg)))
    print("baseline (numpy + Python RK4 + scikit-learn):")
    print(format_table(as_results(base)))
    per_case = {c: {"clgp_s": pkg[c]["wall_s"], "baseline_s": base[c]["wall_s"]} for c in pkg}
    print("per case (last repeat), s: " + ", ".join(
        f"{c} {v['baseline_s']:.2f}/{v['clgp_s']:.2f}" for c, v in per_case.items()) + "  (baseline/clgp)")
    print(f"wall, median of {repeats}: baseline {med['baseline']:.2f} s, clgp run_cases() {med['clgp']:.2f} s "
          f"-> {ratio:.2f}x")
    if "clgp_compiled" in med:
        print(f"  the same cases with simulate(..., backend='compiled'): {med['clgp_compiled']:.2f} s -> "
              f"{med['baseline'] / med['clgp_compiled']:.2f}x (max rel. diff of avg errors vs run_cases(): "
              f"{_max_rel_diff(values['clgp_compiled'], pkg)[0]:.1e})")
    print(f"max relative difference of the average tracking errors: {avg_diff:.2e} "
          f"(of all phase errors: {phase_diff:.2e})")
    targets = [target("run_cases() speed-up over the baseline", ratio, TARGET_SPEEDUP),
               target("max rel. difference of avg tracking error", avg_diff, 1e-3,
                      higher_is_better=False, unit="")]
    for t in targets:
        print(format_target(t))
    return {"repeats": repeats, "times_s": times, "median_s": med, "speedup": ratio,
            "speedup_compiled_backend": med["baseline"] / med["clgp_compiled"] if "clgp_compiled" in med else None,
            "max_rel_diff_avg_tracking_error": avg_diff, "max_rel_diff_phase_tracking_error": phase_diff,
            "per_case_last_s": per_case,
            "gp_fit_time_s": {"clgp": {c: (pkg[c]["gp"] or {}).get("fit_time_s") for c in pkg},
                              "baseline": {c: (base[c]["gp"] or {}).get("fit_time_s") for c in base}},
            "table_clgp": format_table(as_results(pkg)), "table_baseline": format_table(as_results(base)),
            "targets": targets}
