"""README's damped pendulum as a plant file (order 2).

    x2' = -9.81 sin(x1) - 0.2 x2 - 0.05 |x2| x2 + u + d,     d = 0.5 cos(x1)

With ``--amplitude 1 --omega 2`` the explicit CL step was unstable; the default implicit
step is not.  Use it as ``clgp simulate examples/pendulum.py --case e --amplitude 1 --omega 2``.
"""
import casadi as ca

from clgp_casadi import Plant


def make_plant() -> Plant:
    return Plant(
        name="my_pendulum",
        order=2,
        regressor=lambda x: [ca.sin(x[0]), x[1], ca.fabs(x[1]) * x[1]],
        w_true=[-9.81, -0.2, -0.05],
        disturbance=lambda x, t: 0.5 * ca.cos(x[0]),
    )
