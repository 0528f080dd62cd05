"""JSON Schemas (draft 2020-12) of every JSON output, shipped with the package.

=========================  ==============================================================
``simulate``               ``clgp simulate --json``, :meth:`SimulationResult.to_json`
``reproduce``              ``clgp reproduce --json``
``verify``                 ``clgp verify --json``, :meth:`VerificationReport.to_json`
``campaign_row``           a line of a campaign's ``results.jsonl``
``campaign_summary``       a campaign's ``summary.json``
=========================  ==============================================================

``common.schema.json`` holds the shared definitions (``versions``, ``settings`` with T, dt
and seed); the schemas refer to each other by file name.  docs/reference/json.md describes
the keys.  Checking a document needs ``jsonschema`` (not a dependency of the package)::

    from clgp_casadi.schemas import validate
    validate("simulate", json.load(open("e.json")))
"""
from __future__ import annotations

import json
from functools import cache
from importlib import resources
from typing import Any

from clgp_casadi.errors import ClgpError

#: The outputs that have a schema, by name (``<name>.schema.json``).
OUTPUTS = ("simulate", "reproduce", "verify", "campaign_row", "campaign_summary")


@cache
def load_schema(name: str) -> dict[str, Any]:
    """The schema of output ``name`` (one of :data:`OUTPUTS`, or ``"common"``) as a dict.

    Parameters
    ----------
    name : str
        The output, e.g. ``"simulate"``.

    Returns
    -------
    dict[str, Any]
        The parsed ``<name>.schema.json`` (cached: do not modify it).

    Raises
    ------
    ClgpError
        For a name without a schema.
    """
    if name not in (*OUTPUTS, "common"):
        raise ClgpError("schema", f"must be one of {', '.join(OUTPUTS)}, got {name!r}")
    text = resources.files(__name__).joinpath(f"{name}.schema.json").read_text(encoding="utf-8")
    return dict(json.loads(text))


def validate(name: str, document: Any) -> None:
    """Check ``document`` against the schema of output ``name`` (needs ``jsonschema``).

    Parameters
    ----------
    name : str
        The output, one of :data:`OUTPUTS`.
    document : Any
        The parsed JSON.

    Raises
    ------
    ClgpError
        For an unknown name, or when ``jsonschema`` is not installed.
    jsonschema.ValidationError
        When the document does not match (the message names the key).
    """
    try:
        import jsonschema
        from referencing import Registry, Resource
    except ImportError:
        raise ClgpError("schema", "validating needs jsonschema: pip install jsonschema") from None
    schema = load_schema(name)
    registry: Any = Registry().with_resources(
        (load_schema(n)["$id"], Resource.from_contents(load_schema(n))) for n in (*OUTPUTS, "common"))
    jsonschema.Draft202012Validator(schema, registry=registry).validate(document)
