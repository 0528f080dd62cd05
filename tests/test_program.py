"""The ``clgp`` program around ``cli.main``: the command runs on one BLAS thread, whichever
entry point started it and whatever the machine's cores (the last digits of BLAS results
depend on the thread count)."""
from __future__ import annotations

import os
import subprocess
import sys

import pytest

#: In a fresh interpreter that imported numpy first (its BLAS pool started with the environment's
#: threads): cli.main replaced by a probe that prints the largest BLAS thread count.
_PROBE = """
import numpy
import clgp_casadi.cli as cli
from threadpoolctl import threadpool_info
def probe(argv=None):
    print(max(i["num_threads"] for i in threadpool_info() if i["user_api"] == "blas"))
    return 0
cli.main = probe
from clgp_casadi.cli.program import run
run()
"""


def _threads(code: str, **env: str) -> int:
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=60,
                         env={**{k: v for k, v in os.environ.items() if k != "OPENBLAS_NUM_THREADS"}, **env})
    assert out.returncode == 0, out.stderr
    return int(out.stdout.split()[-1])


@pytest.mark.parametrize("env", [{}, {"OPENBLAS_NUM_THREADS": "2"}])
def test_the_command_runs_on_one_blas_thread(env: dict[str, str]) -> None:
    """numpy was imported before the program started, its pool with several threads: the
    command still sees one."""
    assert _threads(_PROBE, **env) == 1


def test_numpy_starts_no_thread_pool_under_the_program() -> None:
    """Through the program's entry, OPENBLAS_NUM_THREADS is 1 before numpy is imported."""
    code = ("from clgp_casadi.cli import program\nprogram.one_blas_thread()\nimport numpy\n"
            "from threadpoolctl import ThreadpoolController\n"
            "print(max(c.num_threads for c in ThreadpoolController().lib_controllers if c.user_api == 'blas'))")
    assert _threads(code) == 1


def test_importing_the_command_line_imports_no_numpy() -> None:
    """What lets the program choose the BLAS threads before numpy starts its pool."""
    code = "import sys, clgp_casadi.cli.program\nprint(int('numpy' in sys.modules))"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=60)
    assert out.returncode == 0 and out.stdout.strip() == "0", out.stderr


def test_every_entry_point_is_the_program() -> None:
    """``clgp`` (the console script), ``python -m clgp_casadi`` and ``python -m clgp_casadi.cli``."""
    from importlib.metadata import entry_points

    (script,) = [e for e in entry_points(group="console_scripts") if e.name == "clgp"]
    assert script.value == "clgp_casadi.cli.program:run"
    for module in ("clgp_casadi", "clgp_casadi.cli"):
        out = subprocess.run([sys.executable, "-m", module, "--version"], capture_output=True, text=True, timeout=60)
        assert out.returncode == 0 and out.stdout.startswith("clgp_casadi "), (module, out.stderr)
