"""Figures of a :class:`~clgp_casadi.verification.VerificationReport` (``clgp verify --plot``).

Left: V(t) = e^T P e along the simulated cases on a log scale, with the composite
V + w~^T Gamma^-1 w~ during learning and the phases (learning, disturbance, GP
compensation) marked.  Right: histogram of the sampled V'/||e||^2 with the bound
-lambda_min(S) and zero marked.
"""
from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from clgp_casadi.plotting import new_figure, save_figure, styled

if TYPE_CHECKING:
    from matplotlib.axes import Axes

    from clgp_casadi.verification.checks import VerificationReport
    from clgp_casadi.verification.trajectory import TrajectoryCheck


def _positive(v: np.ndarray) -> np.ndarray:
    """Values for a log axis: non-positive entries (V = 0 exactly) are masked."""
    return np.where(v > 0, v, np.nan)


def plot_lyapunov_trajectories(ax: Axes, trajectories: tuple[TrajectoryCheck, ...]) -> None:
    """V(t) of each case on a log scale; composite during learning dashed; phases shaded.

    The composite is ``V + w~^T Gamma^-1 w~`` with ``V = e^T P e``.

    Parameters
    ----------
    ax : matplotlib.axes.Axes
        The axes to draw on.
    trajectories : tuple of TrajectoryCheck
        The checked runs; if empty, the axes only say so.
    """
    if not trajectories:
        ax.text(0.5, 0.5, "no trajectories simulated", ha="center", va="center", transform=ax.transAxes)
        ax.set_axis_off()
        return
    colors = ["C0", "C1", "C2", "C3", "C4", "C5"]
    for i, tc in enumerate(trajectories):
        c = colors[i % len(colors)]
        frac = "-" if tc.certified_fraction is None else f"{100 * tc.certified_fraction:.1f} %"
        ax.semilogy(tc.t, _positive(tc.V), color=c, lw=0.9, label=f"case {tc.case}: $V$ (certified decrease {frac})")
        if tc.learning_end > 0:
            sel = tc.t < tc.learning_end
            ax.semilogy(tc.t[sel], _positive(tc.composite[sel]), color=c, lw=0.9, ls="--",
                        label=fr"case {tc.case}: $V + \tilde w^T \Gamma^{{-1}} \tilde w$")
    phases = trajectories[0].phases
    names = ["learning", "disturbance", "GP compensation"]
    t_end = max(float(tc.t[-1]) for tc in trajectories)
    for j, (a, b) in enumerate(phases):
        if a >= t_end:
            break
        ax.axvspan(a, min(b, t_end), color="0.5" if j % 2 else "0.85", alpha=0.15, lw=0)
        ax.text(0.5 * (a + min(b, t_end)), 1.0, names[j] if j < len(names) else f"phase {j + 1}",
                transform=ax.get_xaxis_transform(), ha="center", va="bottom", fontsize=7.5)
    ax.set_xlim(0, t_end)
    ax.set_xlabel("time $t$ (s)")
    ax.set_ylabel(r"$V = e^T P e$ (state units$^2$)")
    ax.legend(loc="upper center", bbox_to_anchor=(0.5, -0.16), ncol=2, framealpha=0.9)


def plot_vdot_histogram(ax: Axes, report: VerificationReport) -> None:
    """Histogram of V'/||e||^2 over the samples, log count axis.

    Negative ratios (decrease) and violations (V' >= 0) are drawn in two colors, with the
    bound ``-lambda_min(S)`` as a dashed line.

    Parameters
    ----------
    ax : matplotlib.axes.Axes
        The axes to draw on.
    report : VerificationReport
        The report whose pointwise ratios are plotted.
    """
    pw = report.pointwise
    r = pw.ratios[np.isfinite(pw.ratios)]
    if r.size == 0:
        ax.text(0.5, 0.5, "no samples", ha="center", va="center", transform=ax.transAxes)
        return
    # Symmetric-log spread: V'/||e||^2 spans many decades when ||e|| is small.
    mag = np.log10(np.maximum(np.abs(r), 1e-12))
    lo, hi = np.floor(mag.min()), np.ceil(mag.max())
    edges_pos = np.logspace(lo, hi, 60)
    neg, pos = -r[r < 0], r[r >= 0]
    ax.hist(neg, bins=edges_pos.tolist(), color="C0", alpha=0.8, label=f"$V' < 0$ ({neg.size} samples)")
    if pos.size:
        ax.hist(np.maximum(pos, edges_pos[0]), bins=edges_pos.tolist(), color="C3", alpha=0.8,
                label=f"$V' \\geq 0$: violations ({pos.size})")
    ax.axvline(-pw.vdot_bound, color="k", ls="--", lw=0.9,
               label=fr"$\lambda_{{min}}(S) = {-pw.vdot_bound:.3g}$ (bound on $-V'/\|e\|^2$)")
    ax.set_xscale("log")
    ax.set_yscale("log")
    ax.set_xlabel(r"$|V'| / \|e\|^2$ (1/s)")
    ax.set_ylabel("samples per bin")
    ax.set_title(f"{pw.samples} samples, max $V'/\\|e\\|^2$ = {pw.max_vdot_over_e2:.4g} 1/s", fontsize=9)
    ax.legend(loc="upper right", framealpha=0.9)


def plot_verification(report: VerificationReport, path: str | Path) -> Path:
    """Two panels (V(t) along trajectories, V'/||e||^2 histogram) saved as PNG at ``path``.

    Parameters
    ----------
    report : VerificationReport
    path : str or Path
        The PNG (parent directories are created).

    Returns
    -------
    Path
    """
    with styled(legend_fontsize=7.5):
        return _plot_verification(report, Path(path))


def _plot_verification(report: VerificationReport, out: Path) -> Path:
    fig = new_figure(figsize=(10, 4.6))
    axs = fig.subplots(1, 2, gridspec_kw={"width_ratios": [1.35, 1]})
    plot_lyapunov_trajectories(axs[0], report.trajectories)
    plot_vdot_histogram(axs[1], report)
    status = "passed" if report.passed else "FAILED"
    gains = ", ".join(f"{v:.4g}" for v in report.gains)
    fig.suptitle(f"Lyapunov verification: {report.plant} (k = [{gains}], "
                 f"$\\rho$ = {report.law.robust.rho:g}) - {status}", fontsize=10)
    fig.tight_layout()
    return save_figure(fig, out, "--plot")
