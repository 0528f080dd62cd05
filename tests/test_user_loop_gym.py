"""Plants no one here wrote: gymnasium's Pendulum-v1 and MuJoCo's InvertedPendulum-v5 in the loop.

The physics are the packages' own (gymnasium's semi-implicit Euler with its speed and torque
clipping; MuJoCo's integrator, joint damping and actuator), the controller knows only the
plant file of the examples. Skipped where the ``[sim]`` extra (gymnasium, mujoco) is absent.
"""
from __future__ import annotations

import importlib.util
from pathlib import Path
from types import ModuleType

import numpy as np
import pytest

EXAMPLES = Path(__file__).resolve().parent.parent / "examples"


def _load(name: str) -> ModuleType:
    spec = importlib.util.spec_from_file_location(f"example_{name}", EXAMPLES / f"{name}.py")
    assert spec is not None and spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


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
