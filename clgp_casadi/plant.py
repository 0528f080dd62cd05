"""The plant: an n-th order, linearly parameterized integrator chain.

    x_i' = x_{i+1}  (i < n),      x_n' = w*^T phi(x) + g(x) u + d(x, t)

or, in matrix form, ``x' = A x + b (a + g u)`` with A the shift matrix, b = e_n and
the free acceleration ``a = x_n' - g u = w*^T phi(x) + d(x, t)``; the known input gain
g(x) is 1 unless the plant gives ``input_gain``.  A
:class:`Plant` is a value: it is validated once, at construction, and holds the
symbolic regressor ``phi`` (CasADi SX, m x 1) and disturbance ``d``.  It alone owns the
physics (:meth:`Plant.rhs`, :meth:`Plant.free_acceleration`): the controller
(:mod:`clgp_casadi.control_law`) never sees w* or d.
"""
from __future__ import annotations

import re
from collections.abc import Callable, Iterable, Sequence
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any, Union, cast

import casadi as ca
import numpy as np

from clgp_casadi.errors import ClgpError, finite_vector

if TYPE_CHECKING:
    import control as ct

RegressorSpec = Union[Callable[[ca.SX], Sequence[ca.SX]], ca.SX, Sequence[ca.SX]]
DisturbanceSpec = Union[Callable[[ca.SX, ca.SX], ca.SX], ca.SX, float, None]
GainSpec = Union[Callable[[ca.SX], ca.SX], ca.SX, float, None]

#: Plant names: a letter, then letters and digits, single underscores between them (no
#: leading, trailing or doubled ``_``), at most :data:`NAME_MAX_LENGTH` characters.  Generated
#: C symbols and CasADi Functions are named ``{name}_...``; CasADi rejects doubled
#: underscores and C99 guarantees only 63 significant characters of an identifier.
_NAME = re.compile(r"[A-Za-z][A-Za-z0-9]*(?:_[A-Za-z0-9]+)*")
NAME_MAX_LENGTH = 40
#: Where phi and d must be finite at construction: x = 0 and points of [-1, 1]^n (fixed
#: seed), t in [0, 30] s.  A NaN or an unbounded expression there (0/0, 1/x, sqrt(x),
#: log(x)) would poison the first samples of every simulation (NaN * 0 is NaN).
CHECK_POINTS = 64
CHECK_BOX = 1.0
CHECK_T_MAX = 30.0


def _as_column(field_name: str, value: object) -> ca.SX:
    """Turn a list of scalar SX expressions (or an SX vector) into an m x 1 SX column."""
    if isinstance(value, (ca.MX, ca.DM)) and not isinstance(value, ca.SX):
        if isinstance(value, ca.MX):
            raise ClgpError(field_name, "must be built from SX symbols, got MX")
        value = ca.SX(value)
    if isinstance(value, ca.SX):
        if value.is_empty():
            raise ClgpError(field_name, "must have at least one entry, got an empty expression")
        if not value.is_vector():
            raise ClgpError(field_name, f"must be a vector, got shape {value.shape}")
        return ca.vec(value)
    if isinstance(value, (int, float, np.number)) and not isinstance(value, bool):
        return ca.SX(float(value))  # a constant
    try:
        items = list(cast(Iterable[Any], value))  # not iterable: TypeError, reported below
    except TypeError:
        raise ClgpError(field_name, f"must return a list of scalar expressions, got {type(value).__name__}") from None
    if not items:
        raise ClgpError(field_name, "must have at least one entry, got none")
    entries = []
    for i, item in enumerate(items):
        try:
            expr = ca.SX(item) if not isinstance(item, ca.SX) else item
        except (NotImplementedError, TypeError, RuntimeError):
            raise ClgpError(field_name, f"entry {i} is not a CasADi expression or number: {item!r}") from None
        if not expr.is_scalar():
            raise ClgpError(field_name, f"entry {i} must be scalar, got shape {expr.shape}")
        entries.append(expr)
    return ca.vertcat(*entries)


def _check_free_symbols(field_name: str, expr: ca.SX, allowed: Sequence[ca.SX]) -> None:
    """Raise unless every symbol in ``expr`` is one of ``allowed`` (the state, time)."""
    ok = {s.name() for a in allowed for s in ca.symvar(a)}
    free = [s.name() for s in ca.symvar(expr) if s.name() not in ok]
    if free:
        raise ClgpError(field_name, f"depends on unknown symbols {free}; use only the state (and time)")


def check_name(name: object) -> str:
    """Raise a :class:`ClgpError` unless ``name`` is a valid plant name (see :data:`_NAME`).

    Parameters
    ----------
    name : object
        The candidate name.

    Returns
    -------
    str
        ``name``.

    Raises
    ------
    ClgpError
        ``name``, if it is not a string, is longer than ``NAME_MAX_LENGTH`` characters, or does
        not start with a letter and hold only letters, digits and single inner underscores.
    """
    if not isinstance(name, str):
        raise ClgpError("name", f"must be a string, got {type(name).__name__}")
    if len(name) > NAME_MAX_LENGTH:
        raise ClgpError("name", f"must have at most {NAME_MAX_LENGTH} characters, got {len(name)}")
    if not _NAME.fullmatch(name):
        raise ClgpError("name", "must start with a letter and hold only letters, digits and single "
                        f"underscores between them (no leading, trailing or doubled _), got {name!r}")
    if name.lower() in RESERVED_NAMES or name.lower().startswith(tuple(f"{r}_" for r in RESERVED_NAMES)):
        raise ClgpError("name", f"{name!r} collides with the generated C's own symbols ({', '.join(RESERVED_NAMES)} "
                        "and their _ prefixes belong to the runtime and CasADi: clgp_step, casadi_sq, ...); "
                        "choose another name")
    return name


#: Plant names (and ``name_`` prefixes) that would collide with the runtime's and CasADi's C symbols.
RESERVED_NAMES: tuple[str, ...] = ("clgp", "casadi", "jac")


def _check_finite_on_box(field_name: str, expr: ca.SX, x: ca.SX, t: ca.SX, n: int) -> None:
    """Raise unless ``expr(x, t)`` is finite at x = 0 and :data:`CHECK_POINTS` points of the box."""
    rng = np.random.default_rng(0)
    X = np.hstack([np.zeros((n, 1)), rng.uniform(-CHECK_BOX, CHECK_BOX, (n, CHECK_POINTS))])
    T = np.hstack([[[0.0]], rng.uniform(0.0, CHECK_T_MAX, (1, CHECK_POINTS))])
    f = ca.Function("check", [x, t], [expr]).map(X.shape[1])
    with np.errstate(all="ignore"):
        vals = np.asarray(f(X, T))
    bad = ~np.isfinite(vals).all(axis=0)
    if bad.any():
        i = int(np.argmax(bad))
        raise ClgpError(field_name, f"is not finite at x = {np.round(X[:, i], 4).tolist()}, t = {T[0, i]:.4g} "
                        f"(value {vals[:, i].tolist()}); it must be defined (finite) for every state in "
                        f"[-{CHECK_BOX:g}, {CHECK_BOX:g}]^n and t >= 0")


@dataclass(frozen=True)
class Plant:
    """An n-th order linearly parameterized plant ``x_n' = w*^T phi(x) + g(x) u + d(x, t)``.

    Parameters
    ----------
    name : str
        Identifier, also the prefix of generated C symbols (``{name}_control_law``): a
        letter, then letters and digits with single underscores between them, at most
        40 characters (``chowdhary2010``, ``wing_rock``; not ``_p``, ``p_``, ``my__p``).
    order : int
        n >= 1, the length of the integrator chain.
    regressor : callable or SX
        ``phi``: a function of the state symbol (SX, length n) returning m scalar
        expressions, or a ready SX expression of ``x`` (then pass ``x``).
    w_true : sequence of float or None
        The true weights w* (length m), known to the simulator only.  None makes a
        control-only plant (a real or foreign plant, driven by
        :class:`~clgp_casadi.user_loop.Controller`): it has no true dynamics, so
        ``simulate``, ``verify`` and a generated project's ``make sim`` refuse it
        (``w_true``, naming the control-only plant).
    disturbance : callable, SX, float or None
        ``d(x, t)``, the unknown environment, active from the disturbance phase on
        (a number is a constant disturbance).
    x, t : SX, optional
        The state and time symbols used by expression-valued ``regressor``/``disturbance``.
    description : str
        One line for ``clgp models``.
    input_gain : callable, SX, float or None
        The known input gain ``g(x)`` (default 1): a function of the state symbol or an
        expression of ``x``.  The law divides by it, so it must not vanish where the loop
        runs; :meth:`check_input_gain` tests a set of states (``verify`` its box).

    Notes
    -----
    ``phi`` and ``d`` must be finite at x = 0 and on sample points of [-1, 1]^n
    (t in [0, 30] s): a NaN there, 1/x, sqrt(x) or log(x) is rejected at construction.
    """

    name: str
    order: int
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
        def __init__(self, name: str, order: int, regressor: RegressorSpec, w_true: Sequence[float] | None,
                     disturbance: DisturbanceSpec = None, x: ca.SX | None = None, t: ca.SX | None = None,
                     description: str = "", input_gain: GainSpec = None) -> None: ...

    def __post_init__(self) -> None:
        check_name(self.name)
        if isinstance(self.order, bool) or not isinstance(self.order, (int, np.integer)):
            raise ClgpError("order", f"must be an integer, got {self.order!r}")
        if self.order < 1:
            raise ClgpError("order", f"must be >= 1, got {self.order}")
        n = int(self.order)
        x = self.x if self.x is not None else ca.SX.sym("x", n)
        t = self.t if self.t is not None else ca.SX.sym("t")
        if not isinstance(x, ca.SX) or x.shape != (n, 1) or not x.is_valid_input():
            raise ClgpError("x", f"must be a purely symbolic SX column of length {n}")
        if not isinstance(t, ca.SX) or not t.is_scalar() or not t.is_valid_input():
            raise ClgpError("t", "must be a scalar SX symbol")
        phi = _as_column("regressor", self._call("regressor", self.regressor, x))
        _check_free_symbols("regressor", phi, [x])
        if self.disturbance is None:
            d = ca.SX(0)
        elif isinstance(self.disturbance, (int, float, np.number)) and not isinstance(self.disturbance, bool):
            d = ca.SX(float(self.disturbance))  # a constant disturbance
        else:
            d = _as_column("disturbance", self._call("disturbance", self.disturbance, x, t))
            if d.numel() != 1:
                raise ClgpError("disturbance", f"must be a scalar expression, got {d.numel()} entries")
            _check_free_symbols("disturbance", d, [x, t])
        w = None if self.w_true is None else finite_vector("w_true", self.w_true, length=phi.numel())
        _check_finite_on_box("regressor", phi, x, t, n)
        _check_finite_on_box("disturbance", d, x, t, n)
        object.__setattr__(self, "order", n)
        object.__setattr__(self, "x", x)
        object.__setattr__(self, "t", t)
        object.__setattr__(self, "phi", phi)
        object.__setattr__(self, "d", d)
        object.__setattr__(self, "_w_star", w)
        free = None
        if w is not None:
            d_scale = ca.SX.sym("d_scale")
            a = ca.dot(ca.DM(w), phi) + d_scale * d
            free = ca.Function(f"{self.name}_free_acceleration", [t, x, d_scale], [a], ["t", "x", "d_scale"], ["a"])
        object.__setattr__(self, "_free_acceleration", free)
        object.__setattr__(self, "_gain", self._gain_function(x))

    def _gain_function(self, x: ca.SX) -> ca.Function | None:
        """``g(x)`` as a Function (None for the default g = 1), validated."""
        if self.input_gain is None:
            return None
        spec = self._call("input_gain", self.input_gain, x)
        g = _as_column("input_gain", [spec] if isinstance(spec, (int, float, np.number)) else spec)
        if g.numel() != 1:
            raise ClgpError("input_gain", f"must be a scalar expression, got {g.numel()} entries")
        _check_free_symbols("input_gain", g, [x])
        if g.is_zero():
            raise ClgpError("input_gain", "is identically zero: the input has no effect on x_n'")
        fn = ca.Function(f"{self.name}_input_gain", [x], [g], ["x"], ["g"])
        g0 = float(fn(np.zeros(x.numel())))
        if not np.isfinite(g0) or g0 == 0.0:
            raise ClgpError("input_gain", f"must be finite and nonzero at x = 0, got g(0) = {g0}")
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
        """Number of regressor entries (unknown weights)."""
        return int(self.phi.numel())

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
        return 1.0 if self._gain is None else self._gain(x)

    def check_input_gain(self, points: np.ndarray, where: str = "at the given states") -> None:
        """Raise unless g(x) is finite, nonzero and of one sign at every column of ``points``.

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
        pts = np.asarray(points, dtype=float).reshape(self.order, -1)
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

    def chain_rhs(self, x: Any, u: Any, a: Any) -> Any:
        """``x' = A x + b (a + g u)``: the integrator chain driven by free acceleration ``a``.

        Parameters
        ----------
        x : SX or MX
            The state (length n).
        u : SX or MX
            The input.
        a : SX or MX
            The free acceleration ``x_n' - g u`` (:meth:`free_acceleration`, or a value).

        Returns
        -------
        SX or MX
            x', length n.
        """
        last = a + self.gain(x) * u
        return ca.vertcat(x[1:], last) if self.order > 1 else last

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
        """``input_gain(x) -> g(x)`` as a CasADi Function (constant 1 without ``input_gain``)."""
        if self._gain is not None:
            return self._gain
        return ca.Function(f"{self.name}_input_gain", [self.x], [ca.SX(1)], ["x"], ["g"])

    def regressor_function(self) -> ca.Function:
        """``regressor(x) -> phi(x)`` as a CasADi Function."""
        return ca.Function(f"{self.name}_regressor", [self.x], [self.phi], ["x"], ["phi"])

    def disturbance_function(self) -> ca.Function:
        """``disturbance(x, t) -> d(x, t)`` as a CasADi Function."""
        return ca.Function(f"{self.name}_disturbance", [self.x, self.t], [self.d], ["x", "t"], ["d"])
