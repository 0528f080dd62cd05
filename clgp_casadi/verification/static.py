"""Static checks of a design: A_cl Hurwitz, P and S positive definite, the Lyapunov residual
(docs/theory.md, section 3)."""
from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
import scipy.linalg

from clgp_casadi.design import Design, integrator_chain
from clgp_casadi.errors import ClgpError, finite_vector

#: Relative Lyapunov residual ||A_cl^T P + P A_cl + S||_F / ||S||_F accepted as solved
#: (scipy's Bartels-Stewart solve reaches ~1e-15; 1e-9 leaves room for
#: ill-conditioned high-order designs without accepting a wrong P).
LYAP_RTOL = 1e-9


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
