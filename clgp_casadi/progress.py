"""Progress on stderr, only when stderr is a terminal: one status line rewritten in place.

The one mechanism of the command line and of campaigns (``clgp verify``, ``clgp codegen``,
``clgp campaign``, :func:`~clgp_casadi.campaign.run.run_campaign`).  On a terminal the
line is redrawn with ``\\r`` (a counting bar ``[####   ] 3/10 runs, 4.2 s`` or a stage
``verify: pointwise check, 100000 samples, 3.1 s``), and a background thread keeps the
elapsed time moving during a long stage; anywhere else (a log file, a pipe, CI) nothing is
written at all, so logs get no ``\\r`` line.  Results never go through here: they are
printed on stdout or written as files.
"""
from __future__ import annotations

import sys
import threading
import time
from types import TracebackType
from typing import TextIO

#: Seconds between redraws of the elapsed time while a stage runs.
TICK_S = 0.5
#: Width of the counting bar in characters.
BAR_WIDTH = 30


def is_terminal(stream: TextIO) -> bool:
    """True when ``stream`` is an interactive terminal (``isatty``; False if it cannot tell).

    Parameters
    ----------
    stream : TextIO
        The stream progress would be written to.

    Returns
    -------
    bool
        ``stream.isatty()``, False for a closed stream or one without ``isatty``.
    """
    try:
        return bool(stream.isatty())
    except (AttributeError, ValueError, OSError):
        return False


class Progress:
    """A status line on ``stream`` (default stderr), drawn only if it is a terminal.

    ``Progress("verify")`` shows stages (:meth:`stage`); ``Progress("campaign", total=N,
    unit="runs")`` a counting bar (:meth:`advance`).  Use it as a context manager: the
    line is cleared on exit (``keep=True`` leaves the final bar, ending the line).

    Parameters
    ----------
    label : str
        What is running, at the start of the line.
    total : int or None, optional
        Number of items for a counting bar; None for stages.
    unit : str, optional
        Name of the items counted (default ``"items"``).
    enabled : bool or None, optional
        None (default): draw when ``stream`` is a terminal; False: never; True: only when it
        is a terminal too (callers pass their ``--no-progress`` as ``False``).
    stream : TextIO or None, optional
        Where to draw (default ``sys.stderr`` at construction).
    keep : bool, optional
        Leave the last line on screen when closed (default False: erase it).
    tick : bool, optional
        Redraw the elapsed time every :data:`TICK_S` s from a background thread (default
        True for stages, False for a counting bar).
    """

    def __init__(self, label: str, total: int | None = None, *, unit: str = "items", enabled: bool | None = None,
                 stream: TextIO | None = None, keep: bool = False, tick: bool | None = None) -> None:
        self.stream = sys.stderr if stream is None else stream
        self.label, self.total, self.unit, self.keep = label, total, unit, keep
        self.enabled = enabled is not False and is_terminal(self.stream)
        self.done, self.text, self.t0 = 0, "", time.perf_counter()
        self._width = 0
        self._lock = threading.Lock()
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None
        if self.enabled and (tick if tick is not None else total is None):
            self._thread = threading.Thread(target=self._tick, name="clgp-progress", daemon=True)
            self._thread.start()

    def stage(self, text: str) -> None:
        """Show ``text`` as the current stage (and the elapsed time).

        Parameters
        ----------
        text : str
            What is being done now, e.g. ``"simulating case b (1/3)"``.
        """
        self.text = text
        self._draw()

    def advance(self, n: int = 1) -> None:
        """Count ``n`` more finished items and redraw the bar.

        Parameters
        ----------
        n : int, optional
            Items finished (default 1).
        """
        self.done += n
        self._draw()

    def line(self) -> str:
        """The status line as drawn now: ``label: stage, E s`` or ``[###  ] done/total unit, E s``.

        Returns
        -------
        str
            The text without ``\\r``.
        """
        el = time.perf_counter() - self.t0
        if self.total is None:
            return f"{self.label}: {self.text}, {el:.1f} s" if self.text else f"{self.label}: {el:.1f} s"
        frac = min(self.done / max(self.total, 1), 1.0)
        bar = "#" * int(BAR_WIDTH * frac)
        return f"[{bar:<{BAR_WIDTH}}] {self.done}/{self.total} {self.unit}, {el:.1f} s"

    def close(self) -> None:
        """Stop the clock; erase the line, or end it with a newline when ``keep``."""
        self._stop.set()
        if self._thread is not None:
            self._thread.join()
            self._thread = None
        if not self.enabled:
            return
        with self._lock:
            if self.keep:
                self._write("\r" + self.line().ljust(self._width) + "\n")
            else:
                self._write("\r" + " " * self._width + "\r")
            self.enabled = False

    def __enter__(self) -> Progress:
        return self

    def __exit__(self, exc_type: type[BaseException] | None, exc: BaseException | None,
                 tb: TracebackType | None) -> None:
        self.close()

    def _draw(self) -> None:
        if not self.enabled:
            return
        with self._lock:
            text = self.line()
            self._write("\r" + text.ljust(self._width))
            self._width = max(self._width, len(text))

    def _write(self, text: str) -> None:
        try:
            self.stream.write(text)
            self.stream.flush()
        except (OSError, ValueError):  # a closed terminal: progress is never worth an error
            self.enabled = False

    def _tick(self) -> None:
        while not self._stop.wait(TICK_S):
            self._draw()
