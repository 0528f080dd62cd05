"""The figures of docs/performance.md, one function per ``{{name}}`` field of benchmarks/performance.md.in.

Each reads one section of results.json (the keys the benchmark modules write: ``whole_job``,
``gp_bench``, ``step_bench``, ``scaling``, ``memory``, ``codegen_bench``, ``mcu_bench``,
``loop_bench``, ``gp_mean_bench``, ``user_loop_bench``, ``process_bench``, ``interface_bench``,
``learning_bench``) and nothing else: no figure of the page is typed.  Ratios are
baseline / candidate of the same run; where a benchmark keeps every repeat, the table shows
the ratio of the minima and of the medians.
"""
from __future__ import annotations

import statistics
from collections.abc import Callable
from typing import Any

from benchmarks.__main__ import SECTIONS
from benchmarks.report_render import NOT_MEASURED, Node, ReportError, count, duration, figure, num, sig, table, times


def _find(rows: Node, **match: Any) -> Node:
    """The row of ``rows`` whose keys have the values ``match`` (an error naming them if none has)."""
    for r in rows:
        if all(k in r and r[k] == v for k, v in match.items()):
            return r
    raise ReportError(rows.path, f"no row with {match}")


def _min_median(values: Node) -> tuple[float, float]:
    xs = [float(v) for v in values]
    return min(xs), statistics.median(xs)


# --- the whole file --------------------------------------------------------------------------------


def _per_section(results: Node, rows_of: Callable[[str, Node], list[list[str]]], width: int) -> list[list[str]]:
    """The rows of every section the benchmarks know, in their order; an absent one as not measured."""
    sections, rows = results["sections"], []
    for name in SECTIONS:
        rows += rows_of(name, sections[name]) if name in sections else [[name, NOT_MEASURED, *[""] * (width - 2)]]
    return rows


def _target_rows(name: str, s: Node) -> list[list[str]]:
    rows = []
    for t in s["targets"]:
        unit = t["unit"]
        fmt = (lambda x, u=unit: times(x) if u == "x" else f"{num(x)}{' ' + u if u else ''}")  # noqa: E731
        verdict = "yes" if t["met"] else "no"
        if "missing_factor" in t:
            verdict += f", by {t.number('missing_factor'):.2f}x"
        rows.append([name, t["target"], fmt(t["measured"]), f"{t['comparison']} {fmt(t['goal'])}", verdict])
    return rows


@figure("targets")
def targets(results: Node) -> str:
    """Every target of every section; the sections results.json lacks, as not measured."""
    return table(["section", "target", "measured", "goal", "met?"], _per_section(results, _target_rows, 5))


@figure("machine")
def machine(results: Node) -> str:
    """The machine results.json was last written on (its top-level record)."""
    m = results["machine"]
    blas = "; ".join(f"{b['internal_api']} {b['version']} ({b['threading_layer']}, {b['num_threads']} threads, "
                     f"{b['architecture']})" for b in m["blas"])
    return table(["", ""], [["CPU", f"`{m['cpu']}`, `nproc` = {m['nproc']}"], ["OS", f"`{m['platform']}`"],
                            ["Python, numpy, scipy", f"{m['python']}, {m['numpy']}, {m['scipy']}"],
                            ["CasADi, scikit-learn", f"{m['casadi']}, {m['scikit-learn']}"], ["BLAS", blas]])


def _run_row(name: str, s: Node) -> list[list[str]]:
    load = f"{num(s['loadavg_start'], '.2f')}-{num(s['loadavg_end'], '.2f')}"
    return [[name, s["date"], s["machine"]["cpu"], load, f"{s.number('wall_s'):.0f} s", "yes" if s["quick"] else "no"]]


@figure("runs")
def runs(results: Node) -> str:
    """When and where each section ran: date, CPU, load, wall time, quick mode."""
    return table(["section", "run", "CPU", "load (1 min)", "wall", "--quick"], _per_section(results, _run_row, 6))


# --- mcu ----------------------------------------------------------------------------------------------


def _mcu(s: Node, target: str, real: str, n: int | None = None) -> Node:
    if n is not None:
        return _find(s["rows"], target=target, real=real, N=n)
    rows = [r for r in s["rows"] if r["target"] == target and r["real"] == real]
    if not rows:
        raise ReportError(s["rows"].path, f"no {target} {real} row")
    return max(rows, key=lambda r: r.number("N"))


_PARTS = {"cortex-m4f": "Cortex-M4F", "cortex-m7": "Cortex-M7"}


@figure("mcu_table", "mcu")
def mcu_table(s: Node) -> str:
    rows = []
    for r in s["rows"]:
        real = "double (software)" if r["target"] == "cortex-m4f" and r["real"] == "double" else r["real"]
        rows.append([_PARTS.get(r["target"], r["target"]), real, str(r["N"]),
                     f"{r.number('flash') / 1000:.3g} KB", f"{r.number('ram') / 1000:.3g} KB", count(r.number("step")),
                     count(r.number("update")), f"{num(r.number('refit'))} ({r['refit_evaluations']})",
                     duration(r.number("step_us") * 1e-6), f"{sig(r.number('max_rate_khz'))} kHz",
                     duration(r.number("refit_ms") * 1e-3)])
    return table(["target", "real", "N", "flash", "RAM", "instructions per `clgp_step`", "per window update",
                  "per refit (LML evaluations)", "`clgp_step`", "step rate", "refit"], rows)


@figure("mcu_clock", "mcu")
def mcu_clock(s: Node) -> str:
    return " and ".join(f"{_mcu(s, t, real)['part_mhz']:.0f} MHz" for t, real in
                        (("cortex-m4f", "float"), ("cortex-m7", "double")))


@figure("mcu_n_max", "mcu")
def mcu_n_max(s: Node) -> str:
    return str(_mcu(s, "cortex-m4f", "float")["N"])


@figure("mcu_soft_double", "mcu")
def mcu_soft_double(s: Node) -> str:
    """M4F double / float instructions per step at the largest N."""
    return f"{_mcu(s, 'cortex-m4f', 'double').number('step') / _mcu(s, 'cortex-m4f', 'float').number('step'):.0f}"


@figure("mcu_budget", "mcu")
def mcu_budget(s: Node) -> str:
    """Share of a 1 kHz period the step takes at the largest N: M4F float, M7 double."""
    f, d = _mcu(s, "cortex-m4f", "float"), _mcu(s, "cortex-m7", "double")
    return (f"{f.number('step_us') / 10:.2g} % of the M4F's budget in float ({duration(f.number('step_us') * 1e-6)}) "
            f"and {d.number('step_us') / 10:.2g} % of the M7's in double")


@figure("mcu_refits", "mcu")
def mcu_refits(s: Node) -> str:
    """The refit at the largest N: M7 double, M4F float, with their evaluation counts."""
    f, d = _mcu(s, "cortex-m4f", "float"), _mcu(s, "cortex-m7", "double")
    return (f"{duration(d.number('refit_ms') * 1e-3)} on the M7 ({d['refit_evaluations']} likelihood evaluations), "
            f"{duration(f.number('refit_ms') * 1e-3)} on the M4F in float ({f['refit_evaluations']} evaluations)")


# --- loop -------------------------------------------------------------------------------------------


@figure("loop_baseline", "loop")
def loop_baseline(s: Node) -> str:
    return f"`{s['baseline']}`"


@figure("loop_table", "loop")
def loop_table(s: Node) -> str:
    rows = []
    for case, c in s["cases"].items():
        marginal = c["marginal_us_per_sample_median"]
        rows.append([f"case {case}, the loop alone, per sample (median)", f"{marginal.number('baseline'):.3g} us",
                     f"{marginal.number('candidate'):.3g} us", times(c.number("marginal_ratio_min")),
                     times(c.number("marginal_ratio_median"))])
        lo, med = c["us_per_sample_min"], c["us_per_sample_median"]
        rows.append([f"case {case}, whole call per sample (min; median)",
                     f"{lo.number('baseline'):.3g}; {med.number('baseline'):.3g} us",
                     f"{lo.number('candidate'):.3g}; {med.number('candidate'):.3g} us",
                     times(c.number("ratio_min")), times(c.number("ratio_median"))])
    comp = s["compile"]
    cold = f"{comp.number('cold_minus_warm_s_min'):.2g}; {comp.number('cold_minus_warm_s_median'):.2g} s"
    rows.append(["first `simulate` with an empty cache minus a warm one (min; median)", "", cold, "", ""])
    return table(["", f"Python loop ({s['baseline']})", "compiled runtime", "ratio of minima", "ratio of medians"],
                 rows)


# --- gp mean ---------------------------------------------------------------------------------------


@figure("gp_mean_table", "gp_mean")
def gp_mean_table(s: Node) -> str:
    rows = [[str(r["n"]), str(r["opt"]), str(r["N"]), f"{r.number('per_point_ns_min'):.0f}; "
             f"{r.number('per_point_ns_median'):.0f}", f"{r.number('blocked_ns_min'):.0f}; "
             f"{r.number('blocked_ns_median'):.0f}", times(r.number("ratio_min"), ".2f"),
             times(r.number("ratio_median"), ".2f"), f"{r.number('max_rel_diff'):.1e}",
             f"{r.number('blocked_ns_per_point_median'):.3g}", f"{r.number('exp_ns_median'):.3g}"] for r in s["rows"]]
    return table(["n", "level", "N", "a kernel call per point, ns (min; median)", f"blocks of {s['block']}, ns (min; "
                  "median)", "ratio of minima", "ratio of medians", "largest relative difference",
                  "blocks, ns per point", "libm `exp`, ns per call"], rows)


# --- codegen ---------------------------------------------------------------------------------------


@figure("codegen_step", "codegen")
def codegen_step(s: Node) -> str:
    ref = _find(s["step"], variant="generated static -O2")
    rows = [[r["variant"], f"{r.number('ns_per_step'):.0f}", f"{r.number('ns_median'):.0f}",
             times(ref.number("ns_per_step") / r.number("ns_per_step"), ".2f")] for r in s["step"]]
    return table(["C step (paper plant, N = 100)", "ns, min", "ns, median", "speed vs generated -O2 (min)"], rows) + (
        f"\n\nGenerated / hand-written at -O2: {times(s.number('generated_over_hand_O2'), '.3f')}; largest relative "
        f"difference of their outputs {s.number('hand_vs_generated_max_rel_diff'):.1e}.")


@figure("codegen_case_e", "codegen")
def codegen_case_e(s: Node) -> str:
    w = s["whole_case_e"]
    return table(["30 s case e", "`make sim` (C)", "`simulate`"], [
        ["wall", f"{w.number('c_wall_s'):.3g} s", f"{w.number('python_wall_s'):.3g} s"],
        ["ratio", "1", times(w.number("python_ratio"))],
        ["average tracking error", f"{w.number('c_avg_tracking_error_pct'):.5g} %",
         f"{w.number('python_avg_tracking_error_pct'):.5g} %"],
        ["refits (likelihood evaluations)", f"{w['c_refits']} ({w['c_likelihood_evaluations']})", ""],
        ["largest difference of w at the end", f"{w.number('w_final_max_diff'):.1e}", ""]])


@figure("codegen_learner", "codegen")
def codegen_learner(s: Node) -> str:
    rows = [[str(r["N"]), f"{r.number('step_ns'):.0f}", f"{r.number('add_us'):.3g}", f"{r.number('refit_ms_c'):.3g}",
             str(r["refit_evals"]), f"{r.number('refit_ms_python'):.3g}", times(r.number("python_ratio")),
             f"{r.number('controller_kB'):.0f}"] for r in s["learner"]]
    return table(["N", "`clgp_step` ns", "window add us", "cold refit ms (C)", "LML evaluations", "refit ms (Python)",
                  "Python / C", "controller kB"], rows)


# --- user loop -------------------------------------------------------------------------------------


@figure("user_loop_table", "user_loop")
def user_loop_table(s: Node) -> str:
    rows = [[r["learn"], r["paced"], count(r.number("samples")), f"{r.number('median_us'):.3g}",
             f"{r.number('p99_us'):.3g}", duration(r.number("max_us") * 1e-6), str(r["missed"]), str(r["fits"])]
            for r in s["rows"]]
    return table(["learn", "paced", "samples", "median us", "p99 us", "max", "missed deadlines", "GP fits"], rows)


# --- whole job -------------------------------------------------------------------------------------


@figure("whole_table", "whole")
def whole_table(s: Node) -> str:
    t = s["times_s"]
    base_min, base_med = _min_median(t["baseline"])
    labels = {"baseline": "baseline (numpy + Python RK4 + scikit-learn)", "clgp": "`run_cases()`",
              "clgp_compiled": "the five cases with `simulate(..., backend=\"compiled\")`"}
    rows = []
    for key, label in labels.items():
        if key not in t:
            rows.append([label, NOT_MEASURED, "", "", ""])
            continue
        lo, med = _min_median(t[key])
        rows.append([label, f"{lo:.3g} s", f"{med:.3g} s", times(base_min / lo), times(base_med / med)])
    return table(["", "min", f"median of {s['repeats']}", "ratio of minima", "ratio of medians"], rows)


@figure("whole_per_case", "whole")
def whole_per_case(s: Node) -> str:
    fits = s["gp_fit_time_s"]
    rows = [[case, f"{c.number('baseline_s'):.2f}", f"{c.number('clgp_s'):.2f}",
             times(c.number("baseline_s") / c.number("clgp_s")),
             num(fits["baseline"][case], ".2f"), num(fits["clgp"][case], ".2f")]
            for case, c in s["per_case_last_s"].items()]
    return table(["case", "baseline s", "clgp s", "ratio", "GP fits, baseline s", "GP fits, clgp s"], rows)


@figure("whole_tables", "whole")
def whole_tables(s: Node) -> str:
    indent = lambda text: "\n".join("    " + line for line in text.splitlines())  # noqa: E731
    return (f"`run_cases()`:\n\n{indent(s['table_clgp'])}\n\nthe baseline:\n\n{indent(s['table_baseline'])}\n\n"
            f"Largest relative difference of the average tracking errors "
            f"**{s.number('max_rel_diff_avg_tracking_error'):.1e}** (of all phase errors "
            f"{s.number('max_rel_diff_phase_tracking_error'):.1e}).")


# --- GP ------------------------------------------------------------------------------------------


@figure("gp_fit_table", "gp")
def gp_fit_table(s: Node) -> str:
    rows = [[str(r["N"]), r["data"], str(r["restarts"]), r["blas"], sig(r.number("clgp_ms")),
             sig(r.number("sklearn_ms")), f"**{r.number('ratio'):.2f}**", f"{r.number('lml_clgp'):.3f}",
             f"{r.number('lml_diff'):+.1e}", f"{r.number('lml_clgp_at_sklearn_theta_minus_sklearn'):+.1e}"]
            for r in s["fit"]["rows"]]
    return table(["N", "data", "restarts", "BLAS", "clgp ms", "sklearn ms", "ratio of medians", "LML clgp",
                  "LML clgp - sklearn", "check"], rows)


@figure("gp_profile", "gp")
def gp_profile(s: Node) -> str:
    p = s["fit_profile"]
    rows = [[f"`{r['function']}`", f"{r.number('calls_per_fit'):.0f}", f"{r.number('own_ms_per_fit'):.3g}",
             f"{100 * r.number('share'):.0f} %"] for r in p["top_own_time"]]
    return (f"N = {p['N']}, {p['fits']} fits under cProfile, {p.number('ms_per_fit_profiled'):.3g} ms per fit, "
            f"{p.number('evaluations_per_fit'):.0f} likelihood evaluations per fit (LML {p.number('lml'):.3f}):\n\n"
            + table(["function", "calls per fit", "own ms per fit", "share"], rows))


@figure("gp_predict_table", "gp")
def gp_predict_table(s: Node) -> str:
    p = s["predict"]
    rows = [[r["implementation"], f"{r.number('ns'):.0f}", times(r.number("speedup_vs_sklearn"))] for r in p["rows"]]
    return table(["implementation", "ns/call", "vs scikit-learn"], rows) + (
        f"\n\n|compiled - scikit-learn| = {p.number('abs_diff_vs_sklearn'):.1e}.")


@figure("gp_window_table", "gp")
def gp_window_table(s: Node) -> str:
    rows = [[str(r["N"]), f"{r.number('add_us'):.0f}", f"{r.number('fixed_refit_us'):.0f}",
             f"{r.number('full_refit_us'):.0f}", f"{r.number('vs_fixed'):.2g}", f"**{r.number('vs_full'):.3g}**"]
            for r in s["window"]["rows"]]
    return table(["N", "add us", "fixed-hyperparameter fit us", "full refit us", "fixed / add", "full / add"], rows)


# --- step ------------------------------------------------------------------------------------------

_VARIANTS = (("numpy", "numpy"), ("casadi_vm", "CasADi VM"), ("compiled_buffer", "compiled buffer"),
             ("c_loop", "C loop"))


@figure("step_table", "step")
def step_table(s: Node) -> str:
    by_plant: dict[str, dict[str, Any]] = {}
    for r in s["rows"]:
        by_plant.setdefault(r["plant"], {})[r["variant"]] = r
    rows = []
    for plant, v in by_plant.items():
        base_min, base_med = _min_median(v["numpy"]["ns_all"])
        cells = [plant, str(v["numpy"]["order"])]
        for key, _ in _VARIANTS:
            lo, med = _min_median(v[key]["ns_all"])
            cells.append(f"{med:.0f}" if key == "numpy" else f"{med:.0f} ({base_min / lo:.3g}x; {base_med / med:.3g}x)")
        c = v["c_loop"]
        cells += [f"{c['flops']} ({c['elementary_ops']})", f"{c.number('gflop_per_s'):.2f}"]
        rows.append(cells)
    return table(["plant", "n", *(f"{h} ns (vs numpy: min; median)" if k != "numpy" else "numpy ns, median"
                                  for k, h in _VARIANTS), "flops (of which exp/sin/cos)", "C loop GFLOP/s"], rows)


# --- scaling ---------------------------------------------------------------------------------------


@figure("scaling_tables", "scaling")
def scaling_tables(s: Node) -> str:
    out = []
    for series in s["series"]:
        rows = list(series["rows"])
        x = next(k for k in rows[0].data if k not in ("wall_s", "us_per_sample", "gp_fit_s", "gp_update_s",
                                                        "avg_err_pct"))
        p = f"**{series.number('exponent'):.2f}**"
        if "exponent_gp_fit" in series:
            p += f" (GP fits alone {num(series['exponent_gp_fit'], '.2f')})"
        out.append(f"{series['name']}:\n\n" + table(
            [x, *(str(r[x]) for r in rows), "p"],
            [["wall s", *(f"{r.number('wall_s'):.3g}" for r in rows), p],
             ["us per sample", *(f"{r.number('us_per_sample'):.3g}" for r in rows), ""]]))
    return "\n\n".join(out)


# --- memory ----------------------------------------------------------------------------------------


@figure("memory_table", "memory")
def memory_table(s: Node) -> str:
    rows = [[f"`{r['command']}`", f"{r.number('peak_rss_mib'):.1f}", f"{r.number('vs_import'):.2f}",
             f"{r.number('above_import_mib'):.1f}"] for r in s["rows"]]
    return table(["command", "peak RSS MiB", "vs import", "+ MiB"], rows)


# --- process, interface, learning -------------------------------------------------------------------

_PROCESS_ROWS = (("clgp --help ratio", "`clgp --help` / `import casadi`"),
                 ("clgp models ratio", "`clgp models` / `import casadi`"),
                 ("whole_ratio", "baseline process / `clgp reproduce`"))


def _process_not_measured() -> str:
    return table(["ratio (wall; CPU)", "median", "min"], [[label, NOT_MEASURED, ""] for _, label in _PROCESS_ROWS])


@figure("process_table", "process", fallback=_process_not_measured)
def process_table(s: Node) -> str:
    rows = []
    for key, label in _PROCESS_ROWS:
        r = s[key]
        lo = (f"{r.number('wall_min'):.2f}x; {r.number('cpu_min'):.2f}x" if "wall_min" in r
              else NOT_MEASURED)  # written since the min was recorded
        rows.append([label, f"{r.number('wall'):.2f}x; {r.number('cpu'):.2f}x", lo])
    return table(["ratio (wall; CPU)", "median", "min"], rows)


@figure("interface_table", "interface")
def interface_table(s: Node) -> str:
    rows = [[r["plant"], f"`{r['option']}`" if r["option"] != "ideal" else "ideal",
             f"{r['instructions']} ({r.number('instruction_ratio'):.3f})", f"{r.number('run_ratio'):.2f}"]
            for r in s["rows"]]
    return table(["plant", "option", "CasADi VM instructions (x ideal)", "case-e run (x ideal)"], rows)


@figure("learning_table", "learning")
def learning_table(s: Node) -> str:
    rows = [[r["plant"], str(r["m"]), f"{r.number('explicit_ns'):.0f}", f"{r.number('implicit_ns'):.0f}",
             f"{r.number('step_ratio'):.2f}", f"{r.number('ops_ratio'):.3f}",
             "explicit diverges" if r.get("explicit_diverges") else num(r.get("run_ratio"), ".2f"),
             num(r.get("reference_cost_x_simulation"), ".1f")] for r in s["rows"]]
    return table(["plant", "m", "explicit ns/step", "implicit ns/step", "ratio", "SX operations ratio",
                  "case-b run ratio (implicit / explicit)", "auto reference search / one case-b run"], rows)


# --- campaign --------------------------------------------------------------------------------------


@figure("campaign_table", "campaign")
def campaign_table(s: Node) -> str:
    times, ratio = s["times"], s["ratio"]
    rows = []
    for k in ("serial", "process", "dask, persistent cluster", "dask, LocalCluster"):
        t = times[k]
        r = ratio[k] if k != "serial" else None
        med, low = (f"{r.number('wall'):.2f}x", f"{r.number('wall_min'):.2f}x") if r is not None else ("1", "1")
        share = f"{r.number('of_capacity'):.0%}" if r is not None else ""
        rows.append([k, f"{t.number('wall_s'):.2f} s", f"{t.number('wall_s_min'):.2f} s", med, low, share,
                     "yes" if s["identical"][k] else "NO"])
    w = s["workers"]
    return (f"The host's parallel capacity in the same rounds ({w} processes running a CPU-bound Python loop at "
            f"once, against one): **{s['capacity'].number('wall'):.2f}x** (medians).\n\n"
            + table(["executor", "wall, median", "wall, min", "serial / this (medians)", "serial / this (minima)",
                     "of the host's capacity", "table = serial's"], rows))


@figure("reproduce_profile", "process")
def reproduce_profile_table(s: Node) -> str:
    prof = s["profile"]
    med, plain, labels = prof["median"], prof["plain_exit_median"], prof["labels"]
    rows = [[labels[k], f"{med.number(f'{k}_wall_s'):.3f} s", f"{med.number(f'{k}_cpu_s'):.3f} s"]
            for k in ("imported", "cases_start", "preload_start", "preload_end", "cases_end", "panels_start",
                      "panels_end")]
    rows.append(["exit (`gc.freeze()` first)", f"{med.number('exit_wall_s'):.3f} s", ""])
    rows.append(["**the whole process**", f"**{med.number('total_wall_s'):.2f} s**", ""])
    rows.append(["*the same as a plain `sys.exit(main())` (BLAS threads as numpy starts them, no freeze): "
                 "exit*", f"*{plain.number('exit_wall_s'):.3f} s*", ""])
    rows.append(["*... the whole process*", f"*{plain.number('total_wall_s'):.2f} s*", ""])
    return (f"Medians of {prof['repeats']} fresh processes; CPU includes the forked workers'.\n\n"
            + table(["stage", "wall", "CPU"], rows))


@figure("panel_costs", "process")
def panel_costs(s: Node) -> str:
    p = s["panels"]
    names = ["(a) errors", "(b) tracking e", "(c) tracking d", "(d) weights", "(e) GP", "(f) robust term"]
    rows = [[n, f"{c:.3f} s"] for n, c in zip(names, p["panel_cpu_s"])]
    rows.append(["**all six**", f"**{p.number('panels_cpu_s'):.2f} s**"])
    png = p["png"]
    lvl = p["png_level"]
    cols = [("package", f"`clgp_casadi.png`, level {lvl}"), (f"pillow_{lvl}", f"Pillow, level {lvl}"),
            ("pillow_6", "Pillow, level 6 (its default)")]
    return (table(["panel (warm process)", "CPU"], rows) + "\n\n"
            + table(["PNG of the six panels", *(c for _, c in cols)],
                    [["encode CPU", *(f"{png[k].number('cpu_s'):.3f} s" for k, _ in cols)],
                     ["bytes", *(f"{png[k]['bytes']}" for k, _ in cols)]]))


# --- refit -----------------------------------------------------------------------------------------


@figure("refit_polish_max", "refit")
def refit_polish_max(s: Node) -> str:
    return num(max(r.number("polish_gain") for r in s["rows"]), ".2g")


@figure("refit_table", "refit")
def refit_table(s: Node) -> str:
    rows = [[str(r["N"]), f"{r.number('cold_ms'):.2f}", f"{r.number('cold_evals'):.0f}", f"{r.number('warm_ms'):.2f}",
             f"{r.number('warm_evals'):.0f}", f"{r.number('sklearn_ms'):.1f}", f"{r.number('lml_cold'):.3f}",
             f"{r.number('lml_sklearn'):.3f}", num(r.number("cold_minus_sklearn"), ".2g"),
             num(r.number("warm_minus_moved"), ".2g"),
             num(r.number("polish_gain"), ".2g"),
             num(r.number("lml_cold_double") - r.number("lml_cold"), ".2g"),
             num(r.number("lml_sklearn_double") - r.number("lml_sklearn"), ".2g")]
            for r in s["rows"]]
    return (f"LML in {s['lml_precision']} precision.\n\n"
            + table(["N", "cold ms", "evals", f"warm ms ({s['shift']} new points)", "evals", "sklearn ms",
                     "LML, C cold", "LML, sklearn", "C cold - sklearn", "warm - cold (moved window)",
                     "polished - C cold", "double - extended, C cold", "double - extended, sklearn"], rows))
