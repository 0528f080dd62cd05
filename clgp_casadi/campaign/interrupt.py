"""Ctrl-C during a campaign: honoured within a fraction of a second, never lost, no worker tracebacks.

Python raises ``KeyboardInterrupt`` at the next bytecode after SIGINT, which may be inside
a CasADi call that converts it (SWIG tries the next overload and drops the exception; a
``DM.__array__`` turns it into another error, which a run reports as a failed row).
:class:`CampaignInterrupt` therefore also records the request: while it is pending the
signal is sent again every :data:`RESEND_S` seconds (so a swallowed interrupt is raised
again at the next chance), and a run that ends in an error while an interrupt is pending
re-raises it (:func:`raise_if_interrupted`) instead of becoming a row.  Worker processes
are started with SIGINT blocked (:func:`sigint_blocked`; the signal mask is inherited
across ``fork`` and ``exec``), so Ctrl-C in the terminal stops only the parent, which then
ends them; a Ctrl-C while they start is held and delivered to the parent right after.
"""
from __future__ import annotations

import contextlib
import os
import signal
import threading
from collections.abc import Iterator
from types import FrameType, TracebackType

#: Seconds between repeated SIGINTs while an interrupt is pending (well under the 1 s promise).
RESEND_S = 0.2
_PENDING = threading.Event()


def interrupt_pending() -> bool:
    """True between a Ctrl-C and the campaign's handling of it (inside :class:`CampaignInterrupt`)."""
    return _PENDING.is_set()


def raise_if_interrupted() -> None:
    """Raise ``KeyboardInterrupt`` if a Ctrl-C is pending (a run's error was the interrupt in disguise).

    Raises
    ------
    KeyboardInterrupt
        If :func:`interrupt_pending`.
    """
    if _PENDING.is_set():
        raise KeyboardInterrupt


class CampaignInterrupt:
    """Context of a campaign's runs: SIGINT raises ``KeyboardInterrupt`` and is repeated until handled.

    ``with CampaignInterrupt() as stop: ... except KeyboardInterrupt: stop.acknowledge()``;
    outside the main thread (where no signal handler can be set) it does nothing.
    """

    def __init__(self) -> None:
        self._acknowledged = threading.Event()
        self._previous: object = None
        self._active = False

    def __enter__(self) -> CampaignInterrupt:
        if threading.current_thread() is threading.main_thread():
            _PENDING.clear()
            self._previous = signal.signal(signal.SIGINT, self._handler)
            self._active = True
        return self

    def _handler(self, signum: int, frame: FrameType | None) -> None:
        if self._acknowledged.is_set():
            return  # a repeat that arrives after the campaign took the interrupt
        if not _PENDING.is_set():
            _PENDING.set()
            threading.Thread(target=self._resend, name="clgp-interrupt", daemon=True).start()
        raise KeyboardInterrupt

    def _resend(self) -> None:
        while not self._acknowledged.wait(RESEND_S):
            os.kill(os.getpid(), signal.SIGINT)

    def acknowledge(self) -> None:
        """The interrupt is being handled: stop repeating it and ignore late repeats."""
        self._acknowledged.set()

    def __exit__(self, exc_type: type[BaseException] | None, exc: BaseException | None,
                 tb: TracebackType | None) -> None:
        self._acknowledged.set()
        if self._active:
            signal.signal(signal.SIGINT, self._previous)  # type: ignore[arg-type]
            _PENDING.clear()


@contextlib.contextmanager
def sigint_blocked() -> Iterator[None]:
    """SIGINT blocked in this thread while worker processes are started from it.

    The children inherit the blocked mask (they never see Ctrl-C, so they print no
    traceback); a SIGINT that arrives meanwhile stays pending and is delivered to this
    process when the block ends.
    """
    if not hasattr(signal, "pthread_sigmask"):
        yield
        return
    signal.pthread_sigmask(signal.SIG_BLOCK, {signal.SIGINT})
    try:
        yield
    finally:
        signal.pthread_sigmask(signal.SIG_UNBLOCK, {signal.SIGINT})


@contextlib.contextmanager
def sigint_ignored() -> Iterator[None]:
    """SIGINT ignored process-wide while dask's local workers start.

    Their processes are started from dask's own threads and run under ``asyncio.run``,
    whose SIGINT handler would cancel the worker (with tracebacks); an ignored SIGINT stays
    ignored across ``exec`` and asyncio leaves it so.  A Ctrl-C during the start-up itself
    (a second or two) is not seen; one after it is.  Main thread only; elsewhere a no-op.
    """
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    previous = signal.signal(signal.SIGINT, signal.SIG_IGN)
    try:
        yield
    finally:
        signal.signal(signal.SIGINT, previous)
