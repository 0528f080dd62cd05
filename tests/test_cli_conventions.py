"""The command line behaves as Unix users expect: --version, usage without a subcommand, help
for every option, a quiet exit on a closed pipe, progress only on a terminal, warnings in
the words of the interface that shows them."""
from __future__ import annotations

import argparse
import io
import json
import re
import subprocess
import sys
import warnings
from importlib import metadata
from pathlib import Path

import pytest

from clgp_casadi.cli import build_parser, main
from clgp_casadi.cli.common import EXIT_CLOSED_PIPE, cli_wording
from clgp_casadi.progress import Progress

SUBCOMMANDS = ("models", "simulate", "reproduce", "codegen", "verify", "campaign")
README = Path(__file__).resolve().parents[1] / "README.md"


def _clgp(*argv: str, **kw: object) -> subprocess.CompletedProcess[str]:
    return subprocess.run([sys.executable, "-m", "clgp_casadi.cli", *argv], capture_output=True, text=True,
                          check=False, **kw)  # type: ignore[call-overload]


def test_version_names_the_three_installed_versions_without_importing_control() -> None:
    code = ("import sys\nfrom clgp_casadi.cli import main\ntry:\n    main(['--version'])\n"
            "except SystemExit as e:\n    print('exit', e.code, 'control' in sys.modules)\n")
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    line, status = proc.stdout.splitlines()
    # the reference: each distribution's own metadata, read here independently
    assert line == (f"clgp_casadi {metadata.version('clgp-casadi')} (CasADi {metadata.version('casadi')}, "
                    f"python-control {metadata.version('control')})")
    assert status == "exit 0 False"  # python-control named, never imported


def test_bare_clgp_prints_usage_and_subcommands_exit_2(capsys: pytest.CaptureFixture[str]) -> None:
    assert main([]) == 2
    captured = capsys.readouterr()
    assert captured.out == ""
    assert captured.err.startswith("usage: clgp")
    for name in SUBCOMMANDS:
        assert re.search(rf"^\s+{name}\b", captured.err, re.MULTILINE), name


def _options(parser: argparse.ArgumentParser, prog: str) -> list[tuple[str, argparse.Action]]:
    out = []
    for action in parser._actions:
        if isinstance(action, argparse._SubParsersAction):
            for name, sub in action.choices.items():
                out += _options(sub, f"{prog} {name}")
        else:
            out.append((prog, action))
    return out


def test_every_option_of_every_subcommand_has_help() -> None:
    options = _options(build_parser(), "clgp")
    assert {p for p, _ in options} >= {f"clgp {s}" for s in SUBCOMMANDS}  # the walk reaches every subcommand
    missing = [(p, a.option_strings or a.dest) for p, a in options if not a.help or a.help == argparse.SUPPRESS]
    assert not missing, missing


def test_closed_stdout_exits_quietly(tmp_path: Path) -> None:
    """The reader is gone before the first line (as `| head -1` after its line): no traceback,
    status 141 (128 + SIGPIPE), and the files asked for are still written."""
    out = tmp_path / "a.json"
    for argv in (["models"], ["simulate", "chowdhary2010", "--case", "a", "--T", "0.5", "--json", str(out)]):
        proc = subprocess.Popen([sys.executable, "-m", "clgp_casadi.cli", *argv], stdout=subprocess.PIPE,
                                stderr=subprocess.PIPE, text=True)
        assert proc.stdout is not None and proc.stderr is not None
        proc.stdout.close()  # nobody reads: the first write meets a closed pipe
        err = proc.stderr.read()
        assert proc.wait() == EXIT_CLOSED_PIPE, err
        assert err == "", err
    assert json.loads(out.read_text())["case"] == "a"


class _Terminal(io.StringIO):
    def isatty(self) -> bool:
        return True


def test_progress_draws_only_on_a_terminal() -> None:
    log, tty = io.StringIO(), _Terminal()
    for stream in (log, tty):
        with Progress("campaign", total=2, unit="runs", stream=stream, keep=True) as bar:
            bar.advance()
            bar.advance()
    assert log.getvalue() == ""  # a log file gets nothing, in particular no \r line
    text = tty.getvalue()
    assert text.count("\r") >= 3 and text.endswith("\n")  # two redraws and the kept final line
    assert text.rstrip("\n").rsplit("\r", 1)[1].startswith(f"[{'#' * 30}] 2/2 runs, ")
    stages = _Terminal()
    with Progress("verify", stream=stages, tick=False) as bar:
        bar.stage("pointwise check, 10 samples")
    assert "verify: pointwise check, 10 samples" in stages.getvalue()
    assert stages.getvalue().endswith("\r")  # the stage line is erased when done


def test_verify_reports_its_stages_and_its_runs_warnings() -> None:
    from clgp_casadi import SimulationSettings, load_plant, verify
    from clgp_casadi.diagnostics import ConvergenceWarning

    seen: list[str] = []
    with pytest.warns(ConvergenceWarning) as rec:  # 0.5 s cannot learn: case b warns
        rep = verify(load_plant("speed_drag"), samples=200, cases=("a", "b"), settings=SimulationSettings(T=0.5),
                     progress=seen.append)
    assert rep.warnings == tuple(str(w.message) for w in rec) and rep.to_json()["warnings"] == list(rep.warnings)
    assert seen == ["static checks", "pointwise check, 200 samples", "simulating case a (1/2)",
                    "simulating case b (2/2)", "trajectory and sampled-loop checks"]


def test_cli_shows_no_progress_without_a_terminal(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["verify", "speed_drag", "--samples", "200", "--no-trajectories"]) == 0
    err = capsys.readouterr().err
    assert "\r" not in err and "pointwise check" not in err


def test_warning_is_in_api_words_at_the_users_line_and_in_cli_words_on_the_cli(tmp_path: Path) -> None:
    """wing_rock at the default reference predicts a slow convergence: the API names
    design_reference and LawSettings.gamma, attributed to the caller; the CLI prints --reference
    auto and --gamma, and its JSON holds exactly the lines it printed."""
    from clgp_casadi import SimulationSettings, load_plant, simulate
    from clgp_casadi.diagnostics import ConvergenceWarning

    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        line = sys._getframe().f_lineno + 1  # the next line: the user's call
        simulate(load_plant("wing_rock"), "b", settings=SimulationSettings(T=10.0))
    (w,) = [w for w in caught if issubclass(w.category, ConvergenceWarning)]
    assert (w.filename, w.lineno) == (__file__, line)
    api = str(w.message)
    assert "`design_reference`" in api and "`LawSettings.gamma`" in api and "--" not in api

    out = tmp_path / "b.json"
    proc = _clgp("simulate", "wing_rock", "--case", "b", "--T", "10", "--json", str(out))
    assert proc.returncode == 0, proc.stderr
    printed = [ln.removeprefix("clgp: warning: ") for ln in proc.stderr.splitlines()]
    assert printed == [cli_wording(api)] and "`--reference auto`" in printed[0] and "`--gamma`" in printed[0]
    assert json.loads(out.read_text())["warnings"] == printed


def test_readme_example_runs_without_a_warning() -> None:
    """The README's fifteen-line example, run as written, issues no toolkit warning."""
    from clgp_casadi.diagnostics import ClgpWarning

    text = README.read_text()
    block = text.split("## A plant in fifteen lines", 1)[1].split("```python\n", 1)[1].split("```", 1)[0]
    assert "simulate(plant" in block  # the block found is the example
    with warnings.catch_warnings():
        warnings.simplefilter("error", ClgpWarning)
        exec(compile(block, str(README), "exec"), {})  # noqa: S102 - the repository's own README
