"""Wing-rock roll dynamics of a slender delta wing (order 2).

    phi'' = W*^T [1, phi, p, |phi| p, |p| p, phi^3] + u,   p = phi'

Basis and weights as used by G. Chowdhary and E. Johnson, "Concurrent learning for
convergence in adaptive control without persistency of excitation" (CDC 2010) and
"Theory and flight-test validation of a concurrent-learning adaptive controller"
(JGCD 2011), after Monahemi & Krstic (1996).  The constant basis entry models a trim
offset.  Disturbance: a state-dependent aileron-effectiveness loss and roll-damping change,
d = 0.4 sin(phi) - 0.3 p.
"""
import casadi as ca

from clgp_casadi import Plant


def make_plant() -> Plant:
    return Plant(
        name="wing_rock",
        order=2,
        regressor=lambda x: [1, x[0], x[1], ca.fabs(x[0]) * x[1], ca.fabs(x[1]) * x[1], x[0] ** 3],
        w_true=[0.8, 0.2314, 0.6918, -0.6245, 0.0095, 0.0214],
        disturbance=lambda x, t: 0.4 * ca.sin(x[0]) - 0.3 * x[1],
        description="wing rock (Chowdhary & Johnson 2010/2011, Monahemi & Krstic 1996)",
    )
