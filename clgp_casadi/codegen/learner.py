"""The online learner and the closed-loop simulation of a generated project.

The learner is the runtime written once in C (:mod:`clgp_casadi.runtime`, copied verbatim);
what is generated per plant is its config header (:func:`clgp_casadi.runtime.config.config_header`:
sizes, the names of the generated functions, the compiled-in settings ``CLGP_DEFAULT_CONFIG``
and the run of ``make sim``). The Functions it calls come from
:mod:`clgp_casadi.runtime.functions`, as in ``simulate``.
"""
from __future__ import annotations

from dataclasses import dataclass, replace
from typing import Any

import casadi as ca
import numpy as np

from clgp_casadi.cases import Case, get_case
from clgp_casadi.control_law import ControlLaw
from clgp_casadi.errors import ClgpError, positive_scalar
from clgp_casadi.plant import Plant
from clgp_casadi.runtime import RUNTIME_FILES, runtime_source
from clgp_casadi.runtime.config import Schedule, SimValues, Structure, channels_of, config_header, config_values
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
    nu, orders = channels_of(functions, law.plant.order)
    st = Structure(prefix=p, n=law.n, m=law.m, gp_points=int(gp_points), stack_capacity=s.stack.capacity, dt=s.dt,
                   accel_estimated=s.sensors.accel == "estimated", icl_samples=samples(s.sensors.icl_window, s.dt),
                   actuated=not s.actuator.ideal, delay=int(s.actuator.delay),
                   runtime_reference=ls.runtime_reference, functions=functions, sim_functions=plant_fns, real=real,
                   nu=nu, orders=orders)
    header = config_header(st, learner_config(law, ls), [f"{p}_controller.h", f"{p}_plant.h"],
                           sim_values(law, ls, w0))
    return {"clgp_learner_config.h": header, **{name: runtime_source(name) for name in PROJECT_RUNTIME_FILES}}


def given_once(settings: SimulationSettings | None, dt: Any, gp_points: Any) -> tuple[Any, Any]:
    """dt and the GP window N, given once: from ``settings`` (its dt and gp.window) or as the
    arguments; both given and different is refused (it would silently override the settings).

    Parameters
    ----------
    settings : SimulationSettings or None
    dt, gp_points : Any
        The arguments of ``generate_controller`` (None: not given).

    Returns
    -------
    tuple
        ``(dt, gp_points)``; the defaults 1e-3 and 100 without settings.

    Raises
    ------
    ClgpError
        ``dt`` or ``gp_points`` given twice with different values.
    """
    if settings is None:
        return (1e-3 if dt is None else dt), (100 if gp_points is None else gp_points)
    for name, arg, value in (("dt", dt, settings.dt), ("gp_points", gp_points, settings.gp.window)):
        if arg is not None and arg != value:
            raise ClgpError(name, f"given twice: {arg!r} and settings' {value!r} (give it in the settings only)")
    return settings.dt, settings.gp.window


def learner_settings(plant: Plant, case: Any, settings: SimulationSettings | None, dt: float, gp_points: int,
                      refit_maxiter: Any, fixed_hyperparameters: Any,
                      runtime_reference: bool = False) -> LearnerSettings:
    """Validate the case, settings and GP options of the generated learner and simulation.

    The simulation settings get ``dt`` and a GP window of ``max(gp_points, 2)``; measurement
    noise, an isotropic kernel and restarts (which the C refit does not run) are refused;
    ``GPSettings(optimize=False)`` becomes fixed hyperparameters.

    Parameters
    ----------
    plant : Plant
    case : str or Case
    settings : SimulationSettings or None
        None: the defaults.
    dt : float
        Sample time (s).
    gp_points : int
        GP window N.
    refit_maxiter : int
        Iteration limit of a refit (>= 1).
    fixed_hyperparameters : (ell, sf2, sn2) or None
    runtime_reference : bool, optional

    Returns
    -------
    LearnerSettings

    Raises
    ------
    ClgpError
        Naming the bad field.
    """
    case_obj = case if isinstance(case, Case) else get_case(case)
    if case_obj.gp and gp_points < 2:
        raise ClgpError("gp_points", f"must be >= 2 for case {case_obj.name}, whose online GP fits its window "
                        f"(a fit needs 2 points), got {gp_points}")
    sim_settings = settings if settings is not None else SimulationSettings()
    # the C window holds gp_points; a GP schedule needs >= 2 (with N = 1 the C simulation of a
    # GP case stops at its first refit with that error, as Python's would)
    sim_settings = replace(sim_settings, dt=dt, gp=replace(sim_settings.gp, window=max(int(gp_points), 2)))
    if sim_settings.sensors.noisy:
        raise ClgpError("meas-noise", "measurement noise is not generated into C: on the device the sensors "
                        "supply the real noise (simulate its effect with simulate --meas-noise)")
    if isinstance(refit_maxiter, bool) or not isinstance(refit_maxiter, (int, np.integer)) or refit_maxiter < 1:
        raise ClgpError("refit_maxiter", f"must be an integer >= 1, got {refit_maxiter!r}")
    fixed = None
    if fixed_hyperparameters is not None:
        f_ell, f_sf2, f_sn2 = fixed_hyperparameters
        ell_v = np.broadcast_to(np.asarray(f_ell, dtype=float), (plant.n,))
        if not np.all(np.isfinite(ell_v) & (ell_v > 0)):
            raise ClgpError("fixed_hyperparameters", f"ell must be {plant.n} positive numbers, got {f_ell!r}")
        fixed = (tuple(float(v) for v in ell_v), positive_scalar("sf2", f_sf2), positive_scalar("sn2", f_sn2))
    fit = sim_settings.gp.fit
    if fit.isotropic or fit.n_restarts > 0:
        raise ClgpError("settings", "the C refit fits one length scale per input from the data-derived "
                        "start (isotropic=False, n_restarts=0)")
    if fixed is None and not fit.optimize:  # GPSettings(optimize=False): its values, in C too
        fixed = (tuple(float(v) for v in np.broadcast_to(np.asarray(fit.ell, dtype=float), (plant.n,))),
                 float(fit.sf2), float(fit.sn2))  # type: ignore[arg-type]
    return LearnerSettings(case_obj, sim_settings, int(refit_maxiter), fixed, runtime_reference)
