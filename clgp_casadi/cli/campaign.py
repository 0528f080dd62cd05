"""``clgp campaign``: sweeps of simulate + verify runs from a TOML file.

    clgp campaign CONFIG [--out DIR] [--executor {dask,process,serial}] [--scheduler ADDRESS]

The handler returns the exit status: 0 every run verified, 1 some run failed.
User errors raise :class:`~clgp_casadi.errors.ClgpError`; the CLI prints one line, exits 2.
"""
from __future__ import annotations

import argparse
from typing import Any

from clgp_casadi.cli.common import EXIT_FAILED


def cmd_campaign(args: argparse.Namespace) -> int:
    """``clgp campaign``: run the sweep, write the table and summary; 0 if every run verified."""
    from clgp_casadi.campaign.config import load_config
    from clgp_casadi.campaign.run import run_campaign, write_outputs

    config = load_config(args.config)
    if args.verify_samples is not None:
        config = config.with_verify_samples(args.verify_samples)
    result = run_campaign(config, executor=args.executor, workers=args.workers, scheduler=args.scheduler,
                          progress=not args.no_progress)
    paths = write_outputs(result, args.out)
    print(result.summary_text())
    print("wrote " + ", ".join(str(p) for p in paths))
    return 0 if result.all_passed else EXIT_FAILED


def add_campaign_parser(subparsers: Any) -> argparse.ArgumentParser:
    """Add ``campaign`` to ``subparsers``; sets ``func=cmd_campaign``."""
    p = subparsers.add_parser(
        "campaign", help="sweep plants, gains, Gamma_W, rho, disturbances, references and seeds",
        description="Run a TOML-configured sweep of simulate + verify runs (dask.distributed if installed, "
        "else local processes); write results.csv and summary.md. "
        "Example: clgp campaign sweep.toml --out runs/ --executor process")
    p.add_argument("config", help="campaign TOML file (see docs/verification.md)")
    p.add_argument("--out", default="campaign_out", help="output directory (default campaign_out)")
    p.add_argument("--executor", choices=["dask", "process", "serial"], default=None,
                   help="dask (default if dask.distributed is installed), process or serial")
    p.add_argument("--scheduler", default=None, help="address of a running dask scheduler (implies dask)")
    p.add_argument("--workers", type=int, default=None, help="local workers (default: number of cores)")
    p.add_argument("--verify-samples", type=int, default=None, help="override verify samples per run")
    p.add_argument("--no-progress", action="store_true", help="no progress bar on stderr")
    p.set_defaults(func=cmd_campaign)
    return p
