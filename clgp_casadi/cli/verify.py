"""``clgp verify``: numerical Lyapunov verification of one plant and design.

    clgp verify PLANT [--samples N] [--json FILE] [--plot FILE] [--seed S] [--gains ... | --poles ... | --lqr ...]

The handler returns the exit status: 0 verified, 1 a check failed (violations,
non-Hurwitz gains, ...).
User errors raise :class:`~clgp_casadi.errors.ClgpError`; the CLI prints one line, exits 2.
"""
from __future__ import annotations

import argparse
import warnings
from typing import Any

from clgp_casadi.cli.args import (
    Default,
    RecordGiven,
    float_list,
    given,
    resolve_defaults,
)
from clgp_casadi.cli.common import (
    EXIT_FAILED,
    PLOT_SUFFIXES,
    check_distinct,
    check_output_file,
    shown_warnings,
    write_json,
)
from clgp_casadi.progress import Progress


def cmd_verify(args: argparse.Namespace) -> int:
    """``clgp verify``: print the summary, write JSON / PNG; 0 if verified, else 1.

    Parameters
    ----------
    args : argparse.Namespace
        The parsed ``verify`` options.

    Returns
    -------
    int
        0 verified, 1 (``EXIT_FAILED``) a check failed.

    Raises
    ------
    ClgpError
        For an unwritable ``--json`` / ``--plot``, an invalid plant or option value.
    """
    resolve_defaults(args)
    from clgp_casadi.cli.simulate import settings_from_args
    from clgp_casadi.errors import ClgpError, positive_scalar

    positive_scalar("sampled_loop tolerance", args.sampled_tolerance)  # a bad value first, then the conflict
    if args.no_trajectories and given(args, "sampled_tolerance"):
        raise ClgpError("sampled-tolerance", "judges the simulated runs, and --no-trajectories simulates none; "
                        "drop one of the two")
    from clgp_casadi.verification.box import VerificationBox
    from clgp_casadi.verification.checks import verify

    check_output_file("--json", args.json, inputs=[args.plant])
    check_output_file("--plot", args.plot, PLOT_SUFFIXES, inputs=[args.plant])
    check_distinct({"--json": args.json, "--plot": args.plot})
    inputs = settings_from_args(args)
    plant, des, law, sim_settings, reference = (inputs[k] for k in ("plant", "design", "law", "settings",
                                                                     "reference"))
    box = VerificationBox(e=args.box_e, x=args.box_x, w_tilde=args.box_w, d=tuple(args.box_d),
                          u_gp=tuple(args.box_u_gp))
    with warnings.catch_warnings(record=True) as caught, Progress("verify") as bar:
        warnings.simplefilter("always")
        report = verify(plant, des, samples=args.samples, box=box, law=law, seed=args.seed,
                        trajectories=not args.no_trajectories, cases=tuple(args.cases.split(",")),
                        settings=sim_settings, reference=reference, floor_factor=args.floor_factor,
                        sampled_tolerance=args.sampled_tolerance, progress=bar.stage)
    j = report.to_json()
    j["warnings"] = shown_warnings(caught)  # what was printed, in the CLI's words
    print(format_report(j))
    write_json(args.json, j)
    if args.plot:
        from clgp_casadi.verification.plots import plot_verification

        plot_verification(report, args.plot)
    return 0 if report.passed else EXIT_FAILED


def format_report(j: dict[str, Any]) -> str:
    """A few lines of text for the terminal.

    Parameters
    ----------
    j : dict[str, Any]
        The verification report as JSON (``VerificationReport.to_json()``).

    Returns
    -------
    str
        The summary: verdict, static checks, pointwise checks, trajectories, sampled loop and
        the reasons of a failure, one per line.
    """
    st, pw = j["static"], j["pointwise"]
    lines = [
        (f"{j['plant']} (order {j['order']}, k = {j['gains']}, rho = {j['rho']:g}, {j['robust_mode']}): "
         f"{'VERIFIED' if j['passed'] else 'FAILED'}"),
        (f"  static: Hurwitz {j['hurwitz']} (max Re pole {st['max_real_pole']:.4g}), "
         f"lambda_min(P) {j['p_min_eig']:.4g}, lambda_min(S) {st['s_min_eig']:.4g}, "
         f"Lyapunov residual {j['lyap_residual']:.3g}"),
        (f"  pointwise: {j['violations']} violations in {j['samples']} samples, "
         f"max V'/||e||^2 = {j['max_vdot_over_e2']:.6g} "
         f"(bound -lambda_min(S) = {pw['vdot_bound_neg_lambda_min_S']:.6g})"),
    ]
    for case, tc in j["trajectories"].items():
        cf = tc["certified_fraction"]
        comp = tc["composite_fraction"]
        lines.append(f"  case {case}: V decreases at {_pct(tc['decrease_fraction'])} of {tc['steps_above_floor']} "
                     f"steps above the noise floor; certified function {_pct(cf)}"
                     + (f"; composite during learning {_pct(comp)}" if comp is not None else ""))
    sl = j.get("sampled_loop")
    if sl is None:
        lines.append("  sampled loop: not checked (no simulated runs); the verdict covers the continuous-time "
                     "checks only")
    else:
        for case, c in sl["cases"].items():
            fr = ", ".join(f"{k} s {_pct(v)}" for k, v in c["phase_decrease_fraction"].items())
            lines.append(f"  sampled loop, case {case}{'' if c['certified'] else ' (no robust term: reported only)'}: "
                         f"V falls at every settled step with ||e|| > {_num(c['ultimate_bound_e'])} in "
                         f"{c['final_phase']} s ({c['settled_samples']} settled steps; whole phase "
                         f"{_num(c['final_phase_ultimate_bound_e'])}, whole run {_num(c['run_ultimate_bound_e'])}); "
                         f"V falls at {fr} of steps")
        verdict = {True: "within", False: "OUTSIDE", None: "not checked:"}[sl["passed"]]
        lines.append(f"  sampled loop: ultimate_bound_e = {_num(sl['ultimate_bound_e'])}, {verdict} the limit "
                     f"{_num(sl['limit'])} ({sl['tolerance']:g} x max ||x_ref||)"
                     + (" no simulated case has the robust term" if sl["passed"] is None else ""))
    lines += [f"  reason: {r}" for r in j["reasons"]]
    return "\n".join(lines)


def _num(v: float | None) -> str:
    return "-" if v is None else f"{v:.3g}"


def _pct(v: float | None) -> str:
    return "-" if v is None else f"{100 * v:.2f} %"


def add_verify_parser(subparsers: Any) -> argparse.ArgumentParser:
    """Add ``verify`` to ``subparsers`` (from ``add_subparsers``); sets ``func=cmd_verify``.

    Parameters
    ----------
    subparsers : Any
        The object returned by ``ArgumentParser.add_subparsers``.

    Returns
    -------
    argparse.ArgumentParser
        The ``verify`` parser.
    """
    p = subparsers.add_parser(
        "verify", help="check the Lyapunov decrease: static, sampled pointwise, along trajectories",
        description="Verify V = e^T P e for PLANT: eigenvalue checks, V' < 0 on N random samples of a box, "
        "V(t) along cases b, d, e, and the loop as deployed (sampled, zero-order hold, robust gain of the "
        "previous sample): the ultimate bound on ||e|| outside which V falls. Exit 1 if a check fails. "
        "Example: clgp verify chowdhary2010 --samples 100000 --json v.json --plot v.png")
    p.add_argument("plant", help="bundled model name (see `clgp models`) or path to a plant file")
    ver = "clgp_casadi.verification.checks:verify"
    box = "clgp_casadi.verification.box:VerificationBox"
    p.add_argument("--samples", type=int, default=Default(ver, "samples"),
                   help="pointwise samples (default %(default)s)")
    p.add_argument("--seed", type=int, default=Default(ver, "seed"),
                   help="seed of the pointwise samples and of the runs' measurement noise (default %(default)s)")
    p.add_argument("--json", help="write the report JSON here")
    p.add_argument("--plot", help="write a PNG (V(t), V'/||e||^2 histogram) here")
    p.add_argument("--box-e", type=float, default=Default(box, "e"), help="|e_i| <= this (default %(default)s)")
    p.add_argument("--box-x", type=float, default=Default(box, "x"), help="|x_i| <= this (default %(default)s)")
    p.add_argument("--box-w", type=float, default=Default(box, "w_tilde"),
                   help="|w~_j| <= this (default %(default)s)")
    p.add_argument("--box-d", type=float_list("box-d", 2), default=Default(box, "d", list),
                   help="d range lo,hi (default %(default)s)")
    p.add_argument("--box-u-gp", type=float_list("box-u-gp", 2), default=Default(box, "u_gp", list),
                   help="u_GP range lo,hi (default %(default)s)")
    p.add_argument("--no-trajectories", action="store_true", help="skip the simulated trajectories")
    p.add_argument("--cases", default=Default(ver, "cases", ",".join),
                   help="cases simulated for V(t) (default %(default)s)")
    # every option of `clgp simulate` with its meaning: the runs V(t) and the sampled loop are
    # judged on are the ones `clgp simulate` runs with them (--seed above seeds their noise too)
    from clgp_casadi.cli.simulate import add_simulation_options

    add_simulation_options(p, seed=False)
    p.add_argument("--floor-factor", type=float, default=Default(ver, "floor_factor"),
                   help="noise floor ||e_k|| > F dt (1 + |u_rob,k|) for counted steps (default %(default)s)")
    p.add_argument("--sampled-tolerance", type=float, action=RecordGiven, default=Default(ver, "sampled_tolerance"),
                   metavar="F",
                   help="the sampled loop passes when its ultimate bound on ||e|| is <= F max ||x_ref|| "
                   "(default %(default)s)")
    p.set_defaults(func=cmd_verify)
    return p


