"""The ``clgp`` program: :func:`clgp_casadi.cli.main` as an operating-system process (the
console script, ``python -m clgp_casadi`` and ``python -m clgp_casadi.cli``).

What a program, unlike a library import, may set for its whole process:

* **BLAS on one thread.**  ``OPENBLAS_NUM_THREADS`` defaults to 1 before numpy is imported,
  so numpy starts no thread pool, and the command runs inside
  :func:`~clgp_casadi.blas_threads.single_threaded_blas` (for a caller that imported numpy
  first; a value the caller set stays in the environment, for the children, but the command
  runs on one thread either way).  clgp's
  dense algebra is small (the learner's numerics are in C), and an OpenBLAS thread pool costs
  CPU when numpy starts it and spins after each call, on the core that ``clgp reproduce``'s
  forked workers need; and the last digits of a BLAS result depend on the thread count, so with
  one thread a command's output does not depend on the machine's cores.
* **``gc.freeze()`` before the shutdown**, whose collections would otherwise traverse every
  CasADi and matplotlib object to free memory the operating system takes back anyway.

atexit handlers, finalizers and the flushing of the streams run as usual.
"""
from __future__ import annotations

import gc
import os
import sys
from typing import NoReturn


def one_blas_thread() -> None:
    """``OPENBLAS_NUM_THREADS=1`` unless set: effective if numpy is not imported yet."""
    os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")


def run() -> NoReturn:
    """``clgp``: :func:`clgp_casadi.cli.main` on ``sys.argv`` with the settings above, then
    ``sys.exit`` with its status.

    Raises
    ------
    SystemExit
        Always, with the status of :func:`~clgp_casadi.cli.main`.
    """
    one_blas_thread()
    from clgp_casadi.blas_threads import single_threaded_blas
    from clgp_casadi.cli import main

    with single_threaded_blas():
        status = main()
    gc.freeze()
    sys.exit(status)
