"""What a campaign records besides its figures: each run's complete settings, the versions,
and the JSON summary (``summary.json``) next to ``summary.md``.

A row (``results.jsonl``) carries ``"settings"`` (:func:`run_settings`) and ``"versions"``
as nested objects; ``results.csv`` and ``results.parquet`` hold them, like ``w_final``, as
JSON text in one cell (:func:`table_cell`).  Plants are named by their name; the plant
file a run loaded, when it was a path, is ``plant_source``.
"""
from __future__ import annotations

import json
from collections.abc import Sequence
from typing import TYPE_CHECKING, Any

from clgp_casadi.versions import plain_json, versions

if TYPE_CHECKING:
    from clgp_casadi.campaign.config import RunSpec
    from clgp_casadi.campaign.result import CampaignResult


def run_settings(spec: RunSpec, x0: Sequence[float] | None, channels: int = 1) -> dict[str, Any]:
    """Every setting of one run as JSON: ``T``, ``dt``, ``seed`` first, then the rest.

    Parameters
    ----------
    spec : RunSpec
        The run.
    x0 : sequence of float or None
        The initial state drawn for it (``x0_spread`` and ``seed``), None for x(0) = 0.
    channels : int, optional
        The plant's channels (the reference is one sinusoid per channel).

    Returns
    -------
    dict[str, Any]
        ``T``, ``dt``, ``seed``, ``case``, ``gains``, ``amplitude``, ``omega``, ``reference``,
        ``x0``, ``x0_spread``, ``verify_samples``, ``verify_trajectories``, ``floor_factor``,
        and the whole ``law``, ``box`` and ``simulation`` settings.
    """
    from clgp_casadi.reference import default_reference

    s = spec.settings
    return {"T": s.T, "dt": s.dt, "seed": spec.seed, "case": spec.case, "gains": list(spec.gains),
            "amplitude": spec.amplitude, "omega": spec.omega,
            "reference": default_reference(channels, spec.amplitude, spec.omega).label,
            "x0": None if x0 is None else [float(v) for v in x0], "x0_spread": spec.x0_spread,
            "verify_samples": spec.verify_samples, "verify_trajectories": spec.verify_trajectories,
            "floor_factor": spec.floor_factor, "law": plain_json(spec.law), "box": spec.box.to_json(),
            "simulation": plain_json(s)}


def table_cell(value: Any) -> Any:
    """A row value as a CSV / Parquet cell: a dict or list as JSON text, anything else unchanged.

    Parameters
    ----------
    value : Any
        The value in the row.

    Returns
    -------
    Any
        ``json.dumps(value)`` for a dict or list, else ``value``.
    """
    return json.dumps(value) if isinstance(value, (dict, list)) else value


def summary_json(result: CampaignResult, top: int = 10) -> dict[str, Any]:
    """The campaign's summary as JSON (``summary.json``): counts, plants, the worst runs.

    Parameters
    ----------
    result : CampaignResult
        The finished (or interrupted) campaign.
    top : int, optional
        Rows in ``worst`` (default 10), in :meth:`CampaignResult.worst_first` order.

    Returns
    -------
    dict[str, Any]
        ``campaign``, ``runs``, ``planned``, ``interrupted``, ``failed``, ``all_passed``,
        ``executor``, ``workers``, ``wall_s``, ``runs_per_minute``, ``plants`` (names),
        ``worst`` (whole rows), ``settings`` (``executor``, ``workers`` and the distinct
        ``T``, ``dt``, ``seed``, ``case`` values of the runs) and ``versions``.
    """
    rows = result.rows
    failed = sum(1 for r in rows if not (r.get("status") == "ok" and r.get("passed")))

    def distinct(key: str) -> list[Any]:
        return sorted({r["settings"][key] for r in rows if "settings" in r})

    return {"campaign": result.name, "runs": len(rows), "planned": result.planned, "interrupted": result.interrupted,
            "failed": failed, "all_passed": result.all_passed, "executor": result.executor,
            "workers": result.workers, "wall_s": result.wall_s, "runs_per_minute": result.runs_per_minute,
            "plants": sorted({str(r["plant"]) for r in rows}), "worst": result.worst_first()[:top],
            "settings": {"executor": result.executor, "workers": result.workers, "T": distinct("T"),
                         "dt": distinct("dt"), "seed": distinct("seed"), "case": distinct("case")},
            "versions": versions()}
