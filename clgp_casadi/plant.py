"""The plant: n-th order, linearly parameterized integrator chains (one per input channel).

    x_i' = x_{i+1}  (i < n),      x_n' = w*^T phi(x) + g(x) u + d(x, t)

With channels (``order=(n_1, .., n_m)``, a square multi-input plant, docs/theory.md
section 9) the state stacks the chains, x = (y_1, .., y_1^(n_1-1), y_2, ..), and
``y_i^(n_i) = phi_i(x)^T w* + d_i(x, t) + [G(x) u]_i`` with the known, invertible G(x);
``phi`` is then m x channels (column i is phi_i) and ``d`` a column.

or, in matrix form, ``x' = A x + b (a + g u)`` with A the shift matrix, b = e_n and
the free acceleration ``a = x_n' - g u = w*^T phi(x) + d(x, t)``; the known input gain
g(x) is 1 unless the plant gives ``input_gain``.  A
:class:`Plant` is a value: it is validated once, at construction, and holds the
symbolic regressor ``phi`` (CasADi SX, m x 1) and disturbance ``d``.  It alone owns the
physics (:meth:`Plant.rhs`, :meth:`Plant.free_acceleration`): the controller
(:mod:`clgp_casadi.control_law`) never sees w* or d.
"""
from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any, Union, cast

import casadi as ca
import numpy as np

from clgp_casadi.errors import ClgpError, finite_vector
from clgp_casadi.plant_checks import (
    MAX_GAIN_CONDITION,
    NAME_MAX_LENGTH,
    RESERVED_NAMES,
    as_column,
    as_matrix,
    channel_orders,
    check_finite_on_box,
    check_free_symbols,
    check_name,
)

if TYPE_CHECKING:
    import control as ct

RegressorSpec = Union[Callable[[ca.SX], Sequence[ca.SX]], ca.SX, Sequence[ca.SX]]
DisturbanceSpec = Union[Callable[[ca.SX, ca.SX], ca.SX], ca.SX, float, None]
GainSpec = Union[Callable[[ca.SX], ca.SX], ca.SX, float, None]
OrderSpec = Union[int, Sequence[int]]
__all__ = ["NAME_MAX_LENGTH", "RESERVED_NAMES", "Plant", "check_name", "channel_orders"]


@dataclass(frozen=True)
class Plant:
    """An n-th order linearly parameterized plant ``x_n' = w*^T phi(x) + g(x) u + d(x, t)``.

    Parameters
    ----------
    name : str
        Identifier, also the prefix of generated C symbols (``{name}_control_law``): a
        letter, then letters and digits with single underscores between them, at most
        40 characters (``chowdhary2010``, ``wing_rock``; not ``_p``, ``p_``, ``my__p``).
    order : int or tuple of int
        n >= 1, the length of the integrator chain; or one order per channel of a square
        multi-input plant, ``(n_1, .., n_m)`` (docs/theory.md section 9), n = their sum.
    regressor : callable or SX
        ``phi``: a function of the state symbol (SX, length n) returning m scalar
        expressions, or a ready SX expression of ``x`` (then pass ``x``); with channels, one
        row of p entries per channel (a list of lists, or a channels x p SX).
    w_true : sequence of float or None
        The true weights w* (length m), known to the simulator only.  None makes a
        control-only plant (a real or foreign plant, driven by
        :class:`~clgp_casadi.user_loop.Controller`): it has no true dynamics, so
        ``simulate``, ``verify`` and a generated project's ``make sim`` refuse it
        (``w_true``, naming the control-only plant).
    disturbance : callable, SX, float or None
        ``d(x, t)``, the unknown environment, active from the disturbance phase on
        (a number is a constant disturbance); one value per channel with channels.
    x, t : SX, optional
        The state and time symbols used by expression-valued ``regressor``/``disturbance``.
    description : str
        One line for ``clgp models``.
    input_gain : callable, SX, float or None
        The known input gain ``g(x)`` (default 1): a function of the state symbol or an
        expression of ``x``.  The law divides by it, so it must not vanish where the loop
        runs; :meth:`check_input_gain` tests a set of states (``verify`` its box).  With
        channels the m x m matrix G(x) (default I), invertible where the loop runs.

    Notes
    -----
    ``phi`` and ``d`` must be finite at x = 0 and on sample points of [-1, 1]^n
    (t in [0, 30] s): a NaN there, 1/x, sqrt(x) or log(x) is rejected at construction.
    """

    name: str
    order: OrderSpec
    regressor: RegressorSpec
    w_true: Sequence[float] | None
    disturbance: DisturbanceSpec = None
    # None (the default) makes __post_init__ create fresh symbols, so on a constructed Plant
    # ``x`` and ``t`` are always SX; the constructor's None is typed by the __init__ below.
    x: ca.SX = None  # type: ignore[assignment]
    t: ca.SX = None  # type: ignore[assignment]
    description: str = ""
    input_gain: GainSpec = None
    phi: ca.SX = field(init=False, repr=False, compare=False)
    d: ca.SX = field(init=False, repr=False, compare=False)
    _w_star: np.ndarray | None = field(init=False, repr=False, compare=False)
    _free_acceleration: ca.Function | None = field(init=False, repr=False, compare=False)
    _gain: ca.Function | None = field(init=False, repr=False, compare=False)

    if TYPE_CHECKING:  # the generated __init__, with x and t optional (test_plant checks it matches)
        def __init__(self, name: str, order: OrderSpec, regressor: RegressorSpec, w_true: Sequence[float] | None,
                     disturbance: DisturbanceSpec = None, x: ca.SX | None = None, t: ca.SX | None = None,
                     description: str = "", input_gain: GainSpec = None) -> None: ...

    def __post_init__(self) -> None:
        check_name(self.name)
        orders = channel_orders(self.order)
        n, nu = sum(orders), len(orders)
        x = self.x if self.x is not None else ca.SX.sym("x", n)
        t = self.t if self.t is not None else ca.SX.sym("t")
        if not isinstance(x, ca.SX) or x.shape != (n, 1) or not x.is_valid_input():
            raise ClgpError("x", f"must be a purely symbolic SX column of length {n}")
        if not isinstance(t, ca.SX) or not t.is_scalar() or not t.is_valid_input():
            raise ClgpError("t", "must be a scalar SX symbol")
        spec = self._call("regressor", self.regressor, x)
        # phi: m x nu, column i the regressor of channel i (phi^T is the Phi(x))
        phi = as_column("regressor", spec) if nu == 1 else as_matrix("regressor", spec, nu).T
        check_free_symbols("regressor", phi, [x])
        if self.disturbance is None:
            d = ca.SX.zeros(nu, 1) if nu > 1 else ca.SX(0)
        elif isinstance(self.disturbance, (int, float, np.number)) and not isinstance(self.disturbance, bool):
            d = ca.SX.ones(nu, 1) * float(self.disturbance) if nu > 1 else ca.SX(float(self.disturbance))
        else:
            d = as_column("disturbance", self._call("disturbance", self.disturbance, x, t))
            if d.numel() != nu:
                what = "a scalar expression" if nu == 1 else f"{nu} expressions (one per channel)"
                raise ClgpError("disturbance", f"must be {what}, got {d.numel()} entries")
            check_free_symbols("disturbance", d, [x, t])
        w = None if self.w_true is None else finite_vector("w_true", self.w_true, length=phi.size1())
        check_finite_on_box("regressor", ca.vec(phi), x, t, n)
        check_finite_on_box("disturbance", d, x, t, n)
        object.__setattr__(self, "order", orders[0] if nu == 1 else orders)
        object.__setattr__(self, "x", x)
        object.__setattr__(self, "t", t)
        object.__setattr__(self, "phi", phi)
        object.__setattr__(self, "d", d)
        object.__setattr__(self, "_w_star", w)
        free = None
        if w is not None:
            d_scale = ca.SX.sym("d_scale")
            a = (ca.dot(ca.DM(w), phi) if nu == 1 else ca.mtimes(phi.T, ca.DM(w))) + d_scale * d
            free = ca.Function(f"{self.name}_free_acceleration", [t, x, d_scale], [a], ["t", "x", "d_scale"], ["a"])
        object.__setattr__(self, "_free_acceleration", free)
        object.__setattr__(self, "_gain", self._gain_function(x))

    def _gain_function(self, x: ca.SX) -> ca.Function | None:
        """``g(x)`` (or the channels' G(x)) as a Function (None for the default 1 or I), validated."""
        if self.input_gain is None:
            return None
        nu = self.channels
        spec = self._call("input_gain", self.input_gain, x)
        if nu == 1:
            g = as_column("input_gain", [spec] if isinstance(spec, (int, float, np.number)) else spec)
            if g.numel() != 1:
                raise ClgpError("input_gain", f"must be a scalar expression, got {g.numel()} entries")
        else:
            g = as_matrix("input_gain", spec, nu)
            if g.size2() != nu:
                raise ClgpError("input_gain", f"must be {nu} x {nu} (one row and column per channel), got {g.shape}")
        check_free_symbols("input_gain", g, [x])
        if g.is_zero():
            raise ClgpError("input_gain", "is identically zero: the input has no effect on x_n'")
        fn = ca.Function(f"{self.name}_input_gain", [x], [g], ["x"], ["g"])
        G0 = np.atleast_2d(np.asarray(fn(np.zeros(x.numel())), dtype=float))
        cond = np.linalg.cond(G0) if np.all(np.isfinite(G0)) else np.inf
        if nu == 1 and (not np.isfinite(G0[0, 0]) or G0[0, 0] == 0.0):
            raise ClgpError("input_gain", f"must be finite and nonzero at x = 0, got g(0) = {G0[0, 0]}")
        if nu > 1 and not cond <= MAX_GAIN_CONDITION:
            raise ClgpError("input_gain", f"must be finite and invertible at x = 0, got G(0) = {G0.tolist()} "
                            f"(condition number {cond:.3g})")
        return fn

    @staticmethod
    def _call(field_name: str, spec: object, *args: ca.SX) -> object:
        if not callable(spec):
            return spec
        try:
            return spec(*args)
        except ClgpError:
            raise
        except Exception as exc:  # the user's function failed on symbolic input
            raise ClgpError(field_name, f"failed on symbolic input: {type(exc).__name__}: {exc}") from None

    @property
    def control_only(self) -> bool:
        """True for ``w_true=None``: no true dynamics, for the user's own loop only."""
        return self._w_star is None

    def require_true(self, what: str) -> None:
        """Raise ``ClgpError("w_true", ...)`` if this is a control-only plant.

        Parameters
        ----------
        what : str
            What needs the true plant (``"simulate"``, ``"verify"``, ...), for the message.

        Raises
        ------
        ClgpError
            ``w_true: is None: <what> needs the true plant ...``.
        """
        if self._w_star is None:
            raise ClgpError("w_true", f"is None: {what} needs the true plant; {self.name} is a control-only plant")

    @property
    def w_star(self) -> np.ndarray:
        """The true weights w* (m); a control-only plant raises (:meth:`require_true`)."""
        self.require_true("the true weights w*")
        return cast(np.ndarray, self._w_star)

    @property
    def m(self) -> int:
        """Number of unknown weights (regressor entries of each channel)."""
        return int(self.phi.size1())

    @property
    def orders(self) -> tuple[int, ...]:
        """The relative degree n_i of each channel (``(n,)`` for a single-input plant)."""
        return channel_orders(self.order)

    @property
    def channels(self) -> int:
        """The number of inputs (and outputs y_i = the first state of each chain)."""
        return len(self.orders)

    @property
    def n(self) -> int:
        """The state dimension n = sum of the channels' orders."""
        return sum(self.orders)

    @property
    def last_states(self) -> list[int]:
        """Index of y_i^(n_i - 1), the last state of each channel's chain, in x."""
        return list(np.cumsum(self.orders) - 1)

    def free_acceleration(self, t: Any, x: Any, d_scale: Any = 1.0) -> Any:
        """The free acceleration ``a = x_n' - g u = w*^T phi(x) + d_scale d(x, t)``.

        Parameters
        ----------
        t, x : SX, MX or numbers
            Time and state (length n).
        d_scale : SX, MX or number
            Factor of the disturbance d (0 before the disturbance phase).

        Returns
        -------
        SX, MX or DM
            The scalar a, of the type of the arguments (CasADi Function call).

        Raises
        ------
        ClgpError
            ``w_true`` for a control-only plant (no true dynamics).
        """
        if self._free_acceleration is None:
            self.require_true("the free acceleration a")
        return cast(ca.Function, self._free_acceleration)(t, x, d_scale)

    @property
    def has_input_gain(self) -> bool:
        """True if the plant has a known input gain g(x) other than the default 1."""
        return self._gain is not None

    def gain(self, x: Any) -> Any:
        """The known input gain ``g(x)`` of ``x_n' = a + g(x) u`` (1.0 without ``input_gain``).

        Parameters
        ----------
        x : SX, MX or numbers
            The state (length n).

        Returns
        -------
        float, SX, MX or DM
            1.0 for the default; otherwise g(x), of the type of ``x`` (CasADi Function call).
        """
        if self._gain is None:
            return 1.0 if self.channels == 1 else ca.DM.eye(self.channels)
        return self._gain(x)

    def check_input_gain(self, points: np.ndarray, where: str = "at the given states") -> None:
        """Raise unless g(x) is finite, nonzero and of one sign at every column of ``points``.

        With channels: unless G(x) is finite with condition number at most
        :data:`MAX_GAIN_CONDITION` and det G(x) of one sign (a sign change means a singular
        G between two points).

        A sign change between two points means a zero between them (g is continuous), so
        it is an error too, even if no point hits the zero.

        Parameters
        ----------
        points : ndarray, n x N
            States to test.
        where : str
            Words for the error message (e.g. "in the verification box").

        Raises
        ------
        ClgpError
            ``input_gain``, naming a state where g vanishes (or changes sign).
        """
        if self._gain is None:
            return
        pts = np.asarray(points, dtype=float).reshape(self.n, -1)
        if self.channels > 1:
            self._check_gain_matrix(pts, where)
            return
        g = np.asarray(self._gain.map(pts.shape[1])(pts)).ravel()
        bad = ~np.isfinite(g) | (np.abs(g) <= 1e-12 * max(float(np.nanmax(np.abs(g))), 1e-300))
        if bad.any():
            i = int(np.argmax(bad))
            raise ClgpError("input_gain", f"vanishes {where}: g = {g[i]:.3g} at x = {pts[:, i].tolist()}; "
                            "the law divides by g; shrink the region")
        if g.min() < 0 < g.max():
            i, j = int(np.argmin(g)), int(np.argmax(g))
            raise ClgpError("input_gain", f"changes sign {where} (so it vanishes between x = {pts[:, i].tolist()} "
                            f"and x = {pts[:, j].tolist()}): the law divides by g; shrink the region")

    def _check_gain_matrix(self, pts: np.ndarray, where: str) -> None:
        G = np.asarray(cast(ca.Function, self._gain).map(pts.shape[1])(pts), dtype=float)
        nu = self.channels
        Gs = G.reshape(nu, pts.shape[1], nu).transpose(1, 0, 2)  # map stacks the N matrices side by side
        finite = np.isfinite(Gs).all(axis=(1, 2))
        cond = np.full(pts.shape[1], np.inf)
        cond[finite] = np.linalg.cond(Gs[finite])
        bad = ~(cond <= MAX_GAIN_CONDITION)
        if bad.any():
            i = int(np.argmax(bad))
            raise ClgpError("input_gain", f"is singular or ill-conditioned {where}: cond G = {cond[i]:.3g} at x = "
                            f"{pts[:, i].tolist()} (at most {MAX_GAIN_CONDITION:.0e}); the law solves G u = v; "
                            "shrink the region")
        det = np.linalg.det(Gs)
        if det.min() < 0 < det.max():
            i, j = int(np.argmin(det)), int(np.argmax(det))
            raise ClgpError("input_gain", f"det G changes sign {where} (so G is singular between x = "
                            f"{pts[:, i].tolist()} and x = {pts[:, j].tolist()}): the law solves G u = v; "
                            "shrink the region")

    def chain_rhs(self, x: Any, u: Any, a: Any) -> Any:
        """``x' = A x + b (a + g u)``: the integrator chains driven by free acceleration ``a``.

        With channels, each chain ``y_i^(n_i) = a_i + [G(x) u]_i`` (A block-diagonal shifts,
        b the last state of each chain).

        Parameters
        ----------
        x : SX or MX
            The state (length n).
        u : SX or MX
            The input (one per channel).
        a : SX or MX
            The free acceleration ``x_n' - g u`` (:meth:`free_acceleration`, or a value; one
            per channel).

        Returns
        -------
        SX or MX
            x', length n.
        """
        if self.channels == 1:
            last = a + self.gain(x) * u
            return ca.vertcat(x[1:], last) if self.n > 1 else last
        drive = a + ca.mtimes(self.gain(x), u) if self._gain is not None else a + u
        parts, i = [], 0
        for c, ni in enumerate(self.orders):
            parts += [x[i + 1:i + ni], drive[c]] if ni > 1 else [drive[c]]
            i += ni
        return ca.vertcat(*parts)

    def rhs(self, t: Any, x: Any, u: Any, d_scale: Any = 1.0) -> Any:
        """The true right-hand side ``x' = A x + b (w*^T phi(x) + g u + d_scale d(x, t))``.

        Parameters
        ----------
        t, x, u : SX or MX
            Time, state (length n) and input.
        d_scale : SX, MX or number
            Factor of the disturbance (0 before the disturbance phase).

        Returns
        -------
        SX or MX
            x', length n (known to the simulator only: it contains w* and d).
        """
        return self.chain_rhs(x, u, self.free_acceleration(t, x, d_scale))

    def to_nlsys(self, dt: float | None = None) -> ct.NonlinearIOSystem:
        """The true plant ``x' = A x + b (w*^T phi(x) + g(x) u + s(t) d(x, t))`` as a python-control system.

        Input ``u``, states and outputs ``x[0]..x[n-1]`` (y = x).  The disturbance switch
        ``s(t)`` is ``disturbance_scale`` from ``t >= disturbance_start`` on, else 0: two
        system parameters (defaults 1.0 and 0.0, the disturbance acting from the start;
        ``params={"disturbance_scale": 0.0}`` in ``ct.input_output_response`` removes it).
        With ``dt``, the zero-order-hold sampled plant in discrete time (the flow over each
        sample under the held input, integrated by CVODES).  See
        :func:`clgp_casadi.python_control.plant_nlsys`.

        Parameters
        ----------
        dt : float, optional
            Sample time in s; None (default) for the continuous-time plant.

        Returns
        -------
        control.NonlinearIOSystem
            Named after the plant (python-control is imported here, not with the package).
        """
        from clgp_casadi.python_control import plant_nlsys
        return plant_nlsys(self, dt)

    def input_gain_function(self) -> ca.Function:
        """``input_gain(x) -> g(x)`` (G(x) with channels) as a CasADi Function (1 or I without ``input_gain``)."""
        if self._gain is not None:
            return self._gain
        one = ca.SX(1) if self.channels == 1 else ca.SX.eye(self.channels)
        return ca.Function(f"{self.name}_input_gain", [self.x], [one], ["x"], ["g"])

    def regressor_function(self) -> ca.Function:
        """``regressor(x) -> phi(x)`` as a CasADi Function (with channels the channels x m Phi(x) = phi^T)."""
        out = self.phi if self.channels == 1 else self.phi.T
        return ca.Function(f"{self.name}_regressor", [self.x], [out], ["x"], ["phi"])

    def disturbance_function(self) -> ca.Function:
        """``disturbance(x, t) -> d(x, t)`` as a CasADi Function."""
        return ca.Function(f"{self.name}_disturbance", [self.x, self.t], [self.d], ["x", "t"], ["d"])
