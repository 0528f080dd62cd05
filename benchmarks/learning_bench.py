"""Section ``learning``: the cost of the stable (implicit) CL step against the paper's explicit
one, and of ``--reference auto`` against one simulation, in the same run.

(a) per sample: the simulator's fused step (controller + RK4 plant, case b, no GP window)
    built with ``cl_step="implicit"`` and ``"explicit"``, called through ``Function.buffer()``
    as ``simulate`` does; ratio implicit / explicit (target <= 1.3);
    also the ratio of the two Functions' SX operation counts (deterministic: the implicit
    step's ``cl_M (w + dt c)`` costs the same matrix-vector product as ``Z^T Z w``);
(b) per run: ``simulate(plant, "b")`` with each step, whole wall time (the implicit one also
    evaluates ``cl_matrix`` on every stack change);
(c) ``design_reference(plant, confirm=False)`` wall time (the search ``--reference auto``
    runs before the simulation) as a multiple of one ``simulate(plant, "b")`` of 30 s
    (reported, no target).

    python -m benchmarks --only learning
"""
from __future__ import annotations

import statistics
from typing import Any

from benchmarks.common import buffered_call_ns, format_table, header, median_times, target
from benchmarks.control_step import operations
from clgp_casadi import bundled_models, load_plant, simulate
from clgp_casadi.control_law import ControlLaw, LawSettings
from clgp_casadi.design import design
from clgp_casadi.reference import default_reference
from clgp_casadi.runtime.library import structure_of
from clgp_casadi.simulation import SimulationSettings

STEP_TARGET = 1.3


def _step_function(plant_name: str, method: str) -> Any:
    plant = load_plant(plant_name)
    law = ControlLaw(plant, design(plant), default_reference(plant.channels), LawSettings(cl_step=method))  # type: ignore[arg-type]
    return structure_of(law, SimulationSettings(), with_plant=False).functions["step_record"]


def _step_ns(plant_name: str, rounds: int) -> dict[str, float]:
    """ns per step of each method: the minimum over ``rounds`` interleaved medians (the least
    disturbed figure on a shared machine)."""
    fs = {m: _step_function(plant_name, m) for m in ("explicit", "implicit")}
    times: dict[str, list[float]] = {m: [] for m in fs}
    for _ in range(rounds):
        for m, f in fs.items():
            times[m].append(buffered_call_ns(f))
    return {m: min(v) for m, v in times.items()}


def _reference_cost(plant_name: str, repeats: int) -> dict[str, Any]:
    try:
        from clgp_casadi.excitation import design_reference
    except ImportError:
        return {}
    plant = load_plant(plant_name)
    med, _, _ = median_times({"simulate_b": lambda: simulate(plant, "b"),
                              "design_reference": lambda: design_reference(plant, confirm=False)}, repeats)
    return {"design_reference_s": med["design_reference"], "simulate_b_s": med["simulate_b"],
            "reference_cost_x_simulation": med["design_reference"] / med["simulate_b"]}


def _explicit_is_stable(plant: Any) -> bool:
    """Case b with the explicit CL step stays inside its stability bound (``dt gamma
    lambda_max < 2``); outside it the run diverges and there is no run to time."""
    from clgp_casadi.errors import SimulationDiverged

    try:
        simulate(plant, "b", law=LawSettings(cl_step="explicit"))
    except SimulationDiverged:
        return False
    return True


def run(quick: bool = False) -> dict[str, Any]:
    print(header("learning: implicit vs explicit CL step; --reference auto vs one simulation"))
    repeats = 3 if quick else 5
    rows: list[dict[str, Any]] = []
    for name in bundled_models():
        ns = _step_ns(name, 3 if quick else 5)
        ops = {m: operations(_step_function(name, m)) for m in ("explicit", "implicit")}
        plant = load_plant(name)
        methods = ("explicit", "implicit") if _explicit_is_stable(plant) else ("implicit",)
        med, _, _ = median_times({m: (lambda m=m, p=plant: simulate(p, "b", law=LawSettings(cl_step=m)))
                                  for m in methods}, repeats, warmup=1)
        explicit_s = med.get("explicit")
        row = {"plant": name, "m": plant.m, "explicit_ns": ns["explicit"], "implicit_ns": ns["implicit"],
               "step_ratio": ns["implicit"] / ns["explicit"], "ops_ratio": ops["implicit"] / ops["explicit"],
               "run_explicit_s": explicit_s, "run_implicit_s": med["implicit"],
               "run_ratio": med["implicit"] / explicit_s if explicit_s else None,  # None: explicit diverges
               "explicit_diverges": explicit_s is None}
        row.update(_reference_cost(name, 1 if quick else 3))
        rows.append(row)
    cols = [("plant", "plant", ""), ("m", "m", "d"), ("explicit_ns", "explicit ns/step", ".0f"),
            ("implicit_ns", "implicit ns/step", ".0f"), ("step_ratio", "ratio", ".3f"),
            ("ops_ratio", "operations ratio", ".3f"),
            ("run_ratio", "case-b run ratio", ".3f"),
            ("reference_cost_x_simulation", "auto ref / 1 sim", ".1f")]
    print(format_table(rows, cols))
    worst = max(r["step_ratio"] for r in rows)
    targets = [target("implicit / explicit CL step per sample (worst bundled plant)", worst, STEP_TARGET,
                      higher_is_better=False),
               target("implicit / explicit fused step, SX operations (worst bundled plant)",
                      max(r["ops_ratio"] for r in rows), STEP_TARGET, higher_is_better=False)]
    costs = [r["reference_cost_x_simulation"] for r in rows if "reference_cost_x_simulation" in r]
    return {"rows": rows, "targets": targets, "step_ratio_worst": worst,
            "reference_cost_median_x_simulation": statistics.median(costs) if costs else None}
