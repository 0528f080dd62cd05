"""Outputs never destroy inputs or results: protected paths, links, atomic writes (issue 20).

Each write goes to a temporary file and ``os.replace``; a failure (simulated with the errno a
full disk gives) must leave the old file byte for byte and no temporary file behind.
"""
from __future__ import annotations

import errno
import os
from pathlib import Path

import pytest

from clgp_casadi.errors import ClgpError
from clgp_casadi.loading import models_directory
from clgp_casadi.safe_output import atomic_write, atomic_write_text, check_distinct, check_writable_target


def run_cli(argv: list[str]) -> int:
    """``clgp ARGV``; argparse's own usage errors exit via SystemExit."""
    from clgp_casadi.cli import main
    try:
        return main(argv)
    except SystemExit as exc:
        return int(exc.code) if isinstance(exc.code, int) else 1


def plant_file(tmp: Path) -> str:
    """A valid order-2 plant file."""
    path = tmp / "plant_file.py"
    path.write_text("import casadi as ca\nfrom clgp_casadi import Plant\n\n\ndef make_plant():\n"
                    "    return Plant(name='user_plant', order=2, regressor=lambda x: [ca.sin(x[0]), x[1]],\n"
                    "                 w_true=[1.0, -1.0])\n")
    return str(path)


def _disk_full(tmp: Path) -> None:
    raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))


def test_failed_write_keeps_the_old_file_and_no_temp(tmp_path: Path) -> None:
    target = tmp_path / "r.json"
    target.write_text("old\n")
    with pytest.raises(ClgpError) as info:
        atomic_write(target, _disk_full, "--json")
    assert info.value.field == "--json" and "No space left" in info.value.problem
    assert "old file is kept" in info.value.problem
    assert target.read_text() == "old\n"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["r.json"]


def test_write_replaces_keeps_mode_and_writes_through_a_link(tmp_path: Path) -> None:
    real = tmp_path / "data" / "r.json"
    real.parent.mkdir()
    real.write_text("old\n")
    real.chmod(0o640)
    link = tmp_path / "link.json"
    link.symlink_to(real)
    atomic_write_text(link, "new\n")
    assert link.is_symlink() and real.read_text() == "new\n"
    assert real.stat().st_mode & 0o777 == 0o640
    assert sorted(p.name for p in real.parent.iterdir()) == ["r.json"]


def test_a_directory_in_the_way_is_one_error(tmp_path: Path) -> None:
    (tmp_path / "r.json").mkdir()
    with pytest.raises(ClgpError, match="cannot write"):
        atomic_write_text(tmp_path / "r.json", "x")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["r.json"]


def test_protected_targets(tmp_path: Path) -> None:
    plant = Path(plant_file(tmp_path))
    for path, needle in [(plant, "input of this command"), (models_directory() / "chowdhary2010.py", "package"),
                         (Path(__import__("clgp_casadi").__file__).parent / "x.json", "package")]:
        with pytest.raises(ClgpError, match=needle):
            check_writable_target("--json", path, inputs=[str(plant)])
    (tmp_path / "a").symlink_to(tmp_path / "b")
    (tmp_path / "b").symlink_to(tmp_path / "a")
    with pytest.raises(ClgpError, match="loop"):
        check_writable_target("--out", tmp_path / "a")
    (tmp_path / "d").symlink_to(tmp_path / "missing" / "x")
    with pytest.raises(ClgpError, match="dangling"):
        check_writable_target("--out", tmp_path / "d" / "sub")
    with pytest.raises(ClgpError, match="--plot"):
        check_distinct({"--json": str(tmp_path / "f.png"), "--plot": str(tmp_path / "." / "f.png")})
    assert check_writable_target("--json", tmp_path / "new" / "r.json") == (tmp_path / "new" / "r.json").resolve()


def test_json_over_the_plant_file_leaves_it_intact(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    plant = plant_file(tmp_path)
    before = Path(plant).read_bytes()
    assert run_cli(["simulate", plant, "--case", "a", "--T", "0.1", "--json", plant]) == 2
    assert Path(plant).read_bytes() == before
    assert "input of this command" in capsys.readouterr().err


def test_simulate_write_failure_after_the_run_is_one_line(tmp_path: Path, monkeypatch: pytest.MonkeyPatch,
                                                          capsys: pytest.CaptureFixture[str]) -> None:
    """The run succeeds, the JSON write fails (disk full at os.replace): exit 2, one line, old JSON kept."""
    import clgp_casadi.safe_output as so
    out = tmp_path / "r.json"
    out.write_text('{"old": true}\n')

    def full(src: object, dst: object) -> None:
        raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))

    monkeypatch.setattr(so.os, "replace", full)
    assert run_cli(["simulate", "chowdhary2010", "--case", "a", "--T", "0.1", "--json", str(out)]) == 2
    err = [ln for ln in capsys.readouterr().err.strip().splitlines() if not ln.startswith("clgp: warning:")]
    assert len(err) == 1 and "--json" in err[0] and "No space left" in err[0]
    assert out.read_text() == '{"old": true}\n'
    assert sorted(p.name for p in tmp_path.iterdir()) == ["r.json"]


@pytest.mark.parametrize("argv", [["codegen", "chowdhary2010", "--out", ""],
                                  ["codegen", "chowdhary2010", "--out", "{tmp}/loop"],
                                  ["codegen", "chowdhary2010", "--out", "{tmp}/dangling"]])
def test_codegen_out_checked_before_any_work(argv: list[str], tmp_path: Path, monkeypatch: pytest.MonkeyPatch,
                                              capsys: pytest.CaptureFixture[str]) -> None:
    import clgp_casadi.loading as loading
    (tmp_path / "loop").symlink_to(tmp_path / "loop2")
    (tmp_path / "loop2").symlink_to(tmp_path / "loop")
    (tmp_path / "dangling").symlink_to(tmp_path / "nowhere" / "c")
    monkeypatch.chdir(tmp_path)
    monkeypatch.setattr(loading, "load_plant", lambda *a: pytest.fail("work started before --out was checked"))
    assert run_cli([a.replace("{tmp}", str(tmp_path)) for a in argv]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "--out" in err[0]
    assert sorted(p.name for p in tmp_path.iterdir()) == ["dangling", "loop", "loop2"]
