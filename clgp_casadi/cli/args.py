"""Argument types and option groups shared by the ``clgp`` subcommands.

Defaults are not retyped here: a :class:`Default` names the settings field (or function
parameter) it mirrors and is read only when needed, by ``--help`` of a subcommand
(``%(default)s``) or by :func:`resolve_defaults` in the handler, so ``clgp --help``
imports none of the settings modules.  Choices come from :mod:`clgp_casadi.choices`.
"""
from __future__ import annotations

import argparse
import dataclasses
import importlib
import inspect
from collections.abc import Callable
from typing import Any, get_args

from clgp_casadi.choices import CLStep, RobustMode


class Default:
    """The default of ``module:Name.attr``: a dataclass field or a function parameter.

    ``str()`` gives the value for help texts; :meth:`value` the value itself, passed
    through ``convert`` (e.g. a tuple to the list an option's type produces).
    """

    def __init__(self, target: str, attr: str, convert: Callable[[Any], Any] | None = None) -> None:
        self.target, self.attr, self.convert = target, attr, convert

    def value(self) -> Any:
        """The default itself, looked up in its settings dataclass or function only now (lazily)."""
        module, _, name = self.target.partition(":")
        obj: Any = importlib.import_module(module)
        for part in name.split("."):
            obj = getattr(obj, part)
        if dataclasses.is_dataclass(obj):
            fld = {f.name: f for f in dataclasses.fields(obj)}[self.attr]
            factory: Any = fld.default_factory
            v = fld.default if fld.default is not dataclasses.MISSING else factory()
        else:
            v = inspect.signature(obj).parameters[self.attr].default
        return self.convert(v) if self.convert is not None else v

    def __str__(self) -> str:
        v = self.value()
        return ",".join(map(str, v)) if isinstance(v, (list, tuple)) else str(v)


class RecordGiven(argparse.Action):
    """Store the value like ``store`` and note that the option was given (``given(args, dest)``)."""

    def __call__(self, parser: argparse.ArgumentParser, namespace: argparse.Namespace, values: Any,
                 option_string: str | None = None) -> None:
        setattr(namespace, self.dest, values)
        setattr(namespace, f"{self.dest}__given", True)


def given(args: argparse.Namespace, dest: str) -> bool:
    """True when the option of ``dest`` (added with ``action=RecordGiven``) was on the command line.

    Parameters
    ----------
    args : argparse.Namespace
        The parsed options.
    dest : str
        The option's destination (``"delta"``).

    Returns
    -------
    bool
        Whether the user gave it (its default does not count).
    """
    return bool(getattr(args, f"{dest}__given", False))


def resolve_defaults(args: argparse.Namespace) -> argparse.Namespace:
    """Replace every :class:`Default` left in ``args`` (an option not given) by its value.

    Parameters
    ----------
    args : argparse.Namespace
        Parsed options; changed in place.

    Returns
    -------
    argparse.Namespace
        ``args`` itself.
    """
    for k, v in vars(args).items():
        if isinstance(v, Default):
            setattr(args, k, v.value())
    return args


def choices(literal: Any) -> list[str]:
    """The options of a :mod:`clgp_casadi.choices` Literal.

    Parameters
    ----------
    literal : Any
        A ``typing.Literal``.

    Returns
    -------
    list[str]
        ``list(typing.get_args(literal))``.
    """
    return list(get_args(literal))


def float_list(field: str, count: int | None = None) -> Any:
    """argparse type: ``"1,2.5"`` -> ``[1.0, 2.5]`` (exactly ``count`` numbers if given).

    Parameters
    ----------
    field : str
        Option name used in the error message.
    count : int or None, optional
        Required number of values; ``None`` accepts any.

    Returns
    -------
    Callable[[str], list[float]]
        The parser; it raises ``argparse.ArgumentTypeError`` for a non-number or a wrong count.
    """
    def parse(text: str) -> list[float]:
        try:
            parts = text.split(",")
            if any(not v.strip() for v in parts):  # "1,,2" is not [1, 2]: a value is missing
                raise ValueError
            vals = [float(v) for v in parts]
        except ValueError:
            raise argparse.ArgumentTypeError(f"{field} must be comma-separated numbers (none empty), "
                                             f"got {text!r}") from None
        if count is not None and len(vals) != count:
            raise argparse.ArgumentTypeError(f"{field} needs {count} numbers, got {text!r}")
        return vals
    return parse


def per_channel(parse: Callable[[str], list[Any]]) -> Callable[[str], list[Any]]:
    """argparse type: ``parse`` of one group, or of each ``;``-separated group (one per channel).

    Parameters
    ----------
    parse : callable
        The parser of one comma-separated group (:func:`float_list`, :func:`complex_list`).

    Returns
    -------
    Callable[[str], list]
        ``"20,20"`` -> ``[20.0, 20.0]``; ``"20,20;12,7"`` -> ``[[20.0, 20.0], [12.0, 7.0]]``.
    """
    def parse_groups(text: str) -> list[Any]:
        if ";" not in text:
            return parse(text)
        return [parse(group) for group in text.split(";")]
    return parse_groups


def complex_list(text: str) -> list[complex]:
    """argparse type for poles: ``"-2,-3"`` or ``"-1+2j,-1-2j"``.

    Parameters
    ----------
    text : str
        Comma-separated real or complex numbers (spaces ignored).

    Returns
    -------
    list[complex]
        The values.

    Raises
    ------
    argparse.ArgumentTypeError
        If an entry is not a number.
    """
    try:
        return [complex(v.replace(" ", "")) for v in text.split(",") if v.strip()]
    except ValueError:
        raise argparse.ArgumentTypeError(
            f"poles must be comma-separated numbers (e.g. -2,-3 or -1+2j,-1-2j), got {text!r}") from None


def add_design_options(p: argparse.ArgumentParser) -> None:
    """--gains | --poles | --lqr, --gamma, --cl-step, --rho, --robust-mode.

    Parameters
    ----------
    p : argparse.ArgumentParser
        The subcommand parser the options are added to.
    """
    g = p.add_mutually_exclusive_group()
    g.add_argument("--gains", type=per_channel(float_list("gains")), default=None,
                   help="k_1,...,k_n (default: 20,20 for order 2, else all poles at -3); per channel of a "
                   "multi-input plant separated by ';' (20,20;12,7)")
    g.add_argument("--poles", type=per_channel(complex_list), default=None,
                   help="closed-loop poles, e.g. --poles -2,-3,-4 or -1+2j,-1-2j (complex ones in conjugate pairs); "
                   "per channel separated by ';' (-3,-3;-2,-4)")
    g.add_argument("--lqr", type=per_channel(float_list("lqr")), default=None, metavar="Q1,..,Qn,R",
                   help="gains from python-control's lqr on the integrator chain: Q = diag(Q1..Qn), R "
                   "(n + 1 positive numbers)")
    law = "clgp_casadi.control_law:LawSettings"
    robust = "clgp_casadi.robustness:RobustSettings"
    p.add_argument("--gamma", type=float, default=Default(law, "gamma"),
                   help="CL learning rate Gamma_W (default %(default)s)")
    p.add_argument("--cl-step", choices=choices(CLStep), default=Default(law, "cl_step"),
                   help="CL discretization (default %(default)s): implicit (backward Euler on the stack term, "
                   "stable for any dt*gamma*lambda_max) or explicit (the paper's Euler step, needs "
                   "dt*gamma*lambda_max < 2)")
    p.add_argument("--rho", type=float, default=Default(robust, "rho"),
                   help="robust-gain margin rho (default %(default)s)")
    p.add_argument("--robust-mode", choices=choices(RobustMode), default=Default(robust, "mode"),
                   help="sign: sgn(b^T P e), or boundary_layer: sat(b^T P e / delta) (default %(default)s)")


def add_run_options(p: argparse.ArgumentParser) -> None:
    """--T, --dt, --amplitude, --omega, --reference, --state-limit (the paper preset by default).

    Parameters
    ----------
    p : argparse.ArgumentParser
        The subcommand parser the options are added to.
    """
    sim = "clgp_casadi.simulation:SimulationSettings"
    sinusoid = "clgp_casadi.reference:Reference.sinusoid"
    p.add_argument("--T", type=float, default=Default(sim, "T"), help="duration in s (default %(default)s)")
    p.add_argument("--dt", type=float, default=Default(sim, "dt"),
                   help="control sample time in s (default %(default)s)")
    p.add_argument("--amplitude", type=float, default=Default(sinusoid, "amplitude"),
                   help="reference amplitude A in r = A sin(omega t) (default %(default)s)")
    p.add_argument("--omega", type=float, default=Default(sinusoid, "omega"),
                   help="reference frequency omega in rad/s (default %(default)s)")
    p.add_argument("--reference", metavar="EXPR|auto", default=None,
                   help="r(t) as a formula in t, e.g. \"0.5*sin(t)+0.2*sin(3.1*t)\" (numbers, t, pi, e, "
                   "+ - * / **, sin cos tan exp log sqrt tanh sinh cosh atan; replaces --amplitude/--omega), "
                   "or auto: a sum of sines designed to excite the history stack (see --state-limit)")
    p.add_argument("--state-limit", type=float_list("state-limit"), default=None, metavar="L1[,L2..]",
                   help="with --reference auto: bounds on |r|, |r'|, ... (default 1 on |r| only)")


def design_from_args(plant: Any, args: argparse.Namespace) -> Any:
    """The design of ``--gains`` | ``--poles`` | ``--lqr Q1,..,Qn,R`` (default gains without any).

    ``--lqr`` gives k = R^-1 b^T X of ``ct.lqr(A, b, diag(Q1..Qn), R)`` on the chain
    (:func:`clgp_casadi.design.gains_from_lqr`); python-control is imported only then.

    Parameters
    ----------
    plant : Plant
        The loaded plant (its order n).
    args : argparse.Namespace
        Parsed options with ``gains``, ``poles`` and ``lqr`` (None when not given).

    Returns
    -------
    Design
        ``design(plant, gains=..., poles=..., lqr=...)``.

    Raises
    ------
    ClgpError
        ``lqr`` without n + 1 numbers or with one that is not positive; or as ``design``.
    """
    import numpy as np

    from clgp_casadi.design import design
    from clgp_casadi.errors import ClgpError

    orders = plant.orders
    options = {"gains": args.gains, "poles": args.poles, "lqr": getattr(args, "lqr", None)}
    for name, value in options.items():  # one group per channel (';'), a plain list for one channel
        grouped = bool(value) and isinstance(value[0], list)
        if value is not None and grouped != (len(orders) > 1):
            raise ClgpError(name, f"needs one group per channel separated by ';' ({len(orders)} channels)"
                            if len(orders) > 1 else "has groups separated by ';' but the plant has one channel")
        if grouped and len(value) != len(orders):
            raise ClgpError(name, f"needs one group per channel ({len(orders)}), got {len(value)}")

    def weights(lqr: list[float], n: int, where: str = "") -> tuple[np.ndarray, float]:
        if len(lqr) != n + 1:
            raise ClgpError("lqr", f"{where}needs n + 1 = {n + 1} numbers Q1,..,Q{n},R for order {n}, got {len(lqr)}")
        if not all(0 < v < np.inf for v in lqr):
            raise ClgpError("lqr", f"{where}Q1..Qn and R must be positive and finite, got {lqr}")
        return np.diag(lqr[:n]), lqr[n]
    lqr = options["lqr"]
    if lqr is not None:
        lqr = ([weights(q, ni, f"channel {i + 1}: ") for i, (q, ni) in enumerate(zip(lqr, orders))]
               if len(orders) > 1 else weights(lqr, orders[0]))
    return design(plant, gains=args.gains, poles=args.poles, lqr=lqr)
