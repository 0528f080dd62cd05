"""Plug a scikit-learn GP into the control law as a CasADi Callback (prototyping path).

Run: python examples/sklearn_callback_compensator.py

A scikit-learn GaussianProcessRegressor is fitted on the residual acceleration of the
paper's plant, wrapped as a ``ca.Callback`` (``CallbackCompensator``), and the control law
is evaluated with u_GP from it: the Callback composes with any CasADi Function.
"""
import casadi as ca
import numpy as np
from sklearn.gaussian_process import GaussianProcessRegressor
from sklearn.gaussian_process.kernels import RBF, ConstantKernel, WhiteKernel

from clgp_casadi import CallbackCompensator, Reference, design, load_plant
from clgp_casadi.control_law import ControlLaw


def main() -> dict[str, float]:
    plant = load_plant("chowdhary2010")
    rng = np.random.default_rng(0)
    X = rng.uniform(-0.6, 0.6, size=(80, 2))
    d = plant.disturbance_function()
    # target: the residual d - w~^T phi (w~ = 0 here), measured with a little sensor noise
    y = np.array([float(d(x, 0.0)) for x in X]) + 1e-2 * rng.normal(size=len(X))
    model = GaussianProcessRegressor(ConstantKernel() * RBF([1.0, 1.0]) + WhiteKernel(1e-4),
                                     random_state=0).fit(X, y)
    comp = CallbackCompensator(model, n=2)               # ca.Callback around model.predict
    law = ControlLaw(plant, design(plant), Reference.sinusoid())
    x = ca.MX.sym("x", 2)
    t = ca.MX.sym("t")
    u = law.control_law_function()(t, x, plant.w_star, comp(x), 0.0)[0]
    f = ca.Function("u_with_sklearn_gp", [t, x], [u])
    x0 = np.array([0.1, 0.3])
    u0 = float(f(0.5, x0))
    u_gp = float(model.predict(x0[None, :])[0])
    d0 = float(d(x0, 0.5))
    print(f"u = {u0:.6f} with u_GP = {u_gp:.6f} from scikit-learn (true d = {d0:.6f})")
    return {"u": u0, "u_gp": u_gp, "d": d0, "u_without_gp": float(law.control_law_function()(0.5, x0, plant.w_star,
                                                                                           0.0, 0.0)[0])}


if __name__ == "__main__":
    main()
