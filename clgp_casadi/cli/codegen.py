"""Argparse wiring of ``clgp codegen`` (registered by :mod:`clgp_casadi.cli`).

    clgp codegen PLANT --out DIR [--compile] [--compiler gcc] [--fmu] [--force] [--gp-points 100] [--case e]
                 [--target host|cortex-m4f|cortex-m7] [--real double|float]
                 [every option of clgp simulate: --T --dt --reference --gains/--poles/--lqr --gamma --rho
                  --robust-mode --stack-size --eps-rec --gp-target --disturbance-scale --x0 --accel --delta
                  --u-max --rate-max --delay ...]

The handler returns the exit status: 0 written (and, with ``--compile``, built, loaded
with ``ca.external`` and checked against CasADi); 1 the C compiler failed (its message on
stderr). User errors raise :class:`~clgp_casadi.errors.ClgpError`; the CLI prints one
line and exits 2.
"""
from __future__ import annotations

import argparse
import sys
from dataclasses import replace
from typing import Any

from clgp_casadi.cli.args import Default, choices, resolve_defaults
from clgp_casadi.cli.common import EXIT_FAILED as EXIT_COMPILE_FAILED
from clgp_casadi.cli.common import check_output_dir
from clgp_casadi.errors import ClgpError
from clgp_casadi.progress import Progress

#: Largest GP window the generated C may embed, and the size above which codegen warns.
#: Measured: ~1.9 KB of C per window point at order 2 (218 KB at N = 100, 1.9 MB at 1000),
#: so 20000 points are ~40 MB of C that gcc takes minutes over.
MAX_GP_POINTS = 20_000
WARN_GP_POINTS = 2_000
C_BYTES_PER_GP_POINT = 1900


def check_gp_points(n: int) -> None:
    """Raise above MAX_GP_POINTS; warn (stderr) above WARN_GP_POINTS with the estimated size.

    The size estimate is ``n C_BYTES_PER_GP_POINT`` bytes of C.

    Parameters
    ----------
    n : int
        The GP window size N of ``--gp-points``.

    Raises
    ------
    ClgpError
        If ``n < 2`` or ``n > MAX_GP_POINTS``.
    """
    if isinstance(n, bool) or not isinstance(n, int) or n < 2:
        raise ClgpError("--gp-points", f"must be an integer >= 2 (the online GP's window; a fit needs 2 points), "
                        f"got {n!r}")
    size = n * C_BYTES_PER_GP_POINT / 2 ** 20
    if n > MAX_GP_POINTS:
        raise ClgpError("--gp-points", f"{n} points would generate ~{size:.0f} MB of C (~{C_BYTES_PER_GP_POINT} "
                        f"bytes per point); at most {MAX_GP_POINTS}")
    if n > WARN_GP_POINTS:
        print(f"clgp: warning: --gp-points {n} generates ~{size:.0f} MB of C; compiling it takes long",
              file=sys.stderr)


def cmd_codegen(args: argparse.Namespace) -> int:
    """``clgp codegen``: write the C controller into ``args.out``; 0 on success.

    Parameters
    ----------
    args : argparse.Namespace
        The parsed ``codegen`` options.

    Returns
    -------
    int
        0 written (and, with ``--compile``, built and checked); 1 the C compiler failed (its
        message on stderr).

    Raises
    ------
    ClgpError
        For an unwritable ``--out``, too many ``--gp-points``, an invalid plant or bad design
        options.
    """
    resolve_defaults(args)
    from clgp_casadi.cli.simulate import settings_from_args
    from clgp_casadi.codegen.controller import generate_controller
    from clgp_casadi.codegen.deployment import Deployment
    from clgp_casadi.jit import CompileError

    check_output_dir("--out", args.out, inputs=[args.plant])  # empty, a link loop, a dangling link, the package
    check_gp_points(args.gp_points)
    if any(float(v) != 0.0 for v in args.meas_noise):
        raise ClgpError("meas-noise", "measurement noise is not generated into C: on the device the sensors supply "
                        "the real noise (study its effect with clgp simulate --meas-noise)")
    # the same settings as `clgp simulate` with these options (one builder for every subcommand)
    inputs = settings_from_args(args)
    plant, des, law, settings, reference = (inputs[k] for k in ("plant", "design", "law", "settings", "reference"))
    settings = replace(settings, gp=replace(settings.gp, window=args.gp_points))  # the window N compiled in
    deployment = Deployment(fmu=args.fmu, compiler=args.compiler, target=args.target, real=args.real)
    work = (f"generating and compiling C ({args.compiler} -O3), loading and checking it" if args.compile
            else "generating C") + (", building the FMUs" if args.fmu else "")
    try:
        with Progress("codegen") as bar:
            bar.stage(work)
            res = generate_controller(plant, args.out, design=des, law=law, reference=reference,
                                      compile=args.compile, force=args.force,
                                      case=args.case, settings=settings, deployment=deployment)
    except CompileError as exc:
        print(f"clgp: error: {exc}", file=sys.stderr)
        return EXIT_COMPILE_FAILED
    print(f"{plant.name}: wrote {len(res.files)} files to {res.directory} "
          f"(GP window N = {args.gp_points}, dt = {args.dt:g} s, gains {des.k.tolist()}):")
    for path in (*res.files, *res.fmus):
        print(f"  {path.name:<32} {path.stat().st_size:>8} bytes")
    print(f"  functions: {', '.join(res.exported)}")
    if res.library is not None:
        print(f"  library: {res.library.name} ({res.library.stat().st_size} bytes), loaded with "
              f"ca.external: {plant.name}_step matches CasADi")
    print(f"  build the standalone example: make -C {res.directory} && make -C {res.directory} run")
    if res.learner_files:
        print(f"  closed loop of case {args.case} in C: make -C {res.directory} sim && {res.sim}")
    if args.target != "host":
        _report_target(res.directory, plant.name, args.target, args.gp_points)
    return 0


def _report_target(directory: Any, plant: str, target: str, n: int) -> None:
    """Print the firmware's flash and RAM (``make mcu-size``), or why they were not measured."""
    from clgp_casadi.codegen.targets import firmware_size

    size = firmware_size(directory, plant)
    if size is None:
        print(f"  {target}: arm-none-eabi-gcc not found, flash and RAM not measured (make -C {directory} mcu-size)")
    else:
        print(f"  {target} firmware (controller + learner, N = {n}): flash {size.flash} bytes "
              f"(text {size.text} + data {size.data}), RAM {size.ram} bytes (data + bss) plus the stack")
    print(f"  on the emulated board: make -C {directory} mcu && make -C {directory} qemu")


def add_codegen_parser(subparsers: Any) -> argparse.ArgumentParser:
    """Add ``codegen`` to ``subparsers`` (from ``ArgumentParser.add_subparsers``); sets ``func=cmd_codegen``.

    Parameters
    ----------
    subparsers : Any
        The object returned by ``ArgumentParser.add_subparsers``.

    Returns
    -------
    argparse.ArgumentParser
        The ``codegen`` parser.
    """
    p = subparsers.add_parser(
        "codegen", help="generate the controller as standalone C (optionally compile it)",
        description="Generate PLANT's controller (regressor, control law, CL update, GP mean, "
        "V', robust gain and the fused step) as one C99 file plus header, a sizes header, a "
        "main.c example, a Makefile and a README in DIR. Example: "
        "clgp codegen chowdhary2010 --out build/c --compile && make -C build/c run")
    p.add_argument("plant", help="bundled model name (see `clgp models`) or path to a plant file")
    p.add_argument("--out", required=True, metavar="DIR", help="output directory (created if missing)")
    p.add_argument("--compile", action="store_true",
                   help="also build a shared library (the --compiler, -O3), load it with ca.external and check it")
    p.add_argument("--compiler", default="gcc", metavar="CC",
                   help="host C compiler of --compile and --fmu, and the Makefile's default CC (default %(default)s)")
    p.add_argument("--fmu", action="store_true",
                   help="also write DIR/PLANT_controller.fmu and DIR/PLANT_plant.fmu (FMI 2.0 co-simulation, "
                   "one communication step = dt; needs the fmu extra, FMPy's FMI headers)")
    window = Default("clgp_casadi.gp.schedule:GPSchedule", "window")
    p.add_argument("--gp-points", type=int, default=window, metavar="N",
                   help="fixed GP window size N of the generated GP mean (default %(default)s)")
    p.add_argument("--force", action="store_true",
                   help="overwrite files in DIR that codegen did not write (default: refuse)")
    from clgp_casadi.cases import CASES

    p.add_argument("--case", choices=list(CASES), default="e",
                   help="the case `make -C DIR sim` simulates in C (default %(default)s)")
    from clgp_casadi.choices import Real, Target

    p.add_argument("--target", choices=choices(Target), default="host",
                   help="also build for a microcontroller: make mcu (arm-none-eabi-gcc ELF), make qemu "
                   "(the sim on the emulated board), make mcu-size (default %(default)s)")
    p.add_argument("--real", choices=choices(Real), default="double",
                   help="C type of every generated number (default %(default)s; float for a "
                   "single-precision FPU such as the Cortex-M4F)")
    from clgp_casadi.cli.simulate import add_simulation_options

    # every option of `clgp simulate`, with the same meaning: the compiled-in run (--T, --dt, the
    # reference, stack, GP target, disturbance scale, --x0, --accel, --delta, the actuator) is the
    # one `clgp simulate` runs with them; --meas-noise is refused (the device's sensors supply it)
    add_simulation_options(p)
    p.set_defaults(func=cmd_codegen)
    return p
