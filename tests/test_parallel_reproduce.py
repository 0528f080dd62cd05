"""``clgp reproduce``'s parallel pieces: the offloaded case, the panel workers and their
fall-backs, and the envelope the time series are drawn through."""
from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from clgp_casadi import figure3, plotting, reproduce, simulate
from clgp_casadi.errors import ClgpError
from clgp_casadi.reproduce import PAPER_LAW, run_cases


def _same(a, b) -> None:  # type: ignore[no-untyped-def]
    """Bit-identical runs: every array and every metric but the timings."""
    for f in ("t", "x", "x_ref", "e", "w", "phi"):
        assert np.array_equal(getattr(a, f), getattr(b, f)), f
    for k in a.terms:
        assert np.array_equal(a.terms[k], b.terms[k], equal_nan=True), k

    def untimed(m):  # type: ignore[no-untyped-def]
        m = {k: v for k, v in m.items() if k != "wall_s"}
        if m.get("gp"):
            m["gp"] = {k: v for k, v in m["gp"].items() if not k.endswith("time_s")}
        return m
    assert repr(untimed(a.metrics)) == repr(untimed(b.metrics))


@pytest.fixture(scope="module")
def abc():  # type: ignore[no-untyped-def]
    return run_cases("abc", parallel=True)


def test_offloaded_case_equals_this_process(abc) -> None:  # type: ignore[no-untyped-def]
    """Case c ran in the forked worker; simulated here it is the same to the last bit."""
    assert list(abc) == ["a", "b", "c"]
    _same(abc["c"], simulate(abc["a"].plant, "c", law=PAPER_LAW))
    assert abc["c"].plant is abc["a"].plant  # the parent's plant is attached


def test_the_worker_delivers_its_cases(monkeypatch) -> None:  # type: ignore[no-untyped-def]
    """The GP cases come from the worker, not from a silent second run here (a result that
    cannot be pickled back made every run fall back once)."""
    real = reproduce.simulate
    here: list[str] = []

    def counted(plant, case, **kwargs):  # type: ignore[no-untyped-def]
        here.append(case)  # the forked worker appends to its own copy
        return real(plant, case, **kwargs)
    monkeypatch.setattr(reproduce, "simulate", counted)
    waited: list[list[str]] = []
    out = run_cases("abde", parallel=True, while_waiting=lambda: waited.append(list(here)))
    assert here == ["a", "b"] and list(out) == ["a", "b", "d", "e"]
    assert waited == [["a", "b"]]  # once, after this process's own cases
    assert out["e"].reference is out["a"].reference and out["e"].plant is out["a"].plant


@pytest.mark.parametrize(("cases", "offloaded"), [("abcde", "de"), ("abc", "c"), ("ab", ""), ("de", ""),
                                                  ("ade", "e"), ("eab", "b")])
def test_the_worker_takes_the_gp_cases(cases: str, offloaded: str) -> None:
    """The refits make the GP cases the longest: they go to the worker, the first case and
    at least one more stay here; without a GP case the last one goes."""
    assert reproduce._offloaded_cases(cases) == offloaded


def test_offload_falls_back_when_fork_fails(abc, monkeypatch) -> None:  # type: ignore[no-untyped-def]
    def no_fork(*args, **kwargs):  # type: ignore[no-untyped-def]
        raise OSError("fork: resource temporarily unavailable")
    monkeypatch.setattr(reproduce, "ProcessPoolExecutor", no_fork)
    seen: list[str] = []
    again = run_cases("abc", parallel=True, progress=lambda c, r: seen.append(c))
    assert seen == ["a", "b", "c"]
    for c in "abc":
        _same(again[c], abc[c])


def test_panels_fall_back_when_fork_fails(abc, monkeypatch, tmp_path) -> None:  # type: ignore[no-untyped-def]
    """No process can be forked: every panel is drawn here, byte-identical to workers=1."""
    one = {"a": abc["a"], "b": abc["b"]}
    serial = figure3.plot_figure3(one, tmp_path / "serial", workers=1)

    def no_fork(*args, **kwargs):  # type: ignore[no-untyped-def]
        raise OSError("fork: resource temporarily unavailable")
    monkeypatch.setattr(figure3, "ProcessPoolExecutor", no_fork)
    fallback = figure3.plot_figure3(one, tmp_path / "fallback", workers=2)
    assert [p.name for p in fallback] == [p.name for p in serial] and len(serial) == 4  # (b), (c): no e, d
    for a, b in zip(serial, fallback):
        assert a.read_bytes() == b.read_bytes(), a.name


def test_error_in_the_worker_is_raised_here() -> None:
    """The offloaded case fails in the worker; it is run again here and raises its own
    ClgpError (not a pickling or pool error)."""
    with pytest.raises(ClgpError, match="case") as info:
        run_cases("abz", parallel=True)
    assert info.value.field == "case"


@settings(max_examples=60, deadline=None)
@given(k=st.integers(1, 5000), buckets=st.integers(1, 600), seed=st.integers(0, 2**32 - 1))
def test_envelope_keeps_every_buckets_extremes(k: int, buckets: int, seed: int) -> None:
    """A time-ordered subsequence that keeps, per run of samples, its minimum and maximum
    (so each pixel column spans the same range), and everything when short."""
    rng = np.random.default_rng(seed)
    t = np.arange(k) * 1e-3
    y = np.cumsum(rng.standard_normal(k))
    te, ye = plotting.envelope(t, y, buckets)
    if k <= 2 * buckets:
        assert te is t and ye is y
        return
    idx = np.searchsorted(t, te)
    assert np.all(np.diff(idx) > 0) and np.array_equal(t[idx], te) and np.array_equal(y[idx], ye)
    assert len(ye) <= 2 * buckets + k % buckets  # two per bucket plus the remainder
    run = k // buckets
    for b in range(buckets):
        seg = slice(b * run, (b + 1) * run)
        inside = (idx >= b * run) & (idx < (b + 1) * run)
        assert ye[inside].min() == y[seg].min() and ye[inside].max() == y[seg].max()
    assert np.array_equal(idx[idx >= run * buckets], np.arange(run * buckets, k))
