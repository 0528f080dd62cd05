"""Numerical Lyapunov verification: the checks (:mod:`~clgp_casadi.verification.checks`) and
their figures (:mod:`~clgp_casadi.verification.plots`)."""
from __future__ import annotations

from clgp_casadi._lazy import lazy_exports

__all__ = ["verify", "VerificationBox", "VerificationReport"]
__getattr__, __dir__ = lazy_exports(__name__, {
    "verify": ".checks", "VerificationBox": ".checks", "VerificationReport": ".checks",
})
