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
    "build_library", "bundled_models", "CallbackCompensator", "CasadiMeanCompensator", "Case", "CASES",
    "ClgpError", "CodegenResult", "Compensator", "compile_function", "CompileError", "ControlLaw", "design",
    "Design", "ExternalCompensator", "GaussianProcess", "generate_controller", "get_case", "GPMeanParameters",
    "GPSchedule", "GPSettings", "GPWindow", "HistoryStack", "LawSettings", "load_external", "load_plant",
    "lyapunov_function_of_gains", "Plant", "PredictorCallback", "RankConditionWarning", "Reference",
    "RobustSettings", "simulate", "SimulationDiverged", "SimulationResult", "SimulationSettings",
    "StackSettings", "VerificationBox", "VerificationReport", "verify",
]
__version__ = "0.1.0"
