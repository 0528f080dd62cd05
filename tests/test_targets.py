"""Microcontroller targets: ``clgp codegen --target cortex-m4f|cortex-m7`` (``make mcu``, ``make qemu``,
``make mcu-size``) -- the emulated board prints what the host's ``make sim`` prints."""
from __future__ import annotations

import json
import re
import shutil
import subprocess
from pathlib import Path

import pytest

from clgp_casadi.c_compiler import find_compiler
from clgp_casadi.cli import main
from clgp_casadi.codegen.controller import generate_controller
from clgp_casadi.codegen.deployment import Deployment
from clgp_casadi.codegen.targets import BOARDS, firmware_size, parse_size
from clgp_casadi.errors import ClgpError
from clgp_casadi.gp.compensator import compensator_function
from clgp_casadi.gp.schedule import GPSchedule
from clgp_casadi.simulation import SimulationSettings

HAVE_ARM = shutil.which("arm-none-eabi-gcc") is not None and shutil.which("arm-none-eabi-size") is not None
HAVE_QEMU = shutil.which("qemu-system-arm") is not None
HAVE_HOST = find_compiler("gcc") is not None and shutil.which("make") is not None
needs_arm = pytest.mark.skipif(not (HAVE_ARM and HAVE_HOST),
                               reason="arm-none-eabi-gcc/-size (Debian gcc-arm-none-eabi, libnewlib-arm-none-eabi) "
                               "and make needed")
needs_qemu = pytest.mark.skipif(not (HAVE_ARM and HAVE_QEMU and HAVE_HOST),
                                reason="arm-none-eabi-gcc and qemu-system-arm (Debian qemu-system-arm) needed")
pytestmark = pytest.mark.filterwarnings("ignore::clgp_casadi.diagnostics.ConvergenceWarning")


def short(window: int = 25) -> SimulationSettings:
    """Case e in 6 s: CL until 2 s, GP data from 2 s, four refits (seconds under qemu)."""
    return SimulationSettings(T=6.0, learning_end=2.0, disturbance_start=2.0,
                              gp=GPSchedule(data_start=2.0, sample_period=0.02, compensate_start=3.0,
                                            refit_period=1.0, window=window))


def project(tmp: Path, target: str, real: str, window: int = 25, fixed: bool = False,
            plant: str = "chowdhary2010", n: int = 2) -> Path:
    out = tmp / f"{plant}-{target}-{real}-{window}-{int(fixed)}"
    generate_controller(plant, out, settings=short(window), deployment=Deployment(target=target, real=real),
                        fixed_hyperparameters=((1.0,) * n, 1.0, 1e-2) if fixed else None)
    return out


def make(directory: Path, *goals: str) -> str:
    proc = subprocess.run(["make", "-s", "-C", str(directory), *goals], capture_output=True, text=True, timeout=900,
                          check=False)
    assert proc.returncode == 0, proc.stderr[-2000:]
    return proc.stdout


# -- what a target writes (no toolchain needed) -------------------------------------------------
@pytest.mark.parametrize("target", list(BOARDS))
def test_target_writes_board_files_and_rules(tmp_path: Path, target: str) -> None:
    out = project(tmp_path, target, "double")
    board = BOARDS[target]
    for name in ("startup_cortex_m.c", "clgp_mcu_firmware.c", board.ldscript):
        assert (out / name).is_file(), name
    text = (out / "Makefile").read_text()
    for goal in ("mcu:", "qemu:", "mcu-size:"):
        assert re.search(rf"^{goal}", text, re.M), goal
    assert f"MCU_ARCH = {board.arch}" in text and f"-M {board.machine}" in text
    # the ELF is the linker script's: RAM where that board's 16 MB PSRAM is (qemu's memory map)
    ram = {"mps2-an386": "0x21000000", "mps2-an500": "0x60000000"}[board.machine]
    assert f"RAM (rwx)  : ORIGIN = {ram}" in (out / board.ldscript).read_text()


def test_host_target_adds_nothing(tmp_path: Path) -> None:
    out = tmp_path / "host"
    generate_controller("chowdhary2010", out, settings=short())
    assert not (out / "startup_cortex_m.c").exists()
    assert "mcu:" not in (out / "Makefile").read_text()


def test_float_cannot_be_loaded_with_casadi(tmp_path: Path) -> None:
    with pytest.raises(ClgpError, match="real"):
        generate_controller("chowdhary2010", tmp_path / "f", settings=short(), compile=True,
                            deployment=Deployment(real="float"))


def test_target_needs_the_learner(tmp_path: Path) -> None:
    import casadi as ca

    x = ca.SX.sym("x", 2)
    comp = compensator_function(ca.Function("c", [x], [0.1 * x[0]]), 2)
    with pytest.raises(ClgpError, match="target"):
        generate_controller("chowdhary2010", tmp_path / "c", settings=short(), compensator=comp,
                            deployment=Deployment(target="cortex-m7"))


def test_parse_size() -> None:
    text = "   text\t   data\t    bss\t    dec\t    hex\tfilename\n  35568\t   2152\t 258600\t 296320\t  48580\tp.elf\n"
    size = parse_size(text)
    assert (size.flash, size.ram) == (35568 + 2152, 2152 + 258600)
    with pytest.raises(ClgpError, match="arm-none-eabi-size"):
        parse_size("make: nothing to be done")


def test_cli_target_flags(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    out = tmp_path / "cli"
    rc = main(["codegen", "chowdhary2010", "--out", str(out), "--target", "cortex-m7", "--real", "double",
               "--gp-points", "10"])
    text = capsys.readouterr().out
    assert rc == 0 and (out / "mps2_an500.ld").is_file()
    assert ("flash" in text and "RAM" in text) if HAVE_ARM else "not measured" in text
    with pytest.raises(SystemExit) as exc:
        main(["codegen", "chowdhary2010", "--out", str(tmp_path / "bad"), "--target", "cortex-m0"])
    assert exc.value.code == 2


# -- the toolchain: -Werror builds, the firmware's size ----------------------------------------------
@needs_arm
def test_firmware_ram_grows_with_the_window(tmp_path: Path) -> None:
    # the window's three N x N matrices (L, K and the refit's A) are static: RAM(N) - RAM(n)
    # is at least 3 (N^2 - n^2) sizeof(clgp_real); code does not depend on N
    for real, size in (("double", 8), ("float", 4)):
        small, big = (firmware_size(project(tmp_path, "cortex-m4f", real, n), "chowdhary2010") for n in (10, 30))
        assert small is not None and big is not None
        assert big.ram - small.ram >= 3 * (30 ** 2 - 10 ** 2) * size
        assert big.text == pytest.approx(small.text, rel=0.05)  # the same code, N only in loop bounds


# -- the emulated board prints what the host prints ------------------------------------------------
def host_and_board(out: Path, plant: str = "chowdhary2010") -> tuple[dict[str, object], dict[str, object]]:
    """``make sim``'s and ``make qemu``'s JSON of one project, flattened by :func:`_numbers`."""
    make(out, "sim", "mcu")
    host = json.loads(subprocess.run([str(out / f"{plant}_sim")], capture_output=True, text=True,
                                     check=True).stdout)
    return _numbers(host), _numbers(json.loads(make(out, "qemu")))


def _numbers(obj: object, path: str = "") -> dict[str, object]:
    if isinstance(obj, dict):
        return {k: v for key, val in obj.items() for k, v in _numbers(val, f"{path}.{key}").items()}
    if isinstance(obj, list):
        return {k: v for i, val in enumerate(obj) for k, v in _numbers(val, f"{path}[{i}]").items()}
    return {path: obj}


@needs_qemu
@pytest.mark.parametrize(("target", "real"), [("cortex-m4f", "float"), ("cortex-m7", "double")])
def test_qemu_prints_the_host_sim(tmp_path: Path, target: str, real: str) -> None:
    # fixed hyperparameters: no optimizer, so the only host/board difference left is libm's;
    # every count (stack, window, fits, evaluations) is equal
    out = project(tmp_path, target, real, fixed=True)
    make(out, "sim", "mcu")
    host = json.loads(subprocess.run([str(out / "chowdhary2010_sim")], capture_output=True, text=True,
                                     check=True).stdout)
    board = json.loads(make(out, "qemu"))
    h, b = _numbers(host), _numbers(board)
    assert h.keys() == b.keys()
    # sizeof(clgp_controller) differs: long and pointers are 4 bytes on the Cortex-M
    assert b.pop(".controller_bytes") < h.pop(".controller_bytes")  # type: ignore[operator]
    for key, v in h.items():
        if isinstance(v, float):
            # the same IEEE operations on both (no contraction under -std=c99); what differs is
            # libm. double on the M7: newlib's sin/exp differ from glibc's in the last ulp at
            # some arguments, < 1e-12 relative after 6000 samples (measured 1e-15). float on the
            # M4F: newlib's sinf/expf (the fdlibm ones, as newlib builds them for a core without
            # a double FPU) differ from glibc's by an ulp more often; the loop carries that to
            # 4e-4 relative on the smallest number printed (the last phase's error), 6e-6 on
            # the average -- 1e-3 bounds it
            assert b[key] == pytest.approx(v, rel=1e-3 if real == "float" else 1e-12, abs=1e-15), key
        else:
            assert b[key] == v, key


@needs_qemu
def test_qemu_with_the_refit_optimizer(tmp_path: Path) -> None:
    # with the projected-BFGS refit, a last-ulp libm difference can change one line-search
    # step (an accepted trial point differs in its last digits), so the GP's evaluation count
    # may differ by a few; every state-derived number still agrees to 1e-6 relative
    out = project(tmp_path, "cortex-m7", "double")
    make(out, "sim", "mcu")
    host = json.loads(subprocess.run([str(out / "chowdhary2010_sim")], capture_output=True, text=True,
                                     check=True).stdout)
    board = json.loads(make(out, "qemu"))
    assert board["avg_tracking_error_pct"] == pytest.approx(host["avg_tracking_error_pct"], rel=1e-6)
    assert board["w_final"] == pytest.approx(host["w_final"], rel=1e-6)
    assert board["stack"] == {**host["stack"], "lambda_min": pytest.approx(host["stack"]["lambda_min"], rel=1e-6)}
    assert board["gp"]["fits"] == host["gp"]["fits"]
    assert abs(board["gp"]["likelihood_evaluations"] - host["gp"]["likelihood_evaluations"]) <= 10


@needs_qemu
@pytest.mark.parametrize(("target", "real"), [("cortex-m4f", "float"), ("cortex-m7", "double")])
def test_qemu_prints_the_host_sim_with_two_channels(tmp_path: Path, target: str, real: str) -> None:
    """two_link_arm (docs/theory.md section 9): the firmware and the sim with CLGP_NU = 2 channels."""
    out = project(tmp_path, target, real, fixed=True, plant="two_link_arm", n=4)
    h, b = host_and_board(out, "two_link_arm")
    assert h.keys() == b.keys() and b.pop(".controller_bytes") < h.pop(".controller_bytes")  # type: ignore[operator]
    # in float a last-ulp libm difference can flip a near-tie of the stack's lambda_min rule:
    # measured 418 vs 417 recorded of 600 candidates (bounded by 1 % of them), and the other
    # stack then has a lambda_min 1.7e-3 relative away (bounded by 1e-2)
    if real == "float":
        for key in (".stack.recorded", ".stack.replaced"):
            assert abs(b.pop(key) - h.pop(key)) <= 6, key  # type: ignore[operator]
        assert b.pop(".stack.lambda_min") == pytest.approx(h.pop(".stack.lambda_min"), rel=1e-2)
    for key, v in h.items():
        if isinstance(v, float):
            # as for one channel, libm's last ulp: in double on the M7 the arm's sin/cos (newlib's
            # vs glibc's) carried over 6000 samples of the coupled loop give at most 5.3e-12
            # relative (measured, w_final[3]), bounded by 1e-10; in float the flipped stack
            # choice moves the weights by 1.5e-4 and the tracking error by 2.4e-4 relative
            # (measured): 1e-3 bounds both
            assert b[key] == pytest.approx(v, rel=1e-3 if real == "float" else 1e-10, abs=1e-15), key
        else:
            assert b[key] == v, key
    sizes = make(out, "mcu-size")  # the firmware with two channels builds with -Werror
    assert parse_size(sizes).flash > 0
