"""Define a plant in Python, design gains by pole placement, simulate case e, plot.

Run: python examples/simulate_user_plant.py [OUT_DIR]
"""
import sys
from pathlib import Path

import casadi as ca

from clgp_casadi import Plant, design, simulate
from clgp_casadi.plotting import plot_simulation


def main(out_dir: str = ".") -> dict:
    plant = Plant(
        name="my_pendulum",
        order=2,
        regressor=lambda x: [ca.sin(x[0]), x[1], ca.fabs(x[1]) * x[1]],
        w_true=[-9.81, -0.2, -0.05],
        disturbance=lambda x, t: 0.5 * ca.cos(x[0]),
    )
    des = design(plant, poles=[-2.0, -8.0])
    res = simulate(plant, case="e", design=des)
    m = res.metrics
    print(f"average tracking error {m['avg_tracking_error_pct']:.3f} %, per phase {m['phase_tracking_error_pct']}")
    print(f"learned w = {[round(v, 4) for v in m['w_final']]}, w* = {m['w_true']}")
    plot_simulation(res, Path(out_dir) / "my_pendulum_case_e.png")
    return m


if __name__ == "__main__":
    main(*sys.argv[1:2])
