"""The ``clgp`` command line (interfaces.md).

Exit status: 0 success; 1 a verification that found violations or a campaign run that
failed; 2 bad arguments or an invalid plant (one line on stderr); 3 a simulation that
diverged (time and state on stderr).
"""
from __future__ import annotations

import argparse
import json
import sys
import warnings
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from clgp_casadi.cli_args import add_design_options, add_run_options
from clgp_casadi.errors import ClgpError, SimulationDiverged

EXIT_USAGE = 2
EXIT_DIVERGED = 3


class _Parser(argparse.ArgumentParser):
    """argparse that reports a usage error as one line and exit status 2."""

    def error(self, message: str) -> None:  # type: ignore[override]
        self.exit(EXIT_USAGE, f"{self.prog}: error: {message}\n")


def _write_json(path: str | None, data: dict[str, Any]) -> None:
    if path:
        Path(path).parent.mkdir(parents=True, exist_ok=True)
        Path(path).write_text(json.dumps(data, indent=2, allow_nan=False) + "\n")


def _cmd_models(args: argparse.Namespace) -> int:
    from clgp_casadi.loading import bundled_models, load_plant

    print(f"{'name':<20} {'order':>5} {'m':>3}  description")
    for name in bundled_models():
        p = load_plant(name)
        print(f"{p.name:<20} {p.order:>5} {p.m:>3}  {p.description}")
    return 0


def _simulation_inputs(args: argparse.Namespace) -> dict[str, Any]:
    from clgp_casadi.concurrent_learning import StackSettings
    from clgp_casadi.control_law import LawSettings
    from clgp_casadi.design import design
    from clgp_casadi.gp_schedule import GPSchedule
    from clgp_casadi.loading import load_plant
    from clgp_casadi.reference import Reference
    from clgp_casadi.robustness import RobustSettings
    from clgp_casadi.simulation import SimulationSettings

    plant = load_plant(args.plant)
    des = design(plant, gains=args.gains, poles=args.poles)
    law = LawSettings(gamma=args.gamma, robust=RobustSettings(rho=args.rho, mode=args.robust_mode))
    settings = SimulationSettings(
        T=args.T, dt=args.dt, disturbance_scale=args.disturbance_scale,
        stack=StackSettings(capacity=args.stack_size, eps_rec=args.eps_rec),
        gp=GPSchedule(target=args.gp_target),
    )
    return {"plant": plant, "design": des, "law": law, "settings": settings,
            "reference": Reference.sinusoid(args.amplitude, args.omega)}


def _cmd_simulate(args: argparse.Namespace) -> int:
    from clgp_casadi.simulation import simulate

    inputs = _simulation_inputs(args)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        res = simulate(case=args.case, ablation=args.ablation, **inputs)
    for w in caught:
        print(f"clgp: warning: {w.message}", file=sys.stderr)
    m = res.metrics
    phases = ", ".join(f"{k} s: {v:.3f} %" if v is not None else f"{k} s: -"
                       for k, v in m["phase_tracking_error_pct"].items())
    print(f"{m['plant']} case {m['case']}: average tracking error {m['avg_tracking_error_pct']:.3f} % ({phases})")
    print(f"  w_final = [{', '.join(f'{v:.4f}' for v in m['w_final'])}], w* = {m['w_true']}, "
          f"parameter error at end of learning {m['param_error_pct_end_of_learning']:.3f} %")
    print(f"  stack size {m['stack']['size']}, rank {m['stack']['rank']}, lambda_min {m['stack']['lambda_min']:.4g}; "
          f"wall {m['wall_s']:.2f} s")
    _write_json(args.json, m)
    if args.plot:
        from clgp_casadi.plotting import plot_simulation

        plot_simulation(res, args.plot)
    return 0


def _add_simulation_options(p: argparse.ArgumentParser) -> None:
    add_run_options(p)
    add_design_options(p)
    p.add_argument("--stack-size", type=int, default=100, help="history-stack capacity (default 100)")
    p.add_argument("--eps-rec", type=float, default=1e-4, help="stack novelty threshold (default 1e-4)")
    p.add_argument("--disturbance-scale", type=float, default=1.0, help="multiplies d(x, t) (default 1)")
    p.add_argument("--gp-target", choices=["corrected", "paper"], default="corrected",
                   help="GP training-target sign: corrected (default) or the paper's literal one")


def _cmd_reproduce(args: argparse.Namespace) -> int:
    from clgp_casadi.reproduce import format_table, reproduce

    results = reproduce(args.out)
    print(format_table(results))
    _write_json(args.json, {"cases": {c: r.metrics for c, r in results.items()}})
    return 0


def build_parser() -> argparse.ArgumentParser:
    """The ``clgp`` argument parser (also used to generate the CLI reference)."""
    parser = _Parser(prog="clgp", description="Concurrent-learning + GP feedback-linearization tracking control "
                     "(CasADi). Example: clgp simulate chowdhary2010 --case e --json out.json")
    sub = parser.add_subparsers(dest="command", required=True, parser_class=_Parser)
    p = sub.add_parser("models", help="list the bundled plants (name, order, m)",
                       description="List the bundled plants. Example: clgp models")
    p.set_defaults(func=_cmd_models)
    p = sub.add_parser("simulate", help="simulate one paper case on a plant",
                       description="Simulate case a-e of the paper on PLANT (bundled name or plant file). "
                       "Example: clgp simulate chowdhary2010 --case b --json b.json --plot b.png")
    p.add_argument("plant", help="bundled model name (see `clgp models`) or path to a plant file")
    p.add_argument("--case", required=True, choices=["a", "b", "c", "d", "e"])
    p.add_argument("--ablation", choices=["none", "gp-only", "robust-only"], default="none",
                   help="gp-only: GP without robust term; robust-only: robust term without GP")
    p.add_argument("--json", help="write the metrics JSON here")
    p.add_argument("--plot", help="write a PNG of the run here")
    _add_simulation_options(p)
    p.set_defaults(func=_cmd_simulate)
    p = sub.add_parser("reproduce", help="the paper's cases a-e: table and Figure 3 (a)-(f)",
                       description="Run cases a-e on the paper preset, print the table and write the six "
                       "panels of the paper's Figure 3 as PNG. Example: clgp reproduce --out figures --json r.json")
    p.add_argument("--out", default="figures", help="directory for the PNG panels (default: figures)")
    p.add_argument("--json", help="write {\"cases\": {\"a\": <simulate json>, ...}} here")
    p.set_defaults(func=_cmd_reproduce)
    from clgp_casadi.cli_codegen import add_codegen_parser
    from clgp_casadi.cli_verify import add_campaign_parser, add_verify_parser

    add_codegen_parser(sub)
    add_verify_parser(sub)
    add_campaign_parser(sub)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of ``clgp``; returns the exit status."""
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        return int(args.func(args))
    except ClgpError as exc:
        print(f"clgp: error: {exc}", file=sys.stderr)
        return EXIT_USAGE
    except SimulationDiverged as exc:
        print(f"clgp: error: {exc}", file=sys.stderr)
        return EXIT_DIVERGED


if __name__ == "__main__":
    sys.exit(main())
