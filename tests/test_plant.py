"""Plant validation, loading and the bundled models."""
from __future__ import annotations

import ast
import textwrap

import casadi as ca
import numpy as np
import pytest

from clgp_casadi import ClgpError, Plant, bundled_models, load_plant


def test_bundled_models_are_complete() -> None:
    names = bundled_models()
    assert {"chowdhary2010", "wing_rock"} <= set(names)
    orders = {load_plant(n).order for n in names}
    assert {2, 3, 4, (2, 2), (1, 2)} <= orders


def test_bundled_model_is_valid(plant: Plant) -> None:
    assert plant.w_star.size == plant.m
    phi = np.asarray(plant.regressor_function()(0.1 * np.arange(1, plant.order + 1))).ravel()
    assert phi.shape == (plant.m,) and np.all(np.isfinite(phi))
    d = float(plant.disturbance_function()(0.2 * np.ones(plant.order), 1.0))
    assert np.isfinite(d)
    from clgp_casadi.loading import models_directory

    doc = ast.get_docstring(ast.parse((models_directory() / f"{plant.name}.py").read_text()))
    assert doc and len(doc) > 80  # each model documents its source


def test_paper_plant_values(paper_plant: Plant) -> None:
    x = np.array([0.3, -0.7])
    phi = np.asarray(paper_plant.regressor_function()(x)).ravel()
    np.testing.assert_allclose(phi, [np.sin(0.3), 0.7 * 0.3, np.exp(-0.21)], rtol=1e-15)
    np.testing.assert_array_equal(paper_plant.w_star, [1.0, -1.0, 0.5])


def test_expression_form() -> None:
    x = ca.SX.sym("x", 2)
    t = ca.SX.sym("t")
    p = Plant(name="expr", order=2, regressor=ca.vertcat(x[0], x[1] ** 2), w_true=[1, 2],
              disturbance=ca.sin(t) * x[0], x=x, t=t)
    assert p.m == 2
    assert float(p.disturbance_function()([1.0, 0.0], np.pi / 2)) == pytest.approx(1.0)


def test_typed_init_matches_the_dataclass() -> None:
    """Plant's TYPE_CHECKING ``__init__`` (x, t may be None) has the generated one's parameters."""
    import inspect

    from clgp_casadi import plant as plant_module

    tree = ast.parse(inspect.getsource(plant_module))
    cls = next(n for n in tree.body if isinstance(n, ast.ClassDef) and n.name == "Plant")
    guard = next(n for n in cls.body if isinstance(n, ast.If) and ast.unparse(n.test) == "TYPE_CHECKING")
    init = next(n for n in guard.body if isinstance(n, ast.FunctionDef) and n.name == "__init__")
    params = inspect.signature(Plant).parameters
    assert [a.arg for a in init.args.args[1:]] == list(params)
    assert [ast.literal_eval(d) for d in init.args.defaults] == [
        p.default for p in params.values() if p.default is not inspect.Parameter.empty]


@pytest.mark.parametrize(
    "kwargs, field",
    [
        (dict(regressor=lambda x: [x[0], x[1]], w_true=[1.0, 2.0, 3.0]), "w_true"),
        (dict(regressor=lambda x: [x[0], ca.vertcat(x[0], x[1])], w_true=[1.0, 2.0]), "regressor"),
        (dict(regressor=lambda x: [], w_true=[]), "regressor"),
        (dict(regressor=lambda x: [x[0]], w_true=[float("nan")]), "w_true"),
        (dict(regressor=lambda x: [x[0]], w_true=[1.0], order=0), "order"),
        (dict(regressor=lambda x: [x[5]], w_true=[1.0]), "regressor"),
        (dict(regressor=lambda x: [x[0] * ca.SX.sym("q")], w_true=[1.0]), "regressor"),
        (dict(regressor=lambda x: [x[0]], w_true=[1.0], disturbance=lambda x, t: ca.vertcat(x[0], t)), "disturbance"),
        (dict(regressor=lambda x: [x[0]], w_true=[1.0], name="bad name"), "name"),
        (dict(regressor="sin", w_true=[1.0]), "regressor"),
    ],
)
def test_invalid_plants_name_the_field(kwargs: dict, field: str) -> None:
    args = dict(name="p", order=2)
    args.update(kwargs)
    with pytest.raises(ClgpError) as err:
        Plant(**args)
    assert err.value.field == field
    assert field in str(err.value)


def test_plant_file_loading(tmp_path) -> None:  # type: ignore[no-untyped-def]
    f = tmp_path / "my_plant.py"
    f.write_text(textwrap.dedent("""
        import casadi as ca
        from clgp_casadi import Plant
        def make_plant():
            return Plant(name="mine", order=1, regressor=lambda x: [ca.sin(x[0])], w_true=[2.0])
    """))
    assert load_plant(f).name == "mine"
    g = tmp_path / "no_factory.py"
    g.write_text("x = 1\n")
    with pytest.raises(ClgpError, match="make_plant"):
        load_plant(g)
    with pytest.raises(ClgpError, match="unknown model"):
        load_plant("no_such_model")
    with pytest.raises(ClgpError, match="no such plant file"):
        load_plant(tmp_path / "missing.py")
    h = tmp_path / "broken.py"
    h.write_text("import casadi as ca\nfrom clgp_casadi import Plant\n"
                 "def make_plant():\n    return Plant(name='b', order=2, regressor=lambda x: [x[0]], w_true=[1, 2])\n")
    with pytest.raises(ClgpError, match="w_true"):
        load_plant(h)


def test_concurrent_plant_loads_leave_os_exit_as_it_was() -> None:
    # load_plant guards os._exit while plant code runs; two threads inside at once must not
    # leave the guard installed (a forked child could then not exit: it raised instead)
    import os
    from concurrent.futures import ThreadPoolExecutor

    from clgp_casadi import load_plant

    real = os._exit
    with ThreadPoolExecutor(4) as pool:
        list(pool.map(lambda _: load_plant("speed_drag"), range(40)))
    assert os._exit is real
