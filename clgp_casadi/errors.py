"""Errors raised for bad user input and failed runs.

Every user-facing failure is a :class:`ClgpError` that names the offending field,
so the command line can print one clear line and exit with status 2 (or 3 for a
diverged simulation) instead of a traceback.
"""
from __future__ import annotations

import numpy as np


class ClgpError(ValueError):
    """A user error: ``field`` names the input that is wrong, ``problem`` says why."""

    def __init__(self, field: str, problem: str) -> None:
        self.field = field
        self.problem = problem
        super().__init__(f"{field}: {problem}")


class CompileError(RuntimeError):
    """The C compiler failed (``stderr`` holds its message) or was not found."""

    def __init__(self, message: str, stderr: str = "") -> None:
        self.stderr = stderr
        super().__init__(message + (f"\n{stderr}" if stderr else ""))


class SimulationDiverged(RuntimeError):
    """The closed loop left the divergence bound (or produced a non-finite state)."""

    def __init__(self, t: float, x: np.ndarray, bound: float, note: str = "", fault: str = "") -> None:
        self.note, self.fault = note, fault
        self.t = float(t)
        self.x = np.asarray(x, dtype=float).copy()
        self.bound = float(bound)
        state = ", ".join(f"{v:.4g}" for v in self.x)
        if fault:  # the controller's step faulted: the state is still finite and bounded
            head = f"simulation stopped at t = {self.t:.4f} s: {fault} (x = [{state}])"
        else:
            head = f"simulation diverged at t = {self.t:.4f} s: x = [{state}] (|x| > {self.bound:g} or not finite)"
        super().__init__(head + (f"; {note}" if note else ""))


def _not_a_number(value: object) -> bool:
    """True for a bool, a string or bytes, or a numpy array of booleans/strings: values that
    ``float()`` would read as numbers although the user did not write one."""
    if isinstance(value, (bool, np.bool_, str, bytes)):
        return True
    return isinstance(value, np.ndarray) and value.dtype.kind not in "iuf"


def real_number(field: str, value: object) -> float:
    """Return ``value`` as a float if it is a real number (not a bool, not a string), else raise.

    Parameters
    ----------
    field : str
        Name of the input, for the error message.
    value : object
        An int, float or numpy number (a 0-d numeric array is accepted).

    Returns
    -------
    float
        ``float(value)`` (it may be non-finite; callers check that).

    Raises
    ------
    ClgpError
        If ``value`` is a bool (``True`` is not 1.0 here), a string, or not a number at all.
    """
    if _not_a_number(value):
        raise ClgpError(field, f"must be a number, got {type(value).__name__} {value!r}")
    try:
        return float(value)  # type: ignore[arg-type]
    except (TypeError, ValueError):
        raise ClgpError(field, f"must be a number, got {type(value).__name__} {value!r:.60}") from None


def finite_vector(field: str, values: object, length: int | None = None) -> np.ndarray:
    """Return ``values`` as a finite 1-D float array, or raise a :class:`ClgpError`.

    Parameters
    ----------
    field : str
        Name of the input, for the error message.
    values : object
        A number or a sequence of numbers (a scalar becomes length 1).
    length : int or None, optional
        Required length; ``None`` accepts any.

    Returns
    -------
    numpy.ndarray
        1-D float array.

    Raises
    ------
    ClgpError
        If ``values`` is not numeric (a bool or a string is not a number), not 1-D, of the
        wrong length or not finite.
    """
    entries = values if isinstance(values, (list, tuple)) else [values]
    if any(_not_a_number(v) for v in entries):
        raise ClgpError(field, f"must be a list of numbers, got {values!r:.80}")
    try:
        arr = np.asarray(values, dtype=float)
    except (TypeError, ValueError):
        raise ClgpError(field, f"must be a list of numbers, got {values!r}") from None
    if arr.ndim == 0:
        arr = arr.reshape(1)
    if arr.ndim != 1:
        raise ClgpError(field, f"must be a vector, got shape {arr.shape}")
    if length is not None and arr.size != length:
        raise ClgpError(field, f"must have length {length}, got {arr.size}")
    if not np.all(np.isfinite(arr)):
        raise ClgpError(field, f"must be finite, got {arr.tolist()}")
    return arr


def positive_scalar(field: str, value: object, allow_zero: bool = False) -> float:
    """Return ``value`` as a finite float > 0 (or >= 0), or raise a :class:`ClgpError`.

    Parameters
    ----------
    field : str
        Name of the input, for the error message.
    value : object
        A real number (:func:`real_number`: a bool or a string is refused).
    allow_zero : bool, optional
        Accept 0 (default False).

    Returns
    -------
    float
        The value.

    Raises
    ------
    ClgpError
        If ``value`` is not a number (a bool or a string included), not finite, negative, or 0
        without ``allow_zero``.
    """
    v = real_number(field, value)
    if not np.isfinite(v):
        raise ClgpError(field, f"must be finite, got {v}")
    if v < 0 or (v == 0 and not allow_zero):
        raise ClgpError(field, f"must be {'>= 0' if allow_zero else '> 0'}, got {v}")
    return v


def check_types(**arguments: tuple[object, type | tuple[type, ...]]) -> None:
    """Raise a :class:`ClgpError` naming the first argument whose value is not of its type.

    ``check_types(plant=(plant, Plant), law=(law, LawSettings))``.

    Parameters
    ----------
    **arguments : tuple[object, type or tuple of type]
        Argument name -> ``(value, allowed type(s))``.

    Raises
    ------
    ClgpError
        Naming the first argument whose value fails ``isinstance`` (with a ``load_plant``
        hint when ``plant`` is a string).
    """
    for name, (value, types) in arguments.items():
        if not isinstance(value, types):
            allowed = types if isinstance(types, tuple) else (types,)
            names = " or ".join("None" if t is type(None) else t.__name__ for t in allowed)
            hint = f" (load it with load_plant({value!r}))" if name == "plant" and isinstance(value, str) else ""
            raise ClgpError(name, f"must be a {names}, got {type(value).__name__} {value!r:.60}{hint}")
