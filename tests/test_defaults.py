"""Defaults that scale with the order: every bundled model and random plants of order 1-8 run
case b at the default design, CL step and reference without divergence; design and codegen
refuse an unusable P."""
from __future__ import annotations

import casadi as ca
import numpy as np
import pytest

from clgp_casadi import ClgpError, Plant, bundled_models, load_plant, simulate
from clgp_casadi.simulation import SimulationSettings


def random_plant(n: int, seed: int) -> Plant:
    """Order n, three regressor entries drawn from a pool of typical nonlinearities, random w*."""
    rng = np.random.default_rng(seed)
    pool = [lambda x: ca.sin(x[0]), lambda x: x[n - 1], lambda x: x[0], lambda x: ca.fabs(x[n - 1]) * x[n - 1],
            lambda x: ca.cos(x[0]) * x[n - 1], lambda x: 1.0, lambda x: ca.tanh(x[max(n - 2, 0)]),
            lambda x: x[0] * x[n - 1]]
    idx = rng.choice(len(pool), size=3, replace=False)
    w = rng.uniform(0.2, 2.0, 3) * rng.choice([-1.0, 1.0], 3)
    return Plant(name=f"random{n}_{seed}", order=n, regressor=lambda x: [pool[i](x) for i in idx],
                 w_true=w.tolist())


@pytest.mark.filterwarnings("ignore::clgp_casadi.diagnostics.ConvergenceWarning")  # poorly excited models warn
@pytest.mark.parametrize("name", bundled_models())
def test_bundled_model_case_b_at_defaults(name: str) -> None:
    m = simulate(load_plant(name), "b", settings=SimulationSettings(T=10.0)).metrics
    assert np.isfinite(m["avg_tracking_error_pct"]) and m["avg_tracking_error_pct"] < 10.0
    assert np.all(np.isfinite(m["w_final"]))


@pytest.mark.filterwarnings("ignore:predicted parameter error")  # expected for a 2 s learning window
@pytest.mark.parametrize("n", range(1, 9))
@pytest.mark.parametrize("seed", [0, 1])
def test_random_plant_case_b_at_defaults(n: int, seed: int) -> None:
    """T = 2 s: the explicit step with the old design diverged before 0.15 s on these (orders >= 4),
    during the initial transient where x_n and lambda_max(Z^T Z) are largest."""
    m = simulate(random_plant(n, seed), "b", settings=SimulationSettings(T=2.0)).metrics
    # the initial error x_ref(0) - x(0) decays through n poles at -3: a bounded transient
    assert np.isfinite(m["avg_tracking_error_pct"]) and m["avg_tracking_error_pct"] < 100.0
    assert np.abs(m["w_final"]).max() < 100.0


def test_codegen_refuses_an_unusable_P(tmp_path) -> None:  # type: ignore[no-untyped-def]
    from clgp_casadi.codegen.controller import generate_controller

    plant = Plant(name="order16", order=16, regressor=lambda x: [ca.sin(x[0]), x[15]], w_true=[1.0, -0.5])
    with pytest.raises(ClgpError, match="^P: is not positive definite"):
        generate_controller(plant, tmp_path / "c")
    assert not (tmp_path / "c").exists() or not any((tmp_path / "c").iterdir())
