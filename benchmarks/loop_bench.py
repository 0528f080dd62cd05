"""The closed loop in compiled code: ``simulate`` per sample against the Python loop it replaced.

``python -m benchmarks.loop_bench [--baseline REF] [--repeats 5]``

The baseline is the project at git ref ``REF`` (default ``22a63bb``, the last commit whose
``simulate`` ran the per-sample Python loop around the CasADi VM step and the Python
learner), checked out into a temporary worktree and imported from there; the candidate is
this checkout. Each measurement is one fresh process that runs ``simulate(plant, case)`` once
to warm up (imports, the library cache) and then times three more calls of T = 30 s and three of
T = 15 s, interleaved, keeping the fastest of each: the time per sample is the 30 s call's wall
time over T / dt. Baseline and candidate processes alternate (interleaved),
and the figures are the ratios baseline / candidate of the min and of the median.

The first-run compile overhead is the candidate's first ``simulate`` of a plant with an
empty library cache (``CLGP_CACHE_DIR`` a new directory) minus a warm one, also interleaved.
"""
from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import tempfile
from pathlib import Path
from typing import Any

from benchmarks.common import target

ROOT = Path(__file__).resolve().parents[1]

_PROBE = """
import json, sys, time, warnings
warnings.simplefilter("ignore")
from clgp_casadi import SimulationSettings, load_plant, simulate
plant = load_plant(sys.argv[1]); case = sys.argv[2]
t0 = time.perf_counter(); simulate(plant, case); first = time.perf_counter() - t0
warm = half = float("inf")
for _ in range(3):  # the fastest of three calls of each length: one preemption cannot decide the difference
    t0 = time.perf_counter(); res = simulate(plant, case); warm = min(warm, time.perf_counter() - t0)
    t0 = time.perf_counter(); simulate(plant, case, settings=SimulationSettings(T=15.0))
    half = min(half, time.perf_counter() - t0)
K = len(res.t) - 1
print(json.dumps({"first_s": first, "warm_s": warm, "samples": K, "half_s": half,
                  "avg": res.metrics["avg_tracking_error_pct"]}))
"""


def _probe(tree: Path, plant: str, case: str, cache: Path | None = None) -> dict[str, Any]:
    env = dict(os.environ, PYTHONPATH=str(tree))
    if cache is not None:
        env["CLGP_CACHE_DIR"] = str(cache)
    out = subprocess.run([sys.executable, "-c", _PROBE, plant, case], cwd=tree, env=env, check=True,
                         capture_output=True, text=True).stdout
    return json.loads(out.strip().splitlines()[-1])


def _worktree(ref: str, into: Path) -> Path:
    subprocess.run(["git", "-C", str(ROOT), "worktree", "add", "--detach", str(into), ref], check=True,
                   capture_output=True)
    return into


def run(quick: bool = False, repeats: int | None = None, baseline: str = "22a63bb",
        cases: tuple[str, ...] = ("b", "e"), plant: str = "chowdhary2010") -> dict[str, Any]:
    """Ratios per case: baseline / candidate time per sample (min, median), and the compile overhead.

    Parameters
    ----------
    quick : bool
        Two repeats instead of five.
    repeats : int, optional
        Interleaved processes per side and case (overrides ``quick``).
    baseline : str
        Git ref of the baseline.
    cases : tuple of str
        The cases to time.
    plant : str
        The bundled plant.

    Returns
    -------
    dict
        ``{"cases": {case: {...}}, "compile": {...}}``.
    """
    repeats = repeats or (2 if quick else 5)
    results: dict[str, Any] = {"baseline": baseline, "plant": plant, "cases": {}}
    with tempfile.TemporaryDirectory(prefix="clgp-loop-bench-") as tmp:
        base = _worktree(baseline, Path(tmp) / "baseline")
        try:
            for case in cases:
                per: dict[str, list[float]] = {"baseline": [], "candidate": []}
                marginal: dict[str, list[float]] = {"baseline": [], "candidate": []}
                avg: dict[str, float] = {}
                for _ in range(repeats):
                    for side, tree in (("baseline", base), ("candidate", ROOT)):
                        r = _probe(tree, plant, case)
                        per[side].append(r["warm_s"] / r["samples"])
                        # the loop's own cost: the second half (15-30 s) over its samples, so the
                        # fixed per-call work (building the law, the result) cancels out
                        marginal[side].append((r["warm_s"] - r["half_s"]) / (r["samples"] / 2))
                        avg[side] = r["avg"]
                mins = {k: min(v) for k, v in per.items()}
                meds = {k: statistics.median(v) for k, v in per.items()}
                results["cases"][case] = {
                    "us_per_sample_min": {k: 1e6 * v for k, v in mins.items()},
                    "us_per_sample_median": {k: 1e6 * v for k, v in meds.items()},
                    "ratio_min": mins["baseline"] / mins["candidate"],
                    "ratio_median": meds["baseline"] / meds["candidate"],
                    "marginal_us_per_sample_median": {k: 1e6 * statistics.median(v) for k, v in marginal.items()},
                    "marginal_ratio_median": statistics.median(marginal["baseline"]) / statistics.median(
                        marginal["candidate"]),
                    "marginal_ratio_min": min(marginal["baseline"]) / min(marginal["candidate"]),
                    "avg_tracking_error_pct": avg}
            cold, warm = [], []
            for i in range(max(repeats // 2, 2)):
                r = _probe(ROOT, plant, "b", cache=Path(tmp) / f"cache{i}")
                cold.append(r["first_s"] - r["warm_s"])
                warm.append(r["warm_s"])
            results["compile"] = {"cold_minus_warm_s_min": min(cold), "cold_minus_warm_s_median":
                                  statistics.median(cold), "warm_s_median": statistics.median(warm)}
            cb, ce = results["cases"]["b"], results["cases"]["e"]
            results["targets"] = [
                target("simulate case b per sample vs the Python loop (whole call, ratio of minima)", cb["ratio_min"],
                       20.0),
                target("simulate case b per sample vs the Python loop (whole call, ratio of medians)",
                       cb["ratio_median"], 20.0),
                target("simulate case b per sample vs the Python loop (median, the loop alone)",
                       cb["marginal_ratio_median"], 20.0),
                target("simulate case e per sample vs the Python loop (whole call, ratio of medians)",
                       ce["ratio_median"], 5.0),
                target("simulate case e per sample vs the Python loop (median, the loop alone)",
                       ce["marginal_ratio_median"], 5.0),
                target("first-run compile overhead (cold - warm cache, median)", results["compile"][
                    "cold_minus_warm_s_median"], 3.0, higher_is_better=False, unit="s")]
        finally:
            subprocess.run(["git", "-C", str(ROOT), "worktree", "remove", "--force", str(base)], check=False,
                           capture_output=True)
    return results


def main(argv: list[str] | None = None) -> int:
    """Print the table (and the JSON with ``--json``)."""
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=5)
    ap.add_argument("--baseline", default="22a63bb")
    ap.add_argument("--json", action="store_true")
    a = ap.parse_args(argv)
    r = run(repeats=a.repeats, baseline=a.baseline)
    for case, v in r["cases"].items():
        print(f"case {case}: baseline {v['us_per_sample_median']['baseline']:.2f} us/sample, compiled "
              f"{v['us_per_sample_median']['candidate']:.3f} us/sample: {v['ratio_median']:.1f}x (median), "
              f"{v['ratio_min']:.1f}x (min); the loop alone (15-30 s): {v['marginal_ratio_median']:.1f}x (median), "
              f"{v['marginal_ratio_min']:.1f}x (min)")
    c = r["compile"]
    print(f"first-run compile overhead (cold cache - warm): {c['cold_minus_warm_s_median']:.2f} s median, "
          f"{c['cold_minus_warm_s_min']:.2f} s min")
    if a.json:
        print(json.dumps(r, indent=2))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
