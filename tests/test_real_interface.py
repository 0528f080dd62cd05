"""The real plant interface: measurement noise, x0, actuator saturation / rate limit / delay."""
from __future__ import annotations

from pathlib import Path

import casadi as ca
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from clgp_casadi import ClgpError, SimulationDiverged, SimulationSettings, load_plant, simulate
from clgp_casadi.actuator import ActuatorSettings, actuator_step
from clgp_casadi.cli import main
from clgp_casadi.sensing import SensorSettings
from clgp_casadi.simulation import SaturationWarning

THIRD_ORDER = str(Path(__file__).parent / "plants" / "third_order.py")


@pytest.mark.parametrize("make, field", [
    (lambda: SensorSettings(meas_noise=(-1e-3,)), "meas-noise"),
    (lambda: SensorSettings(meas_noise=(float("nan"),)), "meas-noise"),
    (lambda: SensorSettings(seed=-1), "seed"),
    (lambda: SensorSettings(accel="guessed"), "accel"),  # type: ignore[arg-type]
    (lambda: ActuatorSettings(u_max=0.0), "u-max"),
    (lambda: ActuatorSettings(u_max=-1.0), "u-max"),
    (lambda: ActuatorSettings(rate_max=0.0), "rate-max"),
    (lambda: ActuatorSettings(delay=-1), "delay"),
    (lambda: ActuatorSettings(delay=1.5), "delay"),  # type: ignore[arg-type]
])
def test_bad_interface_settings_name_the_field(make, field) -> None:  # type: ignore[no-untyped-def]
    with pytest.raises(ClgpError) as info:
        make()
    assert info.value.field == field


def test_interface_settings_that_do_not_fit_the_run_are_clear_errors() -> None:
    with pytest.raises(ClgpError, match="delay: must be shorter than the run"):
        SimulationSettings(T=0.01, actuator=ActuatorSettings(delay=10))
    with pytest.raises(ClgpError, match="icl_window: must be at least one sample"):
        SimulationSettings(sensors=SensorSettings(accel="estimated", icl_window=1e-4))


def test_noise_of_the_wrong_length_is_a_clear_error() -> None:
    p = load_plant("chowdhary2010")
    with pytest.raises(ClgpError, match="meas-noise: needs 1, 2 .* or 3"):
        simulate(p, "b", settings=SimulationSettings(T=0.01, sensors=SensorSettings(meas_noise=(1, 2, 3, 4))))


@pytest.mark.parametrize("option", [["--meas-noise", "-1"], ["--u-max", "0"], ["--delay", "-1"],
                                    ["--rate-max", "-2"], ["--x0", "1"]])
def test_cli_bad_interface_option_is_one_line_exit_2(option: list[str], capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["simulate", "chowdhary2010", "--case", "b", "--T", "0.01", *option]) == 2
    lines = capsys.readouterr().err.strip().splitlines()
    assert len(lines) == 1 and option[0].lstrip("-") in lines[0]


@settings(max_examples=40, deadline=None)
@given(cmds=st.lists(st.floats(-50, 50), min_size=1, max_size=30), u_max=st.floats(0.1, 20),
       rate=st.floats(1.0, 5e3), delay=st.integers(0, 4))
def test_actuator_respects_its_limits_and_delays_the_command(cmds: list[float], u_max: float, rate: float,
                                                             delay: int) -> None:
    """Against a direct reading of the actuator definition, one sample at a time."""
    dt = 1e-3
    a = ActuatorSettings(u_max=u_max, rate_max=rate, delay=delay)
    c, st_sym = ca.SX.sym("c"), ca.SX.sym("s", a.state_size)
    f = ca.Function("act", [c, st_sym], list(actuator_step(c, st_sym, a, dt)))
    state, u_prev, applied = np.zeros(a.state_size), 0.0, []
    for k, cmd in enumerate(cmds):
        u, state, sat = (np.asarray(v).ravel() for v in f(cmd, state))
        v = cmds[k - delay] if k >= delay else 0.0
        assert abs(u[0]) <= u_max and abs(u[0] - u_prev) <= rate * dt * (1 + 1e-12)
        expected = float(np.clip(u_prev + np.clip(v - u_prev, -rate * dt, rate * dt), -u_max, u_max))
        assert u[0] == pytest.approx(expected, abs=1e-12)
        assert sat[0] == (0.0 if u[0] == v else 1.0)
        u_prev = u[0]
        applied.append(u[0])


def test_pure_delay_shifts_the_command_exactly() -> None:
    a = ActuatorSettings(delay=3)
    c, s = ca.SX.sym("c"), ca.SX.sym("s", a.state_size)
    f = ca.Function("act", [c, s], list(actuator_step(c, s, a, 1e-3)))
    state, out = np.zeros(4), []
    for cmd in [1.0, 2.0, 3.0, 4.0, 5.0]:
        u, state, sat = (np.asarray(v).ravel() for v in f(cmd, state))
        out.append(u[0])
        assert sat[0] == 0
    assert out == [0.0, 0.0, 0.0, 1.0, 2.0]


@pytest.mark.filterwarnings("ignore::clgp_casadi.diagnostics.ConvergenceWarning")  # learning is not tested here
def test_noise_is_what_the_controller_sees_and_reproducible() -> None:
    """u_SFB = k (x_ref - (x + n)) and a = w*^T phi(x) + n_a with the seeded noise n (case b, d = 0)."""
    p = load_plant("chowdhary2010")
    sens = SensorSettings(meas_noise=(1e-3, 2e-3, 5e-3), seed=7)
    st_ = SimulationSettings(T=0.5, sensors=sens, x0=(0.1, -0.2))
    r = simulate(p, "b", settings=st_)
    K = r.u.size
    noise = sens.noise_samples(K, 2)
    np.testing.assert_array_equal(r.x[0], [0.1, -0.2])
    x_meas = r.x[:-1] + noise[:, :2]
    # rounding only: the same products and sums in another order
    np.testing.assert_allclose(r.terms["u_sfb"], (r.x_ref[:-1] - x_meas) @ r.design.k, atol=1e-12)
    phi = np.asarray(p.regressor_function().map(K)(r.x[:-1].T)).T
    np.testing.assert_allclose(r.terms["a"], phi @ p.w_star + noise[:, 2], atol=1e-12)
    again = simulate(p, "b", settings=st_)
    np.testing.assert_array_equal(again.x, r.x)
    other = simulate(p, "b", settings=SimulationSettings(T=0.5, sensors=SensorSettings(meas_noise=sens.meas_noise,
                                                                                    seed=8), x0=(0.1, -0.2)))
    assert not np.array_equal(other.x, r.x)


def test_noise_samples_have_the_requested_std() -> None:
    s = SensorSettings(meas_noise=(1e-3, 4e-3), seed=3)
    z = s.noise_samples(40000, 2)
    # sample std of 40000 normals: relative standard error 1/sqrt(2 * 40000) = 0.35 %; 2 % is > 5 sigma
    np.testing.assert_allclose(z.std(axis=0), [1e-3, 4e-3, 4e-3], rtol=0.02)
    assert abs(np.corrcoef(z[:, 0], z[:, 1])[0, 1]) < 0.03  # independent channels (|r| < 5 sigma)


@pytest.mark.filterwarnings("ignore::clgp_casadi.diagnostics.ConvergenceWarning")  # learning is not tested here
def test_saturation_pauses_learning_and_is_reported() -> None:
    p = load_plant("chowdhary2010")
    st_ = SimulationSettings(T=2.0, actuator=ActuatorSettings(u_max=3.0))
    with pytest.warns(SaturationWarning, match="actuator limited u"):
        r = simulate(p, "b", settings=st_)
    sat = r.terms["saturated"] > 0
    assert sat.any() and not sat.all()
    np.testing.assert_array_equal(sat, np.abs(r.u) > 3.0)  # magnitude limit only: saturated iff |c| > U
    assert np.all(np.abs(r.terms["u_applied"]) <= 3.0)
    np.testing.assert_array_equal(r.terms["u_applied"][~sat], r.u[~sat])
    k = np.flatnonzero(sat)
    np.testing.assert_array_equal(r.w[k + 1], r.w[k])  # no learning from saturated samples
    assert r.metrics["saturated_fraction"] == pytest.approx(sat.mean())
    assert any("actuator limited u" in w for w in r.metrics["warnings"])


@pytest.fixture(scope="module")
def third_order_unsaturated():  # type: ignore[no-untyped-def]
    p = load_plant(THIRD_ORDER)
    return p, simulate(p, "e")


def test_u_max_above_the_peak_costs_little_and_below_reports(third_order_unsaturated) -> None:  # type: ignore[no-untyped-def]
    p, ideal = third_order_unsaturated
    peak = float(np.max(np.abs(ideal.terms["u_applied"])))
    loose = simulate(p, "e", settings=SimulationSettings(actuator=ActuatorSettings(u_max=1.5 * peak)))
    assert loose.metrics["avg_tracking_error_pct"] <= 1.2 * ideal.metrics["avg_tracking_error_pct"]
    with pytest.warns(SaturationWarning):
        tight = simulate(p, "e", settings=SimulationSettings(actuator=ActuatorSettings(u_max=0.5 * peak)))
    assert tight.metrics["saturated_fraction"] > 0
    assert np.all(np.isfinite(tight.x)) and np.max(np.abs(tight.e[-1000:, 0])) < 0.05  # bounded, tracking


def test_far_too_small_u_max_stops_with_the_divergence_message() -> None:
    p = load_plant("chowdhary2010")
    with pytest.raises(SimulationDiverged, match="diverged at t = .*actuator limited u in"):
        simulate(p, "c", settings=SimulationSettings(T=20.0, actuator=ActuatorSettings(u_max=1.0)))


def test_an_actuator_that_cannot_hold_the_loop_says_so() -> None:
    """3rd-order plant, |u| <= 0.66 (half its steady-state peak): the state drifts off without
    reaching the divergence bound in 12 s; the warning says the actuator is not holding the loop."""
    p = load_plant(THIRD_ORDER)
    with pytest.warns(SaturationWarning, match="not holding the loop"):
        r = simulate(p, "c", settings=SimulationSettings(T=12.0, actuator=ActuatorSettings(u_max=0.66)))
    assert r.metrics["saturated_fraction"] > 0.5


def test_boundary_layer_from_the_noise_level(capsys: pytest.CaptureFixture[str]) -> None:
    """delta = 3 sigma_s, sigma_s = sqrt(sum (P b)_i^2 sigma_i^2): the std of (P b)^T n (checked by sampling)."""
    from clgp_casadi.design import design as make_design
    from clgp_casadi.sensing import noise_boundary_layer

    p = load_plant("chowdhary2010")
    des = make_design(p)
    sens = SensorSettings(meas_noise=(1e-3, 4e-3), seed=1)
    delta = noise_boundary_layer(des.Pb, sens)
    s_noise = sens.noise_samples(200_000, 2)[:, :2] @ np.asarray(des.Pb).ravel()
    # sample std of 2e5 normals: relative standard error 0.16 %; 1 % is > 6 sigma
    assert delta == pytest.approx(3 * s_noise.std(), rel=0.01)
    with pytest.raises(ClgpError, match="delta: auto sizes the boundary layer"):
        noise_boundary_layer(des.Pb, SensorSettings())
    assert main(["simulate", "chowdhary2010", "--case", "b", "--T", "0.01", "--robust-mode", "boundary_layer",
                 "--delta", "auto"]) == 2
    assert "give --meas-noise" in capsys.readouterr().err


@pytest.mark.filterwarnings("ignore::UserWarning")  # 1 s runs: convergence and saturation are not tested here
def test_real_loop_example_draws_and_tabulates(tmp_path: Path) -> None:
    """examples/real_loop.py (the tutorial's figure and table) on two short runs."""
    import importlib.util

    path = Path(__file__).parent.parent / "examples" / "real_loop.py"
    spec = importlib.util.spec_from_file_location("real_loop", path)
    assert spec is not None and spec.loader is not None
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    p = load_plant("chowdhary2010")
    saturating = SimulationSettings(T=1.0, actuator=ActuatorSettings(u_max=5.0))
    runs = {"ideal": simulate(p, "b", settings=SimulationSettings(T=1.0)),
            "u_max = 0.5 peak": simulate(p, "b", settings=saturating)}
    mod.figure(runs, tmp_path / "f.png", 10.0)
    assert (tmp_path / "f.png").stat().st_size > 10_000
    rows = [{"label": k, "phases": r.metrics["phase_tracking_error_pct"] | {"10-20": 0.0, "20-30": 0.0},
             "param": 1.0, "u_rob": 0.0, "sat": r.metrics["saturated_fraction"], "wall": 1.0} for k, r in runs.items()]
    text = mod.table("chowdhary2010", rows)
    assert "| ideal |" in text and "| u_max = 0.5 peak |" in text
