"""Every enumerated option of the package, each once, as a ``Literal``.

The settings type-check against these, validate with :func:`check_choice` and the
command line offers ``typing.get_args`` of the same Literal, so a new choice is added in
one place.  This module imports nothing heavy (the CLI builds its parsers from it).
"""
from __future__ import annotations

from typing import Any, Literal, get_args

from clgp_casadi.errors import ClgpError

#: The robust term: the paper's sgn, or the boundary layer sat(s / delta).
RobustMode = Literal["sign", "boundary_layer"]
#: The GP target: corrected (a - w^T phi) or the paper's literal sign (for the ablation).
GPTarget = Literal["corrected", "paper"]
#: Ablations of a case: as in the paper, GP only, robust term only.
Ablation = Literal["none", "gp-only", "robust-only"]
#: Discretization of the CL update over one sample.
CLStep = Literal["implicit", "explicit"]
#: Whether x_n' is measured or estimated.
AccelMode = Literal["measured", "estimated"]
#: The fused simulation step: CasADi's VM, or the same step compiled with gcc.
Backend = Literal["compiled"]
#: Where a campaign runs.
Executor = Literal["dask", "process", "serial"]
#: Where generated code runs: the build machine, or a Cortex-M (single / double precision FPU).
Target = Literal["host", "cortex-m4f", "cortex-m7"]
#: The C type of every generated number.
Real = Literal["double", "float"]
#: Where Controller runs the learner: inside each step, or in the caller's Controller.learn().
LearnMode = Literal["step", "background"]


def check_choice(field: str, value: Any, literal: Any) -> Any:
    """Return ``value`` if it is one of ``get_args(literal)``.

    Parameters
    ----------
    field : str
        Name of the input, for the error message.
    value : Any
        The value to check.
    literal : Any
        A ``typing.Literal`` of this module (e.g. :data:`RobustMode`).

    Returns
    -------
    Any
        ``value`` unchanged.

    Raises
    ------
    ClgpError
        Naming ``field`` and the choices.
    """
    options = get_args(literal)
    if value not in options:
        raise ClgpError(field, f"must be one of {', '.join(map(str, options))}, got {value!r}")
    return value
