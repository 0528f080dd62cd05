"""Campaigns keep every result and never hang: Ctrl-C, large campaigns, the scheduler probe, --parquet.

Ctrl-C is tested by sending SIGINT to this process (the CLI handles it as a user's Ctrl-C); the
scheduler probe talks to listeners on 127.0.0.1 only, each bounded by a timeout of about a second.
"""
from __future__ import annotations

import asyncio
import os
import signal
import socket
import threading
import time
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import pytest

from clgp_casadi.campaign.interrupt import CampaignInterrupt, interrupt_pending
from clgp_casadi.campaign.scheduler import check_scheduler
from clgp_casadi.errors import ClgpError


def run_cli(argv: list[str]) -> int:
    """``clgp ARGV``; argparse's own usage errors exit via SystemExit."""
    from clgp_casadi.cli import main
    try:
        return main(argv)
    except SystemExit as exc:
        return int(exc.code) if isinstance(exc.code, int) else 1


def campaign_file(tmp: Path, campaign: str = "") -> str:
    """A small campaign (case a, T = 0.2 s, 200 verification samples)."""
    path = tmp / "sweep.toml"
    path.write_text(f'[campaign]\nplants = ["chowdhary2010"]\ncases = ["a"]\nverify_samples = 200\n{campaign}\n'
                    "[simulation]\nT = 0.2\n")
    return str(path)


# --- nothing is lost: large campaigns, Ctrl-C ------------------------------------------------
def test_large_campaign_warns_with_an_estimate(tmp_path: Path) -> None:
    from clgp_casadi.campaign.config import load_config
    from clgp_casadi.campaign.run import LARGE_CAMPAIGN_RUNS, large_campaign_message
    small = load_config(campaign_file(tmp_path))
    assert large_campaign_message(small, 2) is None
    big = load_config(campaign_file(tmp_path, campaign=f"seeds = {list(range(LARGE_CAMPAIGN_RUNS + 1))}"))
    msg = large_campaign_message(big, 2)
    assert msg is not None and f"{LARGE_CAMPAIGN_RUNS + 1} runs" in msg and "estimated" in msg


def test_ctrl_c_keeps_the_finished_runs(tmp_path: Path, monkeypatch: pytest.MonkeyPatch,
                                        capsys: pytest.CaptureFixture[str]) -> None:
    """The third run is interrupted: the two finished rows are in results.jsonl (written as
    they finished) and in results.csv; exit status 130."""
    import json

    import clgp_casadi.campaign.run as run_module
    real = run_module.execute_run
    calls = []

    def interrupted_third(spec: Any) -> dict[str, Any]:
        calls.append(spec.run_id)
        if len(calls) == 3:
            raise KeyboardInterrupt
        return real(spec)

    monkeypatch.setattr(run_module, "execute_run", interrupted_third)
    cfg = campaign_file(tmp_path, campaign="seeds = [0, 1, 2, 3]")
    out = tmp_path / "o"
    status = run_cli(["campaign", cfg, "--out", str(out), "--executor", "serial", "--no-progress"])
    assert status == 130
    rows = [json.loads(line) for line in (out / "results.jsonl").read_text().splitlines()]
    assert [r["run_id"] for r in rows] == [0, 1]
    assert len((out / "results.csv").read_text().strip().splitlines()) == 3  # header + 2 rows
    assert "interrupted: 2 of 4 runs" in (out / "summary.md").read_text()
    assert "interrupted after 2 of 4 runs" in capsys.readouterr().err


# --- a Ctrl-C that CasADi swallows is raised again --------------------------------------------
def test_swallowed_interrupt_is_raised_again() -> None:
    """SWIG drops a KeyboardInterrupt raised inside a CasADi call: the pending interrupt is sent again
    (every RESEND_S), so the loop below is interrupted although the first one was swallowed."""
    with CampaignInterrupt() as stop:
        try:
            try:
                os.kill(os.getpid(), signal.SIGINT)
                time.sleep(0.5)  # the handler raises here
            except KeyboardInterrupt:
                pass  # swallowed, as inside a SWIG overload resolution
            assert interrupt_pending()
            with pytest.raises(KeyboardInterrupt):
                for _ in range(200):  # bounded: at most 10 s, the repeat comes after RESEND_S = 0.2 s
                    time.sleep(0.05)
        finally:
            stop.acknowledge()
    assert not interrupt_pending()


def test_run_error_during_a_pending_interrupt_is_the_interrupt(tmp_path: Path) -> None:
    """A run whose error was the interrupt in disguise re-raises it instead of becoming a failed row."""
    from dataclasses import replace

    from clgp_casadi.campaign.config import load_config
    from clgp_casadi.campaign.run import execute_run
    spec = replace(load_config(campaign_file(tmp_path)).runs[0], plant=str(tmp_path / "missing.py"))
    assert execute_run(spec)["status"] == "error"  # no interrupt: a failed run is a row
    with CampaignInterrupt() as stop:
        try:
            with pytest.raises(KeyboardInterrupt):
                try:
                    os.kill(os.getpid(), signal.SIGINT)
                    time.sleep(0.5)
                except KeyboardInterrupt:
                    pass  # swallowed; the run below then fails and must re-raise it
                execute_run(spec)
        finally:
            stop.acknowledge()


def _sigint_if_campaign_handles_it() -> None:
    """SIGINT to this process, only while a campaign's handler is installed (never to pytest itself)."""
    handler = signal.getsignal(signal.SIGINT)
    if isinstance(getattr(handler, "__self__", None), CampaignInterrupt):
        os.kill(os.getpid(), signal.SIGINT)


@pytest.mark.parametrize("executor", ["serial", "process"])
def test_sigint_during_a_run_keeps_the_table(executor: str, tmp_path: Path,
                                             capfd: pytest.CaptureFixture[str]) -> None:
    """A real SIGINT during the second run (serial: from inside it; process: while the parent waits for
    the worker's next runs, when it has collected the first): exit 130, results.csv and summary.md
    written, no traceback."""
    import clgp_casadi.campaign.run as run_module
    cfg = campaign_file(tmp_path, campaign="seeds = [0, 1, 2, 3]")
    real_run, real_collect = run_module.execute_run, run_module._collect
    calls: list[int] = []

    def run_then_interrupt(spec: Any) -> dict[str, Any]:
        calls.append(spec.run_id)
        if len(calls) == 2:
            _sigint_if_campaign_handles_it()
        return real_run(spec)

    def collect_then_interrupt(row: dict[str, Any], *args: Any) -> None:
        real_collect(row, *args)
        calls.append(row["run_id"])
        if len(calls) == 1:  # three runs are still queued or running in the worker
            _sigint_if_campaign_handles_it()

    with pytest.MonkeyPatch.context() as mp:
        if executor == "serial":
            mp.setattr(run_module, "execute_run", run_then_interrupt)
        else:
            mp.setattr(run_module, "_collect", collect_then_interrupt)
        status = run_cli(["campaign", cfg, "--out", str(tmp_path / "o"), "--executor", executor, "--workers", "1",
                          "--no-progress"])
    time.sleep(0.5)  # a worker that had printed a traceback would have done so by now (fd 2 is captured)
    err = capfd.readouterr().err
    assert status == 130, err
    assert (tmp_path / "o" / "results.csv").is_file() and (tmp_path / "o" / "summary.md").is_file()
    assert "Traceback" not in err
    assert "interrupted" in (tmp_path / "o" / "summary.md").read_text()
    if executor == "serial":
        assert len((tmp_path / "o" / "results.csv").read_text().strip().splitlines()) == 2  # header + run 0


# --- --parquet and an existing result set, before any run -----------------------------------------
def test_parquet_without_pyarrow_is_refused_before_any_run(tmp_path: Path, monkeypatch: pytest.MonkeyPatch,
                                                           capsys: pytest.CaptureFixture[str]) -> None:
    import sys

    import clgp_casadi.campaign.run as run_module
    monkeypatch.setitem(sys.modules, "pyarrow", None)  # import pyarrow raises ImportError
    monkeypatch.setattr(run_module, "execute_run", lambda spec: pytest.fail("a run started"))
    status = run_cli(["campaign", campaign_file(tmp_path), "--out", str(tmp_path / "o"), "--executor", "serial",
                      "--parquet"])
    assert status == 2 and "parquet" in capsys.readouterr().err
    assert not (tmp_path / "o" / "results.jsonl").exists()


def test_existing_result_set_needs_force(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    cfg, out = campaign_file(tmp_path), tmp_path / "o"
    argv = ["campaign", cfg, "--out", str(out), "--executor", "serial", "--no-progress"]
    assert run_cli(argv) == 0
    (out / "results.csv").write_text("earlier results\n")
    capsys.readouterr()
    assert run_cli(argv) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "--force" in err[0]
    assert (out / "results.csv").read_text() == "earlier results\n"  # untouched
    assert run_cli([*argv, "--force"]) == 0
    assert (out / "results.csv").read_text().startswith("run_id,")


def test_config_file_is_never_a_result_file(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    cfg = Path(campaign_file(tmp_path))
    target = tmp_path / "summary.md"
    cfg.rename(target)
    assert run_cli(["campaign", str(target), "--out", str(tmp_path), "--executor", "serial", "--force"]) == 2
    assert "input of this command" in capsys.readouterr().err
    assert "[campaign]" in target.read_text()


# --- the scheduler probe ---------------------------------------------------------------------------
@pytest.fixture
def listener(request: pytest.FixtureRequest) -> Iterator[str]:
    """A TCP listener on 127.0.0.1: ``silent`` accepts and never answers, ``http`` answers HTTP."""
    srv = socket.socket()
    srv.bind(("127.0.0.1", 0))
    srv.listen(8)
    srv.settimeout(0.1)
    stop, conns = threading.Event(), []

    def serve() -> None:
        while not stop.is_set():
            try:
                conn, _ = srv.accept()
            except OSError:
                continue
            conns.append(conn)
            if request.param == "http":
                conn.settimeout(1.0)
                with __import__("contextlib").suppress(OSError):
                    conn.recv(4096)
                conn.sendall(b"HTTP/1.1 200 OK\r\nContent-Length: 5\r\n\r\nhello")

    th = threading.Thread(target=serve, daemon=True)
    th.start()
    yield f"tcp://127.0.0.1:{srv.getsockname()[1]}"
    stop.set()
    th.join()
    for c in conns:
        c.close()
    srv.close()


@pytest.mark.parametrize("listener", ["silent", "http"], indirect=True)
def test_scheduler_that_does_not_speak_dask_is_one_line(listener: str) -> None:
    """A silent listener used to hang past the timeout, an HTTP server to end in a 3 EiB MemoryError."""
    pytest.importorskip("distributed")
    done: dict[str, BaseException] = {}

    def probe() -> None:
        try:
            check_scheduler(listener, 1.0)
        except BaseException as exc:  # noqa: BLE001 - recorded and checked below
            done["exc"] = exc

    th = threading.Thread(target=probe, daemon=True)
    th.start()
    th.join(30)  # a bound on the test, not a timing assertion: the probe gives up after 1 s
    assert not th.is_alive(), "the probe hung"
    exc = done.get("exc")
    assert isinstance(exc, ClgpError) and exc.field == "scheduler", exc
    assert "dask" in exc.problem


def test_a_real_scheduler_passes_the_probe() -> None:
    distributed = pytest.importorskip("distributed")

    async def main() -> str:
        async with distributed.Scheduler(host="127.0.0.1", port=0, dashboard_address=None) as s:
            return await asyncio.to_thread(check_scheduler, s.address, 5.0)

    assert asyncio.run(main()).startswith("tcp://127.0.0.1:")
