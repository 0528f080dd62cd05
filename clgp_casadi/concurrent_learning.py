"""Concurrent learning of the weights from a recorded history stack (docs/theory.md section 4).

    w' = -Gamma phi(x) (b^T P e) - Gamma sum_j phi(x_j) eps_j,
    eps_j = w^T phi(x_j) - y_j,     y_j = x_n'(t_j) - u(t_j)

The paper writes phi(x) inside the sum; the recorded phi(x_j) is right.  The literal
``phi(x) sum_j eps_j = phi(x) sum_j phi_j^T w~`` does vanish at w = w* (it is not biased
there), but it pushes w only along phi(x) and only until the single scalar
``sum_j phi_j^T w~`` is zero: every w~ orthogonal to ``sum_j phi_j`` is a rest point, so
for m > 1 the weights stall on that hyperplane instead of converging to w*.  With the stack matrix
Z = [phi_1 .. phi_p]^T and targets y, the sum equals ``Z^T Z w - Z^T y``, so the update
takes the fixed-size sufficient statistics (Z^T Z, Z^T y) whatever the stack size.

Discretization over a sample dt (docs/theory.md, "Discretizing the CL update"):

- ``explicit`` (the paper's Euler step): ``w+ = w + dt w'``.  The stack term is a linear
  ODE with matrix J = dw'/dw = -Gamma Z^T Z, so the step is stable only while
  ``dt Gamma lambda_max(Z^T Z) < 2``; lambda_max grows with the stack size and with the
  signal amplitude (phi ~ x^3 at large x), and past the bound w oscillates with growth
  factor ``|1 - dt Gamma lambda_max|`` per sample.
- ``implicit`` (default): backward Euler on the part linear in w, explicit in the rest,
  ``w+ = (I - dt J)^-1 (w + dt c)`` with ``c = w'(w = 0)``, i.e.
  ``w+ = (I + dt Gamma Z^T Z)^-1 (w + dt Gamma (Z^T y - phi s))``.  The matrix has
  eigenvalues in (0, 1] for any Z^T Z >= 0, so the step is contractive for every dt Gamma
  lambda_max and keeps the fixed point ``Z^T Z w = Z^T y - phi s`` of the continuous law.
  The inverse changes only when the stack does: it is the step's input ``cl_M``, computed
  on stack events (``ControllerSymbols.cl_matrix_function``).
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import get_args

import casadi as ca
import numpy as np

from clgp_casadi.choices import CLStep
from clgp_casadi.errors import ClgpError, positive_scalar


def cl_update(phi: ca.SX, s: ca.SX, w: ca.SX, ZtZ: ca.SX, Zty: ca.SX, gamma: float) -> ca.SX:
    """w' = -Gamma (phi s + Z^T Z w - Z^T y),  s = b^T P e,  Gamma = gamma I.

    Parameters
    ----------
    phi : SX
        phi(x), m x 1 (m x channels for a multi-input plant).
    s : SX
        b^T P e (one per channel).
    w : SX
        The estimate, m x 1.
    ZtZ, Zty : SX
        The history stack's Z^T Z (m x m) and Z^T y (m), y_j = a_j the recorded free
        accelerations: ``Z^T Z w - Z^T y = sum_j phi_j (w^T phi_j - y_j)``.
    gamma : float
        Gamma = gamma I.

    Returns
    -------
    SX
        w', m x 1.
    """
    tracking = phi * s if s.is_scalar() else ca.mtimes(phi, s)  # channels: sum_i phi_i s_i
    return -gamma * (tracking + ZtZ @ w - Zty)


#: Discretization of the CL update over one sample (see the module docstring).
CL_STEPS: tuple[str, ...] = get_args(CLStep)
#: The explicit step is stable while dt Gamma lambda_max(Z^T Z) is below this bound.
EXPLICIT_STABILITY_BOUND = 2.0


def _stack_jacobian(w_dot: ca.SX, w: ca.SX) -> ca.SX:
    """J = dw'/dw (= -Gamma Z^T Z): the linear part of the law in w."""
    return ca.jacobian(w_dot, w)


def cl_step_matrix(w_dot: ca.SX, w: ca.SX, dt: float, method: CLStep) -> ca.SX:
    """The step's stack matrix ``cl_M``, an expression of Z^T Z only.

    implicit: ``cl_M = (I - dt J)^-1 = (I + dt Gamma Z^T Z)^-1``; explicit: ``cl_M = J =
    -Gamma Z^T Z``.  J is the symbolic Jacobian of the law, so both follow from ``w_dot``
    (docs/theory.md, "Discretizing the CL update").

    Parameters
    ----------
    w_dot : SX
        The continuous CL law w' (m x 1), e.g. from :func:`cl_update`.
    w : SX
        The symbolic weight estimate w (m x 1) that ``w_dot`` depends on.
    dt : float
        Sample time [s].
    method : {"implicit", "explicit"}
        The discretization (see :data:`CL_STEPS`); anything other than ``"implicit"`` gives
        the explicit matrix J.

    Returns
    -------
    SX
        ``cl_M`` (m x m): ``(I - dt J)^-1`` for implicit, ``J`` for explicit.

    Raises
    ------
    ValueError
        If J = dw'/dw still depends on w (the law is not affine in w).
    """
    J = _stack_jacobian(w_dot, w)
    if ca.depends_on(J, w):
        raise ValueError("the CL law must be affine in w for its discretization")
    if method == "implicit":
        return ca.inv(ca.SX.eye(w.numel()) - dt * J)
    return J


def cl_step(w_dot: ca.SX, w: ca.SX, cl_M: ca.SX, dt: float, method: CLStep) -> ca.SX:
    """One sample of the CL law, ``w_k -> w_k+1``, with ``cl_M`` from :func:`cl_step_matrix`.

    implicit: ``w+ = cl_M (w + dt c)``, c = w'(w = 0) (backward Euler on J w);
    explicit: ``w+ = w + dt (cl_M w + c)`` (= w + dt w', the paper's Euler step).
    Both cost one m x m matrix-vector product per sample.

    Parameters
    ----------
    w_dot : SX
        The continuous CL law w' (m x 1), affine in ``w``.
    w : SX
        The symbolic weight estimate w_k (m x 1).
    cl_M : SX
        The stack matrix (m x m) from :func:`cl_step_matrix` for the same ``method``.
    dt : float
        Sample time [s].
    method : {"implicit", "explicit"}
        The discretization (see :data:`CL_STEPS`).

    Returns
    -------
    SX
        w_k+1 (m x 1).

    Raises
    ------
    ClgpError
        If ``method`` is neither ``"implicit"`` nor ``"explicit"``.
    """
    c = ca.substitute(w_dot, w, ca.SX.zeros(w.numel()))
    if method == "implicit":
        return ca.mtimes(cl_M, w + dt * c)
    if method == "explicit":
        return w + dt * (ca.mtimes(cl_M, w) + c)
    raise ClgpError("cl_step", f"must be one of {', '.join(CL_STEPS)}, got {method!r}")


def explicit_step_number(dt: float, gamma: float, lambda_max: float) -> float:
    """dt Gamma lambda_max(Z^T Z): the explicit step is stable below 2.

    Parameters
    ----------
    dt : float
        Sample time [s].
    gamma : float
        The CL gain, Gamma = gamma I.
    lambda_max : float
        lambda_max(Z^T Z) of the history stack.

    Returns
    -------
    float
        ``dt * gamma * lambda_max``; the explicit Euler step is stable while it is below
        :data:`EXPLICIT_STABILITY_BOUND` (= 2).
    """
    return float(dt * gamma * lambda_max)


@dataclass(frozen=True)
class StackSettings:
    """History-stack recording (Chowdhary & Johnson's singular-value maximizing rule).

    capacity : p, the number of stored points (default 100; 10 leaves ~25 % error at 10 s).
    eps_rec : novelty threshold on ``||phi - phi_last||^2 / ||phi||`` (default 1e-4).
    """

    capacity: int = 100
    eps_rec: float = 1e-4

    def __post_init__(self) -> None:
        if isinstance(self.capacity, bool) or not isinstance(self.capacity, (int, np.integer)) or self.capacity < 1:
            raise ClgpError("stack capacity", f"must be an integer >= 1, got {self.capacity!r}")
        positive_scalar("eps_rec", self.eps_rec, allow_zero=True)


def stack_summary(Z: np.ndarray, recorded: int, replaced: int, gamma: float) -> dict[str, float | int]:
    """The history stack's summary from its points Z (p x m, one phi_j per row).

    ``lambda_min`` is lambda_min(Z^T Z) clipped at 0, ``rank`` the numerical rank of Z,
    ``time_constant_s`` = 1 / (gamma lambda_min) (inf while lambda_min <= 0): the expected
    parameter time constant of docs/theory.md section 4.

    Parameters
    ----------
    Z : numpy.ndarray
        The stored regressors, p x m (p may be 0).
    recorded, replaced : int
        How many points were recorded and how many of those replaced a stored one.
    gamma : float
        The CL gain Gamma_W (Gamma = gamma I).

    Returns
    -------
    dict of str to float or int
        Keys ``size``, ``rank``, ``lambda_min``, ``time_constant_s``, ``recorded``, ``replaced``.
    """
    Z = np.asarray(Z, dtype=float)
    size = int(Z.shape[0])
    lam = float(max(np.linalg.eigvalsh(Z.T @ Z)[0], 0.0)) if size else 0.0
    return {"size": size, "rank": int(np.linalg.matrix_rank(Z)) if size else 0, "lambda_min": lam,
            "time_constant_s": 1.0 / (gamma * lam) if lam > 0 else float("inf"),
            "recorded": int(recorded), "replaced": int(replaced)}
