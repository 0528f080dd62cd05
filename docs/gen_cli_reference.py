"""mkdocs-gen-files script: writes reference/cli.md from the ``clgp`` argument parser."""
from __future__ import annotations

import argparse

import mkdocs_gen_files

from clgp_casadi.cli import build_parser


def _subparsers(parser: argparse.ArgumentParser) -> dict[str, argparse.ArgumentParser]:
    for action in parser._actions:
        if isinstance(action, argparse._SubParsersAction):
            return dict(action.choices)
    return {}


def render() -> str:
    parser = build_parser()
    parser.formatter_class = argparse.RawDescriptionHelpFormatter
    out = ["# Command line reference", "",
           "Generated from the `clgp` argument parser when the site is built.", "",
           "Exit status: 0 success; 1 a verification that failed (violations, or a sampled-loop bound over "
           "its tolerance) or a failed campaign run; 2 bad arguments or an invalid plant (one line on stderr "
           "naming the option or field), or no subcommand (the usage on stderr); 3 a diverged simulation (time "
           "and state); 130 interrupted (Ctrl-C; a campaign keeps its finished runs); 141 stdout closed early "
           "(`clgp models | head -1`: no traceback, and the files asked for are still written).", "",
           "`clgp --version` prints the clgp_casadi, CasADi and python-control versions. `verify`, `codegen` "
           "and `campaign` show their progress on stderr when it is a terminal, never in a log or a pipe.", "",
           "Checked before anything is computed: every output path (`--json`, `--plot` with a known suffix, "
           "`--out`: writable, not a directory where a file is needed or a file where a directory is), the "
           "run size (T / dt samples at most 1e8 and their time series within half the physical memory; "
           "verify samples likewise), `--gp-points` of codegen (at most 20000, a warning above 2000), and "
           "`--scheduler` (reachable within `--scheduler-timeout`). Values with a leading minus may follow "
           "their option as the docs write them: `--poles -2,-3,-4`, `--gains -1,2`.", "",
           "```text", parser.format_help().rstrip(), "```", ""]
    for name, sub in _subparsers(parser).items():
        out += [f"## clgp {name}", "", "```text", sub.format_help().rstrip(), "```", ""]
    return "\n".join(out)


with mkdocs_gen_files.open("reference/cli.md", "w") as fh:
    fh.write(render())
