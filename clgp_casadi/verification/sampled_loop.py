"""The Lyapunov decrease of the loop as deployed: sampled, zero-order hold, robust gain from
the previous sample, measured along simulated runs.

The continuous-time argument (docs/theory.md) proves ``V' < 0`` for ``e != 0`` when the
robust gain ``m`` is computed from the *current* residual and ``u`` acts continuously.  The
deployed controller instead holds ``u_k`` over ``[t_k, t_k + dt]`` and takes ``m_k`` from
the measurement of sample ``k - 1``, so near ``e = 0`` V can rise.  This module measures by
how much, on the runs :func:`clgp_casadi.verification.verify` already simulates:

    ultimate_bound_e = max { ||e_k|| : V_(k+1) >= V_k,  t_k settled, in the final phase }   (0 if none)

the smallest radius r such that every settled sample of the final phase with
``||e_k|| > r`` has ``V_(k+1) < V_k``.  The final phase (t >= 20 s on the paper preset:
learning over, disturbance on, GP compensating) is the steady state the loop is deployed in.

**Settled samples.**  Each switching event of the run starts a transient in which V can
rise at a larger ||e|| than in the steady state (the error decays along the sliding surface
s = 0 at the rate of the slowest error mode while the sampled sign law chatters): on the
paper plant case d's final-phase maximum sat on the GP switch-on (t = 20.000 s) or a refit
(22 s), neither linear nor monotone in dt.  A sample is *settled* unless it lies in the
settling window after an event (:func:`switching_events`, :func:`settling_windows`):

    after CL off, disturbance on, GP on:  ln(100) / min_i |Re p_i|    (the slowest mode of A_cl to 1 %)
    after each GP refit:                   2 dt

(p_i the poles of A_cl = A - b k; 4.35 s for the paper gains k = [20, 20]).  A refit moves
u_GP by a small step: the robust gain of the sample it happens in was computed before it
(one sample old), so V may rise there and at the next sample; the error transient it starts
is of the size of the step, and leaving out more than 2 samples changes no bound on the
bundled plants (measured: a window of 0.2 s gives the same figures).  A
final phase with no settled sample (slow poles, short run) falls back to all of its samples
(``settled_samples`` 0 in the JSON).  The maximum over the whole final phase
(``final_phase_ultimate_bound_e``), per phase (``phase_ultimate_bound_e``) and over the whole
run (``run_ultimate_bound_e``) are reported too.  It is a measured figure of these runs, not
a proof: other initial states, references or disturbances can give a larger one.

How dt and the disturbance's rate set it: over one sample the residual
``r = w~^T phi - d + u_GP`` changes by about ``dt |r'|``, so the one-sample-old gain falls
short of ``|r_k|`` by up to ``dt |r'|`` and the held ``u`` adds an error of order
``dt |u'|``.  Inside the band where ``2 |s| dt |r'|`` beats ``e^T S e`` (``s = b^T P e``)
V can grow; the band, and so the settled bound, grows linearly with ``dt`` and with the rate
of the disturbance (e.g. ``3 sin(500 t)`` has ``|d'| = 1500``).

The verdict :attr:`SampledLoopCheck.passed` requires a finite bound (NaN is never a pass)
no larger than ``tolerance`` times the largest reference state ``max_k ||x_ref,k||``
(default :data:`DEFAULT_BOUND_TOLERANCE`).  Only cases with the robust term (d, e) enter
the verdict: without it the theory claims no decrease of V alone (during learning the
composite function decreases instead); their figures are reported all the same.
"""
from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numpy as np

from clgp_casadi.errors import positive_scalar

if TYPE_CHECKING:  # the CLI imports this module for its default tolerance: keep it light
    from clgp_casadi.cases import Case
    from clgp_casadi.result import SimulationResult
    from clgp_casadi.simulation import SimulationSettings

#: Settling target of the windows: the mode decays to 1 / SETTLE_RATIO (1 %) of its size.
SETTLE_RATIO = 100.0
#: Samples left out after a GP refit (the stale robust gain of its sample, and the next).
REFIT_SAMPLES = 2

#: Default tolerance of the verdict: ``ultimate_bound_e <= 0.005 max_k ||x_ref,k||``.
#: Measured on the bundled plants (paper preset, dt = 1 ms, cases d and e): settled
#: final-phase bounds of 0.004-0.033 % of the reference (docs/verification.md), so 0.5 %
#: leaves a margin of >= 15x; a disturbance of 3 sin(500 t) added to the paper plant gives 1.4 %.
DEFAULT_BOUND_TOLERANCE = 0.005


def _phase_label(a: float, b: float) -> str:
    return f"{a:g}-{b:g}"


def switching_events(case: Case, settings: SimulationSettings) -> tuple[tuple[float, str], ...]:
    """The switching events of a run of ``case`` with ``settings``, as (t, kind), in time order.

    ``"cl_off"`` at ``learning_end`` (a learning case), ``"disturbance_on"`` at
    ``disturbance_start`` (a case with the disturbance), ``"gp_on"`` at
    ``gp.compensate_start`` and ``"refit"`` every ``gp.refit_period`` after it (a GP case),
    each only if it falls inside (0, T).

    Parameters
    ----------
    case : Case
        Which parts of the law run.
    settings : SimulationSettings
        The run's schedule.

    Returns
    -------
    tuple of (float, str)
        Event times in s and kinds.
    """
    T, gp = settings.T, settings.gp
    ev: list[tuple[float, str]] = []
    if case.learning:
        ev.append((settings.learning_end, "cl_off"))
    if case.disturbance:
        ev.append((settings.disturbance_start, "disturbance_on"))
    if case.gp:
        ev.append((gp.compensate_start, "gp_on"))
        n_refits = int(math.floor((T - gp.compensate_start) / gp.refit_period + 1e-9))
        ev += [(gp.compensate_start + j * gp.refit_period, "refit") for j in range(1, n_refits + 1)]
    return tuple(sorted(((t, k) for t, k in ev if 0.0 < t < T), key=lambda e: e[0]))


def settling_windows(poles: np.ndarray, dt: float) -> dict[str, float]:
    """Settling window in s after each kind of event (module docstring, "Settled samples").

    ``ln(SETTLE_RATIO) / min |Re p|`` after ``cl_off``, ``disturbance_on`` and ``gp_on``;
    ``REFIT_SAMPLES dt`` after a ``refit``.

    Parameters
    ----------
    poles : numpy.ndarray
        Poles of the error dynamics A_cl (real parts < 0).
    dt : float
        Sample time in s.

    Returns
    -------
    dict of str to float
        Window length per event kind.
    """
    re = np.abs(np.real(np.asarray(poles, dtype=complex)))
    slow = math.log(SETTLE_RATIO) / float(re.min())
    return {"cl_off": slow, "disturbance_on": slow, "gp_on": slow, "refit": REFIT_SAMPLES * dt}


@dataclass(frozen=True)
class SampledCase:
    """Sampled-loop figures of one simulated run.

    ``ultimate_bound_e``: max ||e_k|| over the settled steps of ``final_phase`` (the last
    phase the run reached) where V did not decrease (0 if none; all of the phase if none is
    settled); ``final_phase_ultimate_bound_e``: the same over every step of the phase;
    ``run_ultimate_bound_e``: over the whole run; ``decrease_fraction``: share of all steps
    with ``V_(k+1) < V_k``; both per phase (``None`` for a phase the run did not reach);
    ``settled_samples``: settled steps of the final phase; ``excluded``: the settling
    windows (start, end, kind) removed; ``certified``: the case has the robust term, so it
    enters the verdict.
    """

    case: str
    certified: bool
    steps: int
    final_phase: str
    ultimate_bound_e: float
    final_phase_ultimate_bound_e: float
    settled_samples: int
    excluded: tuple[tuple[float, float, str], ...]
    run_ultimate_bound_e: float
    decrease_fraction: float
    phase_ultimate_bound_e: dict[str, float | None]
    phase_decrease_fraction: dict[str, float | None]
    reference_norm: float
    finite: bool

    def to_json(self) -> dict[str, Any]:
        """This case's figures as plain JSON values."""
        return {"case": self.case, "certified": self.certified, "steps": self.steps,
                "final_phase": self.final_phase, "ultimate_bound_e": self.ultimate_bound_e,
                "final_phase_ultimate_bound_e": self.final_phase_ultimate_bound_e,
                "settled_samples": self.settled_samples,
                "excluded": [{"start": a, "end": b, "event": k} for a, b, k in self.excluded],
                "run_ultimate_bound_e": self.run_ultimate_bound_e, "decrease_fraction": self.decrease_fraction,
                "phase_ultimate_bound_e": self.phase_ultimate_bound_e,
                "phase_decrease_fraction": self.phase_decrease_fraction,
                "reference_norm": self.reference_norm, "finite": self.finite}


def sampled_case(result: SimulationResult, settings: SimulationSettings | None = None) -> SampledCase:
    """:class:`SampledCase` of one run: V_k is the logged ``e_k^T P e_k`` at sample k.

    A step k -> k + 1 decreases when ``V_k+1 < V_k`` (a NaN step does not); the ultimate
    bound of a sample range is the largest ``||e_k||`` over its non-decreasing steps.  With
    ``settings`` the settling windows after the run's switching events
    (:func:`switching_events`, :func:`settling_windows` of ``result.design.poles``) are left
    out of ``ultimate_bound_e``; without, no sample is left out.

    Parameters
    ----------
    result : SimulationResult
        The simulated run (its V, e, phases, reference, case and design).
    settings : SimulationSettings, optional
        The run's settings (its event schedule).

    Returns
    -------
    SampledCase
        Bounds and decrease fractions for the run and per phase.
    """
    V = np.asarray(result.V, float)
    K = V.size
    e_norm = np.linalg.norm(result.e[:K], axis=1)
    finite = bool(np.all(np.isfinite(V)) and np.all(np.isfinite(e_norm)))
    t = result.t[: K - 1]
    up = ~(np.diff(V) < 0)  # NaN compares False: a NaN step counts as "not decreasing"
    en = e_norm[:-1]

    def bound(sel: np.ndarray) -> float:
        bad = up & sel
        return float(np.nanmax(np.where(bad, en, 0.0), initial=0.0)) if finite else math.nan

    excluded: list[tuple[float, float, str]] = []
    settled = np.ones(K - 1, dtype=bool)
    if settings is not None:
        windows = settling_windows(result.design.poles, settings.dt)
        for t_ev, kind in switching_events(result.case, settings):
            excluded.append((t_ev, t_ev + windows[kind], kind))
            settled &= ~((t >= t_ev - 1e-12) & (t < t_ev + windows[kind] - 1e-12))
    every = np.ones(K - 1, dtype=bool)
    ph_bound: dict[str, float | None] = {}
    ph_frac: dict[str, float | None] = {}
    final, final_bound, final_sel = "", math.nan, np.zeros(K - 1, dtype=bool)
    for a, b in result.phases:
        sel = (t >= a - 1e-12) & (t < b - 1e-12)
        label = _phase_label(a, b)
        ph_bound[label] = bound(sel) if sel.any() else None
        ph_frac[label] = float(np.mean(~up[sel])) if sel.any() else None
        if sel.any():
            final, final_bound, final_sel = label, bound(sel), sel
    n_settled = int(np.count_nonzero(final_sel & settled))
    return SampledCase(
        case=result.case.name, certified=bool(result.case.robust), steps=K - 1, final_phase=final,
        ultimate_bound_e=bound(final_sel & settled) if n_settled else final_bound,
        final_phase_ultimate_bound_e=final_bound, settled_samples=n_settled, excluded=tuple(excluded),
        run_ultimate_bound_e=bound(every),
        decrease_fraction=float(np.mean(~up)) if K > 1 else math.nan,
        phase_ultimate_bound_e=ph_bound, phase_decrease_fraction=ph_frac,
        reference_norm=float(np.max(np.linalg.norm(result.x_ref, axis=1))), finite=finite,
    )


@dataclass(frozen=True)
class SampledLoopCheck:
    """The sampled-loop check over the simulated cases (the ``sampled_loop`` of the verify JSON).

    ``ultimate_bound_e``: the largest bound over the certified cases (robust term on);
    ``limit``: ``tolerance * max ||x_ref||``; ``passed``: every certified case finite and
    ``ultimate_bound_e <= limit``; ``None`` when no simulated case has the robust term.
    """

    cases: tuple[SampledCase, ...]
    tolerance: float

    @property
    def certified(self) -> tuple[SampledCase, ...]:
        """The cases that decide the verdict (those with the robust term on: d and e)."""
        return tuple(c for c in self.cases if c.certified)

    @property
    def ultimate_bound_e(self) -> float | None:
        """The largest final-phase bound of the deciding cases (NaN if any is not finite; None without them)."""
        vals = [c.ultimate_bound_e for c in self.certified]
        if not vals:
            return None
        return math.nan if any(not math.isfinite(v) for v in vals) else max(vals)

    @property
    def limit(self) -> float | None:
        """The accepted bound, ``tolerance * max ||x_ref||`` over the deciding cases (None without them)."""
        refs = [c.reference_norm for c in self.certified]
        return self.tolerance * max(refs) if refs else None

    @property
    def passed(self) -> bool | None:
        """``ultimate_bound_e <= limit`` with every figure finite (None when no deciding case ran)."""
        ub, lim = self.ultimate_bound_e, self.limit
        if ub is None or lim is None:
            return None
        return all(c.finite for c in self.certified) and math.isfinite(ub) and ub <= lim

    def reason(self) -> str | None:
        """Why it failed (None if it passed or was not checked)."""
        if self.passed is not False:
            return None
        ub, lim = self.ultimate_bound_e, self.limit
        if ub is None or not math.isfinite(ub):
            return "sampled loop: V or e is not finite along a simulated run"
        worst = max(self.certified, key=lambda c: c.ultimate_bound_e)
        return (f"sampled loop: V does not decrease at ||e|| up to {ub:.3g} (case {worst.case}), more than "
                f"{self.tolerance:g} x max ||x_ref|| = {lim:.3g}")

    def to_json(self) -> dict[str, Any]:
        """The ``sampled_loop`` key of the verify JSON: bound, verdict, tolerance, limit and each case."""
        return {"ultimate_bound_e": self.ultimate_bound_e, "passed": self.passed, "tolerance": self.tolerance,
                "limit": self.limit, "cases": {c.case: c.to_json() for c in self.cases}}


def sampled_loop_check(results: Sequence[SimulationResult], tolerance: float = DEFAULT_BOUND_TOLERANCE,
                       settings: SimulationSettings | None = None) -> SampledLoopCheck:
    """The sampled-loop check of ``results`` (simulated runs; see the module docstring).

    Parameters
    ----------
    results : sequence of SimulationResult
        Runs of the deployed loop (:func:`clgp_casadi.simulation.simulate`).
    tolerance : float
        ``passed`` needs ``ultimate_bound_e <= tolerance * max_k ||x_ref,k||``.
    settings : SimulationSettings, optional
        The runs' settings: their switching events and settling windows are left out of the
        bound (:func:`sampled_case`); without them every final-phase sample counts.

    Returns
    -------
    SampledLoopCheck
    """
    tol = positive_scalar("sampled_loop tolerance", tolerance)
    return SampledLoopCheck(cases=tuple(sampled_case(r, settings) for r in results), tolerance=tol)
