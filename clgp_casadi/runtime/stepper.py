"""The runtime's per-sample calls from Python: ``clgp_step`` and ``clgp_learn`` through ctypes.

:func:`stepper_library` loads the compiled runtime of one law (the library ``simulate``
runs, :func:`~clgp_casadi.runtime.binding.runtime_library`, when the structure has the true
plant's functions; for a control-only plant the same runtime files without ``clgp_sim.c``)
and declares the calls of ``clgp_learner.h``. The C struct ``clgp_controller`` is mirrored in
ctypes (:func:`~clgp_casadi.runtime.layout.controller_type`), checked against the sizes the
library reports (``clgp_sizeof_*``), so Python reads the weights, the stack and the GP window by name and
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

from clgp_casadi.c_compiler import compile_sources, default_cache_dir
from clgp_casadi.errors import ClgpError
from clgp_casadi.runtime import LIBRARY_SOURCES, RUNTIME_FILES, runtime_source
from clgp_casadi.runtime.binding import project_files, runtime_library
from clgp_casadi.runtime.config import Structure
from clgp_casadi.runtime.layout import check_size, config_type, controller_type

_D, _I = ctypes.c_double, ctypes.c_int
_VP = ctypes.c_void_p
#: The pointer fields of ``clgp_controller``: not state, cleared in a saved copy.
POINTER_FIELDS = ("u_gp_fn", "u_gp_ctx")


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
    lib.clgp_step.argtypes = [_VP, first, P(_D), P(_D), P(_D)]  # a and u: nu values each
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
        Cache directory (default :func:`clgp_casadi.c_compiler.default_cache_dir`).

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
    ctl, cfg = controller_type(st), config_type(st.n)
    names = {f[0]: f[1] for f in ctl._fields_}
    win = getattr(names["win"], "_type_", names["win"])  # one window per channel: an array of them
    for what, struct in (("controller", ctl), ("config", cfg), ("window", win), ("work", names["work"]),
                         ("stack", names["stack"])):
        check_size(lib, what, struct)
    text = "".join(runtime_source(f) for f in RUNTIME_FILES if f != "clgp_sim_main.c")
    digest = hashlib.sha256(f"{text}\n{ctypes.sizeof(ctl)}".encode()).hexdigest()
    return StepperLibrary(path=path, structure=st, lib=lib, Controller=ctl, Config=cfg, digest=digest)


def state_bytes(c: ctypes.Structure) -> bytes:
    """The bytes of the struct ``c`` with :data:`POINTER_FIELDS` cleared.

    Parameters
    ----------
    c : ctypes.Structure
        A ``clgp_controller`` (:func:`~clgp_casadi.runtime.layout.controller_type`).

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
