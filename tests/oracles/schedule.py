"""Oracle: the paper's online GP schedule in Python over the oracle window (tests only)."""
from __future__ import annotations

import time
from typing import Any

import numpy as np

from clgp_casadi.errors import ClgpError
from clgp_casadi.gp.schedule import GPSchedule

from .window import GPWindow


class OnlineGP:
    """Runs the schedule inside the simulation loop; keeps fixed-size mean parameters."""

    def __init__(self, schedule: GPSchedule, n: int, dt: float) -> None:
        self.schedule, self.n, self.dt = schedule, n, dt
        self._k_data = int(round(schedule.data_start / dt))
        self._every = max(int(round(schedule.sample_period / dt)), 1)
        self._k_comp = int(round(schedule.compensate_start / dt))
        self._refit_every = max(int(round(schedule.refit_period / dt)), 1)
        self.window = GPWindow(schedule.window, schedule.fit)
        self.fits = 0
        self.updates = 0
        self.fit_time_s = 0.0
        self.update_time_s = 0.0

    def on_sample(self, k: int, x: np.ndarray, y: float) -> bool:
        """Handle the end of step k (state x_k, target y_k); True if the mean parameters changed.

        From ``data_start`` on, every ``sample_period`` the point is added to the window (an
        O(N^2) factor update once fitted); at the steps k + 1 that fall on the refit grid from
        ``compensate_start`` on (every ``refit_period``), the hyperparameters are re-optimized.

        Parameters
        ----------
        k : int
            Step index (t_k = k dt).
        x : ndarray
            GP input x_k, shape (n,).
        y : float
            Target y_k.

        Returns
        -------
        bool
            True if the window's mean parameters (alpha, X, hyperparameters) changed: a point
            was added after the first fit, or a refit ran.

        Raises
        ------
        ClgpError
            If a refit is due while the window holds fewer than 2 points, or if ``x``/``y``
            are not finite or ``x`` has the wrong size.
        """
        changed = False
        if k >= self._k_data and (k - self._k_data) % self._every == 0:
            t0 = time.perf_counter()
            self.window.add(x, y)  # O(N^2) update once fitted; stored only before the first fit
            self.update_time_s += time.perf_counter() - t0
            self.updates += 1
            changed = self.fits > 0
        nxt = k + 1
        if nxt >= self._k_comp and (nxt - self._k_comp) % self._refit_every == 0:
            if self.window.size < 2:
                raise ClgpError("gp window", f"has {self.window.size} points at t = {nxt * self.dt:g} s; "
                                "the fit needs >= 2 (is data_start before compensate_start?)")
            t0 = time.perf_counter()
            self.window.refit()
            self.fit_time_s += time.perf_counter() - t0
            self.fits += 1
            changed = True
        return changed

    def mean_parameters(self) -> tuple[np.ndarray, np.ndarray, np.ndarray, float]:
        """(X_gp flattened column-major, alpha, ell, sf2) padded to the window size."""
        X, alpha, ell, sf2 = self.window.mean_parameters(self.schedule.window)
        return np.asarray(X).ravel(order="F"), np.asarray(alpha), np.asarray(ell), float(sf2)

    def summary(self) -> dict[str, Any]:
        """Fit and update counts and times, final window size and hyperparameters."""
        hyper = self.window.hyperparameters
        return {"fits": self.fits, "window_updates": self.updates, "fit_time_s": self.fit_time_s,
                "update_time_s": self.update_time_s, "window_size": self.window.size,
                "hyperparameters": None if hyper is None else
                {"ell": hyper[0].tolist(), "sf2": float(hyper[1]), "sn2": float(hyper[2])}}
