"""The clgp command line: exit codes, one-line errors, JSON keys of docs/reference/json.md."""
from __future__ import annotations

import json
import subprocess
import sys

import pytest

from clgp_casadi.cli import main

SIM_KEYS = {"plant", "case", "order", "avg_tracking_error_pct", "phase_tracking_error_pct", "w_final", "w_true",
            "param_error_pct_end_of_learning", "stack", "mean_abs_u_gp_last_phase", "mean_abs_u_rob_last_phase",
            "wall_s"}


def test_models_lists_bundled(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["models"]) == 0
    out = capsys.readouterr().out
    assert "chowdhary2010" in out and "wing_rock" in out


def test_simulate_json(tmp_path, capsys) -> None:  # type: ignore[no-untyped-def]
    out = tmp_path / "b.json"
    png = tmp_path / "b.png"
    assert main(["simulate", "chowdhary2010", "--case", "b", "--T", "12", "--json", str(out), "--plot", str(png)]) == 0
    data = json.loads(out.read_text())
    assert SIM_KEYS <= set(data)
    assert data["case"] == "b" and data["order"] == 2
    assert data["param_error_pct_end_of_learning"] < 1.0
    assert set(data["stack"]) >= {"size", "lambda_min"}
    assert png.stat().st_size > 10_000


def _run(argv: list[str]) -> int:
    """main() returns the status; argparse's own usage errors exit via SystemExit."""
    try:
        return main(argv)
    except SystemExit as exc:
        return int(exc.code)  # type: ignore[arg-type]


@pytest.mark.parametrize(
    "argv, needle",
    [
        (["simulate", "nope", "--case", "a"], "unknown model"),
        (["simulate", "chowdhary2010", "--case", "a", "--gains=-1,2"], "not Hurwitz"),
        (["simulate", "chowdhary2010", "--case", "a", "--gains", "1,x"], "comma-separated"),
        (["simulate", "chowdhary2010", "--case", "q"], "invalid choice"),
        (["simulate", "chowdhary2010", "--case", "a", "--dt", "-1"], "dt"),
        (["simulate", "chowdhary2010", "--case", "a", "--amplitude", "nan"], "amplitude"),
    ],
)
def test_user_errors_exit_2_with_one_line(argv, needle, capsys) -> None:  # type: ignore[no-untyped-def]
    assert _run(argv) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and needle in err[0] and "Traceback" not in err[0]


def test_plant_file_without_make_plant(tmp_path) -> None:  # type: ignore[no-untyped-def]
    f = tmp_path / "empty.py"
    f.write_text("A = 1\n")
    proc = subprocess.run([sys.executable, "-m", "clgp_casadi.cli", "simulate", str(f), "--case", "a"],
                          capture_output=True, text=True)
    assert proc.returncode == 2
    assert proc.stderr.strip().count("\n") == 0 and "make_plant" in proc.stderr


def test_diverging_simulation_exit_3(tmp_path) -> None:  # type: ignore[no-untyped-def]
    f = tmp_path / "blow.py"
    f.write_text("from clgp_casadi import Plant\n"
                 "def make_plant():\n"
                 "    return Plant(name='blow', order=1, regressor=lambda x: [x[0] ** 3], w_true=[40.0])\n")
    proc = subprocess.run([sys.executable, "-m", "clgp_casadi.cli", "simulate", str(f), "--case", "a",
                           "--amplitude", "3", "--T", "5"], capture_output=True, text=True)
    assert proc.returncode == 3, proc.stderr
    assert "diverged at t =" in proc.stderr and "Traceback" not in proc.stderr


def test_cli_defaults_are_the_settings_defaults() -> None:
    """Options not given resolve to the dataclass / function defaults (nothing retyped)."""
    import argparse

    from clgp_casadi.cli.args import resolve_defaults
    from clgp_casadi.cli.simulate import add_simulate_parser
    from clgp_casadi.concurrent_learning import StackSettings
    from clgp_casadi.control_law import LawSettings
    from clgp_casadi.sensing import SensorSettings
    from clgp_casadi.simulation import SimulationSettings

    parser = argparse.ArgumentParser()
    add_simulate_parser(parser.add_subparsers())
    args = resolve_defaults(parser.parse_args(["simulate", "chowdhary2010", "--case", "e"]))
    law, sim, stack, sens = LawSettings(), SimulationSettings(), StackSettings(), SensorSettings()
    assert (args.gamma, args.cl_step, args.rho, args.robust_mode) == (law.gamma, law.cl_step, law.robust.rho,
                                                                       law.robust.mode)
    assert (args.T, args.dt, args.disturbance_scale) == (sim.T, sim.dt, sim.disturbance_scale)
    assert (args.stack_size, args.eps_rec, args.gp_target) == (stack.capacity, stack.eps_rec, sim.gp.target)
    assert (tuple(args.meas_noise), args.seed, args.accel, args.ablation) == (sens.meas_noise, sens.seed,
                                                                               sens.accel, "none")
    assert (args.amplitude, args.omega) == (0.5, 1.0)  # Reference.sinusoid's parameters


def test_reproduce_interrupted_while_drawing_keeps_table_and_json(tmp_path, capsys, monkeypatch) -> None:  # type: ignore[no-untyped-def]
    """The table and the JSON are written before the figures: Ctrl-C while drawing loses no result."""
    from clgp_casadi import SimulationSettings, figure3, load_plant, simulate
    from clgp_casadi import reproduce as reproduce_module

    plant = load_plant("chowdhary2010")
    short = {c: simulate(plant, c, settings=SimulationSettings(T=0.2)) for c in "abcde"}  # cheap stand-ins

    def draw(*_: object, **__: object) -> None:
        raise KeyboardInterrupt

    monkeypatch.setattr(reproduce_module, "run_cases", lambda progress=None, **_: short)
    monkeypatch.setattr(figure3, "plot_figure3", draw)
    out = tmp_path / "r.json"
    assert main(["reproduce", "--out", str(tmp_path / "figs"), "--json", str(out)]) == 130
    captured = capsys.readouterr()
    assert "interrupted" in captured.err and "Traceback" not in captured.err
    assert "case     avg %" in captured.out
    assert set(json.loads(out.read_text())["cases"]) == set("abcde")


def test_verify_runs_what_simulate_runs_with_the_same_options(tmp_path, capsys) -> None:  # type: ignore[no-untyped-def]
    """Every simulate option is a verify option with the same meaning: the run settings verify
    records (and simulates its trajectories with) equal simulate's, field by field."""
    opts = ["--T", "3", "--u-max", "4", "--rate-max", "500", "--delay", "1", "--accel", "estimated",
            "--meas-noise", "1e-4", "--seed", "3", "--stack-size", "40", "--eps-rec", "2e-4", "--gamma", "3",
            "--disturbance-scale", "0.5", "--x0", "0.1,0"]
    assert main(["simulate", "chowdhary2010", "--case", "b", "--json", str(tmp_path / "s.json"), *opts]) == 0
    assert main(["verify", "chowdhary2010", "--samples", "500", "--cases", "b", "--json", str(tmp_path / "v.json"),
                 *opts]) in (0, 1)  # the verdict is not the subject
    capsys.readouterr()
    sim = json.loads((tmp_path / "s.json").read_text())["settings"]
    ver = json.loads((tmp_path / "v.json").read_text())["settings"]
    assert ver["simulation"] == sim["simulation"]
    assert ver["law"] == sim["law"]
