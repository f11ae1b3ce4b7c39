"""`gebt replay`: one self-contained, offline HTML page that replays several controllers' flights on one map.

Each controller gets a panel: the map and its path (SVG) with the drone at the slider's tick, a readout of
the sensor vector it saw and the command it chose at that tick, and for a tree its diagram with every node
coloured by its result at that tick (Groot2's live-view colours: green success, red failure, grey not
ticked) and the branch to the action in force outlined; for SGBA its state. One time slider and a play
button drive every panel. Everything (data, script, style) is inline: no server, no CDN, no network.

The per-tick data come from `fly(..., trace=True)`: trees are traced by re-ticking (gebt.sim.trace, checked
against the kernel's commands), SGBA records its state in the kernel.
"""

from __future__ import annotations

import html
import json
from pathlib import Path

import numpy as np

from .. import trees
from ..errors import GebtError

SCALE = 70.0  # px per m on the map (in the SVG's own units; the page scales the SVG to fit its panel)
MAP_PX = 560.0  # px: a larger map is drawn at fewer px per m, so markers keep their size against it
PAD = 12.0  # px around the room
ROW_H, COL_GAP, CHAR_W = 22, 26, 6.6  # the tree diagram: px per row, between columns, per label character


def map_scale(m) -> float:
    """px per m of `m`'s SVG: SCALE, or less for a map larger than MAP_PX (a nine-room arena)."""
    return min(SCALE, MAP_PX / max(m.width, m.height))


def _hex(rgba) -> str:
    return "#" + "".join(f"{round(255 * c):02x}" for c in rgba[:3])


def _star(r: float) -> str:
    import math

    pts = []
    for i in range(10):
        a = math.pi / 2 + i * math.pi / 5
        rr = r if i % 2 == 0 else 0.42 * r
        pts.append(f"{rr * math.cos(a):.1f},{-rr * math.sin(a):.1f}")
    return " ".join(pts)


def _map_svg(m, colour: str, timed) -> str:
    """The room (walls, obstacles) in px, y up, what its task marks on it (`Task.svg_arena`: navigation's room
    numbers, doorways (green dashes), the 0.3 m "at the start" circle and the beacon, a red star) and the start
    (a white triangle along its heading). `timed`: (X, Y, tick, kind) marks the script shows from their tick
    on, a cross at each collision and a gold diamond where the task's goal was reached (navigation: the start
    found). The script draws the path and moves the drone."""
    import math

    from ..tasks import get_task

    scale = map_scale(m)

    def px(x, y):
        return PAD + x * scale, PAD + (m.height - y) * scale

    under, over = get_task(m.task).svg_arena(m, px, scale)
    parts = list(under)
    for x0, y0, x1, y1 in m.segments.tolist():
        (a, b), (c, d) = px(x0, y0), px(x1, y1)
        parts.append(f'<line x1="{a:.1f}" y1="{b:.1f}" x2="{c:.1f}" y2="{d:.1f}" class="wall"/>')
    for cx, cy, r in m.circles.tolist():
        a, b = px(cx, cy)
        parts.append(f'<circle cx="{a:.1f}" cy="{b:.1f}" r="{r * scale:.1f}" class="obstacle"/>')
    parts += over
    sx, sy = px(*m.start[:2])
    heading = -math.degrees(m.start[2])  # SVG's y points down: a turn to the left is negative
    parts.append(f'<polygon class="start" transform="translate({sx:.1f},{sy:.1f}) rotate({heading:.1f})" '
                 'points="9,0 -6,6 -6,-6"/>')
    w, h = 2 * PAD + m.width * scale, 2 * PAD + m.height * scale
    drone = ('<g class="drone"><circle r="5" fill="{c}"/><line x1="0" y1="0" x2="14" y2="0" stroke="{c}" '
             'stroke-width="2.5"/></g>').format(c=colour)
    marks = []
    for X, Y, k, kind in timed:
        if kind == "hit":
            marks.append(f'<path class="hit" data-tick="{k}" d="M{X - 5:.1f},{Y - 5:.1f}l10,10m0,-10l-10,10"/>')
        else:
            marks.append(f'<path class="found" data-tick="{k}" d="M{X:.1f},{Y - 11:.1f}l9,11l-9,11l-9,-11z"/>')
    return (f'<svg class="map" viewBox="0 0 {w:.0f} {h:.0f}" preserveAspectRatio="xMidYMid meet" '
            f'aria-label="map">' + "".join(parts)
            + f'<polyline class="path-all" stroke="{colour}"/><polyline class="path-done" stroke="{colour}"/>'
            + "".join(marks) + drone + "</svg>")


def _tree_svg(tree, sensors) -> str:
    """The tree laid out as `gebt show` draws it (gebt.views.plots.tree_layout), one <g class="node"> per node."""
    from .plots import tree_layout

    nodes, rows, children = tree_layout(tree)
    labels = [trees.describe(node, sensors) for node, _ in nodes]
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
    from ..tasks import get_task
    from ..sim.trace import episode_sensor_rows

    x, y = episode["x"], episode["y"]
    scale = map_scale(m)
    X, Y = PAD + x * scale, PAD + (m.height - y) * scale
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
        "label": None, "names": [], "status": None, "parent": None, "found": None,
    }
    task = get_task(episode.settings["task"])
    data["task"] = task.replay_data(episode, m)  # navigation: the beacon's RSSI, how far from the start, the room
    found = task.found_time(episode.metrics)
    if found is not None:
        data["found"] = min(int(round(found / episode.settings["dt"])), len(x) - 1)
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
        for i, (_, d) in enumerate(trees.walk(tr.tree)):
            del open_[d:]
            parent.append(open_[-1] if open_ else -1)
            open_.append(i)
        data["parent"] = parent
    return data


_STYLE = """html,body{margin:0}body{font-family:system-ui,sans-serif;padding:.6em 1em;color:#222}h1{font-size:1.25em;margin:.1em 0}
p.about{margin:.3em 0;font-size:.9em;max-width:110em}
#controls{position:sticky;top:0;background:#fff;padding:.4em 0 .2em;z-index:2;display:flex;gap:.8em;align-items:flex-start}
#timeline{flex:1;max-width:1000px;position:relative}#tick{width:100%;margin:0}
#marks{position:relative;height:1.5em;font-size:.75em}
.mark{position:absolute;top:0;transform:translateX(-50%);border:0;background:none;padding:0 .2em;cursor:pointer;
white-space:nowrap;font:inherit;color:#555}.mark::before{content:"\\25B2 "}
#time{font-family:monospace;min-width:9em}
#panels{display:grid;grid-template-columns:repeat(auto-fit,minmax(min(100%,400px),1fr));gap:1em;align-items:start}
.panel{border:1px solid #ccc;border-radius:6px;padding:.5em;min-width:0}.panel h2{font-size:1.05em;margin:0 0 .2em}
.summary{font-size:.9em}
.cols{display:flex;flex-wrap:wrap;gap:.8em;align-items:flex-start;margin-top:.3em}
.mapbox{flex:1 1 300px;min-width:0;max-width:MAP_MAX}svg.map{display:block;width:100%;height:auto}
.wall{stroke:#262626;stroke-width:3;stroke-linecap:round}.obstacle{fill:#8c8c8c;stroke:#262626;stroke-width:1.5}
.doorway{stroke:#2ca02c;stroke-width:2;stroke-dasharray:3 3}.room{fill:#aaa;font:bold 20px sans-serif;
text-anchor:middle;dominant-baseline:central}.home{fill:none;stroke:#d62728;stroke-width:1.2;stroke-dasharray:2 2}
.beacon{fill:none;stroke:#d62728;stroke-width:1.5}.start{fill:#fff;stroke:#000;stroke-width:1.8}
.found{fill:gold;stroke:#000;stroke-width:1.5}
.path-all,.path-done{fill:none;stroke-linejoin:round}.path-all{stroke-width:1;opacity:.25}
.path-done{stroke-width:1.8}.hit{stroke:#d62728;stroke-width:2.5}
table.readout{border-collapse:collapse;font-size:.82em;flex:0 0 20.5em;width:20.5em;table-layout:fixed}
.readout td{padding:.05em .5em;border-bottom:1px solid #eee;overflow-wrap:anywhere}.readout td:first-child{width:11em}
.readout td:last-child{font-family:monospace;text-align:right}
.treebox{flex:1 1 100%;overflow:auto;max-height:560px}
.tree text{font:11px monospace;pointer-events:none}.edge{fill:none;stroke:#999;stroke-width:1}
.node rect{fill:#eee;stroke:#bbb;stroke-width:1}.node.s-S rect{fill:#b7e1b0;stroke:#3a8f31}
.node.s-F rect{fill:#f4b6b0;stroke:#c0392b}.node.active rect{stroke:#e67e00;stroke-width:3}"""

# a map at most this wide: alone, as high as the window less the header, so a square map fits the first
# screen; embedded in the report (whose iframe grows to the page, so the window's height means nothing) fixed
MAP_MAX = {False: "calc(100vh - 250px)", True: "560px"}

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
            done: el.querySelector(".path-done"),
            timed: Array.prototype.slice.call(el.querySelectorAll(".map [data-tick]")),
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
      q.timed.forEach(function (h) { h.style.display = +h.dataset.tick <= k ? "" : "none"; });
      Object.keys(p.sensors).forEach(function (s) { q.cells[s].textContent = fmt(p.sensors[s][k], 3); });
      q.cells.back.textContent = fmt(p.back[k], 3);
      q.cells.speed.textContent = fmt(p.cmd.u[k], 3) + " m/s";
      q.cells.side.textContent = fmt(p.cmd.v[k], 3) + " m/s";
      q.cells.yaw.textContent = fmt(p.cmd.r[k], 3) + " rad/s";
      q.cells.fitness.textContent = fmt(p.fitness[k], 3);
      let n = 0;
      while (n < p.hits.length && p.hits[n] <= k) n++;
      q.cells.collisions.textContent = String(n);
      p.task.forEach(function (f) {  // the task's own readings (Task.replay_data)
        q.cells[f.field].textContent = f.values[k].toFixed(f.digits) + f.unit;
      });
      if (q.cells.phase) q.cells.phase.textContent = D.phases[k >= D.half ? 1 : 0];
      if (q.cells.found) q.cells.found.textContent = p.found === null ? "no" :
        (k >= p.found ? "at t = " + (p.found * D.dt).toFixed(2) + " s" : "not yet");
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
  function go(k) { slider.value = String(k); show(k); }
  let timer = null;
  function stop() { if (timer !== null) { clearInterval(timer); timer = null; } play.textContent = "\u25B6 play"; }
  play.addEventListener("click", function () {
    if (timer !== null) { stop(); return; }
    if (+slider.value >= D.n - 1) slider.value = "0";
    play.textContent = "\u275A\u275A pause";
    timer = setInterval(function () {
      const k = Math.min(D.n - 1, +slider.value + (+speed.value));
      go(k);
      if (k >= D.n - 1) stop();
    }, 1000 * D.dt);
  });
  slider.addEventListener("input", function () { show(+slider.value); });
  document.querySelectorAll(".mark").forEach(function (b) {
    b.addEventListener("click", function () { stop(); go(+b.dataset.tick); });
  });
  // embedded (the report's iframe): tell the page how tall this one is, so it shows it whole
  function tellHeight() {
    if (window.parent !== window) {
      window.parent.postMessage({gebtReplayHeight: Math.ceil(document.documentElement.getBoundingClientRect().height)}, "*");
    }
  }
  if (window.ResizeObserver) new ResizeObserver(tellHeight).observe(document.body);
  window.addEventListener("load", tellHeight);
  window.addEventListener("resize", tellHeight);
  tellHeight();
  show(0);
})();
"""


def _readout(sensors, label_kind: str | None, task) -> str:
    rows = [(s, s if s.endswith("_direction") else f"{s} (m)") for s in sensors.names]  # the directions are +-1
    rows += [("back", "back (m)")]
    rows += list(task.replay_rows)  # navigation: the beacon's RSSI, the phase, the start, the room
    rows += [("speed", "command: speed"), ("side", "command: sideways"), ("yaw", "command: yaw rate")]
    if label_kind:
        rows.append(("label", "action in force" if label_kind == "action" else label_kind))
    rows += [("fitness", "fitness so far"), ("collisions", "collisions so far")]
    return ('<table class="readout">' + "".join(f'<tr><td>{html.escape(text)}</td><td data-field="{field}"></td>'
                                               f"</tr>" for field, text in rows) + "</table>")


def _mark(tick: int, n: int, text: str, css: str, colour: str = "") -> str:
    """A button under the slider at `tick` (the slider's thumb is 16 px wide: its centre runs 8 px in from
    each end) that jumps there."""
    where = f"calc(8px + (100% - 16px) * {tick / max(n - 1, 1):.5f})"
    style = f"left:{where}" + (f";color:{colour}" if colour else "")
    return f'<button type="button" class="mark {css}" data-tick="{tick}" style="{style}">{html.escape(text)}</button>'


def replay_html(controllers, map=0, *, task=None, duration=None, dt=0.05, sensor_noise=0.02,
                noise_seed=0, names=None, embedded: bool = False, start=None, **model) -> str:
    """The page replaying each controller (specs as `gebt.comparison` takes them) on `map` (a Map or a seed of
    the task's generator), all with the same start and noise; `model`: the crash model and sensor period, as
    `fly` takes them; `start`: the start placement of a map given by seed (as `gebt.compare` infers it).
    `embedded`: for the report's iframe (maps sized for its width, not the window's height)."""
    from ..comparison import _specs, _unique_names
    from ..controllers import BTController
    from .plots import _map_title, controller_colors, return_row
    from ..sim.simulation import fly, resolve_maps
    from ..tasks import infer_start, resolve_task

    task, specs = _specs(controllers, resolve_task(task, controllers, [map]))
    names = list(names) if names else _unique_names([s.name for s in specs])
    (m,) = resolve_maps([map], task, infer_start(task, start, controllers))
    colours = controller_colors(names)
    panels, blocks, marks = [], [], []
    for i, (name, spec) in enumerate(zip(names, specs)):
        c = spec.controller
        traced = isinstance(c, BTController) or c.state_names is not None
        ep = fly(c, m, task=task, duration=duration, dt=dt, sensor_noise=sensor_noise, noise_seed=noise_seed,
                 trace=traced, **model)
        sensors = ep.trace.sensors if ep.trace is not None else task.sensors  # a tree's own set
        data = _panel_data(name, ep, m, sensors)
        timed = [(data["X"][k], data["Y"][k], k, "hit") for k in data["hits"]]
        if data["found"] is not None:
            k = data["found"]
            timed.append((data["X"][k], data["Y"][k], k, "found"))
            marks.append((k, f"{name} {task.goal_text}", _hex(colours[name])))
        panels.append(data)
        mt = ep.metrics
        how = task.summary_line(mt, brief=True)
        tree = ""
        if ep.trace is not None:
            tree = f'<div class="treebox">{_tree_svg(ep.trace.tree, sensors)}</div>'
        blocks.append(
            f'<div class="panel" data-index="{i}" data-name="{html.escape(name)}"><h2 style="color:'
            f'{_hex(colours[name])}">{html.escape(name)}</h2><div class="summary">fitness {mt["fitness"]:.2f}, '
            f'{mt["collisions"]} collisions, {how}</div>'
            f'<div class="cols"><div class="mapbox">{_map_svg(m, _hex(colours[name]), timed)}</div>'
            f'{_readout(sensors, data.get("labelKind"), task)}{tree}</div></div>')
    n = len(panels[0]["X"])
    settings = ep.settings
    half = return_row(ep)
    payload = json.dumps({"n": n, "dt": settings["dt"], "half": half, "phases": task.phases, "panels": panels},
                         separators=(",", ":"),
                         allow_nan=False).replace("</", "<\\/")
    title = f"gebt replay: {', '.join(names)} on {_map_title(m)}"
    key = ("Map: the white triangle is the start, pointing along the start heading" + task.replay_key()
           + "; red crosses the collisions so far.")
    head = (f"<h1>{html.escape(title)}</h1><p class=\"about\">{settings['duration']:g} s at "
            f"{1 / settings['dt']:g} Hz, sensor noise {settings['sensor_noise']:g} m (noise seed "
            f"{settings['noise_seed']}). Readings are the noisy ones the controller saw; tree nodes: green "
            f"success, red failure, grey not ticked this tick, outlined: the branch to the action whose command "
            f"is in force. {key}</p>")
    if half is not None:
        marks.insert(0, (half, f"return from t = {half * settings['dt']:g} s", ""))
    marks_html = "".join(_mark(k, n, text, "half" if not colour else "found", colour) for k, text, colour in marks)
    controls = ('<div id="controls"><button id="play" type="button">\u25B6 play</button><label>speed '
                '<select id="speed"><option value="1">1x</option><option value="5" selected>5x</option>'
                '<option value="20">20x</option></select></label><div id="timeline">'
                f'<input id="tick" type="range" min="0" max="{n - 1}" step="1" value="0" aria-label="tick">'
                f'<div id="marks">{marks_html}</div></div><span id="time"></span></div>')
    style = _STYLE.replace("MAP_MAX", MAP_MAX[embedded])
    return ("<!DOCTYPE html>\n<html lang=\"en\"><head><meta charset=\"utf-8\">"
            f"<title>{html.escape(title)}</title><style>{style}</style></head><body>\n{head}{controls}"
            f'<div id="panels">{"".join(blocks)}</div>\n'
            f'<script type="application/json" id="replay-data">{payload}</script>\n<script>{_SCRIPT}</script>\n'
            "</body></html>\n")


def write_replay(controllers, output, map=0, **options) -> Path:
    """Build the replay page and write it atomically to `output` (.html)."""
    from ..fileio import write_text

    if Path(output).suffix.lower() not in (".html", ".htm"):
        raise GebtError(f"{output}: the replay is one HTML file; name it .html")
    return write_text(output, replay_html(controllers, map, **options))
