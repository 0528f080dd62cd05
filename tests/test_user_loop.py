"""Controller in the user's loop: the same learner as simulate, stepped from Python.

The reference for ``Controller.step`` is ``simulate`` itself: a loop that integrates the
toolkit's own plant with the same generated RK4 step (``{plant}_plant_step``) and feeds the
controller what clgp_sim.c's sensor gives must reproduce the compiled run. Save/load is
checked against the uninterrupted controller, bit for bit.
"""
from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from clgp_casadi import ClgpError, Controller, Plant, SimulationSettings, generate_controller, simulate, verify
from clgp_casadi.control_law import ControlLaw, LawSettings
from clgp_casadi.design import Design
from clgp_casadi.gp.schedule import GPSchedule
from clgp_casadi.loading import load_plant
from clgp_casadi.runtime.functions import plant_functions
from clgp_casadi.sensing import SensorSettings
from clgp_casadi.user_loop import StepStatus

PAPER = "chowdhary2010"
# a short run in which every part acts: CL until 2 s, the disturbance from 1 s, GP data from
# 0.2 s and compensation with refits from 1.5 s
GP_SOON = GPSchedule(data_start=0.2, sample_period=0.05, compensate_start=1.5, refit_period=0.5)


def _settings(accel: str = "measured", T: float = 3.0) -> SimulationSettings:
    return SimulationSettings(T=T, learning_end=2.0, disturbance_start=1.0, gp=GP_SOON,
                              sensors=SensorSettings(accel=accel))  # type: ignore[arg-type]


def drive(ctrl: Controller, plant: Plant, settings: SimulationSettings, k0: int, K: int, x: np.ndarray,
          u_prev: float) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, float]:
    """Samples k0..K-1 of clgp_sim.c's loop with ``ctrl`` in place of the C calls.

    The plant is the generated ``{plant}_plant_step`` (RK4, ``settings.substeps``) and the
    measured x_n' is ``plant.rhs`` at t_k^- with the u acting over the last sample.
    Returns U, X (after each step), W (after each step), the last x and u.
    """
    cl = ControlLaw(plant, ctrl.design, ctrl.reference, ctrl.law_settings)
    step = plant_functions(cl, settings.dt, settings.substeps)["plant_step"]
    k_dist = int(round(settings.disturbance_start / settings.dt)) if ctrl.case.disturbance else -1
    n = plant.order
    U, X, W = [], [], []
    for k in range(k0, K):
        t = k * settings.dt
        ds = settings.disturbance_scale if 0 <= k_dist <= k else 0.0
        accel = float(plant.rhs(t, x, u_prev, ds)[n - 1]) if settings.sensors.accel == "measured" else None
        u = ctrl.step(t, x, accel)
        x = np.array(step(x, u, t, ds)).ravel()
        u_prev = u
        U.append(u)
        X.append(x)
        W.append(ctrl.w)
    return np.array(U), np.array(X), np.array(W), x, u_prev


@pytest.mark.parametrize(("case", "accel", "tol"), [
    # the same C step and learner on the same inputs; with an x_n' sensor Python forms
    # a_k = x_n' - g u_(k-1) from x_n' = a + g u (one rounding, 1e-16): 1e-12 over 3000
    # samples of the stable loop without a GP fit (case b)...
    ("b", "measured", 1e-12),
    # ...while in case e the GP's refits see that 1e-16 in their targets and stop at the
    # optimizer's tolerance (gtol 1e-5), which moves the hyperparameters by about 1e4 times
    # as much: 2.7e-12 in x after the first refit (1e-16 before it)
    ("e", "measured", 1e-11),
    # no x_n' sensor: the observer runs in C on the same x, nothing is formed in Python
    ("e", "estimated", 1e-12),
])
def test_driving_the_toolkits_plant_reproduces_simulate(case: str, accel: str, tol: float) -> None:
    plant = load_plant(PAPER)
    s = _settings(accel)
    res = simulate(plant, case, settings=s)
    ctrl = Controller(plant, case, settings=s)
    U, X, W, _, _ = drive(ctrl, plant, s, 0, s.steps(), np.zeros(plant.order), 0.0)
    k_comp = int(round(GP_SOON.compensate_start / s.dt))
    assert np.abs(X[:k_comp] - res.x[1:k_comp + 1]).max() <= 1e-12  # before any refit, every case
    assert np.abs(X - res.x[1:]).max() <= tol
    assert np.abs(W - res.w[1:]).max() <= tol
    if case == "e":
        assert ctrl.gp["fits"] >= 2 and ctrl.gp["published"] > 0  # the GP part really ran


def test_save_at_1000_load_and_continue_is_bit_exact(tmp_path: Path) -> None:
    plant = load_plant(PAPER)
    gp = GPSchedule(data_start=0.1, sample_period=0.02, compensate_start=0.6, refit_period=0.3)
    s = SimulationSettings(T=2.0, learning_end=1.5, disturbance_start=0.5, gp=gp,
                           sensors=SensorSettings(accel="estimated"))
    whole = Controller(plant, "e", settings=s)
    U, _, W, _, _ = drive(whole, plant, s, 0, 2000, np.zeros(2), 0.0)
    first = Controller(plant, "e", settings=s)
    U1, _, W1, x, u = drive(first, plant, s, 0, 1000, np.zeros(2), 0.0)
    assert first.gp["fits"] >= 1 and first.stack["size"] > 0  # a state worth saving
    first.save(tmp_path / "ctrl.state")
    again = Controller.load(tmp_path / "ctrl.state", plant, "e", settings=s)
    assert again.k == 1000
    U2, _, W2, _, _ = drive(again, plant, s, 1000, 2000, x, u)
    assert np.array_equal(np.concatenate([U1, U2]), U)  # exactly: the same bytes continue
    assert np.array_equal(np.concatenate([W1, W2]), W)


def test_load_refuses_another_plant_settings_or_file(tmp_path: Path) -> None:
    plant = load_plant(PAPER)
    s = _settings()
    ctrl = Controller(plant, "b", settings=s)
    ctrl.step(0.0, [0.1, 0.0], 0.0)
    path = ctrl.save(tmp_path / "c.state")
    with pytest.raises(ClgpError) as e:
        Controller.load(path, plant, "b", settings=SimulationSettings(T=3.0, learning_end=3.0, gp=GP_SOON))
    assert e.value.field == "settings"
    with pytest.raises(ClgpError) as e:
        Controller.load(path, plant, "b", settings=s, design=Design.for_plant(plant, poles=[-3.0, -4.0]))
    assert e.value.field == "law"
    other = Plant("other", 2, lambda x: [x[0], x[1], x[0] ** 3], w_true=None)
    with pytest.raises(ClgpError) as e:
        Controller.load(path, other, "b", settings=s)
    assert e.value.field in ("plant", "runtime")
    (tmp_path / "junk").write_bytes(b"not a state")
    with pytest.raises(ClgpError) as e:
        Controller.load(tmp_path / "junk", plant, "b", settings=s)
    assert e.value.field == "path"
    with pytest.raises(ClgpError, match="cannot read .*missing"):  # a missing file says so
        Controller.load(tmp_path / "missing", plant, "b", settings=s)


def test_step_refuses_a_state_of_another_length() -> None:
    """A sequence of the wrong length is refused, not broadcast ([0.1] is not [0.1, 0.1])."""
    ctrl = Controller(load_plant(PAPER), "b", settings=_settings())
    for bad in ([0.1], [0.1, 0.0, 0.0], "ab", [[0.1, 0.0]]):
        with pytest.raises(ClgpError) as e:
            ctrl.step(0.0, bad, 0.0)
        assert e.value.field == "x"


def test_accel_must_match_the_sensor_setting() -> None:
    plant = load_plant(PAPER)
    measured = Controller(plant, "b", settings=_settings("measured"))
    with pytest.raises(ClgpError, match="accel"):
        measured.step(0.0, [0.0, 0.0])
    estimated = Controller(plant, "b", settings=_settings("estimated"))
    with pytest.raises(ClgpError, match="accel"):
        estimated.step(0.0, [0.0, 0.0], 1.0)
    with pytest.raises(ClgpError, match="^x:"):
        estimated.step(0.0, [0.0, 0.0, 0.0])


def test_non_finite_state_gives_the_safe_command_and_freezes_learning() -> None:
    plant = load_plant(PAPER)
    ctrl = Controller(plant, "b", settings=_settings())
    u = 0.0
    for k in range(50):
        x = [0.1 * math.cos(0.01 * k), -0.1]
        u = ctrl.step(k * 1e-3, x, 0.3)
        assert ctrl.status == StepStatus.OK
    w = ctrl.w
    u_bad = ctrl.step(0.05, [float("nan"), 0.0], 0.3)
    assert ctrl.status & StepStatus.FAULT_INPUT
    assert u_bad == u  # the held safe command: the last finite u
    assert ctrl.frozen
    ctrl.step(0.051, [0.1, -0.1], 0.3)
    assert np.array_equal(ctrl.w, w)  # learning stays frozen after the fault


def test_stack_summary_matches_numpy() -> None:
    plant = load_plant(PAPER)
    s = _settings()
    ctrl = Controller(plant, "b", settings=s)
    drive(ctrl, plant, s, 0, 1500, np.zeros(2), 0.0)
    st = ctrl.stack
    lam = np.linalg.eigvalsh(st["Z"].T @ st["Z"])
    assert st["size"] == st["Z"].shape[0] > 0
    # Jacobi eigenvalues in C against LAPACK: both backward stable on a 3 x 3 matrix
    assert st["lambda_min"] == pytest.approx(lam[0], rel=1e-9)
    assert st["lambda_max"] == pytest.approx(lam[-1], rel=1e-9)


def test_control_only_plant_steps_and_is_refused_where_the_truth_is_needed(tmp_path: Path) -> None:
    true = load_plant(PAPER)
    blind = Plant(PAPER, 2, true.phi, w_true=None, x=true.x, t=true.t)
    assert blind.control_only and not true.control_only
    s = _settings()
    a, b = Controller(true, "e", settings=s), Controller(blind, "e", settings=s)
    for k in range(300):  # the law never sees w*: the same inputs give the same commands
        x = [0.2 * math.sin(0.01 * k), 0.1]
        assert a.step(k * 1e-3, x, 0.1 * k) == b.step(k * 1e-3, x, 0.1 * k)
    for call in (lambda: simulate(blind, "b", settings=s), lambda: verify(blind),
                 lambda: generate_controller(blind, tmp_path / "gen")):
        with pytest.raises(ClgpError, match="control-only plant") as e:
            call()
        assert e.value.field == "w_true"
    with pytest.raises(ClgpError) as e:
        Controller(blind, "a", settings=s)  # fixed weights come from w*: give w0
    assert e.value.field == "w0"
    assert np.array_equal(Controller(blind, "a", settings=s, w0=[1.0, 2.0, 3.0]).w, [1.0, 2.0, 3.0])


def test_background_learning_runs_only_when_asked() -> None:
    plant = load_plant(PAPER)
    s = _settings()
    ctrl = Controller(plant, "b", settings=s, learn="background")
    drive(ctrl, plant, s, 0, 200, np.zeros(2), 0.0)
    assert ctrl.stack["size"] == 0  # nothing consumed the queue
    assert ctrl.gp["dropped"] > 0   # and it overflowed: step never waits for learn
    assert ctrl.learn() == 0
    assert ctrl.stack["size"] > 0
    with pytest.raises(ClgpError, match="learn"):
        Controller(plant, "b", settings=s, learn="thread")  # type: ignore[arg-type]
    assert LawSettings() == ctrl.law_settings


def test_runtime_reference_matches_the_compiled_one() -> None:
    plant = load_plant(PAPER)
    s = _settings()
    fixed = Controller(plant, "b", settings=s)
    free = Controller(plant, "b", settings=s, runtime_reference=True)
    for k in range(200):
        t = k * s.dt
        x = [0.3 * math.sin(t), 0.1 * math.cos(3 * t)]
        r = [0.5 * math.sin(t), 0.5 * math.cos(t), -0.5 * math.sin(t)]  # the default 0.5 sin t and its derivatives
        # the same law with r, r', r'' as inputs instead of generated from t: the two C
        # functions round differently (sin/cos evaluated in C vs here), a few ulps of u
        assert free.step(t, x, 0.2, r=r) == pytest.approx(fixed.step(t, x, 0.2), rel=1e-12, abs=1e-12)
    with pytest.raises(ClgpError, match="^r:"):
        free.step(0.2, [0.0, 0.0], 0.2)
    with pytest.raises(ClgpError, match="^r:"):
        fixed.step(0.2, [0.0, 0.0], 0.2, r=[0.0, 0.0, 0.0])


def test_realtime_loop_example_runs_back_to_back() -> None:
    from test_user_loop_gym import _load  # tests/ is on sys.path (conftest)

    ex = _load("realtime_loop")
    for learn in ("step", "background"):
        r = ex.run(0.5, realtime=False, learn=learn)
        assert r["samples"] == 500 and r["times_s"].shape == (500,) and np.all(r["times_s"] > 0)
        assert r["median_us"] <= r["p99_us"] <= r["max_us"]
        assert r["w"] != [0.0, 0.0, 0.0]  # CL ran (the weights start at zero in case e)
