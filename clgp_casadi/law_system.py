"""The paper's case-a law (fixed weights, no GP, no robust term) as a python-control system.

``law_nlsys`` builds ``u(t, x) = (-w^T phi(x) + k e + r^(n)(t)) / g(x)`` from the one
:class:`~clgp_casadi.control_law.ControlLaw` expression and hands it to
:func:`clgp_casadi.python_control.static_nlsys`; close it with ``Plant.to_nlsys()``.
"""
from __future__ import annotations

from typing import TYPE_CHECKING, Any

import casadi as ca
import numpy as np

from clgp_casadi.cases import CASES
from clgp_casadi.control_law import ControlLaw
from clgp_casadi.design import Design
from clgp_casadi.errors import ClgpError, finite_vector
from clgp_casadi.plant import Plant
from clgp_casadi.reference import ReferenceSpec, as_reference

if TYPE_CHECKING:
    import control as ct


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
    from clgp_casadi.python_control import static_nlsys

    des = design if design is not None else Design.for_plant(plant)
    if des.orders != plant.orders:
        raise ClgpError("design", f"is for order {des.n if des.channels == 1 else des.orders}, "
                        f"the plant has order {plant.order}")
    w_fixed = CASES["a"].initial_weights(plant.w_star) if w is None else finite_vector("w", w, length=plant.m)
    law = ControlLaw(plant, des, as_reference(reference, plant.channels))
    u = ca.substitute(law.u, ca.vertcat(law.w, law.u_gp, law.m_rob),
                      ca.DM(np.concatenate([w_fixed, np.zeros(2 * plant.channels)])))
    fn = ca.Function(f"{plant.name}_fixed_law", [law.t, law.x], [u], ["t", "x"], ["u"])
    return static_nlsys(fn, plant.n, f"{plant.name}_law", dt)
