"""FMI 2.0 co-simulation FMUs of a generated project: ``--fmu`` (docs/tutorials/fmu.md).

Two FMUs from the generated C, each a zip of ``modelDescription.xml`` (from the template
``c_templates/modelDescription.xml.in``), ``sources/`` (every C file it is built from) and
``binaries/<platform>/<model>.so`` built with the host compiler against the FMI 2.0 headers
that FMPy ships (``fmpy/c-code``, BSD-2-Clause; not copied into the FMU, every importer has
them):

- ``<plant>_controller``: the whole learner (``clgp_fmu_controller.c``): inputs
  ``x[1]``..``x[n]`` and ``a``, output ``u`` (direct feedthrough), one communication step
  = dt with ``clgp_step`` at the point and ``clgp_learn`` in ``fmi2DoStep``;
- ``<plant>_plant``: the true plant (``clgp_fmu_plant.c``): input ``u``, outputs
  ``x[1]``..``x[n]`` and ``a``, one step = the RK4 substeps of ``clgp_sim.c``.

A multi-input plant (p channels, docs/theory.md section 9) has ``a[1]``..``a[p]`` and
``u[1]``..``u[p]`` instead of ``a`` and ``u``: a_i = y_i^(n_i) - [G(x) u]_i, as ``clgp_step``
takes them.

The fmi2 functions themselves are written once, in ``fmi/clgp_fmi.c``.
"""
from __future__ import annotations

import hashlib
import importlib.util
import io
import platform
import re
import sys
import zipfile
from collections.abc import Mapping
from dataclasses import dataclass
from importlib import resources
from pathlib import Path
from xml.sax.saxutils import quoteattr

from clgp_casadi.c_compiler import compile_sources, default_cache_dir
from clgp_casadi.codegen.deployment import Deployment
from clgp_casadi.codegen.templates import render
from clgp_casadi.errors import ClgpError
from clgp_casadi.runtime.config import SimValues
from clgp_casadi.versions import __version__

#: The FMI wrapper's C files (package data of ``clgp_casadi.codegen``, in ``fmi/``).
FMI_FILES: tuple[str, ...] = ("clgp_fmi.h", "clgp_fmi.c", "clgp_fmu_controller.c", "clgp_fmu_plant.c")
#: The learner's runtime files the controller FMU is built from.
LEARNER_C: tuple[str, ...] = ("clgp_linalg.c", "clgp_stack.c", "clgp_learner.c")
#: What every header of the FMU's sources is (the FMI headers are the importer's).
_ZIP_TIME = (1980, 1, 1, 0, 0, 0)


@dataclass(frozen=True)
class Variable:
    """One ScalarVariable: name, value reference, type and its FMI attributes."""

    name: str
    vr: int
    causality: str
    variability: str
    description: str
    type: str = "Real"
    start: float | int | None = None
    initial: str | None = None
    depends: tuple[str, ...] | None = None  # output dependencies (names of inputs); None: all

    def xml(self) -> str:
        """The ``<ScalarVariable>`` element."""
        init = f' initial="{self.initial}"' if self.initial else ""
        start = "" if self.start is None else f' start="{_number(self.start)}"'
        return (f'    <ScalarVariable name={quoteattr(self.name)} valueReference="{self.vr}" '
                f'causality="{self.causality}" variability="{self.variability}"{init} '
                f"description={quoteattr(self.description)}>\n      <{self.type}{start}/>\n    </ScalarVariable>")


def _number(v: float | int) -> str:
    return str(v) if isinstance(v, int) else repr(float(v))


def channel_names(name: str, nu: int) -> list[str]:
    """The FMU variables of a per-channel quantity: ``name`` for one channel, else ``name[1]``..``name[nu]``.

    Parameters
    ----------
    name : str
        ``"a"`` or ``"u"``.
    nu : int
        Channels p of the plant.

    Returns
    -------
    list of str
    """
    return [name] if nu == 1 else [f"{name}[{c + 1}]" for c in range(nu)]


def _a_text(c: int, nu: int) -> str:
    """The description of a: as for one channel, or channel c's y_c^(n_c) - [G(x) u_(k-1)]_c."""
    if nu == 1:
        return "measured free acceleration a = x_n' - g(x) u_(k-1)"
    return f"measured free acceleration of channel {c + 1}: a_{c + 1} = y_{c + 1}^(n_{c + 1}) - [G(x) u_(k-1)]_{c + 1}"


def _of(c: int, nu: int) -> str:
    return "" if nu == 1 else f" of channel {c + 1}"


def controller_variables(n: int, w0: tuple[float, ...], nu: int = 1) -> list[Variable]:
    """The controller FMU's variables, in the value references of ``clgp_fmu_controller.c``.

    Inputs x[i] (vr i-1) and a[c] (vr n+c-1, a_c = y_c^(n_c) - [G(x) u_(k-1)]_c), outputs u[c]
    (vr n+p+c-1) depending on them, outputs w[j] (the weights w_k the step at t_k uses),
    parameters w0[j], Integer outputs status and faults. One channel (p = 1): a and u.

    Parameters
    ----------
    n : int
        Plant order (state dimension).
    w0 : tuple of float
        The initial weights w(0) of the case (the parameters' start values).
    nu : int, optional
        Channels p (inputs) of the plant.

    Returns
    -------
    list of Variable
    """
    m, a, u = len(w0), channel_names("a", nu), channel_names("u", nu)
    ins = tuple(f"x[{i + 1}]" for i in range(n)) + tuple(a)
    out = [Variable(f"x[{i + 1}]", i, "input", "continuous", f"measured state x_{i + 1}", start=0.0)
           for i in range(n)]
    out += [Variable(name, n + c, "input", "continuous", _a_text(c, nu), start=0.0) for c, name in enumerate(a)]
    out += [Variable(name, n + nu + c, "output", "discrete", f"the command{_of(c, nu)} "
                     "u_k = clgp_step(t_k, x, a) for [t_k, t_k+1)", initial="calculated", depends=ins)
            for c, name in enumerate(u)]
    out += [Variable(f"w[{j + 1}]", n + 2 * nu + j, "output", "discrete", f"weight w_{j + 1} the step at t_k uses",
                     initial="calculated", depends=()) for j in range(m)]
    out += [Variable(f"w0[{j + 1}]", n + 2 * nu + m + j, "parameter", "fixed", f"initial weight w_{j + 1}(0)",
                     start=float(v), initial="exact") for j, v in enumerate(w0)]
    out.append(Variable("status", 0, "output", "discrete", "the last clgp_step status (0 ok, 1 input fault, "
                        "2 output fault, 4 dropped)", type="Integer", initial="calculated", depends=ins))
    out.append(Variable("faults", 1, "output", "discrete", "samples with a fault (u was the safe command)",
                        type="Integer", initial="calculated", depends=ins))
    return out


def plant_variables(n: int, x0: tuple[float, ...], d_scale: float, k_dist: int, nu: int = 1) -> list[Variable]:
    """The plant FMU's variables, in the value references of ``clgp_fmu_plant.c``.

    Inputs u[c] (vr c-1), outputs x[i] (vr p+i-1) and a[c] (vr p+n+c-1, a_c = y_c^(n_c) -
    [G(x) u_(k-1)]_c) without direct feedthrough, parameters x0[i], d_scale and the Integer
    k_dist. One channel (p = 1): u and a.

    Parameters
    ----------
    n : int
        Plant order.
    x0 : tuple of float
        Initial state of the run.
    d_scale : float
        The disturbance's scale (acting from sample ``k_dist``).
    k_dist : int
        First disturbed sample (-1: never).
    nu : int, optional
        Channels p (inputs) of the plant.

    Returns
    -------
    list of Variable
    """
    out = [Variable(name, c, "input", "continuous", f"the command{_of(c, nu)}, held over the step", start=0.0)
           for c, name in enumerate(channel_names("u", nu))]
    out += [Variable(f"x[{i + 1}]", nu + i, "output", "continuous", f"state x_{i + 1}", initial="calculated",
                     depends=()) for i in range(n)]
    out += [Variable(name, nu + n + c, "output", "continuous", _a_text(c, nu) + " (the controller's a input)",
                     initial="calculated", depends=()) for c, name in enumerate(channel_names("a", nu))]
    out += [Variable(f"x0[{i + 1}]", 2 * nu + n + i, "parameter", "fixed", f"initial state x_{i + 1}(0)",
                     start=float(v), initial="exact") for i, v in enumerate(x0)]
    out.append(Variable("d_scale", 2 * nu + 2 * n, "parameter", "fixed", "scale of the disturbance d(x, t)",
                        start=float(d_scale), initial="exact"))
    out.append(Variable("k_dist", 0, "parameter", "fixed", "first disturbed sample (-1: never)", type="Integer",
                        start=int(k_dist), initial="exact"))
    return out


def model_description(model: str, variables: list[Variable], sources: list[str], stop_time: float, dt: float,
                      description: str) -> str:
    """``modelDescription.xml`` of one FMU; its guid hashes everything else in it.

    Parameters
    ----------
    model : str
        Model name and modelIdentifier (the binary's base name).
    variables : list of Variable
    sources : list of str
        The C files of ``sources/`` compiled into the binary.
    stop_time, dt : float
        The default experiment: the compiled-in run and the communication step.
    description : str

    Returns
    -------
    str
    """
    index = {v.name: i + 1 for i, v in enumerate(variables)}
    outputs = [v for v in variables if v.causality == "output"]

    def unknown(v: Variable, deps: bool) -> str:
        dep = "" if not deps or v.depends is None else f' dependencies="{" ".join(str(index[d]) for d in v.depends)}"'
        return f'      <Unknown index="{index[v.name]}"{dep}/>'

    fields = dict(model=model, description=quoteattr(description)[1:-1], version=__version__,
                  stop_time=repr(float(stop_time)), dt=repr(float(dt)), variables="\n".join(v.xml() for v in variables),
                  source_files="\n".join(f'      <File name="{s}"/>' for s in sources),
                  outputs="\n".join(unknown(v, True) for v in outputs),
                  initial_unknowns="\n".join(unknown(v, False) for v in outputs))
    guid = "{" + hashlib.sha256(render("modelDescription.xml.in", guid="", **fields).encode()).hexdigest()[:32] + "}"
    return render("modelDescription.xml.in", guid=guid, **fields)


def fmi_headers() -> Path:
    """The directory of the FMI 2.0 headers (``fmi2Functions.h``) that FMPy ships.

    Returns
    -------
    Path

    Raises
    ------
    ClgpError
        If FMPy is not installed (the ``fmu`` extra).
    """
    spec = importlib.util.find_spec("fmpy")
    if spec is not None and spec.origin is not None:
        d = Path(spec.origin).parent / "c-code"
        if (d / "fmi2Functions.h").is_file():
            return d
    raise ClgpError("fmu", "needs the FMI 2.0 headers, which FMPy ships: pip install 'clgp-casadi[fmu]'")


def _platform() -> tuple[str, str]:
    """The FMI platform folder and the shared library suffix of the host."""
    bits = "64" if sys.maxsize > 2 ** 32 else "32"
    if sys.platform.startswith("linux"):
        return f"linux{bits}", ".so"
    if sys.platform == "darwin":
        return f"darwin{bits}", ".dylib"
    raise ClgpError("fmu", f"builds FMU binaries on Linux or macOS hosts, not {sys.platform} ({platform.machine()})")


def _zip(entries: Mapping[str, bytes]) -> bytes:
    """A deterministic zip (sorted names, fixed times)."""
    buf = io.BytesIO()
    with zipfile.ZipFile(buf, "w", zipfile.ZIP_DEFLATED) as zf:
        for name in sorted(entries):
            info = zipfile.ZipInfo(name, date_time=_ZIP_TIME)
            info.compress_type = zipfile.ZIP_DEFLATED
            info.external_attr = 0o644 << 16
            zf.writestr(info, entries[name])
    return buf.getvalue()


def _build(model: str, sources: dict[str, bytes], c_files: list[str], compiler: str) -> bytes:
    """The FMU binary of ``c_files`` (every fmi2 function exported, everything else hidden)."""
    lib = compile_sources(sources, c_files, model, default_cache_dir() / "fmu", compiler=compiler,
                          extra_flags=["-fvisibility=hidden"], include_dirs=[fmi_headers()])
    return lib.read_bytes()


def channels(config_h: bytes) -> int:
    """The channels p the binaries are compiled for: ``CLGP_NU`` of ``clgp_learner_config.h``.

    Parameters
    ----------
    config_h : bytes
        The generated header.

    Returns
    -------
    int

    Raises
    ------
    ClgpError
        If the header defines no ``CLGP_NU``.
    """
    m = re.search(rb"^#define CLGP_NU (\d+)", config_h, re.M)
    if m is None:
        raise ClgpError("fmu", "clgp_learner_config.h defines no CLGP_NU (the channels)")
    return int(m.group(1))


def fmu_files(files: Mapping[str, bytes], deployment: Deployment, sim: SimValues | None, dt: float,
              runtime_reference: bool) -> dict[str, bytes]:
    """``<plant>_controller.fmu`` and ``<plant>_plant.fmu`` from a generated project's files.

    Parameters
    ----------
    files : mapping of str to bytes
        The generated project (its C files, ``clgp_learner_config.h`` and the runtime).
    deployment : Deployment
        ``compiler`` builds the binaries; ``target`` must be the host.
    sim : SimValues or None
        The compiled-in run of ``make sim`` (plant name, samples, x0, w0, the disturbance):
        the FMUs' start values and default experiment; None without the learner.
    dt : float
        The sample time (the communication step).
    runtime_reference : bool
        ``clgp_step`` takes r_ref (computed in the FMU from the compiled-in reference).

    Returns
    -------
    dict of str to bytes
        The two FMUs by file name.

    Raises
    ------
    ClgpError
        ``fmu`` with no learner (an external compensator), a microcontroller target, float
        numbers, or no FMI headers.
    CompileError
        If the compiler fails.
    """
    if sim is None:
        raise ClgpError("fmu", "the controller FMU runs the online learner, which an external compensator "
                        "replaces; generate without --fmu or without the compensator")
    if deployment.target != "host":
        raise ClgpError("fmu", f"an FMU runs on the simulation host, not on {deployment.target}; "
                        "generate it with --target host")
    if deployment.real != "double":
        raise ClgpError("fmu", "FMI 2.0 Real variables are double: generate the FMUs with --real double")
    folder, suffix = _platform()
    plant, n, stop_time = sim.plant, len(sim.x0), sim.K * dt
    nu = channels(files["clgp_learner_config.h"])
    fmi = resources.files("clgp_casadi.codegen").joinpath("fmi")
    wrapper = {name: fmi.joinpath(name).read_bytes() for name in FMI_FILES}
    headers = {k: v for k, v in files.items() if k.endswith(".h")} | {"clgp_fmi.h": wrapper["clgp_fmi.h"]}
    plant_c = f"{plant}_plant.c"
    models = {
        f"{plant}_controller": (
            ["clgp_fmi.c", "clgp_fmu_controller.c", f"{plant}_controller.c", *LEARNER_C]
            + ([plant_c] if runtime_reference else []),
            controller_variables(n, sim.w0, nu), f"the clgp_casadi controller of {plant} with its online learner"),
        f"{plant}_plant": (["clgp_fmi.c", "clgp_fmu_plant.c", plant_c],
                           plant_variables(n, sim.x0, sim.d_scale, sim.k_dist, nu),
                           f"the true plant {plant} (RK4 substeps)"),
    }
    out = {}
    for model, (c_files, variables, description) in models.items():
        sources = {**headers, **{c: wrapper[c] if c in wrapper else files[c] for c in c_files}}
        binary = _build(model, sources, c_files, deployment.compiler)
        entries = {f"sources/{k}": v for k, v in sources.items()}
        entries[f"binaries/{folder}/{model}{suffix}"] = binary
        entries["modelDescription.xml"] = model_description(model, variables, c_files, stop_time, dt,
                                                            description).encode()
        out[f"{model}.fmu"] = _zip(entries)
    return out
