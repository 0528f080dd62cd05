"""--reference EXPR (safe parsing into CasADi) and --reference auto (design_reference)."""
from __future__ import annotations

import json
import math
import subprocess
import sys
from pathlib import Path

import casadi as ca
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from clgp_casadi import ClgpError, load_plant
from clgp_casadi.excitation import ExcitationSettings, design_reference
from clgp_casadi.expression import parse_expression
from clgp_casadi.reference import Reference

EXAMPLES = Path(__file__).resolve().parent.parent / "examples"

# (formula, numpy) pairs grown together: the numpy side is an independent evaluation
_LEAVES = st.one_of(st.just(("t", lambda t: t)), st.just(("pi", lambda t: np.pi + 0 * t)),
                    st.floats(0.1, 5.0).map(lambda c: (repr(c), lambda t, c=c: c + 0 * t)))
_FUNCS = {"sin": np.sin, "cos": np.cos, "tanh": np.tanh, "atan": np.arctan, "exp": lambda v: np.exp(np.tanh(v))}


def _extend(children: st.SearchStrategy) -> st.SearchStrategy:
    def binop(pair, op):  # type: ignore[no-untyped-def]
        (sa, fa), (sb, fb) = pair
        np_op = {"+": np.add, "-": np.subtract, "*": np.multiply}[op]
        return (f"({sa}) {op} ({sb})", lambda t: np_op(fa(t), fb(t)))

    def call(child, name):  # type: ignore[no-untyped-def]
        s, f = child
        if name == "exp":  # keep exp bounded: exp(tanh(.))
            return (f"exp(tanh({s}))", lambda t: np.exp(np.tanh(f(t))))
        return (f"{name}({s})", lambda t: _FUNCS[name](f(t)))

    return st.one_of(
        st.tuples(st.tuples(children, children), st.sampled_from("+-*")).map(lambda a: binop(*a)),
        st.tuples(children, st.sampled_from(sorted(_FUNCS))).map(lambda a: call(*a)),
        children.map(lambda c: (f"-({c[0]})", lambda t, f=c[1]: -f(t))),
        children.map(lambda c: (f"({c[0]}) ** 2", lambda t, f=c[1]: f(t) ** 2)),
    )


@settings(max_examples=60, deadline=None)
@given(st.recursive(_LEAVES, _extend, max_leaves=8))
def test_parsed_formula_equals_an_independent_numpy_evaluation(pair) -> None:  # type: ignore[no-untyped-def]
    text, f_np = pair
    t = ca.SX.sym("t")
    f = ca.Function("r", [t], [parse_expression(text, t)])
    ts = np.linspace(-2.0, 2.0, 9)
    got = np.array([float(f(v)) for v in ts])
    want = f_np(ts)
    np.testing.assert_allclose(got, want, rtol=1e-12, atol=1e-12)  # same operations, same doubles


@pytest.mark.parametrize("text", ["__import__('os').system('true')", "x + 1", "t.real", "abs(t)", "sin(t, 2)",
                                  "sin(t=1)", "(lambda: 1)()", "[t]", "t if t else 1", "True * t", "1j * t",
                                  "'a'", "sin(t", "", "1/0", "10.0**400", "t < 1", "log(t)", "t" * 3000])
def test_formulas_outside_the_whitelist_are_one_clear_error(text: str) -> None:
    with pytest.raises(ClgpError, match="^reference: "):
        Reference.parse(text)


def test_parsed_reference_derivatives_and_label() -> None:
    ref = Reference.parse("0.5*sin(t) + 0.2*sin(3.1*t)")
    x_ref, u_ref = ref.function(2)(0.7)
    np.testing.assert_allclose(np.asarray(x_ref).ravel(), [0.5 * math.sin(0.7) + 0.2 * math.sin(2.17),
                                                          0.5 * math.cos(0.7) + 0.62 * math.cos(2.17)], rtol=1e-14)
    assert float(u_ref) == pytest.approx(-0.5 * math.sin(0.7) - 0.2 * 3.1**2 * math.sin(2.17), rel=1e-13)
    assert ref.label == "0.5*sin(t) + 0.2*sin(3.1*t)"


@pytest.mark.parametrize("name", ["examples/duffing.py", "wing_rock", "flexible_joint"])
def test_auto_reference_makes_every_weight_converge(name: str) -> None:
    """The issue's stalling plants: with the designed r(t), case b ends learning with every weight
    within 1 % of w* (the confirming simulation is the real loop, not the proxy)."""
    plant = load_plant(str(EXAMPLES.parent / name) if name.endswith(".py") else name)
    ex = ExcitationSettings()
    chosen = design_reference(plant, excitation=ex)
    assert chosen.confirmed is not None
    assert max(chosen.confirmed["param_error_per_weight_pct"]) < 1.0
    assert chosen.proxy["lambda_min"] > 10 * chosen.proxy["default_lambda_min"]
    # the documented bounds hold: |r| <= sum a_i <= 1, omega_min <= omega_i <= omega_max
    assert sum(chosen.amplitudes) <= ex.state_limit[0] + 1e-9
    assert all(ex.omega_min <= w <= ex.omega_max for w in chosen.omegas)
    assert Reference.parse(chosen.expression).label == chosen.reference.label  # reported = used


def test_state_limits_bound_every_limited_derivative(paper_plant) -> None:  # type: ignore[no-untyped-def]
    ex = ExcitationSettings(state_limit=(0.8, 1.5), candidates=8, finalists=1)
    chosen = design_reference(paper_plant, excitation=ex, confirm=False)
    t = np.linspace(0.0, 200.0, 20001)
    x_ref = np.asarray(chosen.reference.function(2).map(t.size)(t.reshape(1, -1))[0])
    assert np.abs(x_ref[0]).max() <= 0.8 + 1e-9 and np.abs(x_ref[1]).max() <= 1.5 + 1e-9


def test_cli_reference_formula_and_bad_formula(tmp_path: Path) -> None:
    out = tmp_path / "r.json"
    cmd = [sys.executable, "-m", "clgp_casadi.cli", "simulate", "chowdhary2010", "--case", "b", "--T", "0.5"]
    ok = subprocess.run([*cmd, "--reference", "0.3*sin(2*t) + 0.1*cos(t) - 0.1", "--json", str(out)],
                        capture_output=True, text=True)
    assert ok.returncode == 0, ok.stderr
    assert json.loads(out.read_text())["reference"] == "0.3*sin(2*t) + 0.1*cos(t) - 0.1"
    bad = subprocess.run([*cmd, "--reference", "__import__('os')"], capture_output=True, text=True)
    assert bad.returncode == 2 and bad.stderr.count("\n") == 1 and "reference" in bad.stderr


@pytest.mark.parametrize("seed", [0, 1, 5])
def test_auto_never_loses_to_the_default_within_the_same_limits(paper_plant, seed: int) -> None:  # type: ignore[no-untyped-def]
    """With a single random candidate (candidates = finalists = 1) the search can lose to the
    default; it then returns the default (held to the limits) and says so. Seed 5's candidate
    scores below 0.5 sin(t) (measured: the default's int lambda_min dt 2.18 wins), seeds 0 and 1
    beat it (29.5 and 2.21)."""
    ex = ExcitationSettings(candidates=1, finalists=1, seed=seed)
    chosen = design_reference(paper_plant, excitation=ex, confirm=False)
    pr = chosen.proxy
    assert pr["lambda_min_integral"] >= pr["default_lambda_min_integral"]
    if chosen.chosen == "default":
        assert chosen.expression == "0.5*sin(1*t)" and chosen.amplitudes == (0.5,)
    assert (chosen.chosen == "default") == (seed == 5)


def test_default_is_held_to_the_state_limits(paper_plant) -> None:  # type: ignore[no-untyped-def]
    """--state-limit 0.3,1: the default compared against is 0.3 sin(t) (|r| <= 0.3), not 0.5 sin(t)."""
    chosen = design_reference(paper_plant, excitation=ExcitationSettings(state_limit=(0.3, 1.0), candidates=8),
                              confirm=False)
    assert chosen.proxy["default_amplitude"] == 0.3


def test_terms_below_the_stated_amplitude_are_dropped(paper_plant) -> None:  # type: ignore[no-untyped-def]
    """Every kept sine has at least min_amplitude (1 %) of the largest amplitude; with a 10 %
    floor some of the 64 candidates' small terms go, so the winner can have fewer than 3 sines."""
    for frac in (0.01, 0.1):
        chosen = design_reference(paper_plant, excitation=ExcitationSettings(min_amplitude=frac), confirm=False)
        a = np.array(chosen.amplitudes)
        assert a.size == len(chosen.omegas) == chosen.expression.count("sin(")
        assert np.all(a >= frac * a.max())
    with pytest.raises(ClgpError, match="min_amplitude"):
        ExcitationSettings(min_amplitude=1.0)


def test_a_designed_reference_is_not_advised_again(capsys) -> None:  # type: ignore[no-untyped-def]
    # with --reference auto the run already uses a designed reference: a convergence warning
    # (here from a small gamma) names the remaining remedies, not `--reference auto`
    from clgp_casadi.cli import main

    assert main(["simulate", "chowdhary2010", "--case", "b", "--T", "3", "--gamma", "0.1",
                 "--reference", "auto"]) == 0
    err = capsys.readouterr().err
    assert "predicted parameter error" in err and "--gamma" in err
    assert "--reference auto" not in err
