"""``clgp codegen --fmu``: the controller and the plant as FMI 2.0 co-simulation FMUs, checked
with FMPy (its validator, and a co-simulation master on FMU2Slave that connects the two and
is compared with ``simulate``)."""
from __future__ import annotations

import shutil
import zipfile
from dataclasses import replace
from pathlib import Path

import casadi as ca
import numpy as np
import pytest

from clgp_casadi import load_plant, simulate
from clgp_casadi.actuator import ActuatorSettings
from clgp_casadi.c_compiler import find_compiler
from clgp_casadi.cli import main
from clgp_casadi.codegen.controller import generate_controller
from clgp_casadi.codegen.deployment import Deployment
from clgp_casadi.codegen.fmu import controller_variables, plant_variables
from clgp_casadi.errors import ClgpError
from clgp_casadi.gp.schedule import GPSchedule
from clgp_casadi.sensing import SensorSettings
from clgp_casadi.simulation import SimulationSettings

fmpy = pytest.importorskip("fmpy", reason="the fmu extra (FMPy) is not installed")
from fmpy.fmi2 import FMU2Slave  # noqa: E402
from fmpy.validation import validate_fmu  # noqa: E402

pytestmark = [
    pytest.mark.skipif(find_compiler("gcc") is None, reason="gcc needed to build the FMU binaries"),
    # the compressed schedule learns for 2.5 s: the predicted-error warning is expected (it is
    # tested in the diagnostics tests); these tests compare the FMUs with simulate, not learning
    pytest.mark.filterwarnings("ignore::clgp_casadi.diagnostics.ConvergenceWarning"),
]
#: Case e on a 5 s schedule (all phases; 6 refits of a 20-point window).
SHORT = SimulationSettings(T=5.0, learning_end=2.5, disturbance_start=2.5,
                           gp=GPSchedule(data_start=2.5, sample_period=0.05, compensate_start=3.0, window=20,
                                         refit_period=0.4))
PLANT = "chowdhary2010"


@pytest.fixture(scope="module")
def project(tmp_path_factory) -> Path:  # type: ignore[no-untyped-def]
    out = tmp_path_factory.mktemp("fmu") / "c"
    generate_controller(PLANT, out, settings=SHORT, deployment=Deployment(fmu=True))
    return out


class Slave:
    """One FMU instantiated with FMPy, its variables by name."""

    def __init__(self, path: Path, tmp: Path) -> None:
        """``path``: an .fmu, or a directory holding one unzipped."""
        md = fmpy.read_model_description(str(path))
        self.md = md
        self.dir = str(path) if path.is_dir() else fmpy.extract(str(path), unzipdir=str(tmp / path.stem))
        self.fmu = FMU2Slave(guid=md.guid, unzipDirectory=self.dir, modelIdentifier=md.coSimulation.modelIdentifier,
                             instanceName=path.stem)
        self.vr = {v.name: v.valueReference for v in md.modelVariables}
        self.fmu.instantiate()
        self.fmu.setupExperiment(startTime=0.0)
        self.fmu.enterInitializationMode()

    def get(self, *names: str) -> list[float]:
        return self.fmu.getReal([self.vr[n] for n in names])

    def set(self, names: list[str], values: list[float]) -> None:
        self.fmu.setReal([self.vr[n] for n in names], values)


def channel(md: object, name: str) -> list[str]:
    """The variables of one per-channel quantity in value-reference order: ``a``, or ``a[1]``, ``a[2]``, .."""
    return [v.name for v in md.modelVariables if v.name == name or v.name.startswith(f"{name}[")]  # type: ignore[attr-defined]


def co_simulate(project: Path, tmp: Path, K: int, suffix: str = ".fmu", name: str = PLANT) -> dict[str, np.ndarray]:
    """The master: Gauss-Seidel, plant outputs -> controller inputs -> u -> plant, then both step."""
    ctrl, plant = (Slave(project / f"{name}_{m}{suffix}", tmp) for m in ("controller", "plant"))
    dt = float(ctrl.md.defaultExperiment.stepSize)
    xs, ws = channel(plant.md, "x"), channel(ctrl.md, "w")
    sensors, us = [*xs, *channel(plant.md, "a")], channel(ctrl.md, "u")
    assert sensors == [*xs, *channel(ctrl.md, "a")] and us == channel(plant.md, "u")  # the two FMUs' channels agree
    plant.fmu.exitInitializationMode()
    ctrl.set(sensors, plant.get(*sensors))  # the first measured state initializes the learner
    ctrl.fmu.exitInitializationMode()
    X, W, U = [plant.get(*xs)], [ctrl.get(*ws)], []
    for k in range(K):
        ctrl.set(sensors, plant.get(*sensors))
        U.append(ctrl.get(*us))
        plant.set(us, U[-1])
        ctrl.fmu.doStep(k * dt, dt)
        plant.fmu.doStep(k * dt, dt)
        X.append(plant.get(*xs))
        W.append(ctrl.get(*ws))
    for s in (ctrl, plant):
        s.fmu.terminate()
        s.fmu.freeInstance()
    return {"X": np.array(X), "W": np.array(W), "U": np.array(U)[:, 0] if len(us) == 1 else np.array(U)}


@pytest.mark.parametrize("model", ["controller", "plant"])
def test_fmpy_validation_reports_nothing(project: Path, model: str) -> None:
    assert validate_fmu(str(project / f"{PLANT}_{model}.fmu")) == []


@pytest.mark.parametrize("model", ["controller", "plant"])
def test_the_fmu_holds_its_sources_and_a_binary(project: Path, model: str) -> None:
    with zipfile.ZipFile(project / f"{PLANT}_{model}.fmu") as zf:
        names = set(zf.namelist())
        md = zf.read("modelDescription.xml").decode()
    ident = f"{PLANT}_{model}"
    assert f"binaries/linux64/{ident}.so" in names
    listed = [line.split('"')[1] for line in md.splitlines() if "<File name=" in line]
    assert listed and all(f"sources/{c}" in names for c in listed)
    assert {"sources/clgp_fmi.c", f"sources/clgp_fmu_{model}.c", f"sources/{ident}.c"} <= names
    # the controller knows the law only: the true plant (w*, d) is not compiled into it
    assert (f"sources/{PLANT}_plant.c" in names) == (model == "plant")
    # the FMI headers are the importer's, never shipped
    assert not any(Path(n).name.startswith("fmi2") for n in names)
    # one communication step is the generated sample time
    assert f'stepSize="{SHORT.dt!r}"' in md and f'stopTime="{SHORT.T!r}"' in md


def test_co_simulation_reproduces_simulate_case_e(project: Path, tmp_path: Path) -> None:
    py = simulate(load_plant(PLANT), "e", settings=SHORT)
    got = co_simulate(project, tmp_path, len(py.t) - 1)
    assert py.metrics["gp"]["fits"] > 0  # the refits ran inside fmi2DoStep
    # the same C (runtime, generated functions) called in the order of clgp_sim_run, compiled
    # with the same flags (-O3, no fast-math): bit-identical, stronger than the 1e-9 asked for
    np.testing.assert_array_equal(got["X"], py.x)
    np.testing.assert_array_equal(got["W"], py.w)
    np.testing.assert_array_equal(got["U"], py.terms["u_applied"])


@pytest.mark.filterwarnings("ignore::clgp_casadi.diagnostics.SaturationWarning")  # the limit is meant to bite
def test_limited_delayed_actuator_without_accel_sensor(tmp_path: Path) -> None:
    """The other paths of the two FMUs: a third-order plant, clgp_step's actuator limits and
    delay (the plant FMU's transport delay line), the observer instead of the a input."""
    plant = load_plant("flexible_joint")
    base = replace(SHORT, sensors=SensorSettings(accel="estimated"))
    u = simulate(plant, "e", settings=base).u
    s = replace(base, actuator=ActuatorSettings(u_max=0.5 * float(np.max(np.abs(u))), delay=2))
    generate_controller(plant, tmp_path / "c", settings=s, deployment=Deployment(fmu=True))
    py = simulate(plant, "e", settings=s)
    assert py.metrics["saturated_fraction"] > 0.01  # the limit bites
    got = co_simulate(tmp_path / "c", tmp_path, len(py.t) - 1, name="flexible_joint")
    # the same C in the same order (as make sim): bit-identical
    np.testing.assert_array_equal(got["X"], py.x)
    np.testing.assert_array_equal(got["W"], py.w)


def test_runtime_reference(tmp_path: Path) -> None:
    """runtime_reference: the controller FMU feeds clgp_step r_ref from the generated reference."""
    generate_controller(PLANT, tmp_path / "c", settings=SHORT, runtime_reference=True,
                        deployment=Deployment(fmu=True))
    py = simulate(load_plant(PLANT), "e", settings=SHORT)
    got = co_simulate(tmp_path / "c", tmp_path, len(py.t) - 1)
    # r_ref from the generated reference instead of r(t) inside the step: the same values up to
    # the round-off of a differently ordered expression graph (as make sim's, tested there)
    np.testing.assert_allclose(got["X"], py.x, rtol=1e-9, atol=1e-12)
    np.testing.assert_allclose(got["W"], py.w, rtol=1e-9, atol=1e-12)



def test_one_channel_keeps_its_variables() -> None:
    """A single-input plant's FMUs keep the names and value references of the C files' tables."""
    ctrl = [(v.name, v.vr, v.causality) for v in controller_variables(2, (0.0, 0.0))]
    assert ctrl == [("x[1]", 0, "input"), ("x[2]", 1, "input"), ("a", 2, "input"), ("u", 3, "output"),
                    ("w[1]", 4, "output"), ("w[2]", 5, "output"), ("w0[1]", 6, "parameter"),
                    ("w0[2]", 7, "parameter"), ("status", 0, "output"), ("faults", 1, "output")]
    plant = [(v.name, v.vr, v.causality) for v in plant_variables(2, (0.0, 0.0), 1.0, -1)]
    assert plant == [("u", 0, "input"), ("x[1]", 1, "output"), ("x[2]", 2, "output"), ("a", 3, "output"),
                     ("x0[1]", 4, "parameter"), ("x0[2]", 5, "parameter"), ("d_scale", 6, "parameter"),
                     ("k_dist", 0, "parameter")]


@pytest.mark.parametrize("name", ["two_link_arm", "surface_vessel"])
def test_multi_input_co_simulation_reproduces_simulate(tmp_path: Path, name: str) -> None:
    """p channels (docs/theory.md section 9): a[1..p] and u[1..p] between the two FMUs."""
    plant = load_plant(name)
    generate_controller(plant, tmp_path / "c", settings=SHORT, deployment=Deployment(fmu=True))
    nu, n = len(plant.orders), plant.n
    for model in ("controller", "plant"):
        assert validate_fmu(str(tmp_path / "c" / f"{name}_{model}.fmu")) == []
    md = fmpy.read_model_description(str(tmp_path / "c" / f"{name}_controller.fmu"))
    vr = {v.name: v.valueReference for v in md.modelVariables}
    # the layout of clgp_fmu_controller.c: x, then a[c] at n + c - 1, u[c] at n + p + c - 1, w at n + 2p
    assert [vr[f"a[{c + 1}]"] for c in range(nu)] == list(range(n, n + nu)) and "a" not in vr
    assert [vr[f"u[{c + 1}]"] for c in range(nu)] == list(range(n + nu, n + 2 * nu)) and vr["w[1]"] == n + 2 * nu
    py = simulate(plant, "e", settings=SHORT)
    got = co_simulate(tmp_path / "c", tmp_path, len(py.t) - 1, name=name)
    assert py.metrics["gp"]["fits"] > 0 and got["U"].shape == (len(py.t) - 1, nu)
    # the same C in the order of clgp_sim_run, as for one channel: bit-identical
    np.testing.assert_array_equal(got["X"], py.x)
    np.testing.assert_array_equal(got["W"], py.w)
    np.testing.assert_array_equal(got["U"], py.terms["u_applied"])

def test_sources_rebuild_the_binary(project: Path, tmp_path: Path) -> None:
    """sources/ is complete: FMPy's CMake build compiles it into a binary that co-simulates the same."""
    if shutil.which("cmake") is None:
        pytest.skip("cmake needed for FMPy's build from sources")
    from fmpy.build import build_platform_binary

    for model in ("controller", "plant"):
        unzipped = tmp_path / f"{PLANT}_{model}"
        with zipfile.ZipFile(project / f"{PLANT}_{model}.fmu") as zf:
            zf.extractall(unzipped)
        binary = unzipped / "binaries" / "linux64" / f"{PLANT}_{model}.so"
        binary.unlink()
        (tmp_path / f"build-{model}").mkdir()
        build_platform_binary(unzipped, tmp_path / f"build-{model}")
        assert binary.is_file()
    ref = co_simulate(project, tmp_path / "a", 300)
    got = co_simulate(tmp_path, tmp_path, 300, suffix="")
    # another compiler invocation (CMake's flags): the same IEEE operations without fast-math,
    # but -O levels may contract differently on other hosts: 1e-12 relative of the state's scale
    np.testing.assert_allclose(got["X"], ref["X"], rtol=0, atol=1e-12 * np.max(np.abs(ref["X"])))


def test_outputs_before_and_at_a_step(project: Path, tmp_path: Path) -> None:
    """During initialization u is 0 and w is w0; at t_k, w is w_k whether u was read or not."""
    ctrl = Slave(project / f"{PLANT}_controller.fmu", tmp_path)
    m = sum(v.name.startswith("w0[") for v in ctrl.md.modelVariables)
    ws = [f"w[{j + 1}]" for j in range(m)]
    w0 = [0.5] * m
    ctrl.set([f"w0[{j + 1}]" for j in range(m)], w0)
    assert ctrl.get("u") == [0.0] and ctrl.get(*ws) == w0
    ctrl.set(["x[1]", "x[2]", "a"], [0.1, 0.0, 0.3])
    ctrl.fmu.exitInitializationMode()
    assert ctrl.get(*ws) == w0
    ctrl.get("u")
    assert ctrl.get(*ws) == w0  # still w_0: the step at t_0 used it
    ctrl.fmu.doStep(0.0, float(ctrl.md.defaultExperiment.stepSize))
    assert ctrl.get(*ws) != w0  # w_1: learning moved it


def test_master_errors_are_fmi_errors(project: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    ctrl = Slave(project / f"{PLANT}_controller.fmu", tmp_path)
    ctrl.fmu.exitInitializationMode()
    dt = float(ctrl.md.defaultExperiment.stepSize)
    with pytest.raises(Exception, match=r"fmi2DoStep failed with status 3 \(error\)"):  # one step is dt
        ctrl.fmu.doStep(0.0, 2 * dt)
    assert "the communication step must be the sample time dt" in capsys.readouterr().out  # FMPy's logger
    ctrl = Slave(project / f"{PLANT}_controller.fmu", tmp_path / "second")
    ctrl.fmu.exitInitializationMode()
    ctrl.set(["x[1]"], [0.1])
    ctrl.get("u")  # u_k computed (and queued for the learner) at this point
    ctrl.set(["x[1]"], [0.1])  # the same value again is fine
    with pytest.raises(Exception, match=r"fmi2SetReal failed with status 3 \(error\)"):
        ctrl.set(["x[1]"], [0.2])
    assert "an input cannot change once u was computed" in capsys.readouterr().out


def test_unsupported_combinations_are_refused_in_one_line(tmp_path: Path) -> None:
    x = ca.SX.sym("x", 2)
    comp = ca.Function("comp", [x], [0.1 * x[0]])
    with pytest.raises(ClgpError, match="^fmu: the controller FMU runs the online learner"):
        generate_controller(PLANT, tmp_path / "a", compensator=comp, deployment=Deployment(fmu=True))
    with pytest.raises(ClgpError, match="^fmu: an FMU runs on the simulation host"):
        generate_controller(PLANT, tmp_path / "b", deployment=Deployment(fmu=True, target="cortex-m4f"))
    assert not (tmp_path / "a").exists() and not (tmp_path / "b").exists()  # refused before writing


def test_without_fmpy_the_cli_says_what_to_install(tmp_path: Path, monkeypatch: pytest.MonkeyPatch,
                                                   capsys: pytest.CaptureFixture[str]) -> None:
    import importlib.util

    real = importlib.util.find_spec
    monkeypatch.setattr(importlib.util, "find_spec", lambda name, *a: None if name == "fmpy" else real(name, *a))
    assert main(["codegen", PLANT, "--out", str(tmp_path / "c"), "--fmu", "--T", "2", "--gp-points", "10"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert err == ["clgp: error: fmu: needs the FMI 2.0 headers, which FMPy ships: pip install 'clgp-casadi[fmu]'"]


def test_cli_fmu_writes_both(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    out = tmp_path / "c"
    assert main(["codegen", PLANT, "--out", str(out), "--fmu", "--T", "2", "--gp-points", "10"]) == 0
    assert "chowdhary2010_controller.fmu" in capsys.readouterr().out
    assert validate_fmu(str(out / f"{PLANT}_plant.fmu")) == []
