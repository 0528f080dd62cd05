"""The squared-exponential kernel and GP posterior mean, as CasADi expressions.

This is the single definition of the kernel: the hyperparameter fit, the online
window, the in-loop compensator and the generated C all evaluate it from here.

    k(x, x') = sf2 * exp(sum_i c_i (x_i - x'_i)^2),   c_i = -1/(2 ell_i^2)

(ARD: one length scale per input; isotropic = all ``ell_i`` equal.)  The GP
posterior mean over a window ``X`` (N x n) with weights ``alpha = (K + sn2 I)^-1 y`` is

    mu(x) = sf2 * sum_j alpha_j exp(sum_i c_i (x_i - X_ji)^2).

Written this way, the coefficients ``c_i`` are formed once per evaluation (n divisions,
not N n) and ``sf2`` multiplies the sum once (not each of the N terms): per window point
the mean costs n subtractions, squares, multiplications and additions and one ``exp`` --
what a hand-written C loop does.
"""
from __future__ import annotations

import casadi as ca


def kernel_coefficients(ell: ca.SX) -> ca.SX:
    """c_i = -1 / (2 ell_i^2), the exponent's coefficients of the SE kernel.

    Parameters
    ----------
    ell : SX
        Length scales ell_i, n x 1.

    Returns
    -------
    SX
        c, n x 1.
    """
    return -0.5 / (ell * ell)


def se_kernel(x: ca.SX, x2: ca.SX, ell: ca.SX, sf2: ca.SX) -> ca.SX:
    """k(x, x') = sf2 exp(sum_i c_i (x_i - x'_i)^2), c_i = -1/(2 ell_i^2), for column vectors.

    Parameters
    ----------
    x, x2 : SX
        Column vectors of n entries.
    ell : SX
        Length scales ell_i.
    sf2 : SX
        Signal variance.

    Returns
    -------
    SX
        The scalar k(x, x').
    """
    d = x - x2
    return sf2 * ca.exp(ca.dot(kernel_coefficients(ell), d * d))


def se_kernel_function(n: int) -> ca.Function:
    """``se_kernel(x[n], x2[n], ell[n], sf2) -> k`` as a CasADi Function.

    ``k(x, x') = sf2 exp(sum_i c_i (x_i - x'_i)^2)``, ``c_i = -1/(2 ell_i^2)``.

    Parameters
    ----------
    n : int
        Input dimension.

    Returns
    -------
    casadi.Function
        SX Function ``se_kernel`` with inputs ``x``, ``x2``, ``ell`` (n each) and ``sf2``
        and output ``k``.
    """
    x, x2, ell = ca.SX.sym("x", n), ca.SX.sym("x2", n), ca.SX.sym("ell", n)
    sf2 = ca.SX.sym("sf2")
    return ca.Function(
        "se_kernel", [x, x2, ell, sf2], [se_kernel(x, x2, ell, sf2)],
        ["x", "x2", "ell", "sf2"], ["k"],
    )


def gp_mean_expression(x: ca.SX, X: ca.SX, alpha: ca.SX, ell: ca.SX, sf2: ca.SX) -> ca.SX:
    """mu(x) = sf2 sum_j alpha_j exp(sum_i c_i (x_i - X_ji)^2), X given row-wise (N x n).

    Equal to ``sum_j alpha_j se_kernel(x, X_j, ell, sf2)``, with ``c`` formed once and
    ``sf2`` factored out of the sum.

    Parameters
    ----------
    x : SX
        The state, n x 1.
    X : SX
        The window inputs, N x n.
    alpha : SX
        (K + sn2 I)^-1 y, N x 1.
    ell, sf2 : SX
        Hyperparameters.

    Returns
    -------
    SX
        mu(x), the u_GP of the law.
    """
    N = X.shape[0]
    c = kernel_coefficients(ell)
    terms = []
    for j in range(N):
        d = x - X[j, :].T
        terms.append(alpha[j] * ca.exp(ca.dot(c, d * d)))
    return sf2 * ca.sum1(ca.vertcat(*terms))


def gp_mean_function(n: int, N: int, name: str = "gp_mean", *, transposed: bool = False) -> ca.Function:
    """``gp_mean(x[n], X[N x n], alpha[N], ell[n], sf2) -> mu`` with a fixed window size N.

    Window inputs and weights are Function inputs (not constants), so one generated
    function serves every refit and window update. With ``transposed`` the window input is
    ``Xt`` (n x N): its column-major storage is X row by row, the layout of the C runtime's
    window, so the runtime passes a block of its rows without a copy.

    Parameters
    ----------
    n, N : int
        State dimension and window size.
    name : str
        Function name.
    transposed : bool, optional
        Take the window as ``Xt`` (n x N) instead of ``X`` (N x n) (default False).

    Returns
    -------
    casadi.Function
    """
    if N < 1:
        raise ValueError("N must be >= 1")
    x, ell = ca.SX.sym("x", n), ca.SX.sym("ell", n)
    alpha, sf2 = ca.SX.sym("alpha", N), ca.SX.sym("sf2")
    Xin = ca.SX.sym("Xt", n, N) if transposed else ca.SX.sym("X", N, n)
    return ca.Function(
        name, [x, Xin, alpha, ell, sf2], [gp_mean_expression(x, Xin.T if transposed else Xin, alpha, ell, sf2)],
        ["x", "Xt" if transposed else "X", "alpha", "ell", "sf2"], ["mu"],
    )
