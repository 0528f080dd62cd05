"""V(t) along simulated runs: the fraction of decreasing samples above a noise floor and the
composite V + w~^T Gamma^-1 w~ during learning (docs/theory.md, section 6)."""
from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from clgp_casadi.control_law import LawSettings
from clgp_casadi.design import Design
from clgp_casadi.plant import Plant
from clgp_casadi.reference import ReferenceSpec
from clgp_casadi.result import SimulationResult
from clgp_casadi.simulation import SimulationSettings, simulate

#: Noise floor of the trajectory check, in units of dt (1 + |u_rob,k|): a step counts when
#: ||e_k|| exceeds one sample's worth of the switched term (m dt) plus dt (the ZOH error of
#: a unit-rate input).  Measured on chowdhary2010: the zero-order-hold band without the
#: robust term is ~0.02 of this, the sign-chattering band in the disturbance phase ~0.4.
DEFAULT_FLOOR_FACTOR = 1.0
def _fraction(mask: np.ndarray, sel: np.ndarray) -> float | None:
    return float(mask[sel].mean()) if sel.any() else None


@dataclass(frozen=True)
class TrajectoryCheck:
    """Decrease of V (and of the composite function) along one simulated run.

    Step k (from t_k to t_k+1) counts when ``||e_k|| > floor_k``,
    ``floor_k = floor_factor * dt * (1 + |u_rob,k|)``.  ``decrease_fraction``: share of the
    counted steps with ``V_k+1 < V_k``.  ``composite_fraction``: during learning, share of
    the steps with ``sqrt(||e_k||^2 + ||w~_k||^2) > floor_k`` at which
    ``C = V + w~^T Gamma^-1 w~`` decreases.  ``certified_fraction``: the same for the
    function the theory says decreases: V when the robust term is on; C during learning
    without it; V after learning without it (w frozen, assumed converged).
    """

    case: str
    floor_factor: float
    steps: int
    steps_above_floor: int
    decrease_fraction: float | None
    phase_fractions: dict[str, float | None]
    composite_fraction: float | None
    composite_max_increase: float | None
    certified_fraction: float | None
    phases: tuple[tuple[float, float], ...]
    learning_end: float
    t: np.ndarray = field(repr=False, compare=False)
    V: np.ndarray = field(repr=False, compare=False)
    composite: np.ndarray = field(repr=False, compare=False)

    def to_json(self) -> dict[str, Any]:
        """This case's trajectory figures as plain JSON values."""
        return {"case": self.case, "floor_factor": self.floor_factor, "steps": self.steps,
                "steps_above_floor": self.steps_above_floor, "decrease_fraction": self.decrease_fraction,
                "phase_fractions": self.phase_fractions, "composite_fraction": self.composite_fraction,
                "composite_max_increase": self.composite_max_increase,
                "certified_fraction": self.certified_fraction,
                "V_start": float(self.V[0]), "V_end": float(self.V[-1])}


def trajectory_check(result: SimulationResult, gamma: float, learning_end: float = 10.0,
                     floor_factor: float = DEFAULT_FLOOR_FACTOR) -> TrajectoryCheck:
    """Decrease statistics of V (logged per sample) along ``result``.

    ``gamma``: Gamma = gamma I of the run; ``learning_end``: end of the CL phase
    (``SimulationSettings.learning_end``; ignored for cases without learning).

    Parameters
    ----------
    result : SimulationResult
    gamma : float
        Gamma = gamma I of the run (for C = V + w~^T Gamma^-1 w~).
    learning_end : float
        End of the CL phase in s.
    floor_factor : float
        The noise floor factor F.

    Returns
    -------
    TrajectoryCheck
    """
    V = np.asarray(result.V, float)
    K = V.size
    t = result.t[:K]
    dt = float(result.t[1] - result.t[0])
    e_norm = np.linalg.norm(result.e[:K], axis=1)
    w_t = result.w[:K] - result.plant.w_star
    composite = V + np.sum(w_t ** 2, axis=1) / gamma
    u_rob = np.abs(result.terms["u_rob"][:K])
    floor = floor_factor * dt * (1.0 + (u_rob if u_rob.ndim == 1 else u_rob.max(axis=1)))  # channels: the largest
    dec_V = np.diff(V) < 0
    dec_C = np.diff(composite) < 0
    above = (e_norm > floor)[:-1]
    above_C = (np.sqrt(e_norm ** 2 + np.sum(w_t ** 2, axis=1)) > floor)[:-1]
    case = result.case
    t_end = float(learning_end) if case.learning else 0.0
    in_learning = t[:-1] < t_end - 1e-12
    phase_fr = {f"{a:g}-{b:g}": _fraction(dec_V, above & (t[:-1] >= a - 1e-12) & (t[:-1] < b - 1e-12))
                for a, b in result.phases}
    use_C = in_learning & (not case.robust)
    cert_dec = np.where(use_C, dec_C, dec_V)
    cert_sel = np.where(use_C, above_C, above)
    learn_any = case.learning and bool(in_learning.any())
    return TrajectoryCheck(
        case=case.name, floor_factor=float(floor_factor), steps=K - 1, steps_above_floor=int(above.sum()),
        decrease_fraction=_fraction(dec_V, above), phase_fractions=phase_fr,
        composite_fraction=_fraction(dec_C, in_learning & above_C) if learn_any else None,
        composite_max_increase=float(np.diff(composite)[in_learning].max()) if learn_any else None,
        certified_fraction=_fraction(cert_dec, cert_sel), phases=result.phases, learning_end=t_end,
        t=t, V=V, composite=composite,
    )


def trajectory_checks(plant: Plant, design: Design, *, cases: Sequence[str] = ("b", "d", "e"),
                      law: LawSettings = LawSettings(), settings: SimulationSettings = SimulationSettings(),
                      reference: ReferenceSpec = None,
                      floor_factor: float = DEFAULT_FLOOR_FACTOR) -> tuple[TrajectoryCheck, ...]:
    """Simulate each of ``cases`` and return its :func:`trajectory_check`.

    Parameters
    ----------
    plant : Plant
        The plant.
    design : Design
        Gains and P.
    cases : sequence of str, optional
        Case names (default b, d and e).
    law : LawSettings, optional
        Law settings; ``law.gamma`` is the Gamma of the composite function.
    settings : SimulationSettings, optional
        Simulation settings; ``settings.learning_end`` ends the CL phase.
    reference : ReferenceSpec, optional
        The reference r(t), as :func:`~clgp_casadi.simulation.simulate` takes it (None: its
        default).
    floor_factor : float, optional
        The noise floor factor F (floor ``F dt (1 + |u_rob|)`` on ||e||).

    Returns
    -------
    tuple of TrajectoryCheck
        One per case, in order.
    """
    results = simulate_cases(plant, design, cases=cases, law=law, settings=settings, reference=reference)
    return tuple(trajectory_check(res, law.gamma, settings.learning_end, floor_factor) for res in results)


def simulate_cases(plant: Plant, design: Design, *, cases: Sequence[str] = ("b", "d", "e"),
                   law: LawSettings = LawSettings(), settings: SimulationSettings = SimulationSettings(),
                   reference: ReferenceSpec = None,
                   progress: Callable[[str], None] | None = None) -> tuple[SimulationResult, ...]:
    """The simulated runs the trajectory and sampled-loop checks read, one per case.

    Parameters
    ----------
    plant : Plant
        The plant.
    design : Design
        Gains and P.
    cases : sequence of str, optional
        Case names (default b, d and e).
    law : LawSettings, optional
        Law settings.
    settings : SimulationSettings, optional
        Simulation settings.
    reference : ReferenceSpec, optional
        The reference r(t), as :func:`~clgp_casadi.simulation.simulate` takes it (None: its
        default).
    progress : callable, optional
        Called with ``"simulating case c (i/N)"`` before each run.

    Returns
    -------
    tuple of SimulationResult
        One per case, in order.
    """
    out = []
    for i, c in enumerate(cases, 1):
        if progress is not None:
            progress(f"simulating case {c} ({i}/{len(cases)})")
        out.append(simulate(plant, c, design=design, reference=reference, law=law, settings=settings))
    return tuple(out)


# -- the report -----------------------------------------------------------------------
