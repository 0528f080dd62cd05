"""Smoke tests: every script in examples/ runs and gives sensible numbers."""
from __future__ import annotations

import importlib.util
import shutil
import subprocess
import sys
from pathlib import Path
from types import ModuleType

import numpy as np
import pytest

from clgp_casadi import load_plant, simulate

EXAMPLES = Path(__file__).resolve().parent.parent / "examples"


def _load(name: str) -> ModuleType:
    spec = importlib.util.spec_from_file_location(f"example_{name}", EXAMPLES / f"{name}.py")
    assert spec is not None and spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def test_simulate_user_plant(tmp_path: Path) -> None:
    m = _load("simulate_user_plant").main(str(tmp_path))
    assert m["avg_tracking_error_pct"] < 1.0
    np.testing.assert_allclose(m["w_final"][0], -9.81, rtol=1e-2)  # the dominant weight is learned
    assert (tmp_path / "my_pendulum_case_e.png").stat().st_size > 10_000


def test_tutorial_plant_file_case_e() -> None:
    m = simulate(load_plant(str(EXAMPLES / "my_jerk.py")), "e").metrics
    assert m["param_error_pct_end_of_learning"] < 1.0
    assert m["phase_tracking_error_pct"]["20-30"] < m["phase_tracking_error_pct"]["0-10"]


@pytest.mark.skipif(shutil.which("gcc") is None, reason="gcc is needed to compile the generated C")
def test_codegen_and_call(tmp_path: Path) -> None:
    from clgp_casadi import generate_controller
    from clgp_casadi.codegen.controller import example_inputs

    u = _load("codegen_and_call").main(str(tmp_path))
    # the in-process CasADi step on the same example inputs: the compiled C agrees to round-off
    step = generate_controller("chowdhary2010", tmp_path / "ref", gp_points=100).functions["step"]
    u_ref = float(step(*example_inputs(step))[0])
    assert np.isfinite(u) and u == pytest.approx(u_ref, rel=1e-12, abs=1e-14)


def test_sklearn_callback_compensator() -> None:
    pytest.importorskip("sklearn")
    r = _load("sklearn_callback_compensator").main()
    # u = (law without u_GP) - u_GP exactly: the law is affine in u_GP with slope -1
    assert r["u"] == pytest.approx(r["u_without_gp"] - r["u_gp"], rel=1e-12, abs=1e-12)
    # the GP learned d(x) = cos(x1) + x2 from 80 noisy points (noise 1e-2) on the box
    assert abs(r["u_gp"] - r["d"]) < 0.05


def test_campaign_config_is_valid() -> None:
    from clgp_casadi.campaign.config import load_config

    config = load_config(EXAMPLES / "campaign.toml")
    # 2 plants x 2 gamma x 2 rho x 2 seeds, as the file's comment says
    assert len(config.runs) == 16
    assert {r.plant for r in config.runs} == {"chowdhary2010", "wing_rock"}
    assert {r.law.gamma for r in config.runs} == {1.0, 3.0} and {r.law.robust.rho for r in config.runs} == {0.01, 0.1}


def test_examples_run_as_scripts(tmp_path: Path) -> None:
    proc = subprocess.run([sys.executable, str(EXAMPLES / "simulate_user_plant.py"), str(tmp_path)],
                          capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stderr
    assert "average tracking error" in proc.stdout
