"""`gebt replay`: one self-contained, offline HTML page that replays several controllers' flights on one map.

Each controller gets a panel: the map and its path (SVG) with the drone at the slider's tick, a readout of
the sensor vector it saw and the command it chose at that tick, and for a tree its diagram with every node
coloured by its result at that tick (Groot2's live-view colours: green success, red failure, grey not
ticked) and the branch to the action in force outlined; for SGBA its state. One time slider and a play
button drive every panel. Everything (data, script, style) is inline: no server, no CDN, no network.

The per-tick data come from `fly(..., trace=True)`: trees are traced by re-ticking (gebt.trace, checked
against the kernel's commands), SGBA records its state in the kernel.
"""

from __future__ import annotations

import html
import json
from pathlib import Path

import numpy as np

from . import trees as T
from .errors import GebtError

SCALE = 70.0  # px per m on the map
PAD = 12.0  # px around the room
ROW_H, COL_GAP, CHAR_W = 22, 26, 6.6  # the tree diagram: px per row, between columns, per label character


def _hex(rgba) -> str:
    return "#" + "".join(f"{round(255 * c):02x}" for c in rgba[:3])


def _map_svg(m, colour: str, hits) -> str:
    """The room (walls, obstacles, start) in px, y up, a cross at each collision ((X, Y, tick) in px; the
    script shows those up to the slider's tick); the script draws the path and moves the drone."""
    def px(x, y):
        return PAD + x * SCALE, PAD + (m.height - y) * SCALE

    parts = []
    for x0, y0, x1, y1 in m.segments.tolist():
        (a, b), (c, d) = px(x0, y0), px(x1, y1)
        parts.append(f'<line x1="{a:.1f}" y1="{b:.1f}" x2="{c:.1f}" y2="{d:.1f}" class="wall"/>')
    for cx, cy, r in m.circles.tolist():
        a, b = px(cx, cy)
        parts.append(f'<circle cx="{a:.1f}" cy="{b:.1f}" r="{r * SCALE:.1f}" class="obstacle"/>')
    sx, sy = px(*m.start[:2])
    parts.append(f'<circle cx="{sx:.1f}" cy="{sy:.1f}" r="4" class="start"/>')
    w, h = 2 * PAD + m.width * SCALE, 2 * PAD + m.height * SCALE
    drone = ('<g class="drone"><circle r="5" fill="{c}"/><line x1="0" y1="0" x2="14" y2="0" stroke="{c}" '
             'stroke-width="2.5"/></g>').format(c=colour)
    return (f'<svg class="map" viewBox="0 0 {w:.0f} {h:.0f}" width="{w:.0f}" height="{h:.0f}">'
            + "".join(parts)
            + f'<polyline class="path-all" stroke="{colour}"/><polyline class="path-done" stroke="{colour}"/>'
            + "".join(f'<path class="hit" data-tick="{k}" d="M{X - 5:.1f},{Y - 5:.1f}l10,10m0,-10l-10,10"/>'
                      for X, Y, k in hits)
            + drone + "</svg>")


def _tree_svg(tree, sensors) -> str:
    """The tree laid out as `gebt show` draws it (gebt.plots.tree_layout), one <g class="node"> per node."""
    from .plots import tree_layout

    nodes, rows, children = tree_layout(tree)
    labels = [T.describe(node, sensors) for node, _ in nodes]
    depth_w: dict[int, float] = {}
    for (_, d), text in zip(nodes, labels):
        depth_w[d] = max(depth_w.get(d, 0.0), len(text) * CHAR_W + 12)
    x0 = [0.0]
    for d in range(1, max(depth_w) + 1):
        x0.append(x0[-1] + depth_w[d - 1] + COL_GAP)
    y = [8 + r * ROW_H for r in rows]
    edges, boxes = [], []
    for i, kids in enumerate(children):
        d = nodes[i][1]
        for c in kids:
            xm = x0[d] + depth_w[d] + COL_GAP / 2
            edges.append(f'<polyline class="edge" points="{x0[d] + len(labels[i]) * CHAR_W + 12:.1f},{y[i] + 8} '
                         f'{xm:.1f},{y[i] + 8} {xm:.1f},{y[c] + 8} {x0[d + 1]:.1f},{y[c] + 8}"/>')
    for i, ((node, d), text) in enumerate(zip(nodes, labels)):
        kind = type(node).__name__.lower()
        boxes.append(f'<g class="node {kind}" data-i="{i}"><rect x="{x0[d]:.1f}" y="{y[i]:.1f}" '
                     f'width="{len(text) * CHAR_W + 12:.1f}" height="16" rx="4"/><text x="{x0[d] + 6:.1f}" '
                     f'y="{y[i] + 12:.1f}">{html.escape(text)}</text></g>')
    w = x0[-1] + depth_w[max(depth_w)] + 4
    h = 16 + max(rows, default=0) * ROW_H + 8
    return (f'<svg class="tree" viewBox="0 0 {w:.0f} {h:.0f}" width="{w:.0f}" height="{h:.0f}">'
            + "".join(edges) + "".join(boxes) + "</svg>")


def _round(a, nd: int) -> list:
    return [round(v, nd) for v in np.asarray(a, np.float64).tolist()]


def _panel_data(name: str, episode, m, sensors) -> dict:
    """What the page's script needs of one flight, per tick."""
    from .trace import episode_sensor_rows

    x, y = episode["x"], episode["y"]
    X, Y = PAD + x * SCALE, PAD + (m.height - y) * SCALE
    step = np.hypot(np.diff(X), np.diff(Y))
    readings = episode_sensor_rows(episode, episode.settings["task"])
    data = {
        "name": name,
        "X": _round(X, 1), "Y": _round(Y, 1), "cum": _round(np.concatenate(([0.0], np.cumsum(step))), 1),
        "psi": _round(episode["psi"], 3),
        "sensors": {s: _round(readings[:, j], 3) for j, s in enumerate(sensors.names)},
        "back": _round(episode["back_noisy"], 3),
        "cmd": {c: _round(episode[f"cmd_{c}"], 3) for c in "uvr"},
        "fitness": _round(episode["fitness"], 3),
        "hits": np.flatnonzero(episode["collision"] > 0).tolist(),
        "label": None, "names": [], "status": None, "parent": None,
    }
    traced = next(iter(episode.labels), None)
    if traced is not None:
        data["label"] = episode[traced].astype(int).tolist()
        data["names"] = list(episode.labels[traced])
        data["labelKind"] = traced
    if episode.trace is not None:
        tr = episode.trace
        letters = np.array(list("-SF"))
        data["status"] = ["".join(row) for row in letters[tr.status]]
        data["writer"] = tr.writer.tolist()
        parent, open_ = [], []
        for i, (_, d) in enumerate(T.walk(tr.tree)):
            del open_[d:]
            parent.append(open_[-1] if open_ else -1)
            open_.append(i)
        data["parent"] = parent
    return data


_STYLE = """body{font-family:system-ui,sans-serif;margin:1em;color:#222}h1{font-size:1.3em;margin:.2em 0}
#controls{position:sticky;top:0;background:#fff;padding:.5em 0;z-index:2;display:flex;gap:.8em;align-items:center}
#tick{flex:1;max-width:900px}#time{font-family:monospace;min-width:9em}
#panels{display:flex;flex-wrap:wrap;gap:1.2em;align-items:flex-start}
.panel{border:1px solid #ccc;border-radius:6px;padding:.6em;max-width:100%}.panel h2{font-size:1.05em;margin:0 0 .4em}
.wall{stroke:#262626;stroke-width:3;stroke-linecap:round}.obstacle{fill:#8c8c8c;stroke:#262626;stroke-width:1.5}
.start{fill:#2ca02c}.path-all,.path-done{fill:none;stroke-linejoin:round}.path-all{stroke-width:1;opacity:.25}
.path-done{stroke-width:1.8}.hit{stroke:#d62728;stroke-width:2.5}
table.readout{border-collapse:collapse;font-size:.85em;margin:.4em 0}.readout td{padding:.1em .5em;
border-bottom:1px solid #eee}.readout td:last-child{font-family:monospace;text-align:right}
.cols{display:flex;flex-wrap:wrap;gap:.8em;align-items:flex-start}
.treebox{overflow:auto;max-height:640px;max-width:760px}
.tree text{font:11px monospace;pointer-events:none}.edge{fill:none;stroke:#999;stroke-width:1}
.node rect{fill:#eee;stroke:#bbb;stroke-width:1}.node.s-S rect{fill:#b7e1b0;stroke:#3a8f31}
.node.s-F rect{fill:#f4b6b0;stroke:#c0392b}.node.active rect{stroke:#e67e00;stroke-width:3}"""

_SCRIPT = r"""
(function () {
  "use strict";
  const D = JSON.parse(document.getElementById("replay-data").textContent);
  const slider = document.getElementById("tick");
  const play = document.getElementById("play");
  const speed = document.getElementById("speed");
  const time = document.getElementById("time");
  slider.max = String(D.n - 1);
  const panels = D.panels.map(function (p, i) {
    const el = document.querySelector('.panel[data-index="' + i + '"]');
    const pts = p.X.map(function (x, k) { return x + "," + p.Y[k]; }).join(" ");
    el.querySelector(".path-all").setAttribute("points", pts);
    el.querySelector(".path-done").setAttribute("points", pts);
    const cells = {};
    el.querySelectorAll("[data-field]").forEach(function (c) { cells[c.dataset.field] = c; });
    const nodes = Array.prototype.slice.call(el.querySelectorAll(".node"));
    return {p: p, el: el, cells: cells, nodes: nodes, drone: el.querySelector(".drone"),
            done: el.querySelector(".path-done"), hitEls: Array.prototype.slice.call(el.querySelectorAll(".hit")),
            total: p.cum[p.cum.length - 1] + 1};
  });
  function fmt(v, d) { return (v >= 0 ? "\u2007" : "") + v.toFixed(d); }
  function show(k) {
    time.textContent = "t = " + (k * D.dt).toFixed(2) + " s";
    panels.forEach(function (q) {
      const p = q.p;
      const deg = -p.psi[k] * 180 / Math.PI;
      q.drone.setAttribute("transform", "translate(" + p.X[k] + "," + p.Y[k] + ") rotate(" + deg.toFixed(2) + ")");
      q.done.style.strokeDasharray = p.cum[k] + " " + q.total;
      q.hitEls.forEach(function (h) { h.style.display = +h.dataset.tick <= k ? "" : "none"; });
      Object.keys(p.sensors).forEach(function (s) { q.cells[s].textContent = fmt(p.sensors[s][k], 3); });
      q.cells.back.textContent = fmt(p.back[k], 3);
      q.cells.speed.textContent = fmt(p.cmd.u[k], 3) + " m/s";
      q.cells.side.textContent = fmt(p.cmd.v[k], 3) + " m/s";
      q.cells.yaw.textContent = fmt(p.cmd.r[k], 3) + " rad/s";
      q.cells.fitness.textContent = fmt(p.fitness[k], 3);
      let n = 0;
      while (n < p.hits.length && p.hits[n] <= k) n++;
      q.cells.collisions.textContent = String(n);
      if (p.label) q.cells.label.textContent = p.names[p.label[k]];
      if (p.status) {
        const st = p.status[k];
        const active = {};
        for (let i = p.writer[k]; i >= 0; i = p.parent[i]) active[i] = true;
        q.nodes.forEach(function (g, i) {
          g.classList.remove("s-S", "s-F", "s--", "active");
          g.classList.add("s-" + st[i]);
          if (active[i]) g.classList.add("active");
        });
      }
    });
  }
  let timer = null;
  function stop() { if (timer !== null) { clearInterval(timer); timer = null; } play.textContent = "\u25B6 play"; }
  play.addEventListener("click", function () {
    if (timer !== null) { stop(); return; }
    if (+slider.value >= D.n - 1) slider.value = "0";
    play.textContent = "\u275A\u275A pause";
    timer = setInterval(function () {
      const k = Math.min(D.n - 1, +slider.value + (+speed.value));
      slider.value = String(k);
      show(k);
      if (k >= D.n - 1) stop();
    }, 1000 * D.dt);
  });
  slider.addEventListener("input", function () { show(+slider.value); });
  show(0);
})();
"""


def _readout(sensors, label_kind: str | None) -> str:
    rows = [(s, s if s.endswith("_direction") else f"{s} (m)") for s in sensors.names]  # the directions are +-1
    rows += [("back", "back (m)"), ("speed", "command: speed"), ("side", "command: sideways"),
             ("yaw", "command: yaw rate")]
    if label_kind:
        rows.append(("label", "action in force" if label_kind == "action" else label_kind))
    rows += [("fitness", "fitness so far"), ("collisions", "collisions so far")]
    return ('<table class="readout">' + "".join(f'<tr><td>{html.escape(text)}</td><td data-field="{field}"></td>'
                                               f"</tr>" for field, text in rows) + "</table>")


def replay_html(controllers, map=0, *, task=None, duration=None, dt=0.05, sensor_noise=0.02,
                noise_seed=0, names=None, start=None, **model) -> str:
    """The page replaying each controller (specs as `gebt.comparison` takes them) on `map` (a Map or a seed of
    the task's generator), all with the same start and noise; `model`: the crash model and sensor period, as
    `fly` takes them; `start`: the start placement of a map given by seed (as `gebt.compare` infers it)."""
    from .comparison import _specs, _unique_names
    from .controllers import BTController
    from .plots import _map_title, controller_colors
    from .simulation import fly, resolve_maps
    from .tasks import get_task

    from .tasks import infer_task

    task_name, specs = _specs(controllers, infer_task(task, controllers, [map]))
    task = get_task(task_name)
    names = list(names) if names else _unique_names([s.name for s in specs])
    from .tasks import infer_start

    (m,) = resolve_maps([map], task, infer_start(task.name, start, controllers))
    colours = controller_colors(names)
    panels, blocks = [], []
    for i, (name, spec) in enumerate(zip(names, specs)):
        c = spec.controller
        traced = isinstance(c, BTController) or c.state_names is not None
        ep = fly(c, m, task=task, duration=duration, dt=dt, sensor_noise=sensor_noise, noise_seed=noise_seed,
                 trace=traced, **model)
        data = _panel_data(name, ep, m, task.sensors)
        hits = [(data["X"][k], data["Y"][k], k) for k in data["hits"]]
        panels.append(data)
        mt = ep.metrics
        lap = "no lap" if mt["lap_time"] is None else f"lap {mt['lap_time']:.1f} s"
        how = f"coverage {mt['coverage']:.0%}, {lap}"
        if task.name == "navigation":
            from .tasks.navigation import outcome

            how = outcome(mt)
        tree = ""
        if ep.trace is not None:
            tree = f'<div class="treebox">{_tree_svg(ep.trace.tree, task.sensors)}</div>'
        blocks.append(
            f'<div class="panel" data-index="{i}" data-name="{html.escape(name)}"><h2 style="color:'
            f'{_hex(colours[name])}">{html.escape(name)}</h2><div class="summary">fitness {mt["fitness"]:.2f}, '
            f'{mt["collisions"]} collisions, {how}</div>'
            f'<div class="cols"><div>{_map_svg(m, _hex(colours[name]), hits)}'
            f'{_readout(task.sensors, data.get("labelKind"))}</div>{tree}</div></div>')
    n = len(panels[0]["X"])
    settings = ep.settings
    payload = json.dumps({"n": n, "dt": settings["dt"], "panels": panels}, separators=(",", ":"),
                         allow_nan=False).replace("</", "<\\/")
    title = f"gebt replay: {', '.join(names)} on {_map_title(m)}"
    head = (f"<h1>{html.escape(title)}</h1><p>{settings['duration']:g} s at {1 / settings['dt']:g} Hz, sensor "
            f"noise {settings['sensor_noise']:g} m (noise seed {settings['noise_seed']}). Readings are the noisy "
            f"ones the controller saw; tree nodes: green success, red failure, grey not ticked this tick, "
            f"outlined: the branch to the action whose command is in force.</p>")
    controls = ('<div id="controls"><button id="play" type="button">\u25B6 play</button><label>speed '
                '<select id="speed"><option value="1">1x</option><option value="5" selected>5x</option>'
                '<option value="20">20x</option></select></label>'
                f'<input id="tick" type="range" min="0" max="{n - 1}" step="1" value="0" aria-label="tick">'
                '<span id="time"></span></div>')
    return ("<!DOCTYPE html>\n<html lang=\"en\"><head><meta charset=\"utf-8\">"
            f"<title>{html.escape(title)}</title><style>{_STYLE}</style></head><body>\n{head}{controls}"
            f'<div id="panels">{"".join(blocks)}</div>\n'
            f'<script type="application/json" id="replay-data">{payload}</script>\n<script>{_SCRIPT}</script>\n'
            "</body></html>\n")


def write_replay(controllers, output, map=0, **options) -> Path:
    """Build the replay page and write it atomically to `output` (.html)."""
    from .fileio import write_text

    if Path(output).suffix.lower() not in (".html", ".htm"):
        raise GebtError(f"{output}: the replay is one HTML file; name it .html")
    return write_text(output, replay_html(controllers, map, **options))
