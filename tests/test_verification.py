"""Lyapunov verification: static and sampled checks pass, negative controls fail,
V' agrees with a finite difference of V along the true closed loop, trajectory fractions."""
from __future__ import annotations

import argparse
import json

import numpy as np
import pytest

from clgp_casadi import (
    ClgpError,
    GPSchedule,
    LawSettings,
    Plant,
    Reference,
    RobustSettings,
    SimulationSettings,
    design,
)
from clgp_casadi.control_law import ControlLaw
from clgp_casadi.verification.box import VerificationBox
from clgp_casadi.verification.checks import verify
from clgp_casadi.verification.pointwise import pointwise_check, vdot_function, verification_loop
from clgp_casadi.verification.static import LYAP_RTOL, unchecked_design

SAMPLES = 20_000
REQUIRED_KEYS = {"hurwitz", "p_min_eig", "lyap_residual", "samples", "violations", "max_vdot_over_e2",
                 "trajectory_decrease_fraction"}


def test_bundled_models_pass_static_and_pointwise(plant: Plant) -> None:
    # a plant whose input gain vanishes in the default x box (the cart-pole at |theta| = pi/2)
    # is verified inside the region where its law is defined
    box = VerificationBox(x=1.2) if plant.has_input_gain else VerificationBox()
    rep = verify(plant, samples=SAMPLES, trajectories=False, box=box)
    j = rep.to_json()
    assert REQUIRED_KEYS <= set(j)
    assert rep.passed, rep.reasons()
    assert j["hurwitz"] and j["p_min_eig"] > 0 and j["violations"] == 0 and j["samples"] == SAMPLES
    assert rep.static.lyap_residual_rel <= LYAP_RTOL
    # Theory (rho > 0, sign law): V' <= -e^T S e <= -lambda_min(S) ||e||^2.  The slack
    # 1e-9 relative covers rounding in the mapped evaluation (V' ~ lambda ||e||^2 terms of size ~1e3).
    bound = rep.pointwise.vdot_bound
    assert j["max_vdot_over_e2"] <= bound + 1e-9 * abs(bound)
    json.dumps(j)  # plain Python types only


def test_undersized_robust_gain_is_caught(paper_plant: Plant) -> None:
    law = LawSettings(robust=RobustSettings(rho=-0.5))
    rep = verify(paper_plant, samples=SAMPLES, law=law, trajectories=False)
    assert not rep.passed and rep.pointwise.violations > 0
    assert any("V' >= 0" in r for r in rep.reasons())
    # Recompute the worst example by hand from docs/theory.md section 6 (independent of CasADi):
    w = rep.pointwise.worst
    des = design(paper_plant)
    e = np.asarray(w["e"])
    s = des.Pb @ e
    m = 0.5 * abs(w["residual"])
    vdot = -e @ des.S @ e + 2 * s * (w["residual"] - m * np.sign(s))
    assert vdot >= 0
    # Relative 1e-9: the same arithmetic in a different order (numpy vs CasADi).
    assert vdot == pytest.approx(w["vdot"], rel=1e-9, abs=1e-12)


def test_non_hurwitz_gains_are_caught(paper_plant: Plant) -> None:
    k_bad = [-1.0, 1.0]  # s^2 + s - 1: one pole at +0.618
    with pytest.raises(ClgpError, match="not Hurwitz"):
        design(paper_plant, gains=k_bad)
    # (1) P solving the Lyapunov equation for the unstable A_cl: indefinite, caught statically.
    rep = verify(paper_plant, unchecked_design(2, k_bad), samples=SAMPLES, trajectories=False)
    assert not rep.passed and not rep.static.hurwitz and rep.static.p_min_eig < 0
    assert any("not Hurwitz" in r for r in rep.reasons())
    # (2) A valid P kept with the unstable gains: the sampled V' finds the increase.
    P_ok = design(paper_plant).P
    rep2 = verify(paper_plant, unchecked_design(2, k_bad, P=P_ok), samples=SAMPLES, trajectories=False)
    assert not rep2.static.hurwitz and rep2.pointwise.violations > 0


def test_vdot_matches_finite_difference_along_true_closed_loop(plant: Plant) -> None:
    """V' from the verifier vs (V(t0 + h) - V(t0 - h)) / 2h along x' = A x + b (g(x) u + w*^T phi + d)."""
    rng = np.random.default_rng(1)
    des = design(plant)
    robust = RobustSettings(rho=0.01)
    ref = Reference.sinusoid(0.5, 1.0)
    law = ControlLaw(plant, des, ref, LawSettings(robust=robust))
    u_fn = law.control_law_function()
    ref_fn = ref.function(plant.order)
    phi_fn, d_fn = plant.regressor_function(), plant.disturbance_function()
    vdot_fn = vdot_function(verification_loop(plant, des, LawSettings(robust=robust)))
    n, P = plant.order, des.P
    checked = 0
    for _ in range(40):
        t0 = rng.uniform(0, 10)
        x0 = rng.uniform(-1, 1, n)
        w = plant.w_star + rng.uniform(-0.5, 0.5, plant.m)
        u_gp = rng.uniform(-1, 1)
        r0 = float((w - plant.w_star) @ np.asarray(phi_fn(x0)).ravel() - float(d_fn(x0, t0)) + u_gp)
        m_rob = 1.01 * abs(r0)  # the designed gain, held over the tiny interval

        def rhs(t: float, x: np.ndarray, w: np.ndarray = w, u_gp: float = u_gp, m_rob: float = m_rob) -> np.ndarray:
            u = float(u_fn(t, x, w, u_gp, m_rob)[0])
            a = float(plant.w_star @ np.asarray(phi_fn(x)).ravel() + float(d_fn(x, t)))
            return np.append(x[1:], float(plant.gain(x)) * u + a)  # x_n' = a + g(x) u

        def V_at(h: float, x0: np.ndarray = x0, t0: float = t0, rhs=rhs) -> float:  # type: ignore[no-untyped-def]
            x, t, steps = x0.copy(), t0, 4
            dt = h / steps
            for _ in range(steps):  # RK4: O(h^5) error per step, far below the FD error
                k1 = rhs(t, x)
                k2 = rhs(t + dt / 2, x + dt / 2 * k1)
                k3 = rhs(t + dt / 2, x + dt / 2 * k2)
                k4 = rhs(t + dt, x + dt * k3)
                x, t = x + dt / 6 * (k1 + 2 * k2 + 2 * k3 + k4), t + dt
            e = np.asarray(ref_fn(t)[0]).ravel() - x
            return float(e @ P @ e)

        e0 = np.asarray(ref_fn(t0)[0]).ravel() - x0
        if abs(des.Pb @ e0) < 1e-2:  # sgn(s) could switch inside [t0 - h, t0 + h]
            continue
        h = 1e-5
        fd = (V_at(h) - V_at(-h)) / (2 * h)
        u_ref = float(ref_fn(t0)[1])  # r^(n)(t0)
        vdot, *_ = vdot_fn(e0, x0, w - plant.w_star, float(d_fn(x0, t0)), u_gp, u_ref)
        # Central FD error ~ h^2 V'(3) / 6 + eps V / h is ~1e-8 relative here (measured max 7e-8
        # over the five plants, |V'| ~ 5..3000); a wrong sign or term would be O(1) relative.
        assert float(vdot) == pytest.approx(fd, rel=1e-6, abs=1e-5), (t0, x0, w, u_gp)
        checked += 1
    assert checked >= 20


def test_trajectory_fraction_chowdhary2010(paper_plant: Plant) -> None:
    # The paper preset except that the GP hyperparameters are fitted once (at 20 s) and the
    # window then updates with them fixed: the refits cost ~80 % of the run time.
    settings = SimulationSettings(gp=GPSchedule(refit_period=10.0))
    rep = verify(paper_plant, samples=2_000, cases=("b", "d", "e"), settings=settings)
    tb, td, te = rep.trajectories
    assert tb.case == "b" and td.case == "d" and te.case == "e"
    # Case b has no robust term: during learning only the composite V + w~^T G^-1 w~ is a
    # Lyapunov function; in continuous time C' = -e^T S e - 2 w~^T Z^T Z w~ <= 0, and with
    # dt = 1 ms the discrete C decreased at every learning step measured (max step -2e-10).
    assert tb.composite_fraction == 1.0 and tb.composite_max_increase < 0
    # The robust term makes V itself decrease above the noise floor; measured 0.99 (see
    # docs/verification.md); 0.95 leaves room for platform rounding, while chattering
    # counted as decrease-free would give ~0.5-0.7 (case a, or floor 0 in the GP phase).
    for tc in (td, te):
        assert tc.certified_fraction is not None and tc.certified_fraction >= 0.95, tc.to_json()
    assert rep.trajectory_decrease_fraction == min(tc.certified_fraction for tc in rep.trajectories)
    assert tb.V[-1] < 1e-6 * tb.V[0]  # V falls by > 6 decades in case b (measured ~1e-10 relative)


def test_box_validation_names_the_field() -> None:
    with pytest.raises(ClgpError, match="box d"):
        VerificationBox(d=(1.0, -1.0))
    with pytest.raises(ClgpError, match="box e"):
        VerificationBox(e=-1.0)
    with pytest.raises(ClgpError, match="box x"):
        VerificationBox(x=(1.0, float("nan")))
    with pytest.raises(ClgpError, match="box w_tilde"):
        pointwise_check(verification_loop(_speed_drag(), design(1)), samples=10,
                        box=VerificationBox(w_tilde=(1.0, 2.0)))
    with pytest.raises(ClgpError, match="samples"):
        pointwise_check(verification_loop(_speed_drag(), design(1)), samples=0)
    with pytest.raises(ClgpError, match="box u_ref"):
        VerificationBox(u_ref=(2.0, 1.0))


def _speed_drag() -> Plant:
    from clgp_casadi import load_plant

    return load_plant("speed_drag")


def test_same_seed_same_samples(paper_plant: Plant) -> None:
    loop = verification_loop(paper_plant, design(paper_plant))
    a = pointwise_check(loop, samples=1000, seed=3)
    b = pointwise_check(loop, samples=1000, seed=3)
    c = pointwise_check(loop, samples=1000, seed=4)
    assert np.array_equal(a.ratios, b.ratios) and not np.array_equal(a.ratios, c.ratios)


def test_boundary_layer_is_not_certified(paper_plant: Plant) -> None:
    """sat(s / delta) only gives ultimate boundedness: inside the layer V' can be positive."""
    law = LawSettings(robust=RobustSettings(mode="boundary_layer", delta=0.01))
    rep = verify(paper_plant, samples=SAMPLES, law=law, trajectories=False)
    assert rep.pointwise.violations > 0
    assert abs(rep.pointwise.worst["s"]) < 0.01  # every violation sits inside the layer


def test_cli_verify_and_plot(tmp_path, capsys) -> None:  # type: ignore[no-untyped-def]
    from clgp_casadi.cli.verify import add_verify_parser

    parser = argparse.ArgumentParser()
    add_verify_parser(parser.add_subparsers(dest="command"))
    js, png = tmp_path / "v.json", tmp_path / "v.png"
    args = parser.parse_args(["verify", "chowdhary2010", "--samples", "5000", "--json", str(js), "--plot", str(png),
                              "--cases", "b", "--T", "12"])
    assert args.func(args) == 0
    data = json.loads(js.read_text())
    assert REQUIRED_KEYS <= set(data) and data["passed"] and data["samples"] == 5000
    assert data["trajectories"]["b"]["composite_fraction"] == 1.0
    assert png.stat().st_size > 20_000  # two panels at 200 dpi; an empty figure is ~5 kB
    assert "VERIFIED" in capsys.readouterr().out
    bad = parser.parse_args(["verify", "chowdhary2010", "--samples", "5000", "--rho", "-0.5", "--no-trajectories"])
    assert bad.func(bad) == 1
    with pytest.raises(ClgpError):
        args = parser.parse_args(["verify", "chowdhary2010", "--gains=-1,1"])
        args.func(args)
