"""C code generation of the controller: collect the Functions, then emit them.

In two steps as in acados: first *collect* the Functions (:func:`~clgp_casadi.codegen.functions.controller_functions`,
every one derived from the one symbolic :class:`~clgp_casadi.control_law.ControlLaw`),
then *emit* them into ONE C file plus its header with predictable names
``{plant}_{component}`` (:func:`generate_controller`), with ``casadi_real = double``.
Compilation and loading live in :mod:`clgp_casadi.jit`.
"""
from __future__ import annotations

import json
import tempfile
from collections.abc import Sequence
from dataclasses import dataclass, replace
from pathlib import Path

import casadi as ca
import numpy as np

from clgp_casadi.actuator import actuator_functions
from clgp_casadi.c_compiler import require_compiler
from clgp_casadi.cases import Case
from clgp_casadi.codegen import templates as tpl
from clgp_casadi.codegen.deployment import Deployment
from clgp_casadi.codegen.fmu import fmu_files
from clgp_casadi.codegen.functions import (
    ACTUATOR_COMPONENTS,
    COMPONENTS,
    JACOBIAN_COMPONENTS,
    SENSE_COMPONENTS,
    controller_functions,
)
from clgp_casadi.codegen.learner import PROJECT_RUNTIME_FILES, given_once, learner_settings, learner_texts, sim_values
from clgp_casadi.codegen.output import claim, locked, write_files
from clgp_casadi.codegen.targets import with_target
from clgp_casadi.control_law import ControlLaw, LawSettings
from clgp_casadi.design import Design
from clgp_casadi.errors import ClgpError, positive_scalar
from clgp_casadi.gp.compensator import compensator_function
from clgp_casadi.jit import CompileError, compile_library, generate_source, load_external
from clgp_casadi.loading import load_plant
from clgp_casadi.plant import Plant
from clgp_casadi.reference import Reference, ReferenceSpec, as_reference
from clgp_casadi.run_spec import SPEC_FILE, run_spec
from clgp_casadi.runtime.functions import plant_functions, sense_functions
from clgp_casadi.settings import SimulationSettings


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
    learner_files: tuple[Path, ...] = ()
    cmakelists: Path | None = None
    fmus: tuple[Path, ...] = ()

    @property
    def files(self) -> tuple[Path, ...]:
        """The generated text files (not the library or the FMUs)."""
        cm = () if self.cmakelists is None else (self.cmakelists,)
        return (self.c_file, self.header, self.sizes_header, self.main, self.makefile, *cm,
                self.readme, self.example_input, *self.learner_files)

    @property
    def sim(self) -> Path:
        """The closed-loop simulation binary that ``make -C directory sim`` builds."""
        return self.directory / f"{self.plant}_sim"

    def load(self, component: str) -> ca.Function:
        """``ca.external`` of ``{plant}_{component}`` (or ``jac_...``) from the library.

        Parameters
        ----------
        component : str
            A component of :data:`COMPONENTS` (prefixed with the plant name), or an exported C
            function name as is (e.g. a ``jac_...`` Jacobian).

        Returns
        -------
        casadi.Function
            The Function loaded from :attr:`library`.

        Raises
        ------
        ClgpError
            If no library was built (``compile=False``), the component is not exported, or the
            library file is missing.
        """
        if self.library is None:
            raise ClgpError("library", "not built: generate with compile=True")
        name = component if component in self.exported else f"{self.plant}_{component}"
        if name not in self.exported:
            raise ClgpError("component", f"must be one of {', '.join(COMPONENTS)}, got {component!r}")
        return load_external(name, self.library)


def example_inputs(step: ca.Function) -> list[np.ndarray]:
    """Deterministic, plausible inputs of ``{plant}_step`` (the example's stdin).

    ``t = 0.75``, ``ell_gp = sf2_gp = learn = 1``, ``m_rob = 0.05``, ``cl_M = I``; every other
    input uniform in [-1, 1] (``alpha_gp`` scaled by 0.1) from a fixed seed.

    Parameters
    ----------
    step : casadi.Function
        The fused step Function (its input names and sizes are used).

    Returns
    -------
    list of ndarray
        One array per input of ``step``, of that input's shape.
    """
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
        elif name == "cl_M":
            v = np.eye(shape[0])
        else:
            v = rng.uniform(-1.0, 1.0, shape) * (0.1 if name == "alpha_gp" else 1.0)
        out.append(np.asarray(v, dtype=float))
    return out


def generate_controller(plant: Plant | str | Path, out_dir: Path, *, design: Design | None = None,
                        reference: ReferenceSpec = None, law: LawSettings = LawSettings(),
                        dt: float | None = None, gp_points: int | None = None, compile: bool = False,
                        compiler: str = "gcc", compensator: ca.Function | None = None,
                        force: bool = False, case: str | Case = "e",
                        settings: SimulationSettings | None = None, refit_maxiter: int = 200,
                        fixed_hyperparameters: tuple[Sequence[float], float, float] | None = None,
                        runtime_reference: bool = False,
                        deployment: Deployment = Deployment()) -> CodegenResult:
    """Generate the C controller of ``plant`` into ``out_dir``; optionally compile it.

    Writes ``{plant}_controller.c/.h`` (every Function of :func:`controller_functions`
    and the Jacobians of :data:`JACOBIAN_COMPONENTS`, ``casadi_real = double``, or float with
    ``deployment.real``),
    ``{plant}_controller_sizes.h`` (dimensions and work sizes as macros), ``main.c`` (one
    fused step from numbers on stdin), ``Makefile``, ``CMakeLists.txt``, ``example_input.txt``,
    ``README.md`` and with ``deployment.fmu`` the FMUs (:mod:`clgp_casadi.codegen.fmu`); one
    plant per directory (:func:`~clgp_casadi.codegen.output.claim`).
    The output is deterministic: the same arguments give byte-identical files.
    Everything is generated in a private directory first and moved into ``out_dir`` under
    a lock (:mod:`clgp_casadi.codegen.output`): concurrent runs never mix their files, and
    a file in ``out_dir`` that codegen did not write is never replaced unless ``force``.
    ``compile=True`` also builds ``{plant}_controller_{hash}.so`` (:func:`compile_library`)
    and checks ``{plant}_step`` loaded with ``ca.external`` against the in-process Function.

    Parameters
    ----------
    plant : Plant, or a bundled model name / plant file path.
    design : gains and P (default :func:`clgp_casadi.design.design` defaults).
    reference : r(t), baked into the code (default 0.5 sin t).
    dt : sample time of the CL step in ``{plant}_step`` and ``{plant}_cl_matrix`` (s); default
        ``settings.dt`` (1e-3 without settings). Give it once: in ``settings`` or here.
    gp_points : N, the fixed GP window size of ``{plant}_gp_mean`` and ``{plant}_step``; default
        ``settings.gp.window`` (100 without settings). Give it once, too.
    compensator : casadi.Function, optional
        An external compensator for the u_GP slot (``x[n] -> u_gp``): a generated (SX/MX)
        Function is emitted into the C file as a dependency of ``{plant}_step``; a
        ``ca.external`` one is called by its C symbol, which the build must link (its
        library).  The step then has no window inputs.  A Python Callback cannot be
        generated. The C learner and ``make sim`` are then not generated (they run
        the online GP window).
    force : overwrite files in ``out_dir`` that codegen did not write (or that were edited).
    case, settings : what ``make sim`` simulates (default case e, :class:`SimulationSettings`
        defaults with the GP window ``gp_points`` and sample time ``dt``); the learner's
        schedule (CL end, GP data, refits) and stack capacity come from them too.
    refit_maxiter : iteration limit of the C learner's projected-BFGS hyperparameter refit.
    fixed_hyperparameters : ``(ell, sf2, sn2)``: no optimizer on the device, each refit only
        refactors the window with these values (a budgeted online GP).
    deployment : how the project is packaged and built (:class:`Deployment`: FMUs, the
        target, the precision of the generated numbers, the host compiler and default ``CC``; a
        target adds ``make mcu``/``qemu``/``mcu-size`` and its board files,
        :mod:`clgp_casadi.codegen.targets`).
    compiler : the same as ``deployment.compiler`` (give it in one of the two).
    runtime_reference : the learner's step (``{plant}_step_record``, so ``clgp_step``) takes
        ``r_ref = [r, r', ..., r^(n)]`` at the sample as an input instead of ``t`` with r(t)
        compiled in (the other exported functions keep r(t); ``make sim`` feeds r_ref from
        ``reference``).

    Returns
    -------
    CodegenResult

    Raises
    ------
    ClgpError
        Bad input, naming the field (``gp_points``, ``dt``, ``out``, ``compensator``).
    CompileError
        ``compile=True`` and gcc fails or the loaded step disagrees with CasADi.
    """
    source = _plant_source(plant)
    if not isinstance(plant, Plant):
        plant = load_plant(plant)
    if settings is not None and not isinstance(settings, SimulationSettings):
        raise ClgpError("settings", f"must be a SimulationSettings, got {type(settings).__name__}")
    dt, gp_points = given_once(settings, dt, gp_points)
    if not isinstance(deployment, Deployment):
        raise ClgpError("deployment", f"must be a Deployment, got {type(deployment).__name__}")
    if compiler != "gcc" and deployment.compiler not in ("gcc", compiler):  # the same as Deployment(compiler=)
        raise ClgpError("compiler", f"given twice: {compiler!r} and deployment's {deployment.compiler!r}")
    deployment = replace(deployment, compiler=compiler) if compiler != "gcc" else deployment
    if isinstance(gp_points, bool) or not isinstance(gp_points, (int, np.integer)) or gp_points < 1:
        raise ClgpError("gp_points", f"must be an integer >= 1, got {gp_points!r}")
    dt = positive_scalar("dt", dt)
    if compile:  # a missing compiler is named before anything is generated or written
        require_compiler(deployment.compiler)
    out = Path(out_dir)
    if out.exists() and not out.is_dir():
        raise ClgpError("out", f"is not a directory: {out}")
    des = design if design is not None else Design.for_plant(plant)
    ref = as_reference(reference, plant.channels)
    cl = ControlLaw(plant, des, ref, law)
    comp_fn = None if compensator is None else _codegen_compensator(compensator, plant.n)
    learner = learner_settings(plant, case, settings, dt, int(gp_points), refit_maxiter, fixed_hyperparameters,
                                bool(runtime_reference))
    case_obj, sim_settings = learner.case, learner.settings
    if isinstance(ref, Reference):  # a compiled-in r(t): finite with its derivatives over the whole run
        ref.check_over(sim_settings.T, sim_settings.dt, plant.orders)
    functions = controller_functions(cl, dt, int(gp_points), comp_fn, bool(runtime_reference))
    if comp_fn is None and sim_settings.sensors.accel == "estimated":  # no x_n' sensor
        functions.update(sense_functions(cl, sim_settings.sensors, dt))
    if not sim_settings.actuator.ideal:
        if comp_fn is not None:
            raise ClgpError("compensator", "actuator limits are generated into the C learner's clgp_step, "
                            "which a compensator replaces; use the online GP window")
        functions.update(actuator_functions(sim_settings.actuator, dt, plant.m, plant.name))
    emitted = _emitted(functions)
    name = f"{plant.name}_controller"
    step = functions["step"]
    inputs = example_inputs(step)
    info = tpl.ControllerInfo(plant=plant.name, n=plant.n, m=plant.m, gp_points=int(gp_points),
                              dt=dt, gains=tuple(float(v) for v in des.k), reference=ref.label,
                              law=law, casadi_version=ca.CasadiMeta.version())
    with_learner = comp_fn is None  # the learner runs the online GP window
    if with_learner:
        plant.require_true("the learner project's make sim")
    plant_fns = plant_functions(cl, dt, sim_settings.substeps) if with_learner else {}
    with tempfile.TemporaryDirectory(prefix="clgp-codegen-") as private:
        c_private = generate_source(emitted, name, Path(private), real=deployment.real)
        files = {c_private.name: c_private.read_bytes(), f"{name}.h": c_private.with_suffix(".h").read_bytes()}
        if with_learner:
            c_plant = generate_source(list(plant_fns.values()), f"{plant.name}_plant", Path(private),
                                      real=deployment.real)
            files.update({c_plant.name: c_plant.read_bytes(),
                          f"{plant.name}_plant.h": c_plant.with_suffix(".h").read_bytes()})
    texts = {
        f"{name}_sizes.h": tpl.sizes_header(info, emitted),
        "main.c": tpl.example_main(info, step),
        "Makefile": tpl.makefile(info, step, sim=with_learner, compiler=deployment.compiler),
        "CMakeLists.txt": tpl.cmakelists(info),
        "example_input.txt": tpl.example_input(step, inputs),
        "README.md": tpl.readme(info, emitted, step),
    }
    extra: tuple[str, ...] = ()
    if with_learner:
        called = {k: functions[k] for k in ("step_record", "gp_kernel", "gp_mean_block", "gp_kernel_grad", "cl_matrix",
                                            *SENSE_COMPONENTS, *ACTUATOR_COMPONENTS) if k in functions}
        w0 = case_obj.initial_weights(plant.w_star)
        texts.update(learner_texts(cl, learner, int(gp_points), called, w0, plant_fns, real=deployment.real))
        spec = run_spec(source, plant, case_obj, des, ref, law, sim_settings)
        texts[SPEC_FILE] = json.dumps(spec, indent=1, allow_nan=False) + "\n"
        extra = (f"{plant.name}_plant.c", f"{plant.name}_plant.h", "clgp_learner_config.h", *PROJECT_RUNTIME_FILES,
                 SPEC_FILE)
    texts, board = with_target(texts, deployment, plant.name, learner=with_learner, compile=compile)
    extra += board
    files.update({fname: text.encode("utf-8") for fname, text in texts.items()})
    if deployment.fmu:  # the controller and the plant as FMI 2.0 FMUs, built from these files
        sim = sim_values(cl, learner, case_obj.initial_weights(plant.w_star)) if with_learner else None
        files.update(fmu_files(files, deployment, sim, dt, bool(runtime_reference)))
    c_file = out / f"{name}.c"
    result = CodegenResult(
        plant=plant.name, directory=out, c_file=c_file, header=c_file.with_suffix(".h"),
        sizes_header=out / f"{name}_sizes.h", main=out / "main.c", makefile=out / "Makefile",
        readme=out / "README.md", example_input=out / "example_input.txt", functions=functions,
        exported=tuple(f.name() for f in emitted), learner_files=tuple(out / f for f in extra),
        cmakelists=out / "CMakeLists.txt", fmus=tuple(sorted(out / f for f in files if f.endswith(".fmu"))),
    )
    with locked(out):
        claim(out, plant.name, force=force)  # one plant's project per directory
        write_files(out, files, force=force)
        if compile:
            lib = compile_library(c_file, name, out, compiler=deployment.compiler)
            result = replace(result, library=lib)
    if compile:
        _check_loaded(result.load("step"), step, inputs)
    return result


def _plant_source(plant: Plant | str | Path) -> str | None:
    """What ``clgp report`` loads the plant from: a bundled name, a file's absolute path, or None."""
    from clgp_casadi.loading import bundled_models, plant_source

    if isinstance(plant, Plant):
        return plant_source(plant)
    if isinstance(plant, str) and plant in bundled_models():
        return plant
    return str(Path(plant).resolve())


def _emitted(functions: dict[str, ca.Function]) -> list[ca.Function]:
    """The Functions of the C file in :data:`COMPONENTS` order, each followed by its Jacobian
    if it is one of :data:`JACOBIAN_COMPONENTS`."""
    emitted: list[ca.Function] = []
    for comp in (*COMPONENTS, *SENSE_COMPONENTS, *ACTUATOR_COMPONENTS):
        if comp in functions:
            emitted.append(functions[comp])
            if comp in JACOBIAN_COMPONENTS:
                emitted.append(functions[comp].jacobian())
    return emitted


def _codegen_compensator(compensator: ca.Function, n: int) -> ca.Function:
    """Validate a compensator for C generation (sizes; no Python Callback)."""
    f = compensator_function(compensator, n)
    if f.class_name() == "CallbackInternal":
        raise ClgpError("compensator", f"{f.name()} cannot be generated as C (a Python Callback?); "
                        "pass a CasADi SX/MX Function or a ca.external")
    return f


def _check_loaded(ext: ca.Function, ref: ca.Function, inputs: Sequence[np.ndarray]) -> None:
    """Raise :class:`CompileError` unless the loaded step matches the in-process one."""
    got, want = ext.call(list(inputs)), ref.call(list(inputs))
    for name, g, w in zip(ref.name_out(), got, want):
        g, w = np.asarray(g, dtype=float), np.asarray(w, dtype=float)
        scale = max(float(np.max(np.abs(w), initial=0.0)), 1.0)
        if not np.allclose(g, w, rtol=0.0, atol=1e-9 * scale):
            raise CompileError(f"compiled {ref.name()} disagrees with CasADi on output {name}: "
                               f"{g.ravel().tolist()} vs {w.ravel().tolist()}")
