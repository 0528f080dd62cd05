"""A campaign on a real Dask cluster: ``dask scheduler`` and two ``dask worker`` processes on 127.0.0.1.

The cluster is started as operating-system processes (``benchmarks.dask_cluster``: one
thread and one worker process each, the compile cache shared through ``CLGP_CACHE_DIR``), the
campaign runs through the CLI's ``--scheduler tcp://127.0.0.1:PORT``, and its result set must
equal the serial executor's in every column but the timings: each run is deterministic
wherever it executes (its own seed, single-threaded BLAS), so the metrics agree bit for bit.
Every process is stopped when the module's tests end, also when one fails or times out.
"""
from __future__ import annotations

import json
import os
import subprocess
import sys
from collections.abc import Iterator
from pathlib import Path

import pytest
from test_campaign import CONFIG as CAMPAIGN_CONFIG  # tests/ is on sys.path (no tests/__init__.py)

from clgp_casadi.campaign.config import TIMING_COLUMNS

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))
from benchmarks.dask_cluster import local_cluster  # noqa: E402

pytest.importorskip("distributed", reason="dask.distributed is not installed (the 'distributed' extra)")

# Three short runs of the campaign tests' compressed schedule (T = 2 s, tests/test_campaign.py):
# case e of the paper plant, three seeds, one rho, so both workers get work.
CONFIG = CAMPAIGN_CONFIG.replace("CASE", "e").replace('plants = ["chowdhary2010", "speed_drag"]',
                                                      'plants = ["chowdhary2010"]')
CONFIG = CONFIG.replace("seeds = [0, 1]", "seeds = [0, 1, 2]").replace("rho = [0.01, -0.5]", "rho = [0.01]")

#: Seconds for one CLI campaign of three 2 s runs.
CAMPAIGN_TIMEOUT = 60.0


def _clgp(*args: str, env: dict[str, str], cwd: Path) -> subprocess.CompletedProcess[str]:
    return subprocess.run([sys.executable, "-m", "clgp_casadi.cli", *args], env=env, cwd=cwd, text=True,
                          capture_output=True, timeout=CAMPAIGN_TIMEOUT, check=False)


@pytest.fixture(scope="module")
def cluster(tmp_path_factory: pytest.TempPathFactory) -> Iterator[tuple[str, dict[str, str], Path]]:
    """``tcp://127.0.0.1:PORT`` of a scheduler with two single-threaded workers, the env they share
    (the workers import the run's modules at start: ``--preload clgp_casadi.campaign.worker``)."""
    tmp = tmp_path_factory.mktemp("dask")
    cache = os.environ.get("CLGP_CACHE_DIR") or str(tmp / "cache")
    env = {**os.environ, "CLGP_CACHE_DIR": cache}
    with local_cluster(2, env, tmp, preload="clgp_casadi.campaign.worker") as address:
        yield address, env, tmp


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

