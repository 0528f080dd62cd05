"""A known input gain g(x): x_n' = w*^T phi(x) + g(x) u + d; the law divides by g."""
from __future__ import annotations

import casadi as ca
import numpy as np
import pytest

from clgp_casadi import ClgpError, Plant, SimulationSettings, load_plant, simulate
from clgp_casadi.actuator import ActuatorSettings
from clgp_casadi.control_law import LawSettings
from clgp_casadi.design import design
from clgp_casadi.diagnostics import InputGainWarning
from clgp_casadi.sensing import SensorSettings
from clgp_casadi.verification.box import VerificationBox
from clgp_casadi.verification.pointwise import pointwise_check, verification_loop


def _plant(gain: object) -> Plant:
    return Plant(name="g_test", order=2, regressor=lambda x: [ca.sin(x[0]), x[1]], w_true=[1.0, -0.5],
                 input_gain=gain)  # type: ignore[arg-type]


@pytest.mark.parametrize("gain, match", [
    (0.0, "identically zero"),
    (lambda x: 0 * x[0], "identically zero"),
    (lambda x: x[0], r"nonzero at x = 0, got g\(0\) = 0"),
    (lambda x: [1.0, x[0]], "must be a scalar"),
    (lambda x: ca.SX.sym("k") * x[0] + 1, "unknown symbols"),
    (lambda x: 1 / x[0], "finite and nonzero at x = 0"),
])
def test_bad_input_gain_is_one_clear_error(gain: object, match: str) -> None:
    with pytest.raises(ClgpError, match=match) as info:
        _plant(gain)
    assert info.value.field == "input_gain"


def test_gain_vanishing_in_the_verification_box_is_a_clear_error() -> None:
    p = _plant(lambda x: ca.cos(x[0]))  # zero at x1 = pi/2 < 2, the default box half-width
    loop = verification_loop(p, design(p), LawSettings())
    with pytest.raises(ClgpError, match="input_gain: changes sign in the verification box"):
        pointwise_check(loop, samples=200)
    touching = _plant(lambda x: 1 - x[0] ** 2 / 4)  # zero at |x1| = 2: the grid has the box corners
    with pytest.raises(ClgpError, match="input_gain: vanishes in the verification box"):
        pointwise_check(verification_loop(touching, design(touching), LawSettings()), samples=200)
    rep = pointwise_check(loop, samples=2000, box=VerificationBox(x=1.2))  # |x1| <= 1.2 < pi/2: fine
    assert rep.violations == 0


@pytest.mark.filterwarnings("ignore::clgp_casadi.diagnostics.ConvergenceWarning")  # learning is not tested here
def test_law_divides_by_the_gain_in_simulation() -> None:
    """g(x_meas) u = u_FBL + u_SFB + u_ref - u_GP - u_rob sample by sample (noisy case e)."""
    p = load_plant("cart_pole")
    sens = SensorSettings(meas_noise=(1e-3,), seed=2)
    r = simulate(p, "e", settings=SimulationSettings(T=21.0, sensors=sens))
    K = r.u.size
    x_meas = r.x[:-1] + sens.noise_samples(K, 2)[:, :2]
    g = np.asarray(p.input_gain_function().map(K)(x_meas.T)).ravel()
    t = r.terms
    v = t["u_fbl"] + t["u_sfb"] + t["u_ref"] - t["u_gp"] - t["u_rob"]
    np.testing.assert_allclose(g * r.u, v, rtol=1e-12, atol=1e-12)  # rounding of one division
    assert np.ptp(g) > 0.1  # the gain really varies along the run


@pytest.mark.parametrize("accel", ["measured", "estimated"])
def test_learning_with_a_gain_converges(accel: str) -> None:
    """CL (and integral CL, whose target needs int g(x) u) learns w* of the cart-pole.

    The reference excites the second regressor weakly (x2^2 sin x1 cos x1 / D): 20 s of
    learning (time constant ~ 1 / (3 lambda_min) ~ 3 s) leaves < 1 % error if the targets are
    right; a target that ignored g (off by a factor ~ -1.3..-0.8) would leave O(100 %).
    """
    p = load_plant("cart_pole")
    r = simulate(p, "b", settings=SimulationSettings(T=20.0, learning_end=20.0,
                                                     sensors=SensorSettings(accel=accel)))
    assert r.metrics["param_error_pct_end_of_learning"] < 1.0


def test_a_run_that_leaves_the_gain_region_says_so() -> None:
    """Cart-pole with |F| <= 3 N and w(0) = 0: the pole falls past horizontal, where g = 0."""
    p = load_plant("cart_pole")
    with pytest.warns(InputGainWarning, match=r"input gain g\(x\) changed sign at t = "):
        r = simulate(p, "b", settings=SimulationSettings(T=3.0, actuator=ActuatorSettings(u_max=3.0)))
    assert any("changed sign" in w for w in r.metrics["warnings"])
    assert np.max(np.abs(r.x[:, 0])) > np.pi / 2  # it really left |x1| < pi/2
