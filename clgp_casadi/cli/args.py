"""Argument types and option groups shared by the ``clgp`` subcommands."""
from __future__ import annotations

import argparse
from typing import Any


def float_list(field: str, count: int | None = None) -> Any:
    """argparse type: ``"1,2.5"`` -> ``[1.0, 2.5]`` (exactly ``count`` numbers if given)."""
    def parse(text: str) -> list[float]:
        try:
            vals = [float(v) for v in text.split(",") if v.strip()]
        except ValueError:
            raise argparse.ArgumentTypeError(f"{field} must be comma-separated numbers, got {text!r}") from None
        if count is not None and len(vals) != count:
            raise argparse.ArgumentTypeError(f"{field} needs {count} numbers, got {text!r}")
        return vals
    return parse


def complex_list(text: str) -> list[complex]:
    """argparse type for poles: ``"-2,-3"`` or ``"-1+2j,-1-2j"``."""
    try:
        return [complex(v.replace(" ", "")) for v in text.split(",") if v.strip()]
    except ValueError:
        raise argparse.ArgumentTypeError(
            f"poles must be comma-separated numbers (e.g. -2,-3 or -1+2j,-1-2j), got {text!r}") from None


def add_design_options(p: argparse.ArgumentParser) -> None:
    """--gains | --poles, --gamma, --cl-step, --rho, --robust-mode."""
    g = p.add_mutually_exclusive_group()
    g.add_argument("--gains", type=float_list("gains"), default=None,
                   help="k_1,...,k_n (default: 20,20 for order 2, else all poles at -3); "
                   "write --gains=-1,2 for a leading minus")
    g.add_argument("--poles", type=complex_list, default=None, help="closed-loop poles, e.g. --poles=-2,-3,-4")
    p.add_argument("--gamma", type=float, default=3.0, help="CL learning rate Gamma_W (default 3)")
    p.add_argument("--cl-step", choices=["implicit", "explicit"], default="implicit",
                   help="CL discretization: implicit (default; backward Euler on the stack term, stable "
                   "for any dt*gamma*lambda_max) or explicit (the paper's Euler step, needs dt*gamma*lambda_max < 2)")
    p.add_argument("--rho", type=float, default=0.01, help="robust-gain margin rho (default 0.01)")
    p.add_argument("--robust-mode", choices=["sign", "boundary_layer"], default="sign",
                   help="sgn(b^T P e) (default) or the boundary layer sat(b^T P e / delta)")


def add_run_options(p: argparse.ArgumentParser) -> None:
    """--T, --dt, --amplitude, --omega, --reference, --state-limit (the paper preset by default)."""
    p.add_argument("--T", type=float, default=30.0, help="duration in s (default 30)")
    p.add_argument("--dt", type=float, default=1e-3, help="control sample time in s (default 0.001)")
    p.add_argument("--amplitude", type=float, default=0.5, help="reference amplitude A in r = A sin(omega t)")
    p.add_argument("--omega", type=float, default=1.0, help="reference frequency omega in rad/s (default 1)")
    p.add_argument("--reference", metavar="EXPR|auto", default=None,
                   help="r(t) as a formula in t, e.g. \"0.5*sin(t)+0.2*sin(3.1*t)\" (numbers, t, pi, e, "
                   "+ - * / **, sin cos tan exp log sqrt tanh sinh cosh atan; replaces --amplitude/--omega), "
                   "or auto: a sum of sines designed to excite the history stack (see --state-limit)")
    p.add_argument("--state-limit", type=float_list("state-limit"), default=None, metavar="L1[,L2..]",
                   help="with --reference auto: bounds on |r|, |r'|, ... (default 1 on |r| only)")
