"""``python -m benchmarks.doc_figures [--only GROUP ...]``: every registered number of README and docs, recomputed.

Each :class:`Figure` names a page, a regular expression that matches the documented text
once (one group per number) and the group of runs that produce the numbers; ``rtol`` is the
relative tolerance the test (tests/test_docs.py) allows before the page must be updated.
This script prints, per figure, the documented and the current values and marks the ones
outside their tolerance: rerun it and paste the current values after a change of the
defaults.  Groups are computed once and cached for the run.
"""
from __future__ import annotations

import argparse
import math
import re
import warnings
from collections.abc import Callable
from dataclasses import dataclass, replace
from functools import cache
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
NUM = r"([0-9][0-9.]*(?:e-?[0-9]+)?)"

#: The paper plant with 3 sin(500 t) added to its disturbance (docs/verification.md).
FAST_PLANT = '''\
import casadi as ca
from clgp_casadi import Plant

def make_plant():
    return Plant(name="fast_disturbance", order=2,
                 regressor=lambda x: [ca.sin(x[0]), ca.fabs(x[1]) * x[0], ca.exp(x[0] * x[1])],
                 w_true=[1.0, -1.0, 0.5], disturbance=lambda x, t: ca.cos(x[0]) + x[1] + 3 * ca.sin({omega} * t))
'''


@dataclass(frozen=True)
class Figure:
    """Numbers of one documented passage: ``pattern`` (groups = numbers) on ``page``, from ``compute``.

    ``rtol``: relative tolerance, one for all numbers or one per number; a negative entry
    ``-f`` means "within a factor f" (for errors that round-off ties decide).
    """

    name: str
    page: str
    pattern: str
    compute: Callable[[], list[float]]
    rtol: float | tuple[float, ...]
    group: str


def _quiet_simulate(plant, case, **kw):  # type: ignore[no-untyped-def]
    from clgp_casadi import simulate

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        return simulate(plant, case, **kw)


@cache
def _paper_cases() -> dict[str, dict]:
    from clgp_casadi import load_plant

    plant = load_plant("chowdhary2010")
    return {c: _quiet_simulate(plant, c).metrics for c in "abce"}


def readme_ratios() -> list[float]:
    """Average tracking error a / b and c / e (README: "cuts ... 25x", "35x below")."""
    m = _paper_cases()
    return [m["a"]["avg_tracking_error_pct"] / m["b"]["avg_tracking_error_pct"],
            m["c"]["avg_tracking_error_pct"] / m["e"]["avg_tracking_error_pct"]]


def divergence_time() -> list[float]:
    """t at which case b of the paper plant diverges with gamma = 1e7 (T = 1 s)."""
    from clgp_casadi import LawSettings, SimulationDiverged, SimulationSettings, load_plant

    try:
        _quiet_simulate(load_plant("chowdhary2010"), "b", law=LawSettings(gamma=1e7),
                        settings=SimulationSettings(T=1.0))
    except SimulationDiverged as exc:
        return [exc.t]
    return [math.inf]


def _worst_weight(plant, reference) -> float:  # type: ignore[no-untyped-def]
    from clgp_casadi import SimulationSettings

    res = _quiet_simulate(plant, "b", reference=reference, settings=SimulationSettings(T=10.0))
    return max(res.metrics["param_error_per_weight_pct"])


@cache
def _auto(name: str) -> list[float]:
    from clgp_casadi import load_plant
    from clgp_casadi.excitation import design_reference

    plant = load_plant(str(ROOT / "examples" / "duffing.py") if name == "duffing" else name)
    auto = design_reference(plant, confirm=False).reference
    return [_worst_weight(plant, None), _worst_weight(plant, auto)]


@cache
def _verify_plant(name: str, dt: float = 1e-3, omega: float | None = None,
                  cases: tuple[str, ...] = ("d", "e")) -> dict:
    import tempfile

    from clgp_casadi import SimulationSettings, load_plant, verify
    from clgp_casadi.verification.box import VerificationBox

    if omega is not None:
        with tempfile.TemporaryDirectory() as tmp:
            f = Path(tmp) / "fast.py"
            f.write_text(FAST_PLANT.replace("{omega}", f"{omega:g}"))
            plant = load_plant(str(f))
    else:
        plant = load_plant(name)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        box = VerificationBox(x=1.2) if name == "cart_pole" else VerificationBox()  # |theta| < pi/2
        rep = verify(plant, samples=200, box=box, cases=cases, settings=SimulationSettings(dt=dt))
    return rep.to_json()["sampled_loop"]


def dt_table() -> list[float]:
    """Case e settled bound at 0.5 / 1 / 2 ms: paper plant, then + 3 sin(500 t), row by row."""
    out: list[float] = []
    for dt in (5e-4, 1e-3, 2e-3):
        out += [_verify_plant("chowdhary2010", dt)["cases"]["e"]["ultimate_bound_e"],
                _verify_plant("fast", dt, 500.0)["cases"]["e"]["ultimate_bound_e"]]
    return out


def rate_table() -> list[float]:
    """Case e settled bound at dt = 1 ms against the rate 3 omega of 3 sin(omega t)."""
    return [_verify_plant("fast", 1e-3, r / 3, ("e",))["cases"]["e"]["ultimate_bound_e"]
            for r in (15, 45, 120, 240, 375, 750, 1500, 3000)]


def measured_row(name: str) -> Callable[[], list[float]]:
    """d / e settled bound, limit, whole-run d / e, V-falls per phase of case e (in %)."""
    def row() -> list[float]:
        sl = _verify_plant("fast", 1e-3, 500.0) if name == "fast" else _verify_plant(name)
        d, e = sl["cases"]["d"], sl["cases"]["e"]
        return [d["ultimate_bound_e"], e["ultimate_bound_e"], sl["limit"], d["run_ultimate_bound_e"],
                e["run_ultimate_bound_e"], *(100 * v for v in e["phase_decrease_fraction"].values())]
    return row


def stack_ZtZ(result, settings) -> np.ndarray:  # type: ignore[no-untyped-def]
    """Z^T Z at the end of learning of a measured-x_n' run, rebuilt by the stack rule from the
    logged regressors, targets and novelty (the pairs the run offered its stack)."""
    import sys

    from clgp_casadi.blas_threads import single_threaded_blas

    sys.path.insert(0, str(ROOT / "tests"))
    from oracles.stack import HistoryStack  # the numpy oracle of the runtime's stack, decision by decision

    stack = HistoryStack(result.plant.m, settings.stack)
    nov, ys = result.terms["novelty"], result.terms["stack_y"]
    with single_threaded_blas():
        for k in range(int(round(settings.learning_end / settings.dt))):
            if nov[k] >= settings.stack.eps_rec:
                stack.consider(result.phi[k], ys[k])
    return stack.ZtZ


@cache
def _noise_runs(name: str, accel: str, sigma: float, seeds: int = 8) -> tuple[float, float, float]:
    """(RMS over seeds of the actual end-of-learning error, mean prediction, mean noise-free
    prediction) of case b, T = 10 s."""
    import sys

    from clgp_casadi import SimulationSettings, load_plant
    from clgp_casadi.sensing import SensorSettings

    sys.path.insert(0, str(ROOT / "tests" / "plants"))
    import third_order

    plant = third_order.make_plant() if name == "third_order" else load_plant(name)
    act, pred, decay = [], [], []
    for seed in range(seeds):
        sens = SensorSettings(meas_noise=(sigma,), seed=seed, accel=accel)
        settings = SimulationSettings(T=10.0, sensors=sens)
        res = _quiet_simulate(plant, "b", settings=settings)
        st = res.metrics["stack"]  # the run's prediction includes the noise floor (from its Z^T Z)
        pred.append(st["predicted_param_error_pct"])
        decay.append(math.sqrt(max(pred[-1] ** 2 - st["noise_floor_pct"] ** 2, 0.0)))  # noise-free part
        act.append(res.metrics["param_error_pct_end_of_learning"])
    return float(np.sqrt(np.mean(np.square(act)))), float(np.mean(pred)), float(np.mean(decay))


def _pair(name: str, accel: str, sigma: float) -> Callable[[], list[float]]:
    return lambda: list(_noise_runs(name, accel, sigma)[:2])


@cache
def _real_loop(variant: str) -> dict:
    from clgp_casadi import SimulationSettings, load_plant
    from clgp_casadi.sensing import SensorSettings

    sens = {"noise": SensorSettings(meas_noise=(1e-3,), seed=0),
            "estimated": SensorSettings(meas_noise=(1e-3,), accel="estimated"),
            "estimated_ideal": SensorSettings(accel="estimated"), "ideal": SensorSettings()}[variant]
    settings = replace(SimulationSettings(), sensors=sens)
    return _quiet_simulate(load_plant("chowdhary2010"), "e", settings=settings).metrics


def real_loop_ideal() -> list[float]:
    m = _real_loop("ideal")
    return [m["phase_tracking_error_pct"]["20-30"], m["param_error_pct_end_of_learning"]]


def real_loop_noise() -> list[float]:
    m, ideal = _real_loop("noise"), _real_loop("ideal")
    return [m["param_error_pct_end_of_learning"], ideal["phase_tracking_error_pct"]["10-20"],
            m["phase_tracking_error_pct"]["10-20"]]


def real_loop_estimated() -> list[float]:
    ideal, noisy = _real_loop("estimated_ideal"), _real_loop("estimated")
    return [ideal["param_error_pct_end_of_learning"], noisy["param_error_pct_end_of_learning"],
            ideal["phase_tracking_error_pct"]["20-30"], noisy["phase_tracking_error_pct"]["20-30"]]


@cache
def _generated_sizes(plant: str) -> tuple[int, int]:
    """Bytes of ``{plant}_controller.c`` and ``.h`` at N = 100 (generated, not compiled)."""
    import tempfile

    from clgp_casadi.codegen import generate_controller

    with tempfile.TemporaryDirectory() as tmp:
        generate_controller(plant, tmp, gp_points=100)
        return ((Path(tmp) / f"{plant}_controller.c").stat().st_size,
                (Path(tmp) / f"{plant}_controller.h").stat().st_size)


def codegen_paper_sizes() -> list[float]:
    return [float(v) for v in _generated_sizes("chowdhary2010")]


def codegen_other_sizes() -> list[float]:
    return [_generated_sizes(p)[0] / 1000 for p in ("speed_drag", "dc_motor_pendulum", "flexible_joint")]


@cache
def _mimo_cases() -> dict[tuple[str, str], dict]:
    from clgp_casadi import load_plant

    return {(name, c): _quiet_simulate(load_plant(name), c).metrics
            for name in ("two_link_arm", "surface_vessel") for c in "abcde"}


def mimo_row(case: str) -> Callable[[], list[float]]:
    """docs/tutorials/multi-input.md's table row of ``case``: average and 20-30 s error of both plants."""
    def row() -> list[float]:
        m = _mimo_cases()
        runs = [m[(name, case)] for name in ("two_link_arm", "surface_vessel")]
        return [v for r in runs for v in (r["avg_tracking_error_pct"], r["phase_tracking_error_pct"]["20-30"])]
    return row


V = "docs/verification.md"
T = "docs/theory.md"
# tolerances: a deterministic simulation reproduces to round-off, but the stack's replacement
# ties and the GP's optimizer can move a small error by tens of % (docs/theory.md, "Concurrent
# learning"); ratios of large errors are stable to a few %.
FIGURES = [
    *[Figure(f"multi-input case {c}", "docs/tutorials/multi-input.md",
             rf"\| {c} \| " + NUM + r" \| " + NUM + r" \| " + NUM + r" \| " + NUM + r" \|", mimo_row(c), 0.01,
             "multi-input") for c in "abcde"],
    Figure("readme ratios", "README.md", r"Concurrent learning \(b\) cuts the fixed-model error \(a\) " + NUM
           + r"x;.*?keep the error " + NUM + r"x below", readme_ratios, 0.1, "paper"),
    Figure("gamma divergence README", "README.md", r"gamma = 1e7 diverges at t = " + NUM + " s", divergence_time,
           0.05, "paper"),
    Figure("gamma divergence theory", T, r"Gamma = 1e7 diverges at t = " + NUM + " s", divergence_time, 0.05,
           "paper"),
    Figure("auto duffing", T, r"Duffing `examples/duffing.py` " + NUM + r" % ->\s+" + NUM + " %",
           lambda: _auto("duffing"), (0.05, -3.0), "auto"),
    Figure("auto wing_rock", T, r"wing_rock " + NUM + r" % \(its 0.0095 weight\) ->\s+" + NUM + " %",
           lambda: _auto("wing_rock"), (0.05, -3.0), "auto"),
    Figure("auto flexible_joint", T, r"flexible_joint\s+" + NUM + r" % ->\s+" + NUM + " %",
           lambda: _auto("flexible_joint"), (0.05, -3.0), "auto"),
    Figure("noise paper 1e-3", T, r"paper\s+plant " + NUM + r" % against " + NUM + r" % at sigma = 1e-3",
           _pair("chowdhary2010", "measured", 1e-3), 0.3, "noise"),
    Figure("noise paper 1e-2", T, NUM + r" % against " + NUM + r" % at 1e-2; the",
           _pair("chowdhary2010", "measured", 1e-2), 0.3, "noise"),
    Figure("noise third 1e-3", T, r"\(tests/plants/third_order.py\) " + NUM + r" % against " + NUM + " % at 1e-3",
           _pair("third_order", "measured", 1e-3), 0.3, "noise"),
    Figure("noise third 1e-2", T, r"and " + NUM + r" % against " + NUM + r" % at 1e-2 \(tests/test_noise_prediction",
           _pair("third_order", "measured", 1e-2), 0.3, "noise"),
    Figure("noise paper integral", T, r"RMS " + NUM + r" % over 8 seeds against the predicted " + NUM + " %",
           _pair("chowdhary2010", "estimated", 1e-3), 0.3, "noise"),
    Figure("noise third integral", T, r"3rd-order test plant, RMS " + NUM + r" % against " + NUM
           + r" % \(the run's own prediction, from its\s+Z\^T Z; it warns above 1 %\), where the noise-free "
           + r"prediction says " + NUM + " %",
           lambda: list(_noise_runs("third_order", "estimated", 1e-3)),
           (0.3, 0.3, -3.0), "noise"),
    Figure("sampled dt table", V, r"\| 0.5 ms \| " + NUM + r" \| " + NUM + r" \|\n\| 1 ms \| " + NUM + r" \| " + NUM
           + r" \|\n\| 2 ms \| " + NUM + r" \| " + NUM + r" \|", dt_table, 0.2, "sampled"),
    Figure("sampled rate table", V, r"\| ultimate_bound_e \|" + r" \|".join([" " + NUM] * 8) + r" \|",
           rate_table, 0.2, "sampled"),
    *[Figure(f"sampled {m}", V, r"\| " + re.escape(label) + r" \| " + NUM + " / " + NUM + r" \| " + NUM + r" \| "
             + NUM + " / " + NUM + r" \| " + NUM + " / " + NUM + " / " + NUM + r" % \|", measured_row(m), 0.2,
             "sampled")
      for m, label in [("cart_pole", "cart_pole"), ("chowdhary2010", "chowdhary2010"),
                       ("dc_motor_pendulum", "dc_motor_pendulum"), ("flexible_joint", "flexible_joint"),
                       ("speed_drag", "speed_drag"), ("wing_rock", "wing_rock"),
                       ("fast", "chowdhary2010 + 3 sin(500 t) in d")]],
    Figure("codegen .c/.h bytes", "docs/codegen.md", r"\| `chowdhary2010_controller.c` \| ([0-9 ]+) \|\n"
           r"\| `chowdhary2010_controller.h` \| ([0-9 ]+) \|", codegen_paper_sizes, 0.05, "codegen"),
    Figure("codegen other plants", "docs/codegen.md", r"speed_drag .c " + NUM + r" KB, dc_motor_pendulum " + NUM
           + r" KB, flexible_joint " + NUM + " KB", codegen_other_sizes, 0.05, "codegen"),
    Figure("real-loop ideal", "docs/tutorials/real-loop.md", r"Last-phase \(20-30 s\) tracking error " + NUM
           + r" %, parameter error at 10 s " + NUM + " %", real_loop_ideal, 0.3, "real-loop"),
    Figure("real-loop noise", "docs/tutorials/real-loop.md", r"\(parameter\s+error " + NUM
           + r" %\).*?in 10-20 s rises from " + NUM + " % to " + NUM + " %", real_loop_noise, 0.3, "real-loop"),
    Figure("real-loop estimated", "docs/tutorials/real-loop.md", r"10 s: " + NUM + r" % without noise, " + NUM
           + r" % with noise 1e-3.*?last phase " + NUM + " % and " + NUM + " %", real_loop_estimated, 0.3,
           "real-loop"),
]


def documented(fig: Figure) -> list[float]:
    """The numbers ``fig.pattern`` reads on its page (it must match exactly once)."""
    text = (ROOT / fig.page).read_text()
    found = list(re.finditer(fig.pattern, text, re.S))
    if len(found) != 1:
        raise LookupError(f"{fig.name}: the pattern matches {len(found)} times on {fig.page}")
    return [float(v.replace(" ", "")) for v in found[0].groups()]  # "218 301" is one number


def drift(fig: Figure) -> tuple[list[float], list[float], bool]:
    """(documented, current, within rtol) of one figure."""
    doc, now = documented(fig), fig.compute()
    tols = fig.rtol if isinstance(fig.rtol, tuple) else (fig.rtol,) * len(now)

    def close(a: float, b: float, tol: float) -> bool:
        if tol < 0:  # within a factor -tol
            return a > 0 and b > 0 and abs(math.log(a / b)) <= math.log(-tol)
        return abs(a - b) <= tol * abs(b) + 1e-12

    ok = len(doc) == len(now) == len(tols) and all(close(a, b, r) for a, b, r in zip(doc, now, tols))
    return doc, now, ok


def main(argv: list[str] | None = None) -> int:
    """Print every figure: documented, current, and whether it is within its tolerance."""
    ap = argparse.ArgumentParser(prog="python -m benchmarks.doc_figures")
    ap.add_argument("--only", nargs="*", default=None, help="groups: " + ", ".join(sorted({f.group for f in FIGURES})))
    args = ap.parse_args(argv)
    bad = 0
    for fig in FIGURES:
        if args.only and fig.group not in args.only:
            continue
        doc, now, ok = drift(fig)
        bad += not ok
        print(f"{'ok   ' if ok else 'DRIFT'} {fig.page}: {fig.name} (rtol {fig.rtol})\n"
              f"      documented {doc}\n      current    {[float(f'{v:.3g}') for v in now]}", flush=True)
    return 1 if bad else 0


if __name__ == "__main__":
    raise SystemExit(main())
