"""Integral concurrent learning: history-stack pairs without an x_n' sensor.

Parikh, Kamalapurkar and Dixon, "Integral concurrent learning: Adaptive control with
parameter convergence using finite excitation", Int. J. Adapt. Control Signal Process. 33
(2019).  Integrating x_n' = w*^T phi(x) + g(x) u (+ d) over a window [t - Dt, t] gives

    x_n(t) - x_n(t - Dt) - int g u = w*^T int phi,

so a recorded pair needs x_n at two instants, not x_n'.  This toolkit records the window
*averages* (the integrals divided by Dt, so the stack, eps_rec and Gamma keep the scale of
the measured-x_n' case):

    Z(t) = (1/Dt) int_(t-Dt)^t phi(x) dtau,    y(t) = (1/Dt) (x_n(t) - x_n(t-Dt) - int_(t-Dt)^t g(x) u dtau)

The integrals are running sums (trapezoidal in phi and g, u held over each sample):

    I_phi,k = I_phi,(k-1) + dt/2 (phi_(k-1) + phi_k),   I_gu,k = I_gu,(k-1) + dt/2 u_(k-1) (g_(k-1) + g_k)

and a window of N = Dt/dt samples of (I_phi, I_gu, x_n) is kept, oldest first; the pair is
the difference between its newest and oldest entries.  The whole state is one vector
(:class:`IntegralCLState` gives its layout), updated by one CasADi expression in the fused
simulation step, so it is as easy to emit in C as the rest of the step.
"""
from __future__ import annotations

from dataclasses import dataclass

import casadi as ca
import numpy as np


@dataclass(frozen=True)
class IntegralCLState:
    """Layout of the integral-CL state vector for m regressors and a window of N samples.

    ``[I_phi (m), I_gu, phi_prev (m), g_prev, ring (N x (m + 2), row-major, oldest first)]``,
    each ring row ``[I_phi, I_gu, x_n]``.
    """

    m: int
    N: int
    channels: int = 1

    @property
    def block(self) -> int:
        """Length of one channel's block: 2 m + 1 + channels + N (m + 2) (I_phi, I_gu, phi_prev, the
        channel's row of G at the last sample, then N ring rows [I_phi, I_gu, x_n])."""
        return 2 * self.m + 1 + self.channels + self.N * (self.m + 2)

    @property
    def size(self) -> int:
        """Length 2 m + 2 + N (m + 2) for one channel: I_phi, I_gu, phi_prev, g_prev, then N ring rows
        [I_phi, I_gu, x_n]; with channels one :attr:`block` per channel."""
        return self.channels * self.block

    def initial(self, phi0: np.ndarray, g0: float, xn0: float) -> np.ndarray:
        """State at k = 0: zero integrals, the first sample as phi_prev/g_prev, ring filled with it.

        Parameters
        ----------
        phi0 : numpy.ndarray
            phi(x_0) (m).
        g0 : float
            g(x_0).
        xn0 : float
            x_n at k = 0.

        Returns
        -------
        numpy.ndarray
            The state vector (length ``size``); every ring row is ``[0 (m), 0, xn0]``.
        """
        m = self.m
        row = np.concatenate([np.zeros(m + 1), [xn0]])
        return np.concatenate([np.zeros(m + 1), phi0, [g0], np.tile(row, self.N)])


def integral_cl_step(state: ca.SX, phi: ca.SX, g: ca.SX, u_prev: ca.SX, xn: ca.SX, layout: IntegralCLState,
                     dt: float) -> tuple[ca.SX, ca.SX, ca.SX]:
    """One sample of integral CL: ``(state_next, Z, y)``.

    ``phi``, ``g``, ``xn``: regressor, input gain and x_n at the measured state of sample k;
    ``u_prev``: the u applied over [t_(k-1), t_k].  Z, y are the window averages above
    (valid once N samples have passed):
    ``I_phi,k = I_phi,(k-1) + dt/2 (phi_(k-1) + phi_k)``,
    ``I_gu,k = I_gu,(k-1) + dt/2 u_(k-1) (g_(k-1) + g_k)``,
    ``Z = (I_phi,k - I_phi,oldest) / (N dt)``,
    ``y = (x_n,k - x_n,oldest - (I_gu,k - I_gu,oldest)) / (N dt)``.

    Parameters
    ----------
    state : casadi.SX
        The integral-CL state (``layout.size``).
    phi : casadi.SX
        phi(x_k) (m).
    g : casadi.SX
        g(x_k) (with channels: this channel's row of G(x_k)).
    u_prev : casadi.SX
        u_(k-1) (one per channel).
    xn : casadi.SX
        x_n at sample k (the channel's last state).
    layout : IntegralCLState
        m and the window length N in samples (with channels: the layout of one block).
    dt : float
        Sample time in s.

    Returns
    -------
    state_next : casadi.SX
        The state after sample k (the ring shifted by one row).
    Z : casadi.SX
        Window average of phi (m).
    y : casadi.SX
        Window average of x_n' - g u.
    """
    m, N, c = layout.m, layout.N, layout.channels
    I_phi, I_gu = state[:m], state[m]
    phi_prev, g_prev = state[m + 1: 2 * m + 1], state[2 * m + 1: 2 * m + 1 + c]
    ring = state[2 * m + 1 + c:]
    I_phi_k = I_phi + dt / 2 * (phi_prev + phi)
    if c == 1:
        I_gu_k = I_gu + dt / 2 * u_prev * (g_prev + g)
    else:  # one channel's block: g is its row of G, u_prev every channel's input
        I_gu_k = I_gu + dt / 2 * ca.dot(g_prev + g, u_prev)
    oldest = ring[: m + 2]
    window = N * dt
    Z = (I_phi_k - oldest[:m]) / window
    y = (xn - oldest[m + 1] - (I_gu_k - oldest[m])) / window
    ring_next = ca.vertcat(ring[m + 2:], I_phi_k, I_gu_k, xn)
    return ca.vertcat(I_phi_k, I_gu_k, phi, g, ring_next), Z, y


def integral_cl_function(m: int, N: int, dt: float) -> ca.Function:
    """``integral_cl(state, phi, g, u_prev, xn) -> (state_next, Z, y)`` (for code generation).

    Parameters
    ----------
    m : int
        Number of regressors.
    N : int
        Window length in samples.
    dt : float
        Sample time in s.

    Returns
    -------
    casadi.Function
        :func:`integral_cl_step` with inputs ``icl, phi, g, u_prev, xn`` and outputs
        ``icl_next, Z, y``.
    """
    layout = IntegralCLState(m, N)
    state, phi = ca.SX.sym("icl", layout.size), ca.SX.sym("phi", m)
    g, u_prev, xn = ca.SX.sym("g"), ca.SX.sym("u_prev"), ca.SX.sym("xn")
    nxt, Z, y = integral_cl_step(state, phi, g, u_prev, xn, layout, dt)
    return ca.Function("integral_cl", [state, phi, g, u_prev, xn], [nxt, Z, y],
                       ["icl", "phi", "g", "u_prev", "xn"], ["icl_next", "Z", "y"])
