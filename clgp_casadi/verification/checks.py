"""Numerical verification of the Lyapunov argument of docs/theory.md sections 3 and 6.

Three layers of evidence, none of them a proof:

1. **Static checks** of the design: ``A_cl = A - b k`` Hurwitz (its eigenvalues), P
   symmetric positive definite (smallest eigenvalue), ``S = Q + k^T R k > 0`` and the
   residual ``||A_cl^T P + P A_cl + S||_F``.
2. **Pointwise decrease**: V' is the one derived closed loop
   (:class:`clgp_casadi.closed_loop.ClosedLoop`): ``V' = dV/dt`` along the true plant
   ``x' = A x + b (w*^T phi(x) + d + g u)`` under the law's u, with the reference free
   (:class:`~clgp_casadi.reference.FreeReference`, ``x_ref = e + x``, ``r^(n)`` sampled),
   ``w = w* + w~`` and the robust gain the controller computes from the measured free
   acceleration, ``m = (1 + rho) |a - w^T phi - u_GP|``.  It is evaluated on N random
   samples of ``(e, x, w~, d, u_GP, r^(n))`` from a :class:`VerificationBox`, all at once
   through ``Function.map``.  For ``rho > 0`` in sign mode the theory (docs/theory.md)
   gives ``V' <= -e^T S e <= -lambda_min(S) ||e||^2``; a sample with ``V' >= 0`` and
   ``||e|| > 0`` is a violation.  A law that does not cancel what it should (a wrong
   sign, a missing term) shows up here, since nothing of the argument is retyped.  In the
   sampled test the free acceleration is exact (the controller uses a one-sample-old
   measurement instead).
3. **Trajectories** (:func:`trajectory_check`): V(t) along simulated runs of cases b, d,
   e, the fraction of samples where V decreases while ||e|| is above a noise floor, and
   the composite ``V + w~^T Gamma^-1 w~`` during learning.
4. **The loop as deployed** (:mod:`clgp_casadi.verification.sampled_loop`): on the same
   runs, ``ultimate_bound_e``, the smallest radius outside which V fell at every settled
   sample of the final phase (the settling windows after its switching events left out),
   against a tolerance; the verdict requires it.  Layers 1-2 check
   the continuous-time argument (current measurement, continuous u); layer 4 measures
   the sampled loop it does not cover.

Sampled-data caveat: the controller is a zero-order hold with period dt and the robust
gain uses a one-sample-old measurement, so near e = 0 the sign term switches every
sample and V chatters in a band of width ~ m dt; the continuous-time argument says
nothing there.  Steps count only when ``||e_k|| > floor_factor * dt * (1 + |u_rob,k|)``.
"""
from __future__ import annotations

import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from clgp_casadi.cases import CASES
from clgp_casadi.control_law import LawSettings
from clgp_casadi.design import Design
from clgp_casadi.errors import ClgpError, check_types, positive_scalar
from clgp_casadi.plant import Plant
from clgp_casadi.reference import ReferenceSpec, as_reference
from clgp_casadi.simulation import SimulationSettings
from clgp_casadi.verification.box import VerificationBox
from clgp_casadi.verification.pointwise import PointwiseCheck, pointwise_check, verification_loop
from clgp_casadi.verification.sampled_loop import DEFAULT_BOUND_TOLERANCE, SampledLoopCheck, sampled_loop_check
from clgp_casadi.verification.static import LYAP_RTOL, StaticChecks, static_checks
from clgp_casadi.verification.trajectory import (
    DEFAULT_FLOOR_FACTOR,
    TrajectoryCheck,
    simulate_cases,
    trajectory_check,
)
from clgp_casadi.versions import plain_json, versions

#: ``verify``'s report and its box (the box lives in :mod:`~clgp_casadi.verification.box`).
__all__ = ["VerificationBox", "VerificationReport", "verify"]


@dataclass(frozen=True)
class VerificationReport:
    """Static, pointwise and trajectory evidence for one plant, design and law."""

    plant: str
    order: int | tuple[int, ...]
    gains: tuple[float, ...]
    law: LawSettings
    box: VerificationBox
    static: StaticChecks
    pointwise: PointwiseCheck
    trajectories: tuple[TrajectoryCheck, ...]
    wall_s: float
    #: The loop as deployed, on the simulated runs (None when no run was simulated).
    sampled_loop: SampledLoopCheck | None = None
    #: Every setting of the verification as JSON: seed, samples, T, dt, cases, law, box, simulation, ...
    settings: dict[str, Any] = field(default_factory=dict)
    #: The warnings of the simulated runs, once each, in order.
    warnings: tuple[str, ...] = ()

    @property
    def passed(self) -> bool:
        """Static checks pass, no sampled point has V' >= 0, the sampled loop's ultimate bound
        is within its tolerance (when runs were simulated), and every reported figure is
        finite (NaN is never a pass)."""
        finite = np.isfinite([self.static.p_min_eig, self.static.lyap_residual_rel, self.pointwise.max_vdot_over_e2])
        sampled_ok = self.sampled_loop is None or self.sampled_loop.passed is not False
        return self.static.passed and self.pointwise.violations == 0 and bool(finite.all()) and sampled_ok

    def reasons(self) -> list[str]:
        """Why the verification failed (empty when it passed)."""
        st, out = self.static, []
        if not st.hurwitz:
            out.append(f"A - b k is not Hurwitz (max real pole {st.max_real_pole:.4g})")
        if st.p_min_eig <= 0:
            out.append(f"P is not positive definite (min eigenvalue {st.p_min_eig:.4g})")
        if st.s_min_eig <= 0:
            out.append(f"S is not positive definite (min eigenvalue {st.s_min_eig:.4g})")
        if st.lyap_residual_rel > LYAP_RTOL:
            out.append(f"Lyapunov residual {st.lyap_residual_rel:.3g} (relative) > {LYAP_RTOL:g}")
        if not np.isfinite(self.pointwise.max_vdot_over_e2):
            out.append(f"max V'/||e||^2 is {self.pointwise.max_vdot_over_e2} (not finite)")
        if self.pointwise.violations:
            out.append(f"V' >= 0 at {self.pointwise.violations} of {self.pointwise.samples} samples "
                       f"(max V'/||e||^2 = {self.pointwise.max_vdot_over_e2:.4g})")
        reason = self.sampled_loop.reason() if self.sampled_loop is not None else None
        if reason is not None:
            out.append(reason)
        return out

    @property
    def trajectory_decrease_fraction(self) -> float | None:
        """Worst (smallest) certified-decrease fraction over the simulated cases."""
        vals = [tc.certified_fraction for tc in self.trajectories if tc.certified_fraction is not None]
        return min(vals) if vals else None

    def to_json(self) -> dict[str, Any]:
        """Plain-Python dictionary (the ``clgp verify --json`` output), with its ``settings``,
        ``warnings`` and ``versions`` (:func:`clgp_casadi.versions.versions`)."""
        return {
            "plant": self.plant, "order": self.order, "gains": list(self.gains),
            "gamma": self.law.gamma, "rho": self.law.robust.rho, "robust_mode": self.law.robust.mode,
            "passed": self.passed, "reasons": self.reasons(),
            "hurwitz": self.static.hurwitz, "p_min_eig": self.static.p_min_eig,
            "lyap_residual": self.static.lyap_residual,
            "samples": self.pointwise.samples, "violations": self.pointwise.violations,
            "max_vdot_over_e2": self.pointwise.max_vdot_over_e2,
            "trajectory_decrease_fraction": self.trajectory_decrease_fraction,
            "static": self.static.to_json(), "pointwise": self.pointwise.to_json(), "box": self.box.to_json(),
            "trajectories": {tc.case: tc.to_json() for tc in self.trajectories},
            "sampled_loop": self.sampled_loop.to_json() if self.sampled_loop is not None else None,
            "wall_s": self.wall_s, "warnings": list(self.warnings), "settings": self.settings,
            "versions": versions(),
        }


def verify(
    plant: Plant,
    design: Design | None = None,
    *,
    samples: int = 100_000,
    box: VerificationBox = VerificationBox(),
    law: LawSettings = LawSettings(),
    seed: int = 0,
    trajectories: bool = True,
    cases: Sequence[str] = ("b", "d", "e"),
    settings: SimulationSettings = SimulationSettings(),
    reference: ReferenceSpec = None,
    floor_factor: float = DEFAULT_FLOOR_FACTOR,
    sampled_tolerance: float = DEFAULT_BOUND_TOLERANCE,
    progress: Callable[[str], None] | None = None,
) -> VerificationReport:
    """Verify the Lyapunov decrease for ``plant`` with ``design`` (default: :func:`design`).

    Runs :func:`static_checks`, :func:`pointwise_check` (``samples`` points of ``box``,
    robust term of ``law.robust``) and, if ``trajectories``, simulates ``cases`` with
    ``settings`` and applies :func:`trajectory_check`
    (noise floor ``||e_k|| > floor_factor * dt * (1 + |u_rob,k|)``) and the check of the
    loop as deployed, :func:`~clgp_casadi.verification.sampled_loop.sampled_loop_check`
    (``ultimate_bound_e <= sampled_tolerance * max ||x_ref||``), which the verdict requires.

    Parameters
    ----------
    plant : Plant
    design : Design, optional
        Default ``Design.for_plant(plant)``.
    samples, box, seed : int, VerificationBox, int
        Of the pointwise test of V' = dV/dt along the derived closed loop.
    law : LawSettings
        Gamma and the robust term.
    trajectories : bool
        Also simulate ``cases`` (with ``settings`` and ``reference``).
    cases, settings, reference, floor_factor, sampled_tolerance
        Of the trajectory and sampled-loop checks.
    progress : callable, optional
        Called with the name of each stage before it runs (``"pointwise check, N samples"``,
        ``"simulating case b (1/3)"``, ...); ``clgp verify`` shows it on a terminal.

    Returns
    -------
    VerificationReport
        ``passed`` requires the static checks, no pointwise violation and, with
        trajectories, the sampled-loop bound.

    Raises
    ------
    ClgpError
        A design of another order, bad samples or box, or a reference/plant that fails.
    """
    check_types(plant=(plant, Plant), design=(design, (Design, type(None))), box=(box, VerificationBox),
                law=(law, LawSettings), settings=(settings, SimulationSettings))
    plant.require_true("verify")
    if isinstance(cases, str):
        cases = tuple(c.strip() for c in cases.split(",") if c.strip())
    for c in cases if trajectories else ():
        if c not in CASES:
            raise ClgpError("cases", f"entries must be one of {', '.join(CASES)}, got {c!r}")
    floor_factor = positive_scalar("floor_factor", floor_factor, allow_zero=True)
    # checked before any work (and also when no runs are simulated to use it)
    sampled_tolerance = positive_scalar("sampled_loop tolerance", sampled_tolerance)
    if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)) or seed < 0:
        raise ClgpError("seed", f"must be an integer >= 0, got {seed!r}")
    if trajectories:
        settings.check_size(plant.n, plant.m)
        if reference is not None:  # every sample of the runs, before any work (Reference.check_over)
            as_reference(reference, plant.channels).check_over(settings.T, settings.dt, plant.orders)
    note = progress if progress is not None else (lambda _: None)
    t0 = time.perf_counter()
    des = design if design is not None else Design.for_plant(plant)
    if des.orders != plant.orders:
        raise ClgpError("design", f"is for order {des.n if des.channels == 1 else des.orders}, "
                        f"plant {plant.name} has order {plant.order}")
    note("static checks")
    static = static_checks(des)
    note(f"pointwise check, {samples} samples")
    point = pointwise_check(verification_loop(plant, des, law), samples=samples, box=box, seed=seed)
    trajs: tuple[TrajectoryCheck, ...] = ()
    sampled = None
    shown: tuple[str, ...] = ()
    if trajectories:
        results = simulate_cases(plant, des, cases=cases, law=law, settings=settings, reference=reference,
                                 progress=note)
        note("trajectory and sampled-loop checks")
        trajs = tuple(trajectory_check(r, law.gamma, settings.learning_end, floor_factor) for r in results)
        sampled = sampled_loop_check(results, sampled_tolerance, settings)
        shown = tuple(dict.fromkeys(w for r in results for w in r.metrics["warnings"]))
    used = {"seed": seed, "samples": int(samples), "T": settings.T, "dt": settings.dt, "trajectories": trajectories,
            "cases": list(cases) if trajectories else [], "floor_factor": floor_factor,
            "sampled_tolerance": sampled_tolerance, "gains": des.k.tolist(),
            "reference": as_reference(reference, plant.channels).label if trajectories else None,
            "law": plain_json(law), "box": box.to_json(), "simulation": plain_json(settings)}
    order = plant.orders[0] if plant.channels == 1 else plant.orders
    return VerificationReport(plant=plant.name, order=order, gains=tuple(float(v) for v in des.k),
                              law=law, box=box, static=static, pointwise=point, trajectories=trajs,
                              wall_s=time.perf_counter() - t0, sampled_loop=sampled, settings=used, warnings=shown)
