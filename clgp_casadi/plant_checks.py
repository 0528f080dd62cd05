"""What a plant's expressions must satisfy: names, shapes, free symbols, finiteness on a box.

The checks :class:`~clgp_casadi.plant.Plant` runs at construction, each raising one
:class:`~clgp_casadi.errors.ClgpError` that names the field: a valid name for the generated
C symbols, a column or a matrix of scalar SX entries, only the state (and time) as free
symbols, and finite values at x = 0 and on sample points of [-1, 1]^n.
"""
from __future__ import annotations

import re
from collections.abc import Iterable, Sequence
from typing import Any, cast

import casadi as ca
import numpy as np

from clgp_casadi.errors import ClgpError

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


def as_column(field_name: str, value: object) -> ca.SX:
    """Turn a list of scalar SX expressions (or an SX vector) into an m x 1 SX column.

    Parameters
    ----------
    field_name : str
        The field, for the error message.
    value : list, SX, DM or number
        The entries (a number is a constant).

    Returns
    -------
    SX
        m x 1.

    Raises
    ------
    ClgpError
        ``field_name``: empty, not a vector, MX, or an entry that is not a scalar expression.
    """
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


def check_free_symbols(field_name: str, expr: ca.SX, allowed: Sequence[ca.SX]) -> None:
    """Raise unless every symbol in ``expr`` is one of ``allowed`` (the state, time).

    Parameters
    ----------
    field_name : str
        The field, for the error message.
    expr : SX
        The expression.
    allowed : sequence of SX
        The symbols it may depend on.

    Raises
    ------
    ClgpError
        ``field_name``, naming the unknown symbols.
    """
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


def check_finite_on_box(field_name: str, expr: ca.SX, x: ca.SX, t: ca.SX, n: int) -> None:
    """Raise unless ``expr(x, t)`` is finite at x = 0 and :data:`CHECK_POINTS` points of the box.

    Parameters
    ----------
    field_name : str
        The field, for the error message.
    expr : SX
        A column expression of ``x`` and ``t``.
    x, t : SX
        The state (length n) and time symbols.
    n : int
        The state dimension.

    Raises
    ------
    ClgpError
        ``field_name``, naming a point (x, t) where it is not finite.
    """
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


def as_matrix(field_name: str, value: object, rows: int) -> ca.SX:
    """Turn ``rows`` lists of scalar expressions (or an SX matrix) into a ``rows`` x p SX matrix.

    Parameters
    ----------
    field_name : str
        The field, for the error message (``regressor``, ``input_gain``).
    value : list of lists, or SX
        Row i holds channel i's entries; every row has the same length p >= 1.
    rows : int
        The number of channels.

    Returns
    -------
    SX
        rows x p.

    Raises
    ------
    ClgpError
        ``field_name``: not ``rows`` rows, rows of different lengths, or a non-scalar entry.
    """
    if isinstance(value, (ca.MX, ca.DM)) and not isinstance(value, ca.SX):
        if isinstance(value, ca.MX):
            raise ClgpError(field_name, "must be built from SX symbols, got MX")
        value = ca.SX(value)
    if isinstance(value, ca.SX):
        if value.size1() != rows or value.is_empty():
            raise ClgpError(field_name, f"must have {rows} rows (one per channel), got shape {value.shape}")
        return ca.densify(value)
    try:
        items = list(cast(Iterable[Any], value))
    except TypeError:
        raise ClgpError(field_name, f"must return {rows} rows (one per channel), got {type(value).__name__}") from None
    if len(items) != rows:
        raise ClgpError(field_name, f"must have {rows} rows (one per channel), got {len(items)}")
    cols = [as_column(f"{field_name} row {i}", row) for i, row in enumerate(items)]
    width = {int(c.numel()) for c in cols}
    if len(width) != 1:
        raise ClgpError(field_name, f"rows must have the same length, got lengths {[int(c.numel()) for c in cols]}")
    return ca.horzcat(*cols).T


#: A multi-input plant's input gain G(x) must have a condition number below this on the box
#: (u = G^-1 v would amplify round-off and model error by up to cond(G)).
MAX_GAIN_CONDITION = 1e8


def channel_orders(order: object) -> tuple[int, ...]:
    """The relative degree of each channel: ``n`` gives ``(n,)``, ``(2, 2)`` gives ``(2, 2)``.

    Parameters
    ----------
    order : int or sequence of int
        One order (a single-input plant) or one per channel (a square multi-input plant).

    Returns
    -------
    tuple of int
        Every entry >= 1.

    Raises
    ------
    ClgpError
        ``order``: not an integer or a sequence of integers >= 1.
    """
    def one(v: object) -> int:
        if isinstance(v, bool) or not isinstance(v, (int, np.integer)):
            raise ClgpError("order", f"must be an integer or one integer per channel, got {order!r}")
        if v < 1:
            raise ClgpError("order", f"must be >= 1, got {v}")
        return int(v)
    if isinstance(order, (list, tuple)):
        if not order:
            raise ClgpError("order", "must name at least one channel, got ()")
        return tuple(one(v) for v in order)
    return (one(order),)
