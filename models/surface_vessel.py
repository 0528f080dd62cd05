"""Speed and heading of a surface vessel: two channels of different order (1 and 2).

A manoeuvring model in the form of T. I. Fossen, "Handbook of Marine Craft Hydrodynamics and
Motion Control", Wiley 2011 (chapters 6-7), reduced to surge and yaw (sway neglected):

    m v'   = -X_vv |v| v + c_r m r^2 + tau_v - kappa tau_r       (v: surge speed)
    I r'   = -N_r r - N_vr v r + tau_r,      psi' = r              (psi: heading)

The surge speed v (relative to the water, ahead and astern) is a channel of order 1, the
heading psi one of order 2: state x = (v, psi, r), inputs u = (tau_v, tau_r) (thrust, rudder
moment).  Mass and inertia are known (m = 2, I = 0.5, scaled units), and so is the rudder's
added drag kappa = 0.1; the quadratic surge drag, the turning coupling c_r and the yaw damping
(linear, and the part that grows with the speed, N_vr) are not:

    v'    = [-|v| v, r^2, 0, 0] . w* + [G u]_1
    psi'' = [0, 0, -r, -v r] . w* + [G u]_2,    G = [[1/m, -kappa/m], [0, 1/I]],
    w* = (X_vv/m, c_r, N_r/I, N_vr/I) = (0.8, 0.4, 1.2, 0.6).

Disturbance: a steady wind from the north and a wave yaw moment,
d = (0.6 cos psi, 0.5 sin psi + 0.3).
"""
import casadi as ca

from clgp_casadi import Plant

MASS, INERTIA, RUDDER_DRAG = 2.0, 0.5, 0.1


def make_plant() -> Plant:
    return Plant(
        name="surface_vessel",
        order=(1, 2),
        regressor=lambda x: [[-ca.fabs(x[0]) * x[0], x[2] ** 2, 0, 0],
                             [0, 0, -x[2], -x[0] * x[2]]],
        w_true=[0.8, 0.4, 1.2, 0.6],
        disturbance=lambda x, t: [0.6 * ca.cos(x[1]), 0.5 * ca.sin(x[1]) + 0.3],
        input_gain=[[1.0 / MASS, -RUDDER_DRAG / MASS], [0.0, 1.0 / INERTIA]],
        description="vessel surge speed (order 1) and heading (order 2): unknown damping (Fossen 2011)",
    )
