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


# --- maps and trajectories -------------------------------------------------------------------------------


def draw_map(ax, m, start: bool = True) -> None:
    """The room, its walls and obstacles, and the start pose (a triangle pointing along the heading)."""
    import math

    from matplotlib.patches import Circle

    for x0, y0, x1, y1 in m.segments:
        ax.plot([x0, x1], [y0, y1], color="0.15", lw=2.2, solid_capstyle="round", zorder=2)
    for cx, cy, r in m.circles:
        ax.add_patch(Circle((cx, cy), r, fc="0.55", ec="0.15", lw=1.2, zorder=2))
    if start:
        x, y, psi = m.start
        ax.plot([x], [y], "o", ms=7, color="tab:green", zorder=5,
                label="start")
        ax.plot([x, x + 0.35 * math.cos(psi)], [y, y + 0.35 * math.sin(psi)], color="tab:green", lw=1.5, zorder=5)
    ax.set_xlim(-0.2, m.width + 0.2)
    ax.set_ylim(-0.2, m.height + 0.2)
    ax.set_aspect("equal")
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")


def _map_title(m) -> str:
    return f"{m.generator}" + ("" if m.seed is None else f" seed {m.seed}")


def map_figure(m, title: str | None = None):
    """A map drawn to scale."""
    fig, ax = plt.subplots(figsize=(5.2, 5.2))
    draw_map(ax, m)
    ax.set_title(title or _map_title(m), fontsize=10, loc="left")
    fig.tight_layout()
    return fig


def trajectory_figure(episode, title: str | None = None, by_state: str | None = None):
    """The map, the flown path (coloured by time, or by the named state column `by_state` of a traced
    episode, with a legend), the start, the end and every collision (red crosses)."""
    fig, ax = plt.subplots(figsize=(5.6, 5.2))
    draw_map(ax, episode.map)
    x, y, t = episode["x"], episode["y"], episode["t"]
    points = None
    if by_state is None:
        points = ax.scatter(x, y, c=t, s=1.5, cmap="viridis", zorder=3, linewidths=0)
    else:
        codes = episode[by_state].astype(int)
        names = episode.labels[by_state]
        colours = plt.get_cmap("tab10")
        for code in sorted(set(codes.tolist())):
            on = codes == code
            ax.scatter(x[on], y[on], s=2.5, color=colours(code % 10), zorder=3, linewidths=0)
            ax.plot([], [], "o", ms=5, color=colours(code % 10), label=f"{names[code]} ({on.mean():.0%})")
    ax.plot(x, y, color="tab:blue", lw=0.4, alpha=0.5, zorder=3)
    fx, fy, _ = episode.metrics["final_pose"]
    ax.plot([fx], [fy], "s", color="tab:orange", ms=6, zorder=5, label="end")
    hits = episode.collision_points()
    if len(hits):
        ax.plot(hits[:, 0], hits[:, 1], "x", color="tab:red", ms=8, mew=2, zorder=6,
                label=f"collision ({len(hits)})")
    if points is not None:
        fig.colorbar(points, ax=ax, fraction=0.046, pad=0.03, label="t (s)")
    m = episode.metrics
    ax.set_title(title or f"{episode.controller} on {_map_title(episode.map)}\nfitness {m['fitness']:.2f}, "
                 f"collisions {m['collisions']}, coverage {m['coverage']:.0%}", fontsize=9, loc="left")
    ax.legend(loc="upper right", fontsize=7, framealpha=0.8)
    fig.tight_layout()
    return fig


def save_trajectory_animation(episode, path, max_frames: int = 240, fps: int = 15, trail_s: float = 20.0):
    """Write an animated GIF of the episode (every k-th tick so it has at most `max_frames` frames),
    atomically."""
    import os
    import tempfile
    from pathlib import Path

    import numpy as np
    from matplotlib.animation import FuncAnimation, PillowWriter

    from .fileio import write_bytes

    x, y, psi, t = episode["x"], episode["y"], episode["psi"], episode["t"]
    n = len(t)
    step = max(1, -(-n // max_frames))
    frames = list(range(0, n, step))
    dt = t[1] - t[0] if n > 1 else 0.05
    trail = max(1, int(trail_s / dt))
    fig, ax = plt.subplots(figsize=(4.6, 4.6))
    draw_map(ax, episode.map)
    (path_line,) = ax.plot([], [], color="tab:blue", lw=1.0, zorder=3)
    (body,) = ax.plot([], [], "o", color="tab:blue", ms=5, zorder=4)
    (nose,) = ax.plot([], [], color="tab:red", lw=1.5, zorder=4)
    label = ax.set_title("", fontsize=9, loc="left")
    fitness = episode["fitness"]

    def update(i):
        lo = max(0, i - trail)
        path_line.set_data(x[lo:i + 1], y[lo:i + 1])
        body.set_data([x[i]], [y[i]])
        nose.set_data([x[i], x[i] + 0.2 * np.cos(psi[i])], [y[i], y[i] + 0.2 * np.sin(psi[i])])
        label.set_text(f"{episode.controller}  t = {t[i]:5.1f} s  fitness {fitness[i]:.2f}")
        return path_line, body, nose, label

    anim = FuncAnimation(fig, update, frames=frames, blit=False)
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".gif")
    os.close(fd)
    try:
        anim.save(tmp, writer=PillowWriter(fps=fps), dpi=72)
        data = Path(tmp).read_bytes()
    finally:
        os.unlink(tmp)
        plt.close(fig)
    return write_bytes(path, data)
