"""MuJoCo's ``InvertedPendulum-v5`` (gymnasium) driven by :class:`clgp_casadi.Controller`.

The env is a cart-pole: a cart on a slider (range +-1 m, damping 1) carrying a hinged pole
(range +-90 deg, damping 1), one motor on the slider (force 100 a, a in [-3, 3]). A SISO law
of relative degree 2 controls one output; here the pole angle theta (upright 0). From the
model file (``inverted_pendulum.xml``: the masses and inertia MuJoCo computes from the
geoms), eliminating the cart's acceleration from the two equations of motion gives

    theta'' = w*^T phi(theta, theta') + g(theta) a + d,      Delta = J - (m l cos theta)^2 / (M + m)
    phi = [sin(theta), theta', cos(theta) sin(theta) theta'^2] / Delta,   g = -100 m l cos(theta) / ((M + m) Delta)

with w* = [m g l, -b, -(m l)^2 / (M + m)] (b the hinge damping) and d = m l b cos(theta) x' /
((M + m) Delta): the slider's damping acting through the cart velocity x', a state the SISO
law does not see. d, the rail's end stops, MuJoCo's RK4 and the pole's tiny off-axis centre
of mass are what the GP and the robust term absorb. The cart is the zero dynamics: it is not
controlled (for theta = r(t) its acceleration is x'' = g theta - (J / (m l)) theta'' up to
damping), so the reference must stay small for the cart to stay on the rail; the report
shows its excursion.

    python examples/mujoco_inverted_pendulum.py      # cases c and e, 30 s each
"""
from __future__ import annotations

import sys
from typing import Any

import casadi as ca
import numpy as np

from clgp_casadi import Controller, Plant, SimulationSettings, design
from clgp_casadi.actuator import ActuatorSettings
from clgp_casadi.reference import Reference
from clgp_casadi.sensing import SensorSettings

AMPLITUDE = 0.02  # rad: the cart's excursion grows with it (module docstring)
POLES = (-8.0, -10.0)  # the pole loop's error dynamics, well above the cart loop's
CART_GAINS = (1.0, 2.0)  # k_p, k_d of the outer loop: x'' ~ -(k_p x + k_d x'), both poles at -1
SETTINGS = SimulationSettings(T=30.0, dt=1e-3, sensors=SensorSettings(accel="estimated"),
                              actuator=ActuatorSettings(u_max=3.0))


def model_constants() -> dict[str, float]:
    """M, m, l, J and the hinge damping b, read from MuJoCo's compiled ``inverted_pendulum.xml``."""
    import gymnasium as gym

    env = gym.make("InvertedPendulum-v5")
    mdl = env.unwrapped.model
    m, M = float(mdl.body_mass[2]), float(mdl.body_mass[1])
    l = float(mdl.body_ipos[2][2])  # the pole's centre of mass above the hinge
    J = float(mdl.body_inertia[2][1]) + m * l**2  # about the hinge axis (y)
    env.close()
    return {"M": M, "m": m, "l": l, "J": J, "b": float(mdl.dof_damping[1]), "g": 9.81,
            "gear": float(mdl.actuator_gear[0][0])}


def make_plant(w_true: list[float] | None = None, c: dict[str, float] | None = None) -> Plant:
    """The pole angle's chain as the user models it (``w_true=None`` for the env)."""
    c = c or model_constants()
    Mt, ml = c["M"] + c["m"], c["m"] * c["l"]

    def delta(x: ca.SX) -> ca.SX:
        return c["J"] - (ml * ca.cos(x[0])) ** 2 / Mt

    return Plant(name="mujoco_pole", order=2, w_true=w_true,
                 regressor=lambda x: [ca.sin(x[0]) / delta(x), x[1] / delta(x),
                                      ca.cos(x[0]) * ca.sin(x[0]) * x[1] ** 2 / delta(x)],
                 input_gain=lambda x: -c["gear"] * ml * ca.cos(x[0]) / (Mt * delta(x)),
                 description="MuJoCo InvertedPendulum-v5, the pole angle (SISO)")


def true_weights(c: dict[str, float]) -> list[float]:
    """w* of the model: [m g l, -b, -(m l)^2 / (M + m)]."""
    ml = c["m"] * c["l"]
    return [ml * c["g"], -c["b"], -ml**2 / (c["M"] + c["m"])]


def reference() -> Reference:
    """r(t) = 0.02 sin t."""
    return Reference(lambda t: AMPLITUDE * ca.sin(t), label="0.02 sin t")


def run(case: str = "e", settings: SimulationSettings = SETTINGS, seed: int = 0,
        cart: tuple[float, float] | None = CART_GAINS) -> dict[str, Any]:
    """``settings.T`` of the env at the controller's dt (MuJoCo's RK4, one step per sample).

    With ``cart = (k_p, k_d)`` the pole's reference at each sample is ``r(t) - (k_p x + k_d
    x') / g`` (the outer loop that keeps the cart on the rail, ``runtime_reference``), its
    derivatives those of r(t); ``cart=None`` is the pole-angle loop alone.
    """
    import gymnasium as gym

    env = gym.make("InvertedPendulum-v5").unwrapped  # no TimeLimit / |theta| > 0.2 termination
    env.model.opt.timestep = settings.dt
    env.frame_skip = 1
    env.reset(seed=seed)
    plant = make_plant()
    ctrl = Controller(plant, case, settings=settings, design=design(plant, poles=POLES), reference=reference(),
                      runtime_reference=cart is not None)
    K = settings.steps()
    t = np.arange(K + 1) * settings.dt
    obs = env._get_obs()
    X, U, W, R = np.zeros((K + 1, 4)), np.zeros(K), np.zeros((K + 1, 3)), AMPLITUDE * np.sin(t)
    for k in range(K):
        X[k], W[k] = obs, ctrl.w
        if cart is None:
            U[k] = ctrl.step(t[k], (obs[1], obs[3]))
        else:
            R[k] -= (cart[0] * obs[0] + cart[1] * obs[2]) / 9.81
            # r', r'' of the sine alone: the slow correction's derivatives are left out (a
            # one-sample difference of x' feeds u back into r' and destabilizes the loop)
            r = (R[k], AMPLITUDE * np.cos(t[k]), -AMPLITUDE * np.sin(t[k]))
            U[k] = ctrl.step(t[k], (obs[1], obs[3]), r=r)
        obs, *_ = env.step(np.array([U[k]]))
    X[K], W[K] = obs, ctrl.w
    if cart is not None:
        R[K] -= (cart[0] * obs[0] + cart[1] * obs[2]) / 9.81
    env.close()
    return {"t": t, "x": X, "u": U, "w": W, "r": R, "controller": ctrl}


def phase_errors(t: np.ndarray, y: np.ndarray, r: np.ndarray, edges: tuple[float, ...] = (0, 10, 20, 30)) -> list:
    """Mean |y - r| per phase in % of max |r| (the ``phase_tracking_error_pct`` of simulate)."""
    amp = float(np.max(np.abs(r))) or 1.0
    err = 100.0 * np.abs(y - r) / amp
    return [float(np.mean(err[(t >= a - 1e-12) & ((t < b - 1e-12) if b < edges[-1] else (t <= b + 1e-12))]))
            for a, b in zip(edges[:-1], edges[1:])]


def main(argv: list[str] | None = None) -> dict[str, Any]:
    out = {}
    for case in argv or ["c", "e"]:
        r = run(case)
        t, X = r["t"], r["x"]
        ph = phase_errors(t, X[:, 1], r["r"])
        out[case] = {"phases": ph, "cart_max": float(np.abs(X[:, 0]).max()), "w": r["w"][-1].tolist(),
                     "u_max": float(np.abs(r["u"]).max())}
        print(f"case {case}: tracking per phase (% of {AMPLITUDE}): " + ", ".join(f"{p:.2f}" for p in ph)
              + f"; max |cart| {out[case]['cart_max']:.3f} m; w = {np.round(r['w'][-1], 3).tolist()}")
    print(f"w* of the model file: {np.round(true_weights(model_constants()), 3).tolist()}")
    return out


if __name__ == "__main__":
    main(sys.argv[1:])
