"""From the paper's ideal loop to a real one: case e under each non-ideality.

    python examples/real_loop.py [OUT_DIR] [PLANT ...]

Prints a markdown table (tracking per phase, parameter error at the end of learning,
mean |u_rob| in 20-30 s, saturated fraction, wall time relative to the ideal run) for each
plant, and writes OUT_DIR/real_loop.png (the figure of docs/tutorials/real-loop.md) for the
first plant.  The u_max runs are set from the peak |u| of the ideal run.
"""
from __future__ import annotations

import sys
import warnings
from pathlib import Path
from typing import Any

import numpy as np

from clgp_casadi import SimulationDiverged, SimulationSettings, load_plant, simulate
from clgp_casadi.actuator import ActuatorSettings
from clgp_casadi.sensing import SensorSettings

NOISE = 1e-3


def variants(u_peak: float) -> dict[str, SimulationSettings]:
    """The runs of the table, by label."""
    s = SensorSettings
    a = ActuatorSettings
    return {
        "ideal": SimulationSettings(),
        f"noise {NOISE:g}": SimulationSettings(sensors=s(meas_noise=(NOISE,))),
        "no x_n' sensor": SimulationSettings(sensors=s(accel="estimated")),
        f"no x_n' sensor + noise {NOISE:g}": SimulationSettings(sensors=s(accel="estimated", meas_noise=(NOISE,))),
        "u_max = 1.5 peak": SimulationSettings(actuator=a(u_max=1.5 * u_peak)),
        "u_max = 0.5 peak": SimulationSettings(actuator=a(u_max=0.5 * u_peak)),
        "rate_max = 100/s": SimulationSettings(actuator=a(rate_max=100.0)),
        "delay 5 samples": SimulationSettings(actuator=a(delay=5)),
    }


def run_plant(plant_name: str) -> tuple[list[dict[str, Any]], dict[str, Any], float]:
    plant = load_plant(plant_name)
    warnings.simplefilter("ignore")
    ideal = simulate(plant, "e")
    u_peak = float(np.max(np.abs(ideal.terms["u_applied"])))
    rows, results = [], {}
    for label, settings in variants(u_peak).items():
        try:
            res = ideal if label == "ideal" else simulate(plant, "e", settings=settings)
        except SimulationDiverged as exc:
            rows.append({"label": label, "diverged": str(exc)})
            continue
        results[label] = res
        m = res.metrics
        rows.append({"label": label, "phases": m["phase_tracking_error_pct"],
                     "param": m["param_error_pct_end_of_learning"], "u_rob": m["mean_abs_u_rob_last_phase"],
                     "sat": m["saturated_fraction"], "wall": m["wall_s"]})
    return rows, results, u_peak


def table(plant_name: str, rows: list[dict[str, Any]]) -> str:
    base = next(r["wall"] for r in rows if r["label"] == "ideal")
    lines = [f"{plant_name}, case e:", "",
             "| run | 0-10 s | 10-20 s | 20-30 s | param. error % | mean abs u_rob 20-30 s | saturated "
             "| wall (x ideal) |",
             "|---|---|---|---|---|---|---|---|"]
    for r in rows:
        if "diverged" in r:
            lines.append(f"| {r['label']} | diverged: {r['diverged']} | | | | | | |")
            continue
        p = r["phases"]
        lines.append(f"| {r['label']} | {p['0-10']:.3f} | {p['10-20']:.3f} | {p['20-30']:.4f} | {r['param']:.3f} | "
                     f"{r['u_rob']:.2e} | {100 * r['sat']:.2f} % | {r['wall']:.2f} s ({r['wall'] / base:.2f}) |")
    return "\n".join(lines)


def figure(results: dict[str, Any], path: Path, u_peak: float) -> None:
    from clgp_casadi.plotting import new_figure, styled

    with styled():
        _draw(new_figure(figsize=(8, 6.5), layout="constrained"), results, path, u_peak)


def _draw(fig: Any, results: dict[str, Any], path: Path, u_peak: float) -> None:
    shown = [(f"noise {NOISE:g}", "C1", "-"), ("no x_n' sensor", "C2", "-"),
             (f"no x_n' sensor + noise {NOISE:g}", "C4", "-"), ("u_max = 0.5 peak", "C3", "-"),
             ("ideal", "k", "--")]
    axs = fig.subplots(2, 1, height_ratios=[3, 2])
    for label, color, ls in shown:
        r = results.get(label)
        if r is None:
            continue
        win = max(int(0.2 / r.metrics["settings"]["dt"]), 1)
        err = np.convolve(np.abs(r.e[:, 0]), np.ones(win) / win, mode="same")
        axs[0].semilogy(r.t, 100 * err / 0.5, lw=1.0, color=color, ls=ls, label=label)
    for t in (10, 20):
        axs[0].axvline(t, color="0.6", lw=0.6, ls=":")
    axs[0].set_ylabel("|e1| / A in % (0.2 s mean)")
    axs[0].set_xlabel("t (s)")
    axs[0].set_title("tracking error; learning 0-10 s, disturbance from 10 s, GP from 20 s")
    axs[0].legend(loc="upper left", bbox_to_anchor=(1.01, 1.0))
    k = int(1.0 / results["ideal"].metrics["settings"]["dt"])
    for label, color, ls in (("u_max = 0.5 peak", "C3", "-"), ("ideal", "k", "--")):
        r = results.get(label)
        if r is not None:
            axs[1].plot(r.t[:k], r.terms["u_applied"][:k], lw=1.0, color=color, ls=ls, label=f"applied u, {label}")
    for sgn in (-1, 1):
        axs[1].axhline(sgn * 0.5 * u_peak, color="C3", lw=0.6, ls=":")
    axs[1].set_xlabel("t (s)")
    axs[1].set_ylabel("u")
    axs[1].set_title("first second: the saturated actuator (limit 0.5 x the ideal peak, dotted)")
    axs[1].legend(loc="upper left", bbox_to_anchor=(1.01, 1.0))
    fig.savefig(path, dpi=110)


def main(out_dir: str = ".", plants: tuple[str, ...] = ("chowdhary2010",)) -> dict[str, list[dict[str, Any]]]:
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    all_rows = {}
    for i, name in enumerate(plants):
        rows, results, u_peak = run_plant(name)
        all_rows[name] = rows
        print(table(name, rows), "\n")
        if i == 0:
            figure(results, out / "real_loop.png", u_peak)
    return all_rows


if __name__ == "__main__":
    main(sys.argv[1] if len(sys.argv) > 1 else ".", tuple(sys.argv[2:]) or ("chowdhary2010",))
