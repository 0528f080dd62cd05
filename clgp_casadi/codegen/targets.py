"""Microcontroller targets of a generated project: ``clgp codegen --target cortex-m4f|cortex-m7``.

A target adds to the project's ``Makefile`` the rules ``mcu`` (the closed-loop sim as an ELF for
the core, built by ``arm-none-eabi-gcc`` with the strict flags and ``-Werror``), ``qemu`` (that
ELF on the emulated board under ``qemu-system-arm`` with semihosting: it prints what ``make sim``
prints) and ``mcu-size`` (the controller and learner alone as firmware, measured with
``arm-none-eabi-size``), and copies the board's startup code, linker script and the firmware
main into the project. They are real files of ``codegen/boards`` (package data); only the
Makefile fragment is a template (``c_templates/Makefile.mcu.in``).
"""
from __future__ import annotations

import re
import shutil
import subprocess
from dataclasses import dataclass
from importlib import resources
from pathlib import Path

from clgp_casadi.codegen.deployment import Deployment
from clgp_casadi.codegen.templates import render
from clgp_casadi.errors import ClgpError


@dataclass(frozen=True)
class Board:
    """One core on one emulated board: compiler flags, qemu machine, linker script, clock."""

    core: str
    arch: str
    machine: str
    ldscript: str
    #: the clock of the part the docs convert instructions to time with (Hz)
    part_hz: float


#: ``--target`` to its board. M4F: single-precision FPU (double is software); M7: double FPU.
BOARDS: dict[str, Board] = {
    "cortex-m4f": Board("Cortex-M4F", "-mthumb -mcpu=cortex-m4 -mfpu=fpv4-sp-d16 -mfloat-abi=hard",
                        "mps2-an386", "mps2_an386.ld", 168e6),
    "cortex-m7": Board("Cortex-M7", "-mthumb -mcpu=cortex-m7 -mfpu=fpv5-d16 -mfloat-abi=hard",
                       "mps2-an500", "mps2_an500.ld", 480e6),
}
#: The board files every target copies (its linker script too).
COMMON_BOARD_FILES: tuple[str, ...] = ("startup_cortex_m.c", "clgp_mcu_firmware.c")
#: The header that maps the generated files' libm calls to float (``--real float``), beside the
#: runtime (not one of its files: only float projects get it).
FLOAT_MATH = "clgp_float_math.h"
_FLOAT_NOTE = (" (where the text above says double, read float); the generated files are compiled with "
               "`clgp_float_math.h`, so their libm calls are the float ones")
#: The tools a target's make rules run.
ARM_GCC, ARM_SIZE, QEMU = "arm-none-eabi-gcc", "arm-none-eabi-size", "qemu-system-arm"


def _package_file(package: str, name: str) -> str:
    """A text file of the package (``importlib.resources``): a board file or the float header."""
    return resources.files(package).joinpath(name).read_text(encoding="utf-8")


def target_files(deployment: Deployment, plant: str) -> dict[str, str]:
    """The files a target adds: board files by name, and ``"Makefile"``'s fragment to append.

    ``real="float"`` appends ``c_templates/Makefile.float.in`` and adds ``clgp_float_math.h``,
    force-included into CasADi's generated files, so their ``sin``, ``exp``, ... of a float are
    ``sinf``, ``expf``: no double arithmetic, which a Cortex-M4F runs in software.

    Parameters
    ----------
    deployment : Deployment
        Its ``target`` (``"host"`` adds the rules of nothing but float) and ``real``.
    plant : str
        The plant's name (the file prefix).

    Returns
    -------
    dict of str to str
        ``{}`` for the host in double; else the startup code, linker script and firmware main,
        and under ``"Makefile"`` the rules ``mcu``, ``qemu``, ``mcu-size`` (and float's flags).
    """
    files = {}
    if deployment.real == "float":
        files = {"Makefile": render("Makefile.float.in", plant=plant),
                 FLOAT_MATH: _package_file("clgp_casadi.runtime", FLOAT_MATH)}
    if deployment.target == "host":
        if files:
            files["README.md"] = render("README.deploy.in", target="host", real="float", float_note=_FLOAT_NOTE,
                                        target_text="")
        return files
    board = BOARDS[deployment.target]
    for name in (*COMMON_BOARD_FILES, board.ldscript):
        files[name] = _package_file("clgp_casadi.codegen", f"boards/{name}")
    files["README.md"] = render(
        "README.deploy.in", target=f"{board.core} ({deployment.target})", real=deployment.real,
        float_note=_FLOAT_NOTE if deployment.real == "float" else "",
        target_text=(f"\n`make mcu` builds `{plant}_sim.elf` with arm-none-eabi-gcc ({board.arch}), `make qemu` runs "
                     f"it on the emulated {board.machine} board (qemu-system-arm, semihosting) and prints what "
                     f"`make sim` prints; `make mcu-size` builds `{plant}_firmware.elf` (`clgp_mcu_firmware.c`: "
                     "clgp_step in the SysTick interrupt, clgp_learn in the main loop) and prints its size. "
                     f"Startup code and memory map: `startup_cortex_m.c`, `{board.ldscript}`.\n"))
    files["Makefile"] = files.get("Makefile", "") + render(
        "Makefile.mcu.in", plant=plant, target=deployment.target, core=board.core, arch=board.arch,
        machine=board.machine, ldscript=board.ldscript)
    return files


def with_target(texts: dict[str, str], deployment: Deployment, plant: str, *, learner: bool,
                compile: bool) -> tuple[dict[str, str], tuple[str, ...]]:
    """The project's texts with the target's files added (:func:`target_files`) and their names.

    Parameters
    ----------
    texts : dict of str to str
        The generated text files by name (``Makefile`` among them).
    deployment : Deployment
        The target and the precision.
    plant : str
        The plant's name.
    learner : bool
        The project has the C learner and ``make sim`` (no external compensator).
    compile : bool
        ``generate_controller(compile=True)``: a shared library loaded with ``ca.external``.

    Returns
    -------
    texts : dict of str to str
        A new dict: the Makefile with the target's rules appended, the board files added.
    added : tuple of str
        The names of the added files.

    Raises
    ------
    ClgpError
        ``real="float"`` with ``compile`` (``ca.external`` calls a library with
        ``casadi_real = double``), or a target without the learner (``make mcu`` is its sim).
    """
    if deployment.real == "float" and compile:
        raise ClgpError("real", "a float controller cannot be loaded with ca.external (CasADi calls "
                        "casadi_real = double); build it with make instead of --compile")
    extra = target_files(deployment, plant)
    if extra and not learner:
        raise ClgpError("target", "make mcu builds the closed-loop sim of the C learner, which a compensator "
                        "replaces; use the online GP window")
    out = dict(texts)
    for name, text in extra.items():
        out[name] = out.get(name, "") + text
    return out, tuple(name for name in extra if name not in texts)


@dataclass(frozen=True)
class FirmwareSize:
    """Sections of an ELF (``arm-none-eabi-size``): flash = text + data, RAM = data + bss."""

    text: int
    data: int
    bss: int

    @property
    def flash(self) -> int:
        """Bytes in flash: code and constants plus the initial values of ``.data``."""
        return self.text + self.data

    @property
    def ram(self) -> int:
        """Bytes of static RAM: ``.data`` and ``.bss`` (the stack comes on top)."""
        return self.data + self.bss


def parse_size(output: str) -> FirmwareSize:
    """The sections of the one ELF in ``arm-none-eabi-size``'s (Berkeley format) output.

    Parameters
    ----------
    output : str
        ``text data bss dec hex filename`` and one line of numbers.

    Returns
    -------
    FirmwareSize

    Raises
    ------
    ClgpError
        If the output has no line of numbers.
    """
    for line in output.splitlines():
        m = re.match(r"\s*(\d+)\s+(\d+)\s+(\d+)\s+\d+\s+[0-9a-fA-F]+\s+\S", line)
        if m:
            return FirmwareSize(*(int(v) for v in m.groups()))
    raise ClgpError("arm-none-eabi-size", f"no sizes in its output: {output.strip()[:200]!r}")


def firmware_size(directory: Path, plant: str, timeout: float = 600.0) -> FirmwareSize | None:
    """Build ``make -C directory mcu-size`` and return the firmware's sections.

    Parameters
    ----------
    directory : Path
        A project generated with a ``--target``.
    plant : str
        Its plant's name.
    timeout : float, optional
        Seconds the build may take.

    Returns
    -------
    FirmwareSize or None
        None when ``arm-none-eabi-gcc`` or ``arm-none-eabi-size`` is not installed.

    Raises
    ------
    ClgpError
        If the build fails (its last lines in the message).
    """
    if shutil.which(ARM_GCC) is None or shutil.which(ARM_SIZE) is None or shutil.which("make") is None:
        return None
    proc = subprocess.run(["make", "-s", "-C", str(directory), "mcu-size"], capture_output=True, text=True,
                          timeout=timeout, check=False)
    if proc.returncode != 0:
        tail = " | ".join((proc.stderr or proc.stdout).strip().splitlines()[-3:])
        raise ClgpError("target", f"make mcu-size failed for {plant}: {tail}")
    return parse_size(proc.stdout)
