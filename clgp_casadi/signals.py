"""Signals in worker processes: Ctrl-C belongs to the parent, which keeps what finished."""
from __future__ import annotations

import signal


def ignore_sigint() -> None:
    """Process-pool initializer: the worker ignores SIGINT (a Ctrl-C reaches the whole process
    group), so the parent alone handles the interrupt, keeps the finished results and stops the
    pool; no worker prints a traceback of its own."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)
