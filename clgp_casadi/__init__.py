"""clgp_casadi: concurrent-learning + Gaussian-process feedback-linearization tracking control.

The public surface, re-exported explicitly::

    from clgp_casadi import Plant, load_plant, design, simulate, GaussianProcess
"""
from __future__ import annotations

from clgp_casadi.cases import CASES, Case, get_case
from clgp_casadi.codegen import (
                                     CodegenResult,
                                     CompileError,
                                     build_library,
                                     compile_function,
                                     generate_controller,
                                     load_external,
)
from clgp_casadi.compensator import (
                                     CallbackCompensator,
                                     CasadiMeanCompensator,
                                     Compensator,
                                     ExternalCompensator,
                                     PredictorCallback,
)
from clgp_casadi.concurrent_learning import HistoryStack, StackSettings
from clgp_casadi.control_law import ControlLaw, LawSettings
from clgp_casadi.design import Design, design, lyapunov_function_of_gains
from clgp_casadi.errors import ClgpError, SimulationDiverged
from clgp_casadi.gp import GaussianProcess, GPMeanParameters, GPSettings
from clgp_casadi.gp_schedule import GPSchedule
from clgp_casadi.gp_window import GPWindow
from clgp_casadi.loading import bundled_models, load_plant
from clgp_casadi.plant import Plant
from clgp_casadi.reference import Reference
from clgp_casadi.result import SimulationResult
from clgp_casadi.robustness import RobustSettings
from clgp_casadi.simulation import RankConditionWarning, SimulationSettings, simulate
from clgp_casadi.verification import VerificationBox, VerificationReport, verify

__all__ = [
    "CASES", "CallbackCompensator", "CasadiMeanCompensator", "Case", "ClgpError", "Compensator", "CompileError",
    "ControlLaw", "Design", "ExternalCompensator", "GPMeanParameters", "GPSchedule", "GPSettings", "GPWindow",
    "GaussianProcess", "HistoryStack",
    "CodegenResult", "compile_function", "generate_controller", "LawSettings", "PredictorCallback", "build_library", "load_external",
    "Plant", "RankConditionWarning", "Reference", "RobustSettings", "SimulationDiverged",
    "SimulationResult", "SimulationSettings", "StackSettings", "bundled_models", "design", "get_case",
    "load_plant", "lyapunov_function_of_gains", "simulate", "VerificationBox", "VerificationReport", "verify",
]
__version__ = "0.1.0"
