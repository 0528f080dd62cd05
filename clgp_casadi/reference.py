"""The reference output r(t) and its derivatives, by symbolic differentiation.

    x_ref = [r, r', ..., r^(n-1)],      u_ref = r^(n)
"""
from __future__ import annotations

import ast
import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import Union

import casadi as ca
import numpy as np

from clgp_casadi.errors import ClgpError, positive_scalar
from clgp_casadi.free_reference import FreeReference

# Operations whose derivative CasADi returns without the Dirac / jump terms: a reference
# built from them is not differentiable there, so it may not appear below order n.
__all__ = ["CHANNEL_OMEGAS", "CHECK_CHUNK", "FreeReference", "Reference", "ReferenceSpec", "as_reference",
           "default_reference"]
_NONSMOOTH_OPS = {
    getattr(ca, name): name.removeprefix("OP_").lower()
    for name in ("OP_FABS", "OP_SIGN", "OP_FLOOR", "OP_CEIL", "OP_FMIN", "OP_FMAX", "OP_FMOD",
                 "OP_IF_ELSE_ZERO", "OP_LT", "OP_LE", "OP_EQ", "OP_NE", "OP_NOT", "OP_AND", "OP_OR",
                 "OP_COPYSIGN", "OP_REMAINDER")
    if hasattr(ca, name)
}


#: Samples per evaluation of :meth:`Reference.check_over` (bounds its memory: (n + 1) x 65536 doubles).
CHECK_CHUNK = 65536


def _nonsmooth_ops(expr: ca.SX, t: ca.SX) -> list[str]:
    f = ca.Function("probe", [t], [expr])
    return sorted({_NONSMOOTH_OPS[f.instruction_id(k)] for k in range(f.n_instructions())
                   if f.instruction_id(k) in _NONSMOOTH_OPS})


@dataclass(frozen=True)
class Reference:
    """A reference output r(t), a CasADi SX expression in the scalar symbol ``t``.

    ``Reference.sinusoid(A, omega)`` gives the paper's r(t) = A sin(omega t).  For a
    multi-input plant ``expr`` is a column, one r_i(t) per channel (``parse`` of formulas
    separated by ``;``); :meth:`targets` gives the channels' x_ref and u_ref.
    """

    expr: ca.SX
    t: ca.SX = field(default_factory=lambda: ca.SX.sym("t"))
    label: str = "custom"

    def __post_init__(self) -> None:
        expr = self.expr
        if callable(expr):
            expr = expr(self.t)
        try:
            expr = ca.SX(expr)
        except (NotImplementedError, TypeError, RuntimeError):
            raise ClgpError("reference", f"must be a CasADi expression in t, got {self.expr!r}") from None
        if not expr.is_column() or expr.is_empty():
            raise ClgpError("reference", f"must be scalar (or one entry per channel), got shape {expr.shape}")
        free = [s.name() for s in ca.symvar(expr) if not ca.is_equal(s, self.t)]
        if free:
            raise ClgpError("reference", f"may depend on t only, found symbols {free}")
        object.__setattr__(self, "expr", expr)

    @classmethod
    def sinusoid(cls, amplitude: float = 0.5, omega: float = 1.0) -> Reference:
        """r(t) = amplitude * sin(omega t).

        Parameters
        ----------
        amplitude, omega : float
            A > 0 and omega > 0 (rad/s); the paper's 0.5 and 1.

        Returns
        -------
        Reference

        Raises
        ------
        ClgpError
            A non-positive or non-finite amplitude or omega.
        """
        a = positive_scalar("amplitude", amplitude)
        w = positive_scalar("omega", omega)
        t = ca.SX.sym("t")
        return cls(a * ca.sin(w * t), t, label=f"{a:g}*sin(t)" if w == 1.0 else f"{a:g}*sin({w:g}*t)")

    @classmethod
    def parse(cls, text: str) -> Reference:
        """r(t) from a formula in t, e.g. ``"0.5*sin(t) + 0.2*sin(3.1*t)"``, parsed safely.

        :func:`clgp_casadi.expression.parse_expression`: a whitelist, never ``eval``.

        Parameters
        ----------
        text : str
            The formula; its label is the text with whitespace runs collapsed.  Formulas
            separated by ``;`` give one r_i(t) per channel of a multi-input plant.

        Returns
        -------
        Reference
            r(t) as an SX expression of its own symbol ``t``.

        Raises
        ------
        ClgpError
            ``reference``, for a formula :func:`~clgp_casadi.expression.parse_expression` rejects,
            one that is not finite at t = 0, or one written in t that is identically 0 in double
            precision (``sin(t)*1e-300*1e-300``).
        """
        from clgp_casadi.expression import parse_expression

        t = ca.SX.sym("t")
        if ";" in text:  # one formula per channel
            parts = [cls.parse(part) for part in text.split(";")]
            expr = ca.vertcat(*[ca.substitute(r.expr, r.t, t) for r in parts])
            return cls(expr, t, label="; ".join(r.label for r in parts))
        ref = cls(parse_expression(text, t), t, label=" ".join(text.split()))
        if ref.expr.is_zero() and "t" in {n.id for n in ast.walk(ast.parse(text.strip(), mode="eval"))
                                          if isinstance(n, ast.Name)}:
            raise ClgpError("reference", f"{text!r} is written in t but is identically 0 in double precision (a "
                            "factor underflows, or its terms cancel); write 0 if a zero reference is meant")
        r0 = float(ca.Function("r0", [t], [ref.expr])(0.0))
        if not math.isfinite(r0):
            raise ClgpError("reference", f"is not finite at t = 0 (r(0) = {r0}): {text!r}")
        return ref

    def derivatives(self, n: int) -> list[ca.SX]:
        """[r, r', ..., r^(n)]; raises if some r^(j), j < n, is not differentiable.

        Parameters
        ----------
        n : int
            The plant order.

        Returns
        -------
        list of SX
            n + 1 expressions in ``t``, by symbolic differentiation.

        Raises
        ------
        ClgpError
            A derivative below order n uses a non-smooth operation (fabs, sign, ...), or some
            r^(j)(0), j <= n, is not finite (runs start at t = 0: x_ref(0) and u_ref(0) must exist).
        """
        out = [self.expr]
        for j in range(n):
            bad = _nonsmooth_ops(out[-1], self.t)
            if bad:
                raise ClgpError(
                    "reference",
                    f"is not {n} times differentiable: its derivative of order {j} uses {', '.join(bad)}",
                )
            out.append(ca.jacobian(out[-1], self.t))
        at_zero = np.asarray(ca.Function("ref_at_0", [self.t], [ca.vertcat(*out)])(0.0), dtype=float).ravel()
        if not np.all(np.isfinite(at_zero)):
            j = int(np.argmax(~np.isfinite(at_zero)))
            raise ClgpError("reference", f"its derivative of order {j} is not finite at t = 0 "
                            f"(r^({j})(0) = {at_zero[j]}); runs start at t = 0")
        return out

    @property
    def channels(self) -> int:
        """The number of channels (entries of ``expr``)."""
        return int(self.expr.numel())

    def channel(self, i: int) -> Reference:
        """Channel i's r_i(t), a one-channel Reference on the same ``t``.

        Parameters
        ----------
        i : int
            The channel (0-based).

        Returns
        -------
        Reference
            ``expr[i]``, labelled with its own formula where the label has one per channel.
        """
        labels = self.label.split("; ")
        return Reference(self.expr[i], self.t, labels[i] if len(labels) == self.channels else self.label)

    def _orders(self, order: int | Sequence[int]) -> tuple[int, ...]:
        orders = tuple(int(v) for v in order) if isinstance(order, (tuple, list)) else (int(order),)  # type: ignore[arg-type]
        if len(orders) != self.channels:
            raise ClgpError("reference", f"needs one formula per channel ({len(orders)}, separated by ';'), got "
                            f"{self.channels}: {self.label!r}")
        return orders

    def _by_channel(self, orders: Sequence[int]) -> list[list[ca.SX]]:
        """Channel i's [r_i, .., r_i^(n_i)] for each channel (:meth:`derivatives` of its formula)."""
        orders = self._orders(tuple(orders))
        if len(orders) == 1:
            return [self.derivatives(orders[0])]
        return [self.channel(i).derivatives(ni) for i, ni in enumerate(orders)]

    def targets(self, orders: Sequence[int]) -> tuple[ca.SX, ca.SX]:
        """``(x_ref, u_ref)``: per channel [r_i .. r_i^(n_i - 1)] stacked, and the r_i^(n_i) (for one
        channel ``[r .. r^(n-1)]`` and ``r^(n)``); ``stacked`` is the same numbers channel after channel.

        Parameters
        ----------
        orders : sequence of int
            The channels' orders.

        Returns
        -------
        x_ref, u_ref : SX
            n and channels entries.

        Raises
        ------
        ClgpError
            ``reference``: not one formula per channel, or as :meth:`derivatives`.
        """
        ders = self._by_channel(orders)
        if len(ders) == 1:
            return ca.vertcat(*ders[0][:-1]), ders[0][-1]
        return ca.vertcat(*[d for ch in ders for d in ch[:-1]]), ca.vertcat(*[ch[-1] for ch in ders])

    def stacked(self, orders: Sequence[int]) -> ca.SX:
        """``r_ref`` = per channel [r_i, r_i', .., r_i^(n_i)], channel after channel (n + channels
        entries; the runtime reference's layout), as :meth:`targets` raises.

        Parameters
        ----------
        orders : sequence of int
            The channels' orders.

        Returns
        -------
        SX
            For one channel ``[r, r', .., r^(n)]``.
        """
        return ca.vertcat(*[d for ch in self._by_channel(orders) for d in ch])

    def check_over(self, T: float, dt: float, order: int | Sequence[int]) -> None:
        """Raise unless r, r', ..., r^(order) are finite at every sample t_k = k dt of [0, T].

        A run evaluates x_ref = [r .. r^(n-1)] and u_ref = r^(n) at each t_k, k = 0 .. K,
        K = round(T / dt); all of them are computed at once by a CasADi ``map`` of the
        derivative Function over the grid (in chunks of :data:`CHECK_CHUNK` samples).  A
        reference that is 0 at every sample although it is not the constant 0 (a factor that
        underflows or overflows) is refused too.

        Parameters
        ----------
        T : float
            Duration of the run in s.
        dt : float
            Sample time in s.
        order : int or sequence of int
            The plant order n: r^(0..n) are checked (channel i's r_i^(0..n_i) with orders).

        Raises
        ------
        ClgpError
            ``reference``: a derivative that is not smooth enough (:meth:`derivatives`), the first
            sample time where some r^(j) is not finite (with j and the value), or a reference
            that is identically 0 on the grid without being the constant 0; ``T``/``dt`` for a
            non-positive or non-finite value.
        """
        T, dt = positive_scalar("T", T), positive_scalar("dt", dt)
        orders = self._orders(order)
        if len(orders) > 1:  # each channel's r_i up to its own order
            for i, ni in enumerate(orders):
                self.channel(i).check_over(T, dt, ni)
            return
        order = orders[0]
        ders = self.derivatives(order)
        K = int(round(T / dt))
        chunk = min(K + 1, CHECK_CHUNK)
        grid = ca.Function("reference_derivatives", [self.t], [ca.vertcat(*ders)]).map(chunk)
        nonzero = False
        for start in range(0, K + 1, chunk):
            tk = np.minimum(np.arange(start, start + chunk), K) * dt  # the last chunk repeats t_K
            vals = np.asarray(grid(tk.reshape(1, -1)), dtype=float)
            bad = ~np.isfinite(vals)
            if bad.any():
                col = int(np.argmax(bad.any(axis=0)))
                j = int(np.argmax(bad[:, col]))
                name = "r" if j == 0 else f"its derivative of order {j}"
                raise ClgpError("reference", f"{name} is not finite at t = {tk[col]:.6g} s (r^({j}) = {vals[j, col]}) "
                                f"of {self.label!r}; a run samples r .. r^({order}) at every t_k = k dt of "
                                f"[0, {T:g}] s")
            nonzero = nonzero or bool(np.any(vals[0] != 0))
        if not nonzero and not self.expr.is_zero():
            raise ClgpError("reference", f"{self.label!r} is 0 at every sample of [0, {T:g}] s but is not the "
                            "constant 0: a factor underflows or overflows (write 0 if a zero reference is meant)")

    def time_derivative(self, expr: ca.SX) -> ca.SX:
        """The partial derivative of ``expr`` in ``t`` (the reference's own time dependence).

        Parameters
        ----------
        expr : SX
            An expression of ``t`` and other, separately handled, symbols.

        Returns
        -------
        SX
            ``d expr / d t`` with every other symbol held fixed.
        """
        return ca.jacobian(expr, self.t)

    def function(self, n: int) -> ca.Function:
        """``reference(t) -> (x_ref[n], u_ref)``, x_ref = [r..r^(n-1)], u_ref = r^(n).

        Parameters
        ----------
        n : int
            The plant order.

        Returns
        -------
        casadi.Function
        """
        ders = self.derivatives(n)
        return ca.Function("reference", [self.t], [ca.vertcat(*ders[:n]), ders[n]], ["t"], ["x_ref", "u_ref"])


ReferenceSpec = Union[Reference, str, Callable[[ca.SX], ca.SX], None]


#: The default reference of channel i (0-based) of a multi-input plant: 0.5 sin(omega_i t) with
#: these frequencies (rad/s), distinct so that the channels excite different directions of phi.
CHANNEL_OMEGAS = (1.0, 1.3, 1.7, 2.1, 2.6, 3.1)


def default_reference(channels: int = 1, amplitude: float = 0.5, omega: float = 1.0) -> Reference:
    """The paper's r(t) = A sin(omega t), or per channel A sin(omega omega_i t), omega_i of :data:`CHANNEL_OMEGAS`.

    Parameters
    ----------
    channels : int, optional
        The plant's channels (default 1).
    amplitude, omega : float, optional
        A and omega (the paper's 0.5 and 1 rad/s).

    Returns
    -------
    Reference
        One formula per channel.

    Raises
    ------
    ClgpError
        ``reference``: more channels than :data:`CHANNEL_OMEGAS` has frequencies (give one).
    """
    if channels == 1:
        return Reference.sinusoid(amplitude, omega)
    a, w = positive_scalar("amplitude", amplitude), positive_scalar("omega", omega)
    if channels > len(CHANNEL_OMEGAS):
        raise ClgpError("reference", f"has no default for {channels} channels; give one formula per channel")
    return Reference.parse("; ".join(f"{a:g}*sin({w * wi:g}*t)" if w * wi != 1.0 else f"{a:g}*sin(t)"
                                     for wi in CHANNEL_OMEGAS[:channels]))


def as_reference(spec: ReferenceSpec, channels: int = 1) -> Reference:
    """Default reference (0.5 sin t), a :class:`Reference`, a formula in t (:meth:`Reference.parse`)
    or a callable t -> expression.

    Parameters
    ----------
    spec : Reference, str, callable or None
        As above (None: :func:`default_reference` of ``channels``).
    channels : int, optional
        The plant's channels (default 1).

    Returns
    -------
    Reference

    Raises
    ------
    ClgpError
        A formula or expression that is not a scalar expression in t.
    """
    if spec is None:
        return default_reference(channels)
    if isinstance(spec, Reference):
        return spec
    if isinstance(spec, str):
        return Reference.parse(spec)
    return Reference(spec)  # type: ignore[arg-type]
