"""Where the generated controller goes: the deployment settings of :func:`generate_controller`.

One frozen value for every deployment choice of ``clgp codegen`` (``--fmu``, ``--target``,
``--real``, ``--compiler``), so the generator, its build files and the command line read
the same fields.
"""
from __future__ import annotations

from dataclasses import dataclass

from clgp_casadi.choices import Real, Target, check_choice
from clgp_casadi.errors import ClgpError


@dataclass(frozen=True)
class Deployment:
    """How the generated project is packaged and built.

    Attributes
    ----------
    fmu : also write the controller and the plant as FMI 2.0 co-simulation FMUs.
    target : ``"host"`` (the build machine) or a microcontroller (``make mcu``/``make qemu``).
    real : the C type of every generated number (``casadi_real`` and the runtime's).
    compiler : the host C compiler of ``--compile`` and the Makefile's default ``CC``.
    """

    fmu: bool = False
    target: Target = "host"
    real: Real = "double"
    compiler: str = "gcc"

    def __post_init__(self) -> None:
        if not isinstance(self.fmu, bool):
            raise ClgpError("fmu", f"must be True or False, got {self.fmu!r}")
        check_choice("target", self.target, Target)
        check_choice("real", self.real, Real)
        if not isinstance(self.compiler, str) or not self.compiler.strip():
            raise ClgpError("compiler", f"must be a non-empty command, got {self.compiler!r}")
