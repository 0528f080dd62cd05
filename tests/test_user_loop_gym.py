"""Plants no one here wrote: gymnasium's Pendulum-v1 and MuJoCo's InvertedPendulum-v5 in the loop.

The physics are the packages' own (gymnasium's semi-implicit Euler with its speed and torque
clipping; MuJoCo's integrator, joint damping and actuator), the controller knows only the
plant file of the examples. Skipped where the ``[sim]`` extra (gymnasium, mujoco) is absent.
"""
from __future__ import annotations

import importlib
import sys
from pathlib import Path
from types import ModuleType

import numpy as np
import pytest

EXAMPLES = Path(__file__).resolve().parent.parent / "examples"


def _load(name: str) -> ModuleType:
    """An example script as a module (the examples folder on sys.path)."""
    if str(EXAMPLES) not in sys.path:
        sys.path.insert(0, str(EXAMPLES))
    return importlib.import_module(name)


def test_pendulum_v1_learns_gravity_and_tracks() -> None:
    pytest.importorskip("gymnasium", reason="gymnasium is in the [sim] extra: pip install -e '.[sim]'")
    ex = _load("gym_pendulum")
    out = ex.run("e")
    w = float(out["w"][-1, 0])
    # the targets of the issue: the gravity weight 3g/(2l) = 15 within 1 %...
    assert abs(w / ex.W_STAR - 1) < 0.01
    # ...and 0.2 sin t tracked in the last phase (20-30 s) below 1 % of the amplitude
    t, th = out["t"], out["x"][:, 0]
    phases = ex.phase_errors(t, th, ex.AMPLITUDE * np.sin(t))
    assert phases[-1] < 1.0
    # the torque never left gymnasium's clip of 2 (the known limit: the controller saturates first)
    assert np.abs(out["u"]).max() <= 2.0
    # and the independent reference: the env's own step applied to the recorded commands
    # reproduces the recorded angles (the loop really ran on gymnasium's physics)
    dt, g = ex.SETTINGS.dt, ex.G
    th_k, om_k = out["x"][100]
    u = out["u"][100]
    om_next = np.clip(om_k + (3 * g / 2 * np.sin(th_k) + 3.0 * u) * dt, -8, 8)
    # obs are float32: 6e-8 relative, on theta' of order 0.2
    assert om_next == pytest.approx(out["x"][101, 1], abs=1e-6)
    assert out["controller"].status == 0


def test_mujoco_pole_model_matches_mujoco_accelerations() -> None:
    pytest.importorskip("mujoco", reason="mujoco is in the [sim] extra: pip install -e '.[sim]'")
    pytest.importorskip("gymnasium", reason="gymnasium is in the [sim] extra: pip install -e '.[sim]'")
    import gymnasium as gym
    import mujoco

    ex = _load("mujoco_inverted_pendulum")
    c = ex.model_constants()
    plant = ex.make_plant(ex.true_weights(c), c)
    env = gym.make("InvertedPendulum-v5").unwrapped
    rng = np.random.default_rng(0)
    for _ in range(20):
        th, om, a = rng.uniform(-0.5, 0.5), rng.uniform(-2, 2), rng.uniform(-3, 3)
        env.data.qpos[:] = (0.0, th)
        env.data.qvel[:] = (0.0, om)  # cart at rest: the hidden term d (slider damping * x') is zero
        env.data.ctrl[:] = a
        mujoco.mj_forward(env.model, env.data)
        x = np.array([th, om])
        model = float(plant.free_acceleration(0.0, x, 0.0)) + float(plant.gain(x)) * a
        # what the model leaves out at x' = 0: the pole's centre of mass 0.5 mm off its axis,
        # a gravity torque m g 0.0005 / Delta = 0.050 rad/s^2 (Delta = 0.494 at theta = 0), and
        # its share in the coupling to the cart's acceleration (up to 20 m/s^2 here): 0.08 seen,
        # against |theta''| up to 60 rad/s^2 on these states
        assert abs(model - env.data.qacc[1]) <= 0.1
    env.close()


def test_mujoco_pole_loop_needs_the_cart_loop() -> None:
    pytest.importorskip("mujoco", reason="mujoco is in the [sim] extra: pip install -e '.[sim]'")
    pytest.importorskip("gymnasium", reason="gymnasium is in the [sim] extra: pip install -e '.[sim]'")
    from dataclasses import replace

    ex = _load("mujoco_inverted_pendulum")
    # the pole angle alone: its zero dynamics (the cart) drift into the rail's end stop
    short = replace(ex.SETTINGS, T=6.0)
    alone = ex.run("e", short, cart=None)
    assert np.abs(alone["x"][:, 0]).max() > 0.99
    # with the outer loop in the pole's reference the cart stays near the middle for 30 s
    out = ex.run("e")
    assert np.abs(out["x"][:, 0]).max() < 0.5
    assert np.abs(out["x"][:, 1]).max() < 0.2  # the pole never left gymnasium's healthy range
    phases = ex.phase_errors(out["t"], out["x"][:, 1], out["r"])
    assert phases[-1] < 50.0  # tracked, with the lag of the correction's left-out derivatives
    assert out["controller"].status == 0
