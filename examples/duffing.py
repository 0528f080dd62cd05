"""A Duffing oscillator as a user's plant file (order 2, a cubic stiffness).

    x2' = -x1 - 0.5 x1^3 - 0.2 x2 + u + d,      phi = [x1, x1^3, x2],   d = 0.3 sin(x1)

With ``--amplitude 2`` the explicit CL step was unstable (dt Gamma lambda_max > 2 once
x1^3 is large); the default implicit step is not.  Use it as
``clgp simulate examples/duffing.py --case e --amplitude 2``.
"""
import casadi as ca

from clgp_casadi import Plant


def make_plant() -> Plant:
    return Plant(
        name="duffing",
        order=2,
        regressor=lambda x: [x[0], x[0] ** 3, x[1]],
        w_true=[-1.0, -0.5, -0.2],
        disturbance=lambda x, t: 0.3 * ca.sin(x[0]),
        description="Duffing oscillator with cubic stiffness",
    )
