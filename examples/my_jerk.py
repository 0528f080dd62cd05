"""A user's third-order plant (the define-a-plant tutorial): a plant file for `clgp`.

    x3' = -2 sin(x1) + 0.5 |x2| x2 - cos(x1) x3 + 0.3 + u + d,   d = 0.5 sin(x2)

Use it as ``clgp simulate examples/my_jerk.py --case e``.
"""
import casadi as ca

from clgp_casadi import Plant


def make_plant() -> Plant:
    return Plant(
        name="my_jerk",
        order=3,
        regressor=lambda x: [ca.sin(x[0]), x[1] * ca.fabs(x[1]), ca.cos(x[0]) * x[2], 1.0],
        w_true=[-2.0, 0.5, -1.0, 0.3],
        disturbance=lambda x, t: 0.5 * ca.sin(x[1]),
        description="tutorial jerk plant with a constant offset",
    )
