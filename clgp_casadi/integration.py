"""Fixed-step integration of the plant over one sample (the simulator's and the generated C's).

One definition of the classical Runge-Kutta step, used by ``simulate`` (through the
generated plant step) and by codegen's ``{plant}_plant_step``: the two integrate the same
symbolic expression, so they cannot drift apart.
"""
from __future__ import annotations

import casadi as ca


def rk4(f: ca.Function, t: ca.SX, x: ca.SX, u: ca.SX, dt: float, substeps: int, d_scale: ca.SX) -> ca.SX:
    """Classical RK4 of ``x' = f(t, x, u, d_scale)`` over [t, t + dt] with u held (zero-order hold).

    With h = dt / substeps and t_i = t + i h, each substep is
    ``x+ = x + h/6 (k1 + 2 k2 + 2 k3 + k4)``, ``k1 = f(t_i, x)``, ``k2 = f(t_i + h/2, x + h/2 k1)``,
    ``k3 = f(t_i + h/2, x + h/2 k2)``, ``k4 = f(t_i + h, x + h k3)``.

    Parameters
    ----------
    f : casadi.Function
        The right-hand side ``(t, x, u, d_scale) -> x'``.
    t, x, u : casadi.SX
        Start time, state and the held input.
    dt : float
        Sample time [s].
    substeps : int
        RK4 steps per sample.
    d_scale : casadi.SX
        The disturbance scale passed to ``f``.

    Returns
    -------
    casadi.SX
        The state at t + dt.
    """
    h = dt / substeps
    for i in range(substeps):
        ti = t + i * h
        k1 = f(ti, x, u, d_scale)
        k2 = f(ti + h / 2, x + h / 2 * k1, u, d_scale)
        k3 = f(ti + h / 2, x + h / 2 * k2, u, d_scale)
        k4 = f(ti + h, x + h * k3, u, d_scale)
        x = x + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
    return x
