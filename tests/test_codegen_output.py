"""The codegen output directory and library cache: concurrent runs never mix files, a user's
file is never overwritten without force, a damaged cache library is rebuilt."""
from __future__ import annotations

import hashlib
import re
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

import casadi as ca
import pytest

from clgp_casadi import ClgpError
from clgp_casadi.c_compiler import find_compiler
from clgp_casadi.codegen.controller import generate_controller
from clgp_casadi.codegen.output import read_manifest
from clgp_casadi.jit import compile_function

needs_gcc = pytest.mark.skipif(find_compiler("gcc") is None, reason="gcc not available")


def test_user_files_are_not_overwritten_without_force(tmp_path: Path) -> None:
    out = tmp_path / "out"
    out.mkdir()
    (out / "README.md").write_text("my notes\n")
    (out / "notes.txt").write_text("unrelated\n")
    with pytest.raises(ClgpError) as err:
        generate_controller("speed_drag", out, gp_points=2)
    assert err.value.field == "out" and "README.md" in str(err.value) and "--force" in str(err.value)
    assert (out / "README.md").read_text() == "my notes\n"
    assert not (out / "speed_drag_controller.c").exists()  # refused before writing anything
    res = generate_controller("speed_drag", out, gp_points=2, force=True)
    assert (out / "README.md").read_text() != "my notes\n"
    assert (out / "notes.txt").read_text() == "unrelated\n"  # not ours, not touched
    assert set(read_manifest(out)) == {p.name for p in res.files}
    # its own files it may rewrite (other options, same names) ...
    generate_controller("speed_drag", out, gp_points=3)
    # ... but not after the user edited one
    (out / "Makefile").write_text((out / "Makefile").read_text() + "# mine\n")
    with pytest.raises(ClgpError, match="Makefile"):
        generate_controller("speed_drag", out, gp_points=2)


def test_concurrent_runs_into_one_directory_leave_a_consistent_set(tmp_path: Path) -> None:
    out = tmp_path / "out"
    sizes = [2, 3, 4, 5]
    with ThreadPoolExecutor(4) as pool:
        list(pool.map(lambda N: generate_controller("speed_drag", out, gp_points=N), sizes))
    macro = re.search(r"#define SPEED_DRAG_GP_POINTS (\d+)", (out / "speed_drag_controller_sizes.h").read_text())
    assert macro is not None
    # every file is the one a lone run with the winner's N writes (generation is deterministic)
    alone = generate_controller("speed_drag", tmp_path / "alone", gp_points=int(macro.group(1)))
    for path in alone.files:
        assert (out / path.name).read_bytes() == path.read_bytes(), path.name
    manifest = read_manifest(out)
    for name, digest in manifest.items():
        assert hashlib.sha256((out / name).read_bytes()).hexdigest() == digest, name
    assert not list(out.glob("*.tmp")) and not list(out.glob(".*.tmp"))


@needs_gcc
def test_damaged_cache_library_is_rebuilt(tmp_path: Path) -> None:
    x = ca.SX.sym("x")
    f = ca.Function("cache_probe", [x], [3.0 * x], ["x"], ["y"])
    assert float(compile_function(f, tmp_path)(2.0)) == 6.0
    (lib,) = tmp_path.glob("cache_probe_*.so")
    lib.write_bytes(b"not a shared library")  # a killed build or a foreign file
    g = ca.Function("cache_probe", [x], [3.0 * x], ["x"], ["y"])
    assert float(compile_function(g, tmp_path)(2.0)) == 6.0
    assert lib.read_bytes()[:4] == b"\x7fELF"


def test_cli_reference_formula_is_compiled_in(tmp_path: Path) -> None:
    import argparse

    from clgp_casadi.cli.codegen import add_codegen_parser

    parser = argparse.ArgumentParser(prog="clgp")
    add_codegen_parser(parser.add_subparsers(dest="command", required=True))
    args = parser.parse_args(["codegen", "speed_drag", "--out", str(tmp_path), "--gp-points", "2",
                              "--reference", "0.3*sin(2*t)", "--case", "b"])
    assert args.func(args) == 0
    assert "0.3*sin(2*t)" in (tmp_path / "README.md").read_text().replace(" ", "")
    assert "#define CLGP_SIM_CASE \"b\"" in (tmp_path / "clgp_learner_config.h").read_text()
    bad = parser.parse_args(["codegen", "speed_drag", "--out", str(tmp_path / "x"), "--reference", "sin(x)"])
    with pytest.raises(ClgpError):
        bad.func(bad)
