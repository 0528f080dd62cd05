"""Multi-input plants, the symbolic side (docs/theory.md section 9): plant, design, reference,
law and closed loop against independent references (numpy physics, scipy, python-control)."""
from __future__ import annotations

import casadi as ca
import numpy as np
import pytest

from clgp_casadi.closed_loop import ClosedLoop
from clgp_casadi.control_law import ControlLaw
from clgp_casadi.design import Design, design
from clgp_casadi.errors import ClgpError
from clgp_casadi.loading import load_plant
from clgp_casadi.plant import Plant
from clgp_casadi.reference import FreeReference, Reference, as_reference
from clgp_casadi.verification.box import VerificationBox
from clgp_casadi.verification.pointwise import pointwise_check, verification_loop
from clgp_casadi.verification.static import unchecked_design

RNG = np.random.default_rng(7)


def _arm_numpy(x: np.ndarray, u: np.ndarray, payload: bool) -> np.ndarray:
    """q'' of the two-link arm from M q'' + c + g + F q' + tau_d = u, written out in numpy
    (Spong et al. section 7.4), independently of the model file's regressor."""
    q1, dq1, q2, dq2 = x
    m1 = m2 = 1.0
    l1, lc1, lc2, g0 = 1.0, 0.5, 0.5, 9.81
    i1 = i2 = 1.0 / 12.0
    M = np.array([[m1 * lc1**2 + i1 + m2 * (l1**2 + lc2**2 + 2 * l1 * lc2 * np.cos(q2)) + i2,
                   m2 * (lc2**2 + l1 * lc2 * np.cos(q2)) + i2],
                  [m2 * (lc2**2 + l1 * lc2 * np.cos(q2)) + i2, m2 * lc2**2 + i2]])
    h = m2 * l1 * lc2 * np.sin(q2)
    c = np.array([-h * (2 * dq1 * dq2 + dq2**2), h * dq1**2])
    g = np.array([(m1 * lc1 + m2 * l1) * g0 * np.cos(q1) + m2 * lc2 * g0 * np.cos(q1 + q2),
                  m2 * lc2 * g0 * np.cos(q1 + q2)])
    f = np.array([0.3 * dq1, 0.2 * dq2])
    tau = np.zeros(2)
    if payload:
        tau = np.array([0.5 * np.tanh(5 * dq1) + 0.2 * g0 * (np.cos(q1) + np.cos(q1 + q2)),
                        0.4 * np.tanh(5 * dq2) + 0.2 * g0 * np.cos(q1 + q2)])
    return np.linalg.solve(M, u - c - g - f - tau)


@pytest.mark.parametrize("payload", [False, True])
def test_two_link_arm_matches_rigid_body_dynamics(payload):
    plant = load_plant("two_link_arm")
    assert (plant.orders, plant.channels, plant.n, plant.m) == ((2, 2), 2, 4, 5)
    for _ in range(20):
        x, u = RNG.uniform(-2, 2, 4), RNG.uniform(-5, 5, 2)
        xdot = np.asarray(plant.rhs(0.0, ca.DM(x), ca.DM(u), 1.0 if payload else 0.0)).ravel()
        # x = (q1, q1', q2, q2'): the chains' shifts, then q'' (round-off of a 2x2 solve: 1e-12)
        np.testing.assert_allclose(xdot[[0, 2]], x[[1, 3]], rtol=0, atol=0)
        np.testing.assert_allclose(xdot[[1, 3]], _arm_numpy(x, u, payload), rtol=1e-12, atol=1e-12)


def test_surface_vessel_mixes_orders():
    plant = load_plant("surface_vessel")
    assert plant.orders == (1, 2) and plant.n == 3
    x, u = np.array([0.4, 0.3, -0.2]), np.array([1.0, -0.5])
    xdot = np.asarray(plant.rhs(0.0, ca.DM(x), ca.DM(u), 0.0)).ravel()
    w = [0.8, 0.4, 1.2, 0.6]
    G = np.array([[0.5, -0.05], [0.0, 2.0]])
    v, r = x[0], x[2]
    expect = [-w[0] * abs(v) * v + w[1] * r**2 + (G @ u)[0], r, -w[2] * r - w[3] * v * r + (G @ u)[1]]
    np.testing.assert_allclose(xdot, expect, rtol=1e-14, atol=1e-15)  # the same few flops


def _plant(**kw):
    base = {"name": "p2", "order": (2, 2), "regressor": lambda x: [[x[0], 0], [0, x[2]]], "w_true": [1.0, 2.0]}
    base.update(kw)
    return Plant(**base)


@pytest.mark.parametrize("kw, field", [
    ({"order": (2, 0)}, "order"),
    ({"order": ()}, "order"),
    ({"order": (2, 2.5)}, "order"),
    ({"regressor": lambda x: [[x[0], 0]]}, "regressor"),
    ({"regressor": lambda x: [[x[0], 0], [x[2]]]}, "regressor"),
    ({"w_true": [1.0, 2.0, 3.0]}, "w_true"),
    ({"disturbance": lambda x, t: [x[0]]}, "disturbance"),
    ({"input_gain": lambda x: [[1, 0]]}, "input_gain"),
    ({"input_gain": lambda x: [[1, 0], [0, 1], [1, 1]]}, "input_gain"),
    ({"input_gain": [[1.0, 2.0], [2.0, 4.0]]}, "input_gain"),  # singular at x = 0
])
def test_bad_multi_input_plants_name_the_field(kw, field):
    with pytest.raises(ClgpError) as err:
        _plant(**kw)
    assert err.value.field == field


def test_input_gain_singular_in_the_box_is_refused():
    # det G = 1 - x_1^2 vanishes at |x_1| = 1: refused on a box that holds it, accepted inside it
    plant = _plant(input_gain=lambda x: [[1, x[0]], [x[0], 1]])
    inside = np.random.default_rng(0).uniform(-0.5, 0.5, (4, 200))
    plant.check_input_gain(inside, "inside")
    wide = np.random.default_rng(0).uniform(-2, 2, (4, 200))
    with pytest.raises(ClgpError, match="input_gain") as err:
        plant.check_input_gain(wide, "in the verification box")
    assert "verification box" in err.value.problem
    # verify refuses the default box (|x_i| <= 2, which holds |x_1| = 1) and passes a box inside
    from clgp_casadi import verify

    with pytest.raises(ClgpError) as err:
        verify(plant, samples=500, trajectories=False)
    assert err.value.field == "input_gain"
    assert verify(plant, samples=500, trajectories=False, box=VerificationBox(x=0.5)).pointwise.violations == 0


def test_block_design_solves_each_channel_and_matches_python_control():
    ct = pytest.importorskip("control")
    des = design((2, 3), gains=[[12.0, 7.0], None])
    assert des.orders == (2, 3) and des.channels == 2
    assert des.lyapunov_residual() < 1e-10 * np.linalg.norm(des.S)
    A_cl = des.A_cl
    assert np.allclose(A_cl[:2, 2:], 0) and np.allclose(A_cl[2:, :2], 0)  # no coupling between chains
    for c, (lo, hi) in zip(des.channel_designs, [(0, 2), (2, 5)]):
        # python-control's lyap solves A X + X A^T + Q = 0: pass A_cl^T
        P = ct.lyap(c.A_cl.T, c.S)
        np.testing.assert_allclose(des.P[lo:hi, lo:hi], P, rtol=1e-9, atol=1e-12)
        assert np.allclose(des.P[lo:hi, :lo], 0) and np.allclose(des.P[lo:hi, hi:], 0)
    np.testing.assert_allclose(des.channel_designs[0].k, [12.0, 7.0])
    # the flat k (Design.k's layout, what campaigns and JSON record) designs the same block again
    np.testing.assert_array_equal(design((2, 3), gains=des.k).P, des.P)
    # u_SFB = K e gives each channel k_i^T e_i
    e = RNG.normal(size=5)
    np.testing.assert_allclose(des.K @ e, [12 * e[0] + 7 * e[1], des.channel_designs[1].k @ e[2:]])
    # b picks the last state of each chain; s = (P b)^T e = the blocks' last rows
    np.testing.assert_allclose(des.Pb.T @ e, [des.P[1, :2] @ e[:2], des.P[4, 2:] @ e[2:]])


@pytest.mark.parametrize("kw, field", [
    ({"gains": [20.0, 20.0]}, "gains"), ({"gains": [[20, 20]]}, "gains"),
    ({"poles": [[-1, -2], [1, -2]]}, "poles"), ({"gains": [[1, -1], None]}, "gains"),
])
def test_block_design_errors_name_the_channel(kw, field):
    with pytest.raises(ClgpError) as err:
        design((2, 2), **kw)
    assert err.value.field == field


def test_reference_per_channel():
    r = Reference.parse("0.5*sin(t); 0.3*sin(1.3*t)")
    assert r.channels == 2 and r.label == "0.5*sin(t); 0.3*sin(1.3*t)"
    x_ref, u_ref = r.targets((2, 1))
    f = ca.Function("f", [r.t], [x_ref, u_ref, r.stacked((2, 1))])
    t = 0.7
    xr, ur, st = (np.asarray(v).ravel() for v in f(t))
    np.testing.assert_allclose(xr, [0.5 * np.sin(t), 0.5 * np.cos(t), 0.3 * np.sin(1.3 * t)], rtol=1e-15)
    np.testing.assert_allclose(ur, [-0.5 * np.sin(t), 0.39 * np.cos(1.3 * t)], rtol=1e-15)
    np.testing.assert_allclose(st, [xr[0], xr[1], ur[0], xr[2], ur[1]], rtol=1e-15)
    with pytest.raises(ClgpError, match="one formula per channel"):
        Reference.parse("sin(t)").targets((2, 2))
    assert as_reference(None, 2).label == "0.5*sin(t); 0.5*sin(1.3*t)"


def test_free_reference_chain_runs_within_each_channel():
    f = FreeReference((2, 1))
    x_ref, u_ref = f.targets((2, 1))
    # xi = [r1, r1', r1'', r2, r2']: d/dt of r1 is r1', of r1' is r1'', of r2 is r2'
    dt = f.time_derivative(x_ref)
    np.testing.assert_array_equal(np.asarray(ca.evalf(ca.substitute(dt, f.xi, ca.DM([1, 2, 3, 4, 5])))).ravel(),
                                  [2, 3, 5])
    assert ca.is_equal(f.pack(x_ref, u_ref), f.xi, 1)


def test_law_solves_G_u_and_closed_loop_residual_per_channel():
    plant = load_plant("two_link_arm")
    des = design(plant)
    loop = ClosedLoop(ControlLaw(plant, des, as_reference(None, 2)))
    law = loop.law
    G = plant.input_gain_function()
    f = ca.Function("f", [law.t, law.x, law.w, law.u_gp, law.m_rob, loop.a],
                    [law.u, law.v, loop.residual, loop.chain_defect, law.u_rob, loop.V, law.V_channels])
    gfun = ca.Function("phi", [plant.x], [plant.phi.T])
    for _ in range(10):
        t, x, w = RNG.uniform(0, 10), RNG.uniform(-1, 1, 4), RNG.uniform(-2, 2, 5)
        ugp, mrob, a = RNG.uniform(-1, 1, 2), RNG.uniform(0, 1, 2), RNG.uniform(-3, 3, 2)
        u, v, r, defect, urob, V, Vc = (np.asarray(o).ravel() for o in f(t, x, w, ugp, mrob, a))
        np.testing.assert_allclose(np.asarray(G(x)) @ u, v, rtol=1e-12, atol=1e-12)  # u = G^-1 v
        # r_i = b_i^T (e' - A_cl e) = phi_i^T w - a_i + u_GP,i + u_rob,i (docs/theory.md section 9)
        Phi = np.asarray(gfun(x))
        np.testing.assert_allclose(r, Phi @ w - a + ugp + urob, rtol=1e-10, atol=1e-10)
        np.testing.assert_allclose(defect, 0.0, atol=1e-12)
        np.testing.assert_allclose(V, Vc.sum(), rtol=1e-13)


def test_pointwise_decrease_holds_and_a_wrong_P_breaks_it():
    plant = load_plant("two_link_arm")
    des = design(plant)
    box = VerificationBox(x=1.0)
    good = pointwise_check(verification_loop(plant, des), samples=4000, box=box)
    assert good.violations == 0 and good.max_vdot_over_e2 <= good.vdot_bound + 1e-9
    # channel 2 with the P of another design: V is no Lyapunov function of that chain any more
    ch1, ch2 = des.channel_designs
    foreign = unchecked_design(2, ch2.k, P=design(2, gains=[2.0, 0.5]).P)
    bad = pointwise_check(verification_loop(plant, Design.block([ch1, foreign])), samples=4000, box=box)
    assert bad.violations > 0


def test_cli_gains_per_channel(tmp_path):
    from clgp_casadi.cli import main

    out = tmp_path / "v.json"
    assert main(["verify", "two_link_arm", "--no-trajectories", "--samples", "2000", "--box-x", "1",
                 "--gains", "20,20;12,7", "--json", str(out)]) == 0
    import json

    rep = json.loads(out.read_text())
    assert rep["order"] == [2, 2] and rep["gains"] == [20.0, 20.0, 12.0, 7.0]


@pytest.mark.parametrize("args, field", [
    (["--gains", "20,20"], "gains"), (["--gains", "20,20;12,7;1,1"], "gains"),
    (["--poles", "-1,-2;-3"], "poles"), (["--reference", "sin(t)"], "reference"),
    (["--lqr", "1,1,1;1,1"], "lqr: channel 2"),
])
def test_cli_per_channel_errors_are_one_line(args, field, capsys):
    from clgp_casadi.cli import main

    assert main(["verify", "two_link_arm", "--no-trajectories", "--samples", "100", *args]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and field in err[0], err


def test_statespace_of_a_block_design_is_the_derived_error_dynamics():
    plant = load_plant("surface_vessel")
    des = design(plant)
    sys = des.to_statespace()
    assert sys.input_labels == ["v[0]", "v[1]"] and sys.noutputs == 3
    loop = ClosedLoop(ControlLaw(plant, des, as_reference(None, 2)))
    law = loop.law
    f = ca.Function("f", [law.t, law.x, law.w, law.u_gp, law.m_rob, loop.d],
                    [loop.truth(law.e), loop.truth(loop.e_dot), loop.truth(loop.residual)])
    for _ in range(10):
        e, e_dot, v = (np.asarray(a, dtype=float).ravel() for a in f(
            RNG.uniform(0, 10), RNG.uniform(-1, 1, 3), RNG.uniform(-2, 2, 4), RNG.uniform(-1, 1, 2),
            RNG.uniform(0, 2, 2), RNG.uniform(-1, 1, 2)))
        # e' = A_cl e + B v with v the per-channel residual (rounding of O(max |k|) products)
        np.testing.assert_allclose(sys.A @ e + sys.B @ v, e_dot, rtol=1e-10, atol=1e-11 * 21)


def test_vdot_matches_finite_difference_along_the_coupled_loop():
    """V' of the verifier vs the central difference of V along the true coupled arm under the law."""
    from clgp_casadi.verification.pointwise import vdot_function

    plant = load_plant("two_link_arm")
    des = design(plant)
    ref = as_reference(None, 2)
    law = ControlLaw(plant, des, ref)
    u_fn = law.control_law_function()
    x_ref_fn = ca.Function("xr", [law.t], [law.x_ref, law.u_ref])
    vdot_fn = vdot_function(verification_loop(plant, des))
    phi_fn = ca.Function("Phi", [plant.x], [plant.phi.T])
    d_fn = plant.disturbance_function()
    for _ in range(10):
        t0, x0 = RNG.uniform(0, 10), RNG.uniform(-1, 1, 4)
        w = plant.w_star + RNG.uniform(-0.5, 0.5, 5)
        u_gp = RNG.uniform(-1, 1, 2)
        resid = np.asarray(phi_fn(x0)).ravel().reshape(2, 5) @ (w - plant.w_star) \
            - np.asarray(d_fn(x0, t0)).ravel() + u_gp
        m_rob = 1.01 * np.abs(resid)  # the gain the controller computes from the measured a

        def rhs(t, x, w=w, u_gp=u_gp, m_rob=m_rob):  # type: ignore[no-untyped-def]
            u = np.asarray(u_fn(t, x, w, u_gp, m_rob)[0]).ravel()
            return np.asarray(plant.rhs(t, ca.DM(x), ca.DM(u), 1.0)).ravel()

        def V_at(h, x0=x0, t0=t0, rhs=rhs):  # type: ignore[no-untyped-def]
            x, t, steps = x0.copy(), t0, 4
            dt = h / steps
            for _ in range(steps):  # RK4: O(h^5) per step, far below the difference's O(h^2)
                k1 = rhs(t, x)
                k2 = rhs(t + dt / 2, x + dt / 2 * k1)
                k3 = rhs(t + dt / 2, x + dt / 2 * k2)
                k4 = rhs(t + dt, x + dt * k3)
                x, t = x + dt / 6 * (k1 + 2 * k2 + 2 * k3 + k4), t + dt
            xr = np.asarray(x_ref_fn(t)[0]).ravel()
            return float((xr - x) @ des.P @ (xr - x))

        h = 1e-5
        fd = (V_at(h) - V_at(-h)) / (2 * h)
        xr, ur = (np.asarray(v).ravel() for v in x_ref_fn(t0))
        vdot = float(vdot_fn(xr - x0, x0, w - plant.w_star, np.asarray(d_fn(x0, t0)).ravel(), u_gp, ur)[0])
        # central difference: O(h^2) truncation ~1e-9 and round-off eps V / h ~1e-10; sgn(s) is
        # constant over [-h, h] away from s = 0
        assert abs(fd - vdot) <= 1e-6 * (1 + abs(vdot)), (fd, vdot)


def test_python_control_closes_the_arm_loop_like_the_law():
    """Plant.to_nlsys and the fixed-weight law as python-control systems, interconnected and run by
    python-control's own integrator, track like the case-a law (w fixed) on the true arm."""
    ct = pytest.importorskip("control")
    from clgp_casadi.law_system import law_nlsys

    plant = load_plant("two_link_arm")
    sys_p = plant.to_nlsys()
    assert sys_p.input_labels == ["u[0]", "u[1]"] and sys_p.nstates == 4
    law = law_nlsys(plant, w=plant.w_star)  # the true weights: FBL cancels the known part exactly
    assert law.output_labels == ["u[0]", "u[1]"]
    loop = ct.interconnect([sys_p, law], inplist=[], outlist=[f"x[{i}]" for i in range(4)],
                           connections=[*[[f"{law.name}.x[{i}]", f"{plant.name}.x[{i}]"] for i in range(4)],
                                        *[[f"{plant.name}.u[{i}]", f"{law.name}.u[{i}]"] for i in range(2)]])
    T = np.linspace(0, 6, 601)
    resp = ct.input_output_response(loop, T, 0, X0=np.zeros(4), params={"disturbance_scale": 0.0},
                                    solve_ivp_kwargs={"rtol": 1e-9, "atol": 1e-11})
    q1, q2 = resp.outputs[0], resp.outputs[2]
    # exact cancellation: e obeys e'' + 20 e' + 20 e = 0 from e(0) = (0, -r'(0)); after 6 s (slowest
    # mode exp(-1.06 t)) the error is below 0.5 * 0.002 of the amplitude
    assert abs(q1[-1] - 0.5 * np.sin(T[-1])) < 2e-3 and abs(q2[-1] - 0.5 * np.sin(1.3 * T[-1])) < 2e-3


def test_loop_transfer_of_a_block_design_closes_into_the_error_dynamics():
    ct = pytest.importorskip("control")
    des = design((2, 1), gains=[[12.0, 7.0], [3.0]])
    L = des.loop_transfer()
    assert L.input_labels == ["v[0]", "v[1]"] and L.output_labels == ["u_sfb[0]", "u_sfb[1]"]
    closed = ct.feedback(ct.ss(des.A, des.b, np.eye(3), 0), ct.ss([], [], [], des.K))
    np.testing.assert_allclose(np.sort_complex(np.linalg.eigvals(closed.A)), np.sort_complex(des.poles), atol=1e-12)
    # the loop gain of channel 2 alone is k (s I - A)^-1 b of its chain: 3 / s
    np.testing.assert_allclose(ct.evalfr(L[1, 1], 2j), 3.0 / 2j, rtol=1e-12)
    np.testing.assert_allclose(ct.evalfr(L[0, 1], 2j), 0.0, atol=1e-15)  # no cross-channel path
