"""Shared fixtures: every plant-related test runs over all bundled models."""
from __future__ import annotations

import sys
from pathlib import Path

import pytest

# the Python oracles of the C runtime (tests/oracles) import as `oracles`
sys.path.insert(0, str(Path(__file__).parent))

from clgp_casadi import bundled_models, load_plant

MODELS = bundled_models()


@pytest.fixture(params=MODELS)
def plant(request: pytest.FixtureRequest):  # type: ignore[no-untyped-def]
    return load_plant(request.param)


@pytest.fixture(scope="session")
def paper_plant():  # type: ignore[no-untyped-def]
    return load_plant("chowdhary2010")
