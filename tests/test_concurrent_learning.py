"""History stack: recording rule, lambda_min maximization, rank reporting."""
from __future__ import annotations

import numpy as np
import pytest
from oracles.stack import HistoryStack

from clgp_casadi import ClgpError, StackSettings


def test_fill_then_replace_increases_lambda_min() -> None:
    rng = np.random.default_rng(0)
    st = HistoryStack(3, StackSettings(capacity=5, eps_rec=0.0))
    for _ in range(5):
        st.consider(rng.normal(size=3), 0.0)
    assert st.size == 5
    lam = [st.lambda_min()]
    for _ in range(200):
        st.consider(rng.normal(size=3), 0.0)
        lam.append(st.lambda_min())
    assert all(b >= a - 1e-12 for a, b in zip(lam, lam[1:]))  # never decreases once full
    assert lam[-1] > lam[0]
    Z = st.Z[: st.size]
    np.testing.assert_allclose(st.ZtZ, Z.T @ Z, rtol=1e-12)


def test_best_replacement_is_exhaustive_optimum() -> None:
    rng = np.random.default_rng(1)
    st = HistoryStack(2, StackSettings(capacity=4, eps_rec=0.0))
    for _ in range(4):
        st.consider(rng.normal(size=2), 0.0)
    phi = rng.normal(size=2) * 3
    Z0 = st.Z.copy()
    brute = []
    for j in range(4):
        Z = Z0.copy()
        Z[j] = phi
        brute.append(np.linalg.eigvalsh(Z.T @ Z)[0])
    changed = st.consider(phi, 0.0)
    if max(brute) > np.linalg.eigvalsh(Z0.T @ Z0)[0]:
        assert changed and st.lambda_min() == pytest.approx(max(brute), rel=1e-12)
    else:
        assert not changed


def test_novelty_threshold_and_rank() -> None:
    st = HistoryStack(2, StackSettings(capacity=10, eps_rec=0.1))
    assert st.consider(np.array([1.0, 0.0]), 1.0)
    assert not st.consider(np.array([1.01, 0.0]), 1.0)  # 1e-4 / 1.01 < 0.1
    assert st.rank() == 1 and st.lambda_min() == 0.0 and st.time_constant(3.0) == float("inf")
    assert st.consider(np.array([0.0, 1.0]), 1.0)
    assert st.rank() == 2
    assert st.time_constant(3.0) == pytest.approx(1 / (3.0 * st.lambda_min()))


def test_stack_settings_errors() -> None:
    with pytest.raises(ClgpError, match="capacity"):
        StackSettings(capacity=0)
    with pytest.raises(ClgpError, match="eps_rec"):
        StackSettings(eps_rec=-1.0)


def test_replacement_pretest_matches_brute_force() -> None:
    """The Schur-complement pre-test only skips candidates that cannot raise lambda_min."""
    rng = np.random.default_rng(7)
    for m in (1, 3, 6):
        st = HistoryStack(m, StackSettings(capacity=8, eps_rec=0.0))
        for _ in range(8):
            st.consider(rng.normal(size=m), 0.0)
        for _ in range(300):
            phi = rng.normal(size=m) * rng.uniform(0.1, 3.0)
            Z0 = st.Z.copy()
            lam0 = np.linalg.eigvalsh(Z0.T @ Z0)[0]
            brute = [np.linalg.eigvalsh(np.vstack([np.delete(Z0, j, 0), phi]).T
                                        @ np.vstack([np.delete(Z0, j, 0), phi]))[0] for j in range(8)]
            changed = st.consider(phi, 0.0)
            # rel. 1e-9: the two rank-one forms round differently near a tie
            assert changed == (max(brute) > lam0 * (1 + 1e-9)) or abs(max(brute) - lam0) < 1e-9 * lam0
            if changed:
                assert st.lambda_min() == pytest.approx(max(brute), rel=1e-9)
