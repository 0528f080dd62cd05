"""Generated C controller: every exported function, compiled and loaded with ``ca.external``,
agrees with the in-process CasADi Function (Jacobians too); names, determinism, errors,
the CLI handler and the compiled simulation backend."""
from __future__ import annotations

import argparse
import ctypes
import os
import re
import subprocess
import sys
import textwrap
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

import casadi as ca
import numpy as np
import pytest

from clgp_casadi import ClgpError, SimulationSettings, bundled_models, design, load_plant, simulate
from clgp_casadi.c_compiler import find_compiler
from clgp_casadi.cli.codegen import add_codegen_parser
from clgp_casadi.codegen.controller import generate_controller
from clgp_casadi.codegen.functions import COMPONENTS, JACOBIAN_COMPONENTS
from clgp_casadi.jit import CompileError, build_library, compile_library, load_external

needs_gcc = pytest.mark.skipif(find_compiler("gcc") is None, reason="gcc not available")
#: A small window keeps each model's compile short; the N = 100 build is in the standalone tests.
GP_POINTS = 8
USER_PLANT = textwrap.dedent("""\
    import casadi as ca
    from clgp_casadi import Plant

    def make_plant():
        return Plant(name="user_plant3", order=3,
                     regressor=lambda x: [ca.tanh(x[0]), x[1] * x[2], 1.0, ca.cos(x[2])],
                     w_true=[0.5, -0.2, 0.1, 0.3])
""")
PLANTS = bundled_models() + ["user_file"]


@pytest.fixture(scope="module")
def user_plant_file(tmp_path_factory) -> Path:
    path = tmp_path_factory.mktemp("plantfile") / "user_plant3.py"
    path.write_text(USER_PLANT)
    return path


@pytest.fixture(scope="module")
def built(tmp_path_factory, user_plant_file):  # type: ignore[no-untyped-def]
    """Generate every plant's controller, then compile them two at a time (gcc runs outside the GIL)."""
    if find_compiler("gcc") is None:
        pytest.skip("gcc not available")
    root = tmp_path_factory.mktemp("codegen_models")
    results = {}
    for name in PLANTS:
        plant = load_plant(user_plant_file if name == "user_file" else name)
        results[name] = generate_controller(plant, root / name, gp_points=GP_POINTS)
    with ThreadPoolExecutor(2) as pool:
        libs = dict(zip(results, pool.map(
            lambda r: compile_library(r.c_file, r.c_file.stem, r.directory), results.values())))
    return {name: (res, libs[name]) for name, res in results.items()}


def _random_inputs(f: ca.Function, rng: np.random.Generator) -> list[np.ndarray]:
    args = []
    for i, name in enumerate(f.name_in()):
        shape = f.size_in(i)
        if name.startswith(("ell", "sf2")):
            args.append(rng.uniform(0.5, 2.0, shape))  # positive hyperparameters
        elif name == "t":
            args.append(rng.uniform(0.0, 10.0, shape))
        else:
            args.append(rng.uniform(-1.0, 1.0, shape))
    return args


def _assert_same(ext: ca.Function, ref: ca.Function, args: list[np.ndarray]) -> None:
    got, want = ext.call(args), ref.call(args)
    for name, g, w in zip(ref.name_out(), got, want):
        g, w = np.array(g, dtype=float), np.array(w, dtype=float)
        # gcc (ISO C, no fast-math, no FMA contraction) runs the VM's double operations in the
        # same order with the same libm: ~1 ulp at most, so 1e-12 relative to the output's scale.
        scale = max(float(np.max(np.abs(w), initial=0.0)), 1e-300)
        np.testing.assert_allclose(g, w, rtol=1e-12, atol=1e-12 * scale, err_msg=f"{ref.name()}:{name}")


@needs_gcc
@pytest.mark.parametrize("name", PLANTS)
def test_every_exported_function_matches_casadi(built, name: str) -> None:
    res, lib = built[name]
    rng = np.random.default_rng(7)
    assert set(res.functions) == set(COMPONENTS)
    for comp, f in res.functions.items():
        assert f.name() == f"{res.plant}_{comp}"
        ext = load_external(f.name(), lib)
        assert ext.name_in() == f.name_in() and ext.name_out() == f.name_out()
        for _ in range(3):
            _assert_same(ext, f, _random_inputs(f, rng))
        if comp in JACOBIAN_COMPONENTS:
            jac_ext = ext.jacobian()  # the generated jac_{plant}_{comp}, found by ca.external
            assert jac_ext.name() == f"jac_{f.name()}"
            _assert_same(jac_ext, f.jacobian(), _random_inputs(f.jacobian(), rng))


@needs_gcc
@pytest.mark.parametrize("name", ["chowdhary2010", "user_file"])
def test_externals_differentiate_inside_expressions(built, name: str) -> None:
    res, lib = built[name]
    law_ext, law = load_external(res.functions["control_law"].name(), lib), res.functions["control_law"]
    syms = [ca.MX.sym(n, *law.size_in(i)) for i, n in enumerate(law.name_in())]
    J_ext = ca.Function("J", syms, [ca.jacobian(law_ext(*syms)[0], ca.vertcat(syms[1], syms[2]))])
    J_ref = ca.Function("J", syms, [ca.jacobian(law(*syms)[0], ca.vertcat(syms[1], syms[2]))])
    _assert_same(J_ext, J_ref, _random_inputs(law, np.random.default_rng(3)))


@needs_gcc
def test_generated_work_sizes_fit_the_sizes_header(built) -> None:
    res, lib = built["chowdhary2010"]
    macros = dict(re.findall(r"#define (\w+) (\d+)\b", res.sizes_header.read_text()))
    so = ctypes.CDLL(str(lib))
    for fname in res.exported:
        sizes = [ctypes.c_longlong() for _ in range(4)]
        assert getattr(so, f"{fname}_work")(*[ctypes.byref(s) for s in sizes]) == 0
        for key, s in zip(("ARG", "RES", "IW", "W"), sizes):
            assert s.value <= int(macros[f"{fname.upper()}_SZ_{key}"]), (fname, key)
            assert s.value <= int(macros[f"{res.plant.upper()}_CONTROLLER_SZ_{key}"])


@needs_gcc
def test_step_is_the_composition_of_the_components(built) -> None:
    """The fused step equals control_law(..., gp_mean(...), m_rob) and the implicit CL step
    w + learn (cl_M (w + dt c) - w), c = cl_update at w = 0 (the law without its stack term in w)."""
    res, _ = built["wing_rock"]
    f = res.functions
    t, x, w, cl_M, Zty, learn, m_rob, X, alpha, ell, sf2, a = _random_inputs(f["step"], np.random.default_rng(5))
    flat = lambda vals: [np.array(v, dtype=float).ravel() for v in vals]  # noqa: E731
    u, w_next, u_gp, u_rob, s, V, m_next = flat(f["step"](t, x, w, cl_M, Zty, learn, m_rob, X, alpha, ell, sf2, a))
    mu = flat([f["gp_mean"](x, X, alpha, ell, sf2)])[0]
    law = flat(f["control_law"](t, x, w, mu, m_rob))
    c = flat([f["cl_update"](t, x, np.zeros_like(w), np.zeros_like(cl_M), Zty)])[0]
    # the same expressions evaluated in a different grouping: round-off only
    np.testing.assert_allclose(np.concatenate([u, u_gp, u_rob, s]),
                               np.concatenate([law[0], mu, law[4], law[6]]), rtol=1e-12, atol=1e-12)
    w_impl = np.asarray(cl_M) @ (w.ravel() + 1e-3 * c)
    np.testing.assert_allclose(w_next, w.ravel() + learn.ravel() * (w_impl - w.ravel()), rtol=1e-12, atol=1e-15)
    m_alone = flat([f["robust_gain"](a, x, w, X, alpha, ell, sf2)])[0]
    np.testing.assert_allclose(m_next, m_alone, rtol=1e-12, atol=1e-15)  # same expression, same graph


def test_lyapunov_dot_is_the_error_dynamics_derivative(paper_plant) -> None:
    """V' = -e^T S e + 2 s r with r = w^T phi - a + u_GP + u_rob (numpy, from the design)."""
    des = design(paper_plant)
    from clgp_casadi.codegen.functions import controller_functions
    from clgp_casadi.control_law import ControlLaw
    from clgp_casadi.reference import Reference

    f = controller_functions(ControlLaw(paper_plant, des, Reference.sinusoid()), 1e-3, 4)
    t, x, w, a, u_gp, m_rob = 0.3, np.array([0.2, -0.4]), np.array([0.9, -1.1, 0.4]), 0.7, 0.1, 0.2
    V, V_dot, r = (float(v) for v in f["lyapunov_dot"](t, x, w, a, u_gp, m_rob))
    e = np.array([0.5 * np.sin(t), 0.5 * np.cos(t)]) - x
    s = float(des.Pb @ e)
    phi = np.array([np.sin(x[0]), abs(x[1]) * x[0], np.exp(x[0] * x[1])])
    r_ref = w @ phi - a + u_gp - m_rob * np.sign(s)  # u_rob = -m sgn(s)
    # closed-form references of the same quantities: round-off only
    assert r == pytest.approx(r_ref, rel=1e-12)
    assert V == pytest.approx(e @ des.P @ e, rel=1e-12)
    assert V_dot == pytest.approx(-e @ des.S @ e + 2 * s * r_ref, rel=1e-11)


def test_generation_is_deterministic(tmp_path) -> None:
    a = generate_controller("chowdhary2010", tmp_path / "a", gp_points=GP_POINTS)
    b = generate_controller("chowdhary2010", tmp_path / "b", gp_points=GP_POINTS)
    assert [p.name for p in a.files] == [p.name for p in b.files]
    for pa, pb in zip(a.files, b.files):
        assert pa.read_bytes() == pb.read_bytes(), pa.name
    # another interpreter (different hash seed) through the CLI handler: same bytes
    code = ("import argparse,sys; from clgp_casadi.cli.codegen import add_codegen_parser; "
            "p=argparse.ArgumentParser(); add_codegen_parser(p.add_subparsers()); "
            "a=p.parse_args(sys.argv[1:]); sys.exit(a.func(a))")
    env = {**os.environ, "PYTHONHASHSEED": "12345"}
    proc = subprocess.run([sys.executable, "-c", code, "codegen", "chowdhary2010", "--out", str(tmp_path / "c"),
                           "--gp-points", str(GP_POINTS)], capture_output=True, text=True, env=env, check=False)
    assert proc.returncode == 0, proc.stderr
    for pa in a.files:
        assert (tmp_path / "c" / pa.name).read_bytes() == pa.read_bytes(), pa.name
    c_text = a.c_file.read_text()
    assert not re.search(r"\b(malloc|calloc|realloc|free)\s*\(", c_text)
    assert "#define casadi_real double" in c_text


def test_bad_inputs_are_clgp_errors(tmp_path) -> None:
    for bad in (0, -3, 2.5, True):
        with pytest.raises(ClgpError) as err:
            generate_controller("chowdhary2010", tmp_path, gp_points=bad)
        assert err.value.field == "gp_points"
    with pytest.raises(ClgpError, match="dt"):
        generate_controller("chowdhary2010", tmp_path, dt=0.0)
    (tmp_path / "file").write_text("")
    with pytest.raises(ClgpError, match="not a directory"):
        generate_controller("chowdhary2010", tmp_path / "file")
    with pytest.raises(ClgpError, match="unknown model"):
        generate_controller("no_such_model", tmp_path)
    res = generate_controller("speed_drag", tmp_path / "s", gp_points=2)
    with pytest.raises(ClgpError, match="compile=True"):
        res.load("step")
    with pytest.raises(ClgpError):
        simulate(load_plant("speed_drag"), "a", backend="fortran")  # type: ignore[arg-type]


def _cli(argv: list[str]) -> int:
    parser = argparse.ArgumentParser(prog="clgp")
    add_codegen_parser(parser.add_subparsers(dest="command", required=True))
    args = parser.parse_args(argv)
    return int(args.func(args))


def test_cli_handler_user_errors_propagate(tmp_path) -> None:
    with pytest.raises(ClgpError, match="gp.points"):
        _cli(["codegen", "chowdhary2010", "--out", str(tmp_path), "--gp-points", "0"])
    with pytest.raises(ClgpError, match="Hurwitz"):
        _cli(["codegen", "chowdhary2010", "--out", str(tmp_path), "--gains=-1,2"])
    with pytest.raises(SystemExit):  # --out is required
        _cli(["codegen", "chowdhary2010"])


def test_cli_actuator_options(tmp_path) -> None:
    """--u-max/--rate-max/--delay reach the generated learner (the actuator and gate Functions)."""
    assert _cli(["codegen", "chowdhary2010", "--out", str(tmp_path), "--gp-points", "3", "--u-max", "2",
                 "--rate-max", "50", "--delay", "1"]) == 0
    config = (tmp_path / "clgp_learner_config.h").read_text()
    assert "#define CLGP_ACTUATED 1" in config and "#define CLGP_DELAY 1" in config
    assert "chowdhary2010_actuator" in (tmp_path / "chowdhary2010_controller.h").read_text()


@needs_gcc
def test_cli_compile_end_to_end(tmp_path, capsys, monkeypatch) -> None:
    out = tmp_path / "cli"
    assert _cli(["codegen", "speed_drag", "--out", str(out), "--compile", "--gp-points", "3",
                 "--dt", "0.002", "--gains", "4"]) == 0
    text = capsys.readouterr().out
    assert "speed_drag_step matches CasADi" in text and "speed_drag_controller.c" in text
    libs = sorted(out.glob("speed_drag_controller_*.so"))
    assert len(libs) == 1
    assert "#define SPEED_DRAG_DT 0.002" in (out / "speed_drag_controller_sizes.h").read_text()
    # other gains: new source, new library name; the old one is never reused
    assert _cli(["codegen", "speed_drag", "--out", str(out), "--compile", "--gp-points", "3", "--gains", "5"]) == 0
    assert len(sorted(out.glob("speed_drag_controller_*.so"))) == 2
    # compiler failures are surfaced as one message and exit status 1
    monkeypatch.setattr("clgp_casadi.c_compiler.find_compiler", lambda compiler="gcc": None)
    assert _cli(["codegen", "speed_drag", "--out", str(out), "--compile", "--gains", "6"]) == 1
    assert "not found" in capsys.readouterr().err
    # ... named before anything is generated: a new directory is not even created
    fresh = tmp_path / "never"
    assert _cli(["codegen", "speed_drag", "--out", str(fresh), "--compile"]) == 1
    assert "not found" in capsys.readouterr().err and not fresh.exists()


@needs_gcc
def test_parallel_builds_of_one_name_keep_their_sources(tmp_path) -> None:
    x = ca.SX.sym("x")
    fs = [ca.Function("same_name", [x], [c * x]) for c in (2.0, 3.0, 5.0, 7.0)]
    with ThreadPoolExecutor(4) as pool:
        libs = list(pool.map(lambda f: build_library([f], "same_name", tmp_path), fs))
    assert len(set(libs)) == 4
    for c, lib in zip((2.0, 3.0, 5.0, 7.0), libs):
        assert float(load_external("same_name", lib)(1.0)) == c


@needs_gcc
def test_compile_errors_name_the_compiler(tmp_path) -> None:
    res = generate_controller("speed_drag", tmp_path, gp_points=2)
    with pytest.raises(CompileError, match="not found"):
        compile_library(res.c_file, "x", tmp_path, compiler="no-such-compiler-xyz")
    with pytest.raises(CompileError) as err:
        compile_library(res.c_file, "x", tmp_path, extra_flags=["-fno-such-flag-xyz"])
    assert "no-such-flag" in err.value.stderr


@needs_gcc
def test_a_project_of_several_files_compiles_in_parallel_and_links(tmp_path) -> None:
    # each file is compiled on its own (several compilers at once), then linked: the library
    # calls across the files; an error in any one file is its compiler's message, and no
    # library is left behind
    import ctypes

    from clgp_casadi.c_compiler import compile_sources
    files = {"a.h": b"double twice(double x);\ndouble plus_one(double x);\n",
             "a.c": b"#include \"a.h\"\ndouble twice(double x) { return 2.0 * plus_one(x) - 2.0; }\n",
             "b.c": b"#include \"a.h\"\ndouble plus_one(double x) { return x + 1.0; }\n"}
    lib = compile_sources(files, ["a.c", "b.c"], "two_files", tmp_path)
    f = ctypes.CDLL(str(lib)).twice
    f.restype, f.argtypes = ctypes.c_double, [ctypes.c_double]
    assert f(3.5) == 7.0
    bad = dict(files, **{"b.c": b"double plus_one(double x) { return x + undeclared_xyz; }\n"})
    with pytest.raises(CompileError, match="compiling two_files failed") as err:
        compile_sources(bad, ["a.c", "b.c"], "two_files", tmp_path)
    assert "undeclared_xyz" in err.value.stderr
    assert sorted(p.name for p in tmp_path.iterdir()) == [lib.name]


@needs_gcc
@pytest.mark.parametrize("name,case", [("chowdhary2010", "e"), ("speed_drag", "d")])
def test_simulate_compiles_its_runtime_once_per_law(tmp_path, monkeypatch, name: str, case: str) -> None:
    # the library is keyed by content: the second run of the same law (and a run of another
    # case of it) reuses the one .so, and the runs are bit-identical (no hidden state)
    monkeypatch.setenv("CLGP_CACHE_DIR", str(tmp_path / "cache"))
    plant = load_plant(name)
    ref = simulate(plant, case)
    got = simulate(plant, case)
    simulate(plant, "a", settings=SimulationSettings(T=0.5))
    assert len(list((tmp_path / "cache" / "runtime").glob("clgp_rt_*.so"))) == 1
    np.testing.assert_array_equal(got.x, ref.x)
    np.testing.assert_array_equal(got.w, ref.w)
    assert got.metrics["avg_tracking_error_pct"] == ref.metrics["avg_tracking_error_pct"]


@needs_gcc
def test_external_compensator_in_the_u_gp_slot(tmp_path, paper_plant) -> None:  # type: ignore[no-untyped-def]
    """A generated Function in the slot is emitted with the step (compiled, checked against
    CasADi by compile=True); a ca.external is called by its symbol; a Callback is refused."""
    from clgp_casadi.gp.compensator import CallbackCompensator, ExternalCompensator

    oracle = ca.Function("oracle", [paper_plant.x], [paper_plant.d])
    res = generate_controller(paper_plant, tmp_path / "sx", compensator=oracle, compile=True)
    step = res.load("step")
    assert "X_gp" not in step.name_in() and "gp_mean" not in res.functions
    rng = np.random.default_rng(2)
    args = [rng.uniform(-1, 1, step.size_in(i)) for i in range(step.n_in())]
    x = args[step.name_in().index("x")]
    u_gp = float(step.call(args)[step.name_out().index("u_gp")])
    # the compiled slot evaluates d(x) = cos(x1) + x2: libm cos vs CasADi, round-off only
    assert u_gp == pytest.approx(np.cos(x[0, 0]) + x[1, 0], rel=1e-13)
    X, alpha = rng.uniform(-1, 1, (3, 2)), rng.uniform(-1, 1, 3)
    ext = ExternalCompensator((X, alpha, np.ones(2), 1.0), tmp_path / "lib", name="ucomp")
    res2 = generate_controller(paper_plant, tmp_path / "ext", compensator=ext.function())
    assert "ucomp_mean_n2_N3(" in res2.c_file.read_text()  # the external's C symbol is called

    class Zero:
        def predict(self, X: np.ndarray) -> np.ndarray:
            return np.zeros(len(X))

    with pytest.raises(ClgpError, match="compensator"):
        generate_controller(paper_plant, tmp_path / "cb", compensator=CallbackCompensator(Zero(), 2).function())
