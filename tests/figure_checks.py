"""What a reader needs of a figure, checked on the figures gebt writes (importable: `from figure_checks import ...`).

`figure_problems(fig)` lists what is wrong with one figure: an axes without an x or y label (unless it is
deliberately bare: axis off; a colorbar needs its one label; a label shared through `sharex`/`sharey` or the
figure's `supxlabel`/`supylabel` counts), a text (legend, title, label, tick label) reaching past the
figure's edge, where the saved file cuts it off, or a legend over its axes' title. `checked_figures()`
applies it to every figure gebt renders inside the block (files, the report's embedded images, animations), with every warning an error, so a
matplotlib warning such as "Tight layout not applied" fails the test that provoked it.
"""

from __future__ import annotations

import warnings
from contextlib import contextmanager
from pathlib import Path

EDGE_TOLERANCE = 1.0  # px: antialiasing may put a text's extent a pixel past the edge


def _label_of(axis) -> str:
    return axis.get_label().get_text().strip() if axis.get_label().get_visible() else ""


def _labelled(ax, which: str, fig) -> bool:
    get = (lambda a: _label_of(a.xaxis)) if which == "x" else (lambda a: _label_of(a.yaxis))
    if get(ax):
        return True
    shared = ax.get_shared_x_axes() if which == "x" else ax.get_shared_y_axes()
    if any(get(other) for other in shared.get_siblings(ax) if other is not ax):
        return True
    sup = getattr(fig, "_supxlabel" if which == "x" else "_supylabel", None)
    return sup is not None and bool(sup.get_text().strip())


def _title(ax) -> str:
    return (ax.get_title() or ax.get_title(loc="left") or ax.get_label() or "untitled").split("\n")[0][:40]


def _is_colorbar(ax) -> bool:
    return ax.get_label() == "<colorbar>"


def figure_problems(fig, name: str = "figure") -> list[str]:
    """Each problem a reader of `fig` would meet, as one line naming the figure and the artist."""
    problems = []
    for i, ax in enumerate(fig.axes):
        if not ax.get_visible() or not ax.axison:
            continue  # deliberately bare: a tree diagram, an empty cell of a grid
        what = f"{name}: axes {i} ({_title(ax)})"
        if _is_colorbar(ax):
            if not (_label_of(ax.xaxis) or _label_of(ax.yaxis)):
                problems.append(f"{what}: a colorbar without a label")
            continue
        for which in "xy":
            if not _labelled(ax, which, fig):
                problems.append(f"{what}: no {which} label")
    fig.canvas.draw()  # extents need a layout; drawing also raises the layout warnings
    renderer = fig.canvas.get_renderer()
    # what is drawn of each axes (its ticks in view, labels, title, legend, unclipped texts), then the figure's own
    parts = [(f"axes {i} ({_title(ax)})", ax.get_tightbbox(renderer)) for i, ax in enumerate(fig.axes)
             if ax.get_visible()]
    parts += [("legend", legend.get_window_extent(renderer)) for legend in fig.legends if legend.get_visible()]
    for text in [*fig.texts, getattr(fig, "_suptitle", None), getattr(fig, "_supxlabel", None),
                 getattr(fig, "_supylabel", None)]:
        if text is not None and text.get_visible() and text.get_text().strip():
            parts.append((f"text {text.get_text()[:40]!r}", text.get_window_extent(renderer)))
    for i, ax in enumerate(fig.axes):  # a key drawn over its axes' title hides both
        legend, title = ax.get_legend(), ax.title
        if (ax.get_visible() and legend is not None and legend.get_visible() and title.get_text().strip()
                and legend.get_window_extent(renderer).overlaps(title.get_window_extent(renderer))):
            problems.append(f"{name}: axes {i} ({_title(ax)}): the legend covers the title")
    b = fig.bbox
    for what, box in parts:
        if box is None:
            continue
        if (box.x0 < b.x0 - EDGE_TOLERANCE or box.y0 < b.y0 - EDGE_TOLERANCE or box.x1 > b.x1 + EDGE_TOLERANCE
                or box.y1 > b.y1 + EDGE_TOLERANCE):
            problems.append(f"{name}: {what} reaches past the figure's edge ({box.x0:.0f}..{box.x1:.0f} x "
                            f"{box.y0:.0f}..{box.y1:.0f} px in {b.width:.0f} x {b.height:.0f})")
    return problems


def renderer_of(fig):
    """A renderer for measuring `fig`, closed or not (closing swaps its canvas for one that cannot draw)."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg

    if not hasattr(fig.canvas, "get_renderer"):
        FigureCanvasAgg(fig)
        fig.canvas.draw()
    return fig.canvas.get_renderer()


def assert_readable(fig, name: str = "figure") -> None:
    problems = figure_problems(fig, name)
    assert not problems, "\n".join(problems)


class _Checked(list):
    """The names of the figures checked, in order; `figures`: name -> the Figure itself."""

    def __init__(self):
        super().__init__()
        self.figures = {}


@contextmanager
def checked_figures():
    """Inside the block every figure gebt renders is checked by `figure_problems` just before it is rendered,
    and every warning raised is an error. Yields the list of what was checked: the file it was saved to (a
    Path) or "embedded" (rendered to bytes, as the report's images are) or "animation", and (`.figures`)
    each saved figure by its path; a problem fails at once, naming the figure."""
    import matplotlib.animation as animation
    import pytest

    from gebt import fileio

    seen = _Checked()
    saving: list = []
    real_bytes, real_save, real_anim_save = fileio.figure_bytes, fileio.save_figure, animation.Animation.save
    real_writer_save = fileio.Writer.save_figure

    def figure_bytes(fig, format="png", **kwargs):
        name = saving[-1] if saving else "embedded"
        assert_readable(fig, str(name))
        seen.append(name)
        seen.figures[name] = fig  # closed once rendered, but its artists stay readable
        return real_bytes(fig, format, **kwargs)

    def save_figure(fig, path, **kwargs):
        saving.append(Path(path))
        try:
            return real_save(fig, path, **kwargs)
        finally:
            saving.pop()

    def writer_save_figure(self, fig, path, **kwargs):  # a run's figures, rendered here, written by its thread
        saving.append(Path(path))
        try:
            return real_writer_save(self, fig, path, **kwargs)
        finally:
            saving.pop()

    def anim_save(self, filename, *args, **kwargs):
        assert_readable(self._fig, f"animation {Path(filename).name}")
        seen.append("animation")
        return real_anim_save(self, filename, *args, **kwargs)

    with pytest.MonkeyPatch.context() as patch, warnings.catch_warnings():
        patch.setattr(fileio, "figure_bytes", figure_bytes)
        patch.setattr(fileio, "save_figure", save_figure)
        patch.setattr(fileio.Writer, "save_figure", writer_save_figure)
        patch.setattr(animation.Animation, "save", anim_save)
        warnings.simplefilter("error")
        yield seen
