"""Longitudinal speed with quadratic aerodynamic drag and rolling friction (order 1).

    v' = -c_d |v| v - c_v v + c_0 + u

(u: traction force per unit mass.)  A first-order example: the integrator chain of
length one, with the textbook drag model of e.g. R. Rajamani, "Vehicle Dynamics and
Control", 2nd ed., Springer 2012, ch. 4.  Here v is a speed deviation from a cruise point.
Disturbance: a head wind adding drag proportional to speed, d = -0.4 v - 0.2.
"""
import casadi as ca

from clgp_casadi import Plant


def make_plant() -> Plant:
    return Plant(
        name="speed_drag",
        order=1,
        regressor=lambda x: [ca.fabs(x[0]) * x[0], x[0], 1],
        w_true=[-0.6, -0.15, 0.3],
        disturbance=lambda x, t: -0.4 * x[0] - 0.2,
        description="speed with quadratic drag and friction (Rajamani 2012)",
    )
