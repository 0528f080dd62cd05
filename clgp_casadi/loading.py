"""Find plants: bundled models by name, or a user's plant file defining ``make_plant()``."""
from __future__ import annotations

import contextlib
import importlib.util
import os
import pkgutil
import threading
import weakref
from collections.abc import Iterator
from pathlib import Path

from clgp_casadi.errors import ClgpError
from clgp_casadi.plant import Plant

_MODELS_PACKAGE = "clgp_casadi.models"


def models_directory() -> Path:
    """Where the bundled plants live: the installed ``clgp_casadi.models`` package, or
    ``models/`` beside the package in a source checkout that is not installed."""
    try:
        spec = importlib.util.find_spec(_MODELS_PACKAGE)
    except ModuleNotFoundError:
        spec = None
    if spec is not None and spec.submodule_search_locations:
        return Path(list(spec.submodule_search_locations)[0])
    return Path(__file__).resolve().parent.parent / "models"


def bundled_models() -> list[str]:
    """Names of the plants shipped in ``models/`` (the ``clgp_casadi.models`` package)."""
    return sorted(m.name for m in pkgutil.iter_modules([str(models_directory())]) if not m.name.startswith("_"))


class _ExitCalled(BaseException):
    """Raised in place of ``os._exit(code)`` while a plant file runs (it would end the process silently)."""

    def __init__(self, code: object) -> None:
        super().__init__(code)
        self.code = code


#: The process's own os._exit, saved once: the guard below may be entered by several threads.
_REAL_EXIT = os._exit
_GUARD = threading.local()  # per thread: how deep inside plant code, and in which process
_GUARD_LOCK = threading.Lock()
_guard_depth = 0


def _exit_or_refuse(code: int = 0) -> None:
    """``os._exit`` while the guard is installed: refused in a thread that runs plant code (of
    this process), the real exit everywhere else (other threads, a child forked meanwhile)."""
    if getattr(_GUARD, "depth", 0) > 0 and getattr(_GUARD, "pid", None) == os.getpid():
        raise _ExitCalled(code)
    _REAL_EXIT(code)


@contextlib.contextmanager
def _no_hard_exit() -> Iterator[None]:
    """``os._exit`` (also as ``posix._exit``) raises :class:`_ExitCalled` while user code runs.

    Thread-safe and reentrant: the wrapper is installed while any thread is inside and the
    saved original is put back when the last one leaves (two threads loading plants at once
    must not leave the wrapper behind), and it refuses only in the threads that run plant code.
    """
    import posix

    global _guard_depth
    with _GUARD_LOCK:
        if _guard_depth == 0:
            os._exit = posix._exit = _exit_or_refuse  # type: ignore[assignment]
        _guard_depth += 1
    _GUARD.depth, _GUARD.pid = getattr(_GUARD, "depth", 0) + 1, os.getpid()
    try:
        yield
    finally:
        _GUARD.depth -= 1
        with _GUARD_LOCK:
            _guard_depth -= 1
            if _guard_depth == 0:
                os._exit = posix._exit = _REAL_EXIT


def _import_file(path: Path, module_name: str) -> object:
    spec = importlib.util.spec_from_file_location(module_name, path)
    if spec is None or spec.loader is None:
        raise ClgpError("plant file", f"cannot import {path}")
    module = importlib.util.module_from_spec(spec)
    try:
        with _no_hard_exit():
            spec.loader.exec_module(module)
    except (ClgpError, KeyboardInterrupt):  # Ctrl-C stays an interrupt (exit 130)
        raise
    except BaseException as exc:  # noqa: BLE001 - SystemExit, os._exit, BaseException: one line, not a traceback
        raise ClgpError("plant file", f"{path} failed to import: {_describe(exc)}") from None
    return module


def _describe(exc: BaseException) -> str:
    if isinstance(exc, SystemExit):
        return f"it called sys.exit({exc.code!r})"
    if isinstance(exc, _ExitCalled):
        return f"it called os._exit({exc.code!r})"
    return f"{type(exc).__name__}: {exc}" if str(exc) else type(exc).__name__


def _plant_from_module(module: object, where: str) -> Plant:
    factory = getattr(module, "make_plant", None)
    if factory is None or not callable(factory):
        raise ClgpError("plant file", f"{where} does not define make_plant()")
    try:
        with _no_hard_exit():
            plant = factory()
    except (ClgpError, KeyboardInterrupt):
        raise
    except BaseException as exc:  # noqa: BLE001 - as at import
        raise ClgpError("plant file", f"make_plant() in {where} failed: {_describe(exc)}") from None
    if not isinstance(plant, Plant):
        raise ClgpError("plant file", f"make_plant() in {where} returned {type(plant).__name__}, not clgp_casadi.Plant")
    return plant


def load_plant(name_or_path: str | Path) -> Plant:
    """Load a bundled model by name (e.g. ``"chowdhary2010"``) or a plant file by path.

    Parameters
    ----------
    name_or_path : str or Path
        A name of :func:`bundled_models` or a ``.py`` file defining ``make_plant() -> Plant``.

    Returns
    -------
    Plant

    Raises
    ------
    ClgpError
        Unknown model, a missing or failing file, or ``make_plant`` not returning a Plant.
    """
    if not isinstance(name_or_path, (str, Path)):
        raise ClgpError("plant", f"must be a model name or a path, got {type(name_or_path).__name__}")
    text = str(name_or_path)
    path = Path(text)
    if text in bundled_models():
        module = _import_file(models_directory() / f"{text}.py", f"{_MODELS_PACKAGE}.{text}")
        return _remember(_plant_from_module(module, f"model {text!r}"), text)
    if path.suffix == ".py" or path.exists():
        if not path.is_file():
            raise ClgpError("plant", f"no such plant file: {text}")
        return _remember(_plant_from_module(_import_file(path, f"clgp_user_plant_{path.stem}"), text),
                         str(path.resolve()))
    raise ClgpError("plant", f"unknown model {text!r}; bundled: {', '.join(bundled_models())}, "
                    "or give a path to a .py file")


#: The source each loaded Plant came from (weakly held: a Plant is a value, the record follows it).
_SOURCES: dict[int, tuple[weakref.ref[Plant], str]] = {}


def _remember(plant: Plant, source: str) -> Plant:
    key = id(plant)

    def forget(_ref: weakref.ref[Plant]) -> None:
        _SOURCES.pop(key, None)

    _SOURCES[key] = (weakref.ref(plant, forget), source)
    return plant


def plant_source(plant: Plant) -> str | None:
    """Where :func:`load_plant` loaded ``plant`` from: a bundled name or a file's absolute path.

    Parameters
    ----------
    plant : Plant
        A plant.

    Returns
    -------
    str or None
        The source, or None for a Plant built in the caller's code.
    """
    entry = _SOURCES.get(id(plant))
    return entry[1] if entry is not None and entry[0]() is plant else None
