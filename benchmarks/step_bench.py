"""Section 3, one control step: :func:`benchmarks.control_step.run` for orders 2, 4 and 8
(2 and 8 with ``--quick``),
plus the physical-limit figure, achieved GFLOP/s.

``control_step.run`` times the fused ``{plant}_step`` (law + GP mean over N = 100 points +
CL update) four ways: generated C in a C loop, the compiled library through
``Function.buffer()``, the CasADi VM and a numpy baseline. Orders 2 and 4 are bundled
plants; order 8 is :func:`benchmarks.plants.chain_plant` (``phi = [sin x1, x2 |x2|,
cos(x1) x8, 1]``), handed to ``control_step`` together with its numpy regressor.

Flops are counted from the expression graph of the same step Function
(:func:`benchmarks.flops.count_flops`: +, -, *, /, negation, square, reciprocal and each
elementary function as one flop) and divided by the measured time.
"""
from __future__ import annotations

import contextlib
import importlib
import inspect
from collections.abc import Iterator
from typing import Any

import numpy as np

from benchmarks.common import format_table, format_target, header, target
from benchmarks.flops import count_flops
from benchmarks.plants import chain_plant

ORDERS = (2, 4, 8)
GP_POINTS = 100
CHAIN8 = "bench_chain8"


def _chain8_numpy(x: np.ndarray) -> np.ndarray:
    """phi of :func:`chain_plant` (8) in numpy."""
    return np.array([np.sin(x[0]), x[1] * abs(x[1]), np.cos(x[0]) * x[7], 1.0])


@contextlib.contextmanager
def _with_order8(cs: Any) -> Iterator[None]:
    """Make ``control_step`` know order 8 (the benchmark's chain plant) for one call."""
    plants, regs, loader = dict(cs.ORDER_PLANTS), dict(cs.NUMPY_REGRESSORS), cs.load_plant
    cs.ORDER_PLANTS[8] = CHAIN8
    cs.NUMPY_REGRESSORS[CHAIN8] = _chain8_numpy
    cs.load_plant = lambda name: chain_plant(8) if name == CHAIN8 else loader(name)
    try:
        yield
    finally:
        cs.ORDER_PLANTS.clear()
        cs.ORDER_PLANTS.update(plants)
        cs.NUMPY_REGRESSORS.clear()
        cs.NUMPY_REGRESSORS.update(regs)
        cs.load_plant = loader


def step_flops(plant_name: str, order: int, gp_points: int) -> dict[str, Any]:
    """Flop count of ``{plant}_step`` as :func:`clgp_casadi.codegen.functions.controller_functions` builds it."""
    from clgp_casadi import LawSettings, design, load_plant
    from clgp_casadi.control_law import ControlLaw
    from clgp_casadi.controller import ControllerSymbols
    from clgp_casadi.reference import as_reference

    plant = chain_plant(8) if plant_name == CHAIN8 else load_plant(plant_name)
    law = ControlLaw(plant, design(plant), as_reference(None), LawSettings())
    return count_flops(ControllerSymbols(law, 1e-3, gp_points).step_function(f"{plant.name}_step"))


def run(quick: bool = False) -> dict[str, Any]:
    print(header(f"3. one control step, N = {GP_POINTS} GP points: generated C / compiled buffer / "
                 "CasADi VM vs numpy"))
    try:
        cs = importlib.import_module("benchmarks.control_step")
    except ImportError as exc:
        print(f"benchmarks/control_step.py is not available ({exc}); section skipped")
        return {"skipped": str(exc), "targets": []}
    kwargs: dict[str, Any] = {"repeats": 3} if quick else {}
    params = inspect.signature(cs.run).parameters
    kwargs = {k: v for k, v in kwargs.items() if k in params}
    with _with_order8(cs):
        rows = cs.run(orders=(2, 8) if quick else ORDERS, gp_points=GP_POINTS, **kwargs)
    counts: dict[str, dict[str, Any]] = {}
    for r in rows:
        if r["plant"] not in counts:
            counts[r["plant"]] = step_flops(r["plant"], r["order"], r["gp_points"])
        c = counts[r["plant"]]
        r["flops"] = c["flops"]
        r["elementary_ops"] = c["elementary"]
        r["gflop_per_s"] = c["flops"] / r["ns_per_step"]
        r["ns_per_flop"] = r["ns_per_step"] / c["flops"]
    print(format_table(rows, [("plant", "plant", ""), ("order", "n", "d"), ("variant", "variant", ""),
                              ("ns_per_step", "ns/step", ".0f"), ("speedup_vs_numpy", "vs numpy", ".1f"),
                              ("flops", "flops", "d"), ("elementary_ops", "of which exp/sin/..", "d"),
                              ("gflop_per_s", "GFLOP/s", ".2f")]))
    for name, c in counts.items():
        print(f"{name}: {c['flops']} flops per step ({c['arithmetic']} arithmetic + {c['elementary']} "
              f"elementary functions; {c['other']} comparisons/sign ops not counted); by op: {c['by_op']}")
    targets = []
    for r in rows:
        if r.get("target_speedup"):
            targets.append(target(f"step {r['plant']} {r['variant']} vs numpy", r["speedup_vs_numpy"],
                                  r["target_speedup"]))
    for t in targets:
        print(format_target(t))
    return {"rows": rows, "flop_counts": counts, "targets": targets}
