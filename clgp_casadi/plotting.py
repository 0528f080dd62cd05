"""The package's figures: style, saving, fixed margins, the envelope of a time series, the
phases, and one run's figure (``clgp simulate --plot``); the paper's Figure 3 is
:mod:`clgp_casadi.figure3`."""
from __future__ import annotations

import functools
from contextlib import AbstractContextManager
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from clgp_casadi.safe_output import atomic_write

if TYPE_CHECKING:
    from matplotlib.axes import Axes
    from matplotlib.figure import Figure

    from clgp_casadi.result import SimulationResult


#: The style of every figure of the package, applied with ``matplotlib.rc_context`` (the
#: caller's global rcParams and backend are never touched).  ``axes.titley = 1``: a title sits
#: on its axes (nothing of the package's figures is above an axes with a title), which spares
#: matplotlib's search for the title's position at every draw.
STYLE = {"font.size": 9, "axes.grid": True, "grid.alpha": 0.3, "savefig.dpi": 200, "legend.fontsize": 8,
         "axes.titlesize": 10, "axes.titley": 1.0}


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


#: zlib level of the package's PNG files (docs/performance.md, section 6, measures levels 3 and 6
#: on Figure 3).
PNG_COMPRESS_LEVEL = 3


def save_figure(fig: Figure, path: str | Path, field: str) -> Path:
    """``fig.savefig(path)`` through :func:`~clgp_casadi.safe_output.atomic_write` (a failed
    write keeps the old file); a ``.png`` is encoded by :func:`clgp_casadi.png.encode_png` at
    :data:`PNG_COMPRESS_LEVEL` from the raster ``savefig`` renders (same pixels as matplotlib's
    own PNG; with ``savefig.bbox = "tight"`` in the rcParams, matplotlib's PNG).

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
        is_png = tmp.suffix.lower() == ".png"
        png = _png(fig) if is_png else None
        if png is not None:
            tmp.write_bytes(png)
        else:  # matplotlib's file; a PNG of it at the package's zlib level too
            options: dict[str, Any] = {"pil_kwargs": {"compress_level": PNG_COMPRESS_LEVEL}} if is_png else {}
            fig.savefig(tmp, **options)
    return atomic_write(path, write, field)


def _png(fig: Figure) -> bytes | None:
    """The PNG of ``fig`` at ``savefig.dpi``: ``savefig``'s RGBA raster, encoded here (None if
    the raster's size is not the figure's, e.g. a tight bounding box)."""
    import io

    import matplotlib

    from clgp_casadi.png import encode_png
    from clgp_casadi.versions import __version__

    rc = matplotlib.rcParams
    if rc["savefig.bbox"] is not None:
        return None
    dpi = float(fig.dpi if rc["savefig.dpi"] == "figure" else rc["savefig.dpi"])
    buf = io.BytesIO()
    fig.savefig(buf, format="rgba", dpi=dpi)
    shown = fig.dpi
    try:
        fig.dpi = dpi
        w, h = fig.canvas.get_width_height(physical=True)  # the raster's size, rounded as savefig's
    finally:
        fig.dpi = shown
    raster = np.frombuffer(buf.getbuffer(), np.uint8)
    if raster.size != w * h * 4:
        return None
    software = f"Matplotlib {matplotlib.__version__} (Agg), clgp_casadi {__version__}"
    return encode_png(raster.reshape(h, w, 4), level=PNG_COMPRESS_LEVEL, dpi=dpi, text={"Software": software})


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


@functools.cache
def preload() -> None:
    """Import what drawing needs (matplotlib's Figure and Agg canvas) and build what the first
    text of every figure needs (the default font and the mathtext parser), e.g. while waiting
    for something else.  :func:`clgp_casadi.figure3.plot_figure3` calls it before forking its
    workers, which then share all of it instead of each building it (measured: 0.05 s here,
    0.15-0.25 s less CPU in the two panel workers).  Later calls return at once (also in
    a process forked after the first)."""
    import matplotlib.backends.backend_agg  # noqa: F401
    import matplotlib.figure  # noqa: F401
    from matplotlib import font_manager
    from matplotlib.mathtext import MathTextParser

    with styled():
        font_manager.get_font(font_manager.findfont(font_manager.FontProperties()))
        MathTextParser("agg").parse(r"$x_1$ (s)", dpi=STYLE["savefig.dpi"])
