"""Learning diagnostics of a run and the warnings shown to the user.

Every warning of a run goes through one :class:`WarningLog`: it is issued with
:func:`warnings.warn` (so Python filters and ``pytest.warns`` see it) and kept, in order,
for the ``"warnings"`` key of the simulate JSON.  A new kind of warning is a subclass of
:class:`ClgpWarning` and one ``log.warn(...)`` call.

Parameter convergence (docs/theory.md, "Parameter convergence"): while d = 0 the stack
term of the CL law gives ``w~' = -Gamma Z^T Z w~`` (w~ = w - w*), hence

    ||w~(T)|| <= exp(-Gamma int_0^T lambda_min(Z^T Z(t)) dt) ||w~(0)||,

the predicted end-of-learning error, computed without knowing w*.  With measurement noise
the stack's fixed point ``Z^T Z w = Z^T y`` is itself off w* (docs/theory.md, "Measurement
noise"): the pair residual eps_j = y_j - w*^T z_j has a random part (variance over
lambda_min(Z^T Z)) and, where the regressors are measured, a part correlated with z_j (the
errors-in-variables bias ``-(Z^T Z)^-1 sum_j E[z_j eps_j]``).  :func:`noise_error` computes
both from the run's states, inputs and stack; :func:`predicted_error_pct` adds them in
quadrature to the decay term.
"""
from __future__ import annotations

import math
import os
import sys
import warnings
from dataclasses import dataclass
from typing import TYPE_CHECKING

import casadi as ca
import numpy as np

from clgp_casadi.sampling import samples

if TYPE_CHECKING:
    from clgp_casadi.plant import Plant
    from clgp_casadi.sensing import SensorSettings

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


def predicted_error_pct(gamma: float, lambda_min_integral: float, noise_pct: float = 0.0) -> float:
    """``sqrt((100 exp(-Gamma int lambda_min dt))^2 + noise_pct^2)``: the predicted error in %.

    The decay bound of docs/theory.md, "Parameter convergence" (||w~(T)|| / ||w~(0)||; a
    negative integral counts as 0), and the noise floor of "Measurement noise"
    (:func:`noise_error`, ``NoiseError.pct``, in % of ||w||), added in quadrature: the decay
    term is what is left of w~(0), the noise term the distance of the stack's fixed point from
    w*.  With w(0) = 0 (cases b, c, e) both are relative to ||w*||.  ``noise_pct = 0`` (the
    default) is the noise-free prediction.

    Parameters
    ----------
    gamma : float
        Adaptation gain Gamma.
    lambda_min_integral : float
        ``int_0^T lambda_min(Z^T Z(t)) dt`` over the learning window.
    noise_pct : float, optional
        The noise floor in % (default 0).

    Returns
    -------
    float
        Predicted remaining parameter error in %.
    """
    decay = 100.0 * math.exp(-gamma * max(lambda_min_integral, 0.0))
    return math.hypot(decay, noise_pct)


@dataclass(frozen=True)
class NoiseError:
    """The noise floor of the stack's estimate (docs/theory.md, "Measurement noise").

    ``target_sigma``: standard deviation of the pair residual eps = y - w^T z;
    ``variance_pct`` and ``bias_pct``: its random and errors-in-variables parts in % of ||w||;
    ``pct = hypot(variance_pct, bias_pct)``.
    """

    target_sigma: float
    variance_pct: float
    bias_pct: float

    @property
    def pct(self) -> float:
        """``hypot(variance_pct, bias_pct)``, the noise term of :func:`predicted_error_pct`."""
        return math.hypot(self.variance_pct, self.bias_pct)


def _sensitivities(plant: Plant, x: np.ndarray, u: np.ndarray, w: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Per sample, J_k = dphi/dx (K x m x n) and c_k = J_k^T w + u_k dg/dx (K x n)."""
    xs, u_sym = plant.x, ca.SX.sym("u")
    J = ca.jacobian(plant.phi, xs)
    c = J.T @ ca.DM(w) + u_sym * ca.gradient(ca.SX(plant.gain(xs)), xs)
    f = ca.Function("noise_sensitivity", [xs, u_sym], [ca.vec(J), c]).map(x.shape[0])
    Jv, cv = f(x.T, np.asarray(u, dtype=float).reshape(1, -1))
    m, n = plant.m, plant.n
    # ca.vec is column-major: row k of Jv.T holds J_k column by column
    return np.asarray(Jv).T.reshape(-1, n, m).transpose(0, 2, 1), np.asarray(cv).T


def noise_error(plant: Plant, x: np.ndarray, u: np.ndarray, w: np.ndarray, *, sensors: SensorSettings,
                dt: float, lambda_min: float, size: int, ZtZ: np.ndarray | None = None) -> NoiseError:
    """The parameter error that measurement noise leaves at the stack's fixed point.

    To first order in the noise n_k ~ N(0, Sigma = diag(sigma_1^2 .. sigma_n^2)) of the state
    (docs/theory.md, "Measurement noise"), with J_k = dphi/dx and
    ``c_k = J_k^T w + u_k dg/dx`` at the samples k of the learning window, the pair residual
    ``eps = y - w^T z`` has variance and regressor correlation

        measured x_n':   s^2 = sigma_a^2 + <c^T Sigma c>,            E[z eps] = -<J Sigma c>
        integral CL:     s^2 = 2 sigma_n^2 / Dt^2 + q <c^T Sigma c>,  E[z eps] = -q <J Sigma c>

    (<.> the mean over the samples, ``q = (N - 1/2) / N^2`` for the trapezoidal window average
    over N = Dt / dt samples).  Solving ``Z^T Z w = Z^T y`` over the p stored pairs gives
    ``w - w* = (Z^T Z)^-1 Z^T eps``: a random part with covariance ``s^2 (Z^T Z)^-1`` and the
    errors-in-variables bias ``p (Z^T Z)^-1 <J Sigma c>`` (times q), hence

        variance  = s sqrt(tr (Z^T Z)^-1),   bias = ||p (Z^T Z)^-1 <J Sigma c>||

    with the stack's Z^T Z, or, from its lambda_min alone, ``s / sqrt(lambda_min)`` and
    ``p ||<J Sigma c>|| / lambda_min``; both in % of ||w||.  w* is unknown: w is the
    estimate at the end of learning.

    Parameters
    ----------
    plant : Plant
        The plant (phi and g, differentiated symbolically).
    x : numpy.ndarray
        States over the learning window (K x n).
    u : numpy.ndarray
        Applied inputs at those samples (K).
    w : numpy.ndarray
        Weights at the end of learning (m).
    sensors : SensorSettings
        The noise standard deviations, ``accel`` and ``icl_window``.
    dt : float
        Sample time in s.
    lambda_min : float
        lambda_min(Z^T Z) of the stack at the end of learning.
    size : int
        Number p of stored pairs.
    ZtZ : numpy.ndarray, optional
        The stack's Z^T Z (m x m); without it the lambda_min forms above are used.

    Returns
    -------
    NoiseError
        The residual's standard deviation and the two parts in %.
    """
    n = plant.n
    std = sensors.noise_std(n)
    w = np.asarray(w, dtype=float)
    scale = 100.0 / max(float(np.linalg.norm(w)), np.finfo(float).tiny)
    if not sensors.noisy or x.shape[0] == 0:
        return NoiseError(0.0, 0.0, 0.0)
    J, c = _sensitivities(plant, np.asarray(x, dtype=float), u, w)
    var_x = std[:n] ** 2
    c_var = float(np.mean(np.sum(c * c * var_x, axis=1)))
    corr = np.mean(np.einsum("kij,kj->ki", J, c * var_x), axis=0)
    if sensors.accel == "estimated":
        N = samples(sensors.icl_window, dt)
        q = (N - 0.5) / N**2
        s2 = 2.0 * std[n - 1] ** 2 / sensors.icl_window**2 + q * c_var
        corr = q * corr
    else:
        s2 = std[n] ** 2 + c_var
    if lambda_min <= 0.0 or size == 0:
        return NoiseError(math.sqrt(s2), math.inf, math.inf)
    if ZtZ is not None:
        M = np.linalg.inv(np.asarray(ZtZ, dtype=float))
        variance = math.sqrt(s2 * max(float(np.trace(M)), 0.0))
        bias = float(np.linalg.norm(size * M @ corr))
    else:
        variance = math.sqrt(s2 / lambda_min)
        bias = size * float(np.linalg.norm(corr)) / lambda_min
    return NoiseError(math.sqrt(s2), scale * variance, scale * bias)


def convergence_remedy(predicted_pct: float, gamma: float, lambda_min: float, window_s: float,
                       gamma_max: float | None, noise_pct: float = 0.0) -> str:
    """The warning text for a predicted end-of-learning error above the limit, with remedies.

    The time constant is ``tau = 1 / (Gamma lambda_min)`` (infinite when lambda_min <= 0); the
    extra learning time suggested is ``tau ln(decay_pct / sqrt(L^2 - noise_pct^2))`` (L =
    :data:`PREDICTED_ERROR_LIMIT_PCT`), with ``decay_pct = sqrt(predicted_pct^2 - noise_pct^2)``
    the part a longer window lowers.  When
    the noise floor ``noise_pct`` alone is above the limit, neither time nor Gamma helps: the
    remedies are excitation (it lowers the floor as 1 / sqrt(lambda_min) and 1 / lambda_min)
    and less noise.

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
    noise_pct : float, optional
        The measurement-noise part of ``predicted_pct`` (:func:`noise_error`; default 0).

    Returns
    -------
    str
        The warning message.
    """
    tau = math.inf if lambda_min <= 0 else 1.0 / (gamma * lambda_min)
    head = (f"predicted parameter error at the end of learning {predicted_pct:.3g} % > "
            f"{PREDICTED_ERROR_LIMIT_PCT:g} % (stack lambda_min {lambda_min:.3g}, time constant "
            f"{tau:.3g} s, learning window {window_s:g} s")
    if noise_pct >= PREDICTED_ERROR_LIMIT_PCT:
        return (f"{head}; measurement noise alone leaves {noise_pct:.3g} %): a longer window or a larger gamma "
                "does not lower it; excite the stack more with a designed reference (`design_reference`: the "
                "noise term falls with lambda_min) or measure with less noise")
    decay = math.sqrt(max(predicted_pct**2 - noise_pct**2, 0.0))
    target = math.sqrt(PREDICTED_ERROR_LIMIT_PCT**2 - noise_pct**2)  # the decay term that meets the limit
    need = math.log(max(decay, target) / target)  # extra e-foldings needed
    more_s = need * tau
    bound = ("" if gamma_max is None else
             f" (the explicit step needs gamma < 2/(dt lambda_max) = {gamma_max:.3g})")
    return (f"{head}): lengthen the learning window (`SimulationSettings.learning_end`) by about "
            f"{more_s:.3g} s, or excite the stack more with a designed reference (`design_reference`), or "
            f"raise `LawSettings.gamma`{bound}")
