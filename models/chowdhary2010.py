"""The seed paper's plant (Bhandari & Kayacan), taken from Chowdhary & Johnson (2010).

    theta'' = u + sin(theta) - |theta'| theta + 0.5 exp(theta theta')

G. Chowdhary and E. Johnson, "Concurrent learning for convergence in adaptive control
without persistency of excitation", IEEE CDC 2010.  Disturbance of the paper's phases
2-3: d = cos(x1) + x2.
"""
import casadi as ca

from clgp_casadi import Plant


def make_plant() -> Plant:
    return Plant(
        name="chowdhary2010",
        order=2,
        regressor=lambda x: [ca.sin(x[0]), ca.fabs(x[1]) * x[0], ca.exp(x[0] * x[1])],
        w_true=[1.0, -1.0, 0.5],
        disturbance=lambda x, t: ca.cos(x[0]) + x[1],
        description="paper plant: theta'' = u + sin th - |th'| th + 0.5 exp(th th')",
    )
