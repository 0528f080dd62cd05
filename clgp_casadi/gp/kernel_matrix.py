"""The squared-exponential kernel matrices in numpy, executed from the one CasADi kernel.

Every kernel value of the Python GP -- training matrix, hyperparameter gradient, prediction
cross-covariances -- comes from *executing the CasADi SX algorithm* of
:func:`clgp_casadi.gp.kernel.se_kernel` and of its CasADi AD gradient on numpy arrays
(:func:`numpy_program`): one vectorized numpy call per CasADi instruction, over all point
pairs at once (:class:`PairKernel`). Only the pairwise scaled differences ``z`` are formed
in numpy; there is no second, hand-written kernel formula.
"""
from __future__ import annotations

from collections.abc import Callable, Sequence
from functools import lru_cache
from typing import Any

import casadi as ca
import numpy as np

from clgp_casadi.gp.kernel import se_kernel

_BINARY: dict[int, Callable[[Any, Any], Any]] = {
    ca.OP_ADD: np.add, ca.OP_SUB: np.subtract, ca.OP_MUL: np.multiply, ca.OP_DIV: np.divide,
}
_UNARY: dict[int, Callable[[Any], Any]] = {
    ca.OP_ASSIGN: lambda a: a, ca.OP_NEG: np.negative, ca.OP_TWICE: lambda a: 2.0 * a,
    ca.OP_SQ: np.square, ca.OP_EXP: np.exp, ca.OP_SQRT: np.sqrt, ca.OP_LOG: np.log,
    ca.OP_INV: np.reciprocal,
}


def numpy_program(f: ca.Function) -> Callable[[list[Any]], list[list[Any]]]:
    """Replay the SX algorithm of ``f`` on numpy arrays (elementwise over a batch).

    ``run(inputs)`` takes, per input of ``f``, a sequence indexed by nonzero whose items are
    floats or equally shaped arrays, and returns per output the list of its nonzeros. Each
    CasADi instruction (``@2 = exp(@1)``, ...) becomes one numpy call on whole arrays.

    Parameters
    ----------
    f : casadi.Function
        An SX Function whose instructions are constants, inputs, outputs and the binary
        (add, sub, mul, div) and unary (assign, neg, twice, sq, exp, sqrt, log, inv)
        operations of the replay table.

    Returns
    -------
    callable
        ``run(inputs: list) -> list[list]``: per output of ``f``, the list of its nonzeros
        evaluated on ``inputs``.

    Raises
    ------
    ValueError
        If ``f`` uses a CasADi operation that has no numpy counterpart in the replay table.
    """
    # (kind, constant or numpy function, instruction inputs, instruction outputs)
    program: list[tuple[int, Any, Sequence[int], Sequence[int]]] = []
    for i in range(f.n_instructions()):
        op, ins, out = f.instruction_id(i), f.instruction_input(i), f.instruction_output(i)
        if op == ca.OP_CONST:
            program.append((0, f.instruction_constant(i), (), out))
        elif op in (ca.OP_INPUT, ca.OP_OUTPUT):
            program.append((1 if op == ca.OP_INPUT else 2, None, ins, out))
        elif op in _BINARY:
            program.append((3, _BINARY[op], ins, out))
        elif op in _UNARY:
            program.append((4, _UNARY[op], ins, out))
        else:  # the SE kernel and its gradient use only the operations above
            raise ValueError(f"numpy_program: CasADi operation {op} in {f.name()} has no numpy "
                             f"counterpart in the replay table; add it to _BINARY or _UNARY")
    sizes = [f.nnz_out(j) for j in range(f.n_out())]

    def run(inputs: list[Any]) -> list[list[Any]]:
        w: dict[int, Any] = {}
        outputs: list[list[Any]] = [[None] * s for s in sizes]
        for kind, fn, ins, out in program:
            if kind == 3:
                w[out[0]] = fn(w[ins[0]], w[ins[1]])
            elif kind == 4:
                w[out[0]] = fn(w[ins[0]])
            elif kind == 1:
                w[out[0]] = inputs[ins[0]][ins[1]]
            elif kind == 2:
                outputs[out[0]][out[1]] = w[ins[0]]
            else:
                w[out[0]] = fn
        return outputs

    return run


class PairKernel:
    """``k = se_kernel(z, 0, 1, exp(log_sf2))`` and ``dk/d[z, log_sf2]`` over many pairs.

    ``z`` holds the scaled differences ``(x - x') / ell`` (n x P). The hyperparameter
    gradient follows by the chain rule through that scaling:
    ``dk/dlog ell_i = -z_i dk/dz_i``, ``dk/dlog sf2`` is CasADi's.
    """

    def __init__(self, n: int) -> None:
        z, log_sf2 = ca.SX.sym("z", n), ca.SX.sym("log_sf2")
        k = se_kernel(z, ca.SX.zeros(n), ca.SX.ones(n), ca.exp(log_sf2))
        grad = ca.gradient(k, ca.vertcat(z, log_sf2))
        self.n = n
        self._value = numpy_program(ca.Function("k", [z, log_sf2], [k]))
        self._value_grad = numpy_program(ca.Function("k_grad", [z, log_sf2], [k, grad]))

    def value(self, Z: np.ndarray, log_sf2: float) -> np.ndarray:
        """k = exp(log_sf2) exp(-1/2 ||z_p||^2) for each column z_p of ``Z``.

        Parameters
        ----------
        Z : numpy.ndarray
            Scaled differences (x - x') / ell, n x P.
        log_sf2 : float
            log of the signal variance.

        Returns
        -------
        numpy.ndarray
            k, length P.
        """
        (k,), = self._value([list(Z), [float(log_sf2)]])
        return np.broadcast_to(k, Z.shape[1:]).astype(float)

    def value_grad(self, Z: np.ndarray, log_sf2: float
                   ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """k, dk/dz and dk/dlog sf2 for each column z_p of ``Z`` (CasADi's gradient).

        Parameters
        ----------
        Z : numpy.ndarray
            Scaled differences (x - x') / ell, n x P.
        log_sf2 : float
            log of the signal variance.

        Returns
        -------
        tuple of numpy.ndarray
            k (P,), dk/dz (n x P) and dk/dlog sf2 (P,).
        """
        (k,), grad = self._value_grad([list(Z), [float(log_sf2)]])
        shape = Z.shape[1:]
        dz = np.empty(Z.shape)
        for i in range(self.n):
            dz[i] = grad[i]
        return (np.broadcast_to(k, shape).astype(float), dz,
                np.broadcast_to(grad[self.n], shape))


@lru_cache(maxsize=32)
def pair_kernel(n: int) -> PairKernel:
    """The :class:`PairKernel` of input dimension n, built once per process and n.

    Parameters
    ----------
    n : int
        Input dimension.

    Returns
    -------
    PairKernel
        ``k = sf2 exp(-1/2 ||z||^2)`` and its gradient over many pairs.
    """
    return PairKernel(n)


def se_kernel_matrix(X1: np.ndarray, X2: np.ndarray, ell: np.ndarray, sf2: float) -> np.ndarray:
    """Cross-covariance ``K[a, b] = k(X1[a], X2[b])`` (M x N) from the CasADi kernel.

    ``k(x, x') = sf2 exp(-1/2 sum_i (x_i - x'_i)^2 / ell_i^2)``; ``X1`` is M x n, ``X2`` N x n.

    Parameters
    ----------
    X1 : ndarray
        First points, M x n (a 1-D array is one point).
    X2 : ndarray
        Second points, N x n (a 1-D array is one point).
    ell : ndarray
        Length scales ell_i, shape (n,) (or one value broadcast to all inputs).
    sf2 : float
        Signal variance sf2 > 0.

    Returns
    -------
    ndarray
        K, shape (M, N).
    """
    X1, X2 = np.atleast_2d(X1), np.atleast_2d(X2)
    ell = np.asarray(ell, dtype=float).reshape(-1, 1)
    Z = (X1[:, None, :] - X2[None, :, :]).reshape(-1, X1.shape[1]).T / ell
    k = pair_kernel(X1.shape[1]).value(Z, float(np.log(sf2)))
    return k.reshape(X1.shape[0], X2.shape[0])


def se_kernel_diag(X: np.ndarray, sf2: float) -> np.ndarray:
    """Prior variances ``k(x, x)`` (= sf2) for the rows of ``X``, from the CasADi kernel.

    Parameters
    ----------
    X : ndarray
        Points, M x n (a 1-D array is one point).
    sf2 : float
        Signal variance sf2 > 0.

    Returns
    -------
    ndarray
        ``k(x_a, x_a)`` for every row, shape (M,).
    """
    X = np.atleast_2d(X)
    return pair_kernel(X.shape[1]).value(np.zeros((X.shape[1], X.shape[0])),
                                          float(np.log(sf2)))
