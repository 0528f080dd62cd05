"""Oracle: the history stack in numpy, an independent twin of the runtime's ``clgp_stack.c``.

Kept in the tests only (the package runs the C stack); the same rule -- novelty test,
append, the replacement that most raises lambda_min(Z^T Z) with the exact Schur pre-test --
written with numpy/scipy, so each C routine is checked against it. A sample is a regressor
phi (m) with a target y, or, with ``nu`` channels, a matrix Phi (nu x m) with targets y (nu):
its rows are stacked into Z (docs/theory.md, "Multi-input plants").
"""
from __future__ import annotations

import numpy as np
import scipy.linalg as sla

from clgp_casadi.concurrent_learning import StackSettings


class HistoryStack:
    """Recorded (phi_j, y_j) pairs, kept to maximize lambda_min(Z^T Z).

    A point is a candidate when ``||phi - phi_last||^2 / ||phi|| >= eps_rec`` (phi_last:
    the last recorded point).  While there is room it is appended; when full it replaces
    the stored point whose replacement most increases lambda_min(sum_j phi_j phi_j^T),
    if any does.  ``ZtZ`` and ``Zty`` are kept current for :func:`cl_update`.
    """

    def __init__(self, m: int, settings: StackSettings = StackSettings(), nu: int = 1) -> None:
        self.settings = settings
        self.m, self.nu = m, nu
        self.Z = np.zeros((settings.capacity * nu, m))  # sample j's rows from row j nu
        self.y = np.zeros(settings.capacity * nu)
        self.size = 0
        self.ZtZ = np.zeros((m, m))
        self.Zty = np.zeros(m)
        self.phi_last: np.ndarray | None = None
        self.recorded = 0
        self.replaced = 0
        self._eig_cache: tuple[float, float] | None = None

    def novelty(self, phi: np.ndarray) -> float:
        """||phi - phi_last||^2 / ||phi|| (inf for the first point).

        Parameters
        ----------
        phi : ndarray
            The candidate regressor phi(x), shape (m,).

        Returns
        -------
        float
            ``||phi - phi_last||^2 / ||phi||``; ``inf`` when nothing has been recorded yet and
            ``0.0`` when ``||phi|| = 0``.
        """
        if self.phi_last is None:
            return float("inf")
        phi = np.ravel(phi)
        norm = float(np.linalg.norm(phi))  # Frobenius for a matrix sample
        if norm == 0.0:
            return 0.0
        d = phi - self.phi_last
        return float(d @ d) / norm

    def consider(self, phi: np.ndarray, y: float) -> bool:
        """Record (phi, y) if novel and useful; return whether the stack changed.

        The point is a candidate when :meth:`novelty` >= ``eps_rec``; it is appended while the
        stack has room, otherwise it replaces the stored point whose replacement most increases
        lambda_min(Z^T Z) (none if no replacement does).  ``ZtZ``, ``Zty`` and the counters are
        updated when it is recorded.

        Parameters
        ----------
        phi : ndarray
            The regressor phi(x_j), shape (m,).
        y : float
            Its target y_j = x_n'(t_j) - u(t_j), the recorded free acceleration.

        Returns
        -------
        bool
            True if (phi, y) was appended or replaced a stored point.
        """
        if self.novelty(phi) < self.settings.eps_rec:
            return False
        p, nu = self.settings.capacity, self.nu
        rows, ys = np.reshape(phi, (nu, self.m)), np.reshape(y, (nu,))
        if self.size < p:
            j = self.size
            self.size += 1
        else:
            jr = self._best_replacement(rows)
            if jr is None:
                return False
            j = jr
            self.replaced += 1
        self.Z[j * nu:(j + 1) * nu] = rows
        self.y[j * nu:(j + 1) * nu] = ys
        self.phi_last = np.array(rows, dtype=float).ravel()
        self.recorded += 1
        Z = self.Z[: self.size * nu]
        self.ZtZ = Z.T @ Z
        self.Zty = Z.T @ self.y[: self.size * nu]
        self._eig_cache = None
        return True

    def _best_replacement(self, phi: np.ndarray) -> int | None:
        """The eligible index j whose replacement by phi scores best, or None.

        The runtime's rule (``clgp_stack.c``): with B = Z^T Z + phi phi^T and the floor
        delta = 64 m eps (lambda_max(Z^T Z) + ||phi||^2), a Gram matrix scores (numerical
        rank r, smallest eigenvalue above delta); a score beats another by a higher rank, or
        at equal rank by more than delta. Candidates that beat the current stack are
        eligible; the best of them wins, ties (in index order) to the lower index. At full
        rank the exact Schur pre-test (``M = B - (lambda_min + delta) I > 0`` and
        ``z_j^T M^-1 z_j < 1``) rules candidates out first.
        """
        m, nu = self.m, self.nu
        rows = np.reshape(phi, (nu, m))
        base = self.ZtZ + rows.T @ rows
        lam = np.linalg.eigvalsh(self.ZtZ) if self.size else np.zeros(m)
        floor = 64.0 * m * np.finfo(float).eps * (max(float(lam[-1]), 0.0) + float(np.sum(rows * rows)))

        def score(ev: np.ndarray) -> tuple[int, float]:
            above = np.sort(ev[ev > floor])
            return int(above.size), float(above[0]) if above.size else 0.0

        def beats(a: tuple[int, float], b: tuple[int, float]) -> bool:
            return a[0] > b[0] or (a[0] == b[0] and a[1] > b[1] + floor)

        current = score(lam)
        candidates = range(self.settings.capacity)
        if current[0] == m:
            tau = current[1] + floor
            L, info = sla.lapack.dpotrf(base - tau * np.eye(m), lower=1)
            if info != 0:
                return None  # M is not positive definite: no replacement can beat tau
            V, _ = sla.lapack.dtrtrs(L, self.Z.T, lower=1)
            # replacing sample j can beat tau only if I - Z_j M^-1 Z_j^T > 0 (Schur complement):
            # lambda_max of Q_j = (L^-1 Z_j^T)^T (L^-1 Z_j^T) below 1 (one channel: z_j^T M^-1 z_j)
            q = [float(np.linalg.eigvalsh(V[:, j * nu:(j + 1) * nu].T @ V[:, j * nu:(j + 1) * nu])[-1])
                 for j in candidates]
            candidates = [j for j in candidates if q[j] < 1.0 + 1e-9]
        best: tuple[int, float] | None = None
        jbest = -1
        for j in candidates:
            Zj = self.Z[j * nu:(j + 1) * nu]
            s = score(np.linalg.eigvalsh(base - Zj.T @ Zj))
            if not beats(s, current):
                continue
            if best is None or beats(s, best):
                best, jbest = s, j
        return jbest if best is not None else None

    def _lambda_min_cached(self) -> float:
        return self.eigen_extremes()[0]

    def eigen_extremes(self) -> tuple[float, float]:
        """(lambda_min, lambda_max) of Z^T Z, cached until the stack changes."""
        if self._eig_cache is None:
            if self.size == 0:
                self._eig_cache = (0.0, 0.0)
            else:
                lam = np.linalg.eigvalsh(self.ZtZ)
                self._eig_cache = (float(max(lam[0], 0.0)), float(lam[-1]))
        return self._eig_cache

    def lambda_min(self) -> float:
        """lambda_min(Z^T Z) (0 while rank-deficient)."""
        return self.eigen_extremes()[0]

    def rank(self) -> int:
        """Numerical rank of Z (the rank condition needs rank = m)."""
        if self.size == 0:
            return 0
        return int(np.linalg.matrix_rank(self.Z[: self.size * self.nu]))

    def time_constant(self, gamma: float) -> float:
        """Expected parameter time constant 1 / (Gamma_W lambda_min) in seconds (inf if rank-deficient).

        Parameters
        ----------
        gamma : float
            The CL gain Gamma_W (Gamma = gamma I).

        Returns
        -------
        float
            ``1 / (gamma * lambda_min(Z^T Z))`` [s], or ``inf`` while lambda_min <= 0.
        """
        lam = self.lambda_min()
        return float("inf") if lam <= 0 else 1.0 / (gamma * lam)

    def summary(self, gamma: float) -> dict[str, float | int]:
        """Size, rank, lambda_min(Z^T Z), expected time constant, recordings and replacements.

        Parameters
        ----------
        gamma : float
            The CL gain used for the time constant (see :meth:`time_constant`).

        Returns
        -------
        dict of str to float or int
            Keys ``size``, ``rank``, ``lambda_min``, ``time_constant_s``, ``recorded`` and
            ``replaced``.
        """
        return {"size": self.size, "rank": self.rank(), "lambda_min": self.lambda_min(),
                "time_constant_s": self.time_constant(gamma), "recorded": self.recorded,
                "replaced": self.replaced}
