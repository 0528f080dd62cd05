"""What a run says about itself: the learning monitor, its warnings and the actuator/gain notes.

From the runtime's stack events (the samples after which the history stack changed, with
lambda_min and lambda_max of Z^T Z then) :class:`LearningMonitor` integrates lambda_min over
the learning phase (the predicted parameter error) and tracks the explicit CL step's number
dt Gamma lambda_max; :func:`learning_diagnostics` turns them into the stack summary and the
rank / convergence / explicit-step warnings; :func:`saturation_note` and
:func:`gain_sign_note` read the recorded series.
"""
from __future__ import annotations

from typing import Any

import numpy as np

from clgp_casadi.concurrent_learning import EXPLICIT_STABILITY_BOUND
from clgp_casadi.control_law import LawSettings
from clgp_casadi.diagnostics import (
    PREDICTED_ERROR_LIMIT_PCT,
    ConvergenceWarning,
    ExplicitStepWarning,
    RankConditionWarning,
    WarningLog,
    convergence_remedy,
    predicted_error_pct,
)
from clgp_casadi.plant import Plant
from clgp_casadi.sampling import samples
from clgp_casadi.settings import SimulationSettings


class LearningMonitor:
    """Stack statistics along the learning phase: int lambda_min dt and the explicit-step number."""

    def __init__(self, law: LawSettings, dt: float) -> None:
        self.law, self.dt = law, dt
        self.t_last, self.lam_min, self.integral = 0.0, 0.0, 0.0
        self.step_number = 0.0  # max dt Gamma lambda_max
        self.t_unstable: float | None = None  # first t it passed the bound
        self.lam_max, self.lam_max_cross = 0.0, 0.0

    def stack_changed(self, t: float, lam_min: float, lam_max: float) -> None:
        """Record a stack change at time t with the new lambda_min and lambda_max of Z^T Z.

        Parameters
        ----------
        t : float
            Time of the change [s].
        lam_min, lam_max : float
            The extreme eigenvalues of Z^T Z after it.
        """
        self.integral += self.lam_min * (t - self.t_last)
        self.t_last = t
        self.lam_min = lam_min
        number = self.dt * self.law.gamma * lam_max
        if number > self.step_number:
            self.step_number, self.lam_max = number, lam_max
        if self.t_unstable is None and number >= EXPLICIT_STABILITY_BOUND:
            self.t_unstable, self.lam_max_cross = t, lam_max

    def finish(self, t_end: float) -> float:
        """int_0^t_end lambda_min dt (lambda_min piecewise constant between stack changes).

        Parameters
        ----------
        t_end : float
            End of the learning phase [s].

        Returns
        -------
        float
            The integral [s].
        """
        return self.integral + self.lam_min * max(t_end - self.t_last, 0.0)

    def explicit_unstable(self) -> bool:
        """True if the explicit CL step passed dt Gamma lambda_max >= 2 during learning."""
        return self.law.cl_step == "explicit" and self.t_unstable is not None

    def explicit_message(self, diverged: bool = False) -> str:
        """The stability bound dt Gamma lambda_max < 2 that was passed, and the remedies.

        Parameters
        ----------
        diverged : bool, optional
            The run diverged: quote lambda_max at the crossing (the points recorded while
            diverging are meaningless).

        Returns
        -------
        str
            One sentence.
        """
        lam = self.lam_max_cross if diverged else self.lam_max
        g_max = EXPLICIT_STABILITY_BOUND / (self.dt * lam)
        dt_max = EXPLICIT_STABILITY_BOUND / (self.law.gamma * lam)
        reached = (f"passed {EXPLICIT_STABILITY_BOUND:g} at t = {self.t_unstable:.4f} s (lambda_max {lam:.4g}; "
                   "w then grows by |1 - dt*gamma*lambda_max| per sample)" if diverged else
                   f"reached {self.step_number:.3g} >= {EXPLICIT_STABILITY_BOUND:g} (lambda_max {lam:.4g}, "
                   f"first at t = {self.t_unstable:.4f} s)")
        fix = (f"a gamma and dt with dt*gamma*lambda_max < {EXPLICIT_STABILITY_BOUND:g} for lambda_max >= {lam:.4g}"
               if diverged else f"gamma < {g_max:.3g} or dt < {dt_max:.3g} s")
        return (f"explicit CL step outside its stability bound: dt*gamma*lambda_max(Z^T Z) {reached}; "
                f"use the implicit step (`cl_step='implicit'`), or {fix} "
                "(lambda_max grows with the stack and the signal amplitude)")


def learning_diagnostics(stack_info: dict[str, Any], monitor: LearningMonitor, law: LawSettings,
                          settings: SimulationSettings, K: int, m: int, log: WarningLog,
                          noise_pct: float = 0.0) -> dict[str, Any]:
    """The predicted parameter error, hypot(100 exp(-Gamma int lambda_min dt), noise floor), and
    the rank / convergence / explicit-step warnings.

    Parameters
    ----------
    stack_info : dict
        The stack summary at the end of learning (``stack_summary``).
    monitor : LearningMonitor
        The stack's lambda_min history.
    law : LawSettings
        gamma and the CL step.
    settings : SimulationSettings
        dt and learning_end.
    K : int
        Samples of the run.
    m : int
        Number of weights.
    log : WarningLog
        Where the warnings go.
    noise_pct : float, optional
        The measurement-noise floor of the estimate in % (``diagnostics.noise_error``; 0 for
        exact sensors).

    Returns
    -------
    dict
        ``stack_info`` with ``predicted_param_error_pct`` (and ``noise_floor_pct``).
    """
    dt = settings.dt
    t_learn = min(settings.index(settings.learning_end), K) * dt
    predicted = predicted_error_pct(law.gamma, monitor.finish(t_learn), noise_pct)
    stack_info = {**stack_info, "predicted_param_error_pct": predicted, "noise_floor_pct": noise_pct}
    if stack_info["rank"] < m:
        log.warn(RankConditionWarning,
                 f"history stack reached rank {stack_info['rank']} < m = {m} during learning: "
                 "the rank condition fails and w cannot converge to w*", stacklevel=4)
    elif predicted > PREDICTED_ERROR_LIMIT_PCT:
        g_max = (EXPLICIT_STABILITY_BOUND / (dt * monitor.lam_max)
                 if law.cl_step == "explicit" and monitor.lam_max > 0 else None)
        log.warn(ConvergenceWarning, convergence_remedy(predicted, law.gamma, float(stack_info["lambda_min"]),
                                                        t_learn, g_max, noise_pct=noise_pct), stacklevel=4)
    if monitor.explicit_unstable():
        log.warn(ExplicitStepWarning, monitor.explicit_message(), stacklevel=4)
    return stack_info


def gain_sign_note(plant: Plant, X: np.ndarray, dt: float) -> str:
    """A warning if the known input gain g(x) changed sign along the run ("" otherwise).

    Where g changes sign it passes through zero: there u = v / g(x) is unbounded and the
    input acts the wrong way round, so the loop has left the region where the law is defined.

    Parameters
    ----------
    plant : Plant
        Its input gain g(x).
    X : numpy.ndarray
        The true states, (K + 1) x n.
    dt : float
        Sample time [s].

    Returns
    -------
    str
        The warning, or "".
    """
    if not plant.has_input_gain:
        return ""
    g = np.asarray(plant.input_gain_function().map(X.shape[0])(X.T))
    if plant.channels > 1:  # det G(x): a sign change means G was singular in between
        nu = plant.channels
        g = np.linalg.det(g.reshape(nu, X.shape[0], nu).transpose(1, 0, 2))
    g = g.ravel()
    flipped = np.sign(g) != np.sign(g[0])
    if not flipped.any():
        return ""
    k = int(np.argmax(flipped))
    return (f"input gain g(x) changed sign at t = {k * dt:.3f} s (x = {np.round(X[k], 4).tolist()}): "
            "the loop left the region where the law u = v / g(x) is defined")


#: Saturated fraction of the last second above which a run is reported as not held by its actuator.
HELD_LIMIT = 0.5


def saturation_note(saturated: np.ndarray, dt: float) -> str:
    """The saturation warning for the samples logged so far ("" if the actuator never limited u).

    It also says so when the actuator is saturated in more than half of the last second: then
    the loop is not holding the reference (the state may be drifting off without yet
    reaching the divergence bound).

    Parameters
    ----------
    saturated : numpy.ndarray
        The logged ``saturated`` flag per sample (K; K x channels: a sample counts if any
        channel was limited).
    dt : float
        Sample time [s].

    Returns
    -------
    str
        The warning, or "".
    """
    saturated = saturated if saturated.ndim == 1 else saturated.any(axis=1).astype(float)
    if not saturated.any():
        return ""
    msg = (f"actuator limited u in {100 * float(saturated.mean()):.1f} % of the samples "
           "(learning paused there; see saturated_fraction)")
    last = saturated[-samples(1.0, dt):]
    if last.mean() > HELD_LIMIT:
        msg += (f", and in {100 * float(last.mean()):.0f} % of the last second: the actuator is not holding "
                "the loop (raise `ActuatorSettings.u_max` / `ActuatorSettings.rate_max` or ask less of the "
                "reference)")
    return msg
