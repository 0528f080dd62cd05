"""The GP disturbance compensator ``u_GP = mu(x)`` in three interchangeable forms.

``mu(x) = sum_j alpha_j k(x, X_j)`` is the GP posterior mean over a window (docs/theory.md
section 5); the control law subtracts it (``u = ... - u_GP``). Each form is a
:class:`Compensator`: calling it on a CasADi symbol (or numbers) gives ``u_GP`` and
``function()`` gives the CasADi Function ``x[n] -> u_gp``. All three give the same numbers:

1. :class:`CasadiMeanCompensator` -- the pure CasADi expression
   :func:`clgp_casadi.gp.kernel.gp_mean_function` with the window as constant inputs
   (differentiable, code-generable; the reference for the other two).
2. :class:`CallbackCompensator` -- a :class:`PredictorCallback` (``ca.Callback``) around
   any Python object with ``predict(X)``, e.g. our :class:`GaussianProcess` or a
   scikit-learn regressor: for prototyping, no derivatives unless finite differences are
   enabled in ``opts``.
3. :class:`ExternalCompensator` -- ``gp_mean_function(n, N)`` compiled to a shared library
   (:func:`clgp_casadi.jit.build_library`) and loaded with ``ca.external``. The window
   stays a Function input, so one library serves every refit of the same size.
"""
from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path
from typing import Any, Protocol, runtime_checkable

import casadi as ca
import numpy as np

from clgp_casadi.errors import ClgpError
from clgp_casadi.gp.fit_settings import GPMeanParameters
from clgp_casadi.gp.kernel import gp_mean_function
from clgp_casadi.jit import build_library, load_external


@runtime_checkable
class Compensator(Protocol):
    """A disturbance compensator: ``u_gp = comp(x)`` and ``comp.function(): x[n] -> u_gp``."""

    n: int

    def __call__(self, x: Any) -> Any:
        """``u_GP = mu(x)`` for a CasADi symbol or a numeric state."""
        ...

    def function(self) -> ca.Function:
        """The CasADi Function ``x[n] -> u_gp``."""
        ...


def _checked(params: GPMeanParameters | tuple) -> GPMeanParameters:
    """Validate ``(X, alpha, ell, sf2)`` (any 4-sequence) and return it as arrays."""
    X, alpha, ell, sf2 = params
    X = np.atleast_2d(np.asarray(X, dtype=float))
    alpha = np.asarray(alpha, dtype=float).reshape(-1)
    ell = np.asarray(ell, dtype=float).reshape(-1)
    if alpha.size != X.shape[0]:
        raise ClgpError("alpha", f"must have {X.shape[0]} entries (rows of X), got {alpha.size}")
    if ell.size != X.shape[1]:
        raise ClgpError("ell", f"must have {X.shape[1]} entries (columns of X), got {ell.size}")
    for name, arr in (("X", X), ("alpha", alpha), ("ell", ell), ("sf2", sf2)):
        if not np.all(np.isfinite(arr)):
            raise ClgpError(name, "must be finite")
    return GPMeanParameters(X, alpha, ell, float(sf2))


def _bind(mean: ca.Function, params: GPMeanParameters, name: str) -> ca.Function:
    """``x -> mean(x, X, alpha, ell, sf2)`` with the parameters as constants."""
    x = ca.MX.sym("x", params.X.shape[1])
    return ca.Function(name, [x], [mean(x, *params)], ["x"], ["u_gp"])


class _Bound:
    """Shared call/function plumbing of the forms that bind a window to a mean Function."""

    n: int
    _function: ca.Function

    def __call__(self, x: Any) -> Any:
        """``u_GP = mu(x)``; a CasADi expression for symbolic ``x``, a DM for numbers."""
        return self._function(x)

    def function(self) -> ca.Function:
        """The CasADi Function ``x[n] -> u_gp``."""
        return self._function


class CasadiMeanCompensator(_Bound):
    """Form 1: ``u_GP = gp_mean_function(n, N)(x, X, alpha, ell, sf2)``, pure CasADi."""

    def __init__(self, params: GPMeanParameters, name: str = "u_gp") -> None:
        self.params = _checked(params)
        self.n = self.params.X.shape[1]
        mean = gp_mean_function(self.n, self.params.X.shape[0], f"{name}_mean")
        self._function = _bind(mean, self.params, name)


class PredictorCallback(ca.Callback):
    """``ca.Callback`` ``x[n] -> predictor.predict(x.reshape(1, n))[0]``.

    The callback holds a reference to ``predictor``; the caller must keep this callback
    alive as long as any Function built from it is used (CasADi does not own Python
    objects). :class:`CallbackCompensator` does that.
    """

    def __init__(self, name: str, predictor: Any, n: int, opts: dict | None = None) -> None:
        if not callable(getattr(predictor, "predict", None)):
            raise ClgpError("predictor", "must have a predict(X) method")
        ca.Callback.__init__(self)
        self.predictor, self.n = predictor, int(n)
        self.construct(name, dict(opts or {}))

    def get_n_in(self) -> int:
        """One input, x (CasADi ``Callback`` interface)."""
        return 1

    def get_n_out(self) -> int:
        """One output, u_GP = mu(x) (CasADi ``Callback`` interface)."""
        return 1

    def get_name_in(self, i: int) -> str:
        """Name of input ``i`` (CasADi ``Callback`` interface).

        Parameters
        ----------
        i : int
            Input index (the callback has one input).

        Returns
        -------
        str
            ``"x"``.
        """
        return "x"

    def get_name_out(self, i: int) -> str:
        """Name of output ``i`` (CasADi ``Callback`` interface).

        Parameters
        ----------
        i : int
            Output index (the callback has one output).

        Returns
        -------
        str
            ``"u_gp"``.
        """
        return "u_gp"

    def get_sparsity_in(self, i: int) -> ca.Sparsity:
        """Sparsity of input ``i`` (CasADi ``Callback`` interface).

        Parameters
        ----------
        i : int
            Input index.

        Returns
        -------
        casadi.Sparsity
            Dense n x 1.
        """
        return ca.Sparsity.dense(self.n, 1)

    def get_sparsity_out(self, i: int) -> ca.Sparsity:
        """Sparsity of output ``i`` (CasADi ``Callback`` interface).

        Parameters
        ----------
        i : int
            Output index.

        Returns
        -------
        casadi.Sparsity
            Dense 1 x 1.
        """
        return ca.Sparsity.dense(1, 1)

    def eval(self, arg: Sequence[ca.DM]) -> list[ca.DM]:
        """Evaluate ``u_GP = predictor.predict(x.reshape(1, n))[0]`` (CasADi ``Callback`` interface).

        Parameters
        ----------
        arg : sequence of casadi.DM
            One input, x (n x 1).

        Returns
        -------
        list of casadi.DM
            One output, the scalar u_GP.
        """
        x = np.asarray(arg[0], dtype=float).reshape(1, self.n)
        return [ca.DM(float(np.asarray(self.predictor.predict(x)).reshape(-1)[0]))]


class CallbackCompensator(_Bound):
    """Form 2: ``u_GP = predictor.predict(x)`` through a :class:`PredictorCallback`."""

    def __init__(self, predictor: Any, n: int, name: str = "u_gp",
                 opts: dict | None = None) -> None:
        if int(n) != n or n < 1:
            raise ClgpError("n", f"must be an integer >= 1, got {n!r}")
        self.n = int(n)
        self._callback = PredictorCallback(name, predictor, self.n, opts)  # keep it alive
        self._function = self._callback


class ExternalCompensator(_Bound):
    """Form 3: ``gp_mean_function(n, N)`` compiled with gcc and loaded by ``ca.external``.

    Builds ``directory/{name}_{hash}.so`` (reused while the generated C is unchanged) and
    binds ``params`` as constant inputs of the loaded Function.
    """

    def __init__(self, params: GPMeanParameters, directory: Path, name: str = "u_gp",
                 *, compiler: str = "gcc") -> None:
        self.params = _checked(params)
        self.n = self.params.X.shape[1]
        N = self.params.X.shape[0]
        fname = f"{name}_mean_n{self.n}_N{N}"
        self.library = build_library([gp_mean_function(self.n, N, fname)], fname,
                                     Path(directory), compiler=compiler)
        self._function = _bind(load_external(fname, self.library), self.params, name)


def compensator_function(compensator: Compensator | ca.Function, n: int, channels: int = 1) -> ca.Function:
    """The ``x[n] -> u_gp`` Function of a compensator for the u_GP slot (one u_GP per channel).

    Parameters
    ----------
    compensator : Compensator or casadi.Function
        One of the three forms above (its ``function()``), or any Function with one
        input of n entries (the state) and one scalar output (u_GP).
    n : int
        The plant order.
    channels : int, optional
        The plant's channels (default 1): the output's length.

    Returns
    -------
    casadi.Function
        ``u_gp = compensator(x)``; the control law subtracts it (``u = ... - u_GP``).

    Raises
    ------
    ClgpError
        (field ``compensator``) for anything else, or the wrong input/output sizes.
    """
    if isinstance(compensator, ca.Function):
        f = compensator
    elif callable(getattr(compensator, "function", None)):
        f = compensator.function()
    else:
        raise ClgpError("compensator", "must be a Compensator or a casadi.Function x -> u_gp, "
                        f"got {type(compensator).__name__}")
    if not isinstance(f, ca.Function) or f.n_in() != 1 or f.n_out() != 1:
        raise ClgpError("compensator", "must be a Function with one input (x) and one output (u_gp)")
    if f.numel_in(0) != n or not f.sparsity_in(0).is_vector() or not f.sparsity_in(0).is_dense():
        raise ClgpError("compensator", f"input must be the dense state of {n} entries, got shape {f.size_in(0)}")
    if f.numel_out(0) != channels:
        what = "scalar" if channels == 1 else f"{channels} values (one u_GP per channel)"
        raise ClgpError("compensator", f"output must be {what}, got shape {f.size_out(0)}")
    return f
