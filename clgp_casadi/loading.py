"""Find plants: bundled models by name, or a user's plant file defining ``make_plant()``."""
from __future__ import annotations

import importlib
import importlib.util
import pkgutil
from pathlib import Path

from clgp_casadi.errors import ClgpError
from clgp_casadi.plant import Plant

_MODELS_PACKAGE = "clgp_casadi.models"


def bundled_models() -> list[str]:
    """Names of the plants shipped in ``models/`` (the ``clgp_casadi.models`` package)."""
    pkg = importlib.import_module(_MODELS_PACKAGE)
    return sorted(m.name for m in pkgutil.iter_modules(pkg.__path__) if not m.name.startswith("_"))


def _plant_from_module(module: object, where: str) -> Plant:
    factory = getattr(module, "make_plant", None)
    if factory is None or not callable(factory):
        raise ClgpError("plant file", f"{where} does not define make_plant()")
    plant = factory()
    if not isinstance(plant, Plant):
        raise ClgpError("plant file", f"make_plant() in {where} returned {type(plant).__name__}, not clgp_casadi.Plant")
    return plant


def load_plant(name_or_path: str | Path) -> Plant:
    """Load a bundled model by name (e.g. ``"chowdhary2010"``) or a plant file by path."""
    text = str(name_or_path)
    path = Path(text)
    if text in bundled_models():
        module = importlib.import_module(f"{_MODELS_PACKAGE}.{text}")
        return _plant_from_module(module, f"model {text!r}")
    if path.suffix == ".py" or path.exists():
        if not path.is_file():
            raise ClgpError("plant", f"no such plant file: {text}")
        spec = importlib.util.spec_from_file_location(f"clgp_user_plant_{path.stem}", path)
        if spec is None or spec.loader is None:
            raise ClgpError("plant file", f"cannot import {text}")
        module = importlib.util.module_from_spec(spec)
        try:
            spec.loader.exec_module(module)
        except ClgpError:
            raise
        except Exception as exc:
            raise ClgpError("plant file", f"{text} failed to import: {type(exc).__name__}: {exc}") from None
        return _plant_from_module(module, text)
    raise ClgpError("plant", f"unknown model {text!r}; bundled: {', '.join(bundled_models())}, or give a path to a .py file")
