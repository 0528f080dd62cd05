"""python-control views of a design, a plant and the fixed-weight law (docs/theory.md sections 2-3).

* :func:`error_statespace` -- the error dynamics ``e' = A_cl e + b v``, ``y = e``
  (``Design.to_statespace()``);
* :func:`loop_statespace` -- the loop broken at the plant input,
  ``L(s) = k (sI - A)^-1 b`` (``Design.loop_transfer()``), whose margins are the
  margins of the state-feedback loop;
* :func:`plant_nlsys` -- the true plant ``x' = A x + b (w*^T phi(x) + g(x) u + d(x, t))``
  as a ``NonlinearIOSystem`` (``Plant.to_nlsys()``), continuous or sampled (zero-order hold);
* :func:`static_nlsys` -- a static map ``u = f(t, x)`` as a ``NonlinearIOSystem`` (the law of
  :func:`clgp_casadi.law_system.law_nlsys`).

Signal names: the plant's input is ``u`` and its states and outputs ``x[0]..x[n-1]``; the law
reads ``x[0]..x[n-1]`` and writes ``u``, so ``ct.interconnect([plant_sys, law_sys], inplist=[],
outlist=...)`` connects them by name.  This module is the only one that imports python-control
at module level; the package loads it only when one of these views is asked for.
"""
from __future__ import annotations

from typing import Any, Protocol

import casadi as ca
import control as ct
import numpy as np

from clgp_casadi.errors import positive_scalar


class DesignLike(Protocol):
    """What the views read of a :class:`~clgp_casadi.design.Design` (structural: this module sits
    below the design and the plant, which call it, and imports neither)."""

    @property
    def n(self) -> int:
        """The order."""

    @property
    def A(self) -> np.ndarray:
        """The chain's A."""

    @property
    def A_cl(self) -> np.ndarray:
        """A - b k."""

    @property
    def b(self) -> np.ndarray:
        """The input column."""

    @property
    def k(self) -> np.ndarray:
        """The gains."""

    @property
    def K(self) -> np.ndarray:
        """The channels x n gain matrix (one row, k, for one channel)."""


class PlantLike(Protocol):
    """What :func:`plant_nlsys` reads of a :class:`~clgp_casadi.plant.Plant`."""

    @property
    def name(self) -> str:
        """The plant's name."""

    @property
    def n(self) -> int:
        """The state dimension n."""

    @property
    def channels(self) -> int:
        """The number of inputs."""

    def rhs(self, t: Any, x: Any, u: Any, d_scale: Any) -> Any:
        """x' of the true plant (:meth:`clgp_casadi.plant.Plant.rhs`).

        Parameters
        ----------
        t, x, u, d_scale : casadi.SX
            Time, state, input and disturbance scale.

        Returns
        -------
        casadi.SX
            x'.
        """

#: Tolerances of the CVODES integration over one sample of the sampled plant (``dt`` given):
#: far below the O(dt^4) error of an RK4 step, so the sampled system is the exact ZOH map
#: to the precision any comparison with a fixed-step integrator can resolve.
ZOH_ABSTOL = 1e-12
ZOH_RELTOL = 1e-11


def _names(prefix: str, n: int) -> list[str]:
    return [f"{prefix}[{i}]" for i in range(n)]


def error_statespace(design: DesignLike) -> ct.StateSpace:
    """The error dynamics as a state-space system: ``e' = A_cl e + b v``, ``y = e``.

    ``v = w~^T phi(x) - d(x, t) + u_GP + u_rob`` is the acceleration the law does not cancel
    (docs/theory.md section 2), entering where the input does (b = e_n); the outputs are the
    whole error e = x_ref - x (C = I, D = 0), ``e[0]`` being the tracking error.

    Parameters
    ----------
    design : Design
        Gains k and A_cl = A - b k.

    Returns
    -------
    control.StateSpace
        Input ``v``, states and outputs ``e[0]..e[n-1]``.
    """
    n, nu = design.n, design.b.shape[1]
    names = _names("e", n)
    inputs = ["v"] if nu == 1 else _names("v", nu)  # channels: v[i] enters the last state of chain i
    return ct.ss(design.A_cl, design.b, np.eye(n), np.zeros((n, nu)), inputs=inputs, outputs=names,
                 states=names, name="error_dynamics")


def loop_statespace(design: DesignLike) -> ct.StateSpace:
    """The loop broken at the plant input: ``L(s) = k (sI - A)^-1 b``.

    The chain ``e' = A e + b v`` read out through the gains, ``y = k e`` (= u_SFB): closing it
    with unit negative feedback, ``ct.feedback(chain, k)``, gives :func:`error_statespace`,
    so the gain and phase margins of L are those of the state-feedback loop.

    Parameters
    ----------
    design : Design
        Gains k.

    Returns
    -------
    control.StateSpace
        Input ``v``, output ``u_sfb``, states ``e[0]..e[n-1]`` (with channels ``v[i]``,
        ``u_sfb[i]``: the loop broken at every input at once).
    """
    n, nu = design.n, design.b.shape[1]
    one = nu == 1  # channels: v[i] in, u_sfb[i] = k_i^T e_i out (the loop broken at every input)
    return ct.ss(design.A, design.b, design.K, np.zeros((nu, nu)), inputs=["v"] if one else _names("v", nu),
                 outputs=["u_sfb"] if one else _names("u_sfb", nu), states=_names("e", n), name="loop_transfer")


def plant_nlsys(plant: PlantLike, dt: float | None = None) -> ct.NonlinearIOSystem:
    """The true plant ``x' = A x + b (w*^T phi(x) + g(x) u + s(t) d(x, t))`` as an nlsys.

    The disturbance switch ``s(t) = disturbance_scale`` for ``t >= disturbance_start``, else 0,
    is read from the system's parameters (defaults 1.0 and 0.0: on from the start; pass
    ``params={"disturbance_scale": 0.0}`` for the disturbance-free plant, or the
    ``SimulationSettings`` values to reproduce a case with a disturbance phase).

    With ``dt`` the system is sampled with a zero-order hold, discrete time:
    ``x_k+1 = Phi(t_k, x_k, u_k)``, the plant's flow over [t_k, t_k + dt] under the held
    u_k and the switch at t_k, integrated by CVODES (:data:`ZOH_ABSTOL`,
    :data:`ZOH_RELTOL`) -- the same held input as ``simulate``, integrated independently.

    Parameters
    ----------
    plant : Plant
        The plant (its w* and d: the simulator's view).
    dt : float, optional
        Sample time in s; None (default) for continuous time.

    Returns
    -------
    control.NonlinearIOSystem
        Input ``u`` (``u[0]..u[m-1]`` with channels), states and outputs ``x[0]..x[n-1]`` (y = x),
        named after the plant.

    Raises
    ------
    ClgpError
        ``dt`` not a positive number.
    """
    n, nu = plant.n, plant.channels
    t, x, u, s = ca.SX.sym("t"), ca.SX.sym("x", n), ca.SX.sym("u", nu), ca.SX.sym("d_scale")
    rhs = plant.rhs(t, x, u, s)

    def switch(t: float, params: dict[str, Any]) -> float:
        return float(params["disturbance_scale"]) if t >= float(params["disturbance_start"]) else 0.0

    updfcn: Any
    if dt is None:
        f = ca.Function(f"{plant.name}_rhs", [t, x, u, s], [rhs])

        def updfcn(t: float, x: np.ndarray, u: np.ndarray, params: dict[str, Any]) -> np.ndarray:
            return np.asarray(f(t, x, u[:nu], switch(t, params)), dtype=float).ravel()
    else:
        h = positive_scalar("dt", dt)
        tau, t0 = ca.SX.sym("tau"), ca.SX.sym("t0")
        ode = ca.substitute(rhs, t, t0 + tau)
        flow = ca.integrator(f"{plant.name}_zoh", "cvodes", {"x": x, "p": ca.vertcat(u, t0, s), "t": tau, "ode": ode},
                             0.0, h, {"abstol": ZOH_ABSTOL, "reltol": ZOH_RELTOL})

        def updfcn(t: float, x: np.ndarray, u: np.ndarray, params: dict[str, Any]) -> np.ndarray:
            p = np.concatenate([np.asarray(u, dtype=float).ravel()[:nu], [t, switch(t, params)]])
            return np.asarray(flow(x0=x, p=p)["xf"], dtype=float).ravel()
    names = _names("x", n)
    return ct.nlsys(updfcn, None, inputs=["u"] if nu == 1 else _names("u", nu), states=names, outputs=names,
                    dt=0 if dt is None else dt,
                    params={"disturbance_scale": 1.0, "disturbance_start": 0.0}, name=plant.name)


def static_nlsys(fn: ca.Function, n: int, name: str, dt: float | None = None) -> ct.NonlinearIOSystem:
    """A static map ``u = fn(t, x)`` as a ``NonlinearIOSystem``: inputs ``x[0]..x[n-1]``, output ``u``.

    Parameters
    ----------
    fn : casadi.Function
        ``(t, x) -> u``.
    n : int
        The state dimension.
    name : str
        The system's name.
    dt : float, optional
        Sample time in s for a discrete-time map; None for continuous time.

    Returns
    -------
    control.NonlinearIOSystem
        No states.

    Raises
    ------
    ClgpError
        ``dt`` not positive.
    """
    def outfcn(t: float, x: np.ndarray, u: np.ndarray, params: dict[str, Any]) -> np.ndarray:
        return np.asarray(fn(t, u), dtype=float).ravel()  # the map's input is the plant's state

    if dt is not None:
        positive_scalar("dt", dt)
    nu = fn.numel_out(0)
    return ct.nlsys(None, outfcn, inputs=_names("x", n), outputs=["u"] if nu == 1 else _names("u", nu),
                    dt=0 if dt is None else dt, name=name)
