"""`gebt report RUN`: one self-contained HTML page about an evolve run folder (images embedded as base64).

It reads only the run's plain files — config.toml, logbook.csv, best.bt, and fitness.png when present — and
adds a held-out comparison (gebt.comparison) of best.bt against `baseline` and `sgba`, with the
difference of each against `baseline`, its trajectories on the first held-out maps, and the replay of their
flights on the first (gebt.views.replay, embedded as an iframe).
"""

from __future__ import annotations

import base64
import html
from pathlib import Path

from ..errors import GebtError

def read_config(run: Path):
    """The text of config.toml (shown as it is) and the run's EvolveConfig (read as `gebt evolve` reads it)."""
    from ..evolution import EvolveConfig
    from ..fileio import read_text

    path = run / "config.toml"
    if not path.is_file():
        raise GebtError(f"{run}: not an evolve run folder (no config.toml)")
    return read_text(path, "config file"), EvolveConfig.from_run(run)


SGBA_FOR_COMPARISON = "sgba"


def _png(fig, dpi: int = 100) -> bytes:
    from ..fileio import figure_bytes

    return figure_bytes(fig, "png", dpi=dpi)


def _img(data: bytes, alt: str) -> str:
    return f'<img alt="{html.escape(alt)}" src="data:image/png;base64,{base64.b64encode(data).decode()}">'


def _table(header: list[str], rows: list[list]) -> str:
    head = "".join(f"<th>{html.escape(str(h))}</th>" for h in header)
    body = "".join("<tr>" + "".join(f"<td>{html.escape(str(c))}</td>" for c in r) + "</tr>" for r in rows)
    return f"<table><thead><tr>{head}</tr></thead><tbody>{body}</tbody></table>"


def _comparison_section(comparison) -> str:
    from .. import analysis
    from ..comparison import summary_cells, summary_columns

    s = comparison.summary
    columns, legend = summary_columns(s["settings"]["task"])
    n_res = s["settings"]["n_resamples"]
    pairs = {p["controller"]: p for p in s["comparisons"]}
    rows = []
    for c in s["controllers"]:
        p = pairs.get(c["name"])
        rows.append([c["name"], *summary_cells(c, columns),
                     f"{p['mean_difference']:+.2f}" if p else "reference",
                     analysis.format_p(p["p_value"], n_res) if p else "",
                     f"[{p['ci_low']:+.2f}, {p['ci_high']:+.2f}]" if p else ""])
    st = s["settings"]
    perturbed = (f"perturbed: each episode draws {html.escape(', '.join(st['perturb']))}" if st.get("perturb")
                 else "nominal: no perturbation")
    parts = [
        f"<p>{st['maps']} held-out maps (seeds {st['map_seeds'][0]}&ndash;{st['map_seeds'][1]}), {perturbed}, "
        f"{st['duration']:g} s episodes, sensor noise {st['sensor_noise']:g} m, crash model {st['crash']} "
        f"(threshold {st['crash_threshold']:g} m), sensor period {st['sensor_period']:g} s. Differences are controller minus "
        f"<b>{html.escape(comparison.reference)}</b>; p is the thesis's one-sided pooled bootstrap test "
        f"({n_res:,} resamples), the interval a percentile bootstrap CI. Columns: "
        f"{html.escape(legend)}.</p>",
        _table(["controller", *(key for key, _ in columns), "difference", "p", "95% CI"], rows),
    ]
    for name, make in comparison.figure_makers().items():  # made, rendered and closed one at a time
        parts.append(f"<figure>{_img(_png(make()), name)}<figcaption>{html.escape(name)}</figcaption></figure>")
    return "\n".join(parts)


TRAJECTORY_MAPS = 3  # held-out maps whose trajectories the report shows


def _trajectories_section(comparison) -> str:
    """Every controller's path on the first few held-out maps (thesis Figs. 7-9)."""
    from ..comparison import trajectories

    st = comparison.summary["settings"]
    parts = []
    for seed in comparison.map_seeds[:TRAJECTORY_MAPS]:
        fig, _ = trajectories([s.controller for s in comparison.specs], seed, duration=st["duration"],
                              sensor_noise=st["sensor_noise"], noise_seed=st["noise_seed"], task=st["task"],
                              dt=st["dt"], names=comparison.names, crash=st["crash"],
                              crash_threshold=st["crash_threshold"], sensor_period=st["sensor_period"])
        parts.append(f"<figure>{_img(_png(fig), f'trajectories on map {seed}')}<figcaption>trajectories on "
                     f"held-out map {seed}</figcaption></figure>")
    return "\n".join(parts)


def _selection_section(run: Path) -> str:
    """How the final tree was chosen (result.json): for `select_final = "validate"`, every candidate's mean
    fitness on the validation maps, the chosen one marked."""
    import json

    from ..evolution import VALIDATION_GENERATION

    path = run / "result.json"
    if not path.is_file():
        return "<p>No result.json in the run folder (an unfinished run): best.bt is the last one written.</p>"
    from ..fileio import read_text

    try:
        selection = json.loads(read_text(path, "result file"))["selection"]
    except (ValueError, KeyError, TypeError) as e:
        raise GebtError(f"{path}: not a gebt result file ({type(e).__name__}: {e})") from None
    if "objectives" in selection:  # several objectives: chosen from the front by a rule (pareto/pareto.csv)
        values = ", ".join(f"{k} {v:.3g}" for k, v in selection["chosen_values"].items())
        judged = "the validation maps" if selection.get("method") == "validate" else "the last generation's map"
        return (f"<p>best.bt is <code>{html.escape(selection['chosen'])}</code>, chosen from the last "
                f"generation's non-dominated trees over {html.escape(', '.join(selection['objectives']))} by the "
                f"rule <code>{html.escape(selection['rule'])}</code> on {judged} ({html.escape(values)}); "
                "pareto/pareto.csv lists the whole front.</p>"
                + (f"<figure>{_img((run / 'pareto' / 'front.png').read_bytes(), 'the fronts by generation')}"
                   "<figcaption>non-dominated trees by generation (pareto/front.png)</figcaption></figure>"
                   if (run / "pareto" / "front.png").is_file() else ""))
    if selection.get("method") != "validate":
        return "<p>best.bt is the best tree of the last generation (<code>select_final = \"last\"</code>).</p>"
    scores, seeds = selection["validation_scores"], selection["validation_map_seeds"]
    names = ["last generation's best"] + [f"hall of fame #{i}" for i in range(1, len(scores))]
    rows = [[n, f"{v:.2f}", "chosen: best.bt" if n == selection.get("chosen") else ""] for n, v in zip(names, scores)]
    return (f"<p>best.bt was chosen by <code>select_final = \"validate\"</code>: the last generation's best and "
            f"the hall of fame re-flown on {len(seeds)} validation maps (training seeds of generation "
            f"{VALIDATION_GENERATION}, none of them a held-out map).</p>"
            + _table(["candidate", "mean validation fitness", ""], rows))


def _replay_section(comparison) -> str:
    """The flights of `_trajectories_section` as the interactive replay (gebt.views.replay), embedded in an iframe
    so the report stays one offline file."""
    from .replay import replay_html

    st = comparison.summary["settings"]
    page = replay_html([s.controller for s in comparison.specs], st["map_seeds"][0], task=st["task"],
                       duration=st["duration"], dt=st["dt"], sensor_noise=st["sensor_noise"],
                       noise_seed=st["noise_seed"], names=comparison.names, crash=st["crash"],
                       crash_threshold=st["crash_threshold"], sensor_period=st["sensor_period"], embedded=True)
    return (f'<iframe class="replay" title="replay on held-out map {st["map_seeds"][0]}" sandbox="allow-scripts" '
            f'srcdoc="{html.escape(page)}"></iframe>')


def _randomized_note(randomize: str) -> str:
    if not randomize:
        return ""
    return ("<p>This run trained under domain randomisation, but this comparison is <b>nominal</b>: the simulator "
            "without perturbations. The next section flies the same maps under the run's perturbations.</p>")


_STYLE = """body{font-family:system-ui,sans-serif;max-width:1000px;margin:2em auto;padding:0 1em;color:#222}
h1{font-size:1.5em}h2{font-size:1.2em;border-bottom:1px solid #ccc;padding-bottom:.2em;margin-top:2em}
pre{background:#f6f6f6;padding:.8em;overflow-x:auto;font-size:.85em}img{max-width:100%}
table{border-collapse:collapse;font-size:.9em}td,th{border:1px solid #ccc;padding:.25em .5em;text-align:right}
td:first-child,th:first-child{text-align:left}figure{margin:1em 0}figcaption{font-size:.8em;color:#666}
iframe.replay{width:100%;height:900px;border:1px solid #ccc}"""

# The replay's page says how tall it is (postMessage: a sandboxed frame's document cannot be read from here);
# its iframe takes that height, so it shows whole, with no scroll bar of its own.
_SCRIPT = """window.addEventListener("message", function (e) {
  if (!e.data || typeof e.data.gebtReplayHeight !== "number") return;
  document.querySelectorAll("iframe.replay").forEach(function (f) {
    if (f.contentWindow === e.source) f.style.height = (e.data.gebtReplayHeight + 2) + "px";
  });
});"""


def build_report(run, *, maps: int = 100, map_seed: int = 0, duration: float | None = None,
                 n_resamples: int = 100_000, crash: str | None = None, crash_threshold: float | None = None,
                 sensor_period: float | None = None) -> str:
    """The HTML text of the report on `run` (an evolve run folder); the comparison flies with the run's
    duration, crash model and sensor period unless given."""
    from . import plots
    from ..comparison import compare
    from ..trees import load_tree, size

    run = Path(run)
    if not run.is_dir():
        raise GebtError(f"{run}: no such run folder")
    config_text, cfg = read_config(run)
    from ..evolution import read_logbook

    logbook = read_logbook(run / "logbook.csv")
    best_path = run / "best.bt"
    if not best_path.is_file():
        raise GebtError(f"{run}: no best.bt in the run folder")
    task = cfg.task
    from ..tasks import get_task

    sensors = get_task(task).sensors
    best = load_tree(best_path, sensors)
    name = run.resolve().name

    png = run / "fitness.png"
    if png.is_file() and png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n":
        curve = png.read_bytes()
    else:  # none, or not a PNG: draw it from the logbook
        curve = _png(plots.fitness_figure(logbook, f"{name}: fitness per generation"))
    first, last = logbook[0], logbook[-1]
    gen_rows = [[f"{r['generation']:g}", f"{r['max']:.2f}", f"{r['mean']:.2f}"] for r in (first, last)]

    controllers = ["baseline", SGBA_FOR_COMPARISON, str(run)]
    flown = dict(maps=maps, map_seed=map_seed, duration=float(duration if duration is not None else cfg.duration),
                 sensor_noise=cfg.sensor_noise, task=task, dt=cfg.dt, n_resamples=n_resamples,
                 crash=cfg.crash if crash is None else crash,
                 crash_threshold=cfg.crash_threshold if crash_threshold is None else crash_threshold,
                 sensor_period=cfg.sensor_period if sensor_period is None else sensor_period)
    comparison = compare(controllers, **flown)
    # a run trained under domain randomisation is judged both ways: nominal, and under what it trained on
    randomized = compare(controllers, perturb=cfg.randomize, **flown) if cfg.randomize else None

    tree_png = _png(plots.tree_figure(best, sensors, title=f"best.bt ({size(best)} nodes)"))
    body = [
        f"<h1>gebt run report: {html.escape(name)}</h1>",
        f"<p>Run folder <code>{html.escape(str(run.resolve()))}</code>, {len(logbook)} generations logged.</p>",
        "<h2>Configuration</h2>", f"<pre>{html.escape(config_text)}</pre>",
        "<h2>Fitness per generation</h2>", _img(curve, "fitness per generation"),
        _table(["generation", "max fitness", "mean fitness"], gen_rows),
        "<h2>Best tree</h2>", f"<pre>{html.escape(best_path.read_text(encoding='utf-8'))}</pre>",
        _img(tree_png, "best tree diagram"),
        "<h2>Final selection</h2>", _selection_section(run),
        "<h2>Held-out comparison</h2>", _randomized_note(cfg.randomize), _comparison_section(comparison),
    ]
    if randomized is not None:
        body += ["<h2>Held-out comparison under the run's perturbations</h2>",
                 "<p>The same controllers on the same maps, each episode drawing its perturbation from the ranges "
                 f"the run trained with (<code>randomize = {html.escape(cfg.randomize)}</code>), every controller "
                 "on a map meeting the same draw.</p>", _comparison_section(randomized)]
    nominal = " (nominal)" if randomized is not None else ""
    body += [
        f"<h2>Trajectories{nominal}</h2>", _trajectories_section(comparison),
        f"<h2>Replay{nominal}</h2>", "<p>The same flights tick by tick (<code>gebt replay</code>): the slider or "
        "play steps through time; each tree's diagram shows which nodes ran and the branch in force.</p>",
        _replay_section(comparison),
    ]
    return ("<!DOCTYPE html>\n<html lang=\"en\"><head><meta charset=\"utf-8\">"
            f"<title>gebt report: {html.escape(name)}</title><style>{_STYLE}</style><script>{_SCRIPT}</script>"
            "</head><body>\n"
            + "\n".join(body) + "\n</body></html>\n")


def write_report(run, output=None, **options) -> Path:
    """Build the report on `run` and write it atomically (default: RUN/report.html)."""
    from ..fileio import write_text

    if output is not None and Path(output).suffix.lower() not in (".html", ".htm"):
        raise GebtError(f"{output}: the report is one HTML file; name it .html")

    output = Path(output) if output else Path(run) / "report.html"
    text = build_report(run, **options)
    return write_text(output, text)
