"""PEP 562 lazy exports: a package names what it offers; a name's module loads on first use.

Keeps ``import clgp_casadi`` (and ``clgp --help``) free of python-control, matplotlib and
scipy until a name that needs them is touched, and breaks no import cycle between the
subpackages, whose ``__init__`` modules import nothing eagerly.
"""
from __future__ import annotations

import importlib
import sys
import types
from collections.abc import Callable, Mapping
from typing import Any


class _Package(types.ModuleType):
    """A package whose exported names are never shadowed by a same-named submodule.

    Importing ``clgp_casadi.design`` binds the submodule as the package attribute
    ``design``; the package exports the function ``design``, so the binding is redirected
    to the function (as an eager ``from .design import design`` in ``__init__`` would do).
    """

    _lazy_exports: Mapping[str, str] = {}

    def __setattr__(self, name: str, value: Any) -> None:
        if (isinstance(value, types.ModuleType) and name in self._lazy_exports
                and value.__name__ == f"{self.__name__}.{name}"):
            value = getattr(value, name)
        super().__setattr__(name, value)


def lazy_exports(package: str, exports: Mapping[str, str]) -> tuple[Callable[[str], Any], Callable[[], list[str]]]:
    """``(__getattr__, __dir__)`` for ``package``; ``exports`` maps a name to its module.

    The module path is absolute or relative to ``package`` (``".regression"``).

    Parameters
    ----------
    package : str
        ``__name__`` of the package; it must already be in ``sys.modules`` (call this from
        its ``__init__``). Its class is switched to one whose exported names are never
        shadowed by a same-named submodule.
    exports : Mapping[str, str]
        Exported name -> module path that defines it.

    Returns
    -------
    tuple[Callable[[str], Any], Callable[[], list[str]]]
        The module-level ``__getattr__`` (imports the name's module on first use and caches
        the value in the package globals) and ``__dir__`` (exports plus the package globals).

    Raises
    ------
    KeyError
        If ``package`` is not in ``sys.modules``.
    AttributeError
        From the returned ``__getattr__``, for a name not in ``exports``.
    """
    module_of_package = sys.modules[package]
    module_of_package.__class__ = _Package
    setattr(module_of_package, "_lazy_exports", dict(exports))  # noqa: B010 (typed as ModuleType)
    def __getattr__(name: str) -> Any:
        try:
            module = exports[name]
        except KeyError:
            raise AttributeError(f"module {package!r} has no attribute {name!r}") from None
        value = getattr(importlib.import_module(module, package), name)
        globals_of_package = importlib.import_module(package).__dict__
        globals_of_package[name] = value  # later lookups skip __getattr__
        return value

    def __dir__() -> list[str]:
        return sorted(set(exports) | set(importlib.import_module(package).__dict__))

    return __getattr__, __dir__
