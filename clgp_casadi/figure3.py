"""The paper's Figure 3 as six PNG panels, drawn in forked workers (``clgp reproduce``)."""
from __future__ import annotations

import contextlib
import gc
import multiprocessing
from collections.abc import Callable
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from clgp_casadi.cpus import usable_cpus
from clgp_casadi.plotting import (
    envelope,
    fixed_layout,
    mark_phases,
    new_figure,
    phase_labels,
    preload,
    save_figure,
    styled,
)
from clgp_casadi.signals import ignore_sigint

if TYPE_CHECKING:
    from matplotlib.axes import Axes
    from matplotlib.figure import Figure

    from clgp_casadi.result import SimulationResult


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


def _cases_d_and_e(results: dict[str, SimulationResult], title: str,
                   draw: Callable[[Axes, SimulationResult], None], *, ncol: int, fontsize: float | None = None
                   ) -> Figure:
    """Cases d (top) and e (bottom) on two stacked axes, each drawn by ``draw(ax, run)`` with
    its phases; the suptitle, and the legend of the top axes below both."""
    fig = new_figure(figsize=(5.2, 4.6))
    axs = fig.subplots(2, 1, sharex=True)
    fixed_layout(fig, top=0.32, bottom=0.72, gap=0.1)  # suptitle; x label and one legend row
    for ax, case in zip(axs, ("d", "e")):
        if case in results:
            draw(ax, results[case])
            mark_phases(ax, results[case])
            ax.set_ylabel(f"case {case}")
    fig.suptitle(title, fontsize=10)
    fig.legend(*axs[0].get_legend_handles_labels(), loc="lower center", bbox_to_anchor=(0.5, 0.0), ncol=ncol,
               fontsize=fontsize)
    axs[1].set_xlabel("time $t$ (s)")
    return fig


def _gp_estimate(ax: Axes, r: SimulationResult) -> None:
    tu = r.t[:-1]
    sel = tu >= r.phases[1][0]
    ax.plot(*envelope(tu[sel], r.terms["gp_target"][sel]), "k-", lw=1.6, label=r"true $d - \tilde w^T\phi$")
    ax.plot(*envelope(tu[sel], r.terms["u_gp"][sel]), "C1--", lw=1.2, label=r"GP estimate $u_{GP}$")


def _panel_e(results: dict[str, SimulationResult], out: Path) -> Path:
    """(e) the GP estimate u_GP against the true residual d - w~^T phi, cases d and e."""
    fig = _cases_d_and_e(results, "(e) GP estimate of the disturbance and model error", _gp_estimate, ncol=2)
    return _save(fig, out / "fig3e_gp_estimate.png")


def _robust_term(ax: Axes, r: SimulationResult) -> None:
    dt = float(r.t[1] - r.t[0])
    tu = r.t[:-1]
    ax.plot(*envelope(tu, r.terms["u_rob"]), "-", color="#f4a6a6", lw=0.4, label=r"$u_{rob}$ (switching each sample)")
    ax.plot(*envelope(tu, _moving_mean(r.terms["u_rob"], max(int(0.05 / dt), 1))), "C3-", lw=1.0,
            label=r"$u_{rob}$, 50 ms mean")
    ax.plot(*envelope(tu, r.terms["u_gp"]), "C1-", lw=1.0, alpha=0.8, label=r"$u_{GP}$ (for scale)")


def _panel_f(results: dict[str, SimulationResult], out: Path) -> Path:
    """(f) the robust term (raw and 50 ms mean) for cases d and e."""
    fig = _cases_d_and_e(results, "(f) Output of the robustness term", _robust_term, ncol=3, fontsize=7)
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
