"""Property-based tests (hypothesis) of Plant validation and of option parsing.

Profiles are small and derandomized (a fixed example sequence), so the suite stays fast and
reproducible; each property states what every input must give: a value or one ClgpError
naming the field, never another exception.
"""
from __future__ import annotations

import argparse
import re

import casadi as ca
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from clgp_casadi.cli import build_parser
from clgp_casadi.cli.args import complex_list, float_list
from clgp_casadi.cli.common import join_negative_values
from clgp_casadi.design import design
from clgp_casadi.errors import ClgpError
from clgp_casadi.plant import NAME_MAX_LENGTH, Plant

FAST = settings(max_examples=60, derandomize=True, deadline=None)
#: The documented name rule, written independently of plant.py's regex.
NAME_RULE = re.compile(r"[A-Za-z]([A-Za-z0-9]|_(?=[A-Za-z0-9]))*")


def _plant(name: str) -> Plant:
    return Plant(name=name, order=1, regressor=lambda x: [x[0]], w_true=[1.0])


@FAST
@given(st.text(alphabet=st.sampled_from("aZ09_\n -$;\x00é"), max_size=50))
def test_plant_name_accepted_iff_rule(name: str) -> None:
    ok = bool(NAME_RULE.fullmatch(name)) and len(name) <= NAME_MAX_LENGTH
    if ok:
        assert _plant(name).name == name
        x = ca.SX.sym("x")
        ca.Function(f"{name}_control_law", [x], [x])  # CasADi accepts the generated names
    else:
        with pytest.raises(ClgpError) as info:
            _plant(name)
        assert info.value.field == "name"


@FAST
@given(st.lists(st.floats(allow_nan=True, allow_infinity=True, width=32), min_size=1, max_size=4))
def test_plant_w_true_finite_or_error(w: list[float]) -> None:
    m = len(w)
    try:
        p = Plant(name="p", order=2, regressor=lambda x: [x[0]] * m, w_true=w)
    except ClgpError as exc:
        assert exc.field == "w_true" and not np.all(np.isfinite(w))
    else:
        assert np.all(np.isfinite(p.w_star)) and np.array_equal(p.w_star, np.asarray(w, float))


@FAST
@given(st.floats(allow_nan=True, allow_infinity=True), st.sampled_from(["const", "scale", "div", "sqrt", "log"]))
def test_plant_disturbance_finite_on_box_or_error(c: float, kind: str) -> None:
    """A disturbance that is not finite somewhere in [-1, 1]^n is rejected at construction."""
    forms = {"const": lambda x, t: c, "scale": lambda x, t: c * x[0], "div": lambda x, t: c / x[0],
             "sqrt": lambda x, t: ca.sqrt(x[0]) * c, "log": lambda x, t: ca.log(x[0] ** 2 + 1) * c}
    # finite everywhere on the box: c finite and, for 1/x and sqrt(x) (x = 0, x < 0), c = 0 does
    # not help since 0 * inf and 0 * nan are nan
    finite = np.isfinite(c) and kind in ("const", "scale", "log")
    try:
        Plant(name="p", order=2, regressor=lambda x: [x[0]], w_true=[1.0], disturbance=forms[kind])
    except ClgpError as exc:
        assert exc.field == "disturbance" and not finite
    else:
        assert finite


@FAST
@given(st.lists(st.floats(allow_nan=False, allow_infinity=False, min_value=-1e6, max_value=1e6), min_size=1,
                max_size=5))
def test_float_list_round_trip(vals: list[float]) -> None:
    text = ",".join(repr(v) for v in vals)
    assert float_list("gains")(text) == vals


@FAST
@given(st.text(max_size=20))
def test_float_and_complex_lists_parse_or_raise_argparse_error(text: str) -> None:
    for parse in (float_list("gains"), complex_list):
        try:
            parse(text)
        except argparse.ArgumentTypeError:
            pass


@FAST
@given(st.lists(st.floats(min_value=-50, max_value=-0.1), min_size=2, max_size=2),
       st.sampled_from(["--gains", "--poles"]))
def test_leading_minus_values_parse_like_equals(vals: list[float], option: str) -> None:
    """``--poles -2,-3`` (as the docs print it) parses exactly as ``--poles=-2,-3``."""
    text = ",".join(repr(v) for v in vals)
    parser = build_parser()
    a = parser.parse_args(["simulate", "chowdhary2010", "--case", "a", option, text])
    b = parser.parse_args(["simulate", "chowdhary2010", "--case", "a", f"{option}={text}"])
    assert vars(a) == vars(b)


@FAST
@given(st.lists(st.sampled_from(["--gains", "-1,2", "--rho", "-0.5", "--", "x", "-inf", "--compile"]), max_size=8))
def test_join_negative_values_only_merges_value_options(argv: list[str]) -> None:
    p = argparse.ArgumentParser()
    p.add_argument("--gains")
    p.add_argument("--rho")
    p.add_argument("--compile", action="store_true")
    joined = join_negative_values(p._actions, argv)
    # The same tokens, in order, only "--opt value" pairs fused to "--opt=value".
    assert [part for tok in joined for part in tok.split("=", 1)] == argv
    for tok in joined:
        if "=" in tok:
            assert tok.split("=", 1)[0] in ("--gains", "--rho")


@FAST
@given(st.floats(min_value=-10, max_value=-0.1), st.floats(min_value=0.1, max_value=10),
       st.floats(min_value=-10, max_value=-0.1))
def test_conjugate_pairs_accepted_unpaired_rejected(a: float, b: float, r: float) -> None:
    poles = [complex(a, b), complex(a, -b), r]
    k = design(3, poles=poles).k
    # s^3 + k_3 s^2 + k_2 s + k_1 = prod (s - p_i): k from numpy's polynomial product, an
    # independent reference (both are a few flops of O(1e3) numbers: rtol 1e-9 is loose)
    np.testing.assert_allclose(k, np.real(np.poly(poles))[1:][::-1], rtol=1e-9)
    with pytest.raises(ClgpError) as info:
        design(2, poles=[complex(a, b), r])
    assert info.value.field == "poles"
