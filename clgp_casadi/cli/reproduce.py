"""``clgp reproduce``: the paper's cases a-e, the table and Figure 3."""
from __future__ import annotations

import argparse
import fnmatch
import os
from typing import TYPE_CHECKING, Any

from clgp_casadi.cli.common import check_output_dir, check_output_file, write_json

if TYPE_CHECKING:
    from clgp_casadi.result import SimulationResult


def cmd_reproduce(args: argparse.Namespace) -> int:
    """``clgp reproduce``: run cases a-e, print the table, write the JSON, then the figures.

    Parameters
    ----------
    args : argparse.Namespace
        The parsed ``reproduce`` options (``out``, ``json``).

    Returns
    -------
    int
        0.

    Raises
    ------
    ClgpError
        For an unwritable ``--out`` or ``--json``.
    """
    from clgp_casadi.reproduce import format_table, preset_settings, reproduce
    from clgp_casadi.versions import versions

    check_output_dir("--out", args.out)
    check_output_file("--json", args.json)
    _check_json_is_no_panel(args.json, args.out)
    def report(results: dict[str, SimulationResult]) -> None:  # before the figures: kept on an interrupt
        print(format_table(results), flush=True)
        write_json(args.json, {"cases": {c: r.to_json() for c, r in results.items()}, "settings": preset_settings(),
                               "versions": versions()})

    reproduce(args.out, on_results=report)
    return 0


def _check_json_is_no_panel(json_path: str | None, out: str) -> None:
    """``--json`` must not be one of the Figure 3 panels (``fig3*.png``) that go into ``--out``."""
    from pathlib import Path

    from clgp_casadi.errors import ClgpError

    if json_path and Path(os.path.realpath(json_path)).parent == Path(os.path.realpath(out)) \
            and fnmatch.fnmatch(Path(json_path).name, "fig3*.png"):
        raise ClgpError("--json", f"{json_path} is a Figure 3 panel that --out {out} receives; give another file")


def add_reproduce_parser(subparsers: Any) -> argparse.ArgumentParser:
    """Add ``reproduce`` to ``subparsers``; sets ``func=cmd_reproduce``.

    Parameters
    ----------
    subparsers : Any
        The object returned by ``ArgumentParser.add_subparsers``.

    Returns
    -------
    argparse.ArgumentParser
        The ``reproduce`` parser.
    """
    p = subparsers.add_parser("reproduce", help="the paper's cases a-e: table and Figure 3 (a)-(f)",
                       description="Run cases a-e on the paper preset, print the table and write the six "
                       "panels of the paper's Figure 3 as PNG. Example: clgp reproduce --out figures --json r.json")
    p.add_argument("--out", default="figures", help="directory for the PNG panels (default: figures)")
    p.add_argument("--json", help="write {\"cases\": {\"a\": <simulate json>, ...}, \"settings\": ..., "
                   "\"versions\": ...} here")
    p.set_defaults(func=cmd_reproduce)
    return p
