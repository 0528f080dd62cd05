"""gymnasium's ``Pendulum-v1`` driven by :class:`clgp_casadi.Controller` (physics no one here wrote).

The plant file a user would write from gymnasium's source (``classic_control/pendulum.py``):

    theta'' = (3 g / (2 l)) sin(theta) + 3 / (m l^2) u,    g = 10, m = l = 1 in the env

with theta = 0 upright, so w* = 3 g / (2 l) = 15 is the one unknown weight (``w_true=None``:
the controller is never told) and the input gain 3 / (m l^2) = 3 is known. The env integrates
with its own semi-implicit Euler (theta'_k+1 = theta'_k + dt theta''_k, clipped to 8 rad/s;
theta_k+1 = theta_k + dt theta'_k+1) and clips the torque to 2; it runs here at the
controller's dt (``env.unwrapped.dt``), the torque limit is known (``u_max = 2``) and
theta'' is not measured (``accel="estimated"``: observer + integral CL). The controller sees
only the observation [cos theta, sin theta, theta'].

    python examples/gym_pendulum.py        # case e, 30 s; prints w and the tracking per phase
"""
from __future__ import annotations

import math
import sys
from typing import Any

import casadi as ca
import numpy as np

from clgp_casadi import Controller, Plant, SimulationSettings
from clgp_casadi.actuator import ActuatorSettings
from clgp_casadi.reference import Reference
from clgp_casadi.sensing import SensorSettings

G, M, L = 10.0, 1.0, 1.0  # gymnasium's defaults (Pendulum-v1, g=10.0)
W_STAR = 3 * G / (2 * L)
AMPLITUDE = 0.2
SETTINGS = SimulationSettings(T=30.0, dt=1e-3, sensors=SensorSettings(accel="estimated"),
                              actuator=ActuatorSettings(u_max=2.0))


def make_plant(w_true: list[float] | None = None) -> Plant:
    """The pendulum as the user models it; ``w_true=None`` for the env (unknown gravity)."""
    return Plant(name="gym_pendulum", order=2, regressor=lambda x: [ca.sin(x[0])], w_true=w_true,
                 input_gain=3.0 / (M * L**2), description="gymnasium Pendulum-v1, theta = 0 upright")


def reference() -> Reference:
    """r(t) = 0.2 sin t."""
    return Reference(lambda t: AMPLITUDE * ca.sin(t), label="0.2 sin t")


def run(case: str = "e", settings: SimulationSettings = SETTINGS, seed: int = 0) -> dict[str, Any]:
    """Run ``Pendulum-v1`` for ``settings.T`` with the controller in the loop.

    Returns the times t_k, theta_k, theta'_k, the commands, the weights w_k and the
    controller (for its stack and GP summaries).
    """
    import gymnasium as gym

    env = gym.make("Pendulum-v1", g=G, max_episode_steps=None)
    env.unwrapped.dt = settings.dt  # the env's own integrator, at the controller's rate
    env.reset(seed=seed)
    env.unwrapped.state = np.array([0.0, 0.0])  # start upright and at rest, as simulate does
    obs = np.array([1.0, 0.0, 0.0])
    ctrl = Controller(make_plant(), case, settings=settings, reference=reference())
    K = settings.steps()
    t = np.arange(K + 1) * settings.dt
    th, U, W = np.zeros((K + 1, 2)), np.zeros(K), np.zeros((K + 1, 1))
    for k in range(K):
        th[k] = (math.atan2(obs[1], obs[0]), obs[2])
        W[k] = ctrl.w
        U[k] = ctrl.step(t[k], th[k])
        obs, *_ = env.step(np.array([U[k]], dtype=np.float32))
    th[K], W[K] = (math.atan2(obs[1], obs[0]), obs[2]), ctrl.w
    env.close()
    return {"t": t, "x": th, "u": U, "w": W, "controller": ctrl}


def phase_errors(t: np.ndarray, y: np.ndarray, r: np.ndarray, edges: tuple[float, ...] = (0, 10, 20, 30)) -> list:
    """Mean |y - r| per phase in % of max |r| (the ``phase_tracking_error_pct`` of simulate)."""
    amp = float(np.max(np.abs(r))) or 1.0
    err = 100.0 * np.abs(y - r) / amp
    out = []
    for i, (a, b) in enumerate(zip(edges[:-1], edges[1:])):
        sel = (t >= a - 1e-12) & ((t < b - 1e-12) if i < len(edges) - 2 else (t <= b + 1e-12))
        out.append(float(np.mean(err[sel])))
    return out


def figure(path: str) -> None:
    """``path``: Pendulum-v1 in the loop beside ``simulate`` of the same model (w* = 15 given)."""
    import warnings

    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from clgp_casadi import simulate

    gym_run = run("e")
    with warnings.catch_warnings():  # simulate's learning diagnostics are not this figure's subject
        warnings.simplefilter("ignore")
        sim = simulate(make_plant([W_STAR]), "e", settings=SETTINGS, reference=reference())
    fig, axs = plt.subplots(1, 2, figsize=(10, 3.4))
    for t, th, w, label in ((gym_run["t"], gym_run["x"][:, 0], gym_run["w"][:, 0], "gymnasium Pendulum-v1"),
                            (sim.t, sim.x[:, 0], sim.w[:, 0], "simulate (same model)")):
        axs[0].plot(t, 100 * np.abs(th - AMPLITUDE * np.sin(t)) / AMPLITUDE, lw=0.8, label=label)
        axs[1].plot(t, w, lw=1.0, label=label)
    axs[0].set(yscale="log", xlabel="t [s]", ylabel="|theta - r| [% of 0.2]", ylim=(1e-4, 1e3))
    axs[1].axhline(W_STAR, color="k", ls=":", lw=1)
    axs[1].set(xlabel="t [s]", ylabel="w (gravity weight)")
    axs[0].legend(fontsize=8)
    fig.suptitle("case e, accel estimated, |u| <= 2: the controller in gymnasium's loop and in simulate")
    fig.tight_layout()
    fig.savefig(path, dpi=110)


def main(argv: list[str] | None = None) -> dict[str, Any]:
    out = run(*(argv or []))
    t, th = out["t"], out["x"]
    ph = phase_errors(t, th[:, 0], AMPLITUDE * np.sin(t))
    w = float(out["w"][-1, 0])
    print(f"Pendulum-v1, case e: w = {w:.4f} (3g/(2l) = {W_STAR:g}, {100 * abs(w / W_STAR - 1):.3f} % off)")
    print("tracking per phase (% of 0.2): " + ", ".join(f"{p:.3f}" for p in ph))
    return {"w": w, "phases": ph, **out}


if __name__ == "__main__":
    main(sys.argv[1:])
