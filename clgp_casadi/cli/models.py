"""``clgp models``: the bundled plants (name, order, m)."""
from __future__ import annotations

import argparse
from typing import Any


def cmd_models(args: argparse.Namespace) -> int:
    """``clgp models``: print name, order, m and description of every bundled plant.

    Parameters
    ----------
    args : argparse.Namespace
        The parsed ``models`` options (none are read).

    Returns
    -------
    int
        0.
    """
    from clgp_casadi.loading import bundled_models, load_plant

    print(f"{'name':<20} {'order':>5} {'m':>3}  description")
    for name in bundled_models():
        p = load_plant(name)
        order = str(p.order) if p.channels == 1 else ",".join(map(str, p.orders))  # per channel: 2,2
        print(f"{p.name:<20} {order:>5} {p.m:>3}  {p.description}")
    return 0


def add_models_parser(subparsers: Any) -> argparse.ArgumentParser:
    """Add ``models`` to ``subparsers``; sets ``func=cmd_models``.

    Parameters
    ----------
    subparsers : Any
        The object returned by ``ArgumentParser.add_subparsers``.

    Returns
    -------
    argparse.ArgumentParser
        The ``models`` parser.
    """
    p = subparsers.add_parser("models", help="list the bundled plants (name, order, m)",
                              description="List the bundled plants. Example: clgp models")
    p.set_defaults(func=cmd_models)
    return p
