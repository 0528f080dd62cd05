"""A campaign on a real Dask cluster: ``dask scheduler`` and two ``dask worker`` processes on 127.0.0.1.

The cluster is started as operating-system processes (one thread and one worker process each,
the compile cache shared through ``CLGP_CACHE_DIR``), the campaign runs through the CLI's
``--scheduler tcp://127.0.0.1:PORT``, and its result set must equal the serial executor's in
every column but the timings: each run is deterministic wherever it executes (its own seed,
single-threaded BLAS), so the metrics agree bit for bit.  Every process is stopped by the
fixture's finalizer, also when the test fails or a step times out.
"""
from __future__ import annotations

import contextlib
import json
import os
import signal
import socket
import subprocess
import sys
import time
from collections.abc import Iterator
from pathlib import Path

import pytest
from test_campaign import CONFIG as CAMPAIGN_CONFIG  # tests/ is on sys.path (no tests/__init__.py)

from clgp_casadi.campaign.config import TIMING_COLUMNS

pytest.importorskip("distributed", reason="dask.distributed is not installed (the 'distributed' extra)")

# Three short runs of the campaign tests' compressed schedule (T = 2 s, tests/test_campaign.py):
# case e of the paper plant, three seeds, one rho, so both workers get work.
CONFIG = CAMPAIGN_CONFIG.replace("CASE", "e").replace('plants = ["chowdhary2010", "speed_drag"]',
                                                      'plants = ["chowdhary2010"]')
CONFIG = CONFIG.replace("seeds = [0, 1]", "seeds = [0, 1, 2]").replace("rho = [0.01, -0.5]", "rho = [0.01]")

#: Seconds for the cluster to come up (two Python processes importing distributed on a shared
#: 2-core machine take a few seconds) and for one CLI campaign of three 2 s runs.
START_TIMEOUT = 30.0
CAMPAIGN_TIMEOUT = 60.0


def _free_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def _signal_group(p: subprocess.Popen[bytes], sig: signal.Signals) -> None:
    with contextlib.suppress(ProcessLookupError):  # the whole group has exited already
        os.killpg(p.pid, sig)


def _stop(procs: list[subprocess.Popen[bytes]]) -> None:
    """SIGTERM each process group we started (a worker's nanny has a child), then SIGKILL what is left."""
    for p in reversed(procs):  # workers before the scheduler
        if p.poll() is None:
            _signal_group(p, signal.SIGTERM)
    deadline = time.monotonic() + 10
    for p in procs:
        try:
            p.wait(timeout=max(0.1, deadline - time.monotonic()))
        except subprocess.TimeoutExpired:
            _signal_group(p, signal.SIGKILL)
            p.wait(timeout=5)


def _wait_for_workers(address: str, n: int, procs: list[subprocess.Popen[bytes]]) -> None:
    from distributed import Client

    for p in procs:
        if p.poll() is not None:
            raise RuntimeError(f"{p.args} exited with {p.returncode} before the cluster was up")
    with Client(address, timeout=f"{START_TIMEOUT}s") as client:
        client.wait_for_workers(n, timeout=START_TIMEOUT)


def _clgp(*args: str, env: dict[str, str], cwd: Path) -> subprocess.CompletedProcess[str]:
    return subprocess.run([sys.executable, "-m", "clgp_casadi.cli", *args], env=env, cwd=cwd, text=True,
                          capture_output=True, timeout=CAMPAIGN_TIMEOUT, check=False)


@pytest.fixture(scope="module")
def cluster(tmp_path_factory: pytest.TempPathFactory) -> Iterator[tuple[str, dict[str, str], Path]]:
    """``tcp://127.0.0.1:PORT`` of a scheduler with two single-threaded workers, the env they share."""
    tmp = tmp_path_factory.mktemp("dask")
    cache = os.environ.get("CLGP_CACHE_DIR") or str(tmp / "cache")
    env = {**os.environ, "CLGP_CACHE_DIR": cache}
    port = _free_port()
    address = f"tcp://127.0.0.1:{port}"
    dask = [sys.executable, "-m", "dask"]
    procs: list[subprocess.Popen[bytes]] = []
    log = (tmp / "cluster.log").open("wb")
    try:
        procs.append(subprocess.Popen([*dask, "scheduler", "--host", "127.0.0.1", "--port", str(port),
                                       "--no-dashboard"], env=env, cwd=tmp, stdout=log, stderr=log,
                                      start_new_session=True))
        for i in range(2):
            procs.append(subprocess.Popen([*dask, "worker", address, "--nthreads", "1", "--nworkers", "1",
                                           "--no-dashboard", "--local-directory", str(tmp / f"w{i}")],
                                          env=env, cwd=tmp, stdout=log, stderr=log, start_new_session=True))
        try:
            _wait_for_workers(address, 2, procs)
        except (OSError, TimeoutError, RuntimeError) as exc:
            log.flush()
            raise RuntimeError(f"the cluster did not come up ({exc}); its log:\n"
                               f"{(tmp / 'cluster.log').read_text()[-3000:]}") from exc
        yield address, env, tmp
    finally:
        _stop(procs)
        log.close()


def _rows(out: Path) -> list[dict[str, object]]:
    rows = [json.loads(line) for line in (out / "results.jsonl").read_text().splitlines()]
    return sorted(({k: v for k, v in r.items() if k not in TIMING_COLUMNS} for r in rows),
                  key=lambda r: r["run_id"])  # type: ignore[arg-type, return-value]


def test_campaign_on_a_real_scheduler_equals_serial(cluster: tuple[str, dict[str, str], Path]) -> None:
    address, env, tmp = cluster
    config = tmp / "c.toml"
    config.write_text(CONFIG)
    # serial first: it also fills the shared compile cache, so the workers only load the library
    serial = _clgp("campaign", str(config), "--out", str(tmp / "serial"), "--executor", "serial",
                   "--no-progress", env=env, cwd=tmp)
    assert serial.returncode in (0, 1), serial.stderr  # 1: some run did not verify, still a result set
    remote = _clgp("campaign", str(config), "--out", str(tmp / "remote"), "--scheduler", address,
                   "--scheduler-timeout", "10", "--no-progress", env=env, cwd=tmp)
    assert remote.returncode == serial.returncode, remote.stderr
    expected, got = _rows(tmp / "serial"), _rows(tmp / "remote")
    assert [r["run_id"] for r in got] == [0, 1, 2] and all(r["status"] == "ok" for r in got), got
    assert got == expected  # every metric and setting, exactly (deterministic runs, same JSON writer)
    # the runs executed on the cluster's workers, not in the CLI's process
    from distributed import Client

    def finished_runs(dask_scheduler) -> int:  # type: ignore[no-untyped-def]
        # tasks of execute_run that reached memory: the prefix's cumulative counts outlive the
        # tasks, forgotten once the CLI's client had their results (a local function: cloudpickle
        # sends it by value, the scheduler cannot import this test module)
        prefix = dask_scheduler.task_prefixes.get("execute_run")
        return 0 if prefix is None else int(prefix.state_counts.get("memory", 0))

    with Client(address, timeout="10s") as client:
        assert client.run_on_scheduler(finished_runs) == 3

