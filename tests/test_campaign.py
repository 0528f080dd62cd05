"""Campaigns: config validation, determinism across executors, outputs."""
from __future__ import annotations

import argparse
import csv
import math
import multiprocessing
import threading

import pytest

from clgp_casadi import ClgpError
from clgp_casadi.campaign import run
from clgp_casadi.campaign.config import TIMING_COLUMNS, load_config, parse_config
from clgp_casadi.campaign.run import pool_start_method, run_campaign, write_outputs

# Short runs with the paper's phases compressed into T = 2 s: learning and no disturbance
# until 1 s, then the disturbance; GP data from 1 s, compensating from 1.5 s.
CONFIG = """
[campaign]
name = "test"
plants = ["chowdhary2010", "speed_drag"]
cases = ["CASE"]
seeds = [0, 1]
x0_spread = 0.1
verify_samples = 2000

[sweep]
rho = [0.01, -0.5]

[simulation]
T = 2.0
dt = 1e-3
learning_end = 1.0
disturbance_start = 1.0

[simulation.gp]
data_start = 1.0
sample_period = 0.02
compensate_start = 1.5
window = 20
refit_period = 0.25
"""


def _config(case: str = "e", **edits: str) -> str:
    text = CONFIG.replace("CASE", case)
    for old, new in edits.items():
        text = text.replace(old, new)
    return text


def _comparable(rows):  # type: ignore[no-untyped-def]
    return [{k: v for k, v in r.items() if k not in TIMING_COLUMNS} for r in rows]


@pytest.fixture(scope="module")
def config_file(tmp_path_factory):  # type: ignore[no-untyped-def]
    p = tmp_path_factory.mktemp("campaign") / "c.toml"
    p.write_text(_config())
    return p


@pytest.fixture(scope="module")
def process_result(config_file):  # type: ignore[no-untyped-def]
    return run_campaign(load_config(config_file), executor="process", workers=2, progress=False)


def test_process_campaign_runs_and_ranks_worst_first(process_result) -> None:  # type: ignore[no-untyped-def]
    rows = process_result.rows
    assert len(rows) == 8 and [r["run_id"] for r in rows] == list(range(8))
    assert all(r["status"] == "ok" for r in rows), [r["message"] for r in rows]
    for r in rows:
        undersized = r["rho"] < 0
        assert r["hurwitz"] and r["p_min_eig"] > 0
        assert (r["violations"] > 0) == undersized  # the undersized gain is caught in every run
        # the verdict also requires the sampled loop (its bound measured on the run's own,
        # here compressed, final phase): seed 1's x0 leaves a transient there
        assert math.isfinite(r["ultimate_bound_e"]) and isinstance(r["sampled_loop_passed"], bool)
        assert r["passed"] == (not undersized and r["sampled_loop_passed"])
    worst = process_result.worst_first()
    assert all(r["rho"] < 0 for r in worst[:4])
    assert not process_result.all_passed


def test_dask_local_cluster_gives_the_same_table(config_file, process_result) -> None:  # type: ignore[no-untyped-def]
    pytest.importorskip("distributed")
    res = run_campaign(load_config(config_file), executor="dask", workers=2, progress=False)
    assert res.executor == "dask" and res.workers == 2
    # Bit-identical: the same deterministic CasADi evaluation in another process; only the
    # timing columns may differ.
    assert _comparable(res.rows) == _comparable(process_result.rows)


def test_serial_matches_process(config_file, process_result) -> None:  # type: ignore[no-untyped-def]
    res = run_campaign(load_config(config_file), executor="serial", progress=False)
    assert _comparable(res.rows) == _comparable(process_result.rows)


@pytest.mark.skipif("fork" not in multiprocessing.get_all_start_methods(), reason="no fork on this platform")
def test_forked_and_spawned_workers_give_the_same_table(config_file, process_result,  # type: ignore[no-untyped-def]
                                                         monkeypatch: pytest.MonkeyPatch) -> None:
    """The process executor with the other start method than this process's (under pytest-xdist,
    whose threads make it spawn, forked workers): the same table."""
    other = "spawn" if pool_start_method() == "fork" else "fork"
    monkeypatch.setattr(run, "pool_start_method", lambda: other)
    res = run_campaign(load_config(config_file), executor="process", workers=2, progress=False)
    assert _comparable(res.rows) == _comparable(process_result.rows)


def test_workers_are_spawned_while_another_thread_runs() -> None:
    """fork would copy only this thread, and a lock the other one holds would stay locked."""
    stop = threading.Event()
    other = threading.Thread(target=stop.wait)
    other.start()
    try:
        assert pool_start_method() == "spawn"
    finally:
        stop.set()
        other.join()


def test_outputs_round_trip(tmp_path, process_result) -> None:  # type: ignore[no-untyped-def]
    paths = write_outputs(process_result, tmp_path)
    assert (tmp_path / "results.csv") in paths and (tmp_path / "summary.md") in paths
    with (tmp_path / "results.csv").open() as fh:
        table = list(csv.DictReader(fh))
    assert [int(r["run_id"]) for r in table] == list(range(8))
    for r, row in zip(table, process_result.rows):
        # Floats are written with repr: they read back exactly.
        assert float(r["max_vdot_over_e2"]) == row["max_vdot_over_e2"]
        assert float(r["avg_tracking_error_pct"]) == row["avg_tracking_error_pct"]
    summary = (tmp_path / "summary.md").read_text()
    assert "worst runs first" in summary and "runs/min" in summary


def test_cli_campaign(tmp_path, capsys) -> None:  # type: ignore[no-untyped-def]
    from clgp_casadi.cli.campaign import add_campaign_parser

    cfg = tmp_path / "c.toml"
    edits = {"rho = [0.01, -0.5]": "rho = [0.01]",
             'plants = ["chowdhary2010", "speed_drag"]': 'plants = ["speed_drag"]'}
    cfg.write_text(_config(case="b", **edits))
    parser = argparse.ArgumentParser()
    add_campaign_parser(parser.add_subparsers(dest="command"))
    args = parser.parse_args(["campaign", str(cfg), "--out", str(tmp_path / "out"), "--executor", "serial",
                              "--no-progress", "--verify-samples", "500"])
    assert args.func(args) == 0  # every run verified
    assert (tmp_path / "out" / "results.csv").exists()
    out = capsys.readouterr().out
    assert "campaign test: 2 runs, 0 failed" in out


@pytest.mark.parametrize(
    ("edit", "key"),
    [
        ({"rho = [0.01, -0.5]": "rho = [0.01, -2.0]"}, "sweep.rho"),
        ({"rho = [0.01, -0.5]": "rhoo = [0.01]"}, "sweep.rhoo"),
        ({"rho = [0.01, -0.5]": "gains = [[-1.0, 1.0]]"}, "sweep.gains"),
        ({"rho = [0.01, -0.5]": "gains = [[1.0, 2.0, 3.0]]"}, "sweep.gains"),
        ({"rho = [0.01, -0.5]": "gamma = [0.0]"}, "sweep.gamma"),
        ({"rho = [0.01, -0.5]": "amplitude = [-1.0]"}, "sweep.amplitude"),
        ({"rho = [0.01, -0.5]": 'disturbance_scale = ["big"]'}, "sweep.disturbance_scale"),
        ({'"chowdhary2010", ': '"no_such_plant", '}, "campaign.plants"),
        ({'cases = ["e"]': 'cases = ["z"]'}, "campaign.cases"),
        ({"seeds = [0, 1]": "seeds = [-1]"}, "campaign.seeds"),
        ({"verify_samples = 2000": "verify_samples = 0"}, "campaign.verify_samples"),
        ({"T = 2.0": "T = -2.0"}, "simulation.T"),
        ({"window = 20": "window = 1"}, "simulation.gp.window"),
        ({"dt = 1e-3": "dtt = 1e-3"}, "simulation.dtt"),
        ({"[simulation]": "[simulations]"}, "config.simulations"),
    ],
)
def test_bad_config_names_the_key(edit: dict[str, str], key: str) -> None:
    import tomllib

    with pytest.raises(ClgpError) as info:
        parse_config(tomllib.loads(_config(**edit)))
    assert info.value.field == key, str(info.value)


def test_missing_and_invalid_files(tmp_path) -> None:  # type: ignore[no-untyped-def]
    with pytest.raises(ClgpError, match="no such file"):
        load_config(tmp_path / "nope.toml")
    bad = tmp_path / "bad.toml"
    bad.write_text("[campaign\nplants = 1")
    with pytest.raises(ClgpError, match="not valid TOML"):
        load_config(bad)
    with pytest.raises(ClgpError) as info:
        parse_config({"sweep": {"rho": [0.1]}})
    assert info.value.field == "campaign"


def test_executor_errors(monkeypatch, config_file) -> None:  # type: ignore[no-untyped-def]
    from clgp_casadi.campaign import run as campaign

    cfg = load_config(config_file)
    with pytest.raises(ClgpError, match="scheduler"):
        run_campaign(cfg, executor="process", scheduler="tcp://127.0.0.1:1")
    monkeypatch.setattr(campaign, "dask_available", lambda: False)
    with pytest.raises(ClgpError, match="not installed"):
        run_campaign(cfg, executor="dask")
    with pytest.raises(ClgpError, match="workers"):
        run_campaign(cfg, executor="process", workers=0)


def test_sweep_expansion_counts_and_poles() -> None:
    import tomllib

    text = _config(**{"rho = [0.01, -0.5]": 'gains = ["default", [10.0, 5.0]]\npoles = [-4.0]\nomega = [1.0, 2.0]'})
    cfg = parse_config(tomllib.loads(text))
    # chowdhary2010: default, [10, 5], poles -4 -> 3 gains; speed_drag (order 1): default, poles -4
    # -> 2 (the order-2 list does not apply); x 2 omegas x 2 seeds.
    assert len(cfg.runs) == (3 + 2) * 2 * 2
    sd = [r for r in cfg.runs if r.plant == "speed_drag"]
    assert {r.gains for r in sd} == {(3.0,), (4.0,)}
    ch = {r.gains for r in cfg.runs if r.plant == "chowdhary2010"}
    assert (16.0, 8.0) in ch and all(math.isfinite(v) for g in ch for v in g)
