"""Generate C for a plant's controller, compile it, load it with ca.external, call it.

Run: python examples/codegen_and_call.py [OUT_DIR]

The compiled ``{plant}_step`` is compared with the in-process CasADi Function on the
example inputs; then one control step is evaluated from Python and printed.
"""
import sys
import tempfile
from pathlib import Path

import numpy as np

from clgp_casadi import generate_controller, load_plant
from clgp_casadi.codegen.controller import example_inputs


def main(out_dir: str | None = None) -> float:
    out = Path(out_dir) if out_dir else Path(tempfile.mkdtemp(prefix="clgp_codegen_"))
    plant = load_plant("chowdhary2010")
    res = generate_controller(plant, out / plant.name, gp_points=100, compile=True)
    print(f"wrote {res.c_file} ({res.c_file.stat().st_size} bytes) and {res.library}")
    step_c = res.load("step")            # ca.external on the compiled library
    step_py = res.functions["step"]      # the in-process CasADi Function it came from
    inputs = example_inputs(step_py)
    u_c, u_py = float(step_c(*inputs)[0]), float(step_py(*inputs)[0])
    assert np.isclose(u_c, u_py, rtol=1e-12, atol=1e-14), (u_c, u_py)
    names = [step_py.name_out(i) for i in range(step_py.n_out())]
    for name, value in zip(names, step_c(*inputs)):
        print(f"  {name:8s} = {np.asarray(value).ravel()}")
    print(f"standalone example: make -C {res.directory} run")
    return u_c


if __name__ == "__main__":
    main(*sys.argv[1:2])
