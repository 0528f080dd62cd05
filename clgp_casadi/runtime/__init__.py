"""The learner's runtime, written once in C (``*.c``/``*.h`` beside this file, package data).

``clgp_linalg.c`` (Cholesky, triangular solves, rank-one update, Jacobi eigenvalues),
``clgp_stack.c`` (the history stack), ``clgp_learner.c`` (GP window, likelihood and its
gradient, refit optimizer, schedule, queue/publish, fault status) and ``clgp_sim.c`` (the
closed loop with the true plant) are copied verbatim into every generated project and compiled, with the generated
functions of :mod:`~clgp_casadi.runtime.functions` and the header of
:mod:`~clgp_casadi.runtime.config`, into the library that ``simulate`` calls through
:mod:`~clgp_casadi.runtime.binding`.
"""
from __future__ import annotations

from importlib import resources

#: The runtime's C files, as shipped in the package.
RUNTIME_FILES: tuple[str, ...] = ("clgp_real.h", "clgp_linalg.h", "clgp_linalg.c", "clgp_stack.h", "clgp_stack.c",
                                   "clgp_learner.h", "clgp_learner.c", "clgp_sim.h", "clgp_sim.c", "clgp_sim_main.c")
#: The runtime's translation units of the library ``simulate`` calls (all but the sim's main).
LIBRARY_SOURCES: tuple[str, ...] = ("clgp_linalg.c", "clgp_stack.c", "clgp_learner.c", "clgp_sim.c")


def runtime_source(name: str) -> str:
    """The text of one runtime file (one of :data:`RUNTIME_FILES`).

    Parameters
    ----------
    name : str
        The file name.

    Returns
    -------
    str
        Its contents, read with :mod:`importlib.resources`.
    """
    if name not in RUNTIME_FILES:
        raise ValueError(f"not a runtime file: {name!r} (one of {', '.join(RUNTIME_FILES)})")
    return resources.files(__name__).joinpath(name).read_text(encoding="utf-8")
