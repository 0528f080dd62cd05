"""A real Dask cluster on 127.0.0.1 as operating-system processes: ``dask scheduler`` and
single-threaded ``dask worker`` processes, for the campaign benchmark and the scheduler test.

Every process runs in its own session, so :func:`local_cluster` stops each one with its
children (a worker's nanny has one) when the block ends, also on an error or a timeout.
"""
from __future__ import annotations

import contextlib
import os
import signal
import socket
import subprocess
import sys
import time
from collections.abc import Iterator, Sequence
from pathlib import Path

#: Seconds for the cluster to come up: Python processes importing distributed (and, with a
#: preload, clgp_casadi) on a shared 2-core machine take a few seconds.
START_TIMEOUT = 30.0


def free_port() -> int:
    """A TCP port on 127.0.0.1 that was free a moment ago."""
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def _signal_group(p: subprocess.Popen[bytes], sig: signal.Signals) -> None:
    with contextlib.suppress(ProcessLookupError):  # the whole group has exited already
        os.killpg(p.pid, sig)


def stop(procs: Sequence[subprocess.Popen[bytes]]) -> None:
    """SIGTERM each process group (workers before the scheduler), then SIGKILL what is left."""
    for p in reversed(procs):
        if p.poll() is None:
            _signal_group(p, signal.SIGTERM)
    deadline = time.monotonic() + 10
    for p in procs:
        try:
            p.wait(timeout=max(0.1, deadline - time.monotonic()))
        except subprocess.TimeoutExpired:
            _signal_group(p, signal.SIGKILL)
            p.wait(timeout=5)


def _wait_for_workers(address: str, n: int, procs: Sequence[subprocess.Popen[bytes]]) -> None:
    from distributed import Client

    for p in procs:
        if p.poll() is not None:
            raise RuntimeError(f"{p.args!r} exited with {p.returncode} before the cluster was up")
    with Client(address, timeout=f"{START_TIMEOUT}s") as client:
        client.wait_for_workers(n, timeout=START_TIMEOUT)


@contextlib.contextmanager
def local_cluster(workers: int, env: dict[str, str], directory: Path,
                  preload: str | None = None) -> Iterator[str]:
    """A scheduler and ``workers`` single-threaded workers; yields ``tcp://127.0.0.1:PORT``.

    Parameters
    ----------
    workers : int
        Worker processes (one thread each).
    env : dict
        Their environment (e.g. a shared ``CLGP_CACHE_DIR``).
    directory : Path
        Working directory, the workers' local directories and ``cluster.log``.
    preload : str, optional
        A module each worker imports at start (``dask worker --preload``).

    Raises
    ------
    RuntimeError
        The cluster did not come up within :data:`START_TIMEOUT`; the message ends with its log.
    """
    port = free_port()
    address = f"tcp://127.0.0.1:{port}"
    dask = [sys.executable, "-m", "dask"]
    extra = ["--preload", preload] if preload else []
    procs: list[subprocess.Popen[bytes]] = []
    log_path = directory / "cluster.log"
    with log_path.open("wb") as log:
        try:
            procs.append(subprocess.Popen([*dask, "scheduler", "--host", "127.0.0.1", "--port", str(port),
                                           "--no-dashboard"], env=env, cwd=directory, stdout=log, stderr=log,
                                          start_new_session=True))
            for i in range(workers):
                procs.append(subprocess.Popen([*dask, "worker", address, "--nthreads", "1", "--nworkers", "1",
                                               "--no-dashboard", "--local-directory", str(directory / f"w{i}"),
                                               *extra], env=env, cwd=directory, stdout=log, stderr=log,
                                              start_new_session=True))
            try:
                _wait_for_workers(address, workers, procs)
            except (OSError, TimeoutError, RuntimeError) as exc:
                log.flush()
                raise RuntimeError(f"the cluster did not come up ({exc}); its log:\n"
                                   f"{log_path.read_text()[-3000:]}") from exc
            yield address
        finally:
            stop(procs)
