"""Gaussian-process compensation: kernel, regression, online window, schedule, compensators.

| module | concept |
|---|---|
| :mod:`~clgp_casadi.gp.kernel` | the one SE kernel and the GP posterior-mean expression (CasADi) |
| :mod:`~clgp_casadi.gp.regression` | :class:`GaussianProcess`: fit (max. LML), predict, LML |
| :mod:`~clgp_casadi.gp.window` | :class:`GPWindow`: sliding window with O(N^2) Cholesky updates |
| :mod:`~clgp_casadi.gp.schedule` | :class:`GPSchedule`: the paper's online schedule inside a run |
| :mod:`~clgp_casadi.gp.compensator` | the u_GP slot: CasADi mean, ``ca.Callback``, compiled external |

Dependencies point one way: kernel <- regression <- window <- schedule; compensator uses
kernel, regression and the leaf :mod:`clgp_casadi.jit`.
"""
from __future__ import annotations

from clgp_casadi._lazy import lazy_exports

__all__ = ["GaussianProcess", "GPSettings", "GPMeanParameters", "GPWindow", "GPSchedule", "Compensator",
           "CasadiMeanCompensator", "CallbackCompensator", "ExternalCompensator"]
__getattr__, __dir__ = lazy_exports(__name__, {
    "GaussianProcess": ".regression", "GPSettings": ".regression", "GPMeanParameters": ".regression",
    "GPWindow": ".window", "GPSchedule": ".schedule", "Compensator": ".compensator",
    "CasadiMeanCompensator": ".compensator", "CallbackCompensator": ".compensator",
    "ExternalCompensator": ".compensator",
})
