"""The ``clgp`` command line: the parser of every subcommand (one module each) and ``main``.

Exit status: 0 success; 1 a verification that found violations or a campaign run that
failed; 2 bad arguments or an invalid plant (one line on stderr), or no subcommand (the
usage on stderr); 3 a simulation that diverged (time and state on stderr); 130 interrupted
(Ctrl-C; a campaign keeps the runs finished so far); 141 stdout closed early (``clgp models
| head -1``: quietly, the files asked for still written).
"""
from __future__ import annotations

import argparse
import sys
from collections.abc import Sequence
from typing import Any

from clgp_casadi.cli.campaign import add_campaign_parser
from clgp_casadi.cli.codegen import add_codegen_parser
from clgp_casadi.cli.common import (
    EXIT_CLOSED_PIPE,
    EXIT_DIVERGED,
    EXIT_FAILED,
    EXIT_INTERRUPTED,
    EXIT_USAGE,
    ClosedPipeGuard,
    Parser,
)
from clgp_casadi.cli.models import add_models_parser
from clgp_casadi.cli.report import add_report_parser
from clgp_casadi.cli.reproduce import add_reproduce_parser
from clgp_casadi.cli.simulate import add_simulate_parser
from clgp_casadi.cli.verify import add_verify_parser
from clgp_casadi.errors import ClgpError, CompileError, SimulationDiverged

__all__ = ["build_parser", "main"]


def build_parser() -> argparse.ArgumentParser:
    """The ``clgp`` argument parser (also used to generate the CLI reference)."""
    parser = Parser(prog="clgp", description="Concurrent-learning + GP feedback-linearization tracking control "
                    "(CasADi). Example: clgp simulate chowdhary2010 --case e --json out.json")
    parser.add_argument("--version", action=_VersionAction,
                        help="print the clgp_casadi, CasADi and python-control versions and exit")
    sub = parser.add_subparsers(dest="command", title="subcommands", metavar="COMMAND", parser_class=Parser,
                                help="`clgp COMMAND --help` for its options")
    for add in (add_models_parser, add_simulate_parser, add_reproduce_parser, add_codegen_parser,
                add_verify_parser, add_campaign_parser, add_report_parser):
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
        The subcommand's status; 2 (``EXIT_USAGE``) after a :class:`ClgpError` or without a
        subcommand (then the usage on stderr), 3 (``EXIT_DIVERGED``) after a
        :class:`SimulationDiverged`, 130 on Ctrl-C, each with one line on stderr; 141
        (``EXIT_CLOSED_PIPE``) when stdout was closed before the command ended.

    Raises
    ------
    SystemExit
        From argparse, for ``--help`` and ``--version`` (status 0) or a usage error (status 2).
    """
    parser = build_parser()
    stdout, guard = sys.stdout, ClosedPipeGuard(sys.stdout)
    sys.stdout = guard
    try:
        status = _run(parser, argv)
        guard.flush()  # the last buffered text: a reader gone by now is a closed pipe too
    finally:
        sys.stdout = stdout
    return EXIT_CLOSED_PIPE if guard.closed_pipe else status


def _run(parser: argparse.ArgumentParser, argv: Sequence[str] | None) -> int:
    args = parser.parse_args(argv)
    if args.command is None:  # bare `clgp`: the usage and the subcommands, as for a usage error
        parser.print_help(sys.stderr)
        return EXIT_USAGE
    try:
        return int(args.func(args))
    except ClgpError as exc:
        print(f"clgp: error: {exc}", file=sys.stderr)
        return EXIT_USAGE
    except SimulationDiverged as exc:
        print(f"clgp: error: {exc}", file=sys.stderr)
        return EXIT_DIVERGED
    except CompileError as exc:  # no C compiler, or it failed: what is missing, in one line
        print(f"clgp: error: {str(exc).splitlines()[0]}", file=sys.stderr)
        return EXIT_FAILED
    except KeyboardInterrupt:
        print("clgp: interrupted", file=sys.stderr)
        return EXIT_INTERRUPTED
    except Exception as exc:
        # CasADi's bindings turn a Ctrl-C inside a Function call into a RuntimeError raised
        # from the KeyboardInterrupt: still an interrupt, not a crash
        if isinstance(exc.__cause__, KeyboardInterrupt) or isinstance(exc.__context__, KeyboardInterrupt):
            print("clgp: interrupted", file=sys.stderr)
            return EXIT_INTERRUPTED
        raise


class _VersionAction(argparse.Action):
    """``--version``: the versions from the installed metadata (nothing imported), then exit 0."""

    def __init__(self, option_strings: Sequence[str], dest: str, help: str | None = None) -> None:
        super().__init__(option_strings, dest, nargs=0, default=argparse.SUPPRESS, help=help)

    def __call__(self, parser: argparse.ArgumentParser, namespace: argparse.Namespace, values: Any,
                 option_string: str | None = None) -> None:
        from clgp_casadi.versions import version_text

        print(version_text())
        parser.exit(0)

