"""Every JSON output matches the JSON Schema shipped for it (clgp_casadi/schemas, documented
in docs/reference/json.md) and records the versions and complete settings that produced it."""
from __future__ import annotations

import copy
import csv
import json
import tomllib
from importlib import metadata
from pathlib import Path
from typing import Any

import casadi as ca
import jsonschema
import pytest

from clgp_casadi.cli import main
from clgp_casadi.schemas import OUTPUTS, load_schema, validate

ROOT = Path(__file__).resolve().parents[1]
#: The keys the interface contract lists for the simulate JSON (at least these).
CONTRACT_KEYS = {"plant", "case", "order", "avg_tracking_error_pct", "phase_tracking_error_pct", "w_final", "w_true",
                 "param_error_pct_end_of_learning", "stack", "mean_abs_u_gp_last_phase", "mean_abs_u_rob_last_phase",
                 "wall_s", "param_error_per_weight_pct", "reference", "warnings", "versions", "settings"}


def _installed_versions() -> dict[str, str]:
    """The reference: CasADi's own ``__version__`` and the distributions' metadata."""
    return {"clgp_casadi": metadata.version("clgp-casadi"), "casadi": ca.__version__,
            "python_control": metadata.version("control")}


def test_every_schema_is_valid_and_shipped_as_package_data() -> None:
    folder = ROOT / "clgp_casadi" / "schemas"
    assert {p.name for p in folder.glob("*.json")} == {f"{n}.schema.json" for n in (*OUTPUTS, "common")}
    for name in (*OUTPUTS, "common"):
        schema = load_schema(name)
        jsonschema.Draft202012Validator.check_schema(schema)
        assert schema["$id"].endswith(f"/{name}.schema.json")
    tool = tomllib.loads((ROOT / "pyproject.toml").read_text())["tool"]["setuptools"]
    assert "clgp_casadi.schemas" in tool["packages"]
    assert tool["package-data"]["clgp_casadi.schemas"] == ["*.schema.json"]


@pytest.fixture(scope="module")
def case_e_json(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Any]:
    out = tmp_path_factory.mktemp("sim") / "e.json"
    assert main(["simulate", "chowdhary2010", "--case", "e", "--json", str(out)]) == 0
    return dict(json.loads(out.read_text()))


def test_simulate_json_matches_schema_and_contract(case_e_json: dict[str, Any]) -> None:
    validate("simulate", case_e_json)
    assert CONTRACT_KEYS <= set(case_e_json)
    assert {"size", "lambda_min", "rank", "time_constant_s"} <= set(case_e_json["stack"])
    assert set(case_e_json["phase_tracking_error_pct"]) == {"0-10", "10-20", "20-30"}
    assert case_e_json["versions"] == _installed_versions()
    s = case_e_json["settings"]
    assert (s["T"], s["dt"], s["seed"]) == (30.0, 1e-3, 0)  # SimulationSettings / SensorSettings defaults


def test_schema_rejects_a_document_without_versions_or_seed(case_e_json: dict[str, Any]) -> None:
    no_versions = {k: v for k, v in case_e_json.items() if k != "versions"}
    no_seed = copy.deepcopy(case_e_json)
    del no_seed["settings"]["seed"]
    wrong_type = {**case_e_json, "order": "two"}
    for doc in (no_versions, no_seed, wrong_type):
        with pytest.raises(jsonschema.ValidationError):
            validate("simulate", doc)


def test_python_to_json_has_the_versions() -> None:
    from clgp_casadi import SimulationSettings, load_plant, simulate

    j = simulate(load_plant("speed_drag"), "a", settings=SimulationSettings(T=0.5)).to_json()
    validate("simulate", j)
    assert j["versions"] == _installed_versions()


def test_verify_json_carries_settings_and_the_printed_warnings(tmp_path: Path,
                                                               capsys: pytest.CaptureFixture[str]) -> None:
    out = tmp_path / "v.json"
    status = main(["verify", "speed_drag", "--samples", "500", "--seed", "3", "--T", "2", "--cases", "b,e",
                   "--json", str(out)])
    assert status in (0, 1)  # verified or not: the JSON is the subject here
    err = capsys.readouterr().err
    j = json.loads(out.read_text())
    validate("verify", j)
    s = j["settings"]
    assert (s["seed"], s["samples"], s["T"], s["dt"], s["cases"]) == (3, 500, 2.0, 1e-3, ["b", "e"])
    assert s["simulation"]["T"] == 2.0 and s["law"]["gamma"] == j["gamma"]
    printed = [ln.removeprefix("clgp: warning: ") for ln in err.splitlines() if ln.startswith("clgp: warning: ")]
    assert printed and j["warnings"] == printed  # T = 2 s learns too little: the runs warn
    assert j["versions"] == _installed_versions()


@pytest.mark.filterwarnings("ignore::clgp_casadi.diagnostics.ConvergenceWarning")  # 0.2 s stand-ins cannot learn
def test_reproduce_json(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    from clgp_casadi import SimulationSettings, figure3, load_plant, simulate
    from clgp_casadi import reproduce as reproduce_module

    plant = load_plant("chowdhary2010")
    short = {c: simulate(plant, c, settings=SimulationSettings(T=0.2)) for c in "abcde"}  # cheap stand-ins
    monkeypatch.setattr(reproduce_module, "run_cases", lambda progress=None, **_: short)
    monkeypatch.setattr(figure3, "plot_figure3", lambda results, out_dir: [])
    out = tmp_path / "r.json"
    assert main(["reproduce", "--out", str(tmp_path / "figs"), "--json", str(out)]) == 0
    j = json.loads(out.read_text())
    validate("reproduce", j)  # each case against the simulate schema too
    assert set(j["cases"]) == set("abcde") and j["versions"] == _installed_versions()
    law = j["settings"]["law"]
    assert (j["settings"]["plant"], law["cl_step"], law["gamma"]) == ("chowdhary2010", "explicit", 3.0)  # PAPER_LAW
    assert (j["settings"]["T"], j["settings"]["dt"], j["settings"]["seed"]) == (30.0, 1e-3, 0)


CAMPAIGN = """
[campaign]
name = "schema"
plants = ["speed_drag", "PLANT_FILE"]
cases = ["b"]
seeds = [0, 4]
verify_samples = 200

[simulation]
T = 0.5
dt = 1e-3
"""


def test_campaign_rows_and_summary(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    plant_file = ROOT / "tests" / "plants" / "third_order.py"
    cfg = tmp_path / "c.toml"
    cfg.write_text(CAMPAIGN.replace("PLANT_FILE", str(plant_file)))
    out = tmp_path / "out"
    assert main(["campaign", str(cfg), "--out", str(out), "--executor", "serial"]) in (0, 1)
    assert "\r" not in capsys.readouterr().err  # the progress bar stays off stderr that is not a terminal
    rows = [json.loads(line) for line in (out / "results.jsonl").read_text().splitlines()]
    assert len(rows) == 4
    for r in rows:
        validate("campaign_row", r)
        assert r["versions"] == _installed_versions()
        assert (r["settings"]["T"], r["settings"]["dt"]) == (0.5, 1e-3) and r["settings"]["seed"] == r["seed"]
    assert {r["plant"] for r in rows} == {"speed_drag", "third_order_test"}  # names, never the path
    assert {r["plant_source"] for r in rows} == {"speed_drag", str(plant_file)}
    summary = json.loads((out / "summary.json").read_text())
    validate("campaign_summary", summary)
    assert summary["plants"] == ["speed_drag", "third_order_test"] and summary["runs"] == 4
    assert summary["settings"]["seed"] == [0, 4] and summary["settings"]["T"] == [0.5]
    assert str(plant_file) not in (out / "summary.md").read_text()
    with (out / "results.csv").open() as fh:
        table = list(csv.DictReader(fh))
    by_id = {r["run_id"]: r for r in rows}
    for line in table:  # the nested objects round-trip through their CSV cell
        assert json.loads(line["settings"]) == by_id[int(line["run_id"])]["settings"]


def test_multi_input_simulate_and_verify_json_match_their_schemas(tmp_path: Path) -> None:
    sim, ver = tmp_path / "s.json", tmp_path / "v.json"
    assert main(["simulate", "surface_vessel", "--case", "e", "--T", "21", "--json", str(sim)]) == 0
    doc = json.loads(sim.read_text())
    validate("simulate", doc)
    assert doc["order"] == [1, 2] and len(doc["avg_tracking_error_pct_by_channel"]) == 2
    assert len(doc["phase_tracking_error_pct_by_channel"]) == 2
    bad = {**doc, "phase_tracking_error_pct_by_channel": [1.0, 2.0]}  # not [channel]{phase: value}
    with pytest.raises(jsonschema.ValidationError):
        validate("simulate", bad)
    assert main(["verify", "surface_vessel", "--no-trajectories", "--samples", "500", "--json", str(ver)]) == 0
    validate("verify", json.loads(ver.read_text()))
