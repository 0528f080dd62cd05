"""Shared pieces of the ``clgp`` subcommands: the one-line-error parser, exit codes, JSON output."""
from __future__ import annotations

import argparse
import json
from pathlib import Path
from typing import Any

#: Exit status of ``clgp``: 0 success; 1 a verification that failed, a campaign run that failed
#: or a compiler error; 2 bad arguments or an invalid plant; 3 a simulation that diverged.
EXIT_FAILED = 1
EXIT_USAGE = 2
EXIT_DIVERGED = 3


class Parser(argparse.ArgumentParser):
    """argparse that reports a usage error as one line and exit status 2."""

    def error(self, message: str) -> None:  # type: ignore[override]
        self.exit(EXIT_USAGE, f"{self.prog}: error: {message}\n")


def write_json(path: str | None, data: dict[str, Any]) -> None:
    if path:
        Path(path).parent.mkdir(parents=True, exist_ok=True)
        Path(path).write_text(json.dumps(data, indent=2, allow_nan=False) + "\n")
