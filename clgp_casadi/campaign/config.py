"""Campaign configuration: the TOML file, validated, expanded into the list of runs.

A TOML file (``clgp campaign CONFIG``) names the plants and the swept values; the run
list is the Cartesian product, in this order (the run id is the position)::

    plants x cases x gains x gamma x rho x robust_mode x disturbance_scale
           x amplitude x omega x seeds

Each run simulates its case (metrics of ``clgp simulate --json``), runs the static and
pointwise checks of :func:`clgp_casadi.verification.verify` (``verify_samples`` points,
default 1e4) and the trajectory check on its own simulated run.  The seed drives
everything random: the verification samples and, if ``x0_spread > 0``, the initial state
``x0 ~ U[-x0_spread, x0_spread]^n``.  Rows are sorted by run id, so every executor
(``dask``, ``process``, ``serial``) gives the same table except the timing columns
(:data:`TIMING_COLUMNS`).  See docs/verification.md for the file format.
"""
from __future__ import annotations

import itertools
import math
import tomllib
from collections.abc import Callable, Iterable
from dataclasses import dataclass, fields, replace
from pathlib import Path
from typing import TYPE_CHECKING, Any, ParamSpec, TypeVar

from clgp_casadi.actuator import ActuatorSettings
from clgp_casadi.concurrent_learning import StackSettings
from clgp_casadi.control_law import LawSettings
from clgp_casadi.errors import ClgpError, positive_scalar
from clgp_casadi.gp.schedule import GPSchedule
from clgp_casadi.robustness import RobustSettings
from clgp_casadi.sensing import SensorSettings
from clgp_casadi.simulation import SimulationSettings
from clgp_casadi.verification.box import VerificationBox
from clgp_casadi.verification.pointwise import check_samples_memory
from clgp_casadi.verification.trajectory import DEFAULT_FLOOR_FACTOR

if TYPE_CHECKING:
    from clgp_casadi.design import Design
    from clgp_casadi.plant import Plant

#: Columns that depend on the machine and load, not on the inputs.
TIMING_COLUMNS = ("sim_wall_s", "verify_wall_s")
_SWEEP_KEYS = ("gains", "poles", "gamma", "rho", "robust_mode", "disturbance_scale", "amplitude", "omega")
_CAMPAIGN_KEYS = ("name", "plants", "cases", "seeds", "x0_spread", "verify_samples", "verify_trajectories",
                  "floor_factor")


@dataclass(frozen=True)
class RunSpec:
    """One run: everything a worker needs, as picklable values."""

    run_id: int
    plant: str
    case: str
    gains: tuple[float, ...]
    law: LawSettings
    amplitude: float
    omega: float
    seed: int
    x0_spread: float
    settings: SimulationSettings
    verify_samples: int
    verify_trajectories: bool
    box: VerificationBox
    floor_factor: float


@dataclass(frozen=True)
class CampaignConfig:
    """A validated campaign: the run list and where it came from."""

    name: str
    runs: tuple[RunSpec, ...]
    #: Largest (order, m) over the plants: sizes the memory check of ``verify_samples``.
    plant_size: tuple[int, int] = (1, 1)

    def with_verify_samples(self, n: int) -> CampaignConfig:
        """This campaign with every run's ``verify_samples`` set to ``n``.

        Parameters
        ----------
        n : int
            Pointwise samples per run, an integer >= 1.

        Returns
        -------
        CampaignConfig
            A copy with the new sample count.

        Raises
        ------
        ClgpError
            Naming ``verify_samples``, if ``n`` is not an integer >= 1 or the samples would not
            fit in memory for the largest plant (:func:`~clgp_casadi.verification.pointwise.check_samples_memory`).
        """
        if isinstance(n, bool) or not isinstance(n, int) or n < 1:
            raise ClgpError("verify_samples", f"must be an integer >= 1, got {n!r}")
        _wrap("verify_samples", check_samples_memory, n, *self.plant_size)
        return replace(self, runs=tuple(replace(r, verify_samples=n) for r in self.runs))


# -- configuration --------------------------------------------------------------------
def _as_list(key: str, value: Any) -> list[Any]:
    out = value if isinstance(value, list) else [value]
    if not out:
        raise ClgpError(key, "must not be an empty list")
    return out


def _check_keys(table: str, data: dict[str, Any], allowed: Iterable[str]) -> None:
    allowed = tuple(allowed)
    for k in data:
        if k not in allowed:
            raise ClgpError(f"{table}.{k}", f"unknown key (allowed: {', '.join(allowed)})")


def _numbers(key: str, values: list[Any]) -> list[float]:
    for v in values:
        if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
            raise ClgpError(key, f"entries must be finite numbers, got {v!r}")
    return [float(v) for v in values]


def _dataclass_from(table: str, cls: type, data: dict[str, Any], **extra: Any) -> Any:
    if not isinstance(data, dict):
        raise ClgpError(table, f"must be a table ([{table}]), got {data!r}")
    names = [f.name for f in fields(cls) if f.name not in extra]
    _check_keys(table, data, names)
    try:
        return cls(**data, **extra)
    except ClgpError as exc:
        # Settings name their fields for humans ("gp window"); map back to the TOML key.
        match = [n for n in names if exc.field in (n, n.replace("_", " ")) or exc.field.endswith(" " + n)]
        raise ClgpError(f"{table}.{match[0] if match else exc.field}", exc.problem) from None
    except TypeError as exc:
        raise ClgpError(table, str(exc)) from None


_P = ParamSpec("_P")
_T = TypeVar("_T")


def _wrap(key: str, fn: Callable[_P, _T], *args: _P.args, **kwargs: _P.kwargs) -> _T:
    """``fn(*args, **kwargs)``, with a ClgpError's field reported under ``key``."""
    try:
        return fn(*args, **kwargs)
    except ClgpError as exc:
        raise ClgpError(key, f"{exc.field}: {exc.problem}") from None


def parse_config(data: dict[str, Any], base: Path | None = None) -> CampaignConfig:
    """Validate a parsed TOML dictionary and expand it into the run list.

    Parameters
    ----------
    data : dict
        The parsed TOML: tables ``[campaign]`` (required: ``plants``), ``[sweep]``,
        ``[simulation]`` (with ``[simulation.stack]``, ``[simulation.gp]``) and ``[box]``.
    base : Path, optional
        Directory that relative plant-file paths are resolved against.

    Returns
    -------
    CampaignConfig
        One :class:`RunSpec` per element of plants x cases x gains x laws x settings x
        amplitudes x omegas x seeds.

    Raises
    ------
    ClgpError
        The first invalid entry, named by its table and key.
    """
    from clgp_casadi.design import design

    if not isinstance(data, dict):
        raise ClgpError("config", f"must be a dictionary (a parsed TOML file), got {type(data).__name__}")
    _check_keys("config", data, ("campaign", "sweep", "simulation", "box"))
    for table in ("sweep", "simulation", "box"):
        if not isinstance(data.get(table, {}), dict):
            raise ClgpError(table, f"must be a table ([{table}]), got {data[table]!r}")
    camp = data.get("campaign")
    if not isinstance(camp, dict):
        raise ClgpError("campaign", "the config needs a [campaign] table with at least `plants`")
    _check_keys("campaign", camp, _CAMPAIGN_KEYS)
    sweep = data.get("sweep", {})
    _check_keys("sweep", sweep, _SWEEP_KEYS)
    plants = _plants(camp, base)
    c = _campaign_options(camp, plants)
    plant_size = c["plant_size"]
    base_settings, box = _simulation_and_box(data)
    gains_entries, poles, laws, settings, amps, omegas = _sweep_values(sweep, base_settings)
    orders = {plant.n for _, plant in plants}
    for entry in gains_entries:
        if isinstance(entry, list) and len(entry) not in orders:
            raise ClgpError("sweep.gains", f"{entry} has {len(entry)} entries but the plants have order "
                            f"{' or '.join(map(str, sorted(orders)))}: a gains list applies to plants of its length")
    runs: list[RunSpec] = []
    for name, plant in plants:
        ks = _gain_list(plant, gains_entries, poles, design)
        for case, k, law, st, a, o, seed in itertools.product(c["cases"], ks, laws, settings, amps, omegas,
                                                              c["seeds"]):
            runs.append(RunSpec(run_id=len(runs), plant=name, case=case, gains=k, law=law, amplitude=a, omega=o,
                                seed=int(seed), x0_spread=c["x0_spread"], settings=st,
                                verify_samples=c["verify_samples"], verify_trajectories=c["verify_trajectories"],
                                box=box, floor_factor=c["floor_factor"]))
    for st in settings:
        _wrap("simulation", st.check_size, *plant_size)
    return CampaignConfig(name=str(camp.get("name", "campaign")), runs=tuple(runs), plant_size=plant_size)


def _plants(camp: dict[str, Any], base: Path | None) -> list[tuple[str, Plant]]:
    """``campaign.plants``: (name as given, loaded Plant); relative .py paths from ``base``."""
    from clgp_casadi.loading import load_plant

    if "plants" not in camp:
        raise ClgpError("campaign.plants", "is required (a list of model names or plant files)")
    plants = []
    for p in _as_list("campaign.plants", camp["plants"]):
        if not isinstance(p, str):
            raise ClgpError("campaign.plants", f"entries must be strings, got {p!r}")
        path = Path(p)
        if base is not None and path.suffix == ".py" and not path.is_absolute():
            p = str(base / path)
        plants.append((p, _wrap("campaign.plants", load_plant, p)))
    return plants


def _campaign_options(camp: dict[str, Any], plants: list[tuple[str, Plant]]) -> dict[str, Any]:
    """The run options of ``[campaign]``: cases, seeds, x0 spread, verification settings."""
    from clgp_casadi.cases import CASES

    cases = _as_list("campaign.cases", camp.get("cases", ["e"]))
    for c in cases:
        if not isinstance(c, str) or c not in CASES:
            raise ClgpError("campaign.cases", f"entries must be one of {', '.join(CASES)}, got {c!r}")
    seeds = _as_list("campaign.seeds", camp.get("seeds", [0]))
    if any(isinstance(s, bool) or not isinstance(s, int) or s < 0 for s in seeds):
        raise ClgpError("campaign.seeds", f"must be integers >= 0, got {seeds!r}")
    x0_spread = _numbers("campaign.x0_spread", [camp.get("x0_spread", 0.0)])[0]
    if x0_spread < 0:
        raise ClgpError("campaign.x0_spread", f"must be >= 0, got {x0_spread}")
    n_verify = camp.get("verify_samples", 10_000)
    if isinstance(n_verify, bool) or not isinstance(n_verify, int) or n_verify < 1:
        raise ClgpError("campaign.verify_samples", f"must be an integer >= 1, got {n_verify!r}")
    plant_size = (max(p.n for _, p in plants), max(p.m for _, p in plants))
    _wrap("campaign.verify_samples", check_samples_memory, n_verify, *plant_size)
    traj = camp.get("verify_trajectories", True)
    if not isinstance(traj, bool):
        raise ClgpError("campaign.verify_trajectories", f"must be true or false, got {traj!r}")
    floor_factor = _wrap("campaign.floor_factor", positive_scalar, "floor_factor",  # as --floor-factor
                         _numbers("campaign.floor_factor", [camp.get("floor_factor", DEFAULT_FLOOR_FACTOR)])[0],
                         allow_zero=True)
    return {"cases": cases, "seeds": seeds, "x0_spread": x0_spread, "verify_samples": n_verify,
            "plant_size": plant_size, "verify_trajectories": traj, "floor_factor": floor_factor}


def _simulation_and_box(data: dict[str, Any]) -> tuple[SimulationSettings, VerificationBox]:
    """``[simulation]`` (with its stack, gp, sensors and actuator sub-tables) and ``[box]`` as settings values."""
    sim = dict(data.get("simulation", {}))
    sub = {"stack": (StackSettings, sim.pop("stack", {})), "gp": (GPSchedule, sim.pop("gp", {})),
           "sensors": (SensorSettings, sim.pop("sensors", {})), "actuator": (ActuatorSettings, sim.pop("actuator", {}))}
    nested = {k: _dataclass_from(f"simulation.{k}", cls, d) for k, (cls, d) in sub.items()}
    if "x0" in sim or "disturbance_scale" in sim:
        raise ClgpError("simulation", "x0 and disturbance_scale are set by campaign.x0_spread and "
                        "sweep.disturbance_scale")
    base_settings = _dataclass_from("simulation", SimulationSettings, sim, x0=None, **nested)
    box = _dataclass_from("box", VerificationBox, {k: tuple(v) if isinstance(v, list) else v
                                                   for k, v in data.get("box", {}).items()})
    return base_settings, box


def _sweep_values(sweep: dict[str, Any], base_settings: SimulationSettings) -> tuple[Any, ...]:
    """``[sweep]``: gain entries, poles, laws, settings, amplitudes, omegas (defaults: the
    settings dataclasses' and ``Reference.sinusoid``'s)."""
    import inspect

    from clgp_casadi.reference import Reference

    law0, robust0 = LawSettings(), RobustSettings()
    sinusoid = inspect.signature(Reference.sinusoid).parameters
    gains_entries = _as_list("sweep.gains", sweep["gains"]) if "gains" in sweep else (
        [] if "poles" in sweep else ["default"])
    poles = _numbers("sweep.poles", _as_list("sweep.poles", sweep.get("poles", []))) if "poles" in sweep else []
    gammas = _numbers("sweep.gamma", _as_list("sweep.gamma", sweep.get("gamma", law0.gamma)))
    rhos = _numbers("sweep.rho", _as_list("sweep.rho", sweep.get("rho", robust0.rho)))
    modes = _as_list("sweep.robust_mode", sweep.get("robust_mode", robust0.mode))
    scales = _numbers("sweep.disturbance_scale", _as_list("sweep.disturbance_scale",
                                                          sweep.get("disturbance_scale",
                                                                    base_settings.disturbance_scale)))
    amps = _numbers("sweep.amplitude", _as_list("sweep.amplitude",
                                                sweep.get("amplitude", sinusoid["amplitude"].default)))
    omegas = _numbers("sweep.omega", _as_list("sweep.omega", sweep.get("omega", sinusoid["omega"].default)))
    for g in gammas:
        _wrap("sweep.gamma", LawSettings, gamma=g)
    for r in rhos:
        _wrap("sweep.rho", RobustSettings, rho=r)
    for mo in modes:
        _wrap("sweep.robust_mode", RobustSettings, mode=mo)
    laws = [LawSettings(g, RobustSettings(rho=r, mode=mo)) for g in gammas for r in rhos for mo in modes]
    for a in amps:
        _wrap("sweep.amplitude", Reference.sinusoid, a, 1.0)
    for o in omegas:
        _wrap("sweep.omega", Reference.sinusoid, 1.0, o)
    settings = [_wrap("sweep.disturbance_scale", replace, base_settings, disturbance_scale=s) for s in scales]
    return gains_entries, poles, laws, settings, amps, omegas


def _gain_list(plant: Plant, entries: list[Any], poles: list[float],
               design: Callable[..., Design]) -> list[tuple[float, ...]]:
    """Resolved gain vectors for one plant: "default", the lists of length n (the order; the
    caller has checked that every list fits some plant), all poles at p."""
    out: list[tuple[float, ...]] = []
    for g in entries:
        if g == "default":
            out.append(tuple(_wrap("sweep.gains", design, plant).k.tolist()))
        elif isinstance(g, list):
            if len(g) == plant.n:
                k = _numbers("sweep.gains", g)
                out.append(tuple(_wrap("sweep.gains", design, plant, gains=k).k.tolist()))
        else:
            raise ClgpError("sweep.gains", f"entries must be \"default\" or a list of numbers, got {g!r}")
    for p in poles:
        out.append(tuple(_wrap("sweep.poles", design, plant, poles=[p] * plant.n).k.tolist()))
    if not out:
        raise ClgpError("sweep.gains", f"no entry fits plant {plant.name} of order {plant.n}")
    return list(dict.fromkeys(out))


def load_config(path: str | Path) -> CampaignConfig:
    """Read and validate a campaign TOML file.

    Parameters
    ----------
    path : str or Path
        The TOML file; relative plant file (.py) paths in it are taken from its directory.

    Returns
    -------
    CampaignConfig
        The validated run list (see :func:`parse_config`).

    Raises
    ------
    ClgpError
        If the file does not exist, cannot be read, is not UTF-8, is not valid TOML, or its
        contents are invalid.
    """
    p = Path(path)
    if not p.is_file():
        raise ClgpError("config", f"no such file: {p}")
    try:
        data = tomllib.loads(p.read_text(encoding="utf-8"))
    except tomllib.TOMLDecodeError as exc:
        raise ClgpError("config", f"{p} is not valid TOML: {exc}") from None
    except UnicodeDecodeError as exc:  # TOML is UTF-8 by definition
        raise ClgpError("config", f"{p} is not UTF-8 text (byte {exc.start}: {exc.reason}); TOML files are "
                        "UTF-8") from None
    except OSError as exc:
        raise ClgpError("config", f"cannot read {p}: {exc.strerror or exc}") from None
    return parse_config(data, base=p.parent)


