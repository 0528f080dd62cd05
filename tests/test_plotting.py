"""Figures: phase labels from the case, log error axis and labelled phases in the run plot,
legends outside the data."""
from __future__ import annotations

from pathlib import Path
from typing import Any

import pytest
from matplotlib.backends.backend_agg import FigureCanvasAgg

from clgp_casadi import SimulationSettings, figure3, load_plant, plotting, simulate
from clgp_casadi.gp.schedule import GPSchedule

#: The paper's phases compressed to 0-1 / 1-2 / 2-3 s (GP data every 0.1 s in 1-2 s).
SHORT = SimulationSettings(T=3.0, learning_end=1.0, disturbance_start=1.0,
                           gp=GPSchedule(data_start=1.0, compensate_start=2.0))


@pytest.fixture(scope="module")
def runs() -> dict[str, Any]:
    paper = load_plant("chowdhary2010")
    with pytest.warns(UserWarning):  # a 1 s learning window predicts a large parameter error
        out = {c: simulate(paper, c, settings=SHORT) for c in "bde"}
    return out


def test_phase_labels_follow_the_case(runs: dict[str, Any]) -> None:
    """Case d never learns (fixed wrong w): its first phase must not say "CL learns"."""
    assert plotting.phase_labels(runs["d"]) == ["fixed w, d = 0 + robust", "d on, GP learns + robust",
                                                "GP compensates + robust"]
    assert plotting.phase_labels(runs["e"])[0] == "CL learns, d = 0 + robust"
    assert plotting.phase_labels(runs["b"]) == ["CL learns, d = 0", "d = 0", "d = 0"]


def _renderer(fig: Any) -> Any:
    canvas = FigureCanvasAgg(fig)
    canvas.draw()
    return canvas.get_renderer()


def _inside(inner: Any, outer: Any) -> bool:
    """The two window extents overlap."""
    return inner.x0 < outer.x1 and inner.x1 > outer.x0 and inner.y0 < outer.y1 and inner.y1 > outer.y0


def test_run_plot_has_a_log_error_axis_labelled_phases_and_outside_legends(runs: dict[str, Any]) -> None:
    with plotting.styled():
        fig = plotting.simulation_figure(runs["d"])
        renderer = _renderer(fig)
    axs = fig.axes
    assert axs[1].get_yscale() == "log"
    texts = [t.get_text() for t in axs[0].texts]
    assert texts == plotting.phase_labels(runs["d"])
    for ax in (axs[0], axs[2], axs[3]):
        leg = ax.get_legend()
        assert leg is not None and not _inside(leg.get_window_extent(renderer), ax.get_window_extent(renderer))


def test_fig3_panels_label_case_d_and_keep_legends_off_the_data(runs: dict[str, Any], tmp_path: Path,
                                                                 monkeypatch: pytest.MonkeyPatch) -> None:
    figs: dict[str, Any] = {}

    def keep(fig: Any, path: Path) -> Path:
        figs[path.name] = (fig, _renderer(fig))
        return path

    monkeypatch.setattr(figure3, "_save", keep)
    with plotting.styled():
        figure3._panel_tracking("d", "c")(runs, tmp_path)
        figure3._panel_d({"b": runs["b"], "e": runs["e"]}, tmp_path)
    c, c_renderer = figs["fig3c_tracking_case_d.png"]
    assert "CL learns" not in " ".join(t.get_text() for t in c.axes[0].texts)
    d, renderer = figs["fig3d_weights.png"]
    (ax,) = d.axes
    assert ax.get_legend() is None and len(d.legends) == 1  # a figure legend, below the axes
    assert not _inside(d.legends[0].get_window_extent(renderer), ax.get_window_extent(renderer))
    top, bottom = c.axes[0], c.axes[1]
    leg = top.get_legend()
    for axis in (top, bottom):
        assert not _inside(leg.get_window_extent(c_renderer), axis.get_window_extent(c_renderer))
