"""Multi-input plants in closed loop (docs/theory.md section 9): the paper's cases on the two-link
arm and the surface vessel, the user-loop Controller against simulate, verify, and the refusals."""
from __future__ import annotations

import json
from dataclasses import replace

import numpy as np
import pytest

from clgp_casadi import ClgpError, Controller, SimulationSettings, simulate
from clgp_casadi.actuator import ActuatorSettings
from clgp_casadi.control_law import ControlLaw
from clgp_casadi.diagnostics import SaturationWarning
from clgp_casadi.gp.schedule import GPSchedule
from clgp_casadi.loading import load_plant
from clgp_casadi.runtime.functions import plant_functions
from clgp_casadi.sensing import SensorSettings

GP_SOON = GPSchedule(data_start=0.2, sample_period=0.05, compensate_start=1.5, refit_period=0.5)
SHORT = SimulationSettings(T=3.0, learning_end=2.0, disturbance_start=1.0, gp=GP_SOON)


@pytest.fixture(scope="module")
def arm_cases() -> dict[str, dict]:
    plant = load_plant("two_link_arm")
    return {c: simulate(plant, c).metrics for c in "bce"}


def test_arm_learns_the_weights_and_the_gp_cancels_the_payload(arm_cases) -> None:
    b, c, e = arm_cases["b"], arm_cases["c"], arm_cases["e"]
    assert b["order"] == (2, 2) and len(b["avg_tracking_error_pct_by_channel"]) == 2
    assert b["param_error_pct_end_of_learning"] < 1.0  # the target: below 1 %
    assert b["stack"]["rank"] == 5 and b["stack"]["size"] == SimulationSettings().stack.capacity  # samples
    last = "20-30"
    assert e["phase_tracking_error_pct"][last] * 5 <= c["phase_tracking_error_pct"][last]  # at least 5x below c
    # the means over channels are the means of the per-channel numbers
    for m in (b, c, e):
        assert m["avg_tracking_error_pct"] == pytest.approx(np.mean(m["avg_tracking_error_pct_by_channel"]), rel=1e-12)
        for label, v in m["phase_tracking_error_pct"].items():
            per = [ch[label] for ch in m["phase_tracking_error_pct_by_channel"]]
            assert v == pytest.approx(np.mean(per), rel=1e-12)
    hyper = e["gp"]["hyperparameters_by_channel"]
    assert len(hyper) == 2 and hyper[0]["sf2"] != hyper[1]["sf2"]  # one window per channel, each its own fit


def test_vessel_of_mixed_orders_learns_and_compensates() -> None:
    plant = load_plant("surface_vessel")
    b = simulate(plant, "b").metrics
    assert b["param_error_pct_end_of_learning"] < 1.0 and not b["warnings"]
    e, c = simulate(plant, "e").metrics, simulate(plant, "c").metrics
    assert e["phase_tracking_error_pct"]["20-30"] * 5 <= c["phase_tracking_error_pct"]["20-30"]


def _drive(ctrl: Controller, plant, settings: SimulationSettings) -> tuple[np.ndarray, np.ndarray]:
    """clgp_sim.c's loop with ``ctrl`` in place of the C calls (see tests/test_user_loop.py's drive):
    the generated RK4 plant step; each channel's y_i^(n_i) measured from plant.rhs at t_k^-."""
    cl = ControlLaw(plant, ctrl.design, ctrl.reference, ctrl.law_settings)
    step = plant_functions(cl, settings.dt, settings.substeps)["plant_step"]
    k_dist = int(round(settings.disturbance_start / settings.dt)) if ctrl.case.disturbance else -1
    x, u_prev = np.zeros(plant.n), np.zeros(plant.channels)
    X, W = [], []
    for k in range(settings.steps()):
        t = k * settings.dt
        ds = settings.disturbance_scale if 0 <= k_dist <= k else 0.0
        accel = np.asarray(plant.rhs(t, x, u_prev, ds)).ravel()[plant.last_states]
        u = ctrl.step(t, x, accel)
        assert u.shape == (plant.channels,)
        x = np.asarray(step(x, u, t, ds)).ravel()
        u_prev = u
        X.append(x)
        W.append(ctrl.w)
    return np.array(X), np.array(W)


@pytest.mark.parametrize(("case", "tol"), [
    # the same C step and learner; Python forms a = y^(n) - G u_(k-1) from y^(n) = a + G u (a 2 x 2
    # product: a few roundings, 1e-16): 1e-12 over 3000 samples without a refit...
    ("b", 1e-12),
    # ...and after the refits, whose optimizer stops at its tolerance (see test_user_loop)
    ("e", 1e-10),
])
def test_controller_on_the_arm_reproduces_simulate(case: str, tol: float) -> None:
    plant = load_plant("two_link_arm")
    res = simulate(plant, case, settings=SHORT)
    ctrl = Controller(plant, case, settings=SHORT)
    X, W = _drive(ctrl, plant, SHORT)
    assert np.abs(X - res.x[1:]).max() <= tol
    # w ~ 15: the stack sums 100 samples of targets that differ by that rounding (relative 1e-12)
    assert np.abs(W - res.w[1:]).max() <= tol * np.abs(plant.w_star).max()
    with pytest.raises(ClgpError, match="accel"):
        ctrl.step(3.0, np.zeros(4), [0.0])  # one number for two channels


def test_verify_two_link_arm(tmp_path) -> None:
    from clgp_casadi.cli import main

    out = tmp_path / "v.json"
    # the whole 30 s: the sampled-loop bound is certified on the last phase, with GP compensation
    assert main(["verify", "two_link_arm", "--box-x", "1.5", "--samples", "20000", "--json", str(out)]) == 0
    rep = json.loads(out.read_text())
    assert rep["passed"] and rep["order"] == [2, 2] and rep["pointwise"]["violations"] == 0


def test_measurement_noise_per_state_and_channel() -> None:
    plant = load_plant("two_link_arm")
    noisy = SimulationSettings(T=12.0, sensors=SensorSettings(meas_noise=(1e-3,)))
    m = simulate(plant, "b", settings=noisy).metrics
    exact = simulate(plant, "b", settings=replace(noisy, sensors=SensorSettings())).metrics
    # noise 1e-3 on q, q' and the accelerations: the weights stay within 1 % (exact: 1e-4 %), and
    # the tracking error grows but stays far below case a's 126 %
    assert exact["param_error_pct_end_of_learning"] < m["param_error_pct_end_of_learning"] < 1.0
    assert exact["avg_tracking_error_pct"] < m["avg_tracking_error_pct"] < 1.0
    with pytest.raises(ClgpError, match="or 6 .and each channel's") as err:  # n + channels values
        simulate(plant, "b", settings=SimulationSettings(T=1.0, sensors=SensorSettings(meas_noise=(0.1,) * 5)))
    assert err.value.field == "meas-noise"


def test_actuator_limits_per_channel_pause_learning() -> None:
    plant = load_plant("two_link_arm")
    s = SimulationSettings(T=12.0, actuator=ActuatorSettings(u_max=25.0))  # case b peaks at 37.5 N m
    with pytest.warns(SaturationWarning, match="actuator limited u"):
        res = simulate(plant, "b", settings=s)
    applied, sat = res.terms["u_applied"], res.terms["saturated"]
    assert applied.shape == (res.t.size - 1, 2) and np.abs(applied).max() <= 25.0
    limited = sat.max(axis=1) > 0
    assert limited.any() and res.metrics["saturated_fraction"] == pytest.approx(limited.mean())
    # the shoulder saturates during the first transient; on those samples the CL step is paused
    k = np.flatnonzero(limited)
    np.testing.assert_array_equal(res.w[k + 1], res.w[k])
    assert res.metrics["param_error_pct_end_of_learning"] < 1.0


def test_a_compensator_per_channel_in_the_u_gp_slot() -> None:
    """The true disturbance as a Function x -> (d_1, d_2) in the slot (u = .. - u_GP cancels -d's
    effect with the corrected sign): the last phase falls to the no-disturbance level of case b."""
    import casadi as ca

    plant = load_plant("two_link_arm")
    d = plant.disturbance_function()
    x = ca.SX.sym("x", 4)
    oracle = ca.Function("oracle", [x], [d(x, 0.0)])
    s = SimulationSettings(T=24.0)
    with_oracle = simulate(plant, "e", settings=s, compensator=oracle).metrics
    c = simulate(plant, "c", settings=s).metrics
    assert with_oracle["phase_tracking_error_pct"]["20-30"] * 100 < c["phase_tracking_error_pct"]["20-30"]
    with pytest.raises(ClgpError, match="one u_GP per channel") as err:
        simulate(plant, "e", settings=SimulationSettings(T=1.0), compensator=ca.Function("c", [x], [x[0]]))
    assert err.value.field == "compensator"


def test_without_acceleration_sensors_integral_cl_learns_per_channel() -> None:
    """accel='estimated': one observer and one integral-CL block per channel (docs/theory.md 8, 9)."""
    plant = load_plant("two_link_arm")
    s = replace(SHORT, T=3.0, sensors=SensorSettings(accel="estimated"))
    res = simulate(plant, "b", settings=s)
    ctrl = Controller(plant, "b", settings=s)
    X, W = _drive_estimated(ctrl, plant, s)
    # the observer runs in C on the same x: nothing is formed in Python, so the runs agree to round-off
    assert np.abs(X - res.x[1:]).max() <= 1e-12 and np.abs(W - res.w[1:]).max() <= 1e-12 * 15
    st = ctrl.stack
    assert st["size"] > 0 and st["Z"].shape == (2 * st["size"], plant.m)
    # an integral-CL pair is the window average of y^(n) - G u against that of Phi: y = Z w* up to
    # the trapezoid's O(dt^2) error (no disturbance in case b)
    resid = np.abs(st["Z"] @ plant.w_star - st["y"]).max() / np.abs(st["y"]).max()
    assert resid < 1e-4
    m = simulate(plant, "b", settings=replace(s, T=30.0)).metrics
    assert m["param_error_pct_end_of_learning"] < 1.0
    gp = ctrl.gp
    assert "channels" not in gp or len(gp["channels"]) == 2


def _drive_estimated(ctrl: Controller, plant, settings: SimulationSettings) -> tuple[np.ndarray, np.ndarray]:
    """:func:`_drive` without acceleration measurements (the runtime's observers estimate them)."""
    cl = ControlLaw(plant, ctrl.design, ctrl.reference, ctrl.law_settings)
    step = plant_functions(cl, settings.dt, settings.substeps)["plant_step"]
    x = np.zeros(plant.n)
    X, W = [], []
    for k in range(settings.steps()):
        t = k * settings.dt
        u = ctrl.step(t, x)
        x = np.asarray(step(x, u, t, 0.0)).ravel()
        X.append(x)
        W.append(ctrl.w)
    return np.array(X), np.array(W)


def test_designed_reference_for_two_channels_beats_the_default_within_the_limits() -> None:
    from clgp_casadi.excitation import ExcitationSettings, design_reference

    plant = load_plant("two_link_arm")
    ex = ExcitationSettings(state_limit=(0.8,), candidates=24, finalists=2)
    d = design_reference(plant, excitation=ex, confirm=False)
    assert d.reference.channels == 2 and len(d.amplitudes) == 2
    # each channel's sum of sines keeps |r_i| <= sum_k a_ik <= 0.8 (rounded down, so exactly)
    assert all(sum(a) <= 0.8 for a in d.amplitudes)
    freqs = sorted(w for ch in d.omegas for w in ch)
    assert len(set(freqs)) == len(freqs)  # no frequency shared between the channels
    assert d.chosen == "designed" and d.proxy["lambda_min_integral"] > d.proxy["default_lambda_min_integral"]
    # the stack of the run agrees: case b with the designed reference learns at least as well
    s = SimulationSettings(T=6.0, learning_end=6.0)
    designed = simulate(plant, "b", reference=d.reference, settings=s).metrics
    default = simulate(plant, "b", settings=s).metrics
    assert designed["stack"]["lambda_min"] > default["stack"]["lambda_min"]


def test_a_campaign_mixes_single_and_multi_input_plants(tmp_path) -> None:
    from clgp_casadi.cli import main

    cfg = tmp_path / "c.toml"
    cfg.write_text('[campaign]\nname = "mixed"\nplants = ["two_link_arm", "chowdhary2010"]\ncases = ["b"]\n'
                   'seeds = [0]\nverify_samples = 1000\nverify_trajectories = false\n')
    assert main(["campaign", str(cfg), "--out", str(tmp_path / "out")]) == 0
    rows = [json.loads(line) for line in (tmp_path / "out" / "results.jsonl").read_text().splitlines()]
    arm = next(r for r in rows if r["plant"] == "two_link_arm")
    assert arm["status"] == "ok" and arm["violations"] == 0, arm.get("message")
    assert arm["settings"]["reference"] == "0.5*sin(t); 0.5*sin(1.3*t)"
    # the campaign's run is simulate's with the same design and reference
    m = simulate(load_plant("two_link_arm"), "b").metrics
    assert arm["avg_tracking_error_pct"] == pytest.approx(m["avg_tracking_error_pct"], rel=1e-12)
