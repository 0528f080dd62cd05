"""A two-link planar arm with known inertia and unknown gravity, Coriolis and friction loads.

The rigid two-link manipulator (M. W. Spong, S. Hutchinson and M. Vidyasagar, "Robot
Modeling and Control", Wiley 2006, section 7.4), joint angles q = (q1, q2), torques u:

    M(q) q'' + c(q, q') + g(q) + F q' = u,

    M11 = m1 lc1^2 + I1 + m2 (l1^2 + lc2^2 + 2 l1 lc2 cos q2) + I2
    M12 = m2 (lc2^2 + l1 lc2 cos q2) + I2,        M22 = m2 lc2^2 + I2
    c   = h [-(2 q1' q2' + q2'^2) sin q2,  q1'^2 sin q2],          h = m2 l1 lc2
    g   = [a1 cos q1 + a2 cos(q1 + q2),  a2 cos(q1 + q2)],         a1 = (m1 lc1 + m2 l1) g0, a2 = m2 lc2 g0

The inertia M(q) is known (from the drawing); the gravity loads a1, a2, the Coriolis
coefficient h and the viscous friction F = diag(f1, f2) are not.  Solving for q'' gives
the channels y_i = q_i of order 2 with the known, invertible input matrix G(q) = M(q)^-1:

    q'' = Phi(x) w* + G(q) u,    Phi = -M^-1 [[cos q1, cos(q1+q2), -(2 q1' q2' + q2'^2) sin q2, q1', 0],
                                              [0,      cos(q1+q2),  q1'^2 sin q2,               0,   q2']],
    w* = (a1, a2, h, f1, f2).

Links of 1 m and 1 kg, centres of mass at half length, rod inertias m l^2 / 12; det M(q) =
4/9 - cos^2(q2) / 4 >= 7/36, so G is invertible everywhere.  Disturbance (the unknown
environment of the later phases): Coulomb friction in both joints and a payload of 0.2 kg at
the tip, d = -M^-1 [0.5 tanh(5 q1') + 0.2 g0 (cos q1 + cos(q1+q2)), 0.4 tanh(5 q2') + 0.2 g0 cos(q1+q2)].
State x = (q1, q1', q2, q2').
"""
import casadi as ca

from clgp_casadi import Plant

M1 = M2 = 1.0  # kg
L1 = 1.0  # m
LC1 = LC2 = 0.5  # m
I1 = I2 = M1 * L1**2 / 12.0  # kg m^2
G0 = 9.81  # m/s^2
W_TRUE = [(M1 * LC1 + M2 * L1) * G0, M2 * LC2 * G0, M2 * L1 * LC2, 0.3, 0.2]
PAYLOAD = 0.2  # kg at the tip (the disturbance)


def _inertia(x: ca.SX) -> ca.SX:
    c2 = ca.cos(x[2])
    m11 = M1 * LC1**2 + I1 + M2 * (L1**2 + LC2**2 + 2 * L1 * LC2 * c2) + I2
    m12 = M2 * (LC2**2 + L1 * LC2 * c2) + I2
    m22 = M2 * LC2**2 + I2
    return ca.vertcat(ca.horzcat(m11, m12), ca.horzcat(m12, m22))


def _inverse_inertia(x: ca.SX) -> ca.SX:
    M = _inertia(x)
    det = M[0, 0] * M[1, 1] - M[0, 1] * M[1, 0]
    return ca.vertcat(ca.horzcat(M[1, 1], -M[0, 1]), ca.horzcat(-M[1, 0], M[0, 0])) / det


def _regressor(x: ca.SX) -> ca.SX:
    q1, dq1, q2, dq2 = x[0], x[1], x[2], x[3]
    Y = ca.vertcat(
        ca.horzcat(ca.cos(q1), ca.cos(q1 + q2), -(2 * dq1 * dq2 + dq2**2) * ca.sin(q2), dq1, 0),
        ca.horzcat(0, ca.cos(q1 + q2), dq1**2 * ca.sin(q2), 0, dq2),
    )
    return -_inverse_inertia(x) @ Y


def _disturbance(x: ca.SX, t: ca.SX) -> ca.SX:
    q1, dq1, q2, dq2 = x[0], x[1], x[2], x[3]
    tau = ca.vertcat(0.5 * ca.tanh(5 * dq1) + PAYLOAD * G0 * (ca.cos(q1) + ca.cos(q1 + q2)),
                     0.4 * ca.tanh(5 * dq2) + PAYLOAD * G0 * ca.cos(q1 + q2))
    return -_inverse_inertia(x) @ tau


def make_plant() -> Plant:
    return Plant(
        name="two_link_arm",
        order=(2, 2),
        regressor=_regressor,
        w_true=W_TRUE,
        disturbance=_disturbance,
        input_gain=_inverse_inertia,
        description="two-link planar arm: known M(q), unknown gravity, Coriolis, friction (Spong et al.)",
    )
