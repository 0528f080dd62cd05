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
           "Exit status: 0 success; 1 a verification that found violations or a failed campaign run; "
           "2 bad arguments or an invalid plant (one line on stderr); 3 a diverged simulation.", "",
           "```text", parser.format_help().rstrip(), "```", ""]
    for name, sub in _subparsers(parser).items():
        out += [f"## clgp {name}", "", "```text", sub.format_help().rstrip(), "```", ""]
    return "\n".join(out)


with mkdocs_gen_files.open("reference/cli.md", "w") as fh:
    fh.write(render())
