"""A corpus of bad and edge inputs: plant files, CLI options, campaign configs, API calls.

Every entry either ends in a clear error (``clgp`` exit 2 and one line on stderr naming the
field; ``ClgpError`` naming the argument from the API), a clean divergence stop (exit 3
with the time and state), or a correct result.  No entry may end in a traceback, and no
bad input may be reported as success.
"""
from __future__ import annotations

import math
import os
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from clgp_casadi.cli import main
from clgp_casadi.errors import ClgpError

PLANT_FILE = """\
import casadi as ca
import sys
from clgp_casadi import Plant

{prelude}

def make_plant():
    {body}
    return Plant(name={name!r}, order=2,
                 regressor=lambda x: [ca.sin(x[0]), ca.fabs(x[1]) * x[0], ca.exp(x[0] * x[1])],
                 w_true=[1.0, -1.0, 0.5], disturbance={disturbance})
"""


def plant_file(tmp: Path, *, name: str = "user_plant", disturbance: str = "lambda x, t: ca.cos(x[0]) + x[1]",
               prelude: str = "", body: str = "pass") -> str:
    path = tmp / "plant_file.py"
    path.write_text(PLANT_FILE.format(name=name, disturbance=disturbance, prelude=prelude, body=body))
    return str(path)


CAMPAIGN = """\
[campaign]
plants = ["chowdhary2010"]
cases = ["a"]
verify_samples = 200
{campaign}

[simulation]
T = 0.2

{rest}
"""


def campaign_file(tmp: Path, rest: str = "", campaign: str = "") -> str:
    path = tmp / "sweep.toml"
    path.write_text(CAMPAIGN.format(rest=rest, campaign=campaign))
    return str(path)


@dataclass(frozen=True)
class Cli:
    """``clgp ARGV``; ``{tmp}`` in an argument is the test's directory, ``{plant:...}`` a plant file
    (keyword arguments of :func:`plant_file`), ``{campaign}`` the campaign file of ``toml``."""

    argv: tuple[str, ...]
    exit: int
    needle: str = ""
    plant: dict[str, str] | None = None
    toml: str | None = None
    toml_campaign: str = ""


@dataclass(frozen=True)
class Api:
    """``call(tmp)`` raises ClgpError whose field contains ``field`` (or, with ``field=None``,
    returns normally and ``call`` checks the result itself)."""

    call: Callable[[Path], Any]
    field: str | None


def _paper() -> Any:
    from clgp_casadi import load_plant
    return load_plant("chowdhary2010")


def _plant(**kw: Any) -> Any:
    import casadi as ca

    from clgp_casadi import Plant
    args: dict[str, Any] = {"name": "p", "order": 2, "regressor": lambda x: [ca.sin(x[0]), x[1]],
                            "w_true": [1.0, 2.0]}
    args.update(kw)
    return Plant(**args)


def _gp_1d(_: Path) -> None:
    """fit reads a 1-D X as N points of dimension 1; predict must read it the same way."""
    from clgp_casadi.gp.regression import GaussianProcess
    X = np.linspace(-1, 1, 8)
    gp = GaussianProcess().fit(X, np.sin(X))
    mu_1d = np.asarray(gp.predict(X[:5]))
    mu_2d = np.asarray(gp.predict(X[:5, None]))
    assert mu_1d.shape == (5,)
    np.testing.assert_array_equal(mu_1d, mu_2d)


def _constant_disturbance(_: Path) -> None:
    p = _plant(disturbance=0.5)
    assert float(ca_eval(p.d)) == 0.5


def ca_eval(expr: Any) -> Any:
    import casadi as ca
    return ca.evalf(expr)


def _poles_only_sweep(tmp: Path) -> None:
    from clgp_casadi.campaign.config import load_config
    cfg = load_config(campaign_file(tmp, "[sweep]\npoles = [-2.0, -4.0]"))
    assert [r.gains for r in cfg.runs] == [(4.0, 4.0), (16.0, 8.0)]  # (s + p)^2 = s^2 + 2p s + p^2


def _sim(**kw: Any) -> Any:
    from clgp_casadi.simulation import SimulationSettings, simulate
    kw.setdefault("settings", SimulationSettings(T=0.1))
    plant = kw.pop("plant", None) or _paper()
    return simulate(plant, **kw)


def _typed_tables(tmp: Path) -> None:
    """[simulation.sensors] and [simulation.actuator] become the settings dataclasses of every run."""
    from clgp_casadi.actuator import ActuatorSettings
    from clgp_casadi.campaign.config import load_config
    from clgp_casadi.sensing import SensorSettings
    tables = "[simulation.sensors]\nmeas_noise = [0.001]\n[simulation.actuator]\nu_max = 50.0"
    cfg = load_config(campaign_file(tmp, tables))
    assert cfg.runs[0].settings.sensors == SensorSettings(meas_noise=(0.001,))
    assert cfg.runs[0].settings.actuator == ActuatorSettings(u_max=50.0)


_SETTINGS = {"SimulationSettings": "simulation", "ActuatorSettings": "actuator", "LawSettings": "control_law",
             "RobustSettings": "robustness", "SensorSettings": "sensing", "VerificationBox": "verification.box",
             "GPSchedule": "gp.schedule"}


def _api(name: str, **kw: Any) -> Any:
    """Construct the settings dataclass ``name`` (a key of _SETTINGS) with ``kw``."""
    import importlib
    return getattr(importlib.import_module(f"clgp_casadi.{_SETTINGS[name]}"), name)(**kw)


SIM = ("simulate", "chowdhary2010", "--case", "a", "--T", "0.2")
SIM_FILE = ("simulate", "{plantfile}", "--case", "a", "--T", "0.2")
CAMP = ("campaign", "{campaign}", "--out", "{tmp}/o", "--executor", "serial", "--no-progress")
LONG_NAME = "p" * 300
CORPUS: dict[str, Cli | Api] = {
    # --- verify -----------------------------------------------------------------------------
    "verify box-e 0": Cli(("verify", "chowdhary2010", "--box-e", "0", "--samples", "100", "--no-trajectories"),
                          2, "box e"),
    "verify box-e nan": Cli(("verify", "chowdhary2010", "--box-e", "nan", "--no-trajectories"), 2, "box e"),
    "verify box-d reversed": Cli(("verify", "chowdhary2010", "--box-d", "2,-2", "--no-trajectories"), 2, "box d"),
    "verify samples 0": Cli(("verify", "chowdhary2010", "--samples", "0", "--no-trajectories"), 2, "samples"),
    "verify samples 1e9": Cli(("verify", "chowdhary2010", "--samples", "1000000000", "--no-trajectories"),
                              2, "samples"),
    "verify cases z": Cli(("verify", "chowdhary2010", "--cases", "z", "--samples", "10"), 2, "case"),
    "verify T 1e308": Cli(("verify", "chowdhary2010", "--T", "1e308", "--samples", "10"), 2, "T"),
    "verify seed -1": Cli(("verify", "chowdhary2010", "--seed", "-1", "--samples", "10"), 2, "seed"),
    # refused before any run is simulated, and also when none is (it used to pass with exit 0)
    "verify sampled-tolerance -1": Cli(("verify", "chowdhary2010", "--sampled-tolerance", "-1", "--samples", "10",
                                        "--no-trajectories"), 2, "sampled_loop tolerance"),
    "verify floor-factor -1": Cli(("verify", "chowdhary2010", "--floor-factor", "-1", "--samples", "10"),
                                  2, "floor"),
    # --- design options ---------------------------------------------------------------------
    "poles unpaired complex": Cli(("simulate", "chowdhary2010", "--case", "a", "--T", "0.1", "--poles=-1+2j,-3"),
                                  2, "poles"),
    "poles documented form": Cli(("simulate", "chowdhary2010", "--case", "a", "--T", "0.1", "--poles", "-2,-3"),
                                 0),
    "poles documented form order 3": Cli(("simulate", "dc_motor_pendulum", "--case", "a", "--T", "0.1",
                                          "--poles", "-2,-3,-4"), 0),
    "gains leading minus": Cli(("simulate", "chowdhary2010", "--case", "a", "--gains", "-1,2"), 2, "gains"),
    "gains wrong length": Cli(("simulate", "chowdhary2010", "--case", "a", "--gains", "1,2,3"), 2, "gains"),
    "gains nan": Cli(("simulate", "chowdhary2010", "--case", "a", "--gains", "nan,2"), 2, "gains"),
    "rho nan": Cli(("simulate", "chowdhary2010", "--case", "a", "--rho", "nan"), 2, "rho"),
    "gamma negative": Cli(("simulate", "chowdhary2010", "--case", "a", "--gamma", "-1"), 2, "gamma"),
    "codegen gains leading minus": Cli(("codegen", "chowdhary2010", "--out", "{tmp}/c", "--gains", "-1,2"),
                                       2, "gains"),
    "codegen u-max 0": Cli(("codegen", "chowdhary2010", "--out", "{tmp}/c", "--u-max", "0"), 2, "u-max"),
    "codegen delay negative": Cli(("codegen", "chowdhary2010", "--out", "{tmp}/c", "--delay", "-1"), 2, "delay"),
    "constant reference": Cli(("simulate", "chowdhary2010", "--case", "e", "--T", "0.3", "--reference", "0"), 0),
    "reference not an expression": Cli(("simulate", "chowdhary2010", "--case", "a", "--reference", "sin("), 2,
                                       "reference"),
    # --- run sizes ----------------------------------------------------------------------------
    "T 1e9": Cli(("simulate", "chowdhary2010", "--case", "a", "--T", "1e9"), 2, "T"),
    "dt 1e-12": Cli(("simulate", "chowdhary2010", "--case", "a", "--dt", "1e-12"), 2, "dt"),
    "T nan": Cli(("simulate", "chowdhary2010", "--case", "a", "--T", "nan"), 2, "T"),
    "stack size 0": Cli(("simulate", "chowdhary2010", "--case", "a", "--stack-size", "0"), 2, "stack"),
    "codegen gp-points 100000": Cli(("codegen", "chowdhary2010", "--out", "{tmp}/c", "--gp-points", "100000"),
                                    2, "gp-points"),
    "codegen gp-points 0": Cli(("codegen", "chowdhary2010", "--out", "{tmp}/c", "--gp-points", "0"),
                               2, "gp"),
    # dt = 0.2 s: x2 reaches 3.6e4 by 0.6 s and exp(x1 x2) overflows the measured acceleration:
    # the step faults (exit 3) before |x| passes the bound, naming the non-finite quantity
    "divergence with the GP active": Cli(("simulate", "chowdhary2010", "--case", "e", "--dt", "0.2"),
                                         3, "became non-finite"),
    # --- output paths -------------------------------------------------------------------------
    "json into a directory": Cli(("simulate", "chowdhary2010", "--case", "a", "--T", "0.1", "--json", "{tmp}"),
                                 2, "json"),
    "json under /proc": Cli(("simulate", "chowdhary2010", "--case", "a", "--T", "0.1", "--json",
                             "/proc/x/f.json"), 2, "json"),
    "json under a file": Cli(("simulate", "chowdhary2010", "--case", "a", "--T", "0.1", "--json",
                              "{tmp}/plant_file.py/f.json"), 2, "json", plant={}),
    "plot into a directory": Cli(("simulate", "chowdhary2010", "--case", "a", "--T", "0.1", "--plot", "{tmp}"),
                                 2, "plot"),
    "plot unknown format": Cli(("simulate", "chowdhary2010", "--case", "a", "--T", "0.1", "--plot",
                                "{tmp}/f.xyz"), 2, "plot"),
    "verify json into a directory": Cli(("verify", "chowdhary2010", "--samples", "10", "--no-trajectories",
                                         "--json", "{tmp}"), 2, "json"),
    "verify plot unknown format": Cli(("verify", "chowdhary2010", "--samples", "10", "--no-trajectories",
                                       "--plot", "{tmp}/v.xyz"), 2, "plot"),
    "reproduce out is a file": Cli(("reproduce", "--out", "{tmp}/plant_file.py"), 2, "out", plant={}),
    "reproduce json under a file": Cli(("reproduce", "--out", "{tmp}/f", "--json", "{tmp}/plant_file.py/r.json"),
                                       2, "json", plant={}),
    "campaign out is a file": Cli(("campaign", "{campaign}", "--out", "{tmp}/plant_file.py", "--executor",
                                   "serial"), 2, "out", plant={}, toml=""),
    "codegen out is a file": Cli(("codegen", "chowdhary2010", "--out", "{tmp}/plant_file.py"), 2, "out",
                                 plant={}),
    # --- scheduler ----------------------------------------------------------------------------
    "scheduler not a url": Cli(("campaign", "{campaign}", "--out", "{tmp}/o", "--scheduler", "not a url"),
                               2, "scheduler", toml=""),
    "scheduler nothing listening": Cli(("campaign", "{campaign}", "--out", "{tmp}/o", "--scheduler",
                                        "tcp://127.0.0.1:9", "--scheduler-timeout", "2"), 2, "scheduler", toml=""),
    "scheduler unresolvable host": Cli(("campaign", "{campaign}", "--out", "{tmp}/o", "--scheduler",
                                        "tcp://no-such-host.invalid:8786", "--scheduler-timeout", "2"),
                                       2, "scheduler", toml=""),
    "scheduler with process executor": Cli(("campaign", "{campaign}", "--out", "{tmp}/o", "--scheduler",
                                            "tcp://127.0.0.1:9", "--executor", "process"), 2, "scheduler", toml=""),
    # --- campaign configs ---------------------------------------------------------------------
    "campaign box e = 0": Cli(("campaign", "{campaign}", "--out", "{tmp}/o", "--executor", "serial"),
                              2, "box.e", toml="[box]\ne = 0"),
    "campaign gains of the wrong length": Cli(("campaign", "{campaign}", "--out", "{tmp}/o", "--executor",
                                               "serial"), 2, "sweep.gains", toml="[sweep]\ngains = [[20,20],[1,2,3]]"),
    "campaign sweep = 5": Cli(("campaign", "{campaign}", "--out", "{tmp}/o", "--executor", "serial"),
                              2, "sweep", toml="sweep = 5"),
    "campaign simulation = 5": Cli(("campaign", "{campaign}", "--out", "{tmp}/o", "--executor", "serial"),
                                   2, "simulation", toml="box = 5"),
    "campaign simulation.gp = 5": Api(lambda _: __import__("clgp_casadi.campaign.config").campaign.config.parse_config(
        {"campaign": {"plants": ["chowdhary2010"]}, "simulation": {"gp": 5}}), "simulation.gp"),
    "campaign box small_e_fraction = 'x'": Api(
        lambda _: __import__("clgp_casadi.campaign.config").campaign.config.parse_config(
            {"campaign": {"plants": ["chowdhary2010"]}, "box": {"small_e_fraction": "x"}}), "box"),
    "campaign cases = [[1, 2]]": Api(lambda _: __import__("clgp_casadi.campaign.config").campaign.config.parse_config(
        {"campaign": {"plants": ["chowdhary2010"], "cases": [[1, 2]]}}), "campaign.cases"),
    "campaign gains = 5": Cli(("campaign", "{campaign}", "--out", "{tmp}/o", "--executor", "serial"),
                              2, "sweep.gains", toml="[sweep]\ngains = 5"),
    "campaign poles complex": Cli(("campaign", "{campaign}", "--out", "{tmp}/o", "--executor", "serial"),
                                  2, "sweep.poles", toml="[sweep]\npoles = [\"-1+2j\"]"),
    "campaign seeds negative": Cli(("campaign", "{campaign}", "--out", "{tmp}/o", "--executor", "serial"),
                                   2, "campaign.seeds", toml="", toml_campaign="seeds = [-1]"),
    "campaign verify-samples 1e9": Cli(("campaign", "{campaign}", "--out", "{tmp}/o", "--executor", "serial",
                                        "--verify-samples", "1000000000"), 2, "samples", toml=""),
    "campaign workers 0": Cli(("campaign", "{campaign}", "--out", "{tmp}/o", "--executor", "process",
                               "--workers", "0"), 2, "workers", toml=""),
    "campaign missing file": Cli(("campaign", "{tmp}/none.toml"), 2, "config"),
    "campaign poles only": Api(_poles_only_sweep, None),
    # --- plant files --------------------------------------------------------------------------
    "make_plant calls sys.exit(0)": Cli(("simulate", "{plantfile}", "--case", "a", "--T", "0.1"), 2, "plant file",
                                        plant={"body": "sys.exit(0)"}),
    "plant file calls sys.exit at import": Cli(("simulate", "{plantfile}", "--case", "a"), 2, "plant file",
                                               plant={"prelude": "sys.exit(3)"}),
    "plant file syntax error": Cli(("simulate", "{plantfile}", "--case", "a"), 2, "plant file",
                                   plant={"prelude": "def ("}),
    "make_plant returns None": Cli(("simulate", "{plantfile}", "--case", "a"), 2, "plant file",
                                   plant={"body": "return None"}),
    "NaN disturbance": Cli(("simulate", "{plantfile}", "--case", "a", "--T", "0.1"), 2, "disturbance",
                           plant={"disturbance": "lambda x, t: float('nan') * x[0]"}),
    "1/x disturbance": Cli(("simulate", "{plantfile}", "--case", "a", "--T", "0.1"), 2, "disturbance",
                           plant={"disturbance": "lambda x, t: 1 / x[0]"}),
    "sqrt disturbance": Cli(("simulate", "{plantfile}", "--case", "a", "--T", "0.1"), 2, "disturbance",
                            plant={"disturbance": "lambda x, t: ca.sqrt(x[0])"}),
    "constant disturbance": Cli(("simulate", "{plantfile}", "--case", "c", "--T", "0.1"), 0,
                                plant={"disturbance": "0.5"}),
    "plant name trailing newline": Cli(("simulate", "{plantfile}", "--case", "a"), 2, "name",
                                       plant={"name": "foo\n"}),
    "plant name trailing underscore": Cli(("codegen", "{plantfile}", "--out", "{tmp}/c"), 2, "name",
                                          plant={"name": "plant_"}),
    "plant name double underscore": Cli(("codegen", "{plantfile}", "--out", "{tmp}/c"), 2, "name",
                                        plant={"name": "my__plant"}),
    "plant name leading underscore": Cli(("codegen", "{plantfile}", "--out", "{tmp}/c"), 2, "name",
                                         plant={"name": "_p"}),
    "plant name 300 characters": Cli(("codegen", "{plantfile}", "--out", "{tmp}/c"), 2, "name",
                                     plant={"name": LONG_NAME}),
    "plant name C injection": Cli(("codegen", "{plantfile}", "--out", "{tmp}/c"), 2, "name",
                                  plant={"name": "p; system(\"x\")"}),
    "unknown model": Cli(("simulate", "nope", "--case", "a"), 2, "plant"),
    "missing plant file": Cli(("simulate", "{tmp}/none.py", "--case", "a"), 2, "plant"),
    # --- API ------------------------------------------------------------------------------------
    "simulate(str)": Api(lambda _: _sim(plant="chowdhary2010"), "plant"),
    "simulate(case=5)": Api(lambda _: _sim(case=5), "case"),
    "simulate(case='z')": Api(lambda _: _sim(case="z"), "case"),
    "simulate(settings=dict)": Api(lambda _: _sim(settings={"T": 1}), "settings"),
    "simulate(law=dict)": Api(lambda _: _sim(law={"gamma": 1}), "law"),
    "simulate(design=list)": Api(lambda _: _sim(design=[20, 20]), "design"),
    "simulate(ablation='x')": Api(lambda _: _sim(ablation="x"), "ablation"),
    "simulate(w0 wrong length)": Api(lambda _: _sim(w0=[1.0]), "w0"),
    "design(str)": Api(lambda _: __import__("clgp_casadi").design("chowdhary2010"), "plant"),
    "design(order 2.5)": Api(lambda _: __import__("clgp_casadi").design(2.5), "order"),
    "design(poles unpaired)": Api(lambda _: __import__("clgp_casadi").design(2, poles=[-1 + 2j, -3]), "poles"),
    "design(poles paired)": Api(lambda _: _check(__import__("clgp_casadi").design(2, poles=[-1 + 2j, -1 - 2j]).k,
                                                 [5.0, 2.0]), None),
    "design(poles str)": Api(lambda _: __import__("clgp_casadi").design(2, poles="ab"), "poles"),
    "verify(str)": Api(lambda _: __import__("clgp_casadi").verify("chowdhary2010"), "plant"),
    "verify(box=dict)": Api(lambda _: __import__("clgp_casadi").verify(_paper(), box={"e": 1}), "box"),
    "parse_config(list)": Api(lambda _: __import__("clgp_casadi.campaign.config").campaign.config.parse_config([]),
                              "config"),
    "run_campaign(path)": Api(lambda t: __import__("clgp_casadi.campaign.run").campaign.run.run_campaign(
        campaign_file(t)), "config"),
    "load_plant(5)": Api(lambda _: __import__("clgp_casadi").load_plant(5), "plant"),
    "Plant name trailing newline": Api(lambda _: _plant(name="foo\n"), "name"),
    "Plant name my__plant": Api(lambda _: _plant(name="my__plant"), "name"),
    "Plant name 300 characters": Api(lambda _: _plant(name=LONG_NAME), "name"),
    "Plant NaN disturbance": Api(lambda _: _plant(disturbance=float("nan")), "disturbance"),
    "Plant 1/x regressor": Api(lambda _: _plant(regressor=lambda x: [1 / x[0]], w_true=[1.0]), "regressor"),
    "Plant log regressor": Api(lambda _: _plant(regressor=lambda x: [__import__("casadi").log(x[0])],
                                                w_true=[1.0]), "regressor"),
    "Plant constant disturbance": Api(_constant_disturbance, None),
    "Plant w_true nan": Api(lambda _: _plant(w_true=[1.0, math.nan]), "w_true"),
    "Plant order '2'": Api(lambda _: _plant(order="2"), "order"),
    "GaussianProcess 1-D X": Api(_gp_1d, None),
    # --- issue 20: NaN never becomes full actuation; references over the whole run --------------
    "u-max, NaN reference after 1 s": Cli((*SIM, "--T", "2", "--u-max", "1", "--reference", "sqrt(1-t)"), 2, "t = 1 s"),
    "reference inf at t = 0.5": Cli((*SIM, "--T", "1", "--reference", "1/(t-0.5)"), 2, "t = 0.5 s"),
    "reference r'' inf at t = 1": Cli((*SIM, "--T", "2", "--reference", "(1-t)**1.5"), 2, "order 2"),
    "codegen reference NaN after 1 s": Cli(("codegen", "chowdhary2010", "--out", "{tmp}/c", "--reference",
                                            "sqrt(1-t)"), 2, "t = 1 s"),
    "verify reference NaN after 1 s": Cli(("verify", "chowdhary2010", "--samples", "10", "--T", "2", "--reference",
                                           "sqrt(1-t)"), 2, "t = 1 s"),
    "reference sin(t)/1e309": Cli((*SIM, "--reference", "sin(t)/1e309"), 2, "overflows"),
    "reference sin(t)*1e-300*1e-300": Cli((*SIM, "--reference", "sin(t)*1e-300*1e-300"), 2, "identically 0"),
    # --- every option acts or is refused -----------------------------------------------------------
    "delta with robust-mode sign": Cli((*SIM, "--delta", "0.1", "--robust-mode", "sign"), 2, "delta"),
    "delta with boundary layer": Cli((*SIM, "--delta", "0.1", "--robust-mode", "boundary_layer"), 0),
    "state-limit with a formula": Cli((*SIM, "--reference", "sin(t)", "--state-limit", "1"), 2, "state-limit"),
    "state-limit longer than the order": Cli((*SIM, "--reference", "auto", "--state-limit", "1,1,1,1,1,1,1"), 2,
                                             "state_limit"),
    "sampled-tolerance with no-trajectories": Cli(("verify", "chowdhary2010", "--samples", "10", "--no-trajectories",
                                                   "--sampled-tolerance", "0.5"), 2, "sampled-tolerance"),
    "meas-noise 5 zeros on order 2": Cli((*SIM, "--meas-noise", "0,0,0,0,0"), 2, "meas-noise"),
    "x0 1,,2": Cli((*SIM, "--x0", "1,,2"), 2, "x0"),
    "gains 20,,20": Cli((*SIM, "--gains", "20,,20"), 2, "gains"),
    "campaign T = true": Api(lambda _: __import__("clgp_casadi.campaign.config").campaign.config.parse_config(
        {"campaign": {"plants": ["chowdhary2010"]}, "simulation": {"T": True}}), "simulation.T"),
    "campaign floor_factor = -1": Cli(CAMP, 2, "floor_factor", toml="", toml_campaign="floor_factor = -1"),
    "campaign sensors bad": Cli(CAMP, 2, "simulation.sensors", toml="[simulation.sensors]\nmeas_noise = [-1]"),
    "campaign sensors unknown key": Cli(CAMP, 2, "simulation.sensors.noise", toml="[simulation.sensors]\nnoise = 1"),
    "campaign actuator u_max = true": Cli(CAMP, 2, "simulation.actuator", toml="[simulation.actuator]\nu_max = true"),
    "campaign sensors = 5": Cli(CAMP, 2, "simulation.sensors", toml="sensors = 5"),
    "campaign typed sensors and actuator": Api(_typed_tables, None),
    "plant file raises BaseException": Cli(SIM_FILE, 2, "BaseException", plant={"prelude": "raise BaseException"}),
    "plant file os._exit(0) at import": Cli(SIM_FILE, 2, "os._exit(0)", plant={"prelude": "import os; os._exit(0)"}),
    "make_plant calls os._exit(0)": Cli(SIM_FILE, 2, "os._exit(0)", plant={"body": "__import__('os')._exit(0)"}),
    "make_plant raises GeneratorExit": Cli(SIM_FILE, 2, "GeneratorExit", plant={"body": "raise GeneratorExit"}),
    # --- outputs never destroy inputs ------------------------------------------------------------------
    "json over the plant file": Cli((*SIM_FILE, "--json", "{plantfile}"), 2, "input of this command", plant={}),
    "json into the bundled models": Cli((*SIM, "--json", "{models}/chowdhary2010.py"), 2, "installed package"),
    "plot into the package": Cli((*SIM, "--plot", "{package}/x.png"), 2, "installed package"),
    "json and plot the same file": Cli((*SIM, "--json", "{tmp}/a.png", "--plot", "{tmp}/a.png"), 2, "--plot"),
    "json a device": Cli((*SIM, "--json", "/dev/null"), 2, "regular file"),
    "codegen out empty": Cli(("codegen", "chowdhary2010", "--out", ""), 2, "empty"),
    "codegen out in the package": Cli(("codegen", "chowdhary2010", "--out", "{package}/gen"), 2, "installed package"),
    "campaign out in the package": Cli(("campaign", "{campaign}", "--out", "{package}/camp"), 2, "installed package",
                                       toml=""),
    # --- API: a bool is not a number -------------------------------------------------------------------
    "API SimulationSettings(T=True)": Api(lambda _: _api("SimulationSettings", T=True), "T"),
    "API SimulationSettings(T='1')": Api(lambda _: _api("SimulationSettings", T="1"), "T"),
    "API SimulationSettings(dt=True)": Api(lambda _: _api("SimulationSettings", dt=True), "dt"),
    "API ActuatorSettings(u_max=True)": Api(lambda _: _api("ActuatorSettings", u_max=True), "u-max"),
    "API LawSettings(gamma='3')": Api(lambda _: _api("LawSettings", gamma="3"), "gamma"),
    "API RobustSettings(rho=True)": Api(lambda _: _api("RobustSettings", rho=True), "rho"),
    "API SensorSettings(meas_noise=(True,))": Api(lambda _: _api("SensorSettings", meas_noise=(True,)), "meas-noise"),
    "API VerificationBox(e=True)": Api(lambda _: _api("VerificationBox", e=True), "box e"),
    "API GPSchedule(sample_period=True)": Api(lambda _: _api("GPSchedule", sample_period=True), "sample_period"),
    "verify(reference NaN after 1 s)": Api(lambda _: __import__("clgp_casadi").verify(
        _paper(), samples=10, cases=("a",), reference="sqrt(1-t)",
        settings=__import__("clgp_casadi.simulation").simulation.SimulationSettings(T=2.0)), "reference"),
    "API SimulationSettings(substeps=True)": Api(lambda _: _api("SimulationSettings", substeps=True), "substeps"),
    "API SimulationSettings(sensors='1')": Api(lambda _: _api("SimulationSettings", sensors="1"), "sensors"),
    "API LawSettings(robust=True)": Api(lambda _: _api("LawSettings", robust=True), "robust"),
    "API Reference.sinusoid(True)": Api(lambda _: __import__("clgp_casadi").Reference.sinusoid(True), "amplitude"),
}


def _check(actual: Any, expected: Any) -> None:
    np.testing.assert_allclose(actual, expected, rtol=1e-12)  # (s+1)^2 + 4 = s^2 + 2s + 5: exact in doubles


def _expand(arg: str, tmp: Path, plantfile: str | None, campaign: str | None) -> str:
    from clgp_casadi.loading import models_directory
    out = arg.replace("{tmp}", str(tmp)).replace("{models}", str(models_directory()))
    out = out.replace("{package}", str(Path(__import__("clgp_casadi").__file__).parent))
    if plantfile is not None:
        out = out.replace("{plantfile}", plantfile)
    if campaign is not None:
        out = out.replace("{campaign}", campaign)
    return out


def run_cli(argv: list[str]) -> int:
    """main() returns the status; argparse's own usage errors exit via SystemExit."""
    try:
        return main(argv)
    except SystemExit as exc:
        return int(exc.code) if isinstance(exc.code, int) else 1


@pytest.mark.parametrize("key", list(CORPUS))
def test_bad_input(key: str, tmp_path: Path, capsys: pytest.CaptureFixture[str],
                   monkeypatch: pytest.MonkeyPatch) -> None:
    entry = CORPUS[key]
    monkeypatch.chdir(tmp_path)  # nothing lands in the checkout (default output directories)
    if isinstance(entry, Api):
        if entry.field is None:
            entry.call(tmp_path)
            return
        with pytest.raises(ClgpError) as info:
            entry.call(tmp_path)
        assert entry.field in info.value.field, f"WRONG-FIELD {info.value}"
        return
    pf = plant_file(tmp_path, **entry.plant) if entry.plant is not None else None
    cf = campaign_file(tmp_path, entry.toml, entry.toml_campaign) if entry.toml is not None else None
    argv = [_expand(a, tmp_path, pf, cf) for a in entry.argv]
    status = run_cli(argv)
    err = capsys.readouterr().err
    lines = [ln for ln in err.strip().splitlines() if not ln.startswith("clgp: warning:")]
    if entry.exit == 0:
        assert status == 0, f"expected success, got exit {status}: {err}"
        return
    assert status == entry.exit, f"{'SILENT' if status == 0 else 'WRONG-EXIT'} exit {status}: {err}"
    assert len(lines) == 1, f"expected one line, got: {err}"
    assert entry.needle in lines[0], f"WRONG-FIELD {lines[0]}"
    assert not os.path.exists(tmp_path / "figures")  # a failed reproduce computed nothing


def test_corpus_size() -> None:
    """The corpus stays a corpus (the closing note of the issue reports its size)."""
    assert len(CORPUS) >= 80
