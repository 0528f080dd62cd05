"""Single-link robot with a flexible joint (order 4).

    I q1'' + M g l sin q1 + k (q1 - q2) = 0,      J q2'' - k (q1 - q2) = tau

In the link-side coordinates x = [q1, q1', q1'', q1'''] (exactly feedback linearizable):

    x4' = a x2^2 sin(x1) - a cos(x1) x3 - (c + k/J) x3 - (k/J) a sin(x1) + (k/(I J)) tau

with a = M g l / I, c = k / I; the known input gain k/(I J) is absorbed into u.
M. W. Spong, "Modeling and control of elastic joint robots", ASME J. Dyn. Sys. Meas.
Control 109 (1987); also H. K. Khalil, "Nonlinear Systems", 3rd ed., Example 13.15.
Values I = J = 1, M g l = 5, k = 10.  Disturbance: motor-side viscous friction seen
through the joint, d = -0.6 x4 - 0.4 x2.
"""
import casadi as ca

from clgp_casadi import Plant

I, J, MGL, K = 1.0, 1.0, 5.0, 10.0
A, C = MGL / I, K / I


def make_plant() -> Plant:
    return Plant(
        name="flexible_joint",
        order=4,
        regressor=lambda x: [x[1] ** 2 * ca.sin(x[0]), ca.cos(x[0]) * x[2], x[2], ca.sin(x[0])],
        w_true=[A, -A, -(C + K / J), -(K / J) * A],
        disturbance=lambda x, t: -0.6 * x[3] - 0.4 * x[1],
        description="flexible-joint single-link robot (Spong 1987, Khalil Ex. 13.15)",
    )
