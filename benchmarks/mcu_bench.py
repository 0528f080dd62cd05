"""The controller on a microcontroller: flash, RAM and instructions per call under QEMU.

For each target (``cortex-m4f`` with ``--real float`` and with double, ``cortex-m7`` with
double) and GP window N = 25, 50, 100 on the paper's plant (chowdhary2010, case e):

1. flash and RAM of the firmware alone (``make mcu-size``: controller + learner, ``clgp_step``
   in the SysTick interrupt, ``clgp_learn`` in the main loop; arm-none-eabi-size, flash = text +
   data, RAM = data + bss, stack not included);
2. instructions per ``clgp_step``, per window update and per warm-started refit of the full
   window, counted by :file:`benchmarks/mcu_count.c` under ``qemu-system-arm -icount shift=0``
   (one instruction = 1 ns of virtual time, read from the board's 25 MHz CMSDK timer, so
   instructions = 40 ticks; calibrated on a loop of known length);
3. what those imply at 168 MHz (M4F) and 480 MHz (M7), assuming one instruction per cycle
   (time = instructions / clock): the highest sample rate of ``clgp_step`` alone (the
   interrupt's whole budget; the learner runs in the remaining time) and the seconds of one
   refit (which must fit the refit period): an estimate, not a cycle count -- QEMU does not model
   pipelines, flash wait states or caches (the M7 dual-issues, the M4F's flash at 168 MHz
   has wait states behind its accelerator).

The schedule is compressed (window full after 1 s, refits every 0.5 s) so the emulated run
reaches a full window quickly; the counts are per call and do not depend on it.

Extra rows (``multi_input``): the two-link arm (two channels, docs/theory.md section 9) on the
M4F in float and the M7 in double at N = 25; its ``clgp_step`` runs both channels' laws and GP
sums, its "update" and "refit" are one channel's window (each channel has one).
``python -m benchmarks --only mcu``; skipped (no rows) without arm-none-eabi-gcc and qemu-system-arm.
"""
from __future__ import annotations

import json
import shutil
import subprocess
import tempfile
from pathlib import Path
from typing import Any

from benchmarks.common import format_table, header, target

HERE = Path(__file__).resolve().parent
PLANT = "chowdhary2010"
#: (target, real): the realistic M4F build, M4F with software double, the M7's double FPU
CONFIGS = (("cortex-m4f", "float"), ("cortex-m4f", "double"), ("cortex-m7", "double"))
WINDOWS = (25, 50, 100)
#: the multi-input rows: (plant, target, real, N)
MULTI_INPUT = (("two_link_arm", "cortex-m4f", "float", 25), ("two_link_arm", "cortex-m7", "double", 25))


def count_objects(plant: str) -> tuple[str, ...]:
    """The project's MCU objects :file:`mcu_count.c` links with."""
    return ("startup_cortex_m", f"{plant}_controller", "clgp_linalg", "clgp_stack", "clgp_learner",
            f"{plant}_plant", "clgp_sim")


def _settings(window: int) -> Any:
    from clgp_casadi.gp.schedule import GPSchedule
    from clgp_casadi.simulation import SimulationSettings

    return SimulationSettings(T=2.5, learning_end=1.0, disturbance_start=1.0,
                              gp=GPSchedule(data_start=0.5, sample_period=0.01, compensate_start=1.6,
                                            refit_period=0.5, window=window))


def _make(directory: Path, *goals: str) -> str:
    proc = subprocess.run(["make", "-s", "-C", str(directory), *goals], capture_output=True, text=True,
                          timeout=1800, check=True)
    return proc.stdout


def measure(root: Path, tgt: str, real: str, window: int, plant: str = PLANT) -> dict[str, Any]:
    """Size and instruction counts of one project of ``plant`` (see the module docstring)."""
    from clgp_casadi.codegen.controller import generate_controller
    from clgp_casadi.codegen.deployment import Deployment
    from clgp_casadi.codegen.targets import BOARDS, firmware_size

    out = root / f"{plant}-{tgt}-{real}-{window}"
    generate_controller(plant, out, settings=_settings(window), deployment=Deployment(target=tgt, real=real))
    size = firmware_size(out, plant)
    assert size is not None
    _make(out, "mcu")
    cc, ldflags = _make(out, "mcu-flags").strip().splitlines()
    elf = out / "count.elf"
    objs = [str(out / "mcu" / f"{o}.o") for o in count_objects(plant)]
    subprocess.run([*cc.split(), "-I", str(out), "-c", str(HERE / "mcu_count.c"), "-o", str(out / "count.o")],
                   check=True, cwd=out)
    subprocess.run([*cc.split(), *ldflags.split(), "-o", str(elf), str(out / "count.o"), *objs, "-lm"],
                   check=True, cwd=out)
    board = BOARDS[tgt]
    proc = subprocess.run(["qemu-system-arm", "-M", board.machine, "-icount", "shift=0", "-display", "none",
                           "-monitor", "none", "-serial", "null", "-semihosting-config", "enable=on,target=native",
                           "-kernel", str(elf)], capture_output=True, text=True, timeout=1800, check=True)
    counts = json.loads(proc.stdout.strip().splitlines()[-1])
    hz = board.part_hz
    return {"plant": plant, "target": tgt, "real": real, "N": window, "flash": size.flash, "ram": size.ram, **counts,
            "part_mhz": hz / 1e6, "step_us": counts["step"] / hz * 1e6, "refit_ms": counts["refit"] / hz * 1e3,
            "max_rate_khz": hz / counts["step"] / 1e3,
            "refit_periods_s": counts["refit"] / hz}


def run(quick: bool = False) -> dict[str, Any]:
    """Every (target, real) of :data:`CONFIGS` at every N of :data:`WINDOWS` (N = 25 only when quick),
    and the rows of :data:`MULTI_INPUT` (``"multi_input"``)."""
    print(header("mcu: flash, RAM, instructions per call under qemu -icount"))
    if not all(shutil.which(t) for t in ("arm-none-eabi-gcc", "arm-none-eabi-size", "qemu-system-arm", "make")):
        print("skipped: arm-none-eabi-gcc, arm-none-eabi-size, qemu-system-arm and make needed")
        return {"rows": [], "multi_input": [], "targets": []}
    rows, multi = [], []
    with tempfile.TemporaryDirectory(prefix="clgp-mcu-") as d:
        for tgt, real in CONFIGS:
            for n in WINDOWS[:1] if quick else WINDOWS:
                rows.append(measure(Path(d), tgt, real, n))
        for plant, tgt, real, n in MULTI_INPUT:
            multi.append(measure(Path(d), tgt, real, n, plant))
    columns = [("plant", "plant", ""), ("target", "target", ""), ("real", "real", ""), ("N", "N", "d"),
               ("flash", "flash B", "d"), ("ram", "RAM B", "d"), ("step", "insn/step", ".0f"),
               ("update", "insn/update", ".0f"), ("refit", "insn/refit", ".3g"),
               ("refit_evaluations", "LML evals", "d"), ("step_us", "step us", ".2f"),
               ("refit_ms", "refit ms", ".3g"), ("max_rate_khz", "step kHz", ".1f")]
    print(format_table(rows + multi, columns))
    calib = [r["loop_instructions"] / r["loop_expected"] for r in rows + multi]
    m4f = [r for r in rows if r["target"] == "cortex-m4f" and r["real"] == "float" and r["N"] == max(
        x["N"] for x in rows)]
    targets = [target("icount calibration: counted / known instructions of a loop", max(calib), 1.01,
                      higher_is_better=False)]
    if m4f:
        targets.append(target(f"M4F float, N = {m4f[0]['N']}: clgp_step's sample rate at 168 MHz (kHz), "
                              "for a 1 kHz loop with half the budget left", m4f[0]["max_rate_khz"], 2.0, unit="kHz"))
        targets.append(target(f"M4F float, N = {m4f[0]['N']}: one refit at 168 MHz (s), within the 1 s refit period",
                              m4f[0]["refit_periods_s"], 1.0, higher_is_better=False, unit="s"))
    return {"rows": rows, "multi_input": multi, "targets": targets}
