"""Text templates of the standalone C example emitted by :mod:`clgp_casadi.codegen`.

Pure string formatting from CasADi Function metadata (names, shapes, work sizes): the
sizes header, ``main.c``, ``Makefile``, ``example_input.txt`` and ``README.md``. No
timestamps or absolute paths, so the output is deterministic.
"""
from __future__ import annotations

import string
from collections.abc import Sequence
from dataclasses import dataclass
from importlib import resources
from typing import Any

import casadi as ca
import numpy as np

#: What each input / output name means (README and main.c comments).
DESCRIPTIONS: dict[str, str] = {
    "t": "time t (s); the reference r(t) is compiled in",
    "x": "measured state x = [x_1..x_n]",
    "w": "current weight estimate w",
    "ZtZ": "history stack Z^T Z (m x m, column-major)",
    "cl_M": "CL stack matrix from <plant>_cl_matrix(ZtZ): (I + dt Gamma Z^T Z)^-1 (implicit) or -Gamma Z^T Z",
    "Zty": "history stack Z^T y",
    "learn": "1 while concurrent learning runs, 0 freezes w",
    "m_rob": "robust gain m in force (0 disables u_rob)",
    "X_gp": "GP window inputs, N x n (column-major: all x_1, then all x_2, ...)",
    "alpha_gp": "GP weights alpha = (K + sn2 I)^-1 y (all 0 disables u_GP)",
    "ell_gp": "GP length scales ell_i",
    "sf2_gp": "GP signal variance sf^2",
    "X": "GP window inputs, N x n (column-major)",
    "alpha": "GP weights alpha = (K + sn2 I)^-1 y",
    "ell": "GP length scales ell_i",
    "sf2": "GP signal variance sf^2",
    "u_gp": "GP compensation u_GP = mu(x)",
    "a_meas": "measured free acceleration a = x_n' - u",
    "u": "control input u = u_FBL + u_SFB + u_ref - u_GP - u_rob",
    "w_next": "w for the next sample: w + learn (cl_step(w) - w)",
    "u_rob": "robust term u_rob = -m sgn(b^T P e)",
    "s": "s = b^T P e",
    "V": "Lyapunov function V = e^T P e",
    "m_next": "robust gain m = (1 + rho)|a - w^T phi - u_GP| for the next sample's m_rob",
    "V_dot": "V' = -e^T S e + 2 s r",
    "r": "residual r = w^T phi - a + u_GP + u_rob",
    "phi": "regressor phi(x)",
    "u_fbl": "u_FBL = -w^T phi(x)",
    "u_sfb": "u_SFB = k e",
    "u_ref": "u_ref = r^(n)(t)",
    "e": "tracking error e = x_ref(t) - x",
    "w_dot": "w' = -Gamma (phi s + Z^T Z w - Z^T y)",
    "mu": "GP posterior mean mu(x) = sum_j alpha_j k(x, X_j)",
    "m": "next robust gain m = (1 + rho) |a - w^T phi - u_GP|",
    "w_phi": "w^T phi(x) (the GP target is a - w^T phi)",
    "r_ref": "the reference at the sample, [r, r', ..., r^(n)] (a run-time input)",
    "d": "difference x_a - x_b of two window points",
    "log_ell": "log length scales log ell_i",
    "log_sf2": "log signal variance log sf^2",
    "k": "kernel value k = sf2 exp(sum_i c_i d_i^2), c_i = -1/(2 ell_i^2)",
    "dk_dtheta": "dk / d[log ell, log sf2] (the marginal-likelihood gradient's dK/dtheta)",
    "x2": "second kernel argument x'",
}


class _Template(string.Template):
    delimiter = "@@"  # C and make use $ themselves


def render(name: str, **values: str) -> str:
    """A template of ``codegen/c_templates`` (package data) with its ``@@{name}`` fields filled.

    Parameters
    ----------
    name : str
        The template's file name (``main.c.in``, ``Makefile.in``).
    **values : str
        The fields.

    Returns
    -------
    str
        The text; a field the template names and ``values`` lacks is a KeyError.
    """
    text = resources.files("clgp_casadi.codegen").joinpath("c_templates", name).read_text(encoding="utf-8")
    return _Template(text).substitute(values)


@dataclass(frozen=True)
class ControllerInfo:
    """The numbers a reader of the generated files needs (all baked into the C)."""

    plant: str
    n: int
    m: int
    gp_points: int
    dt: float
    gains: tuple[float, ...]
    reference: str
    law: Any
    casadi_version: str

    @property
    def macro(self) -> str:
        """The plant name in upper case, the prefix of the generated C macros."""
        return self.plant.upper()


def _shape(f: ca.Function, i: int, out: bool) -> str:
    sp = f.sparsity_out(i) if out else f.sparsity_in(i)
    r, c = sp.size1(), sp.size2()
    dims = f"{r}" if c == 1 else f"{r} x {c}"
    return dims if sp.is_dense() else f"{dims}, nnz {sp.nnz()}"


def _nnz(f: ca.Function, out: bool) -> list[int]:
    n = f.n_out() if out else f.n_in()
    return [int((f.sparsity_out(i) if out else f.sparsity_in(i)).nnz()) for i in range(n)]


def _list(values: Sequence[int]) -> str:
    return "{" + ", ".join(str(v) for v in values) + "}"


def sizes_header(info: ControllerInfo, functions: Sequence[ca.Function]) -> str:
    """``{plant}_controller_sizes.h``: dimensions, nonzeros and work sizes as macros.

    Parameters
    ----------
    info : ControllerInfo
        Plant name, dimensions, window size and sample time.
    functions : sequence of casadi.Function
        Every Function in ``{plant}_controller.c``.

    Returns
    -------
    str
        The header text.
    """
    P = info.macro
    guard = f"{P}_CONTROLLER_SIZES_H"
    lines = [
        f"/* {info.plant}_controller_sizes.h: dimensions and work-array sizes of {info.plant}_controller.c.",
        f" * Generated by clgp_casadi (CasADi {info.casadi_version}); do not edit.",
        " * SZ_* are the CasADi Functions' sz_arg/sz_res/sz_iw/sz_w: an upper bound of what each",
        " * generated <f>_work() reports, so static arrays of these sizes serve every call.",
        " * NNZ_IN / NNZ_OUT: stored entries per input / output (matrices column-major). */",
        f"#ifndef {guard}", f"#define {guard}", "",
        f"#define {P}_NX {info.n}  /* state dimension n */",
        f"#define {P}_NW {info.m}  /* regressor length m */",
        f"#define {P}_GP_POINTS {info.gp_points}  /* GP window size N */",
        f"#define {P}_DT {info.dt!r}  /* sample time of the CL update in {info.plant}_step (s) */", "",
    ]
    tot = {"ARG": 0, "RES": 0, "IW": 0, "W": 0}
    for f in functions:
        F = f.name().upper()
        sz = {"ARG": f.sz_arg(), "RES": f.sz_res(), "IW": f.sz_iw(), "W": f.sz_w()}
        nin, nout = _nnz(f, False), _nnz(f, True)
        ins = ", ".join(f"{a}[{_shape(f, i, False)}]" for i, a in enumerate(f.name_in()))
        outs = ", ".join(f"{a}[{_shape(f, i, True)}]" for i, a in enumerate(f.name_out()))
        lines.append(f"/* {f.name()}({ins})" if len(ins) < 200 else f"/* {f.name()}({f.n_in()} inputs)")
        lines.append(f"     -> ({outs}) */" if len(outs) < 200 else f"     -> ({f.n_out()} outputs) */")
        lines += [f"#define {F}_N_IN {f.n_in()}", f"#define {F}_N_OUT {f.n_out()}",
                  f"#define {F}_NNZ_IN {_list(nin)}", f"#define {F}_NNZ_IN_TOTAL {sum(nin)}",
                  f"#define {F}_NNZ_OUT {_list(nout)}", f"#define {F}_NNZ_OUT_TOTAL {sum(nout)}"]
        lines += [f"#define {F}_SZ_{k} {v}" for k, v in sz.items()]
        lines.append("")
        tot = {k: max(tot[k], sz[k]) for k in tot}
    lines.append(f"/* The largest over all functions in {info.plant}_controller.c. */")
    lines += [f"#define {P}_CONTROLLER_SZ_{k} {v}" for k, v in tot.items()]
    lines += ["", f"#endif /* {guard} */", ""]
    return "\n".join(lines)


def example_main(info: ControllerInfo, step: ca.Function) -> str:
    """``main.c``: read the step inputs from stdin, run one step, print every output.

    Parameters
    ----------
    info : ControllerInfo
        Plant name and dimensions.
    step : casadi.Function
        The fused ``{plant}_step`` Function.

    Returns
    -------
    str
        The C source.
    """
    p, F = info.plant, step.name().upper()
    order = "\n".join(f" *   {name:<9} {_nnz(step, False)[i]:>5} numbers  {DESCRIPTIONS.get(name, '')}"
                      for i, name in enumerate(step.name_in()))
    return render("main.c.in", step=step.name(), plant=p, F=F, nnz_in_total=str(step.nnz_in()), order=order)


def makefile(info: ControllerInfo, step: ca.Function, sim: bool = True, compiler: str = "gcc") -> str:
    """``Makefile``: the example with the strict flags, ``run``, ``lib``, ``sim``, ``clean``.

    Without ``sim`` (a controller with an external compensator, no learner), ``make sim``
    says so and fails.

    Parameters
    ----------
    info : ControllerInfo
        Plant name.
    step : casadi.Function
        The fused step Function.
    sim : bool, optional
        Include the learner and closed-loop simulation targets (default True).
    compiler : str, optional
        The default ``CC`` (``make CC=...`` or the environment's ``CC`` override it).

    Returns
    -------
    str
        The Makefile text.
    """
    text = render("Makefile.in", plant=info.plant, cc=compiler)
    if not sim:
        head, _, _ = text.partition("clgp_learner.o:")
        text = (head + "sim:\n\t@echo 'no closed-loop simulation: this controller has an external "
                "compensator (no online GP learner)'; exit 1\n\nclean:\n\trm -f $(EXAMPLE) main.o "
                f"{info.plant}_controller.o lib{info.plant}_controller.so\n\n.PHONY: all lib run sim clean\n")
    return text


def cmakelists(info: ControllerInfo) -> str:
    """``CMakeLists.txt``: the library target ``{plant}_controller`` (controller + learner) and,
    at the top level, the executables ``{plant}_sim`` and ``{plant}_step_example``.

    Parameters
    ----------
    info : ControllerInfo
        Plant name.

    Returns
    -------
    str
        The CMake text (``add_subdirectory`` it from a firmware project).
    """
    return render("CMakeLists.txt.in", plant=info.plant, P=info.macro)


def example_input(step: ca.Function, inputs: Sequence[np.ndarray]) -> str:
    """``example_input.txt``: one line per step input, entries column-major (%.17g).

    Parameters
    ----------
    step : casadi.Function
        The fused step Function.
    inputs : sequence of ndarray
        One array per step input (e.g. from ``example_inputs``).

    Returns
    -------
    str
        The text, one line per input.
    """
    lines = [" ".join(f"{x:.17g}" for x in np.asarray(v, dtype=float).ravel(order="F")) for v in inputs]
    return "\n".join(lines) + "\n"


def _io_table(f: ca.Function) -> list[str]:
    rows = ["| | name | shape | meaning |", "|---|---|---|---|"]
    for i, name in enumerate(f.name_in()):
        rows.append(f"| in {i} | `{name}` | {_shape(f, i, False)} | {DESCRIPTIONS.get(name, '')} |")
    for i, name in enumerate(f.name_out()):
        rows.append(f"| out {i} | `{name}` | {_shape(f, i, True)} | {DESCRIPTIONS.get(name, '')} |")
    return rows


def _work(f: ca.Function) -> str:
    return f"sz_arg {f.sz_arg()}, sz_res {f.sz_res()}, sz_iw {f.sz_iw()}, sz_w {f.sz_w()}"


def readme(info: ControllerInfo, functions: Sequence[ca.Function], step: ca.Function) -> str:
    """``README.md``: files, build, calling sequence, and every function's signature.

    Parameters
    ----------
    info : ControllerInfo
        Plant, dimensions, gains, reference and law settings.
    functions : sequence of casadi.Function
        Every Function in ``{plant}_controller.c``.
    step : casadi.Function
        The fused step Function.

    Returns
    -------
    str
        The Markdown text.
    """
    p, P = info.plant, info.macro
    law = info.law
    parts = [
        f"# Generated C controller: `{p}`",
        "",
        f"Generated by clgp_casadi with CasADi {info.casadi_version}. Plant order n = {info.n}, "
        f"m = {info.m} regressor entries, GP window N = {info.gp_points} points, sample time "
        f"dt = {info.dt!r} s, gains k = {list(info.gains)}, reference r(t) = {info.reference}, "
        f"Gamma_W = {law.gamma!r}, rho = {law.robust.rho!r}, robust mode `{law.robust.mode}`. "
        "Gains, P, the reference and dt are compiled in as constants; regenerate to change them.",
        "",
        "## Files",
        "",
        f"- `{p}_controller.c`, `{p}_controller.h`: every function below (ISO C99, `casadi_real` = double).",
        f"- `{p}_controller_sizes.h`: dimensions (`{P}_NX`, `{P}_NW`, `{P}_GP_POINTS`), nonzeros per "
        f"input/output and work sizes (`{step.name().upper()}_SZ_W`, ..., `{P}_CONTROLLER_SZ_*` = the largest).",
        f"- `main.c`, `Makefile`, `example_input.txt`: one fused step `{step.name()}` from numbers on stdin.",
        "- `clgp_learner.h/.c`, `clgp_learner_config.h`: the online learner in C (history stack, GP "
        "window, hyperparameter refit, double-buffered parameters); `" + p + "_plant.c/.h` (the true "
        "plant, RK4) and `" + p + "_sim.c`: `make sim`." if "X_gp" in step.name_in() else "",
        "",
        "## Build and run",
        "",
        "```sh",
        "make        # strict: -std=c99 -Wall -Wextra -Werror -pedantic -Wno-unused-parameter",
        "make run    # ./" + p + "_step_example < example_input.txt",
        "make CC=clang CFLAGS=-O3    # another compiler or flags (CC defaults to clgp codegen --compiler)",
        "cmake -S . -B build && cmake --build build   # the same with CMake (add_subdirectory: the library "
        + p + "_controller)",
        "```",
        "",
        "## Calling sequence",
        "",
        "Every function has CasADi's signature `int f(const casadi_real** arg, casadi_real** res, "
        "casadi_int* iw, casadi_real* w, int mem)`: `arg[i]` points to input i, `res[i]` to output i "
        "(entries column-major), `iw`/`w` are work arrays of at least `SZ_IW`/`SZ_W` entries, `mem` "
        "comes from `f_checkout()`. Nothing is allocated; the return value is 0 on success. Each sample:",
        "",
        "1. read x_k (and the measured x_n', giving a_k = x_n' - u_(k-1));",
        f"2. `{step.name()}({', '.join(step.name_in())})` "
        "-> u_k, w_(k+1), u_GP, u_rob, s, V, m_next; apply u_k;",
        "3. keep w_(k+1) and m_next (the `m_rob` of the next sample; 0 at the first sample). "
        f"`{p}_robust_gain` computes m alone, for a loop that does not call the fused step;",
        "4. outside the control interrupt: record the history stack (ZtZ, Zty), and when it changes "
        f"recompute `cl_M = {p}_cl_matrix(ZtZ)`; "
        + ("refit/update the GP window (X_gp, alpha_gp, ell_gp, sf2_gp); swap them in between samples."
           if "X_gp" in step.name_in() else
           "u_GP comes from the compensator compiled into (or linked with) the step."),
        "",
    ]
    if "X_gp" in step.name_in():
        parts += [
            "## The online learner (`clgp_learner.h`)",
            "",
            "`clgp_learner.c` does steps 1-4 with fixed memory (one `clgp_controller`, statically "
            "allocated): `clgp_init(&c, w0, x0)` once; each sample in the interrupt "
            "`clgp_step(&c, t_k, x_k, &a_k, &u_k)`; in the background `clgp_learn(&c)`, which records "
            "the history stack, updates the GP window (O(N^2)), refits the hyperparameters when due "
            "and publishes the new parameters with one store, never blocking `clgp_step`. "
            "`make sim` builds `" + p + "_sim`: the closed loop of the chosen case in C (plant from "
            "the same symbolic model, RK4), printing the simulate JSON keys; `./" + p + "_sim --T 12` "
            "runs 12 s, `./" + p + "_sim --help` lists its options, keys, files and exit codes.",
            "",
        ]
    parts += [
        "## Functions",
        "",
    ]
    for f in functions:
        if f.name().startswith("jac_"):
            continue
        parts += [f"### `{f.name()}`", "", f"Work sizes: {_work(f)}.", ""] + _io_table(f) + [""]
    jacs = [f for f in functions if f.name().startswith("jac_")]
    if jacs:
        parts += ["### Jacobians", "",
                  "`jac_f` takes the inputs of `f` followed by its outputs (`out_*`, not read) and "
                  "returns the blocks `jac_<out>_<in>` = d out / d in, in that order (the layout "
                  "`ca.external` expects to differentiate `f`).", "",
                  "| function | inputs | outputs | work sizes |", "|---|---|---|---|"]
        for f in jacs:
            parts.append(f"| `{f.name()}` | {f.n_in()} | {f.n_out()} | {_work(f)} |")
        parts.append("")
    return "\n".join(parts)
