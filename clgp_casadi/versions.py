"""What produced a result: the versions of clgp_casadi, CasADi and python-control, and
settings objects as plain JSON values.

Every JSON output records ``"versions"`` (:func:`versions`) and ``"settings"``
(docs/reference/json.md).  The versions are read from the installed distributions'
metadata (:mod:`importlib.metadata`), so neither CasADi nor python-control is imported
to name them (``clgp --version`` stays fast and python-control stays unloaded).
"""
from __future__ import annotations

import dataclasses
import math
from typing import Any

#: This source tree's version (``clgp_casadi.__version__``; the installed metadata's when installed).
__version__ = "0.1.0"

#: Distribution names on PyPI of the packages :func:`versions` reports, by JSON key.
DISTRIBUTIONS = {"clgp_casadi": "clgp-casadi", "casadi": "casadi", "python_control": "control"}


def distribution_version(distribution: str) -> str | None:
    """The installed version of ``distribution``, or None if it is not installed.

    Parameters
    ----------
    distribution : str
        The distribution name, e.g. ``"control"`` for python-control.

    Returns
    -------
    str or None
        ``importlib.metadata.version(distribution)``; None when no such distribution is
        installed (nothing is imported either way).
    """
    from importlib import metadata  # lazily: `import clgp_casadi` stays light

    try:
        return metadata.version(distribution)
    except metadata.PackageNotFoundError:
        return None


def versions() -> dict[str, str | None]:
    """``{"clgp_casadi": str, "casadi": str, "python_control": str | None}``.

    Each value is :func:`distribution_version` of :data:`DISTRIBUTIONS`; clgp_casadi run
    from a source tree without installed metadata reports ``clgp_casadi.__version__``.

    Returns
    -------
    dict[str, str or None]
        The versions, keys in the order above.
    """
    out = {key: distribution_version(dist) for key, dist in DISTRIBUTIONS.items()}
    if out["clgp_casadi"] is None:
        out["clgp_casadi"] = __version__
    return out


def version_text() -> str:
    """The text of ``clgp --version``: one line naming the three versions.

    Returns
    -------
    str
        ``"clgp_casadi X (CasADi Y, python-control Z)"``; ``not installed`` for a missing
        python-control.
    """
    v = versions()
    return (f"clgp_casadi {v['clgp_casadi']} (CasADi {v['casadi'] or 'not installed'}, "
            f"python-control {v['python_control'] or 'not installed'})")


def plain_json(value: Any) -> Any:
    """``value`` as plain JSON values (settings, summaries): dataclasses as dicts of their fields,
    recursively.

    Tuples become lists, numpy scalars and arrays Python numbers and lists, a complex number
    ``[re, im]`` and a non-finite float None (JSON has no NaN).

    Parameters
    ----------
    value : Any
        A settings dataclass (e.g. ``SimulationSettings``), or a value inside one.

    Returns
    -------
    Any
        The same structure in dict, list, str, int, float, bool and None only.
    """
    if dataclasses.is_dataclass(value) and not isinstance(value, type):
        return {f.name: plain_json(getattr(value, f.name)) for f in dataclasses.fields(value)}
    if isinstance(value, dict):
        return {str(k): plain_json(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [plain_json(v) for v in value]
    if hasattr(value, "tolist"):  # numpy array or scalar
        return plain_json(value.tolist())
    if isinstance(value, complex):
        return [plain_json(value.real), plain_json(value.imag)]
    if isinstance(value, float) and not math.isfinite(value):
        return None
    return value


def from_plain(cls: type, data: Any) -> Any:
    """The inverse of :func:`plain_json` for a settings dataclass: ``cls(**data)``, recursively.

    Nested dataclass fields are rebuilt from their dicts, lists become tuples where the field
    is a tuple, and every value is validated by the dataclass itself (its ``__post_init__``).

    Parameters
    ----------
    cls : type
        A dataclass, e.g. ``SimulationSettings``.
    data : Any
        Its :func:`plain_json` form.

    Returns
    -------
    Any
        The instance.
    """
    import typing

    hints = typing.get_type_hints(cls)
    kwargs = {}
    for f in dataclasses.fields(cls):
        if f.name not in data:
            continue
        v, hint = data[f.name], hints.get(f.name)
        if dataclasses.is_dataclass(hint) and isinstance(v, dict):
            v = from_plain(hint, v)  # type: ignore[arg-type]
        elif isinstance(v, list) and "tuple" in str(hint).lower():
            v = tuple(tuple(e) if isinstance(e, list) else e for e in v)
        kwargs[f.name] = v
    return cls(**kwargs)
