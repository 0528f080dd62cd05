"""clgp_casadi: concurrent-learning + Gaussian-process feedback-linearization tracking control.

The workflow, re-exported explicitly and loaded lazily (PEP 562): ``import clgp_casadi``
imports no submodule; a name's module loads when the name is first used, so the command
line starts without python-control or matplotlib::

    from clgp_casadi import Plant, load_plant, design, simulate, verify, generate_controller

Plumbing (``build_library``, ``PredictorCallback``, ``lyapunov_function_of_gains``, ...)
is imported from its module (``clgp_casadi.jit``, ``clgp_casadi.gp.compensator``,
``clgp_casadi.design``, ...).
"""
from __future__ import annotations

from typing import TYPE_CHECKING

from clgp_casadi._lazy import lazy_exports

_EXPORTS = {
    # plants, references, design
    "Plant": "clgp_casadi.plant", "load_plant": "clgp_casadi.loading", "bundled_models": "clgp_casadi.loading",
    "Reference": "clgp_casadi.reference", "design": "clgp_casadi.design", "Design": "clgp_casadi.design",
    # running the method
    "simulate": "clgp_casadi.simulation", "SimulationResult": "clgp_casadi.result",
    "Controller": "clgp_casadi.user_loop",
    # settings
    "SimulationSettings": "clgp_casadi.simulation", "LawSettings": "clgp_casadi.control_law",
    "RobustSettings": "clgp_casadi.robustness", "StackSettings": "clgp_casadi.concurrent_learning",
    "GPSchedule": "clgp_casadi.gp.schedule", "GPSettings": "clgp_casadi.gp.fit_settings",
    # the GP and the u_GP slot
    "GaussianProcess": "clgp_casadi.gp.regression", "Compensator": "clgp_casadi.gp.compensator",
    "CasadiMeanCompensator": "clgp_casadi.gp.compensator", "CallbackCompensator": "clgp_casadi.gp.compensator",
    "ExternalCompensator": "clgp_casadi.gp.compensator",
    # verification and C
    "verify": "clgp_casadi.verification.checks", "VerificationReport": "clgp_casadi.verification.checks",
    "generate_controller": "clgp_casadi.codegen.controller",
    # errors
    "ClgpError": "clgp_casadi.errors", "SimulationDiverged": "clgp_casadi.errors",
}
__all__ = ["bundled_models", "CallbackCompensator", "CasadiMeanCompensator", "ClgpError", "Compensator", "Controller",
    "design", "Design", "ExternalCompensator", "GaussianProcess", "generate_controller", "GPSchedule",
    "GPSettings", "LawSettings", "load_plant", "Plant", "Reference", "RobustSettings", "simulate",
    "SimulationDiverged", "SimulationResult", "SimulationSettings", "StackSettings", "VerificationReport",
    "verify"]
__getattr__, __dir__ = lazy_exports(__name__, _EXPORTS)
from clgp_casadi.versions import __version__ as __version__  # noqa: E402  (written once, in versions)

if TYPE_CHECKING:  # what static checkers and IDEs see; at run time the names load lazily
    from clgp_casadi.codegen.controller import generate_controller
    from clgp_casadi.concurrent_learning import StackSettings
    from clgp_casadi.control_law import LawSettings
    from clgp_casadi.design import Design, design
    from clgp_casadi.errors import ClgpError, SimulationDiverged
    from clgp_casadi.gp.compensator import (
        CallbackCompensator,
        CasadiMeanCompensator,
        Compensator,
        ExternalCompensator,
    )
    from clgp_casadi.gp.fit_settings import GPSettings
    from clgp_casadi.gp.regression import GaussianProcess
    from clgp_casadi.gp.schedule import GPSchedule
    from clgp_casadi.loading import bundled_models, load_plant
    from clgp_casadi.plant import Plant
    from clgp_casadi.reference import Reference
    from clgp_casadi.result import SimulationResult
    from clgp_casadi.robustness import RobustSettings
    from clgp_casadi.simulation import SimulationSettings, simulate
    from clgp_casadi.user_loop import Controller
    from clgp_casadi.verification.checks import VerificationReport, verify
