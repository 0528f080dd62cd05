"""C code generation and compilation of CasADi Functions.

All C generation lives here, in two steps as in acados: first *collect* the Functions
(:func:`controller_functions`, every one derived from the one symbolic
:class:`~clgp_casadi.control_law.ControlLaw`), then *emit* them into ONE C file plus its
header with predictable names ``{plant}_{component}`` (:func:`generate_controller`), with
``casadi_real = double``. Nothing is compiled at import time and the working directory
is never changed: CasADi writes to an explicit path prefix and gcc gets an argument list.

Caching: a library's file name carries a hash of the generated source, the compiler and
its flags, ``{name}_{hash16}.so``. An unchanged source reuses the library; any change
gives a new file name, so a stale library is never loaded (this also sidesteps the
dynamic loader, which returns an already loaded library for a path it has seen). Sources
are generated in a private directory first, so concurrent builds of the same name in
one directory cannot compile each other's source.
"""
from __future__ import annotations

import hashlib
import os
import re
import shutil
import subprocess
import tempfile
from collections.abc import Sequence
from dataclasses import dataclass, replace
from pathlib import Path

import casadi as ca
import numpy as np

from clgp_casadi import codegen_templates as tpl
from clgp_casadi.control_law import ControlLaw, LawSettings, lyapunov_derivative
from clgp_casadi.controller import ControllerSymbols
from clgp_casadi.design import Design
from clgp_casadi.design import design as make_design
from clgp_casadi.errors import ClgpError, positive_scalar
from clgp_casadi.gp_kernel import gp_mean_function
from clgp_casadi.loading import load_plant
from clgp_casadi.plant import Plant
from clgp_casadi.reference import ReferenceSpec, as_reference

#: Flags every build uses: strict ISO C99, all warnings as errors (as CasADi's own tests).
#: ``-Wno-unused-parameter`` is the one exception, and needed: CasADi's generated
#: functions share one signature ``(arg, res, iw, w, mem)`` and leave some of it unused.
BASE_FLAGS: tuple[str, ...] = ("-O3", "-fPIC", "-shared", "-std=c99", "-Wall", "-Wextra",
                               "-Werror", "-pedantic", "-Wno-unused-parameter")
#: Exported components, in the order they are emitted: ``{plant}_{component}``.
COMPONENTS: tuple[str, ...] = ("regressor", "control_law", "cl_update", "gp_mean",
                               "lyapunov_dot", "robust_gain", "step")
#: Components whose Jacobian ``jac_{plant}_{component}`` is emitted too, so the function
#: loaded with ``ca.external`` can be differentiated (sign/fabs-switched ones are not).
JACOBIAN_COMPONENTS: tuple[str, ...] = ("regressor", "control_law", "gp_mean")
_C_NAME = re.compile(r"^[A-Za-z_][A-Za-z0-9_]*$")


class CompileError(RuntimeError):
    """The C compiler failed (``stderr`` holds its message) or was not found."""

    def __init__(self, message: str, stderr: str = "") -> None:
        self.stderr = stderr
        super().__init__(message + (f"\n{stderr}" if stderr else ""))


def find_compiler(compiler: str = "gcc") -> str | None:
    """Absolute path of ``compiler`` on PATH, or None."""
    return shutil.which(compiler)


def generate_source(functions: Sequence[ca.Function], name: str, directory: Path, *,
                    with_jacobians: bool = False) -> Path:
    """Write ``functions`` into ``directory/{name}.c`` and ``{name}.h``; return the C path.

    Uses ``ca.CodeGenerator(f"{name}.c", {"with_header": True, "casadi_real": "double"})``
    and ``generate(prefix)`` with an explicit directory prefix (no chdir). With
    ``with_jacobians``, each ``f.jacobian()`` (named ``jac_{f}``) is emitted too, which is
    what lets ``ca.external`` differentiate the loaded ``f`` once.
    """
    if not _C_NAME.match(name):
        raise ClgpError("name", f"must be a C identifier, got {name!r}")
    if not functions:
        raise ClgpError("functions", "must contain at least one CasADi Function")
    fnames = [f.name() for f in functions]
    if len(set(fnames)) != len(fnames):
        raise ClgpError("functions", f"names must be unique, got {fnames}")
    directory = Path(directory)
    directory.mkdir(parents=True, exist_ok=True)
    gen = ca.CodeGenerator(f"{name}.c", {"with_header": True, "casadi_real": "double"})
    for f in functions:
        gen.add(f)
        if with_jacobians:
            gen.add(f.jacobian())
    gen.generate(str(directory) + os.sep)
    return directory / f"{name}.c"


def compile_library(c_file: Path, name: str, directory: Path, *, compiler: str = "gcc",
                    extra_flags: Sequence[str] = ()) -> Path:
    """Compile ``c_file`` to ``directory/{name}_{hash16}.so`` (gcc, :data:`BASE_FLAGS`).

    The hash covers the source bytes, the compiler and every flag; an existing library
    of that name is reused. The compiler gets an argument list (no shell) and writes a
    temporary file that is renamed atomically. Raises :class:`CompileError` with the
    compiler's stderr if compilation fails or the compiler is missing.
    """
    cc = find_compiler(compiler)
    if cc is None:
        raise CompileError(f"C compiler {compiler!r} not found on PATH")
    flags = list(BASE_FLAGS) + [str(f) for f in extra_flags]
    digest = hashlib.sha256()
    for part in (Path(c_file).read_bytes(), compiler.encode(), "\0".join(flags).encode()):
        digest.update(part)
        digest.update(b"\0")
    directory = Path(directory)
    directory.mkdir(parents=True, exist_ok=True)
    lib = directory / f"{name}_{digest.hexdigest()[:16]}.so"
    if lib.exists():
        return lib
    tmp = lib.with_name(f".{lib.name}.{os.getpid()}.tmp")
    cmd = [cc, *flags, str(c_file), "-o", str(tmp), "-lm"]
    proc = subprocess.run(cmd, capture_output=True, text=True, check=False)
    if proc.returncode != 0:
        tmp.unlink(missing_ok=True)
        raise CompileError(f"compiling {c_file} failed ({' '.join(cmd)})", proc.stderr)
    os.replace(tmp, lib)  # atomic: a concurrent reader sees no half-written library
    return lib


def build_library(functions: Sequence[ca.Function], name: str, directory: Path, *,
                  compiler: str = "gcc", extra_flags: Sequence[str] = (),
                  with_jacobians: bool = False) -> Path:
    """Generate ``functions`` into one C file and compile it to a shared library.

    Returns ``directory/{name}_{hash}.so`` (:func:`compile_library`); ``directory/{name}.c``
    and ``.h`` are left beside it. The source is generated in a private directory and
    compiled from there, so parallel builds cannot mix sources. ``with_jacobians`` as in
    :func:`generate_source`.
    """
    directory = Path(directory)
    directory.mkdir(parents=True, exist_ok=True)
    with tempfile.TemporaryDirectory(prefix=f".{name}-", dir=directory) as private:
        c_file = generate_source(functions, name, Path(private), with_jacobians=with_jacobians)
        lib = compile_library(c_file, name, directory, compiler=compiler, extra_flags=extra_flags)
        for src in (c_file, c_file.with_suffix(".h")):
            os.replace(src, directory / src.name)
    return lib


def load_external(fname: str, lib_path: Path) -> ca.Function:
    """Load Function ``fname`` from the compiled library ``lib_path`` with ``ca.external``."""
    lib_path = Path(lib_path)
    if not lib_path.is_file():
        raise ClgpError("lib_path", f"no such library: {lib_path}")
    return ca.external(fname, str(lib_path))


def default_cache_dir() -> Path:
    """Library cache: ``$CLGP_CACHE_DIR``, else ``$XDG_CACHE_HOME/clgp_casadi`` (~/.cache)."""
    if os.environ.get("CLGP_CACHE_DIR"):
        return Path(os.environ["CLGP_CACHE_DIR"])
    base = os.environ.get("XDG_CACHE_HOME") or str(Path.home() / ".cache")
    return Path(base) / "clgp_casadi"


def compile_function(f: ca.Function, directory: Path | None = None, *,
                     compiler: str = "gcc") -> ca.Function:
    """``f`` compiled to C (cached by source hash in ``directory``) and loaded back.

    The result is a ``ca.external`` with the same inputs and outputs, evaluating the
    same operations in double precision; ``Function.buffer()`` works on it as on ``f``.
    """
    directory = default_cache_dir() if directory is None else Path(directory)
    return load_external(f.name(), build_library([f], f.name(), directory, compiler=compiler))


# -- the controller: collect -------------------------------------------------------------
def _renamed(f: ca.Function, name: str) -> ca.Function:
    """The same SX expression graph under a new Function name."""
    args = f.sx_in()
    return ca.Function(name, args, f.call(args), f.name_in(), f.name_out())


def lyapunov_dot_function(law: ControlLaw, name: str = "lyapunov_dot") -> ca.Function:
    """``lyapunov_dot(t, x, w, a_meas, u_gp, m_rob) -> (V, V_dot, r)``.

    V' from :func:`~clgp_casadi.control_law.lyapunov_derivative`,
    ``V' = -e^T S e + 2 (b^T P e) r`` with the residual of the error dynamics
    ``r = w~^T phi - d + u_GP + u_rob`` written in measurable quantities: the free
    acceleration ``a_meas = x_n' - u = w*^T phi + d`` gives ``w~^T phi - d = w^T phi - a``, so

        r = w^T phi(x) - a_meas + u_gp + u_rob(t, x, m_rob).

    With a measured (or simulated) ``a_meas`` this is the actual V' at the sample; ``m_rob``
    is the robust gain in force (the ``m_rob`` input of ``step``).
    """
    a_meas = ca.SX.sym("a_meas")
    e, r = ca.SX.sym("e", law.n), ca.SX.sym("r")
    vdot = ca.Function("vdot", [e, r], [lyapunov_derivative(law.design, e, r)])
    residual = ca.dot(law.w, law.phi) - a_meas + law.u_gp + law.u_rob
    return ca.Function(name, [law.t, law.x, law.w, a_meas, law.u_gp, law.m_rob],
                       [law.V, vdot(law.e, residual), residual],
                       ["t", "x", "w", "a_meas", "u_gp", "m_rob"], ["V", "V_dot", "r"])


def controller_functions(law: ControlLaw, dt: float, gp_points: int) -> dict[str, ca.Function]:
    """The exported Functions ``{plant}_{component}`` for :data:`COMPONENTS`, by component.

    All are built from ``law`` (and :class:`~clgp_casadi.controller.ControllerSymbols`
    for the fused step with a GP window of ``gp_points`` points); nothing is re-typed.
    """
    p = law.plant.name
    ctrl = ControllerSymbols(law, dt, gp_points)
    return {
        "regressor": law.plant.regressor_function(),
        "control_law": _renamed(law.control_law_function(), f"{p}_control_law"),
        "cl_update": _renamed(law.cl_update_function(), f"{p}_cl_update"),
        "gp_mean": gp_mean_function(law.n, gp_points, f"{p}_gp_mean"),
        "lyapunov_dot": lyapunov_dot_function(law, f"{p}_lyapunov_dot"),
        "robust_gain": ctrl.robust_gain_function(f"{p}_robust_gain"),
        "step": ctrl.step_function(f"{p}_step"),
    }


# -- the controller: emit ----------------------------------------------------------------
@dataclass(frozen=True)
class CodegenResult:
    """What :func:`generate_controller` wrote (all paths inside ``directory``).

    ``functions``: the in-process CasADi Functions by component (the test reference);
    ``exported``: every C function name, Jacobians included; ``library``: the shared
    library built with ``compile=True`` (else None).
    """

    plant: str
    directory: Path
    c_file: Path
    header: Path
    sizes_header: Path
    main: Path
    makefile: Path
    readme: Path
    example_input: Path
    functions: dict[str, ca.Function]
    exported: tuple[str, ...]
    library: Path | None = None

    @property
    def files(self) -> tuple[Path, ...]:
        """The generated text files (not the library)."""
        return (self.c_file, self.header, self.sizes_header, self.main, self.makefile,
                self.readme, self.example_input)

    def load(self, component: str) -> ca.Function:
        """``ca.external`` of ``{plant}_{component}`` (or ``jac_...``) from the library."""
        if self.library is None:
            raise ClgpError("library", "not built: generate with compile=True")
        name = component if component in self.exported else f"{self.plant}_{component}"
        if name not in self.exported:
            raise ClgpError("component", f"must be one of {', '.join(COMPONENTS)}, got {component!r}")
        return load_external(name, self.library)


def example_inputs(step: ca.Function) -> list[np.ndarray]:
    """Deterministic, plausible inputs of ``{plant}_step`` (the example's stdin)."""
    rng = np.random.default_rng(20240601)
    out = []
    for i, name in enumerate(step.name_in()):
        shape = step.size_in(i)
        if name == "t":
            v = np.array([[0.75]])
        elif name in ("ell_gp", "sf2_gp"):
            v = np.ones(shape)
        elif name == "learn":
            v = np.ones(shape)
        elif name == "m_rob":
            v = np.full(shape, 0.05)
        elif name == "ZtZ":
            v = np.eye(shape[0])
        else:
            v = rng.uniform(-1.0, 1.0, shape) * (0.1 if name == "alpha_gp" else 1.0)
        out.append(np.asarray(v, dtype=float))
    return out


def generate_controller(plant: Plant | str | Path, out_dir: Path, *, design: Design | None = None,
                        reference: ReferenceSpec = None, law: LawSettings = LawSettings(),
                        dt: float = 1e-3, gp_points: int = 100, compile: bool = False,
                        compiler: str = "gcc") -> CodegenResult:
    """Generate the C controller of ``plant`` into ``out_dir``; optionally compile it.

    Writes ``{plant}_controller.c/.h`` (every Function of :func:`controller_functions`
    and the Jacobians of :data:`JACOBIAN_COMPONENTS`, ``casadi_real = double``),
    ``{plant}_controller_sizes.h`` (dimensions and work sizes as macros), ``main.c`` (one
    fused step from numbers on stdin), ``Makefile``, ``example_input.txt`` and ``README.md``.
    The output is deterministic: the same arguments give byte-identical files.
    ``compile=True`` also builds ``{plant}_controller_{hash}.so`` (:func:`compile_library`)
    and checks ``{plant}_step`` loaded with ``ca.external`` against the in-process Function.

    Parameters
    ----------
    plant : Plant, or a bundled model name / plant file path.
    design : gains and P (default :func:`clgp_casadi.design.design` defaults).
    reference : r(t), baked into the code (default 0.5 sin t).
    dt : sample time of the CL Euler update in ``{plant}_step`` (s).
    gp_points : N, the fixed GP window size of ``{plant}_gp_mean`` and ``{plant}_step``.
    """
    if not isinstance(plant, Plant):
        plant = load_plant(plant)
    if isinstance(gp_points, bool) or not isinstance(gp_points, (int, np.integer)) or gp_points < 1:
        raise ClgpError("gp_points", f"must be an integer >= 1, got {gp_points!r}")
    dt = positive_scalar("dt", dt)
    out = Path(out_dir)
    if out.exists() and not out.is_dir():
        raise ClgpError("out", f"is not a directory: {out}")
    des = design if design is not None else make_design(plant)
    ref = as_reference(reference)
    cl = ControlLaw(plant, des, ref, law)
    functions = controller_functions(cl, dt, int(gp_points))
    emitted: list[ca.Function] = []
    for comp in COMPONENTS:
        emitted.append(functions[comp])
        if comp in JACOBIAN_COMPONENTS:
            emitted.append(functions[comp].jacobian())
    name = f"{plant.name}_controller"
    c_file = generate_source(emitted, name, out)
    step = functions["step"]
    inputs = example_inputs(step)
    info = tpl.ControllerInfo(plant=plant.name, n=plant.order, m=plant.m, gp_points=int(gp_points),
                              dt=dt, gains=tuple(float(v) for v in des.k), reference=ref.label,
                              law=law, casadi_version=ca.CasadiMeta.version())
    texts = {
        f"{name}_sizes.h": tpl.sizes_header(info, emitted),
        "main.c": tpl.example_main(info, step),
        "Makefile": tpl.makefile(info, step),
        "example_input.txt": tpl.example_input(step, inputs),
        "README.md": tpl.readme(info, emitted, step),
    }
    for fname, text in texts.items():
        (out / fname).write_text(text, encoding="utf-8", newline="\n")
    result = CodegenResult(
        plant=plant.name, directory=out, c_file=c_file, header=c_file.with_suffix(".h"),
        sizes_header=out / f"{name}_sizes.h", main=out / "main.c", makefile=out / "Makefile",
        readme=out / "README.md", example_input=out / "example_input.txt", functions=functions,
        exported=tuple(f.name() for f in emitted),
    )
    if compile:
        lib = compile_library(c_file, name, out, compiler=compiler)
        result = replace(result, library=lib)
        _check_loaded(result.load("step"), step, inputs)
    return result


def _check_loaded(ext: ca.Function, ref: ca.Function, inputs: Sequence[np.ndarray]) -> None:
    """Raise :class:`CompileError` unless the loaded step matches the in-process one."""
    got, want = ext.call(list(inputs)), ref.call(list(inputs))
    for name, g, w in zip(ref.name_out(), got, want):
        g, w = np.asarray(g, dtype=float), np.asarray(w, dtype=float)
        scale = max(float(np.max(np.abs(w), initial=0.0)), 1.0)
        if not np.allclose(g, w, rtol=0.0, atol=1e-9 * scale):
            raise CompileError(f"compiled {ref.name()} disagrees with CasADi on output {name}: "
                               f"{g.ravel().tolist()} vs {w.ravel().tolist()}")
