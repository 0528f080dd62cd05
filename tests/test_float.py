"""``clgp codegen --real float``: every generated number in single precision (``casadi_real`` and the
runtime's ``clgp_real``); the closed loop of ``make sim`` against the double build of the same project."""
from __future__ import annotations

import json
import shutil
import subprocess
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

import pytest

from clgp_casadi.c_compiler import find_compiler
from clgp_casadi.codegen.controller import generate_controller
from clgp_casadi.codegen.deployment import Deployment
from clgp_casadi.gp.regression import GPSettings
from clgp_casadi.gp.schedule import GPSchedule
from clgp_casadi.simulation import SimulationSettings

pytestmark = pytest.mark.skipif(find_compiler("gcc") is None or shutil.which("make") is None,
                                reason="gcc and make needed")


#: Orders 1 to 4 and a multi-input plant (each model is two builds and 30 s runs of its project, about
#: 10 s of the suite): the paper plant, speed_drag (order 1), dc_motor_pendulum (3), flexible_joint (4)
#: and the two-link arm; the others' float builds differ from these in the regressor only
FLOAT_MODELS = ["chowdhary2010", "speed_drag", "dc_motor_pendulum", "flexible_joint", "two_link_arm"]


def build_and_run(out: Path, plant: str) -> subprocess.CompletedProcess[str]:
    subprocess.run(["make", "-s", "-C", str(out), "sim"], check=True, capture_output=True, timeout=900)
    return subprocess.run([str(out / f"{plant}_sim")], capture_output=True, text=True, timeout=900, check=False)


@pytest.fixture(scope="module")
def runs(tmp_path_factory: pytest.TempPathFactory) -> dict[tuple[str, str], dict]:
    """Case e with the default settings (T = 30 s, N = 100), every bundled model, double and float."""
    root = tmp_path_factory.mktemp("float")
    jobs = [(p, r) for p in FLOAT_MODELS for r in ("double", "float")]
    for p, r in jobs:
        generate_controller(p, root / f"{p}-{r}", deployment=Deployment(real=r))
    with ThreadPoolExecutor(2) as pool:  # the machine's two cores
        procs = list(pool.map(lambda job: build_and_run(root / f"{job[0]}-{job[1]}", job[0]), jobs))
    out = {}
    for job, proc in zip(jobs, procs):
        assert proc.returncode == 0, (job, proc.stderr)
        out[job] = json.loads(proc.stdout)
    return out


@pytest.mark.parametrize("plant", FLOAT_MODELS)
def test_float_tracks_within_5_percent_of_double(runs: dict[tuple[str, str], dict], plant: str) -> None:
    d, f = runs[(plant, "double")], runs[(plant, "float")]
    # float tracks at most 5 % worse than double over the run ...
    assert f["avg_tracking_error_pct"] < 1.05 * d["avg_tracking_error_pct"], (plant, d, f)
    # ... and within 5 % either way before the GP compensates: there only precision differs. In
    # the GP phase float's refit may land on other hyperparameters (speed_drag: 613 likelihood
    # evaluations against double's 184, the float LML's round-off at cond(K) ~ 1e6), which
    # track better there (0.0086 vs 0.0123 %): not a loss of precision, so not held to 5 %
    for phase in list(d["phase_tracking_error_pct"])[:2]:
        fd, ff = d["phase_tracking_error_pct"][phase], f["phase_tracking_error_pct"][phase]
        assert abs(ff - fd) < 0.05 * fd, (plant, phase, fd, ff)
    # the same schedule ran: every refit, every window update; the stack filled
    assert (f["gp"]["fits"], f["gp"]["window_updates"]) == (d["gp"]["fits"], d["gp"]["window_updates"])
    assert f["stack"]["size"] == d["stack"]["size"]
    # float's controller holds the same arrays in half the bytes (plus alignment of the ints)
    assert f["controller_bytes"] < 0.55 * d["controller_bytes"]


def test_float_files_are_float(tmp_path: Path) -> None:
    out = tmp_path / "f"
    generate_controller("chowdhary2010", out, deployment=Deployment(real="float"), gp_points=10)
    assert "#define casadi_real float" in (out / "chowdhary2010_controller.c").read_text()
    assert "#define casadi_real float" in (out / "chowdhary2010_plant.c").read_text()
    assert "#define CLGP_REAL_FLOAT 1" in (out / "clgp_learner_config.h").read_text()
    generate_controller("chowdhary2010", tmp_path / "d", gp_points=10)
    assert "#define CLGP_REAL_FLOAT 0" in (tmp_path / "d" / "clgp_learner_config.h").read_text()


def test_float_refuses_a_window_it_cannot_factor(tmp_path: Path) -> None:
    # sf2 = 1e-40 is a normal double but subnormal in float (below FLT_MIN = 1.2e-38): no
    # jitter is representable relative to such kernel values, so float's learner refuses the
    # window at the first refit (CLGP_ERR_PRECISION; make sim says why, exit 1) while the
    # double build runs the same settings (no configured jitter: only the relative loop acts)
    settings = SimulationSettings(T=4.0, learning_end=1.0, disturbance_start=1.0,
                                  gp=GPSchedule(data_start=1.0, sample_period=0.05, compensate_start=2.0,
                                                window=10, fit=GPSettings(jitter=0.0)))
    codes = {}
    for real in ("double", "float"):
        out = tmp_path / real
        generate_controller("chowdhary2010", out, settings=settings, deployment=Deployment(real=real),
                            fixed_hyperparameters=((1e3, 1e3), 1e-40, 1e-44))
        proc = build_and_run(out, "chowdhary2010")
        codes[real] = (proc.returncode, proc.stderr)
    assert codes["double"][0] == 0, codes["double"][1]
    assert codes["float"][0] == 1, codes["float"]
    assert "the GP window cannot be factored in float" in codes["float"][1]
    assert "at t = 1.999 s" in codes["float"][1]  # the first refit: after sample k = 1999
