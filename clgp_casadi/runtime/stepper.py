"""The runtime's per-sample calls from Python: ``clgp_step`` and ``clgp_learn`` through ctypes.

:func:`stepper_library` loads the compiled runtime of one law (the library ``simulate``
runs, :func:`~clgp_casadi.runtime.binding.runtime_library`, when the structure has the true
plant's functions; for a control-only plant the same runtime files without ``clgp_sim.c``)
and declares the calls of ``clgp_learner.h``. :func:`controller_type` mirrors the C struct
``clgp_controller`` in ctypes, checked field by field against the sizes the library reports
(``clgp_sizeof_*``), so Python reads the weights, the stack and the GP window by name and
can copy the learner's whole state as bytes (:func:`state_bytes`, :func:`restore_state`:
the two pointer fields ``u_gp_fn``, ``u_gp_ctx`` are cleared in the copy and kept from the
live struct on restore).
"""
from __future__ import annotations

import ctypes
import hashlib
import os
from dataclasses import dataclass
from pathlib import Path

from clgp_casadi.errors import ClgpError
from clgp_casadi.integral_cl import IntegralCLState
from clgp_casadi.jit import compile_sources, default_cache_dir
from clgp_casadi.result import LOG_FIELDS
from clgp_casadi.runtime import LIBRARY_SOURCES, RUNTIME_FILES, runtime_source
from clgp_casadi.runtime.binding import _config_type, project_files, runtime_library
from clgp_casadi.runtime.config import QUEUE, Structure

_D, _L, _I = ctypes.c_double, ctypes.c_long, ctypes.c_int
_VP = ctypes.c_void_p
#: The pointer fields of ``clgp_controller``: not state, cleared in a saved copy.
POINTER_FIELDS = ("u_gp_fn", "u_gp_ctx")


def _struct(name: str, fields: list[tuple[str, type]]) -> type[ctypes.Structure]:
    return type(name, (ctypes.Structure,), {"_fields_": fields})


def controller_type(st: Structure) -> type[ctypes.Structure]:
    """The ctypes mirror of ``clgp_controller`` (``clgp_learner.h``) for the sizes of ``st``.

    The layout follows the header's declarations: ``cfg``, ``par[2]``, ``active``, the
    step's state (``w``, ``m_rob``, ``k``, ``log``, ``phi``, ``sense``, ``u_prev``, ...), the
    actuator's (with ``CLGP_ACTUATED``), the queue, ``stack``, ``win``, ``work`` and the
    learner's counters.

    Parameters
    ----------
    st : Structure
        Sizes n, m, N, p and the sensing/actuator structure.

    Returns
    -------
    type
        A ``ctypes.Structure`` subclass; :class:`StepperLibrary` checks its size.
    """
    n, m, N, p = st.n, st.m, st.gp_points, st.stack_capacity
    n_sense = 2 + IntegralCLState(m, st.icl_samples).size if st.accel_estimated else 0
    sample = _struct("clgp_sample", [("k", _L), ("flags", _I), ("x", _D * n), ("phi", _D * m), ("a", _D),
                                     ("target", _D)])
    params = _struct("clgp_params", [("cl_M", _D * (m * m)), ("Zty", _D * m), ("phi_last", _D * m),
                                     ("X_gp", _D * (N * n)), ("alpha_gp", _D * N), ("ell_gp", _D * n),
                                     ("sf2_gp", _D), ("n_gp", _I)])
    stack = _struct("clgp_stack", [("Z", _D * (p * m)), ("y", _D * p), ("size", _I), ("ZtZ", _D * (m * m)),
                                   ("Zty", _D * m), ("phi_last", _D * m), ("has_last", _I), ("eig", _D * m),
                                   ("lam_min", _D), ("lam_max", _D), ("lam_valid", _I), ("recorded", _L),
                                   ("replaced", _L)])
    window = _struct("clgp_window", [("X", _D * (N * n)), ("y", _D * N), ("size", _I), ("L", _D * (N * N)),
                                     ("factored", _I), ("ell", _D * n), ("sf2", _D), ("sn2", _D), ("jitter", _D),
                                     ("alpha", _D * N), ("theta", _D * (n + 2)), ("has_theta", _I)])
    work = _struct("clgp_refit_work", [("K", _D * (N * N)), ("A", _D * (N * N)), ("alpha", _D * N),
                                       ("tmp", _D * N)])
    fields: list[tuple[str, type]] = [
        ("cfg", _config_type(n)), ("par", params * 2), ("active", _I), ("w", _D * m), ("m_rob", _D), ("k", _L),
        ("log", _D * len(LOG_FIELDS)), ("phi", _D * m), ("x_ref", _D * n), ("sense", _D * max(n_sense, 1)),
        ("u_prev", _D), ("u_safe", _D), ("saturated", _L), ("faults", _L), ("frozen", _I), ("fault_what", _I),
        ("u_gp_fn", _VP), ("u_gp_ctx", _VP),
    ]
    if st.actuated:
        fields.append(("u_sent", _D))
        if st.delay > 0:
            fields += [("delay_u", _D * st.delay), ("delay_sat", _D * st.delay)]
    fields += [("q", sample * QUEUE), ("head", _I), ("tail", _I), ("dropped", _L), ("stack", stack),
               ("win", window), ("work", work), ("fits", _L), ("updates", _L), ("evaluations", _L),
               ("iterations", _L), ("error", _I)]
    return _struct("clgp_controller", fields)


@dataclass
class StepperLibrary:
    """The loaded runtime of one law with the calls of ``clgp_learner.h`` declared.

    ``lib`` is the ctypes library, ``Controller``/``Config`` the struct types, ``digest`` a
    hash of the runtime's C files and the struct's size (a saved state's ``runtime``).
    """

    path: Path
    structure: Structure
    lib: ctypes.CDLL
    Controller: type[ctypes.Structure]
    Config: type[ctypes.Structure]
    digest: str


def _declare(lib: ctypes.CDLL, st: Structure) -> None:
    P = ctypes.POINTER
    first = P(_D) if st.runtime_reference else _D
    lib.clgp_step.argtypes = [_VP, first, P(_D), _D, P(_D)]
    lib.clgp_step.restype = _I
    lib.clgp_learn.argtypes = [_VP]
    lib.clgp_learn.restype = _I
    lib.clgp_init_config.argtypes = [_VP, _VP, P(_D), P(_D)]
    lib.clgp_init_config.restype = None
    lib.clgp_summary.argtypes = [_VP, P(_D)]
    lib.clgp_stack_lambda_min.argtypes = [_VP]
    lib.clgp_stack_lambda_min.restype = _D
    lib.clgp_stack_lambda_max.argtypes = [_VP]
    lib.clgp_stack_lambda_max.restype = _D
    for f in ("controller", "config", "window", "work", "stack"):
        getattr(lib, f"clgp_sizeof_{f}").restype = ctypes.c_ulong


def stepper_library(st: Structure, directory: Path | None = None) -> StepperLibrary:
    """The compiled runtime of ``st`` for per-sample calls (cached by content like ``simulate``'s).

    Parameters
    ----------
    st : Structure
        Sizes, structure and Functions; with ``sim_functions`` it is exactly the library
        ``simulate`` runs, without them (a control-only plant) the runtime less ``clgp_sim.c``.
    directory : Path, optional
        Cache directory (default :func:`clgp_casadi.jit.default_cache_dir`).

    Returns
    -------
    StepperLibrary
        The library, its calls declared and the struct mirror checked.

    Raises
    ------
    ClgpError
        ``runtime`` if the struct mirror does not match the compiled sizes.
    CompileError
        If there is no C compiler or the project does not compile.
    """
    if st.sim_functions:
        path, lib = runtime_library(st, directory).path, None
    else:
        files = project_files(st)
        sources = ["clgp_functions.c", *(f for f in LIBRARY_SOURCES if f != "clgp_sim.c")]
        path = compile_sources(files, sources, f"clgp_ctl_{st.prefix}", directory or default_cache_dir() / "runtime",
                               compiler=os.environ.get("CC") or "gcc")
    lib = ctypes.CDLL(str(path))
    _declare(lib, st)
    ctl, cfg = controller_type(st), _config_type(st.n)
    names = {f[0]: f[1] for f in ctl._fields_}
    for what, size in (("controller", ctypes.sizeof(ctl)), ("config", ctypes.sizeof(cfg)),
                       ("window", ctypes.sizeof(names["win"])), ("work", ctypes.sizeof(names["work"])),
                       ("stack", ctypes.sizeof(names["stack"]))):
        if getattr(lib, f"clgp_sizeof_{what}")() != size:
            raise ClgpError("runtime", f"the Controller's mirror of clgp_{what} does not match {path.name} "
                            "(clgp_learner.h changed)")
    text = "".join(runtime_source(f) for f in RUNTIME_FILES if f != "clgp_sim_main.c")
    digest = hashlib.sha256(f"{text}\n{ctypes.sizeof(ctl)}".encode()).hexdigest()
    return StepperLibrary(path=path, structure=st, lib=lib, Controller=ctl, Config=cfg, digest=digest)


def state_bytes(c: ctypes.Structure) -> bytes:
    """The bytes of the struct ``c`` with :data:`POINTER_FIELDS` cleared.

    Parameters
    ----------
    c : ctypes.Structure
        A ``clgp_controller`` (:func:`controller_type`).

    Returns
    -------
    bytes
        ``sizeof(clgp_controller)`` bytes: the learner's whole state.
    """
    raw = bytearray(bytes(c))
    for name in POINTER_FIELDS:
        fd = getattr(type(c), name)
        raw[fd.offset:fd.offset + fd.size] = bytes(fd.size)
    return bytes(raw)


def restore_state(c: ctypes.Structure, raw: bytes) -> None:
    """Overwrite ``c`` with ``raw`` (from :func:`state_bytes`), keeping ``c``'s pointer fields.

    Parameters
    ----------
    c : ctypes.Structure
        The live ``clgp_controller``.
    raw : bytes
        A saved state of the same struct type (its length is checked).

    Raises
    ------
    ClgpError
        ``state`` if the length differs from the struct's size.
    """
    if len(raw) != ctypes.sizeof(c):
        raise ClgpError("state", f"has {len(raw)} bytes, the controller struct {ctypes.sizeof(c)}")
    keep = {name: getattr(c, name) for name in POINTER_FIELDS}
    ctypes.memmove(ctypes.addressof(c), raw, len(raw))
    for name, value in keep.items():
        setattr(c, name, value)
