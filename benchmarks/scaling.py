"""Section 4, scaling of ``simulate`` wall time: against the simulated duration T, the
order n, the regressor size m and the GP window N, each with the log-log least-squares
exponent p of ``wall ~ x^p``.

The wall time includes building the fused step Function (a constant per run), so p
falls a little below the asymptotic exponent at the small end of each range. The
expected exponents: T -> 1 (one step per sample); n and m -> at most ~1 per step (the step's
expression grows linearly in n and m, the history stack's eigenvalues as m^3 but on tiny
matrices); N -> the per-step GP mean is O(N), the fits O(N^3) per evaluation, the window
updates O(N^2), so the total bends upwards with N.
"""
from __future__ import annotations

import statistics
import time
import warnings
from typing import Any

from benchmarks.common import format_table, format_target, header, loglog_exponent, target
from benchmarks.plants import chain_plant, wide_plant


def _sim(plant: Any, case: str, repeats: int, **settings: Any) -> dict[str, Any]:
    from clgp_casadi import simulate
    from clgp_casadi.simulation import SimulationSettings

    walls, res = [], None
    for _ in range(repeats):
        t0 = time.perf_counter()
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")  # RankConditionWarning of the wide regressors
            res = simulate(plant, case, settings=SimulationSettings(**settings))
        walls.append(time.perf_counter() - t0)
    wall = statistics.median(walls)
    gp = res.metrics.get("gp") or {}
    K = res.u.size
    return {"wall_s": wall, "us_per_sample": 1e6 * wall / K, "gp_fit_s": gp.get("fit_time_s"),
            "gp_update_s": gp.get("update_time_s"), "avg_err_pct": res.metrics["avg_tracking_error_pct"]}


def _series(name: str, key: str, xs: list[Any], make: Any, repeats: int) -> dict[str, Any]:
    rows = []
    for x in xs:
        row = {key: x}
        row.update(make(x, repeats))
        rows.append(row)
    p = loglog_exponent([r[key] for r in rows], [r["wall_s"] for r in rows])
    out: dict[str, Any] = {"name": name, "rows": rows, "exponent": p}
    cols = [(key, key, "g"), ("wall_s", "wall s", ".3f"), ("us_per_sample", "us/sample", ".1f")]
    if any(r.get("gp_fit_s") is not None for r in rows):
        cols += [("gp_fit_s", "GP fit s", ".3f"), ("gp_update_s", "GP update s", ".3f")]
        fits = [r["gp_fit_s"] for r in rows]
        if all(f is not None and f > 0 for f in fits):
            out["exponent_gp_fit"] = loglog_exponent([r[key] for r in rows], fits)
    cols.append(("avg_err_pct", "avg err %", ".3f"))
    print(f"{name}: fitted exponent p = {p:.2f}"
          + (f" (GP fit time alone: {out['exponent_gp_fit']:.2f})" if "exponent_gp_fit" in out else ""))
    print(format_table(rows, cols))
    return out


def run(quick: bool = False) -> dict[str, Any]:
    from clgp_casadi import load_plant
    from clgp_casadi.gp.schedule import GPSchedule

    print(header("4. scaling of simulate() wall time (median of repeats; exponent from a log-log fit)"))
    reps = 1 if quick else 3
    paper = load_plant("chowdhary2010")
    series = [
        _series("T, case a (paper plant, no events)", "T", [5, 10, 20] if quick else [5, 10, 20, 40, 80],
                lambda T, r: _sim(paper, "a", r, T=float(T)), reps),
        _series("order n, case d (chain plant, m = 4, T = 30 s; case e diverges at n = 8 with the default design)",
                "n", [2, 4, 8] if quick else list(range(2, 9)),
                lambda n, r: _sim(chain_plant(n), "d", r), reps),
        _series("regressor size m, case b (order 2, T = 2 s, learning throughout)", "m",
                [2, 8, 16] if quick else [2, 4, 8, 16, 32],
                lambda m, r: _sim(wide_plant(m), "b", r, T=2.0), reps),
        _series("GP window N, case e (paper plant, data every 10/N s so the window is full at 20 s)", "N",
                [25, 50, 100] if quick else [25, 50, 100, 200, 400],
                lambda N, r: _sim(paper, "e", r, gp=GPSchedule(window=N, sample_period=10.0 / N)), reps),
    ]
    if not quick:
        series.insert(1, _series("T, case e (paper plant, GP refits every 1 s after 20 s)", "T", [30, 60, 120],
                                 lambda T, r: _sim(paper, "e", r, T=float(T)), 1))
    targets = [target(f"wall vs T exponent ({s['name'].split(',')[1].strip()}), expect linear", s["exponent"],
                      1.1, higher_is_better=False, unit="") for s in series if s["name"].startswith("T, case a")]
    for t in targets:
        print(format_target(t))
    return {"repeats": reps, "series": series, "targets": targets}
