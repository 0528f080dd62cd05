"""A 3rd-order test plant for the real-interface tests (written for them, not a physical model).

    x3' = w*^T phi(x) + u + d,   phi = [x1 x2, sin x3, x1^2, x2^3],   w* = [-1, 0.5, -0.8, -0.6]

Disturbance of the phases 2-3: d = 0.6 cos(2 x1) + 0.4 x2.
"""
import casadi as ca

from clgp_casadi import Plant


def make_plant() -> Plant:
    return Plant(
        name="third_order_test",
        order=3,
        regressor=lambda x: [x[0] * x[1], ca.sin(x[2]), x[0] ** 2, x[1] ** 3],
        w_true=[-1.0, 0.5, -0.8, -0.6],
        disturbance=lambda x, t: 0.6 * ca.cos(2 * x[0]) + 0.4 * x[1],
        description="3rd-order test plant, phi = [x1 x2, sin x3, x1^2, x2^3]",
    )
