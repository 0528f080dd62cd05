"""The pole of a cart-pole, driven by the cart force: a known, state-dependent input gain.

The classical cart-pole (Barto, Sutton and Anderson, "Neuronlike adaptive elements that can
solve difficult learning control problems", IEEE Trans. SMC 13(5), 1983; equations as
corrected by R. V. Florian, "Correct equations for the dynamics of the cart-pole system",
2007), frictionless, with the pole angle theta (0 = upright) as the output and the force F
on the cart as the input:

    theta'' = [ g sin(theta) - cos(theta) (F + m l theta'^2 sin(theta)) / (m_c + m) ]
              / ( l (4/3 - m cos^2(theta) / (m_c + m)) )

With D(theta) = 4/3 - mu cos^2(theta), mu = m / (m_c + m), this is x2' = w*^T phi(x) + g(x) u:

    phi = [sin x1 / D, x2^2 sin x1 cos x1 / D],   w* = [g/l, -mu],
    g(x) = -cos(x1) / (l (m_c + m) D(x1))         (known from the masses and the length)

Values of Barto et al.: m_c = 1 kg, m = 0.1 kg, l = 0.5 m (half the pole), g = 9.8 m/s^2.
The gain vanishes at theta = +-pi/2 (a horizontal pole cannot be moved by the cart
force), so the verification box must stay inside |theta| < pi/2, e.g. ``--box-x 1.2``.
Only the pole subsystem is modelled (the cart position is not controlled).
Disturbance: pivot friction and a small wind torque, d = -0.4 x2 + 0.3 cos(x1).
"""
import casadi as ca

from clgp_casadi import Plant

M_CART, M_POLE, HALF_LENGTH, GRAVITY = 1.0, 0.1, 0.5, 9.8
MU = M_POLE / (M_CART + M_POLE)


def _D(x: ca.SX) -> ca.SX:
    return 4.0 / 3.0 - MU * ca.cos(x[0]) ** 2


def make_plant() -> Plant:
    return Plant(
        name="cart_pole",
        order=2,
        regressor=lambda x: [ca.sin(x[0]) / _D(x), x[1] ** 2 * ca.sin(x[0]) * ca.cos(x[0]) / _D(x)],
        w_true=[GRAVITY / HALF_LENGTH, -MU],
        disturbance=lambda x, t: -0.4 * x[1] + 0.3 * ca.cos(x[0]),
        input_gain=lambda x: -ca.cos(x[0]) / (HALF_LENGTH * (M_CART + M_POLE) * _D(x)),
        description="cart-pole pole angle, cart-force input: gain -cos(th)/(l (m_c+m) D) (Barto et al. 1983)",
    )
