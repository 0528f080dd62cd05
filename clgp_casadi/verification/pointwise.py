"""Pointwise decrease of V along the derived closed loop, on random samples of a box
(docs/theory.md, section 6)."""
from __future__ import annotations

import time
from dataclasses import dataclass, field
from typing import Any

import casadi as ca
import numpy as np

from clgp_casadi.closed_loop import ClosedLoop
from clgp_casadi.control_law import ControlLaw, LawSettings
from clgp_casadi.design import Design
from clgp_casadi.errors import ClgpError
from clgp_casadi.plant import Plant
from clgp_casadi.reference import FreeReference
from clgp_casadi.verification.box import VerificationBox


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
    return ClosedLoop(ControlLaw(plant, design, FreeReference(plant.orders), law))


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
    n, m, nu = law.n, law.m, law.channels
    e = ca.SX.sym("e", n)
    wt = ca.SX.sym("w_tilde", m)
    u_gp, u_ref = ca.SX.sym("u_gp", nu), ca.SX.sym("u_ref", nu)
    w_star = ca.DM(law.plant.w_star)

    def sampled(expr: ca.SX, m_rob: ca.SX) -> ca.SX:
        expr = ca.substitute(expr, law.m_rob, m_rob)
        expr = loop.truth(expr)
        return ca.substitute([expr], [ref.xi, law.w, law.u_gp, law.t],
                             [ref.pack(e + law.x, u_ref), w_star + wt, u_gp, ca.SX(0)])[0]

    zero = ca.SX.zeros(nu) if nu > 1 else ca.SX(0)
    m_rob = sampled(loop.m_measured, zero)
    vdot = sampled(loop.V_dot, m_rob)
    r0 = sampled(loop.residual, zero)
    s = sampled(law.s, zero)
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
    data = box.sample(law.n, law.m, N, np.random.default_rng(seed), channels=law.channels)
    law.plant.check_input_gain(np.hstack([data["x"], box.x_grid(law.n)]), "in the verification box")
    F = vdot_function(loop).map(N)
    vdot, e2, s2, r2 = (np.asarray(v) for v in
                        F(data["e"], data["x"], data["w_tilde"], data["d"], data["u_gp"], data["u_ref"]))
    vdot, e2 = vdot.ravel(), e2.ravel()
    s, r0 = (s2.ravel(), r2.ravel()) if law.channels == 1 else (s2, r2)  # channels x N with channels
    nonzero = e2 > 0
    ratios = vdot[nonzero] / e2[nonzero]
    bad = (vdot >= 0) & nonzero
    if not np.all(np.isfinite(vdot)):
        raise ClgpError("box", "V' is not finite at some samples: the regressor overflows in this box")
    worst_i = int(np.flatnonzero(nonzero)[np.argmax(ratios)]) if ratios.size else 0
    worst = {"vdot": float(vdot[worst_i]), "vdot_over_e2": float(vdot[worst_i] / e2[worst_i]) if e2[worst_i] else None,
             "s": float(s[worst_i]) if s.ndim == 1 else s[:, worst_i].tolist(),
             "residual": float(r0[worst_i]) if r0.ndim == 1 else r0[:, worst_i].tolist(),
             **{k: v[:, worst_i].tolist() if v.shape[0] > 1 else float(v[0, worst_i]) for k, v in data.items()}}
    return PointwiseCheck(
        samples=N, violations=int(bad.sum()),
        max_vdot_over_e2=float(ratios.max()) if ratios.size else float("nan"),
        vdot_bound=-float(np.linalg.eigvalsh(law.design.S).min()), worst=worst,
        wall_s=time.perf_counter() - t0, ratios=ratios,
    )


# -- trajectories ---------------------------------------------------------------------
