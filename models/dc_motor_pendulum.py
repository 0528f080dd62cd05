"""Pendulum driven by an armature-controlled DC motor, voltage input (order 3).

    J q'' = -B q' - M g l sin q + K_t i,      L i' = -R i - K_b q' + v

In the output-derivative coordinates x = [q, q', q''] (the link angle is the output, the
current is eliminated through i = (J q'' + B q' + M g l sin q)/K_t):

    x3' = -(B/J + R/L) x3 - (M g l/J) cos(x1) x2 - (R B/(J L) + K_t K_b/(J L)) x2
          - (R M g l/(J L)) sin(x1) + (K_t/(J L)) v

The known input gain K_t/(J L) is absorbed into u.  Model: D. M. Dawson, J. Hu and
T. C. Burg, "Nonlinear Control of Electric Machinery", Marcel Dekker 1998, ch. 2 (BDCM
driving a one-link robot).  Values J = 1, B = 1, M g l = 4, L = 0.5, R = 1, K_t = K_b = 1.
Disturbance: load-dependent extra friction, d = -0.5 x2 - 0.8 sin(x1).
"""
import casadi as ca

from clgp_casadi import Plant

J, B, MGL, L, R, KT, KB = 1.0, 1.0, 4.0, 0.5, 1.0, 1.0, 1.0


def make_plant() -> Plant:
    return Plant(
        name="dc_motor_pendulum",
        order=3,
        regressor=lambda x: [x[2], ca.cos(x[0]) * x[1], x[1], ca.sin(x[0])],
        w_true=[-(B / J + R / L), -MGL / J, -(R * B + KT * KB) / (J * L), -R * MGL / (J * L)],
        disturbance=lambda x, t: -0.5 * x[1] - 0.8 * ca.sin(x[0]),
        description="DC-motor-driven pendulum, voltage input (Dawson, Hu & Burg 1998)",
    )
