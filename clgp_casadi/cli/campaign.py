"""``clgp campaign``: sweeps of simulate + verify runs from a TOML file.

    clgp campaign CONFIG [--out DIR] [--executor {dask,process,serial}] [--scheduler ADDRESS]

The handler returns the exit status: 0 every run verified, 1 some run failed.
User errors raise :class:`~clgp_casadi.errors.ClgpError`; the CLI prints one line, exits 2.
"""
from __future__ import annotations

import argparse
import json
import os
import sys
import warnings
from pathlib import Path
from typing import Any

from clgp_casadi.choices import Executor
from clgp_casadi.cli.args import choices
from clgp_casadi.cli.common import EXIT_FAILED, EXIT_INTERRUPTED, check_output_dir, json_safe


def cmd_campaign(args: argparse.Namespace) -> int:
    """``clgp campaign``: run the sweep, write the table and summary; 0 if every run verified.

    Parameters
    ----------
    args : argparse.Namespace
        The parsed ``campaign`` options.

    Returns
    -------
    int
        0 every run verified, 1 some run failed, 130 interrupted (the finished runs are kept in
        ``--out``).

    Raises
    ------
    ClgpError
        For an unwritable ``--out`` or an invalid configuration file.
    """
    from clgp_casadi.campaign.config import load_config
    from clgp_casadi.campaign.run import (
        LargeCampaignWarning,
        check_parquet,
        large_campaign_message,
        run_campaign,
        write_outputs,
    )

    check_output_dir("--out", args.out, inputs=[args.config])
    check_result_set(args.out, args.config, args.force)
    if args.parquet:
        check_parquet()  # before any run, not after the last
    config = load_config(args.config)
    if args.verify_samples is not None:
        config = config.with_verify_samples(args.verify_samples)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    log = out / "results.jsonl"
    workers = 1 if args.executor == "serial" else (args.workers or os.cpu_count() or 1)
    message = large_campaign_message(config, workers)
    if message is not None:
        print(f"clgp: warning: {message}", file=sys.stderr)
    with log.open("w") as fh, warnings.catch_warnings():
        warnings.simplefilter("ignore", LargeCampaignWarning)  # printed above, before the first run

        def sink(row: dict[str, Any]) -> None:  # each finished run, at once: nothing is lost on a stop
            fh.write(json.dumps(json_safe(row), allow_nan=False) + "\n")
            fh.flush()

        result = run_campaign(config, executor=args.executor, workers=args.workers, scheduler=args.scheduler,
                              progress=not args.no_progress, sink=sink, scheduler_timeout=args.scheduler_timeout)
    paths = write_outputs(result, args.out, parquet=args.parquet)
    print(result.summary_text())
    print("wrote " + ", ".join(str(p) for p in [*paths, log]))
    if result.interrupted:
        print(f"clgp: interrupted after {len(result.rows)} of {result.planned} runs; their results are in "
              f"{args.out}", file=sys.stderr)
        return EXIT_INTERRUPTED
    return 0 if result.all_passed else EXIT_FAILED


def check_result_set(out: str, config: str, force: bool) -> None:
    """Refuse an ``--out`` that already holds a campaign result set, unless ``--force``.

    Parameters
    ----------
    out : str
        The output directory.
    config : str
        The campaign file (never overwritten, even with ``--force``).
    force : bool
        Replace an existing result set.

    Raises
    ------
    ClgpError
        Naming ``--out``, if ``out`` holds one of ``RESULT_FILES`` and ``force`` is False, or
        one of them is the campaign file itself.
    """
    from clgp_casadi.campaign.run import RESULT_FILES
    from clgp_casadi.errors import ClgpError
    from clgp_casadi.safe_output import check_writable_target

    found = []
    for name in RESULT_FILES:
        check_writable_target("--out", Path(out) / name, inputs=[config])
        if (Path(out) / name).exists():
            found.append(name)
    if found and not force:
        raise ClgpError("--out", f"{out} already holds a campaign result set ({', '.join(found)}); give --force "
                        "to replace it, or another --out")


def add_campaign_parser(subparsers: Any) -> argparse.ArgumentParser:
    """Add ``campaign`` to ``subparsers``; sets ``func=cmd_campaign``.

    Parameters
    ----------
    subparsers : Any
        The object returned by ``ArgumentParser.add_subparsers``.

    Returns
    -------
    argparse.ArgumentParser
        The ``campaign`` parser.
    """
    p = subparsers.add_parser(
        "campaign", help="sweep plants, gains, Gamma_W, rho, disturbances, references and seeds",
        description="Run a TOML-configured sweep of simulate + verify runs (dask.distributed if installed, "
        "else local processes); write results.csv and summary.md, and results.jsonl as each run finishes "
        "(Ctrl-C keeps the finished runs). "
        "Example: clgp campaign sweep.toml --out runs/ --executor process")
    p.add_argument("config", help="campaign TOML file (see docs/verification.md)")
    p.add_argument("--out", default="campaign_out", help="output directory (default campaign_out)")
    p.add_argument("--executor", choices=choices(Executor), default=None,
                   help="dask (default if dask.distributed is installed), process or serial")
    p.add_argument("--scheduler", default=None, help="address of a running dask scheduler, tcp://HOST:PORT "
                   "(implies dask; checked before any run)")
    p.add_argument("--scheduler-timeout", type=float, default=10.0, metavar="S",
                   help="seconds to wait for the scheduler to answer (default 10)")
    p.add_argument("--workers", type=int, default=None, help="local workers (default: number of cores)")
    p.add_argument("--verify-samples", type=int, default=None, help="override verify samples per run")
    p.add_argument("--no-progress", action="store_true",
                   help="no progress bar (it is shown on stderr only when that is a terminal)")
    p.add_argument("--parquet", action="store_true", help="also write results.parquet (needs the parquet extra)")
    p.add_argument("--force", action="store_true",
                   help="replace the result set (results.csv, summary.md, ...) already in --out (default: refuse)")
    p.set_defaults(func=cmd_campaign)
    return p
