"""What made a run, as JSON: the plant's source, the case, the design, reference, law and settings.

A generated project records its compiled-in run as ``clgp_run.json`` (:func:`run_spec`), so
that ``clgp report DIR`` can rebuild the objects (:func:`objects_of_spec`) and turn the run
``make sim`` wrote into exactly the result ``simulate`` gives for them.
"""
from __future__ import annotations

from dataclasses import asdict
from pathlib import Path
from typing import Any

from clgp_casadi.cases import Case
from clgp_casadi.control_law import LawSettings
from clgp_casadi.design import Design
from clgp_casadi.errors import ClgpError
from clgp_casadi.plant import Plant
from clgp_casadi.reference import Reference, as_reference
from clgp_casadi.settings import SimulationSettings
from clgp_casadi.versions import from_plain, plain_json, versions

#: The file a generated project records its run in.
SPEC_FILE = "clgp_run.json"


def run_spec(plant_source: str | None, plant: Plant, case: Case, design: Design, reference: Reference,
             law: LawSettings, settings: SimulationSettings) -> dict[str, Any]:
    """The JSON of one run's inputs.

    Parameters
    ----------
    plant_source : str or None
        A bundled model's name or a plant file's absolute path (None: a Plant object, which
        ``clgp report`` then needs as ``--plant``).
    plant : Plant
        The plant (its name is recorded).
    case : Case
        The case (all its flags).
    design : Design
        Gains, Q and R.
    reference : Reference
        r(t) (its formula).
    law : LawSettings
        The law settings.
    settings : SimulationSettings
        The run settings.

    Returns
    -------
    dict
        Plain JSON values.
    """
    return {"plant": plant_source, "plant_name": plant.name, "case": asdict(case),
            "design": _design_spec(design),
            "reference": reference.label, "law": plain_json(law), "settings": plain_json(settings),
            "versions": versions()}


def _design_spec(design: Design) -> dict[str, Any]:
    """Gains, Q and R; per channel (lists of the channels' values) for a multi-input design."""
    if not design.channel_designs:
        return {"gains": design.k.tolist(), "Q": design.Q.tolist(), "R": design.R}
    cs = design.channel_designs
    return {"gains": [c.k.tolist() for c in cs], "Q": [c.Q.tolist() for c in cs], "R": [c.R for c in cs]}


def objects_of_spec(spec: dict[str, Any], plant: Plant | None = None) -> dict[str, Any]:
    """The objects of a :func:`run_spec`: plant, case, design, reference, law and settings.

    Parameters
    ----------
    spec : dict
        The recorded JSON.
    plant : Plant, optional
        The plant, where the spec has no source.

    Returns
    -------
    dict
        Keys ``plant``, ``case``, ``design``, ``reference``, ``law``, ``settings``.

    Raises
    ------
    ClgpError
        If the plant cannot be found or a recorded value is invalid.
    """
    from clgp_casadi.loading import load_plant

    if plant is None:
        if not spec.get("plant"):
            raise ClgpError("plant", f"the run of {spec.get('plant_name')!r} was generated from a Plant object; "
                            "name its plant file")
        plant = load_plant(Path(spec["plant"]) if Path(spec["plant"]).suffix == ".py" else spec["plant"])
    c = spec["case"]
    case = Case(**c)
    d = spec["design"]
    return {"plant": plant, "case": case,
            "design": Design.for_plant(plant, gains=d["gains"], Q=d["Q"], R=d["R"]),
            "reference": as_reference(spec["reference"], plant.channels), "law": from_plain(LawSettings, spec["law"]),
            "settings": from_plain(SimulationSettings, spec["settings"])}
