"""Figures: one run (``clgp simulate --plot``) and the paper's Figure 3 panels."""
from __future__ import annotations

import contextlib
import gc
import multiprocessing
from collections.abc import Callable
from concurrent.futures import ProcessPoolExecutor
from contextlib import AbstractContextManager
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from clgp_casadi.cpus import usable_cpus
from clgp_casadi.safe_output import atomic_write
from clgp_casadi.signals import ignore_sigint

if TYPE_CHECKING:
    from matplotlib.axes import Axes
    from matplotlib.figure import Figure

    from clgp_casadi.result import SimulationResult


#: The style of every figure of the package, applied with ``matplotlib.rc_context`` (the
#: caller's global rcParams and backend are never touched).
STYLE = {"font.size": 9, "axes.grid": True, "grid.alpha": 0.3, "savefig.dpi": 200, "legend.fontsize": 8,
         "axes.titlesize": 10}


def styled(legend_fontsize: float = 8) -> AbstractContextManager[Any]:
    """``matplotlib.rc_context`` with :data:`STYLE` (and the given legend font size).

    Parameters
    ----------
    legend_fontsize : float, optional
        ``legend.fontsize`` in pt (default 8).

    Returns
    -------
    contextlib.AbstractContextManager
        The context in which figures are created and saved.
    """
    import matplotlib

    return matplotlib.rc_context({**STYLE, "legend.fontsize": legend_fontsize})  # type: ignore[dict-item]


#: zlib level of the package's PNG files (PIL's default is 6).  Measured on Figure 3's six
#: panels: level 3 encodes them 1.7x faster than 6 (0.15 vs 0.25 s) for files 9 % larger.
PNG_COMPRESS_LEVEL = 3


def save_figure(fig: Figure, path: str | Path, field: str) -> Path:
    """``fig.savefig(path)`` through :func:`~clgp_casadi.safe_output.atomic_write` (a failed
    write keeps the old file); a ``.png`` at :data:`PNG_COMPRESS_LEVEL`.

    Parameters
    ----------
    fig : matplotlib.figure.Figure
        The figure.
    path : str or Path
        The file; matplotlib picks the format from its suffix.
    field : str
        Names the output in an error message (``"--plot"``).

    Returns
    -------
    Path
        ``path``.
    """
    def write(tmp: Path) -> None:
        options: dict[str, Any] = {"pil_kwargs": {"compress_level": PNG_COMPRESS_LEVEL}} \
            if tmp.suffix.lower() == ".png" else {}
        fig.savefig(tmp, **options)
    return atomic_write(path, write, field)


def new_figure(**kwargs: Any) -> Figure:
    """A ``matplotlib.figure.Figure`` without pyplot.

    No backend is selected, no global figure registry; ``savefig`` renders PNG with Agg.
    Create it inside :func:`styled`.

    Parameters
    ----------
    **kwargs : Any
        Passed to ``matplotlib.figure.Figure`` (``figsize``, ``layout``, ...).

    Returns
    -------
    matplotlib.figure.Figure
        The new figure.
    """
    from matplotlib.figure import Figure

    return Figure(**kwargs)


def fixed_layout(fig: Figure, *, top: float, bottom: float, left: float = 0.7, right: float = 0.15,
                 gap: float = 0.0) -> None:
    """Place the axes of ``fig`` by fixed margins in inches (no layout engine, no re-solve per draw).

    Figure 3's panels have known contents (one or two stacked axes, a title, labels and at most
    a legend row or two below), so margins sized once for them replace constrained layout, whose
    solve (the tight boxes of every tick label, twice per save) was most of a panel's drawing.

    Parameters
    ----------
    fig : matplotlib.figure.Figure
        The figure, its axes created.
    top, bottom, left, right : float
        Margins [in]: above the top axes (title), below the bottom axes (x label, legend), left
        (y tick labels and label) and right.
    gap : float, optional
        Space between stacked axes [in] (default 0).
    """
    w, h = fig.get_size_inches()
    rows = len(fig.axes)
    height = (h - top - bottom - gap * (rows - 1)) / rows  # the mean axes height
    fig.subplots_adjust(left=left / w, right=1 - right / w, bottom=bottom / h, top=1 - top / h,
                        hspace=gap / height if rows > 1 else 0.0)


#: Buckets per time series: two per pixel column of the widest panel (5.2 in at 200 dpi).
_COLUMNS = 2 * int(5.2 * STYLE["savefig.dpi"])


def envelope(t: np.ndarray, y: np.ndarray, buckets: int = _COLUMNS) -> tuple[np.ndarray, np.ndarray]:
    """The samples of ``y(t)`` a raster image can show.

    In each of ``buckets`` equal runs of ``len(y) // buckets`` samples, the minimum and the
    maximum (in time order); the last ``len(y) % buckets`` samples, or a series of at most
    ``2 buckets``, are kept as they are.

    With at least one bucket per pixel column, the polyline through these points covers
    the same pixels as the full series (each column spans min..max of its samples), so
    the figure looks the same and Agg strokes ~4k points instead of 30k per line.

    Parameters
    ----------
    t : numpy.ndarray
        Sample times (1-D).
    y : numpy.ndarray
        Values at ``t`` (same length).
    buckets : int, optional
        Number of runs (default: two per pixel column of a 5.2 in panel at 200 dpi).

    Returns
    -------
    t_kept : numpy.ndarray
        Times of the kept samples.
    y_kept : numpy.ndarray
        The kept samples.
    """
    k = len(y)
    if k <= 2 * buckets:
        return t, y
    run = k // buckets
    m = run * buckets
    rows = y[:m].reshape(buckets, run)
    start = (np.arange(buckets) * run)[:, None]
    pair = np.sort(np.column_stack((rows.argmin(axis=1), rows.argmax(axis=1))) + start, axis=1)
    idx = np.concatenate((pair.ravel(), np.arange(m, k)))
    return t[idx], y[idx]


def phase_labels(res: SimulationResult) -> list[str]:
    """What runs in each phase of ``res``, from its case (not from the paper's case e).

    First phase: "CL learns" when the case learns, else "fixed w"; with the disturbance,
    the second phase is "d on" (", GP learns" with the GP) and the third "GP compensates"
    (with the GP) or "d on"; without it, "d = 0" throughout.  "+ robust" marks the robust term.

    Parameters
    ----------
    res : SimulationResult
        Supplies ``case`` and ``phases``.

    Returns
    -------
    list of str
        One label per phase of ``res.phases``.
    """
    c = res.case
    first = ("CL learns" if c.learning else "fixed w") + ", d = 0"
    if c.disturbance:
        rest = ["d on" + (", GP learns" if c.gp else ""), "GP compensates" if c.gp else "d on"]
    else:
        rest = ["d = 0", "d = 0"]
    labels = [first, *rest] + [rest[-1]] * max(len(res.phases) - 3, 0)
    if c.robust:
        labels = [f"{lbl} + robust" for lbl in labels]
    return labels[: len(res.phases)]


def mark_phases(ax: Axes, res: SimulationResult, labels: bool = False) -> None:
    """Dashed lines at the phase boundaries (disturbance on, GP compensating).

    Parameters
    ----------
    ax : matplotlib.axes.Axes
        The panel to draw on.
    res : SimulationResult
        Supplies ``phases`` and ``t``; only boundaries before the end of the run are drawn.
    labels : bool, optional
        Also write :func:`phase_labels` above the panel, centred on each phase (default False).
    """
    for a, _ in res.phases[1:]:
        if a < res.t[-1]:
            ax.axvline(a, color="0.4", ls="--", lw=0.8)
    if labels:
        for (a, b), txt in zip(res.phases, phase_labels(res)):
            if a < res.t[-1]:
                ax.text((a + min(b, res.t[-1])) / 2, 1.02, txt, transform=ax.get_xaxis_transform(), ha="center",
                        va="bottom", fontsize=7, color="0.3")


def plot_simulation(res: SimulationResult, path: str | Path) -> Path:
    """Four panels: tracking, error, weights vs w*, control terms; saved as PNG.

    Parameters
    ----------
    res : SimulationResult
    path : str or Path
        The PNG (parent directories are created).

    Returns
    -------
    Path
    """
    with styled():
        return _plot_simulation(res, Path(path))


def _plot_simulation(res: SimulationResult, out: Path) -> Path:
    return save_figure(simulation_figure(res), out, "--plot")


def simulation_figure(res: SimulationResult) -> Figure:
    """The figure of :func:`plot_simulation`, not saved (create it inside :func:`styled`).

    Panels: x_1 and r; |e_1| / max|r| in % on a log axis; w against w*; u and its terms (with
    channels every channel's y_i, r_i, error and input terms).
    Dashed lines mark the phases, labelled by :func:`phase_labels` above the first panel;
    the legends sit right of the panels, outside the data.

    Parameters
    ----------
    res : SimulationResult
        The run.

    Returns
    -------
    matplotlib.figure.Figure
        The four-panel figure.
    """
    fig = new_figure(layout="constrained", figsize=(8, 9.5))
    axs = fig.subplots(4, 1, sharex=True)
    t, tu = res.t, res.t[:-1]
    nu = res.plant.channels
    outputs = np.cumsum((0,) + res.plant.orders[:-1])  # y_i: the first state of each chain
    for c, j in enumerate(outputs):  # one channel: x_1 and r; with channels y_i and r_i in one colour each
        sub, color = ("", None) if nu == 1 else (f"_{c + 1}", f"C{c}")
        axs[0].plot(t, res.x_ref[:, j], "--", color=color or "k", lw=1, label=f"reference $r{sub}$")
        axs[0].plot(t, res.x[:, j], lw=1.2, color=color, label=f"output $y{sub}$" if nu > 1 else "output $x_1$")
        err = 100 * np.abs(res.e[:, j]) / max(float(np.max(np.abs(res.x_ref[:, j]))), np.finfo(float).tiny)
        floor = max(float(np.min(err[err > 0])) if np.any(err > 0) else 1e-6, 1e-8)
        axs[1].semilogy(*envelope(t, np.maximum(err, floor)), color=color or "C3", lw=0.7, label=f"channel {c + 1}")
    axs[0].set_ylabel("$x_1$" if nu == 1 else "$y_i$")
    axs[1].set_ylabel(r"$|e_1|$ / max$|r|$ (%)" if nu == 1 else r"$|e_{y_i}|$ / max$|r_i|$ (%)")
    for i in range(res.w.shape[1]):
        line, = axs[2].plot(t, res.w[:, i], lw=1.2, label=f"$w_{i + 1}$")
        axs[2].axhline(res.plant.w_star[i], color=line.get_color(), ls=":", lw=1)
    axs[2].set_ylabel("weights (dotted: $w^*$)")
    for name, label in (("u", "u"), ("u_gp", "u_{GP}"), ("u_rob", "u_{rob}")):
        v = res.terms[name].reshape(len(tu), -1)
        for c in range(v.shape[1]):
            axs[3].plot(tu, v[:, c], lw=0.8, label=f"${label}$" if nu == 1 else f"${label},{c + 1}$")
    axs[3].set_ylabel("input")
    axs[3].set_xlabel("time $t$ (s)")
    for i, ax in enumerate(axs):
        mark_phases(ax, res, labels=i == 0)
    for ax in (axs[0], axs[2], axs[3], *((axs[1],) if nu > 1 else ())):  # outside the data, right of the panel
        ax.legend(loc="upper left", bbox_to_anchor=(1.01, 1.0), borderaxespad=0.0)
    fig.suptitle(f"{res.plant.name}, case {res.case.name}: average tracking error "
                 f"{res.metrics['avg_tracking_error_pct']:.3f} %")
    return fig


def _tracking_panel(axs: tuple[Axes, Axes], res: SimulationResult, title: str) -> None:
    """Top: reference and output with the phases; bottom: the tracking error in percent."""
    ax, ax_e = axs
    ax.plot(*envelope(res.t, res.x_ref[:, 0]), "k--", lw=1, label="reference $x_{ref}$")
    ax.plot(*envelope(res.t, res.x[:, 0]), lw=1.2, alpha=0.85, label="output $x_1$")
    ymax = float(np.max(np.abs(res.x_ref[:, 0])))
    for (a, b), txt in zip(res.phases, phase_labels(res)):
        ax.text((a + min(b, res.t[-1])) / 2, 1.22 * ymax, txt, ha="center", fontsize=7, color="0.3")
    ax.set_ylim(-1.45 * ymax, 1.45 * ymax)
    ax.set_ylabel(r"$\theta$ (rad)")
    ax.set_title(title)
    ax.legend(loc="upper center", bbox_to_anchor=(0.5, -0.04), ncol=2, borderaxespad=0.0)
    ax_e.semilogy(*envelope(res.t, np.maximum(100 * np.abs(res.e[:, 0]) / ymax, 1e-6)), "C3-", lw=0.7)
    ax_e.set_ylim(1e-4, 50)
    ax_e.set_ylabel(r"$|e_1|$ / A (%)")
    ax_e.set_xlabel("time $t$ (s)")
    for axis in axs:
        mark_phases(axis, res)


def _moving_mean(v: np.ndarray, width: int) -> np.ndarray:
    kernel = np.ones(width) / width
    return np.convolve(v, kernel, mode="same")


def _save(fig: Figure, path: Path) -> Path:
    return save_figure(fig, path, "--out")


def _panel_a(results: dict[str, SimulationResult], out: Path) -> Path:
    """(a) average tracking error per case (log bars)."""
    fig = new_figure(figsize=_SIZE)
    ax = fig.subplots()
    fixed_layout(fig, top=0.3, bottom=0.3, left=0.62)
    names = [c for c in "abcde" if c in results]
    vals = [results[c].metrics["avg_tracking_error_pct"] for c in names]
    colors = ["#999999", "#4c72b0", "#c44e52", "#dd8452", "#55a868"][: len(names)]
    bars = ax.bar([f"case {c}" for c in names], vals, color=colors)
    for bar, v in zip(bars, vals):
        ax.text(bar.get_x() + bar.get_width() / 2, v * 1.15, f"{v:.3g} %", ha="center", fontsize=8)
    ax.set_yscale("log")
    ax.set_ylim(min(vals) / 3, max(vals) * 4)
    ax.set_ylabel("average tracking error (%)")
    ax.set_title("(a) Average tracking error, 0-30 s")
    ax.grid(axis="x", visible=False)
    return _save(fig, out / "fig3a_average_tracking_error.png")


def _panel_tracking(case: str, tag: str) -> Callable[[dict[str, SimulationResult], Path], Path | None]:
    """(b)/(c) reference tracking of one case."""
    def panel(results: dict[str, SimulationResult], out: Path) -> Path | None:
        if case not in results:
            return None
        fig = new_figure(figsize=(5.2, 4.4))
        axs2 = fig.subplots(2, 1, sharex=True, height_ratios=(2, 1))
        fixed_layout(fig, top=0.3, bottom=0.45, gap=0.42)  # the gap holds the legend
        _tracking_panel(tuple(axs2), results[case], f"({tag}) Reference tracking, case {case}")
        return _save(fig, out / f"fig3{tag}_tracking_case_{case}.png")
    return panel


def _panel_d(results: dict[str, SimulationResult], out: Path) -> Path:
    """(d) weight estimates of cases b and e against w*."""
    fig = new_figure(figsize=_SIZE)
    ax = fig.subplots()
    fixed_layout(fig, top=0.3, bottom=0.88)  # x label and two legend rows
    for case, ls in (("b", "-"), ("e", "--")):
        if case in results:
            r = results[case]
            for i in range(r.w.shape[1]):
                ax.plot(*envelope(r.t, r.w[:, i]), ls=ls, lw=1.2, color=f"C{i}", label=f"$w_{i + 1}$, case {case}")
    names = [c for c in "abcde" if c in results]
    if names:
        r0 = results[names[0]]
        for i, wi in enumerate(r0.plant.w_star):
            ax.axhline(wi, color=f"C{i}", ls=":", lw=1)
        mark_phases(ax, r0)
    ax.set_xlabel("time $t$ (s)")
    ax.set_ylabel("weight estimate (dotted: $w^*$)")
    ax.set_title("(d) Parameter estimation")
    fig.legend(*ax.get_legend_handles_labels(), loc="lower center", bbox_to_anchor=(0.5, 0.0), ncol=3)
    return _save(fig, out / "fig3d_weights.png")


def _panel_e(results: dict[str, SimulationResult], out: Path) -> Path:
    """(e) the GP estimate u_GP against the true residual d - w~^T phi, cases d and e."""
    fig = new_figure(figsize=(5.2, 4.6))
    axs = fig.subplots(2, 1, sharex=True)
    fixed_layout(fig, top=0.32, bottom=0.72, gap=0.1)  # suptitle; x label and one legend row
    for ax, case in zip(axs, ("d", "e")):
        if case in results:
            r = results[case]
            tu = r.t[:-1]
            sel = tu >= r.phases[1][0]
            ax.plot(*envelope(tu[sel], r.terms["gp_target"][sel]), "k-", lw=1.6, label=r"true $d - \tilde w^T\phi$")
            ax.plot(*envelope(tu[sel], r.terms["u_gp"][sel]), "C1--", lw=1.2, label=r"GP estimate $u_{GP}$")
            mark_phases(ax, r)
            ax.set_ylabel(f"case {case}")
    fig.suptitle("(e) GP estimate of the disturbance and model error", fontsize=10)
    fig.legend(*axs[0].get_legend_handles_labels(), loc="lower center", bbox_to_anchor=(0.5, 0.0), ncol=2)
    axs[1].set_xlabel("time $t$ (s)")
    return _save(fig, out / "fig3e_gp_estimate.png")


def _panel_f(results: dict[str, SimulationResult], out: Path) -> Path:
    """(f) the robust term (raw and 50 ms mean) for cases d and e."""
    fig = new_figure(figsize=(5.2, 4.6))
    axs = fig.subplots(2, 1, sharex=True)
    fixed_layout(fig, top=0.32, bottom=0.72, gap=0.1)  # suptitle; x label and one legend row
    for ax, case in zip(axs, ("d", "e")):
        if case in results:
            r = results[case]
            dt = float(r.t[1] - r.t[0])
            tu = r.t[:-1]
            ax.plot(*envelope(tu, r.terms["u_rob"]), "-", color="#f4a6a6", lw=0.4,
                    label=r"$u_{rob}$ (switching each sample)")
            ax.plot(*envelope(tu, _moving_mean(r.terms["u_rob"], max(int(0.05 / dt), 1))), "C3-", lw=1.0,
                    label=r"$u_{rob}$, 50 ms mean")
            ax.plot(*envelope(tu, r.terms["u_gp"]), "C1-", lw=1.0, alpha=0.8, label=r"$u_{GP}$ (for scale)")
            mark_phases(ax, r)
            ax.set_ylabel(f"case {case}")
    fig.suptitle("(f) Output of the robustness term", fontsize=10)
    fig.legend(*axs[0].get_legend_handles_labels(), loc="lower center", bbox_to_anchor=(0.5, 0.0), ncol=3,
               fontsize=7)
    axs[1].set_xlabel("time $t$ (s)")
    return _save(fig, out / "fig3f_robust_term.png")


_SIZE = (5.2, 3.3)
#: The panels of Figure 3, in file order; each draws into its own Figure.
_PANELS: tuple[Callable[[dict[str, SimulationResult], Path], Path | None], ...] = (
    _panel_a, _panel_tracking("e", "b"), _panel_tracking("d", "c"), _panel_d, _panel_e, _panel_f)
#: The results a forked worker draws from (set just before the pool forks: nothing is pickled).
_SHARED: dict[str, Any] = {}


def _draw_panel(i: int) -> Path | None:
    with styled():
        return _PANELS[i](_SHARED["results"], _SHARED["out"])


def preload() -> None:
    """Import what drawing needs (matplotlib's Figure and Agg canvas) and build what the first
    text of every figure needs (the default font and the mathtext parser), e.g. while waiting
    for something else.  :func:`plot_figure3` calls it before forking its workers, which then
    share all of it instead of each building it (measured: 0.05 s here, 0.15-0.25 s less CPU
    in the two panel workers).  Later calls return at once."""
    if _PRELOADED:
        return
    import matplotlib.backends.backend_agg  # noqa: F401
    import matplotlib.figure  # noqa: F401
    from matplotlib import font_manager
    from matplotlib.mathtext import MathTextParser

    with styled():
        font_manager.get_font(font_manager.findfont(font_manager.FontProperties()))
        MathTextParser("agg").parse(r"$x_1$ (s)", dpi=STYLE["savefig.dpi"])
    _PRELOADED.append(True)


#: Non-empty once :func:`preload` has run in this process (or the one it was forked from).
_PRELOADED: list[bool] = []


def _default_workers() -> int:
    return min(2, usable_cpus())


def _draw_forked(n: int, paths: list[Path | None]) -> list[int]:
    """Draw the panels in ``n`` forked processes into ``paths``; return the indices not
    drawn (a worker that raised or died, or no process could be forked)."""
    left = list(range(len(_PANELS)))
    gc.freeze()  # the objects inherited stay untouched by the workers' collections: fewer copied pages
    # A fork that fails (process limit, memory) leaves every panel to this process; a worker
    # that raised or died leaves its panel, drawn again here, where an error is raised properly.
    try:
        with (contextlib.suppress(OSError),
              ProcessPoolExecutor(n, mp_context=multiprocessing.get_context("fork"),
                                  initializer=ignore_sigint) as pool):
            futures = [(i, pool.submit(_draw_panel, i)) for i in left]
            for i, future in futures:
                with contextlib.suppress(Exception):
                    paths[i] = future.result()
                    left.remove(i)
    finally:
        gc.unfreeze()
    return left


def plot_figure3(results: dict[str, SimulationResult], out_dir: str | Path,
                 workers: int | None = None) -> list[Path]:
    """The six panels of the paper's Figure 3 as separate PNG files in ``out_dir``.

    (a) average tracking error per case, (b)/(c) reference tracking for cases e and d,
    (d) weight estimates of cases b and e against w*, (e) the GP estimate u_GP against
    the true residual d - w~^T phi for d and e, (f) the robust term for d and e.  Time
    series are drawn through their per-pixel-column :func:`envelope`.

    Parameters
    ----------
    results : dict of str to SimulationResult
        Cases by name (any subset of a-e).
    out_dir : str or Path
        Created if missing.
    workers : int, optional
        Panels are drawn in this many forked processes (default: 2 if this process may
        use two CPUs, else 1).  1, or a platform without ``fork``, draws them in this
        process; so does a panel whose worker failed (or when no process can be forked).
        The files are the same either way.

    Returns
    -------
    list of Path
        The files written, in panel order.
    """
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    n = _default_workers() if workers is None else int(workers)
    preload()  # before any fork: the workers share this import instead of each repeating it

    paths: list[Path | None] = [None] * len(_PANELS)
    _SHARED.update(results=results, out=out)
    try:
        left = _draw_forked(n, paths) if n > 1 and "fork" in multiprocessing.get_all_start_methods() \
            else list(range(len(_PANELS)))
        for i in left:
            paths[i] = _draw_panel(i)
    finally:
        _SHARED.clear()
    return [p for p in paths if p is not None]
