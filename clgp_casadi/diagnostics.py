"""Learning diagnostics of a run and the warnings shown to the user.

Every warning of a run goes through one :class:`WarningLog`: it is issued with
:func:`warnings.warn` (so Python filters and ``pytest.warns`` see it) and kept, in order,
for the ``"warnings"`` key of the simulate JSON.  A new kind of warning is a subclass of
:class:`ClgpWarning` and one ``log.warn(...)`` call.

Parameter convergence (docs/theory.md, "Parameter convergence"): while d = 0 the stack
term of the CL law gives ``w~' = -Gamma Z^T Z w~`` (w~ = w - w*), hence

    ||w~(T)|| <= exp(-Gamma int_0^T lambda_min(Z^T Z(t)) dt) ||w~(0)||,

the predicted end-of-learning error, computed without knowing w*.
"""
from __future__ import annotations

import math
import os
import sys
import warnings

import numpy as np

#: The predicted end-of-learning parameter error (%) above which a run warns.
PREDICTED_ERROR_LIMIT_PCT = 1.0


class ClgpWarning(UserWarning):
    """Base class of the toolkit's warnings."""


class RankConditionWarning(ClgpWarning):
    """The history stack never reached full rank: the weights cannot converge."""


class SaturationWarning(ClgpWarning):
    """The actuator limited the applied u (saturation or rate limit) on some samples."""


class InputGainWarning(ClgpWarning):
    """The known input gain g(x) changed sign along the run: the law u = v / g(x) lost control."""


class ExplicitStepWarning(ClgpWarning):
    """The explicit CL step left its stability bound dt Gamma lambda_max(Z^T Z) < 2."""


class GPBoundWarning(ClgpWarning):
    """A fitted GP hyperparameter sits on its bound (the data's scale lies outside the box)."""


class ConvergenceWarning(ClgpWarning):
    """The weights are predicted not to converge within the learning window."""


class WarningLog:
    """Warnings of one run, in the order shown: ``log.warn(Category, message)``."""

    def __init__(self) -> None:
        self.messages: list[str] = []

    def warn(self, category: type[ClgpWarning], message: str, stacklevel: int = 1) -> None:
        """Issue ``message`` (``warnings.warn``) and keep it for the JSON.

        The warning is attributed to the user's call: the first frame outside the package
        (:func:`user_stacklevel`), e.g. the script line that called ``simulate``.

        Parameters
        ----------
        category : type[ClgpWarning]
            The warning class.
        message : str
            The text, appended to ``messages``.
        stacklevel : int, optional
            Not used: the attribution above is found, not counted (the argument is accepted so
            that existing calls stay valid).
        """
        del stacklevel
        self.messages.append(message)
        warnings.warn(message, category, stacklevel=user_stacklevel())


#: Directory of the package: frames with files under it are the toolkit's, not the user's.
PACKAGE_DIR = os.path.dirname(os.path.abspath(__file__)) + os.sep


def user_stacklevel() -> int:
    """The ``stacklevel`` that attributes a warning to the first frame outside clgp_casadi.

    Counted from the function that calls this and then ``warnings.warn`` (level 1); if every
    frame is the package's (``python -m clgp_casadi.cli``), the outermost one.  Python
    3.12's ``skip_file_prefixes`` does the same; this also runs on 3.11.

    Returns
    -------
    int
        The level to pass as ``warnings.warn(..., stacklevel=level)``.
    """
    frame = sys._getframe(1)  # the function that will call warnings.warn: level 1
    level = 1
    while frame.f_back is not None and frame.f_code.co_filename.startswith(PACKAGE_DIR):
        frame, level = frame.f_back, level + 1
    return level


def per_weight_error_pct(w: np.ndarray, w_star: np.ndarray) -> list[float]:
    """``100 |w_i - w*_i| / |w*_i|``, or ``100 |w_i - w*_i|`` where ``w*_i = 0``.

    Parameters
    ----------
    w : numpy.ndarray
        Estimated weights (m).
    w_star : numpy.ndarray
        True weights w* (m).

    Returns
    -------
    list[float]
        The per-weight error in % (absolute error x 100 where w*_i = 0).
    """
    w, w_star = np.asarray(w, dtype=float), np.asarray(w_star, dtype=float)
    err = np.abs(w - w_star)
    scale = np.where(w_star != 0.0, np.abs(w_star), 1.0)
    return (100.0 * err / scale).tolist()


def predicted_error_pct(gamma: float, lambda_min_integral: float) -> float:
    """``100 exp(-Gamma int lambda_min dt)``: predicted ||w~(T)|| / ||w~(0)|| in %.

    The bound of docs/theory.md, "Parameter convergence" (a negative integral counts as 0).

    Parameters
    ----------
    gamma : float
        Adaptation gain Gamma.
    lambda_min_integral : float
        ``int_0^T lambda_min(Z^T Z(t)) dt`` over the learning window.

    Returns
    -------
    float
        Predicted remaining parameter error in %.
    """
    return 100.0 * math.exp(-gamma * max(lambda_min_integral, 0.0))


def convergence_remedy(predicted_pct: float, gamma: float, lambda_min: float, window_s: float,
                       gamma_max: float | None) -> str:
    """The warning text for a predicted end-of-learning error above the limit, with remedies.

    The time constant is ``tau = 1 / (Gamma lambda_min)`` (infinite when lambda_min <= 0); the
    extra learning time suggested is ``tau ln(predicted_pct / PREDICTED_ERROR_LIMIT_PCT)``.

    Parameters
    ----------
    predicted_pct : float
        Predicted end-of-learning error in % (:func:`predicted_error_pct`).
    gamma : float
        Adaptation gain Gamma.
    lambda_min : float
        lambda_min(Z^T Z) of the stack at the end of learning.
    window_s : float
        Length of the learning window in s.
    gamma_max : float or None
        Stability bound ``2 / (dt lambda_max)`` of the explicit step, quoted when not ``None``.

    Returns
    -------
    str
        The warning message.
    """
    tau = math.inf if lambda_min <= 0 else 1.0 / (gamma * lambda_min)
    need = math.log(predicted_pct / PREDICTED_ERROR_LIMIT_PCT)  # extra e-foldings needed
    more_s = need * tau
    bound = ("" if gamma_max is None else
             f" (the explicit step needs gamma < 2/(dt lambda_max) = {gamma_max:.3g})")
    return (f"predicted parameter error at the end of learning {predicted_pct:.3g} % > "
            f"{PREDICTED_ERROR_LIMIT_PCT:g} % (stack lambda_min {lambda_min:.3g}, time constant "
            f"{tau:.3g} s, learning window {window_s:g} s): lengthen the learning window "
            f"(`SimulationSettings.learning_end`) by about {more_s:.3g} s, or excite the stack more with a "
            f"designed reference (`design_reference`), or raise `LawSettings.gamma`{bound}")
