"""``--scheduler ADDRESS``: checked before any run, within ``--scheduler-timeout`` seconds.

The address must parse and its host resolve; something must accept a TCP connection; and,
for ``tcp://``, it must answer the Dask protocol as a scheduler: the comm handshake and an
``identity`` request whose reply says ``"type": "Scheduler"``.  The exchange runs in its own
event loop on a daemon thread joined with the timeout, so a listener that never answers, or
one that answers in another protocol (an HTTP server: its reply read as a Dask frame header
is a length of exabytes), ends in one :class:`~clgp_casadi.errors.ClgpError` in time,
never in a hang or a traceback.
"""
from __future__ import annotations

import contextlib
import logging
import socket
import threading
import time
from collections.abc import Iterator
from typing import Any

from clgp_casadi.errors import ClgpError

#: Seconds ``--scheduler`` waits for the scheduler to answer (``--scheduler-timeout``).
DEFAULT_SCHEDULER_TIMEOUT = 10.0


def check_scheduler(address: str, timeout: float) -> str:
    """Return ``address`` as ``scheme://host:port`` after checking, within ``timeout`` seconds,
    that the host resolves, something accepts TCP connections on the port and (``tcp://``)
    it answers as a Dask scheduler (:func:`probe_scheduler`); else a :class:`ClgpError`
    naming ``scheduler``.

    Parameters
    ----------
    address : str
        ``tcp://HOST:PORT``, ``tls://HOST:PORT`` or ``HOST:PORT`` (then ``tcp://`` is added).
    timeout : float
        Timeout [s] of the connection and of the protocol probe each.

    Returns
    -------
    str
        The address with its scheme.

    Raises
    ------
    ClgpError
        If the address is malformed, the host does not resolve, no connection is accepted
        within ``timeout``, or the peer does not answer as a Dask scheduler within it.
    """
    from urllib.parse import urlsplit

    text = address.strip() if "://" in address else f"tcp://{address.strip()}"
    try:
        url = urlsplit(text)
        port = url.port
    except ValueError:
        port, url = None, None
    if url is None or url.scheme not in ("tcp", "tls") or not url.hostname or port is None or " " in text:
        raise ClgpError("scheduler", f"must be an address tcp://HOST:PORT (or HOST:PORT), got {address!r}")
    if url.scheme == "tcp":
        _import_distributed()  # before the clock starts: importing is work, not waiting
    deadline = time.monotonic() + timeout
    try:
        socket.getaddrinfo(url.hostname, port, type=socket.SOCK_STREAM)
    except socket.gaierror as exc:
        raise ClgpError("scheduler", f"cannot resolve host {url.hostname!r} of {address}: {exc.strerror}") from None
    try:
        socket.create_connection((url.hostname, port), timeout=timeout).close()
    except OSError as exc:
        reason = "timed out" if isinstance(exc, TimeoutError) else (exc.strerror or str(exc))
        raise ClgpError("scheduler", f"no dask scheduler reachable at {address} within {timeout:g} s "
                        f"({reason})") from None
    if url.scheme == "tcp":
        probe_scheduler(text, max(deadline - time.monotonic(), 0.05), timeout)
    return text


def _import_distributed() -> None:
    try:
        import distributed.comm  # noqa: F401
    except ImportError:
        raise ClgpError("executor", "--scheduler needs dask.distributed: pip install "
                        "'clgp-casadi[distributed]'") from None


@contextlib.contextmanager
def _quiet_distributed() -> Iterator[None]:
    """Silence distributed's loggers during the probe (its failures are reported as one line)."""
    log = logging.getLogger("distributed")
    level = log.level
    log.setLevel(logging.CRITICAL + 1)
    try:
        yield
    finally:
        log.setLevel(level)


async def _identity(address: str, timeout: float) -> Any:
    from distributed.comm import connect

    comm = await connect(address, timeout=timeout)
    try:
        await comm.write({"op": "identity", "reply": True})
        return await comm.read()
    finally:
        comm.abort()


def probe_scheduler(address: str, timeout: float, reported: float | None = None) -> dict[str, Any]:
    """The scheduler's ``identity`` reply, asked over the Dask protocol within ``timeout`` seconds.

    Parameters
    ----------
    address : str
        ``tcp://HOST:PORT``.
    timeout : float
        Seconds for the handshake and the reply together.
    reported : float or None, optional
        The timeout named in the error message (default ``timeout``).

    Returns
    -------
    dict
        The reply (``"type": "Scheduler"``, its ``"address"``, ``"workers"`` ...).

    Raises
    ------
    ClgpError
        Naming ``scheduler``: no answer within ``timeout`` (a silent listener), an answer that
        is not the Dask protocol (e.g. an HTTP server), or a Dask peer that is not a scheduler;
        ``executor`` if dask.distributed is not installed.
    """
    import asyncio

    _import_distributed()
    shown = timeout if reported is None else reported
    out: dict[str, Any] = {}

    def run() -> None:
        try:  # its own timeout a little shorter than the join: the thread reports it itself
            out["reply"] = asyncio.run(asyncio.wait_for(_identity(address, 0.9 * timeout), 0.9 * timeout))
        except BaseException as exc:  # noqa: BLE001 - every failure of the peer becomes one line below
            out["error"] = exc

    with _quiet_distributed():
        worker = threading.Thread(target=run, name="clgp-scheduler-probe", daemon=True)
        worker.start()
        worker.join(timeout)
    if worker.is_alive() or isinstance(out.get("error"), (TimeoutError, asyncio.TimeoutError)):
        raise ClgpError("scheduler", f"{address} accepted a connection but did not answer the dask protocol "
                        f"within {shown:g} s (is it a dask scheduler?)")
    if "error" in out:
        exc = out["error"]
        detail = type(exc).__name__ if isinstance(exc, MemoryError) else f"{type(exc).__name__}: {exc}"
        raise ClgpError("scheduler", f"{address} does not speak the dask protocol ({detail:.160}); is it a "
                        "dask scheduler?")
    reply = out.get("reply")
    if not isinstance(reply, dict) or reply.get("type") != "Scheduler":
        kind = reply.get("type") if isinstance(reply, dict) else type(reply).__name__
        raise ClgpError("scheduler", f"{address} answered the dask protocol but is not a scheduler ({kind!r})")
    return reply
