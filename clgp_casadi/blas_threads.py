"""Single-threaded BLAS for the small dense linear algebra of the GP and the simulation.

The GP factorizes 100 x 100 matrices hundreds of times per fit. At that size a
multi-threaded BLAS spends more on synchronizing threads than on arithmetic, and on a
loaded machine (other processes on the cores) it collapses: measured on the 2-core
development machine, one N = 100 fit took 410 ms with 2 OpenBLAS threads under load and
32 ms with 1 thread. ``single_threaded_blas()`` limits BLAS/LAPACK to one thread for the
duration of a ``with`` block (threadpoolctl; the previous setting is restored after).
The library scan is done once per process (a fresh scan costs 0.3-1.2 ms per call, the
cached controller about 10 us).
"""
from __future__ import annotations

from contextlib import AbstractContextManager
from functools import lru_cache

from threadpoolctl import ThreadpoolController


@lru_cache(maxsize=1)
def _controller() -> ThreadpoolController:
    return ThreadpoolController()


def single_threaded_blas() -> AbstractContextManager[object]:
    """Context manager: BLAS/LAPACK on one thread inside the block."""
    return _controller().limit(limits=1, user_api="blas")
