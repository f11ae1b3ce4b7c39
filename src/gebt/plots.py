"""Figures: tree diagrams (thesis Fig. 1), and the plots of maps, runs and comparisons.

Every function returns a matplotlib Figure; `save_figure` (in `fileio`) writes it atomically. The Agg backend
is used, so figures work right after `pip install`, with no display and no system package.
"""

from __future__ import annotations

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402

from . import trees as T  # noqa: E402
from .sensors import WALL_FOLLOWING, SensorSet  # noqa: E402

NODE_STYLE = {
    "selector": ("?  selector", "#cfe2f3"),
    "sequence": ("\u2192  sequence", "#d9ead3"),
    "condition": (None, "#fff2cc"),
    "action": (None, "#f4cccc"),
}


def _label(node, sensors: SensorSet) -> tuple[str, str]:
    if isinstance(node, T.Selector):
        return NODE_STYLE["selector"]
    if isinstance(node, T.Sequence):
        return NODE_STYLE["sequence"]
    if isinstance(node, T.Condition):
        name = sensors[node.sensor].name if 0 <= node.sensor < len(sensors) else f"S{node.sensor}"
        return f"{name} {node.op} {node.threshold:.3g}", NODE_STYLE["condition"][1]
    return f"speed {node.speed:.3g}  yaw {node.yaw:.3g}", NODE_STYLE["action"][1]


def tree_figure(tree: T.Node, sensors: SensorSet = WALL_FOLLOWING, title: str | None = None):
    """The tree drawn as the thesis's Fig. 1: root on the left, children to its right, one row a leaf."""
    nodes = list(T.walk(tree))
    # a leaf (or empty composite) takes the next row; a composite sits at the mean row of its children
    rows: list[float] = [0.0] * len(nodes)
    children: list[list[int]] = [[] for _ in nodes]
    stack: list[int] = []
    for i, (_, d) in enumerate(nodes):
        del stack[d:]
        if stack:
            children[stack[-1]].append(i)
        stack.append(i)
    n_leaf_rows = 0
    for i in range(len(nodes)):
        if not children[i]:
            rows[i] = n_leaf_rows
            n_leaf_rows += 1
    for i in range(len(nodes) - 1, -1, -1):
        if children[i]:
            rows[i] = sum(rows[c] for c in children[i]) / len(children[i])
    n_rows = max(n_leaf_rows, 1)
    max_depth = max(d for _, d in nodes)
    fig_w, fig_h = 2.6 * (max_depth + 1) + 0.5, 0.42 * n_rows + 0.8
    fig, ax = plt.subplots(figsize=(fig_w, fig_h))
    ax.set_xlim(-0.2, max_depth + 1.0)
    ax.set_ylim(n_rows - 0.4, -0.6 - (0.4 if title else 0))
    ax.axis("off")
    pos = {i: (d, rows[i]) for i, (_, d) in enumerate(nodes)}
    for i, kids in enumerate(children):
        px, py = pos[i]
        for c in kids:
            cx, cy = pos[c]
            ax.plot([px + 0.4, px + 0.75, px + 0.75, cx], [py, py, cy, cy], color="0.5", lw=0.8, zorder=1)
    for i, (node, d) in enumerate(nodes):
        text, color = _label(node, sensors)
        ax.text(d, pos[i][1], text, ha="left", va="center", fontsize=8, family="monospace", zorder=2,
                bbox=dict(boxstyle="round,pad=0.3", fc=color, ec="0.3", lw=0.6))
    if title:
        ax.set_title(title, fontsize=10, loc="left")
    fig.tight_layout()
    return fig


# --- evolution -------------------------------------------------------------------------------------------

def _fit_line(x, y):
    import numpy as np

    x, y = np.asarray(x, float), np.asarray(y, float)
    if len(x) < 2:
        return np.full_like(x, y.mean() if len(y) else 0.0), 0.0
    slope, intercept = np.polyfit(x, y, 1)
    return slope * x + intercept, float(slope * (x[-1] - x[0]))


def fitness_figure(logbook: list[dict], title: str | None = None):
    """One run: max and mean fitness per generation, with the best-fit line of the max (thesis Fig. 3)."""
    gens = [row["generation"] for row in logbook]
    best = [row["max"] for row in logbook]
    mean = [row["mean"] for row in logbook]
    fit, rise = _fit_line(gens, best)
    fig, ax = plt.subplots(figsize=(7, 4))
    ax.scatter(gens, best, s=12, color="C0", label="max fitness")
    ax.plot(gens, mean, color="C1", lw=1, label="mean fitness")
    ax.plot(gens, fit, color="C0", lw=1.5, ls="--", label=f"best fit of max (rise {rise:+.2f})")
    ax.set_xlabel("generation")
    ax.set_ylabel("fitness")
    ax.grid(alpha=0.3)
    ax.legend(loc="lower right", fontsize=8)
    if title:
        ax.set_title(title, fontsize=10)
    fig.tight_layout()
    return fig


def evolution_figure(runs: list[tuple[str, list[dict]]], title: str | None = None):
    """Several runs (thesis Fig. 3): max fitness per generation as a scatter per run in its own colour, its
    best-fit line, and each run's rise (the line's increase from first to last generation) in the legend."""
    fig, ax = plt.subplots(figsize=(8, 4.5))
    for i, (label, logbook) in enumerate(runs):
        gens = [row["generation"] for row in logbook]
        best = [row["max"] for row in logbook]
        fit, rise = _fit_line(gens, best)
        color = f"C{i % 10}"
        ax.scatter(gens, best, s=10, color=color, alpha=0.7)
        ax.plot(gens, fit, color=color, lw=1.8, label=f"{label}: rise {rise:+.2f}")
    ax.set_xlabel("generation")
    ax.set_ylabel("max fitness")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8, loc="lower right")
    ax.set_title(title or "Evolution of the maximum fitness", fontsize=10)
    fig.tight_layout()
    return fig
