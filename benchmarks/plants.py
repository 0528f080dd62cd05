"""Plant families of the benchmarks: any order n and any regressor size m.

Not bundled models: they exist to vary one dimension at a time.

* :func:`chain_plant` (order n >= 2, m = 4): ``phi = [sin x1, x2 |x2|, cos(x1) x_n, 1]``,
  ``w* = [0.5, -0.2, 0.3, 0.1]``, ``d = 0.3 cos x1 + 0.2 x2``.
* :func:`wide_plant` (order 2, any m): ``phi_j = sin((j + 1) x1 + j x2 / 2) / (j + 1)``,
  ``w*_j = 0.5``, ``d = cos x1 + x2`` (the paper's disturbance).
"""
from __future__ import annotations

import casadi as ca

from clgp_casadi import Plant


def chain_plant(n: int) -> Plant:
    """Order-n plant with the 4-entry regressor ``[sin x1, x2 |x2|, cos(x1) x_n, 1]``."""
    if n < 2:
        raise ValueError("chain_plant needs order >= 2")
    return Plant(
        name=f"bench_chain{n}", order=n,
        regressor=lambda x: [ca.sin(x[0]), x[1] * ca.fabs(x[1]), ca.cos(x[0]) * x[n - 1], 1],
        w_true=[0.5, -0.2, 0.3, 0.1],
        disturbance=lambda x, t: 0.3 * ca.cos(x[0]) + 0.2 * x[1],
        description=f"benchmark chain of order {n}",
    )


def wide_plant(m: int) -> Plant:
    """Order-2 plant with m regressor entries ``sin((j + 1) x1 + j x2 / 2) / (j + 1)``."""
    return Plant(
        name=f"bench_wide{m}", order=2,
        regressor=lambda x: [ca.sin((j + 1) * x[0] + 0.5 * j * x[1]) / (j + 1) for j in range(m)],
        w_true=[0.5] * m,
        disturbance=lambda x, t: ca.cos(x[0]) + x[1],
        description=f"benchmark regressor with m = {m}",
    )
