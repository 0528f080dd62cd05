"""The reference at one instant with free derivative symbols, for verification over every reference.

:class:`FreeReference` stands for all references at once: its derivatives are symbols,
sampled by the verification, and its time derivative is the chain along xi_j' = xi_{j+1}.
"""
from __future__ import annotations

from collections.abc import Sequence

import casadi as ca
import numpy as np


class FreeReference:
    """The reference at one instant, its derivatives free symbols (for verification).

    ``xi = [r, r', ..., r^(n)]`` is an SX symbol of length n + 1; :meth:`derivatives`
    returns its entries and :meth:`time_derivative` applies the chain
    ``d/dt = d/dt|_xi + sum_{j<n} xi_{j+1} d/d xi_j``, exact for every expression of
    ``xi_0..xi_{n-1}`` (such as the tracking error ``e = x_ref - x``).  Sampling ``xi``
    covers every reference at once.  With channels (``order`` a tuple) ``xi`` stacks each
    channel's ``[r_i, .., r_i^(n_i)]`` (n + channels entries) and the chain runs per channel.
    """

    label = "free"

    def __init__(self, order: int | Sequence[int]) -> None:
        self.orders = tuple(int(v) for v in order) if isinstance(order, (tuple, list)) else (int(order),)  # type: ignore[arg-type]
        self.order = sum(self.orders)
        self.t = ca.SX.sym("t")
        self.xi = ca.SX.sym("xi", self.order + len(self.orders))
        starts = np.cumsum((0,) + tuple(ni + 1 for ni in self.orders))[:-1]
        #: indices of r_i .. r_i^(n_i - 1) in xi (what x_ref holds), and of each r_i^(n_i)
        self._lower = [int(s) + j for s, ni in zip(starts, self.orders) for j in range(ni)]
        self._top = [int(s) + ni for s, ni in zip(starts, self.orders)]

    @property
    def channels(self) -> int:
        """The number of channels."""
        return len(self.orders)

    def derivatives(self, n: int) -> list[ca.SX]:
        """[xi_0, ..., xi_n] (n must be the order given at construction; one channel).

        Parameters
        ----------
        n : int
            The plant order.

        Returns
        -------
        list of SX
            The n + 1 entries of ``xi`` (r, r', ..., r^(n)).

        Raises
        ------
        ValueError
            If ``n`` differs from the order given at construction.
        """
        if n != self.order or self.channels != 1:
            raise ValueError(f"free reference is of order {self.orders}, asked for {n}")
        return [self.xi[j] for j in range(n + 1)]

    def targets(self, orders: Sequence[int]) -> tuple[ca.SX, ca.SX]:
        """``(x_ref, u_ref)`` as entries of ``xi`` (see :meth:`Reference.targets`).

        Parameters
        ----------
        orders : sequence of int
            The channels' orders (those given at construction).

        Returns
        -------
        x_ref, u_ref : SX
            n and channels entries of ``xi``.

        Raises
        ------
        ValueError
            If ``orders`` differ from those given at construction.
        """
        if tuple(orders) != self.orders:
            raise ValueError(f"free reference is of order {self.orders}, asked for {tuple(orders)}")
        if self.channels == 1:
            ders = self.derivatives(self.order)
            return ca.vertcat(*ders[:self.order]), ders[self.order]
        return self.xi[self._lower], self.xi[self._top]

    def time_derivative(self, expr: ca.SX) -> ca.SX:
        """``d expr / dt`` along ``xi_j' = xi_{j+1}`` (within each channel).

        ``d/dt = d/dt|_xi + sum_{j<n} xi_{j+1} d/d xi_j``.

        Parameters
        ----------
        expr : SX
            An expression of ``t`` and ``xi_0 .. xi_{n-1}`` (and other symbols held fixed).

        Returns
        -------
        SX
            The total time derivative.

        Raises
        ------
        ValueError
            If ``expr`` depends on ``xi_n`` = r^(n), whose derivative r^(n+1) is not a symbol.
        """
        n = self.order
        if self.channels == 1:
            if ca.depends_on(expr, self.xi[n]):
                raise ValueError("expression depends on r^(n); its time derivative needs r^(n+1)")
            return ca.jacobian(expr, self.t) + ca.jtimes(expr, self.xi[:n], self.xi[1:])
        if ca.depends_on(expr, self.xi[self._top]):
            raise ValueError("expression depends on some r_i^(n_i); its time derivative needs r_i^(n_i+1)")
        lower = self.xi[self._lower]
        return ca.jacobian(expr, self.t) + ca.jtimes(expr, lower, self.xi[[i + 1 for i in self._lower]])

    def pack(self, x_ref: ca.SX, u_ref: ca.SX) -> ca.SX:
        """The value of ``xi`` for a reference state ``x_ref`` (n) and top derivatives ``u_ref``.

        Parameters
        ----------
        x_ref : SX
            Per channel [r_i .. r_i^(n_i - 1)], stacked (n entries).
        u_ref : SX
            The r_i^(n_i) (one per channel).

        Returns
        -------
        SX
            n + channels entries in the order of ``xi``.
        """
        if self.channels == 1:
            return ca.vertcat(x_ref, u_ref)
        out: list[ca.SX] = [ca.SX(0)] * (self.order + self.channels)
        for j, i in enumerate(self._lower):
            out[i] = x_ref[j]
        for c, i in enumerate(self._top):
            out[i] = u_ref[c]
        return ca.vertcat(*out)

