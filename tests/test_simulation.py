"""Closed-loop simulation: paper cases a-c, trajectory references, divergence."""
from __future__ import annotations

import textwrap

import control as ct
import numpy as np
import pytest

from clgp_casadi import ClgpError, Plant, SimulationDiverged, SimulationSettings, design, load_plant, simulate
from clgp_casadi.cases import CASES
from clgp_casadi.simulation import RankConditionWarning


@pytest.fixture(scope="module")
def paper_abc():  # type: ignore[no-untyped-def]
    p = load_plant("chowdhary2010")
    return {c: simulate(p, c) for c in "abc"}


def test_case_b_learns_and_beats_a(paper_abc) -> None:  # type: ignore[no-untyped-def]
    a, b, c = (paper_abc[k].metrics for k in "abc")
    assert b["param_error_pct_end_of_learning"] < 1.0
    assert a["avg_tracking_error_pct"] >= 5 * b["avg_tracking_error_pct"]
    np.testing.assert_allclose(b["w_final"], b["w_true"], rtol=1e-2)
    assert b["stack"]["size"] == 100 and b["stack"]["lambda_min"] > 0.1
    # the disturbance from 10 s hurts case c (no compensation)
    assert c["phase_tracking_error_pct"]["10-20"] > 20 * b["phase_tracking_error_pct"]["10-20"]
    assert set(a["phase_tracking_error_pct"]) == {"0-10", "10-20", "20-30"}
    # fixed wrong weights are the paper's for this plant
    np.testing.assert_allclose(a["w_final"], [0.5, -1.3, 0.75])


def test_result_series_are_consistent(paper_abc) -> None:  # type: ignore[no-untyped-def]
    r = paper_abc["b"]
    K = r.t.size - 1
    assert r.x.shape == (K + 1, 2) and r.u.shape == (K,) and r.w.shape == (K + 1, 3)
    np.testing.assert_allclose(r.e, r.x_ref - r.x)
    terms = r.terms
    np.testing.assert_allclose(terms["u"], terms["u_fbl"] + terms["u_sfb"] + terms["u_ref"] - terms["u_gp"]
                               - terms["u_rob"], atol=1e-12)
    V = np.einsum("ki,ij,kj->k", r.e[:-1], r.design.P, r.e[:-1])
    np.testing.assert_allclose(terms["V"], V, rtol=1e-10, atol=1e-15)
    assert np.all(r.w[10001:] == r.w[10000])  # frozen after learning


def _python_control_case_a(plant: Plant, T: float) -> tuple[np.ndarray, np.ndarray]:
    """Continuous-time closed loop of case a, written independently with python-control."""
    des = design(plant)
    phi_f = plant.regressor_function()
    w_fixed = CASES["a"].initial_weights(plant.w_star)
    n = plant.order

    def ref(t: float) -> np.ndarray:  # 0.5 sin t and its derivatives up to order n
        return np.array([0.5 * np.sin(t + j * np.pi / 2) for j in range(n + 1)])

    def rhs(t, x, u, params):  # type: ignore[no-untyped-def]
        phi = np.asarray(phi_f(x)).ravel()
        r = ref(t)
        u_law = -w_fixed @ phi + des.k @ (r[:n] - x) + r[n]
        return np.append(x[1:], plant.w_star @ phi + u_law)

    sys = ct.nlsys(rhs, None, inputs=0, states=n, outputs=n)
    t = np.linspace(0, T, int(round(T / 0.01)) + 1)  # a grid shared by every dt tested
    resp = ct.input_output_response(sys, t, 0, np.zeros(n), solve_ivp_kwargs={"rtol": 1e-10, "atol": 1e-12})
    return t, np.atleast_2d(resp.states)


@pytest.mark.parametrize("name", ["chowdhary2010", "dc_motor_pendulum"])
def test_case_a_matches_python_control(name: str) -> None:
    """Sampled (ZOH) loop vs the continuous loop: the gap is O(dt) and halves with dt."""
    plant = load_plant(name)
    T = 5.0
    t_ref, x_ref = _python_control_case_a(plant, T)
    gaps = []
    for dt in (2e-3, 1e-3):
        res = simulate(plant, "a", settings=SimulationSettings(T=T, dt=dt))
        idx = np.rint(t_ref / dt).astype(int)
        gaps.append(np.abs(res.x[idx, 0] - x_ref[0]).max())
    scale = np.abs(x_ref[0]).max()
    # ZOH with dt = 1 ms: a first-order gap ~ dt |u'| / k1, measured 4e-4 of the signal
    assert gaps[1] < 1e-3 * scale
    # first-order convergence: halving dt halves the gap (measured 2.00; RK4 error is O(dt^4))
    assert 1.9 < gaps[0] / gaps[1] < 2.1


def test_user_third_order_plant_converges(tmp_path) -> None:  # type: ignore[no-untyped-def]
    f = tmp_path / "user_jerk.py"
    f.write_text(textwrap.dedent("""
        import casadi as ca
        from clgp_casadi import Plant

        def make_plant() -> Plant:
            return Plant(
                name="user_jerk",
                order=3,
                regressor=lambda x: [ca.sin(x[0]), x[1] * ca.fabs(x[1]), ca.cos(x[0]) * x[2], 1.0],
                w_true=[-2.0, 0.5, -1.0, 0.3],
                disturbance=lambda x, t: 0.5 * ca.sin(x[1]),
            )
    """))
    plant = load_plant(str(f))
    m = simulate(plant, "b", settings=SimulationSettings(T=12.0)).metrics
    assert m["order"] == 3
    assert m["param_error_pct_end_of_learning"] < 1.0
    np.testing.assert_allclose(m["w_final"], plant.w_star, rtol=2e-2)


def test_divergence_is_reported() -> None:
    plant = Plant(name="blowup", order=1, regressor=lambda x: [x[0] ** 3], w_true=[4.0])
    with pytest.raises(SimulationDiverged) as err:
        simulate(plant, "a", settings=SimulationSettings(T=5.0, x0=(3.0,)))
    assert 0 < err.value.t < 5.0
    assert "diverged at t =" in str(err.value)


def test_rank_condition_warning() -> None:
    # phi = [x1, 2 x1] is rank one along any trajectory: the stack can never reach rank 2
    plant = Plant(name="rank1", order=1, regressor=lambda x: [x[0], 2 * x[0]], w_true=[1.0, 1.0])
    with pytest.warns(RankConditionWarning, match="rank 1 < m = 2"):
        res = simulate(plant, "b", settings=SimulationSettings(T=3.0, learning_end=2.0))
    assert res.metrics["stack"]["rank"] == 1


def test_settings_errors(paper_plant: Plant) -> None:
    with pytest.raises(ClgpError, match="dt"):
        SimulationSettings(dt=-1.0)
    with pytest.raises(ClgpError, match="case"):
        simulate(paper_plant, "z")
    with pytest.raises(ClgpError, match="x0"):
        simulate(paper_plant, "a", settings=SimulationSettings(T=0.1, x0=(0.0,)))


def test_short_run_keeps_the_phase_keys(paper_plant: Plant) -> None:
    m = simulate(paper_plant, "a", settings=SimulationSettings(T=12.0)).metrics
    phases = m["phase_tracking_error_pct"]
    assert set(phases) == {"0-10", "10-20", "20-30"}
    assert phases["20-30"] is None and phases["10-20"] is not None  # reached only in part


def test_gp_window_too_small_at_first_fit(paper_plant: Plant) -> None:
    from clgp_casadi import GPSchedule

    settings = SimulationSettings(T=21.0, gp=GPSchedule(data_start=19.95, compensate_start=20.0))
    with pytest.raises(ClgpError, match="gp window: has 1 points"):
        simulate(paper_plant, "e", settings=settings)


def test_cases_are_read_only_and_case_objects_take_no_ablation(paper_plant) -> None:  # type: ignore[no-untyped-def]
    with pytest.raises(TypeError):
        CASES["a"] = CASES["e"]  # type: ignore[index]
    with pytest.raises(ClgpError, match="ablation"):
        simulate(paper_plant, CASES["c"], ablation="gp-only", settings=SimulationSettings(T=0.01))
    with pytest.raises(ClgpError, match="ablation"):
        simulate(paper_plant, "c", ablation="gp_only", settings=SimulationSettings(T=0.01))  # type: ignore[arg-type]
