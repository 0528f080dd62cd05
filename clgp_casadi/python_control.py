"""python-control views of a design, a plant and the fixed-weight law (docs/theory.md sections 2-3).

* :func:`error_statespace` -- the error dynamics ``e' = A_cl e + b v``, ``y = e``
  (``Design.to_statespace()``);
* :func:`loop_statespace` -- the loop broken at the plant input,
  ``L(s) = k (sI - A)^-1 b`` (``Design.loop_transfer()``), whose margins are the
  margins of the state-feedback loop;
* :func:`plant_nlsys` -- the true plant ``x' = A x + b (w*^T phi(x) + g(x) u + d(x, t))``
  as a ``NonlinearIOSystem`` (``Plant.to_nlsys()``), continuous or sampled (zero-order hold);
* :func:`law_nlsys` -- the law with fixed weights, no GP and no robust term (case a),
  ``u = (-w^T phi(x) + k e + r^(n)(t)) / g(x)``, as a static ``NonlinearIOSystem``.

Signal names: the plant's input is ``u`` and its states and outputs ``x[0]..x[n-1]``; the law
reads ``x[0]..x[n-1]`` and writes ``u``, so ``ct.interconnect([plant_sys, law_sys], inplist=[],
outlist=...)`` connects them by name.  This module is the only one that imports python-control
at module level; the package loads it only when one of these views is asked for.
"""
from __future__ import annotations

from typing import TYPE_CHECKING, Any

import casadi as ca
import control as ct
import numpy as np

from clgp_casadi.errors import ClgpError, finite_vector, positive_scalar

if TYPE_CHECKING:
    from clgp_casadi.design import Design
    from clgp_casadi.plant import Plant
    from clgp_casadi.reference import ReferenceSpec

#: Tolerances of the CVODES integration over one sample of the sampled plant (``dt`` given):
#: far below the O(dt^4) error of an RK4 step, so the sampled system is the exact ZOH map
#: to the precision any comparison with a fixed-step integrator can resolve.
ZOH_ABSTOL = 1e-12
ZOH_RELTOL = 1e-11


def _names(prefix: str, n: int) -> list[str]:
    return [f"{prefix}[{i}]" for i in range(n)]


def error_statespace(design: Design) -> ct.StateSpace:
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
    n = design.n
    names = _names("e", n)
    return ct.ss(design.A_cl, design.b, np.eye(n), np.zeros((n, 1)), inputs=["v"], outputs=names,
                 states=names, name="error_dynamics")


def loop_statespace(design: Design) -> ct.StateSpace:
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
        Input ``v``, output ``u_sfb``, states ``e[0]..e[n-1]``.
    """
    n = design.n
    return ct.ss(design.A, design.b, design.k.reshape(1, n), np.zeros((1, 1)), inputs=["v"],
                 outputs=["u_sfb"], states=_names("e", n), name="loop_transfer")


def plant_nlsys(plant: Plant, dt: float | None = None) -> ct.NonlinearIOSystem:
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
        Input ``u``, states and outputs ``x[0]..x[n-1]`` (y = x), named after the plant.

    Raises
    ------
    ClgpError
        ``dt`` not a positive number.
    """
    n = plant.order
    t, x, u, s = ca.SX.sym("t"), ca.SX.sym("x", n), ca.SX.sym("u"), ca.SX.sym("d_scale")
    rhs = plant.rhs(t, x, u, s)

    def switch(t: float, params: dict[str, Any]) -> float:
        return float(params["disturbance_scale"]) if t >= float(params["disturbance_start"]) else 0.0

    updfcn: Any
    if dt is None:
        f = ca.Function(f"{plant.name}_rhs", [t, x, u, s], [rhs])

        def updfcn(t: float, x: np.ndarray, u: np.ndarray, params: dict[str, Any]) -> np.ndarray:
            return np.asarray(f(t, x, u[0], switch(t, params)), dtype=float).ravel()
    else:
        h = positive_scalar("dt", dt)
        tau, t0 = ca.SX.sym("tau"), ca.SX.sym("t0")
        ode = ca.substitute(rhs, t, t0 + tau)
        flow = ca.integrator(f"{plant.name}_zoh", "cvodes", {"x": x, "p": ca.vertcat(u, t0, s), "t": tau, "ode": ode},
                             0.0, h, {"abstol": ZOH_ABSTOL, "reltol": ZOH_RELTOL})

        def updfcn(t: float, x: np.ndarray, u: np.ndarray, params: dict[str, Any]) -> np.ndarray:
            p = np.array([u[0], t, switch(t, params)])
            return np.asarray(flow(x0=x, p=p)["xf"], dtype=float).ravel()
    names = _names("x", n)
    return ct.nlsys(updfcn, None, inputs=["u"], states=names, outputs=names, dt=0 if dt is None else dt,
                    params={"disturbance_scale": 1.0, "disturbance_start": 0.0}, name=plant.name)


def law_nlsys(plant: Plant, w: Any = None, *, design: Design | None = None, reference: ReferenceSpec = None,
              dt: float | None = None) -> ct.NonlinearIOSystem:
    """The law with fixed weights, no GP and no robust term (case a) as a static nlsys.

    ``u(t, x) = (-w^T phi(x) + k e + r^(n)(t)) / g(x)``, ``e = x_ref(t) - x``: the expression of
    :class:`~clgp_casadi.control_law.ControlLaw` with u_GP = 0 and m = 0.  With ``dt`` it is
    the same map in discrete time (evaluated at t_k = k dt on the sampled state, as the
    sampled controller does; close it with ``plant_nlsys(plant, dt)``).

    Parameters
    ----------
    plant : Plant
        The plant (the law uses only phi, g and the order).
    w : array, optional
        The fixed weights (m); default: case a's, w* scaled by the wrong-weight factors.
    design : Design, optional
        Gains (default ``Design.for_plant(plant)``).
    reference : Reference or callable, optional
        r(t) (default 0.5 sin t, as ``simulate``).
    dt : float, optional
        Sample time in s for a discrete-time law; None for continuous time.

    Returns
    -------
    control.NonlinearIOSystem
        Inputs ``x[0]..x[n-1]``, output ``u``, no states.

    Raises
    ------
    ClgpError
        ``w`` of the wrong length or not finite, ``dt`` not positive, or a design of another order.
    """
    from clgp_casadi.cases import CASES
    from clgp_casadi.control_law import ControlLaw
    from clgp_casadi.design import Design as _Design
    from clgp_casadi.reference import as_reference

    des = design if design is not None else _Design.for_plant(plant)
    if des.n != plant.order:
        raise ClgpError("design", f"is for order {des.n}, the plant has order {plant.order}")
    w_fixed = CASES["a"].initial_weights(plant.w_star) if w is None else finite_vector("w", w, length=plant.m)
    law = ControlLaw(plant, des, as_reference(reference))
    u = ca.substitute(law.u, ca.vertcat(law.w, law.u_gp, law.m_rob), ca.DM(np.concatenate([w_fixed, [0.0, 0.0]])))
    fn = ca.Function(f"{plant.name}_fixed_law", [law.t, law.x], [u], ["t", "x"], ["u"])

    def outfcn(t: float, x: np.ndarray, u: np.ndarray, params: dict[str, Any]) -> np.ndarray:
        return np.asarray(fn(t, u), dtype=float).ravel()  # the law's input u is the plant's state

    if dt is not None:
        positive_scalar("dt", dt)
    return ct.nlsys(None, outfcn, inputs=_names("x", plant.order), outputs=["u"], dt=0 if dt is None else dt,
                    name=f"{plant.name}_law")
