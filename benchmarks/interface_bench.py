"""Section ``interface``: the wall-time cost of each real-interface option, against the ideal
loop measured in the same run.

(a) per sample: the VM instruction count (deterministic) of the runtime's generated
    functions for each option (``{p}_step_record`` + the observer/integral-CL ``{p}_sense`` +
    the actuator ``{p}_actuator``/``{p}_gate`` + the RK4 ``{p}_plant_step``) and the time of
    ``step_record`` through ``Function.buffer()``; ratio to the ideal step;
(b) per run: ``simulate(plant, "e")`` with each option (medians of interleaved repeats),
    ratio to the ideal run (includes the GP refits, which dominate a case-e run).

    python -m benchmarks --only interface
"""
from __future__ import annotations

from pathlib import Path
from typing import Any

from benchmarks.common import buffered_call_ns, format_table, header, median_times
from clgp_casadi import SimulationSettings, load_plant, simulate
from clgp_casadi.actuator import ActuatorSettings
from clgp_casadi.control_law import ControlLaw, LawSettings
from clgp_casadi.design import design
from clgp_casadi.reference import default_reference
from clgp_casadi.runtime.library import structure_of
from clgp_casadi.sensing import SensorSettings

THIRD_ORDER = str(Path(__file__).resolve().parent.parent / "tests" / "plants" / "third_order.py")

OPTIONS: dict[str, SimulationSettings] = {
    "ideal": SimulationSettings(),
    "--meas-noise 1e-3": SimulationSettings(sensors=SensorSettings(meas_noise=(1e-3,))),
    "--accel estimated": SimulationSettings(sensors=SensorSettings(accel="estimated")),
    "--accel estimated --meas-noise 1e-3": SimulationSettings(
        sensors=SensorSettings(accel="estimated", meas_noise=(1e-3,))),
    "--u-max 5": SimulationSettings(actuator=ActuatorSettings(u_max=5.0)),
    "--rate-max 100": SimulationSettings(actuator=ActuatorSettings(rate_max=100.0)),
    "--delay 5": SimulationSettings(actuator=ActuatorSettings(delay=5)),
}


def _step_ns(plant_name: str, settings: SimulationSettings) -> tuple[float, int]:
    plant = load_plant(plant_name)
    law = ControlLaw(plant, design(plant), default_reference(plant.channels), LawSettings())
    st = structure_of(law, settings)
    fns = [*st.functions.values(), st.sim_functions["plant_step"]]
    skip = ("cl_matrix", "gp_kernel", "gp_kernel_grad", "sense_init")  # called on events, not per sample
    per_sample = [f for k, f in st.functions.items() if k not in skip] + [st.sim_functions["plant_step"]]
    del fns
    return buffered_call_ns(st.functions["step_record"]), sum(int(f.n_instructions()) for f in per_sample)


def run(quick: bool = False) -> dict[str, Any]:
    print(header("interface: cost of noise, --accel estimated and the actuator options vs the ideal loop"))
    repeats = 1 if quick else 3
    rows: list[dict[str, Any]] = []
    for name in ("chowdhary2010", THIRD_ORDER):
        plant = load_plant(name)
        timed = {k: _step_ns(name, s) for k, s in OPTIONS.items()}
        ns = {k: v[0] for k, v in timed.items()}
        ins = {k: v[1] for k, v in timed.items()}
        med, _, _ = median_times({k: (lambda s=s, p=plant: simulate(p, "e", settings=s)) for k, s in OPTIONS.items()},
                                 repeats, warmup=0)
        for k in OPTIONS:
            rows.append({"plant": plant.name, "option": k, "step_ns": ns[k], "step_ratio": ns[k] / ns["ideal"],
                         "instructions": ins[k], "instruction_ratio": ins[k] / ins["ideal"],
                         "run_s": med[k], "run_ratio": med[k] / med["ideal"]})
    cols = [("plant", "plant", ""), ("option", "option", ""), ("instructions", "VM instr.", "d"),
            ("instruction_ratio", "instr. ratio", ".3f"), ("step_ns", "ns/step", ".0f"),
            ("step_ratio", "step ratio", ".2f"), ("run_s", "case-e run s", ".2f"), ("run_ratio", "run ratio", ".2f")]
    print(format_table(rows, cols))
    return {"rows": rows, "targets": []}
