"""clgp_casadi: concurrent-learning + Gaussian-process feedback-linearization tracking control."""
from __future__ import annotations

from clgp_casadi.errors import ClgpError, SimulationDiverged

__all__ = ["ClgpError", "SimulationDiverged"]
__version__ = "0.1.0"
