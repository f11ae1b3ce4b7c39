"""Figure conventions: one start marker style outside the palettes, legends that cover no data, Fig. 5 bins."""

import matplotlib.colors as mcolors
import numpy as np
import pytest

from gebt.views import plots
from gebt.views.plots import plt
from gebt.sim.simulation import fly

PALETTE = {mcolors.to_hex(plt.get_cmap("tab10")(i)) for i in range(10)}


def _start_markers(fig):
    return [line for ax in fig.axes for line in ax.get_lines() if line.get_label() == "start"]


def _legend_off_the_axes(fig):
    fig.canvas.draw()
    renderer = fig.canvas.get_renderer()
    ax = fig.axes[0]
    legend = ax.get_legend()
    assert legend is not None
    box, area = legend.get_window_extent(renderer), ax.get_window_extent(renderer)
    # no overlap of the legend with the plotting area (its frame may touch it)
    return box.y1 <= area.y0 + 1 or box.y0 >= area.y1 - 1 or box.x0 >= area.x1 - 1 or box.x1 <= area.x0 + 1


@pytest.fixture(scope="module")
def episodes():
    return {"baseline": fly("baseline", 3, duration=20.0), "sgba": fly("sgba", 3, duration=20.0, trace=True),
            "sgba:direction=1": fly("sgba:direction=1", 3, duration=20.0)}


def test_the_start_marker_is_one_style_in_no_palette_colour(episodes):
    figs = [plots.trajectory_figure(episodes["baseline"]),
            plots.trajectory_figure(episodes["sgba"], by_state="state"),
            plots.trajectories_figure(episodes), plots.map_figure(episodes["baseline"].map)]
    styles = set()
    for fig in figs:
        (start,) = _start_markers(fig)
        face, edge = mcolors.to_hex(start.get_markerfacecolor()), mcolors.to_hex(start.get_markeredgecolor())
        assert face not in PALETTE and edge not in PALETTE
        styles.add((face, edge, start.get_markersize()))
        # it points along the start heading
        assert start.get_marker()[2] == pytest.approx(np.degrees(episodes["baseline"].map.start[2]) - 90.0)
        plt.close(fig)
    assert len(styles) == 1


def test_legends_cover_no_data(episodes, tmp_path):
    logbook = [{"generation": g, "max": 10.0 + g, "mean": 5.0 + g} for g in range(20)]
    fitness = {n: np.linspace(-50, 60, 100) + k for k, n in enumerate(episodes)}
    figs = [plots.trajectory_figure(episodes["sgba"], by_state="state"), plots.trajectory_figure(episodes["baseline"]),
            plots.trajectories_figure(episodes), plots.fitness_figure(logbook),
            plots.evolution_figure([("a", logbook), ("b", logbook)]), plots.distribution(fitness)]
    for fig in figs:
        assert _legend_off_the_axes(fig)
        # and the start marker is in the trace plot's legend, not hidden under it
        plt.close(fig)
    trace = plots.trajectory_figure(episodes["sgba"], by_state="state")
    assert "start" in [t.get_text() for t in trace.axes[0].get_legend().get_texts()]
    plt.close(trace)


def test_distribution_bins_are_five_wide_as_the_thesis():
    fig = plots.distribution({"a": [-3.0, 1.0, 7.5, 12.0], "b": [0.0, 4.9, 5.0, 9.0]})
    labels = [t.get_text() for t in fig.axes[0].get_xticklabels()]
    plt.close(fig)
    assert labels == ["[-5, 0)", "[0, 5)", "[5, 10)", "[10, 15)"]
