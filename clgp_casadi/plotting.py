"""Figures: one run (``clgp simulate --plot``) and the paper's Figure 3 panels."""
from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

if TYPE_CHECKING:
    from matplotlib.axes import Axes

    from clgp_casadi.result import SimulationResult


def _pyplot():  # type: ignore[no-untyped-def]
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    plt.rcParams.update({"font.size": 9, "axes.grid": True, "grid.alpha": 0.3, "savefig.dpi": 200,
                         "legend.fontsize": 8, "axes.titlesize": 10})
    return plt


def mark_phases(ax: "Axes", res: "SimulationResult") -> None:
    """Dashed lines at the phase boundaries (disturbance on, GP compensating)."""
    for a, _ in res.phases[1:]:
        if a < res.t[-1]:
            ax.axvline(a, color="0.4", ls="--", lw=0.8)


def plot_simulation(res: "SimulationResult", path: str | Path) -> Path:
    """Four panels: tracking, error, weights vs w*, control terms; saved as PNG."""
    plt = _pyplot()
    fig, axs = plt.subplots(4, 1, figsize=(7, 9), sharex=True)
    t, tu = res.t, res.t[:-1]
    axs[0].plot(t, res.x_ref[:, 0], "k--", lw=1, label="reference $r$")
    axs[0].plot(t, res.x[:, 0], lw=1.2, label="output $x_1$")
    axs[0].set_ylabel("$x_1$")
    axs[1].plot(t, res.e[:, 0], lw=1)
    axs[1].set_ylabel("error $e_1 = r - x_1$")
    for i in range(res.w.shape[1]):
        line, = axs[2].plot(t, res.w[:, i], lw=1.2, label=f"$w_{i + 1}$")
        axs[2].axhline(res.plant.w_star[i], color=line.get_color(), ls=":", lw=1)
    axs[2].set_ylabel("weights (dotted: $w^*$)")
    for name, label in (("u", "$u$"), ("u_gp", "$u_{GP}$"), ("u_rob", "$u_{rob}$")):
        axs[3].plot(tu, res.terms[name], lw=0.8, label=label)
    axs[3].set_ylabel("input")
    axs[3].set_xlabel("time $t$ (s)")
    for ax in axs:
        mark_phases(ax, res)
    for ax in (axs[0], axs[2], axs[3]):
        ax.legend(loc="upper right", ncol=3)
    fig.suptitle(f"{res.plant.name}, case {res.case.name}: average tracking error "
                 f"{res.metrics['avg_tracking_error_pct']:.3f} %")
    fig.tight_layout()
    out = Path(path)
    out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(out)
    plt.close(fig)
    return out


def _tracking_panel(ax: "Axes", res: "SimulationResult", title: str) -> None:
    ax.plot(res.t, res.x_ref[:, 0], "k--", lw=1, label="reference $x_{ref}$")
    ax.plot(res.t, res.x[:, 0], lw=1.2, label="output $x_1$")
    mark_phases(ax, res)
    ymax = float(np.max(np.abs(res.x_ref[:, 0])))
    for (a, b), txt in zip(res.phases, ("learning", "GP learns", "GP compensates")):
        ax.text((a + min(b, res.t[-1])) / 2, 1.25 * ymax, txt, ha="center", fontsize=7, color="0.3")
    ax.set_ylim(-1.45 * ymax, 1.45 * ymax)
    ax.set_xlabel("time $t$ (s)")
    ax.set_ylabel(r"$\theta$ (rad)")
    ax.set_title(title)
    ax.legend(loc="lower left", ncol=2)
