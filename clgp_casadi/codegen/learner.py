"""The online learner and the closed-loop simulation of a generated project.

The learner is the runtime written once in C (:mod:`clgp_casadi.runtime`, copied verbatim);
what is generated per plant is its config header (:func:`clgp_casadi.runtime.config.config_header`:
sizes, the names of the generated functions, the compiled-in settings ``CLGP_DEFAULT_CONFIG``
and the run of ``make sim``). The Functions it calls come from
:mod:`clgp_casadi.runtime.functions`, as in ``simulate``.
"""
from __future__ import annotations

from dataclasses import dataclass

import casadi as ca
import numpy as np

from clgp_casadi.cases import Case
from clgp_casadi.control_law import ControlLaw
from clgp_casadi.runtime import RUNTIME_FILES, runtime_source
from clgp_casadi.runtime.config import Schedule, SimValues, Structure, config_header, config_values
from clgp_casadi.sampling import samples
from clgp_casadi.settings import SimulationSettings

#: The runtime files a generated project gets, verbatim.
PROJECT_RUNTIME_FILES: tuple[str, ...] = RUNTIME_FILES


@dataclass(frozen=True)
class LearnerSettings:
    """What the C learner compiles in: the case, stack, GP schedule and the refit.

    ``fixed_hyperparameters = (ell, sf2, sn2)`` replaces the refit by these fixed values
    (a budgeted online GP: each refit is one O(N^3) factorization, no optimizer).
    """

    case: Case
    settings: SimulationSettings
    refit_maxiter: int = 200
    fixed_hyperparameters: tuple[tuple[float, ...], float, float] | None = None
    runtime_reference: bool = False


def learner_config(law: ControlLaw, ls: LearnerSettings) -> dict[str, float | int | list]:
    """The ``clgp_config`` compiled in as ``CLGP_DEFAULT_CONFIG`` (the case, schedule and refit).

    Parameters
    ----------
    law : ControlLaw
        The symbolic law (its order n).
    ls : LearnerSettings
        The case, settings and refit options.

    Returns
    -------
    dict
        The fields of :func:`~clgp_casadi.runtime.config.config_values`, with the refit's
        iteration limit and fixed hyperparameters of ``ls``.
    """
    values = config_values(ls.case, ls.settings, law.n)
    values["refit_maxiter"] = int(ls.refit_maxiter)
    if ls.fixed_hyperparameters is not None:
        ell, sf2, sn2 = ls.fixed_hyperparameters
        values.update(fixed_hyper=1, fixed_ell=[float(v) for v in ell], fixed_sf2=float(sf2), fixed_sn2=float(sn2))
    return values


def sim_values(law: ControlLaw, ls: LearnerSettings, w0: np.ndarray) -> SimValues:
    """The compiled-in run of ``make sim``: samples, x0, w0, disturbance, bound and phases.

    Parameters
    ----------
    law : ControlLaw
        The law (plant name, order).
    ls : LearnerSettings
        Case and simulation settings.
    w0 : ndarray
        Initial weights, shape (m,).

    Returns
    -------
    SimValues
        For :func:`~clgp_casadi.runtime.config.config_header`.
    """
    s, case = ls.settings, ls.case
    sched = Schedule.of(case, s)
    x0 = np.zeros(law.n) if s.x0 is None else np.asarray(s.x0, dtype=float)
    return SimValues(K=sched.K, x0=tuple(float(v) for v in x0), w0=tuple(float(v) for v in w0),
                     d_scale=float(s.disturbance_scale), k_dist=sched.k_dist, bound=float(s.divergence_bound),
                     phases=s.phases(), plant=law.plant.name, case=case.name)


def learner_texts(law: ControlLaw, ls: LearnerSettings, gp_points: int, functions: dict[str, ca.Function],
                  w0: np.ndarray, plant_fns: dict[str, ca.Function], real: str = "double") -> dict[str, str]:
    """The learner's and the simulation's C files by name: the config header and the runtime.

    Parameters
    ----------
    law : ControlLaw
        The symbolic control law.
    ls : LearnerSettings
        What the learner compiles in.
    gp_points : int
        GP window size N.
    functions : dict of str to casadi.Function
        The generated Functions the learner calls, by component
        (:func:`~clgp_casadi.runtime.functions.runtime_functions`).
    w0 : ndarray
        Initial weights w(0) of ``make sim``, shape (m,).
    plant_fns : dict of str to casadi.Function
        The true plant (:func:`~clgp_casadi.runtime.functions.plant_functions`).
    real : {"double", "float"}, optional
        The runtime's number type ``clgp_real`` (``CLGP_REAL_FLOAT`` in the header).

    Returns
    -------
    dict of str to str
        ``clgp_learner_config.h`` and the runtime files (:data:`PROJECT_RUNTIME_FILES`).
    """
    p, s = law.plant.name, ls.settings
    st = Structure(prefix=p, n=law.n, m=law.m, gp_points=int(gp_points), stack_capacity=s.stack.capacity, dt=s.dt,
                   accel_estimated=s.sensors.accel == "estimated", icl_samples=samples(s.sensors.icl_window, s.dt),
                   actuated=not s.actuator.ideal, delay=int(s.actuator.delay),
                   runtime_reference=ls.runtime_reference, functions=functions, sim_functions=plant_fns, real=real)
    header = config_header(st, learner_config(law, ls), [f"{p}_controller.h", f"{p}_plant.h"],
                           sim_values(law, ls, w0))
    return {"clgp_learner_config.h": header, **{name: runtime_source(name) for name in PROJECT_RUNTIME_FILES}}
