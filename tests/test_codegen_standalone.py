"""The generated C as an embedded project would use it: built by its own Makefile with the
strict flags and no CasADi, run from numbers on stdin, checked against the in-process step,
and run under valgrind memcheck."""
from __future__ import annotations

import re
import shutil
import subprocess
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

import numpy as np
import pytest

from clgp_casadi.c_compiler import find_compiler
from clgp_casadi.codegen.controller import CodegenResult, generate_controller

pytestmark = pytest.mark.skipif(find_compiler("gcc") is None or shutil.which("make") is None,
                                reason="gcc or make not available")
#: (plant, GP window N): the paper's N = 100, another order, and the smallest window a GP case fits.
BUILDS = [("chowdhary2010", 100), ("flexible_joint", 20), ("speed_drag", 2)]
STRICT = "-std=c99 -Wall -Wextra -Werror -pedantic -Wno-unused-parameter"
ALLOCATORS = {"malloc", "calloc", "realloc", "free", "aligned_alloc", "posix_memalign"}


def _make(directory: Path, *targets: str) -> subprocess.CompletedProcess:
    return subprocess.run(["make", "-C", str(directory), *targets], capture_output=True, text=True, check=False)


@pytest.fixture(scope="module")
def examples(tmp_path_factory) -> dict[str, CodegenResult]:
    root = tmp_path_factory.mktemp("standalone")
    results = {name: generate_controller(name, root / name, gp_points=N) for name, N in BUILDS}
    with ThreadPoolExecutor(2) as pool:
        procs = dict(zip(results, pool.map(lambda r: _make(r.directory), results.values())))
    for name, proc in procs.items():
        assert proc.returncode == 0, f"{name}: make failed\n{proc.stdout}\n{proc.stderr}"
        assert proc.stderr == ""  # no warnings at all
    return results


def _executable(res: CodegenResult) -> Path:
    return res.directory / f"{res.plant}_step_example"


def _run(res: CodegenResult, stdin: str, wrapper: tuple[str, ...] = ()) -> subprocess.CompletedProcess:
    return subprocess.run([*wrapper, str(_executable(res))], input=stdin, capture_output=True, text=True,
                          check=False)


def _parse(stdout: str) -> dict[str, np.ndarray]:
    out = {}
    for line in stdout.strip().splitlines():
        name, *values = line.split()
        out[name] = np.array([float(v) for v in values])
    return out


def _python_step(res: CodegenResult, flat: np.ndarray) -> dict[str, np.ndarray]:
    step = res.functions["step"]
    args, k = [], 0
    for i in range(step.n_in()):
        r, c = step.size_in(i)
        args.append(flat[k:k + r * c].reshape((r, c), order="F"))  # the C side reads column-major
        k += r * c
    assert k == flat.size
    return {name: np.array(v, dtype=float).ravel(order="F") for name, v in zip(step.name_out(), step.call(args))}


def _assert_matches_python(res: CodegenResult, stdin: str) -> None:
    proc = _run(res, stdin)
    assert proc.returncode == 0, proc.stderr
    got = _parse(proc.stdout)
    want = _python_step(res, np.array(stdin.split(), dtype=float))
    assert list(got) == list(want)
    for name in want:
        # %.17g round-trips doubles; the C and the VM do the same double operations (~1 ulp)
        scale = max(float(np.max(np.abs(want[name]), initial=0.0)), 1e-300)
        np.testing.assert_allclose(got[name], want[name], rtol=1e-12, atol=1e-12 * scale, err_msg=name)


def test_makefile_builds_with_the_strict_flags(examples) -> None:
    for res in examples.values():
        text = res.makefile.read_text()
        assert f"STRICT = {STRICT}\n" in text
        for obj in ("main.o", f"{res.plant}_controller.o"):
            assert "$(CC) $(STRICT) $(CFLAGS) -c" in text and (res.directory / obj).is_file()
        rules = [line for line in text.splitlines() if not line.startswith("#")]
        # no CasADi include or library paths, no extra libraries
        assert not any(("casadi" in line.lower() or re.search(r"-I|-L", line)) for line in rules)


@pytest.mark.parametrize("name", [b[0] for b in BUILDS])
def test_example_prints_the_python_step(examples, name: str) -> None:
    res = examples[name]
    _assert_matches_python(res, res.example_input.read_text())
    proc = _make(res.directory, "run")
    assert proc.returncode == 0 and re.search(r"^u -?\d", proc.stdout, re.M)


@pytest.mark.parametrize("name", [b[0] for b in BUILDS])
def test_example_on_random_inputs(examples, name: str) -> None:
    res = examples[name]
    rng = np.random.default_rng(11)
    n_in = res.functions["step"].nnz_in()
    for _ in range(2):
        values = rng.uniform(-2.0, 2.0, n_in)
        values[0] = rng.uniform(0, 30)  # t
        _assert_matches_python(res, " ".join(f"{v:.17g}" for v in values) + "\n")


def test_example_rejects_wrong_input_counts(examples) -> None:
    res = examples["speed_drag"]
    numbers = res.example_input.read_text().split()
    short = _run(res, " ".join(numbers[:-1]))
    assert short.returncode == 1 and "expected" in short.stderr
    long = _run(res, " ".join(numbers + ["1.0"]))
    assert long.returncode == 1 and "more" in long.stderr
    for bad in ("nan", "inf", "-inf"):  # scanf reads them as numbers; the example must refuse them
        nonfinite = _run(res, " ".join([bad] + numbers[1:]))
        assert nonfinite.returncode == 1 and "not finite" in nonfinite.stderr
    # finite inputs whose outputs overflow (1e308): a fault, exit 4, and no number printed
    huge = _run(res, " ".join(["1e308"] * len(numbers)))
    assert huge.returncode == 4 and "not finite" in huge.stderr
    assert "inf" not in huge.stdout and "nan" not in huge.stdout


def test_no_casadi_runtime_and_no_allocation(examples) -> None:
    nm = shutil.which("nm")
    for res in examples.values():
        includes = re.findall(r'#include\s*[<"]([^>"]+)[>"]', res.c_file.read_text())
        assert set(includes) <= {"math.h", "string.h"}, includes  # C standard headers only
        if nm is None:
            continue
        undefined = subprocess.run([nm, "-u", str(res.directory / f"{res.plant}_controller.o")],
                                   capture_output=True, text=True, check=True).stdout.split()
        assert not ALLOCATORS & set(undefined), undefined
        exe_undefined = subprocess.run([nm, "-u", str(_executable(res))], capture_output=True, text=True,
                                       check=True).stdout
        assert "casadi" not in exe_undefined.lower()


def test_readme_documents_every_function(examples) -> None:
    res = examples["chowdhary2010"]
    text = res.readme.read_text()
    for fname in res.exported:
        assert f"`{fname}`" in text
    for f in res.functions.values():
        section = text.split(f"### `{f.name()}`")[1].split("###")[0]
        assert f"sz_w {f.sz_w()}" in section
        for i, name in enumerate(f.name_in()):
            assert f"| in {i} | `{name}` |" in section
        for i, name in enumerate(f.name_out()):
            assert f"| out {i} | `{name}` |" in section
    assert "| in 7 | `X_gp` | 100 x 2 |" in text


def test_valgrind_memcheck_is_clean(examples) -> None:
    valgrind = shutil.which("valgrind")
    if valgrind is None:
        pytest.skip("valgrind not available")
    res = examples["chowdhary2010"]
    proc = _run(res, res.example_input.read_text(),
                (valgrind, "--error-exitcode=1", "--leak-check=full", "--errors-for-leak-kinds=all", "-q"))
    assert proc.returncode == 0, proc.stderr
    assert "ERROR SUMMARY" not in proc.stderr or "0 errors" in proc.stderr
    assert proc.stdout.startswith("u ")
