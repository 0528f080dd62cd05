"""The online GP schedule of the paper (docs/theory.md section 5).

Data (x_k, y_k) every ``sample_period`` from ``data_start``, with the corrected target
``y = x_n'_meas - u - w^T phi(x)`` (= d - w~^T phi).  At ``compensate_start`` the GP is
fitted on the last ``window`` points and u_GP = mu(x) starts; every ``refit_period`` the
hyperparameters are refitted on the sliding window, and between refits each new point
enters the window with fixed hyperparameters by a rank-one Cholesky update.
"""
from __future__ import annotations

from dataclasses import dataclass, field

from clgp_casadi.choices import GPTarget, check_choice
from clgp_casadi.errors import ClgpError, positive_scalar
from clgp_casadi.gp.fit_settings import GPSettings


@dataclass(frozen=True)
class GPSchedule:
    """When the GP collects data, starts compensating and refits.

    target : ``"corrected"`` (y = a - w^T phi, cancels the residual) or ``"paper"``
    (the paper's literal sign, y = -(a - w^T phi), which doubles it; for the ablation).
    fit : the :class:`~clgp_casadi.gp.fit_settings.GPSettings` of every in-loop fit (bounds,
    jitter, restarts, seed); default ``GPSettings()``.
    """

    data_start: float = 10.0
    sample_period: float = 0.1
    compensate_start: float = 20.0
    window: int = 100
    refit_period: float = 1.0
    target: GPTarget = "corrected"
    fit: GPSettings = field(default_factory=GPSettings)

    def __post_init__(self) -> None:
        positive_scalar("gp data_start", self.data_start, allow_zero=True)
        positive_scalar("gp sample_period", self.sample_period)
        positive_scalar("gp compensate_start", self.compensate_start, allow_zero=True)
        positive_scalar("gp refit_period", self.refit_period)
        if isinstance(self.window, bool) or not isinstance(self.window, int) or self.window < 2:
            raise ClgpError("gp window", f"must be an integer >= 2 points, got {self.window!r}")
        check_choice("gp target", self.target, GPTarget)
        if not isinstance(self.fit, GPSettings):
            raise ClgpError("gp fit", f"must be a GPSettings, got {type(self.fit).__name__}")
