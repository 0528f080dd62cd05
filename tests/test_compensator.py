"""The three compensator forms give the same u_GP; codegen caching and errors."""
from __future__ import annotations

from pathlib import Path

import casadi as ca
import numpy as np
import pytest
from oracles.window import GPWindow

from clgp_casadi.c_compiler import find_compiler
from clgp_casadi.errors import ClgpError
from clgp_casadi.gp.compensator import (
    CallbackCompensator,
    CasadiMeanCompensator,
    Compensator,
    ExternalCompensator,
    PredictorCallback,
)
from clgp_casadi.gp.regression import GaussianProcess
from clgp_casadi.jit import CompileError, build_library, generate_source, load_external

needs_gcc = pytest.mark.skipif(find_compiler("gcc") is None, reason="gcc not available")


@pytest.fixture(scope="module")
def fitted():
    rng = np.random.default_rng(0)
    X = rng.uniform(-2, 2, (40, 2))
    y = np.sin(X[:, 0]) * X[:, 1] + 0.05 * rng.standard_normal(40)
    gp = GaussianProcess().fit(X, y)
    return gp, rng.uniform(-2, 2, (10, 2))


@pytest.fixture(scope="module")
def libdir(tmp_path_factory) -> Path:
    return tmp_path_factory.mktemp("codegen")


def test_casadi_and_callback_forms_agree(fitted):
    gp, xs = fitted
    forms = [CasadiMeanCompensator(gp.mean_parameters()), CallbackCompensator(gp, 2)]
    assert all(isinstance(c, Compensator) for c in forms)
    ref = gp.predict(xs)
    for comp in forms:
        got = np.array([float(comp(x)) for x in xs])
        # noisy data keeps |alpha| ~ 1e2: summation-order round-off ~1e-13, far below 1e-10
        np.testing.assert_allclose(got, ref, rtol=0, atol=1e-10)
        assert comp.function().name_out() == ["u_gp"]


def test_callback_wraps_sklearn_and_composes(fitted):
    sk_gp = pytest.importorskip("sklearn.gaussian_process")
    sk_k = pytest.importorskip("sklearn.gaussian_process.kernels")
    gp, xs = fitted
    kernel = (sk_k.ConstantKernel(gp.sf2_) * sk_k.RBF(gp.ell_) + sk_k.WhiteKernel(gp.sn2_))
    reg = sk_gp.GaussianProcessRegressor(kernel, optimizer=None).fit(gp.X_train_, gp.y_train_)
    comp = CallbackCompensator(reg, 2)
    x = ca.MX.sym("x", 2)
    law = ca.Function("law", [x], [1.0 - comp(x)])  # used inside a larger expression
    mu = CasadiMeanCompensator(gp.mean_parameters())
    for p in xs[:4]:
        # sklearn's own Cholesky of the same matrix: round-off of the solve only
        assert float(law(p)) == pytest.approx(1.0 - float(mu(p)), abs=1e-8)
    with pytest.raises(ClgpError):
        PredictorCallback("bad", object(), 2)


@needs_gcc
def test_external_form_agrees_and_library_is_cached(fitted, libdir):
    gp, xs = fitted
    params = gp.mean_parameters()
    ext = ExternalCompensator(params, libdir)
    ref = CasadiMeanCompensator(params)
    for x in xs:
        # the generated C performs the same operations as CasADi's VM: ~1 ulp differences
        assert float(ext(x)) == pytest.approx(float(ref(x)), abs=1e-10)
    again = ExternalCompensator(params, libdir)  # same source: cached library reused
    assert again.library == ext.library
    # a window of the same size with new data reuses the library (window = inputs)
    w = GPWindow(capacity=40)
    for x, y in zip(gp.X_train_[::-1], gp.y_train_[::-1]):
        w.add(x, y)
    w.set_hyperparameters(gp.ell_, gp.sf2_, gp.sn2_)
    assert ExternalCompensator(w.mean_parameters(), libdir).library == ext.library


@needs_gcc
def test_changed_source_gives_new_library_and_derivatives_match(libdir):
    x = ca.SX.sym("x", 2)
    f1 = ca.Function("poly", [x], [x[0] ** 2 + ca.sin(x[1])])
    f2 = ca.Function("poly", [x], [x[0] ** 3 + ca.sin(x[1])])
    lib1 = build_library([f1], "poly_lib", libdir)
    lib2 = build_library([f2], "poly_lib", libdir, with_jacobians=True)
    assert lib1 != lib2  # never a stale library
    g = load_external("poly", lib2)
    p = np.array([0.3, -1.2])
    assert float(g(p)) == pytest.approx(float(f2(p)), abs=1e-14)  # double, same ops
    xm = ca.MX.sym("x", 2)
    jac = ca.Function("j", [xm], [ca.jacobian(g(xm), xm)])
    # CasADi differentiates the external through the generated jac_poly
    np.testing.assert_allclose(np.array(jac(p)), np.array([[3 * p[0] ** 2, np.cos(p[1])]]),
                               atol=1e-12)


@needs_gcc
def test_compiler_errors_are_surfaced(libdir):
    x = ca.SX.sym("x")
    f = ca.Function("g", [x], [2 * x])
    with pytest.raises(CompileError) as err:
        build_library([f], "bad_flags", libdir, extra_flags=["-fno-such-flag-xyz"])
    assert "no-such-flag" in err.value.stderr
    with pytest.raises(CompileError, match="not found"):
        build_library([f], "no_cc", libdir, compiler="no-such-compiler-xyz")


def test_codegen_input_errors(tmp_path):
    x = ca.SX.sym("x")
    f = ca.Function("g", [x], [2 * x])
    for name in ("1bad", "has-dash", ""):
        with pytest.raises(ClgpError) as err:
            generate_source([f], name, tmp_path)
        assert err.value.field == "name"
    with pytest.raises(ClgpError):
        generate_source([], "empty", tmp_path)
    c_file = generate_source([f], "one_file", tmp_path)
    assert c_file == tmp_path / "one_file.c" and (tmp_path / "one_file.h").is_file()
    with pytest.raises(ClgpError) as err:
        load_external("g", tmp_path / "missing.so")
    assert err.value.field == "lib_path"


def test_bad_mean_parameters(fitted):
    gp, _ = fitted
    X, alpha, ell, sf2 = gp.mean_parameters()
    with pytest.raises(ClgpError) as err:
        CasadiMeanCompensator((X, alpha[:-1], ell, sf2))
    assert err.value.field == "alpha"
    with pytest.raises(ClgpError) as err:
        CasadiMeanCompensator((X, alpha, ell[:1], sf2))
    assert err.value.field == "ell"
