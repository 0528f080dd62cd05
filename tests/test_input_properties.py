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


# --- issue 20: NaN-safe limits, whole-run references, options that act or are refused -------------
@FAST
@given(st.floats(allow_nan=True, allow_infinity=True), st.floats(min_value=1e-3, max_value=1e3))
def test_saturation_is_a_clamp_that_passes_nan(z: float, limit: float) -> None:
    """sat_L(z) equals numpy's clip for every number (+-inf included) and is NaN for NaN (never -L)."""
    from clgp_casadi.actuator import nan_safe_sat
    sym = ca.SX.sym("z")
    out = float(ca.Function("sat", [sym], [nan_safe_sat(sym, limit)])(z))
    if np.isnan(z):
        assert np.isnan(out)
    else:
        assert out == float(np.clip(z, -limit, limit))  # exact: both return z or +-L


@FAST
@given(st.lists(st.sampled_from(["1", "-2.5", "", " ", "x", "1e3", "nan"]), min_size=1, max_size=5))
def test_float_list_refuses_empty_entries(parts: list[str]) -> None:
    text = ",".join(parts)
    ok = all(p.strip() and p.strip() != "x" for p in parts)
    try:
        vals = float_list("x0")(text)
    except argparse.ArgumentTypeError:
        assert not ok
    else:
        assert ok and len(vals) == len(parts)


@FAST
@given(st.floats(min_value=0.05, max_value=2.0), st.floats(min_value=0.1, max_value=3.0))
def test_reference_checked_at_the_first_bad_sample(c: float, a: float) -> None:
    """r = a sqrt(c - t) over [0, 1] with dt = 0.01: refused iff some t_k >= c (r' = -inf at t = c,
    r = NaN beyond), naming the first such t_k (numpy on the same grid is the reference)."""
    from clgp_casadi.reference import Reference
    t = ca.SX.sym("t")
    ref = Reference(a * ca.sqrt(c - t), t)
    grid = np.arange(101) * 0.01
    with np.errstate(invalid="ignore", divide="ignore"):
        bad = ~np.isfinite(a / np.sqrt(c - grid))  # r' and r'' are finite exactly where 1 / sqrt(c - t) is
    if not bad.any():
        ref.check_over(1.0, 0.01, 2)
        return
    with pytest.raises(ClgpError) as info:
        ref.check_over(1.0, 0.01, 2)
    reported = float(re.search(r"t = (\S+) s", info.value.problem).group(1))  # type: ignore[union-attr]
    assert abs(reported - grid[bad][0]) < 1e-5  # printed with 6 significant digits


@FAST
@given(st.one_of(st.booleans(), st.text(max_size=4), st.floats(allow_nan=True, allow_infinity=True),
                 st.integers(-5, 5)))
def test_positive_scalar_refuses_bools_and_strings(value: object) -> None:
    from clgp_casadi.errors import positive_scalar
    ok = not isinstance(value, (bool, str)) and np.isfinite(value) and value > 0  # type: ignore[operator]
    try:
        assert positive_scalar("T", value) == float(value)  # type: ignore[arg-type]
    except ClgpError as exc:
        assert exc.field == "T" and not ok
    else:
        assert ok


@FAST
@given(st.booleans(), st.sampled_from(["sign", "boundary_layer"]), st.booleans())
def test_delta_acts_or_is_refused(give_delta: bool, mode: str, zero_noise_wrong_count: bool) -> None:
    """--delta is refused exactly with --robust-mode sign; --meas-noise of a wrong count is refused even at 0."""
    from clgp_casadi.cli.simulate import settings_from_args
    from clgp_casadi.robustness import RobustSettings
    argv = ["simulate", "chowdhary2010", "--case", "a", "--T", "0.1", "--robust-mode", mode]
    argv += ["--delta", "0.05"] if give_delta else []
    argv += ["--meas-noise", "0,0,0,0"] if zero_noise_wrong_count else []
    args = build_parser().parse_args(argv)
    try:
        inputs = settings_from_args(args)
    except ClgpError as exc:
        assert (give_delta and mode == "sign") or zero_noise_wrong_count
        assert exc.field in ("delta", "meas-noise")
    else:
        assert not (give_delta and mode == "sign") and not zero_noise_wrong_count
        assert inputs["law"].robust.delta == (0.05 if give_delta else RobustSettings().delta)  # the given width acts
