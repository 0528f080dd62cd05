"""The compiled runtime of one law, memoized in process by the law's content.

:func:`structure_of` collects what the runtime is compiled for (sizes, structure flags and the
generated Functions of the law and of the true plant). Generating those Functions and their C
source costs tens of milliseconds, more than a short closed loop itself, so :func:`law_library`
first computes a content key of everything they are derived from -- the law's symbolic command,
CL update and Lyapunov terms and the true plant's right-hand side (one serialized CasADi
Function), the law settings and the structure settings -- and reuses the library loaded for the
same key. Two laws with equal keys generate byte-identical projects, so the memo never changes
a result; a new key goes the full way (:func:`~clgp_casadi.runtime.binding.runtime_library`,
cached on disk by the generated source).
"""
from __future__ import annotations

import hashlib
import threading

import casadi as ca

from clgp_casadi.c_compiler import default_cache_dir
from clgp_casadi.control_law import ControlLaw
from clgp_casadi.runtime.binding import RuntimeLibrary, runtime_library
from clgp_casadi.runtime.config import Structure, channels_of
from clgp_casadi.runtime.functions import plant_functions, runtime_functions
from clgp_casadi.sampling import samples
from clgp_casadi.settings import SimulationSettings

_MEMO: dict[str, RuntimeLibrary] = {}
_MEMO_LOCK = threading.Lock()


def structure_of(cl: ControlLaw, settings: SimulationSettings, *, runtime_reference: bool = False,
                 with_plant: bool = True) -> Structure:
    """What the runtime is compiled for, for the law ``cl`` under ``settings``.

    Parameters
    ----------
    cl : ControlLaw
        The symbolic law.
    settings : SimulationSettings
        dt, substeps, window and stack sizes, sensors and actuator.
    runtime_reference : bool, optional
        The step takes ``r_ref`` instead of ``t`` (default False).
    with_plant : bool, optional
        Include the true plant's Functions (the closed loop; default True).

    Returns
    -------
    Structure
        Sizes, structure flags and the generated Functions; the channels ``nu`` are the
        length of the generated step's command (``step_record``'s first output), the
        orders those of ``cl.plant.order`` (an int: one channel).
    """
    s = settings
    functions = runtime_functions(cl, s.dt, s.sensors, s.actuator, runtime_reference)
    nu, orders = channels_of(functions, cl.plant.order)
    return Structure(
        prefix=cl.plant.name, n=cl.n, m=cl.m, gp_points=s.gp.window, stack_capacity=s.stack.capacity, dt=s.dt,
        accel_estimated=s.sensors.accel == "estimated", icl_samples=samples(s.sensors.icl_window, s.dt),
        actuated=not s.actuator.ideal, delay=int(s.actuator.delay), runtime_reference=runtime_reference,
        functions=functions, sim_functions=plant_functions(cl, s.dt, s.substeps) if with_plant else {},
        nu=nu, orders=orders,
    )


def law_key(cl: ControlLaw, settings: SimulationSettings, runtime_reference: bool = False) -> str:
    """Content key of the closed-loop runtime of ``cl`` under ``settings`` (hex SHA-256).

    It hashes the serialized Function ``(t, x, w, u_gp, m_rob, ZtZ, Zty, u, d_scale) -> (u,
    w', s, V, phi, u_fbl, u_sfb, u_ref, x' of the true plant)`` -- the law's command with its
    reference, gains and P, the CL update, the Lyapunov terms and the plant's physics (w*,
    d, g) -- together with the exact ``repr`` of the law settings and of every structure
    setting (dt, substeps, window, stack capacity, sensors, actuator, the reference mode).

    Parameters
    ----------
    cl : ControlLaw
        The symbolic law (its reference must be a time function r(t)).
    settings : SimulationSettings
        The run settings.
    runtime_reference : bool, optional
        The step takes ``r_ref`` instead of ``t``.

    Returns
    -------
    str
        64 hex digits.
    """
    u, ds = ca.SX.sym("u_key"), ca.SX.sym("d_scale_key")
    ins = [cl.t, cl.x, cl.w, cl.u_gp, cl.m_rob, cl.ZtZ, cl.Zty, u, ds]
    outs = [cl.u, cl.w_dot, cl.s, cl.V, cl.phi, cl.u_fbl, cl.u_sfb, cl.u_ref, cl.plant.rhs(cl.t, cl.x, u, ds)]
    blob = ca.Function("law_key", ins, [ca.densify(ca.SX(o)) for o in outs]).serialize()
    s = settings
    text = repr((cl.plant.name, cl.settings, s.dt, s.substeps, s.gp.window, s.stack.capacity, s.sensors, s.actuator,
                 runtime_reference))
    return hashlib.sha256(blob.encode() + b"\0" + text.encode()).hexdigest()


def law_library(cl: ControlLaw, settings: SimulationSettings) -> RuntimeLibrary:
    """The compiled closed-loop runtime of ``cl`` under ``settings``, memoized by :func:`law_key`.

    Parameters
    ----------
    cl : ControlLaw
        The symbolic law.
    settings : SimulationSettings
        The run settings.

    Returns
    -------
    RuntimeLibrary
        The same object for every law and settings of equal content in this process (and
        the same cache directory, :func:`~clgp_casadi.c_compiler.default_cache_dir`).

    Raises
    ------
    CompileError
        If there is no C compiler or the project does not compile.
    """
    # the cache directory is part of the key: a library is reused only from where this process
    # would load it now (a changed CLGP_CACHE_DIR builds or finds it there)
    key = f"{law_key(cl, settings)}:{default_cache_dir()}"
    with _MEMO_LOCK:
        lib = _MEMO.get(key)
    if lib is None:
        lib = runtime_library(structure_of(cl, settings))
        with _MEMO_LOCK:
            lib = _MEMO.setdefault(key, lib)
    return lib
