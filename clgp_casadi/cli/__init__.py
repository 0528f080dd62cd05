"""The ``clgp`` command line: one module per subcommand, wired here.

Exit status: 0 success; 1 a verification that found violations or a campaign run that
failed; 2 bad arguments or an invalid plant (one line on stderr); 3 a simulation that
diverged (time and state on stderr); 130 interrupted (Ctrl-C; a campaign keeps the runs
finished so far).
"""
from __future__ import annotations

import argparse
import sys
from collections.abc import Sequence

from clgp_casadi.cli.campaign import add_campaign_parser
from clgp_casadi.cli.codegen import add_codegen_parser
from clgp_casadi.cli.common import EXIT_DIVERGED, EXIT_INTERRUPTED, EXIT_USAGE, Parser
from clgp_casadi.cli.models import add_models_parser
from clgp_casadi.cli.reproduce import add_reproduce_parser
from clgp_casadi.cli.simulate import add_simulate_parser
from clgp_casadi.cli.verify import add_verify_parser
from clgp_casadi.errors import ClgpError, SimulationDiverged

__all__ = ["build_parser", "main"]


def build_parser() -> argparse.ArgumentParser:
    """The ``clgp`` argument parser (also used to generate the CLI reference)."""
    parser = Parser(prog="clgp", description="Concurrent-learning + GP feedback-linearization tracking control "
                    "(CasADi). Example: clgp simulate chowdhary2010 --case e --json out.json")
    sub = parser.add_subparsers(dest="command", required=True, parser_class=Parser)
    for add in (add_models_parser, add_simulate_parser, add_reproduce_parser, add_codegen_parser,
                add_verify_parser, add_campaign_parser):
        add(sub)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of ``clgp``; returns the exit status.

    Parameters
    ----------
    argv : Sequence[str] or None, optional
        The arguments without the program name; ``None`` reads ``sys.argv[1:]``.

    Returns
    -------
    int
        The subcommand's status; 2 (``EXIT_USAGE``) after a :class:`ClgpError`, 3
        (``EXIT_DIVERGED``) after a :class:`SimulationDiverged`, 130 on Ctrl-C; each with one
        line on stderr.

    Raises
    ------
    SystemExit
        From argparse, for ``--help`` (status 0) or a usage error (status 2).
    """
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
    except KeyboardInterrupt:
        print("clgp: interrupted", file=sys.stderr)
        return EXIT_INTERRUPTED


if __name__ == "__main__":
    sys.exit(main())
