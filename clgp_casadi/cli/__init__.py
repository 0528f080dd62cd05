"""The ``clgp`` command line: :mod:`~clgp_casadi.cli.command` (the parser and ``main``), one
module per subcommand, and :mod:`~clgp_casadi.cli.program` (the process around ``main``).

``main`` and ``build_parser`` load on first use: importing this package imports nothing else
(numpy included), so the program can choose the process's BLAS threads before numpy starts.
"""
from __future__ import annotations

from typing import TYPE_CHECKING

from clgp_casadi._lazy import lazy_exports

if TYPE_CHECKING:
    from clgp_casadi.cli.command import build_parser, main

__all__ = ["build_parser", "main"]
__getattr__, __dir__ = lazy_exports(__name__, {"main": ".command", "build_parser": ".command"})
