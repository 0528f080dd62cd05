"""``clgp report DIR``: the run a generated project's ``make sim`` wrote, as the simulate JSON."""
from __future__ import annotations

import argparse
import json
import sys
import warnings
from pathlib import Path
from typing import Any

from clgp_casadi.cli.common import check_output_file, shown_warnings, write_json
from clgp_casadi.errors import ClgpError


def cmd_report(args: argparse.Namespace) -> int:
    """Read ``DIR/clgp_run.json`` and the run in ``--run`` (default ``DIR/run``); print the JSON.

    The result is made by the function ``simulate`` uses (:func:`clgp_casadi.metrics.result_of_run`),
    so its keys and values are those of ``clgp simulate --json`` for the same case and settings
    (``wall_s`` and the GP's timings are the C run's).

    Parameters
    ----------
    args : argparse.Namespace
        ``directory``, ``run``, ``plant`` and ``json``.

    Returns
    -------
    int
        0.
    """
    from clgp_casadi.loading import load_plant
    from clgp_casadi.metrics import load_run, result_of_run
    from clgp_casadi.run_spec import SPEC_FILE, objects_of_spec

    directory = Path(args.directory)
    run_dir = Path(args.run) if args.run else directory / "run"
    # before any work: the JSON must not replace the run's inputs or a file of the package
    check_output_file("--json", args.json, inputs=[str(directory / SPEC_FILE), *map(str, sorted(run_dir.glob("*")))])
    try:
        spec = json.loads((directory / SPEC_FILE).read_text())
    except (OSError, ValueError) as exc:
        raise ClgpError("directory", f"has no readable {SPEC_FILE} (generate it with clgp codegen): {exc}") from None
    objs = objects_of_spec(spec, load_plant(args.plant) if args.plant else None)
    run = load_run(run_dir)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        res = result_of_run(objs["plant"], objs["case"], design=objs["design"], reference=objs["reference"],
                            law=objs["law"], settings=objs["settings"], run=run, wall_s=run.wall_s)
    data = res.to_json()
    data["warnings"] = shown_warnings(caught)  # printed and recorded in the CLI's words, as simulate does
    if args.json:
        write_json(args.json, data)
    else:
        sys.stdout.write(json.dumps(data, indent=2, allow_nan=False) + "\n")
    return 0


def add_report_parser(subparsers: Any) -> argparse.ArgumentParser:
    """Register ``clgp report``.

    Parameters
    ----------
    subparsers : argparse._SubParsersAction
        The ``clgp`` subcommand registry.

    Returns
    -------
    argparse.ArgumentParser
        The subcommand's parser.
    """
    p = subparsers.add_parser("report", help="the simulate JSON of a generated project's make sim run",
                              description=cmd_report.__doc__.splitlines()[0])  # type: ignore[union-attr]
    p.add_argument("directory", help="the codegen output directory (holds clgp_run.json)")
    p.add_argument("--run", help="the directory <plant>_sim --run wrote (default DIR/run)")
    p.add_argument("--plant", help="the plant, if it was generated from a Plant object (name or file)")
    p.add_argument("--json", help="write the JSON to this file instead of stdout")
    p.set_defaults(func=cmd_report)
    return p
