"""Figures: tree diagrams (thesis Fig. 1), and the plots of maps, runs and comparisons.

Every function returns a matplotlib Figure; `save_figure` (in `fileio`) writes it atomically. The Agg backend
is used, so figures work right after `pip install`, with no display and no system package.
"""

from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402

from .. import trees  # noqa: E402
from ..sensors import WALL_FOLLOWING, SensorSet  # noqa: E402

# The start pose, drawn the same in every figure and in no colour of the palettes (tab10 for controllers and
# states): a white triangle with a black edge, pointing along the start heading.
START_STYLE = dict(ms=11, mfc="white", mec="black", mew=1.6, ls="none", zorder=7)
# Navigation: the outbound half and the return half of a path (one episode's figure: these two colours; several
# controllers: each controller's colour, and a darker shade of it dashed for the return), and where the start
# was found (a gold diamond).
OUTBOUND_COLOUR, RETURN_COLOUR = "tab:blue", "tab:purple"
FOUND_STYLE = dict(marker="D", ms=9, mfc="gold", mew=1.6, ls="none", zorder=8)


def _below(ax, ncol: int = 3, **kwargs):
    """The legend under the axes, where it covers no data (tight_layout makes room for it)."""
    return ax.legend(loc="upper center", bbox_to_anchor=(0.5, -0.14), ncol=ncol, fontsize=8, frameon=False,
                     **kwargs)


SIDE_KEY_FROM = 7  # controllers: from this many (a study's comparison), a comparison figure's key sits beside it


def _comparison_key(fig, ax, **few) -> None:
    """The key of a comparison figure, then its layout: `few` (legend settings) for a handful of controllers;
    for a study's many, beside the axes, an entry a line, the figure widened by the key's width, so it covers
    no data and no title and reaches past no edge."""
    import math

    labels = ax.get_legend_handles_labels()[1]
    if len(labels) < SIDE_KEY_FROM:
        ax.legend(**few)
    else:
        ncol = math.ceil(len(labels) / 25)
        legend = ax.legend(loc="upper left", bbox_to_anchor=(1.01, 1.0), borderaxespad=0.0, fontsize=7,
                           frameon=False, ncol=ncol)
        width = legend.get_window_extent(fig.canvas.get_renderer()).width / fig.dpi
        fig.set_figwidth(fig.get_figwidth() + width + 0.15)
    fig.tight_layout()


NODE_STYLE = {
    "selector": ("?  selector", "#cfe2f3"),
    "sequence": ("\u2192  sequence", "#d9ead3"),
    "condition": (None, "#fff2cc"),
    "action": (None, "#f4cccc"),
}


def _label(node, sensors: SensorSet) -> tuple[str, str]:
    if isinstance(node, trees.Selector):
        return NODE_STYLE["selector"]
    if isinstance(node, trees.Sequence):
        return NODE_STYLE["sequence"]
    if isinstance(node, trees.Condition):
        name = sensors[node.sensor].name if 0 <= node.sensor < len(sensors) else f"S{node.sensor}"
        return f"{name} {node.op} {node.threshold:.3g}", NODE_STYLE["condition"][1]
    return f"speed {node.speed:.3g}  yaw {node.yaw:.3g}", NODE_STYLE["action"][1]


def tree_layout(tree: trees.Node) -> tuple[list, list[float], list[list[int]]]:
    """The nodes in pre-order with their depths, each node's row (a leaf or empty composite takes the next
    row; a composite sits at the mean row of its children) and its children's indices."""
    nodes = list(trees.walk(tree))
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
    return nodes, rows, children


def tree_figure(tree: trees.Node, sensors: SensorSet = WALL_FOLLOWING, title: str | None = None):
    """The tree drawn as the thesis's Fig. 1: root on the left, children to its right, one row a leaf."""
    nodes, rows, children = tree_layout(tree)
    n_rows = max(sum(1 for kids in children if not kids), 1)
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
    fig, ax = plt.subplots(figsize=(7, 4.4))
    ax.scatter(gens, best, s=12, color="C0", label="max fitness")
    ax.plot(gens, mean, color="C1", lw=1, label="mean fitness")
    ax.plot(gens, fit, color="C0", lw=1.5, ls="--", label=f"best fit of max (rise {rise:+.2f})")
    ax.set_xlabel("generation")
    ax.set_ylabel("fitness")
    ax.grid(alpha=0.3)
    _below(ax)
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
    _below(ax, ncol=min(len(runs), 4) or 1)
    ax.set_title(title or "Evolution of the maximum fitness", fontsize=10)
    fig.tight_layout()
    return fig

def study_figure(tasks: dict, title: str | None = None):
    """Held-out fitness by setting, a panel per task (fitnesses of different tasks share no scale): `tasks` maps
    a task to (settings, references); per setting (label, each run's held-out mean, their mean, CI low, CI
    high) a dot per run and the mean with its CI as a bar; each of the task's reference controllers' mean as
    a dashed line across its panel."""
    import math

    widths = [max(len(settings), 1) for settings, _ in tasks.values()]
    fig, axes = plt.subplots(1, len(tasks), figsize=(max(6.0, sum(1.1 * w + 2.6 for w in widths)), 4.6),
                             squeeze=False, gridspec_kw={"width_ratios": [w + 1.5 for w in widths]})
    for ax, (task, (settings, references)) in zip(axes[0], tasks.items()):
        for i, (label, values, mean, lo, hi) in enumerate(settings):
            ax.scatter([i] * len(values), values, s=18, color="C0", alpha=0.6, zorder=2,
                       label="a run (its held-out mean)" if i == 0 else None)
            ax.errorbar([i + 0.15], [mean], yerr=[[mean - lo], [hi - mean]], fmt="s", color="k", capsize=4,
                        zorder=3, label="mean over runs, CI" if i == 0 else None)
        for k, (name, value) in enumerate(references.items()):
            ax.axhline(value, color=f"C{(k + 1) % 10}", ls="--", lw=1.2, label=f"{name} ({value:.2f})", zorder=1)
        ax.set_xticks(range(len(settings)))
        ax.set_xticklabels([s[0] for s in settings], rotation=20, ha="right", fontsize=8)
        ax.set_xlim(-0.5, len(settings) - 0.35)
        ax.set_xlabel("setting")
        ax.set_ylabel("held-out fitness (mean over maps)")
        ax.grid(axis="y", alpha=0.3)
        # the key above the axes, under the task's name: below, it would meet the rotated setting labels
        ax.legend(loc="lower center", bbox_to_anchor=(0.5, 1.0), ncol=2, fontsize=8, frameon=False)
        ax.set_title(task, fontsize=10, pad=12 + 12 * math.ceil((2 + len(references)) / 2))
    fig.suptitle(title or "Held-out fitness by setting", fontsize=10)
    fig.tight_layout()
    return fig


# --- maps and trajectories -------------------------------------------------------------------------------


def draw_map(ax, m, start: bool = True) -> None:
    """The room, its walls and obstacles, what its task marks on it (`Task.draw_arena`: navigation's room
    numbers, doorways and beacon) and the start pose (a triangle pointing along the heading)."""
    import math

    from matplotlib.patches import Circle

    from ..tasks import get_task

    for x0, y0, x1, y1 in m.segments:
        ax.plot([x0, x1], [y0, y1], color="0.15", lw=2.2, solid_capstyle="round", zorder=2)
    for cx, cy, r in m.circles:
        ax.add_patch(Circle((cx, cy), r, fc="0.55", ec="0.15", lw=1.2, zorder=2))
    get_task(m.task).draw_arena(ax, m)
    if start:
        x, y, psi = m.start
        ax.plot([x, x + 0.4 * math.cos(psi)], [y, y + 0.4 * math.sin(psi)], color="black", lw=1.4, zorder=6)
        # marker (3, 0, a): a triangle with a vertex at a + 90 degrees, so a = heading - 90 points it along psi
        ax.plot([x], [y], marker=(3, 0, math.degrees(psi) - 90.0), label="start", **START_STYLE)
    ax.set_xlim(-0.2, m.width + 0.2)
    ax.set_ylim(-0.2, m.height + 0.2)
    ax.set_aspect("equal")
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")


def _map_title(m) -> str:
    return f"{m.generator}" + ("" if m.seed is None else f" seed {m.seed}")


def _task(episode):
    from ..tasks import get_task

    return get_task(episode.settings.get("task", episode.map.task))


def return_row(episode) -> int | None:
    """The first trajectory row of an episode's second half (`Task.return_row`: navigation's returning half,
    tick n_ticks // 2, as the kernel turns), or None for a task without halves."""
    return _task(episode).return_row(episode.settings)


def found_point(episode) -> tuple[float, float] | None:
    """(x, y) at the tick the episode reached its task's goal (`Task.found_time`: navigation's start found), or
    None: not reached, or no such goal."""
    t = _task(episode).found_time(episode.metrics)
    if t is None:
        return None
    k = min(int(round(t / episode.settings["dt"])), len(episode["x"]) - 1)
    return float(episode["x"][k]), float(episode["y"][k])


def _draw_halves(ax, episode, outbound, returning, label: str | None = None, return_style: str = "-", **line):
    """A navigation path in two colours, outbound then return (the return line starts at the last outbound
    point, so the path is unbroken), and the found marker; the outbound line carries `label`."""
    half = return_row(episode)
    x, y = episode["x"], episode["y"]
    ax.plot(x[:half + 1], y[:half + 1], color=outbound, label=label, gid="outbound", **line)
    if len(x) > half:
        ax.plot(x[half:], y[half:], color=returning, ls=return_style, gid="return", **line)
    found = found_point(episode)
    if found is not None:
        ax.plot([found[0]], [found[1]], mec="black" if label is None else outbound, gid="found", **FOUND_STYLE)


def map_figure(m, title: str | None = None):
    """A map drawn to scale."""
    fig, ax = plt.subplots(figsize=(5.2, 5.2))
    draw_map(ax, m)
    ax.set_title(title or _map_title(m), fontsize=10, loc="left")
    fig.tight_layout()
    return fig


def share_text(p: float) -> str:
    """A share as a whole percent, but '<1%' for a share that is there yet rounds to 0%."""
    return "<1%" if 0 < p < 0.005 else f"{p:.0%}"


def _state_colours(codes_used, n_names: int) -> dict:
    """A colour per state code flown: tab10 by code while the names fit it (sgba's states keep their colours
    in every figure), else tab20 by rank among the codes flown, so a tree of many actions repeats none of
    the first 20."""
    if n_names <= 10:
        cmap = plt.get_cmap("tab10")
        return {c: cmap(c % 10) for c in codes_used}
    cmap = plt.get_cmap("tab20")
    return {c: cmap(i % 20) for i, c in enumerate(sorted(codes_used))}


KEY_FONT = 8  # pt, the key under a map


def _map_with_key(fig, ax, m, title_lines: int, colorbar=None, colorbar_label: str = "") -> None:
    """Size `fig` around `ax` (map `m` to scale, at the figure's width) and the key of ax's artists under it,
    in as many columns as fit the width: the figure grows with the key instead of shrinking the map, and
    no entry reaches past the edge."""
    width = fig.get_figwidth()
    left, right = 0.75, 0.25 + (0.85 if colorbar is not None else 0.0)
    aw = width - left - right
    ah = aw * (m.height + 0.4) / (m.width + 0.4)  # draw_map's limits
    top, under = 0.2 + 0.19 * title_lines, 0.55  # in: the title; the ticks and x label
    handles, labels = ax.get_legend_handles_labels()
    renderer = fig.canvas.get_renderer()
    legend, key_h = None, 0.0
    for ncol in range(min(3, len(labels)), 0, -1):
        # ax's own legend (ax.get_legend() finds it), placed in figure coordinates
        legend = ax.legend(handles, labels, loc="upper center", ncol=ncol, fontsize=KEY_FONT, frameon=False,
                           markerscale=0.8, columnspacing=1.2, handletextpad=0.4, bbox_to_anchor=(0.5, 0.0),
                           bbox_transform=fig.transFigure)
        box = legend.get_window_extent(renderer)
        key_h = box.height / fig.dpi
        if box.width / fig.dpi <= width - 0.2:
            break
    height = top + ah + under + key_h + 0.15
    fig.set_size_inches(width, height)
    ax.set_position([left / width, (under + key_h + 0.15) / height, aw / width, ah / height])
    if legend is not None:
        legend.set_bbox_to_anchor((0.5, (key_h + 0.1) / height), transform=fig.transFigure)
    if colorbar is not None:
        cax = fig.add_axes([(left + aw + 0.2) / width, (under + key_h + 0.15) / height, 0.16 / width, ah / height],
                           label="<colorbar>")
        fig.colorbar(colorbar, cax=cax, label=colorbar_label)


def trajectory_figure(episode, title: str | None = None, by_state: str | None = None):
    """The map, the flown path (coloured by time, or by the named state column `by_state` of a traced
    episode, each state's share in the key; navigation: the outbound half and the return half in two
    colours, and where the start was found), the start, the end and every collision (red crosses). The key
    sits under the map in as many columns as fit; a tree of many actions makes the figure taller, not the
    map smaller."""
    fig = plt.figure(figsize=(5.6, 6.0))
    ax = fig.add_axes([0.1, 0.1, 0.8, 0.8])
    draw_map(ax, episode.map)
    x, y, t = episode["x"], episode["y"], episode["t"]
    points = None
    half = return_row(episode)
    if half is not None and by_state is None:
        when = half * episode.settings["dt"]
        _draw_halves(ax, episode, OUTBOUND_COLOUR, RETURN_COLOUR, label=f"outbound (t < {when:g} s)", lw=1.0,
                     zorder=3)
        ax.plot([], [], color=RETURN_COLOUR, lw=1.0, label="return")
        if found_point(episode) is not None:
            ax.plot([], [], mec="black", label="start found", **FOUND_STYLE)
    elif by_state is None:
        points = ax.scatter(x, y, c=t, s=1.5, cmap="viridis", zorder=3, linewidths=0)
    else:
        codes = episode[by_state].astype(int)
        names = episode.labels[by_state]
        used = sorted(set(codes.tolist()))
        colours = _state_colours(used, len(names))
        for code in used:
            on = codes == code
            ax.scatter(x[on], y[on], s=2.5, color=colours[code], zorder=3, linewidths=0)
            ax.plot([], [], "o", ms=5, color=colours[code], label=f"{names[code]} ({share_text(on.mean())})")
        if half is not None and found_point(episode) is not None:
            ax.plot(*found_point(episode), mec="black", label="start found", gid="found", **FOUND_STYLE)
    if half is None or by_state is not None:
        ax.plot(x, y, color="tab:blue", lw=0.4, alpha=0.5, zorder=3)
    fx, fy, _ = episode.metrics["final_pose"]
    ax.plot([fx], [fy], "s", color="tab:orange", ms=6, zorder=5, label="end")
    hits = episode.collision_points()
    if len(hits):
        ax.plot(hits[:, 0], hits[:, 1], "x", color="tab:red", ms=8, mew=2, zorder=6,
                label=f"collision ({len(hits)})")
    m = episode.metrics
    how = _task(episode).outcome(m)
    text = title or (f"{episode.controller} on {_map_title(episode.map)}\nfitness {m['fitness']:.2f}, "
                     f"collisions {m['collisions']}, {how}")
    ax.set_title(text, fontsize=9, loc="left")
    _map_with_key(fig, ax, episode.map, text.count("\n") + 1, colorbar=points, colorbar_label="t (s)")
    return fig


def save_trajectory_animation(episode, path, max_frames: int = 240, fps: int = 15, trail_s: float = 20.0):
    """Write an animated GIF of the episode (every k-th tick so it has at most `max_frames` frames),
    atomically."""
    import os
    import tempfile

    import numpy as np
    from matplotlib.animation import FuncAnimation, PillowWriter

    from ..fileio import write_bytes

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
    fitness = episode["fitness"]

    def caption(i):
        return f"{episode.controller}  t = {t[i]:5.1f} s  fitness {fitness[i]:.2f}"

    label = ax.set_title(caption(0), fontsize=9, loc="left")
    fig.tight_layout()  # once, with a frame's caption: every frame keeps the ticks and caption inside

    def update(i):
        lo = max(0, i - trail)
        path_line.set_data(x[lo:i + 1], y[lo:i + 1])
        body.set_data([x[i]], [y[i]])
        nose.set_data([x[i], x[i] + 0.2 * np.cos(psi[i])], [y[i], y[i] + 0.2 * np.sin(psi[i])])
        label.set_text(caption(i))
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


# --- comparison figures (thesis Figs. 4, 5 and 10) ---------------------------------------------------------

def controller_colors(names) -> dict:
    """One fixed colour per controller, in the order given (the same in every comparison figure)."""
    cmap = plt.get_cmap("tab10")
    return {name: cmap(i % 10) for i, name in enumerate(names)}


def scatter(fitness, map_seeds=None, title: str | None = None):
    """Fitness per map per controller (thesis Fig. 4): a marker per (map, controller), each controller's
    mean as a dashed line in its colour. `fitness` maps controller name -> fitness per map."""
    import numpy as np

    names = list(fitness)
    colors = controller_colors(names)
    n = len(next(iter(fitness.values()))) if names else 0
    x = np.arange(n) if map_seeds is None else np.asarray(map_seeds)
    fig, ax = plt.subplots(figsize=(9, 4.5))
    markers = "osD^vP*Xh<>"
    for i, name in enumerate(names):
        f = np.asarray(fitness[name], dtype=float)
        ax.scatter(x, f, s=16, marker=markers[i % len(markers)], color=colors[name], alpha=0.8,
                   label=f"{name} (mean {f.mean():.2f})", zorder=2)
        ax.axhline(f.mean(), color=colors[name], ls="--", lw=1, zorder=1)
    ax.set_xlabel("map seed" if map_seeds is not None else "map")
    ax.set_ylabel("fitness")
    ax.grid(alpha=0.3)
    ax.set_title(title or "Fitness per held-out map", fontsize=10)
    _comparison_key(fig, ax, fontsize=8, loc="best")
    return fig


def _nice_width(span: float, target_bins: int = 8) -> float:
    import math

    raw = max(span, 1e-9) / target_bins
    base = 10.0 ** math.floor(math.log10(raw))
    for m in (1.0, 2.0, 2.5, 5.0, 10.0):
        if m * base >= raw:
            return m * base
    return 10.0 * base


DISTRIBUTION_BIN_WIDTH = 5.0  # fitness units, the thesis's Fig. 5 bins


def fitness_bins(values, bin_width: float | None = None):
    """Bin edges on multiples of `bin_width` (None: a round width, 1, 2, 2.5 or 5 times a power of ten,
    about eight bins) covering every value; the last edge is above the maximum so every bin is half-open
    [lo, hi)."""
    import numpy as np

    v = np.asarray(values, dtype=float)
    lo, hi = float(v.min()), float(v.max())
    span = hi - lo
    if span <= 1e-9 * max(1.0, abs(lo)):  # one value: size the bin by the value's magnitude instead
        span = max(abs(lo), 1.0)
    w = bin_width or _nice_width(span)
    start = np.floor(lo / w) * w
    stop = (np.floor(hi / w) + 1) * w
    return np.arange(round((stop - start) / w) + 1) * w + start


def found_radius(closest: dict, title: str | None = None, radii=()):
    """The found-radius curve (issue 23): per controller, the share of maps on which it came within r of the
    start while returning, having left the start room (its closest approach then, `closest_return`, below r;
    never: NaN), against r; `radii` marked (the navigation task's: the thesis's 0.3 m and the wider 1 m and
    2.5 m)."""
    import numpy as np

    names = list(closest)
    colors = controller_colors(names)
    r = np.linspace(0.0, 4.0, 401)
    fig, ax = plt.subplots(figsize=(7.0, 4.6))
    for i, name in enumerate(names):
        c = np.asarray(closest[name], dtype=float)
        with np.errstate(invalid="ignore"):
            share = 100.0 * (c[None, :] < r[:, None]).mean(axis=1)
        # past ten controllers the colours repeat: the line style tells them apart
        ax.plot(r, share, color=colors[name], ls=("-", "--", ":", "-.")[i // 10 % 4], label=name, lw=1.6)
    for radius in radii:
        ax.axvline(radius, color="0.6", lw=0.8, ls="--")
        ax.text(radius, 101.0, f"{radius:g} m", ha="center", va="bottom", fontsize=8, color="0.4")
    ax.set_xlim(0.0, 4.0)
    ax.set_ylim(0.0, 100.0)
    ax.set_xlabel("radius r around the start (m)")
    ax.set_ylabel("maps found within r (%)")
    ax.grid(alpha=0.3)
    ax.set_title(title or "Found within r of the start while returning (held-out maps)", fontsize=10, pad=18)
    _comparison_key(fig, ax, fontsize=8, loc="lower right")
    return fig


def distribution(fitness, bin_width: float | None = DISTRIBUTION_BIN_WIDTH, title: str | None = None):
    """Share of maps per fitness bin, grouped bars per controller (thesis Fig. 5: bins 5 wide; None: about
    eight round bins)."""
    import numpy as np

    names = list(fitness)
    colors = controller_colors(names)
    edges = fitness_bins(np.concatenate([np.asarray(fitness[n], dtype=float) for n in names]), bin_width)
    n_bins = len(edges) - 1
    fig, ax = plt.subplots(figsize=(min(12.0, max(6.0, 0.3 * n_bins * max(len(names), 2) / 2 + 2)), 4.8))
    width = 0.8 / max(len(names), 1)
    centers = np.arange(n_bins)
    for i, name in enumerate(names):
        f = np.asarray(fitness[name], dtype=float)
        counts, _ = np.histogram(f, bins=edges)
        share = 100.0 * counts / f.size
        ax.bar(centers - 0.4 + width * (i + 0.5), share, width, color=colors[name], label=name)
    ax.set_xticks(centers)
    ax.set_xticklabels([f"[{edges[k]:g}, {edges[k + 1]:g})" for k in range(n_bins)], rotation=30,
                       ha="right", fontsize=8)
    ax.set_xlabel("fitness")
    ax.set_ylabel("share of maps (%)")
    ax.grid(axis="y", alpha=0.3)
    ax.set_xlim(-0.6, n_bins - 0.4)
    ax.set_title(title or "Distribution of fitness over held-out maps", fontsize=10,
                 pad=24 if len(names) < SIDE_KEY_FROM else 6)
    # above the axes, under the title: bars reach any height, so no corner of the axes is free for it
    _comparison_key(fig, ax, fontsize=8, loc="lower center", bbox_to_anchor=(0.5, 1.0), ncol=min(len(names), 4),
                    frameon=False)
    return fig


def bootstrap_figure(null, observed: float, p_value: float | None = None, reference: str = "reference",
                     controller: str = "controller", title: str | None = None):
    """The bootstrap null distribution of the mean difference with the observed difference marked by a red
    arrow (thesis Fig. 10). Differences are controller minus reference."""
    import numpy as np

    null = np.asarray(null, dtype=float)
    fig, ax = plt.subplots(figsize=(7, 4.2))
    ax.hist(null, bins=100, color="#7f9fbf", edgecolor="none")
    top = ax.get_ylim()[1]
    ax.annotate("", xy=(observed, 0), xytext=(observed, 0.6 * top),
                arrowprops=dict(arrowstyle="-|>", color="red", lw=2))
    from ..analysis import format_p

    label = f"observed {observed:+.3g}"
    if p_value is not None:
        label += "\n" + format_p(p_value, null.size, label=True)
    lo, hi = min(null.min(), observed), max(null.max(), observed)
    # the label sits on the inner side of the arrow so it never leaves the axes
    ax.text(observed, 0.62 * top, label, color="red", va="bottom", fontsize=9,
            ha="right" if observed > (lo + hi) / 2 else "left")
    pad = 0.08 * (hi - lo or 1.0)
    ax.set_xlim(lo - pad, hi + pad)
    ax.set_ylim(0, top * 1.05)
    ax.set_xlabel(f"mean fitness difference, {controller} minus {reference}")
    ax.set_ylabel(f"resamples (of {null.size:,})")
    ax.set_title(title or f"Bootstrap: {controller} vs {reference}", fontsize=10)
    fig.tight_layout()
    return fig


def trajectories_figure(episodes, title: str | None = None):
    """Several controllers' episodes on one map (thesis Figs. 7-9): the map (`draw_map`), each path in its
    controller's colour, its end (a square) and its collisions (crosses); navigation: the return half dashed
    in a darker shade, and where the start was found (a diamond). `episodes` maps name -> Episode."""
    from matplotlib.colors import to_rgb

    names = list(episodes)
    colors = controller_colors(names)
    m = episodes[names[0]].map
    fig, ax = plt.subplots(figsize=(6.4, 6.0))
    draw_map(ax, m)
    task = _task(episodes[names[0]])
    halves = return_row(episodes[names[0]]) is not None
    for name in names:
        ep = episodes[name]
        c = colors[name]
        label = f"{name}: fitness {ep.metrics['fitness']:.2f}, {ep.metrics['collisions']} collisions"
        if halves:
            darker = tuple(0.55 * v for v in to_rgb(c))
            _draw_halves(ax, ep, c, darker, label=f"{label}, {task.outcome(ep.metrics)}", return_style="--",
                         lw=1.0, alpha=0.85, zorder=3)
        else:
            ax.plot(ep["x"], ep["y"], color=c, lw=1.0, alpha=0.85, zorder=3, label=label)
        fx, fy, _ = ep.metrics["final_pose"]
        ax.plot([fx], [fy], "s", color=c, mec="k", mew=0.6, ms=6, zorder=5)
        hits = ep.collision_points()
        if len(hits):
            ax.plot(hits[:, 0], hits[:, 1], "X", color=c, mec="k", mew=0.8, ms=9, zorder=6)
    seed = "" if m.seed is None else f" seed {m.seed}"
    duration = episodes[names[0]].settings.get("duration", 0.0)
    key = "X: collision, square: end" + (";\ndashed, darker: the return half; diamond: start found" if halves else "")
    ax.set_title(title or f"{m.generator}{seed}, {duration:g} s ({key})", fontsize=9, loc="left")
    ax.legend(loc="upper center", bbox_to_anchor=(0.5, -0.1), fontsize=8, ncol=1, frameon=False)
    fig.tight_layout()
    return fig


def view_limits(values, margin: float = 0.06) -> tuple[float, float]:
    """Axis limits that keep a few far outliers from squashing the rest: the 5th-95th percentile range widened
    by half its width each side, unless everything fits in twice that (then all of it); padded by `margin`."""
    import numpy as np

    v = np.asarray(values, np.float64)
    v = v[np.isfinite(v)]
    if not len(v):
        return 0.0, 1.0
    lo, hi = float(v.min()), float(v.max())
    p5, p95 = (float(q) for q in np.percentile(v, [5, 95]))
    w = p95 - p5
    if w > 0 and hi - lo > 4 * w:
        lo, hi = max(lo, p5 - 0.5 * w), min(hi, p95 + 0.5 * w)
    pad = margin * (hi - lo) if hi > lo else max(abs(hi), 1.0) * 0.1
    return lo - pad, hi + pad


def _clamped(ax, x, y, name_x: str, name_y: str):
    """Set the axes to `view_limits` of (x, y) and draw the points beyond them on the edge they passed, as
    open triangles pointing out; returns how many and a note on how far they go."""
    import numpy as np

    x, y = np.asarray(x, np.float64), np.asarray(y, np.float64)
    (x0, x1), (y0, y1) = view_limits(x), view_limits(y)
    ax.set_xlim(x0, x1)
    ax.set_ylim(y0, y1)
    out = (x < x0) | (x > x1) | (y < y0) | (y > y1)
    if not out.any():
        return 0, ""
    cx, cy = np.clip(x[out], x0, x1), np.clip(y[out], y0, y1)
    markers = np.where(y[out] > y1, "^", np.where(y[out] < y0, "v", np.where(x[out] > x1, ">", "<")))
    for mk in sorted(set(markers.tolist())):
        on = markers == mk
        ax.scatter(cx[on], cy[on], marker=mk, s=40, facecolors="none", edgecolors="0.3", clip_on=False, zorder=4)
    far = []
    for v, lo, hi, name in ((x[out], x0, x1, name_x), (y[out], y0, y1, name_y)):
        if (v > hi).any():
            far.append(f"{name} up to {v.max():.3g}")
        if (v < lo).any():
            far.append(f"{name} down to {v.min():.3g}")
    return int(out.sum()), ", ".join(far)


def front_figure(fronts: list, names, train, chosen: int, validation=None, *,
                 train_maps: str = "its generation's training map", validation_maps: str = "the validation maps"):
    """Multi-objective runs, a row per pair of objectives: on the left every generation's non-dominated points
    (rows [generation, values...], each scored on `train_maps`), coloured by generation, the final front
    ringed; on the right, with `validation` (the final front re-flown there), the final front on
    `validation_maps` with the chosen tree starred (without, it is starred on the left). Each panel has one
    scale, and a far outlier is drawn on the edge instead of squashing the rest."""
    import itertools

    import numpy as np
    from matplotlib.lines import Line2D

    rows = np.asarray(fronts, np.float64).reshape(-1, 1 + len(names))
    train = np.asarray(train, np.float64)
    judged = train if validation is None else np.asarray(validation, np.float64)
    pairs = list(itertools.combinations(range(len(names)), 2))
    cols = 1 if validation is None else 2
    fig, axes = plt.subplots(len(pairs), cols, figsize=(5.4 * cols + 0.8, 4.3 * len(pairs) + 1.0), squeeze=False)
    last = max(1.0, rows[:, 0].max()) if len(rows) else 1.0
    beyond = 0
    for row, (a, b) in zip(axes, pairs):
        ax = row[0]
        points = ax.scatter(rows[:, 1 + a], rows[:, 1 + b], c=rows[:, 0], cmap="viridis", vmin=0, vmax=last,
                            s=14, alpha=0.75, linewidths=0, zorder=2)
        ax.scatter(train[:, a], train[:, b], s=70, facecolors="none", edgecolors="black", lw=1.2, zorder=6)
        n, far = _clamped(ax, np.concatenate([rows[:, 1 + a], train[:, a]]),
                          np.concatenate([rows[:, 1 + b], train[:, b]]), names[a], names[b])
        beyond += n
        ax.set_title(f"training: each generation's front, on {train_maps}" + (f"\n{n} beyond the view ({far})"
                                                                              if n else ""), fontsize=9)
        fig.colorbar(points, ax=ax, label="generation", fraction=0.05, pad=0.03)
        target = ax
        if validation is not None:
            target = row[1]
            target.scatter(judged[:, a], judged[:, b], s=70, facecolors="none", edgecolors="black", lw=1.2,
                           zorder=6)
            n, far = _clamped(target, judged[:, a], judged[:, b], names[a], names[b])
            beyond += n
            target.set_title(f"validation: the final front on {validation_maps}"
                             + (f"\n{n} beyond the view ({far})" if n else ""), fontsize=9)
        # the star under its ring (zorder 5 < 6), small enough that the ring shows around it
        target.scatter([judged[chosen, a]], [judged[chosen, b]], s=150, marker="*", color="#d62728",
                       edgecolors="black", lw=0.6, zorder=5)
        for ax in row:
            ax.set_xlabel(names[a])
            ax.set_ylabel(names[b])
            ax.grid(alpha=0.3)
    key = [Line2D([], [], ls="none", marker="o", ms=5, color="tab:green", alpha=0.75,
                  label="a generation's non-dominated tree (colour: generation)"),
           Line2D([], [], ls="none", marker="o", ms=9, mfc="none", mec="black", label="the final front"),
           Line2D([], [], ls="none", marker="*", ms=13, color="#d62728", mec="black", label="chosen (best.bt)")]
    if beyond:
        key.append(Line2D([], [], ls="none", marker="^", ms=7, mfc="none", mec="0.3",
                          label="beyond the view, drawn on its edge"))
    fig.legend(handles=key, loc="lower center", ncol=2, fontsize=8, frameon=False)
    fig.suptitle("non-dominated trees: training and validation" if validation is not None else
                 "non-dominated trees by generation", fontsize=11)
    fig.tight_layout(rect=(0, 0.09 if beyond else 0.07, 1, 1))
    return fig


def flight_figure(log, m=None, origin=None, replay=None, title: str | None = None):
    """A logged flight (gebt.flight) as the thesis's Figs. 14-15: the path (over map `m` when given, take-off at
    `origin`, default the map's start), coloured by time, with its closest approach; with a command `replay`,
    the rows where the tree's command differs from the logged one (red), and both commands over time."""
    if replay is None:
        fig, ax = plt.subplots(figsize=(5.8, 6.0))
    else:
        fig = plt.figure(figsize=(11.5, 6.2))
        grid = fig.add_gridspec(2, 2, width_ratios=(1.0, 1.15))
        ax = fig.add_subplot(grid[:, 0])
        ax_yaw = fig.add_subplot(grid[1, 1])
        ax_speed = fig.add_subplot(grid[0, 1], sharex=ax_yaw)
        ax_speed.tick_params(labelbottom=False)
    if m is not None:
        from ..flight import closest_approach

        draw_map(ax, m)
        x, y, _ = log.in_map_frame(origin if origin is not None else m.start)
        near = closest_approach(m, x, y)
        ax.plot([near["x"]], [near["y"]], "D", color="tab:purple", ms=6, zorder=6,
                label=f"closest {near['distance']:.2f} m")
    else:
        x, y = log.x, log.y
        ax.plot([0.0], [0.0], "o", ms=7, color="tab:green", zorder=5, label="take-off")
        ax.set_aspect("equal")
        ax.set_xlabel("x (m, state estimate)")
        ax.set_ylabel("y (m)")
    points = ax.scatter(x, y, c=log.t, s=2.0, cmap="viridis", zorder=3, linewidths=0)
    fig.colorbar(points, ax=ax, fraction=0.046, pad=0.03, label="t (s)")
    if replay is not None:
        bad = ~replay.agree
        if bad.any():
            ax.plot(x[bad], y[bad], ".", color="tab:red", ms=4, zorder=4,
                    label=f"tree differs ({differing_rows(int(bad.sum()), bad.size)})")
        for a, col, unit in ((ax_speed, 0, "speed (m/s)"), (ax_yaw, 1, "yaw rate (rad/s)")):
            a.plot(log.t, replay.logged[:, col], color="0.2", lw=1.0, label="logged")
            a.plot(log.t, replay.trace.command[:, col], color="tab:orange", lw=1.0, ls="--", label="tree")
            if bad.any():
                a.plot(log.t[bad], replay.logged[bad, col], ".", color="tab:red", ms=3, label="differs")
            a.set_ylabel(unit)
        # one key for both command panels, above them: the commands fill the panels' every corner
        ax_speed.legend(loc="lower center", bbox_to_anchor=(0.5, 1.0), ncol=3, fontsize=8, frameon=False)
        ax_yaw.set_xlabel("t (s)")
    _below(ax, ncol=2)
    # the log's file name, not its path: a long path would run past the figure's edge
    ax.set_title(title or f"{Path(log.source).name}: {log.t[-1]:.1f} s", fontsize=9, loc="left")
    fig.tight_layout()
    return fig


def differing_rows(n: int, total: int) -> str:
    """'28 of 6,000 rows, 0.5%': the share to one decimal, so a few rows never read as 0%."""
    return f"{n:,} of {total:,} rows, {100.0 * n / total:.1f}%"


def objective_space(fitness: dict, collisions: dict, n_resamples: int = 10_000, level: float = 0.95,
                    title: str | None = None):
    """Controllers in objective space: mean fitness per map against mean collisions per map, each with its
    percentile bootstrap CI (gebt.analysis.bootstrap_mean_ci, seed 0). Better is right and down."""
    from ..analysis import bootstrap_mean_ci

    colours = controller_colors(list(fitness))
    fig, ax = plt.subplots(figsize=(6.4, 4.8))
    for name, f in fitness.items():
        c = collisions[name].astype(float)
        fx, cy = float(f.mean()), float(c.mean())
        (flo, fhi), (clo, chi) = (bootstrap_mean_ci(f, n_resamples, 0, level),
                                  bootstrap_mean_ci(c, n_resamples, 0, level))
        ax.errorbar(fx, cy, xerr=[[fx - flo], [fhi - fx]], yerr=[[cy - clo], [chi - cy]], fmt="o", ms=7,
                    capsize=4, color=colours[name], label=name)
    ax.set_xlabel("mean fitness per map")
    ax.set_ylabel("mean collisions per map")
    ax.grid(alpha=0.3)
    ax.set_title(title or f"objective space ({100 * level:g}% bootstrap CIs; better: right and down)", fontsize=10)
    _comparison_key(fig, ax, loc="upper center", bbox_to_anchor=(0.5, -0.14), ncol=3, fontsize=8, frameon=False)
    return fig


# A robustness panel's title (what the parameter is) and what its x axis reads: the parameter's name as a sweep
# file spells it and its unit (gebt.sim.perturb's; a dimensionless one says what its number is).
PERTURBATION_TITLES = {
    "command_latency": "command latency", "sensing_latency": "sensing latency", "ranger_bias": "ranger bias",
    "ranger_scale_error": "ranger scale error", "ranger_dropout": "ranger dropout", "yaw_gain": "yaw gain",
    "speed_gain": "speed gain", "k_v": "speed response constant", "k_r": "yaw-rate response constant",
    "position_drift": "position drift",
}
DIMENSIONLESS_UNITS = {"ranger_scale_error": "fraction of the range", "ranger_dropout": "probability per reading",
                       "yaw_gain": "x commanded", "speed_gain": "x commanded"}


def perturbation_axis_label(name: str) -> str:
    """`k_v (1/s)`, `ranger_dropout (probability per reading)`: what a sweep's x axis reads."""
    from ..sim.perturb import BY_NAME

    return f"{name} ({BY_NAME[name].unit or DIMENSIONLESS_UNITS[name]})"


def robustness_figure(summary: dict, metric: str = "fitness_kept"):
    """`gebt robustness`: one panel per perturbation swept (and the combined one, against its scale), `metric`
    (fitness_kept or mean_collisions) against the perturbation's size, one line per controller."""
    import math

    from matplotlib.ticker import MaxNLocator

    controllers = summary["controllers"]
    names = list(controllers)
    first = controllers[names[0]]
    panels = [k for k, v in first.items() if isinstance(v, list)]
    cols = min(4, len(panels))
    rows = math.ceil(len(panels) / cols)
    fig, axes = plt.subplots(rows, cols, figsize=(3.2 * cols, 2.9 * rows + 0.6), squeeze=False)
    colors = controller_colors(names)
    combined = (summary["sweep"].get("combined") or {}).get("name", "combined")
    for ax, panel in zip(axes.flat, panels):
        for i, name in enumerate(names):  # tab10 repeats after ten controllers: then dashed lines
            points = controllers[name][panel]
            ys = [p[metric] for p in points]
            ax.plot([p["size"] for p in points], [math.nan if y is None else y for y in ys], "o-" if i < 10 else
                    "o--", ms=3, color=colors[name], label=name)
        if metric == "fitness_kept":
            ax.axhline(1.0, color="0.6", lw=0.8, ls="--")
            ax.axhline(0.8, color="0.8", lw=0.8, ls=":")
        if panel == "combined":
            ax.set_title(f"{combined}: all at once", fontsize=9)
            ax.set_xlabel(f"scale (0 nominal, 1 the {combined} ranges)", fontsize=8)
        else:
            ax.set_title(PERTURBATION_TITLES.get(panel, panel.replace("_", " ")), fontsize=9)
            ax.set_xlabel(perturbation_axis_label(panel), fontsize=8)
        ax.tick_params(labelsize=7)
        ax.xaxis.set_major_locator(MaxNLocator(5))
    for ax in list(axes.flat)[len(panels):]:
        ax.axis("off")
    label = {"fitness_kept": "fitness kept (perturbed / nominal)", "mean_collisions": "collisions per episode"}
    fig.supylabel(label.get(metric, metric), fontsize=9)
    handles, labels = axes.flat[0].get_legend_handles_labels()
    fig.legend(handles, labels, loc="lower center", ncol=min(6, len(names)), fontsize=8, frameon=False)
    fig.tight_layout(rect=(0, 0.06, 1, 1))
    return fig
