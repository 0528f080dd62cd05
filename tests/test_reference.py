"""Reference derivatives by symbolic differentiation; smoothness check."""
from __future__ import annotations

import casadi as ca
import numpy as np
import pytest

from clgp_casadi import ClgpError, Reference


@pytest.mark.parametrize("n", [1, 2, 3, 4, 8])
def test_sinusoid_derivatives(n: int) -> None:
    ref = Reference.sinusoid(0.5, 1.3)
    t = 0.77
    x_ref, u_ref = ref.function(n)(t)
    exact = [0.5 * 1.3 ** j * np.sin(1.3 * t + j * np.pi / 2) for j in range(n + 1)]
    # symbolic derivatives are exact up to rounding of the trig evaluation
    np.testing.assert_allclose(np.asarray(x_ref).ravel(), exact[:n], atol=1e-14)
    assert float(u_ref) == pytest.approx(exact[n], abs=1e-13)


def test_not_differentiable_enough() -> None:
    t = ca.SX.sym("t")
    ref = Reference(ca.fabs(ca.sin(t)), t)
    with pytest.raises(ClgpError, match="not 2 times differentiable"):
        ref.function(2)
    # smooth references pass, and a callable works
    Reference(lambda s: ca.sin(s) + 0.1 * ca.cos(3 * s)).function(4)


def test_reference_errors() -> None:
    with pytest.raises(ClgpError, match="amplitude"):
        Reference.sinusoid(-1.0)
    with pytest.raises(ClgpError, match="t only"):
        Reference(ca.SX.sym("q"))


def test_derivatives_must_be_finite_at_the_start() -> None:
    """sqrt(t) is smooth for t > 0 but r'(0) = inf: x_ref(0) does not exist, so it is refused
    up front (it used to end as NaN in the first sample)."""
    with pytest.raises(ClgpError, match=r"order 1 is not finite at t = 0"):
        Reference.parse("t**0.5").derivatives(2)
    assert len(Reference.parse("t**2.5").derivatives(2)) == 3  # r, r', r'' finite at 0: accepted
