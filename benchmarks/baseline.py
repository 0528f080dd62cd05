"""A straightforward implementation of the paper preset, the baseline of the whole-job benchmark.

Written the way one would without CasADi: the control law as numpy code evaluated once per
sample, the plant integrated by a Python RK4 loop, the history stack in numpy, and the GP
with scikit-learn's ``GaussianProcessRegressor``. It runs the same schedule as
``clgp_casadi.simulate`` (docs/theory.md sections 1-7), so its table must match
``clgp reproduce`` within the tolerance of the two GP optimizers:

* sample k (period dt = 1 ms, zero-order hold): u_k from x_k, w_k, the robust gain m_k and
  the GP mean mu(x_k); the plant ``x' = A x + b (u + w*^T phi(x) + d)`` is integrated over
  [t_k, t_k + dt] with one RK4 step; ``w_{k+1} = w_k + dt * learn * w'`` (explicit Euler);
* the robust gain of sample k+1 is ``m_{k+1} = (1 + rho) |a_k - w_k^T phi(x_k) - mu(x_k)|``
  with ``a_k = w*^T phi(x_k) + d(x_k, t_k)`` the measured free acceleration (one sample old);
* history stack (0 <= t < 10 s): a point is a candidate when
  ``||phi - phi_last||^2 / ||phi|| >= eps_rec``; appended while there is room, otherwise it
  replaces the stored point whose replacement most increases lambda_min(Z^T Z), if any does;
* GP: data ``(x_k, a_k - w_k^T phi(x_k))`` every 0.1 s from 10 s; at 20 s a hyperparameter
  fit on the last 100 points, then a refit every 1 s on the sliding window; each point that
  enters the window between refits is taken with fixed hyperparameters (here a scikit-learn
  fit with ``optimizer=None``, i.e. an O(N^3) refactorization). New GP parameters take effect
  at the next sample, as in the package.

Nothing here imports ``clgp_casadi``: it is an independent reference.
"""
from __future__ import annotations

import time
import warnings
from typing import Any

import numpy as np
import scipy.linalg

# ---------------------------------------------------------------- the paper preset
W_STAR = np.array([1.0, -1.0, 0.5])
W_WRONG = W_STAR * np.array([0.5, 1.3, 1.5])  # the paper's "converged to wrong values"
GAINS = np.array([20.0, 20.0])
GAMMA, RHO = 3.0, 0.01
AMPLITUDE = 0.5
T, DT = 30.0, 1e-3
LEARNING_END, DISTURBANCE_START = 10.0, 10.0
STACK_CAPACITY, EPS_REC = 100, 1e-4
GP_DATA_START, GP_PERIOD, GP_START, GP_WINDOW, GP_REFIT = 10.0, 0.1, 20.0, 100, 1.0

#: case -> (learning, disturbance, gp, robust)
CASES = {
    "a": (False, False, False, False),
    "b": (True, False, False, False),
    "c": (True, True, False, False),
    "d": (False, True, True, True),
    "e": (True, True, True, True),
}


def phi(x: np.ndarray) -> np.ndarray:
    """Regressor of Chowdhary & Johnson's plant: [sin x1, |x2| x1, exp(x1 x2)]."""
    return np.array([np.sin(x[0]), np.abs(x[1]) * x[0], np.exp(x[0] * x[1])])


def disturbance(x: np.ndarray, t: float) -> float:
    """d = cos(x1) + x2 (from 10 s in cases c, d, e)."""
    return float(np.cos(x[0]) + x[1])


def plant_rhs(x: np.ndarray, u: float, t: float, d_on: float) -> np.ndarray:
    """x1' = x2, x2' = u + w*^T phi(x) + d_on d(x, t)."""
    return np.array([x[1], u + W_STAR @ phi(x) + d_on * disturbance(x, t)])


def reference(t: float) -> tuple[np.ndarray, float]:
    """x_ref = [r, r'] and u_ref = r'' for r = 0.5 sin t."""
    return np.array([AMPLITUDE * np.sin(t), AMPLITUDE * np.cos(t)]), -AMPLITUDE * np.sin(t)


def lyapunov_P(k: np.ndarray) -> np.ndarray:
    """P of (A - b k)^T P + P (A - b k) + I + k^T k = 0 (scipy's Bartels-Stewart)."""
    A = np.array([[0.0, 1.0], [0.0, 0.0]])
    b = np.array([[0.0], [1.0]])
    A_cl = A - b @ k[None, :]
    S = np.eye(2) + np.outer(k, k)
    P = scipy.linalg.solve_continuous_lyapunov(A_cl.T, -S)
    return 0.5 * (P + P.T)


class Stack:
    """History stack with the singular-value maximizing replacement rule."""

    def __init__(self, m: int) -> None:
        self.Z = np.zeros((STACK_CAPACITY, m))
        self.y = np.zeros(STACK_CAPACITY)
        self.size = 0
        self.ZtZ = np.zeros((m, m))
        self.Zty = np.zeros(m)
        self.phi_last: np.ndarray | None = None

    def lambda_min(self) -> float:
        return 0.0 if self.size == 0 else max(float(np.linalg.eigvalsh(self.ZtZ)[0]), 0.0)

    def consider(self, p: np.ndarray, y: float) -> None:
        if self.phi_last is not None:
            norm = float(np.linalg.norm(p))
            d = p - self.phi_last
            if norm == 0.0 or float(d @ d) / norm < EPS_REC:
                return
        if self.size < STACK_CAPACITY:
            j = self.size
            self.size += 1
        else:
            cand = (self.ZtZ + np.outer(p, p))[None] - self.Z[:, :, None] * self.Z[:, None, :]
            lam = np.linalg.eigvalsh(cand)[:, 0]
            j = int(np.argmax(lam))
            if not lam[j] > self.lambda_min() * (1 + 1e-12):
                return
        self.Z[j], self.y[j] = p, y
        self.phi_last = p.copy()
        Z = self.Z[:self.size]
        self.ZtZ, self.Zty = Z.T @ Z, Z.T @ self.y[:self.size]


class SklearnOnlineGP:
    """The online GP schedule with scikit-learn: ConstantKernel * RBF(ARD) + WhiteKernel.

    Initial hyperparameters as the package's (ell = std of each input column,
    sf2 = mean(y^2), sn2 = 1e-2 sf2, clipped into the bounds), the same bounds
    (ell, sf2 in [1e-5, 1e5], sn2 in [1e-8, 1e5]) and ``alpha = 1e-10`` (the package's jitter).
    """

    def __init__(self) -> None:
        self.X: list[np.ndarray] = []
        self.y: list[float] = []
        self.model: Any = None
        self.fits = 0
        self.updates = 0
        self.fit_time_s = 0.0

    def _kernel(self, X: np.ndarray, y: np.ndarray) -> Any:
        from sklearn.gaussian_process.kernels import RBF, ConstantKernel, WhiteKernel

        std = X.std(axis=0)
        ell = np.clip(np.where(std > 0, std, 1.0), 1e-5, 1e5)
        sf2 = float(np.clip(np.mean(y ** 2) or 1.0, 1e-5, 1e5))
        return (ConstantKernel(sf2, (1e-5, 1e5)) * RBF(ell, (1e-5, 1e5))
                + WhiteKernel(float(np.clip(1e-2 * sf2, 1e-8, 1e5)), (1e-8, 1e5)))

    def add(self, x: np.ndarray, y: float) -> bool:
        self.X.append(x.copy())
        self.y.append(y)
        if len(self.y) > GP_WINDOW:
            del self.X[0], self.y[0]
        self.updates += 1
        if self.model is None:
            return False
        self._fit(fixed=True)
        return True

    def refit(self) -> None:
        self._fit(fixed=False)
        self.fits += 1

    def _fit(self, fixed: bool) -> None:
        from sklearn.gaussian_process import GaussianProcessRegressor

        X, y = np.array(self.X), np.array(self.y)
        t0 = time.perf_counter()
        if fixed:
            gpr = GaussianProcessRegressor(self.model.kernel_, alpha=1e-10, optimizer=None)
        else:
            gpr = GaussianProcessRegressor(self._kernel(X, y), alpha=1e-10, n_restarts_optimizer=0)
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")  # hyperparameters at a bound (noise-free data)
            gpr.fit(X, y)
        self.model = gpr
        if not fixed:
            self.fit_time_s += time.perf_counter() - t0

    def mean(self, x: np.ndarray) -> float:
        return float(self.model.predict(x[None, :])[0])


def simulate_case(case: str) -> dict[str, Any]:
    """One paper case; returns the metrics used by ``clgp_casadi.reproduce.format_table``."""
    learning, dist_on, use_gp, robust = CASES[case]
    wall0 = time.perf_counter()
    K = int(round(T / DT))
    P = lyapunov_P(GAINS)
    Pb = P[:, 1]
    k_learn = int(round(LEARNING_END / DT)) if learning else 0
    k_dist = int(round(DISTURBANCE_START / DT)) if dist_on else K + 1
    k_data, every = int(round(GP_DATA_START / DT)), int(round(GP_PERIOD / DT))
    k_comp, refit_every = int(round(GP_START / DT)), int(round(GP_REFIT / DT))
    x = np.zeros(2)
    w = np.zeros(3) if learning else W_WRONG.copy()
    X = np.zeros((K + 1, 2))
    W = np.zeros((K + 1, 3))
    W[0] = w
    U_GP = np.zeros(K)
    U_ROB = np.zeros(K)
    stack = Stack(3)
    gp = SklearnOnlineGP() if use_gp else None
    gp_active = False
    m_rob = 0.0
    d_scale = 0.0
    for k in range(K):
        t = k * DT
        if k == k_dist:
            d_scale = 1.0
        x_ref, u_ref = reference(t)
        e = x_ref - x
        p = phi(x)
        s = float(Pb @ e)
        u_gp = gp.mean(x) if gp_active else 0.0
        u_rob = -m_rob * np.sign(s)
        w_phi = float(w @ p)
        u = -w_phi + float(GAINS @ e) + u_ref - u_gp - u_rob
        a = float(W_STAR @ p) + d_scale * disturbance(x, t)  # measured free acceleration
        # plant: one RK4 step with u held
        k1 = plant_rhs(x, u, t, d_scale)
        k2 = plant_rhs(x + DT / 2 * k1, u, t + DT / 2, d_scale)
        k3 = plant_rhs(x + DT / 2 * k2, u, t + DT / 2, d_scale)
        k4 = plant_rhs(x + DT * k3, u, t + DT, d_scale)
        x_next = x + DT / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
        if k < k_learn:
            w_next = w - DT * GAMMA * (p * s + stack.ZtZ @ w - stack.Zty)
            stack.consider(p, a)
        else:
            w_next = w
        m_rob = (1 + RHO) * abs(a - w_phi - u_gp) if robust else 0.0
        U_GP[k], U_ROB[k] = u_gp, u_rob
        if gp is not None:
            if k >= k_data and (k - k_data) % every == 0:
                gp.add(x, a - w_phi)
            if k + 1 >= k_comp and (k + 1 - k_comp) % refit_every == 0:
                gp.refit()
                gp_active = True
        x, w = x_next, w_next
        X[k + 1], W[k + 1] = x, w
    wall = time.perf_counter() - wall0
    return _metrics(case, X, W, U_GP, U_ROB, k_learn, wall, gp)


def _metrics(case: str, X: np.ndarray, W: np.ndarray, U_GP: np.ndarray, U_ROB: np.ndarray,
             k_learn: int, wall: float, gp: SklearnOnlineGP | None) -> dict[str, Any]:
    K = U_GP.size
    t = np.arange(K + 1) * DT
    x_ref1 = AMPLITUDE * np.sin(t)
    track = 100.0 * np.abs(x_ref1 - X[:, 0]) / np.max(np.abs(x_ref1))
    phases = {}
    for a, b in ((0.0, 10.0), (10.0, 20.0), (20.0, 30.0)):
        sel = (t >= a - 1e-12) & ((t < b - 1e-12) if b < T else (t <= b + 1e-12))
        phases[f"{a:g}-{b:g}"] = float(np.mean(track[sel]))
    last = t[:-1] >= GP_START - 1e-12
    return {
        "case": case,
        "avg_tracking_error_pct": float(np.mean(track)),
        "phase_tracking_error_pct": phases,
        "w_final": W[-1].tolist(), "w_true": W_STAR.tolist(),
        "param_error_pct_end_of_learning":
            100.0 * float(np.linalg.norm(W[k_learn] - W_STAR) / np.linalg.norm(W_STAR)),
        "mean_abs_u_gp_last_phase": float(np.mean(np.abs(U_GP[last]))),
        "mean_abs_u_rob_last_phase": float(np.mean(np.abs(U_ROB[last]))),
        "wall_s": wall,
        "gp": None if gp is None else {"fits": gp.fits, "window_updates": gp.updates,
                                       "fit_time_s": gp.fit_time_s},
    }


def run_cases(cases: str = "abcde") -> dict[str, dict[str, Any]]:
    """All cases in order; ``{case: metrics}``."""
    return {c: simulate_case(c) for c in cases}


if __name__ == "__main__":  # the baseline as a whole process (benchmarks.process_bench)
    from threadpoolctl import threadpool_limits

    with threadpool_limits(limits=1, user_api="blas"):
        for case, metrics in run_cases().items():
            print(case, f"{metrics['avg_tracking_error_pct']:.3f} %")
