"""Gaussian-process compensation: kernel, regression, schedule, compensators.

| module | concept |
|---|---|
| :mod:`~clgp_casadi.gp.kernel` | the one SE kernel and the GP posterior-mean expression (CasADi) |
| :mod:`~clgp_casadi.gp.kernel_matrix` | the kernel matrices in numpy, executed from the CasADi kernel |
| :mod:`~clgp_casadi.gp.posterior` | the jittered Cholesky factor, posterior mean and variance |
| :mod:`~clgp_casadi.gp.fit_settings` | :class:`GPSettings` of a fit, the published :class:`GPMeanParameters` |
| :mod:`~clgp_casadi.gp.regression` | :class:`GaussianProcess`: fit (max. LML), predict, LML |
| :mod:`~clgp_casadi.gp.schedule` | :class:`GPSchedule`: the online schedule of a run (the C runtime runs it) |
| :mod:`~clgp_casadi.gp.compensator` | the u_GP slot: CasADi mean, ``ca.Callback``, compiled external |

The online window itself (O(N^2) Cholesky updates, refits) is the runtime's C
(:mod:`clgp_casadi.runtime`), run by ``simulate`` and copied into generated projects.
Dependencies point one way: kernel <- kernel_matrix <- posterior <- regression, fit_settings
<- schedule; compensator uses kernel, fit_settings and the ground floor :mod:`clgp_casadi.jit`.
"""
from __future__ import annotations

from clgp_casadi._lazy import lazy_exports

__all__ = ["GaussianProcess", "GPSettings", "GPMeanParameters", "GPSchedule", "Compensator",
           "CasadiMeanCompensator", "CallbackCompensator", "ExternalCompensator"]
__getattr__, __dir__ = lazy_exports(__name__, {
    "GaussianProcess": ".regression", "GPSettings": ".fit_settings", "GPMeanParameters": ".fit_settings",
    "GPSchedule": ".schedule", "Compensator": ".compensator",
    "CasadiMeanCompensator": ".compensator", "CallbackCompensator": ".compensator",
    "ExternalCompensator": ".compensator",
})
