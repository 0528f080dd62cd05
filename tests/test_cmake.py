"""Build integration of a generated project: the CMakeLists.txt beside the Makefile (its own
build, and add_subdirectory from a firmware project), the Makefile's CC/CFLAGS and
``--compiler``."""
from __future__ import annotations

import os
import re
import shutil
import stat
import subprocess
from pathlib import Path

import pytest

from clgp_casadi.c_compiler import find_compiler
from clgp_casadi.codegen.controller import generate_controller
from clgp_casadi.codegen.deployment import Deployment
from clgp_casadi.errors import ClgpError
from clgp_casadi.gp.schedule import GPSchedule
from clgp_casadi.simulation import SimulationSettings

pytestmark = [
    pytest.mark.skipif(find_compiler("gcc") is None or shutil.which("make") is None, reason="gcc and make needed"),
    pytest.mark.filterwarnings("ignore::clgp_casadi.diagnostics.ConvergenceWarning"),
]
needs_cmake = pytest.mark.skipif(shutil.which("cmake") is None, reason="cmake needed")
#: Case e on a 3 s schedule: every phase, a few refits, a quick build and run.
SHORT = SimulationSettings(T=3.0, learning_end=1.5, disturbance_start=1.5,
                           gp=GPSchedule(data_start=1.5, sample_period=0.05, compensate_start=2.0, window=10,
                                         refit_period=0.3))
PLANT = "chowdhary2010"
DOCS = Path(__file__).resolve().parents[1] / "docs" / "deploy.md"


def _run(*cmd: str | Path, **kw) -> subprocess.CompletedProcess:  # type: ignore[no-untyped-def]
    proc = subprocess.run([str(c) for c in cmd], capture_output=True, text=True, check=False, **kw)
    assert proc.returncode == 0, f"{cmd} failed\n{proc.stdout}\n{proc.stderr}"
    return proc


@pytest.fixture(scope="module")
def project(tmp_path_factory) -> Path:  # type: ignore[no-untyped-def]
    out = tmp_path_factory.mktemp("cmake") / "c"
    generate_controller(PLANT, out, settings=SHORT)
    return out



@needs_cmake
def test_cmake_builds_the_same_sim_and_example_as_make(project: Path, tmp_path: Path) -> None:
    build = tmp_path / "build"
    _run("cmake", "-S", project, "-B", build)
    _run("cmake", "--build", build)
    _run("make", "-s", "-C", project, "sim", f"{PLANT}_step_example")
    # the same C files, no fast-math in either build: the same IEEE operations, the same text
    cm = _run(build / f"{PLANT}_sim").stdout
    mk = _run(project / f"{PLANT}_sim").stdout
    assert cm == mk and '"gp": {"fits": ' in cm and '"fits": 0' not in cm
    example = (project / "example_input.txt").read_text()
    assert _run(build / f"{PLANT}_step_example", input=example).stdout == \
        _run(project / f"{PLANT}_step_example", input=example).stdout


@needs_cmake
def test_a_firmware_project_adds_the_directory(project: Path, tmp_path: Path) -> None:
    """add_subdirectory gives the library target and no executables; the docs' ISR + main-loop
    firmware compiles against it with the strict flags."""
    code = re.search(r"```c\n(/\* firmware\.c.*?)```", DOCS.read_text(), re.S)
    assert code, "docs/deploy.md lost its firmware.c example"
    fw = tmp_path / "fw"
    fw.mkdir()
    (fw / "firmware.c").write_text(code.group(1))
    (fw / "CMakeLists.txt").write_text(
        "cmake_minimum_required(VERSION 3.13)\nproject(fw C)\n"
        f"add_subdirectory({project.as_posix()} ctrl)\n"
        "add_library(firmware OBJECT firmware.c)\n"
        "target_compile_options(firmware PRIVATE -std=c99 -Wall -Wextra -Werror -pedantic)\n"
        f"target_link_libraries(firmware PRIVATE {PLANT}_controller)\n")
    build = tmp_path / "build"
    _run("cmake", "-S", fw, "-B", build)
    _run("cmake", "--build", build)
    assert list(build.rglob("firmware.c.o")) and list(build.rglob(f"lib{PLANT}_controller.a"))
    assert not list(build.rglob(f"{PLANT}_sim")) and not list(build.rglob(f"{PLANT}_step_example"))


def _logging_compiler(tmp_path: Path, name: str) -> tuple[Path, Path]:
    """A compiler command that records its calls and runs gcc."""
    log = tmp_path / f"{name}.log"
    cc = tmp_path / name
    cc.write_text(f'#!/bin/sh\necho "$@" >> {log}\nexec {find_compiler("gcc")} "$@"\n')
    cc.chmod(cc.stat().st_mode | stat.S_IXUSR)
    return cc, log


def test_compiler_is_the_makefile_default_and_make_cc_overrides_it(tmp_path: Path) -> None:
    cc, log = _logging_compiler(tmp_path, "mycc")
    out = tmp_path / "c"
    generate_controller(PLANT, out, settings=SHORT, deployment=Deployment(compiler=str(cc)))
    env = {k: v for k, v in os.environ.items() if k not in ("CC", "CFLAGS")}
    _run("make", "-s", "-C", out, env=env)
    assert "-c main.c" in log.read_text() and "-O2" in log.read_text()  # the default CFLAGS
    other, other_log = _logging_compiler(tmp_path, "othercc")
    _run("make", "-s", "-C", out, "clean", env=env)
    _run("make", "-s", "-C", out, f"CC={other}", "CFLAGS=-O1", env=env)
    assert "-O1" in other_log.read_text() and "-c main.c" in other_log.read_text()
    _run("make", "-s", "-C", out, "clean", env=env)
    _run("make", "-s", "-C", out, env={**env, "CC": str(other), "CFLAGS": "-Os"})  # the environment's too
    assert "-Os" in other_log.read_text()


def test_compile_uses_the_compiler(tmp_path: Path) -> None:
    cc, log = _logging_compiler(tmp_path, "mycc")
    res = generate_controller(PLANT, tmp_path / "c", settings=SHORT, compile=True,
                              deployment=Deployment(compiler=str(cc)))
    assert res.library is not None and "-shared" in log.read_text()
    with pytest.raises(ClgpError, match="^compiler: given twice"):
        generate_controller(PLANT, tmp_path / "d", settings=SHORT, compiler="clang",
                            deployment=Deployment(compiler=str(cc)))


def test_sim_help_and_bad_arguments(project: Path) -> None:
    _run("make", "-s", "-C", project, "sim")
    sim = project / f"{PLANT}_sim"
    text = _run(sim, "--help").stdout
    assert text.startswith(f"usage: {sim} [--T seconds] [--run DIR] [--help]")
    # every stdout key it names is one the run prints, and the files are the ones --run writes
    keys = re.search(r"stdout:\n(.*?)\.\n", text, re.S)
    assert keys
    printed = _run(sim, "--T", "0.01").stdout
    for key in re.split(r",\s*", keys.group(1).replace("\n", " ").strip()):
        assert f'"{key}":' in printed, key
    for args in (["--bogus"], ["--T"], ["--run"], ["--T", "1e9"], ["extra"]):
        proc = subprocess.run([str(sim), *args], capture_output=True, text=True, check=False)
        assert proc.returncode == 2 and proc.stdout == "", args
        assert len(proc.stderr.strip().splitlines()) == 1 and "error:" in proc.stderr, args


def test_a_second_plant_is_refused_or_replaces_the_first(project: Path, tmp_path: Path) -> None:
    out = tmp_path / "c"
    generate_controller(PLANT, out, settings=SHORT)
    before = sorted(p.name for p in out.iterdir())
    with pytest.raises(ClgpError, match=f"^out: .* holds the generated project of {PLANT} "):
        generate_controller("speed_drag", out, settings=SHORT)
    assert sorted(p.name for p in out.iterdir()) == before  # nothing written
    generate_controller("speed_drag", out, settings=SHORT, force=True)
    names = {p.name for p in out.iterdir()}
    assert not any(n.startswith(PLANT) for n in names) and "speed_drag_controller.c" in names
    _run("make", "-s", "-C", out, "sim")  # one consistent project
    assert '"plant": "speed_drag"' in _run(out / "speed_drag_sim", "--T", "0.5").stdout
    # regenerating the same plant is not a second plant
    generate_controller("speed_drag", out, settings=SHORT)
