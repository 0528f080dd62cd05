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

import casadi as ca
import numpy as np
import scipy.linalg

from clgp_casadi.cases import CASES
from clgp_casadi.closed_loop import ClosedLoop
from clgp_casadi.control_law import ControlLaw, LawSettings
from clgp_casadi.design import Design, integrator_chain
from clgp_casadi.errors import ClgpError, check_types, finite_vector, positive_scalar
from clgp_casadi.plant import Plant
from clgp_casadi.reference import FreeReference, ReferenceSpec, as_reference
from clgp_casadi.result import SimulationResult
from clgp_casadi.simulation import SimulationSettings, simulate
from clgp_casadi.verification.sampled_loop import DEFAULT_BOUND_TOLERANCE, SampledLoopCheck, sampled_loop_check
from clgp_casadi.versions import plain_json, versions

#: Noise floor of the trajectory check, in units of dt (1 + |u_rob,k|): a step counts when
#: ||e_k|| exceeds one sample's worth of the switched term (m dt) plus dt (the ZOH error of
#: a unit-rate input).  Measured on chowdhary2010: the zero-order-hold band without the
#: robust term is ~0.02 of this, the sign-chattering band in the disturbance phase ~0.4.
DEFAULT_FLOOR_FACTOR = 1.0
#: Relative Lyapunov residual ||A_cl^T P + P A_cl + S||_F / ||S||_F accepted as solved
#: (scipy's Bartels-Stewart solve reaches ~1e-15; 1e-9 leaves room for
#: ill-conditioned high-order designs without accepting a wrong P).
LYAP_RTOL = 1e-9


def _half_widths(name: str, value: float | Sequence[float], size: int) -> np.ndarray:
    arr = finite_vector(f"box {name}", value)
    if arr.size == 1:
        arr = np.full(size, float(arr[0]))
    if arr.size != size:
        raise ClgpError(f"box {name}", f"needs 1 or {size} half-widths, got {arr.size}")
    if np.any(arr < 0):
        raise ClgpError(f"box {name}", f"half-widths must be >= 0, got {arr.tolist()}")
    if name == "e" and np.any(arr == 0):
        raise ClgpError("box e", f"half-widths must be > 0 (at e = 0, V' = 0 proves nothing), got {arr.tolist()}")
    return arr


def _interval(name: str, value: Sequence[float]) -> tuple[float, float]:
    arr = finite_vector(f"box {name}", value, length=2)
    if arr[0] > arr[1]:
        raise ClgpError(f"box {name}", f"range must be (low, high) with low <= high, got {arr.tolist()}")
    return float(arr[0]), float(arr[1])


@dataclass(frozen=True)
class VerificationBox:
    """The region the pointwise test samples (uniformly, independently per coordinate).

    e, x, w_tilde : half-widths (scalar for all components, or one per component):
        ``|e_i| <= e``, ``|x_i| <= x``, ``|w~_j| <= w_tilde``.
    d, u_gp, u_ref : (low, high) ranges of the disturbance, of the GP compensation and
        of the reference's n-th derivative r^(n).
    small_e_fraction : this fraction of the e samples is shrunk by a factor
        ``10^U(-small_e_decades, 0)``, so that small errors (where the robust term
        matters most relative to ``e^T S e``) are well represented.
    Defaults: e in [-1, 1]^n, x in [-2, 2]^n, w~ in [-1, 1]^m, d, u_GP, r^(n) in [-2, 2],
    half the e samples spread over 6 decades.
    """

    e: float | tuple[float, ...] = 1.0
    x: float | tuple[float, ...] = 2.0
    w_tilde: float | tuple[float, ...] = 1.0
    d: tuple[float, float] = (-2.0, 2.0)
    u_gp: tuple[float, float] = (-2.0, 2.0)
    u_ref: tuple[float, float] = (-2.0, 2.0)
    small_e_fraction: float = 0.5
    small_e_decades: float = 6.0

    def __post_init__(self) -> None:
        for name in ("e", "x", "w_tilde"):
            value = getattr(self, name)
            _half_widths(name, value, 1 if np.ndim(value) == 0 else len(value))
        _interval("d", self.d)
        _interval("u_gp", self.u_gp)
        _interval("u_ref", self.u_ref)
        for name in ("small_e_fraction", "small_e_decades"):
            finite_vector(f"box {name}", getattr(self, name), length=1)
        if not 0.0 <= float(self.small_e_fraction) <= 1.0:
            raise ClgpError("box small_e_fraction", f"must be in [0, 1], got {self.small_e_fraction}")
        if not float(self.small_e_decades) >= 0.0:
            raise ClgpError("box small_e_decades", f"must be >= 0, got {self.small_e_decades}")

    def sample(self, n: int, m: int, N: int, rng: np.random.Generator) -> dict[str, np.ndarray]:
        """N samples: ``e, x`` (n x N), ``w_tilde`` (m x N), ``d, u_gp, u_ref`` (1 x N).

        Each coordinate is uniform in its box (``|e_i| <= e``, ``|x_i| <= x``, ``|w~_j| <=
        w_tilde``, the (low, high) ranges of d, u_GP, r^(n)); a ``small_e_fraction`` of the e
        samples is then scaled by ``10^U(-small_e_decades, 0)``.

        Parameters
        ----------
        n : int
            Plant order (length of e and x).
        m : int
            Regressor length (length of w~).
        N : int
            Number of samples.
        rng : numpy.random.Generator
            The random source.

        Returns
        -------
        dict of str to ndarray
            Keys ``e``, ``x``, ``w_tilde``, ``d``, ``u_gp`` and ``u_ref``.

        Raises
        ------
        ClgpError
            If a half-width has neither 1 nor the needed number of entries.
        """
        be, bx, bw = (_half_widths(k, getattr(self, k), s) for k, s in (("e", n), ("x", n), ("w_tilde", m)))
        e = rng.uniform(-1.0, 1.0, (n, N)) * be[:, None]
        small = rng.random(N) < self.small_e_fraction
        e[:, small] *= 10.0 ** rng.uniform(-self.small_e_decades, 0.0, small.sum())
        return {
            "e": e,
            "x": rng.uniform(-1.0, 1.0, (n, N)) * bx[:, None],
            "w_tilde": rng.uniform(-1.0, 1.0, (m, N)) * bw[:, None],
            "d": rng.uniform(*_interval("d", self.d), (1, N)),
            "u_gp": rng.uniform(*_interval("u_gp", self.u_gp), (1, N)),
            "u_ref": rng.uniform(*_interval("u_ref", self.u_ref), (1, N)),
        }

    def x_grid(self, n: int, per_axis: int = 11, max_points: int = 100_000) -> np.ndarray:
        """A regular grid of the x box (n x G; ``per_axis`` points per axis, corners included),
        thinned to 3 points per axis when it would exceed ``max_points`` (empty beyond that).

        Parameters
        ----------
        n : int
            Plant order.
        per_axis : int, optional
            Points per axis (default 11).
        max_points : int, optional
            Largest grid size G allowed (default 100000).

        Returns
        -------
        ndarray
            The grid, n x G with G = per_axis^n, 3^n or 0.

        Raises
        ------
        ClgpError
            If the x half-widths have neither 1 nor n entries.
        """
        bx = _half_widths("x", self.x, n)
        k = next((k for k in (per_axis, 3) if k**n <= max_points), 0)
        if k == 0:
            return np.zeros((n, 0))
        axes = [np.linspace(-b, b, k) for b in bx]
        return np.stack([g.ravel() for g in np.meshgrid(*axes, indexing="ij")])

    def to_json(self) -> dict[str, Any]:
        """The box as plain JSON values."""
        return {"e": np.asarray(self.e, float).tolist(), "x": np.asarray(self.x, float).tolist(),
                "w_tilde": np.asarray(self.w_tilde, float).tolist(), "d": list(map(float, self.d)),
                "u_gp": list(map(float, self.u_gp)), "u_ref": list(map(float, self.u_ref)),
                "small_e_fraction": float(self.small_e_fraction),
                "small_e_decades": float(self.small_e_decades)}


def unchecked_design(order: int, k: Sequence[float], *, Q: np.ndarray | None = None, R: float = 1.0,
                     P: np.ndarray | None = None) -> Design:
    """A :class:`Design` for any gains, bypassing the Hurwitz check of :func:`design`.

    For negative controls only.  Without ``P``, P solves ``A_cl^T P + P A_cl + S = 0``
    (scipy), ``A_cl = A - b k^T``, ``S = Q + R k k^T``; for non-Hurwitz k that P is
    indefinite, so ``V = e^T P e`` is no Lyapunov function even though ``V' = -e^T S e + ...``
    still holds by construction: the static checks (hurwitz, p_min_eig) catch it, not the
    pointwise test.  Giving the P of a valid design instead makes the pointwise test find
    violations.

    Parameters
    ----------
    order : int
        Plant order n.
    k : sequence of float
        Gains k, n finite values.
    Q : ndarray, optional
        State weight, n x n (default I).
    R : float, optional
        Input weight (default 1).
    P : ndarray, optional
        Lyapunov matrix to use as is (symmetrized); default: solve the equation above.

    Returns
    -------
    Design
        The design with ``P = (P + P^T) / 2``.

    Raises
    ------
    ClgpError
        If ``k`` is not n finite numbers, or the Lyapunov equation has no unique solution.
    """
    n = int(order)
    kk = finite_vector("gains", k, length=n)
    A, b = integrator_chain(n)
    A_cl = A - b @ kk.reshape(1, n)
    Qm = np.eye(n) if Q is None else np.atleast_2d(np.asarray(Q, float))
    S = Qm + float(R) * np.outer(kk, kk)
    if P is None:
        try:
            P = scipy.linalg.solve_continuous_lyapunov(A_cl.T, -S)
        except (np.linalg.LinAlgError, ValueError, scipy.linalg.LinAlgError) as exc:
            raise ClgpError("gains", f"Lyapunov equation has no unique solution for k = {kk.tolist()}: {exc}") from None
    P = np.asarray(P, float)
    return Design(k=kk, A=A, b=b, A_cl=A_cl, Q=Qm, R=float(R), S=S, P=0.5 * (P + P.T))


# -- static checks --------------------------------------------------------------------
@dataclass(frozen=True)
class StaticChecks:
    """Eigenvalue and residual checks of one design."""

    hurwitz: bool
    max_real_pole: float
    poles: tuple[complex, ...]
    p_min_eig: float
    p_asymmetry: float
    s_min_eig: float
    lyap_residual: float
    lyap_residual_rel: float

    @property
    def passed(self) -> bool:
        """A_cl Hurwitz, P > 0, S > 0 and the relative Lyapunov residual within ``LYAP_RTOL``."""
        return (self.hurwitz and self.p_min_eig > 0 and self.s_min_eig > 0
                and self.lyap_residual_rel <= LYAP_RTOL)

    def to_json(self) -> dict[str, Any]:
        """The static checks as plain JSON values, ``passed`` included."""
        return {"hurwitz": self.hurwitz, "max_real_pole": self.max_real_pole,
                "poles": [[float(p.real), float(p.imag)] for p in self.poles],
                "p_min_eig": self.p_min_eig, "p_asymmetry": self.p_asymmetry, "s_min_eig": self.s_min_eig,
                "lyap_residual": self.lyap_residual, "lyap_residual_rel": self.lyap_residual_rel,
                "passed": self.passed}


def static_checks(design: Design) -> StaticChecks:
    """Hurwitz A_cl, P = P^T > 0, S > 0 and the Lyapunov residual of ``design``.

    Parameters
    ----------
    design : Design

    Returns
    -------
    StaticChecks
        ``passed``: Hurwitz, P > 0, S > 0 and ``||A_cl^T P + P A_cl + S||_F / ||S||_F <= LYAP_RTOL``.
    """
    poles = np.linalg.eigvals(design.A_cl)
    P = np.asarray(design.P, float)
    res = design.lyapunov_residual()
    return StaticChecks(
        hurwitz=bool(np.all(poles.real < 0)), max_real_pole=float(poles.real.max()),
        poles=tuple(complex(p) for p in poles),
        p_min_eig=float(np.linalg.eigvalsh(0.5 * (P + P.T)).min()),
        p_asymmetry=float(np.linalg.norm(P - P.T)),
        s_min_eig=float(np.linalg.eigvalsh(design.S).min()),
        lyap_residual=res, lyap_residual_rel=res / max(float(np.linalg.norm(design.S)), 1e-300),
    )


# -- pointwise decrease ---------------------------------------------------------------
def verification_loop(plant: Plant, design: Design, law: LawSettings = LawSettings()) -> ClosedLoop:
    """The closed loop the pointwise test samples: the law with a free reference.

    Parameters
    ----------
    plant, design, law : Plant, Design, LawSettings
        As for :class:`~clgp_casadi.control_law.ControlLaw`.

    Returns
    -------
    ClosedLoop
        Of ``ControlLaw(plant, design, FreeReference(n), law)``.
    """
    return ClosedLoop(ControlLaw(plant, design, FreeReference(plant.order), law))


def vdot_function(loop: ClosedLoop) -> ca.Function:
    """``vdot(e, x, w_tilde, d, u_gp, u_ref) -> (vdot, e2, s, r0)`` from the derived loop.

    Substitutes into ``loop.V_dot`` (the loop's law must have a
    :class:`~clgp_casadi.reference.FreeReference`): the reference ``x_ref = e + x``,
    ``r^(n) = u_ref``; the weights ``w = w* + w~``; the true free acceleration
    ``a = w*^T phi(x) + d`` (:meth:`ClosedLoop.truth`); and the robust gain the controller
    computes from it, ``m = (1 + rho) |a - w^T phi - u_GP|`` (``loop.m_measured``).
    ``e2 = ||e||^2``, ``s = b^T P e``, ``r0`` = the residual ``b^T (e' - A_cl e)`` without
    the robust term (m = 0).

    Parameters
    ----------
    loop : ClosedLoop
        The loop of :func:`verification_loop`.

    Returns
    -------
    casadi.Function
        SX Function with inputs ``e`` (n), ``x`` (n), ``w_tilde`` (m), ``d``, ``u_gp``,
        ``u_ref`` and outputs ``vdot``, ``e2``, ``s``, ``r0``.

    Raises
    ------
    TypeError
        If the loop's reference is not a FreeReference.
    """
    law = loop.law
    ref = law.reference
    if not isinstance(ref, FreeReference):
        raise TypeError("vdot_function needs a loop built on a FreeReference (see verification_loop)")
    n, m = law.n, law.m
    e = ca.SX.sym("e", n)
    wt = ca.SX.sym("w_tilde", m)
    u_gp, u_ref = ca.SX.sym("u_gp"), ca.SX.sym("u_ref")
    w_star = ca.DM(law.plant.w_star)

    def sampled(expr: ca.SX, m_rob: ca.SX) -> ca.SX:
        expr = ca.substitute(expr, law.m_rob, m_rob)
        expr = loop.truth(expr)
        return ca.substitute([expr], [ref.xi, law.w, law.u_gp, law.t],
                             [ca.vertcat(e + law.x, u_ref), w_star + wt, u_gp, ca.SX(0)])[0]

    m_rob = sampled(loop.m_measured, ca.SX(0))
    vdot = sampled(loop.V_dot, m_rob)
    r0 = sampled(loop.residual, ca.SX(0))
    s = sampled(law.s, ca.SX(0))
    return ca.Function("vdot", [e, law.x, wt, loop.d, u_gp, u_ref], [vdot, ca.dot(e, e), s, r0],
                       ["e", "x", "w_tilde", "d", "u_gp", "u_ref"], ["vdot", "e2", "s", "r0"])


def check_samples_memory(samples: int, n: int, m: int) -> None:
    """Raise a :class:`ClgpError` if ``samples`` points (inputs, outputs and ratios, float64)
    would take more than :data:`~clgp_casadi.simulation.MEMORY_FRACTION` of the physical memory.

    The need is estimated as ``8 samples (2 n + m + 8)`` bytes.

    Parameters
    ----------
    samples : int
        Number of pointwise samples.
    n : int
        Plant order.
    m : int
        Regressor length.

    Raises
    ------
    ClgpError
        If the estimate exceeds ``MEMORY_FRACTION`` of the physical memory.
    """
    from clgp_casadi.simulation import MEMORY_FRACTION, format_bytes, physical_memory_bytes
    need = 8.0 * samples * (2 * n + m + 2 + 4 + 2)  # e, x, w~, d, u_GP; 4 outputs; ratios, mask
    have = physical_memory_bytes()
    if need > MEMORY_FRACTION * have:
        raise ClgpError("samples", f"{samples} samples need {format_bytes(need)} of memory (limit "
                        f"{MEMORY_FRACTION:.0%} of {format_bytes(have)}); use fewer samples")


@dataclass(frozen=True)
class PointwiseCheck:
    """Result of the sampled test of ``V' < 0``."""

    samples: int
    violations: int
    max_vdot_over_e2: float
    vdot_bound: float
    worst: dict[str, Any]
    wall_s: float
    ratios: np.ndarray = field(repr=False, compare=False)

    def to_json(self) -> dict[str, Any]:
        """The pointwise check as plain JSON values (quantiles of V'/||e||^2, the worst sample)."""
        q = np.quantile(self.ratios, [0.0, 0.5, 1.0]) if self.ratios.size else [np.nan] * 3
        return {"samples": self.samples, "violations": self.violations,
                "max_vdot_over_e2": self.max_vdot_over_e2, "vdot_bound_neg_lambda_min_S": self.vdot_bound,
                "vdot_over_e2_quantiles": {"min": float(q[0]), "median": float(q[1]), "max": float(q[2])},
                "worst": self.worst, "wall_s": self.wall_s}


def pointwise_check(loop: ClosedLoop, *, samples: int = 100_000,
                    box: VerificationBox = VerificationBox(), seed: int = 0) -> PointwiseCheck:
    """Evaluate the derived V' on ``samples`` random points of ``box`` (one mapped call).

    Parameters
    ----------
    loop : ClosedLoop
        The loop to test, from :func:`verification_loop` (or a law built by hand on a
        :class:`~clgp_casadi.reference.FreeReference`).
    samples : int
        N >= 1.
    box : VerificationBox
        Where ``(e, x, w~, d, u_GP, r^(n))`` are drawn.
    seed : int
        Seed of the sampling (the check is deterministic).

    Returns
    -------
    PointwiseCheck
        Violations are samples with ``V' >= 0`` and ``e != 0``.

    Raises
    ------
    ClgpError
        ``samples`` not a positive integer, V' not finite in the box, or (``input_gain``)
        the plant's known input gain vanishing or changing sign on the samples or on a
        grid of the x box (:meth:`~clgp_casadi.plant.Plant.check_input_gain`).
    """
    if isinstance(samples, bool) or not isinstance(samples, (int, np.integer)) or samples < 1:
        raise ClgpError("samples", f"must be an integer >= 1, got {samples!r}")
    law = loop.law
    check_samples_memory(int(samples), law.n, law.m)
    t0 = time.perf_counter()
    N = int(samples)
    data = box.sample(law.n, law.m, N, np.random.default_rng(seed))
    law.plant.check_input_gain(np.hstack([data["x"], box.x_grid(law.n)]), "in the verification box")
    F = vdot_function(loop).map(N)
    vdot, e2, s, r0 = (np.asarray(v).ravel() for v in
                       F(data["e"], data["x"], data["w_tilde"], data["d"], data["u_gp"], data["u_ref"]))
    nonzero = e2 > 0
    ratios = vdot[nonzero] / e2[nonzero]
    bad = (vdot >= 0) & nonzero
    if not np.all(np.isfinite(vdot)):
        raise ClgpError("box", "V' is not finite at some samples: the regressor overflows in this box")
    worst_i = int(np.flatnonzero(nonzero)[np.argmax(ratios)]) if ratios.size else 0
    worst = {"vdot": float(vdot[worst_i]), "vdot_over_e2": float(vdot[worst_i] / e2[worst_i]) if e2[worst_i] else None,
             "s": float(s[worst_i]), "residual": float(r0[worst_i]),
             **{k: v[:, worst_i].tolist() if v.shape[0] > 1 else float(v[0, worst_i]) for k, v in data.items()}}
    return PointwiseCheck(
        samples=N, violations=int(bad.sum()),
        max_vdot_over_e2=float(ratios.max()) if ratios.size else float("nan"),
        vdot_bound=-float(np.linalg.eigvalsh(law.design.S).min()), worst=worst,
        wall_s=time.perf_counter() - t0, ratios=ratios,
    )


# -- trajectories ---------------------------------------------------------------------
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
    floor = floor_factor * dt * (1.0 + np.abs(result.terms["u_rob"][:K]))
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
@dataclass(frozen=True)
class VerificationReport:
    """Static, pointwise and trajectory evidence for one plant, design and law."""

    plant: str
    order: int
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
        settings.check_size(plant.order, plant.m)
        if reference is not None:  # every sample of the runs, before any work (Reference.check_over)
            as_reference(reference).check_over(settings.T, settings.dt, plant.order)
    note = progress if progress is not None else (lambda _: None)
    t0 = time.perf_counter()
    des = design if design is not None else Design.for_plant(plant)
    if des.n != plant.order:
        raise ClgpError("design", f"is for order {des.n}, plant {plant.name} has order {plant.order}")
    note("static checks")
    static = static_checks(des)
    note(f"pointwise check, {samples} samples")
    point = pointwise_check(verification_loop(plant, des, law), samples=samples, box=box, seed=seed)
    trajs: tuple[TrajectoryCheck, ...] = ()
    sampled, shown = None, ()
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
            "reference": as_reference(reference).label if trajectories else None,
            "law": plain_json(law), "box": box.to_json(), "simulation": plain_json(settings)}
    return VerificationReport(plant=plant.name, order=plant.order, gains=tuple(float(v) for v in des.k),
                              law=law, box=box, static=static, pointwise=point, trajectories=trajs,
                              wall_s=time.perf_counter() - t0, sampled_loop=sampled, settings=used, warnings=shown)
