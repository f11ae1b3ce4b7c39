"""The figures the README and docs/*.md quote, computed from the code, written into the docs.

    python tools/docs_figures.py              # recompute the cheap figures, rewrite docs/figures.json and the docs
    python tools/docs_figures.py --evolved    # also the evolved-run figures (8 evolutions: a few minutes)
    python tools/docs_figures.py --check      # recompute, change nothing; exit 1 naming every figure that drifted
    python tools/docs_figures.py --only navigation   # recompute one group (repeatable); the others keep theirs

A quoted figure is marked in the text as `<!-- fig:NAME -->VALUE<!-- /fig -->` (VALUE may span lines, e.g. a
whole code block); this script replaces VALUE with the figure NAME of docs/figures.json, which it writes
first. A figure group not recomputed keeps its values from docs/figures.json. tests/test_docs_figures.py
checks that every marked span shows its figure and recomputes the cheap groups, so a code change that
moves a quoted figure fails the suite until this script is run again.
"""

from __future__ import annotations

import argparse
import json
import re
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
FIGURES_JSON = ROOT / "docs" / "figures.json"
SPAN = re.compile(r"<!-- fig:([A-Za-z0-9_.:=,-]+) -->(.*?)<!-- /fig -->", re.S)
THESIS_BASELINE = 4.04  # the thesis's baseline mean fitness (section III-D)
SGBA_ROWS = ("baseline", "sgba:start=turnToFindWall", "sgba", "sgba:direction=1")


def _pct(x: float) -> str:
    return f"{100 * x:.0f} %"


def baseline_figures() -> dict[str, str]:
    """docs/baseline.md: the baseline on held-out maps 0..99 (300 s, noise 0.02 m, noise seed 0) and in the
    empty room, under the default crash model (stop) and under SPEC 2's block."""
    import numpy as np

    from gebt.sim.simulation import fly, simulate
    from gebt.world import empty_room

    r = simulate(["baseline"], range(100), duration=300.0)
    f, c, d = r.fitness[0], r.collisions[0], r.distance[0]
    crashed = ~np.isnan(r.crash_time[0])
    quiet = simulate(["baseline"], range(100), duration=300.0, sensor_noise=0.0)
    block = simulate(["baseline"], range(100), duration=300.0, crash="block")
    e = fly("baseline", empty_room(), duration=300.0).metrics
    return {
        "baseline.crash_share": _pct(crashed.mean()),
        "baseline.crash_time": f"{r.crash_time[0][crashed].mean():.0f}",
        "baseline.block_mean": f"{block.fitness[0].mean():.2f}",
        "baseline.block_collision_share": _pct(np.mean(block.collisions[0] > 0)),
        "baseline.block_collisions": f"{block.collisions[0].mean():.2f}",
        "baseline.block_max_collisions": f"{block.collisions[0].max()}",
        "baseline.mean": f"{f.mean():.2f}", "baseline.mean_1": f"{f.mean():.1f}", "baseline.sd": f"{f.std(ddof=1):.1f}",
        "baseline.median": f"{np.median(f):.1f}", "baseline.min": f"{f.min():.2f}", "baseline.max": f"{f.max():.1f}",
        "baseline.collision_share": _pct(np.mean(c > 0)), "baseline.collisions": f"{c.mean():.2f}",
        "baseline.below_5": f"{np.sum(f < 5)}",
        "baseline.under_10m": f"{np.sum(d < 10)}", "baseline.band": f"{r.band_time[0].mean():.0f}",
        "baseline.coverage": _pct(r.coverage[0].mean()),
        "baseline.noiseless_mean": f"{quiet.fitness[0].mean():.2f}",
        "baseline.noiseless_collision_share": _pct(np.mean(quiet.collisions[0] > 0)),
        "baseline.empty_fitness": f"{e['fitness']:.1f}", "baseline.empty_collisions": f"{e['collisions']}",
        "baseline.empty_band": f"{e['band_time']:.0f}", "baseline.empty_distance": f"{e['distance']:.0f}",
        "baseline.empty_coverage": _pct(e["coverage"]),
        "baseline.thesis_ratio": f"{f.mean() / THESIS_BASELINE:.1f}",
    }


def sgba_figures() -> dict[str, str]:
    """docs/sgba.md's table: the baseline and three sgba variants on held-out maps 0..99."""
    import numpy as np

    from gebt.sim.simulation import simulate

    r = simulate(list(SGBA_ROWS), range(100), duration=300.0)
    rows = ["| controller | fitness | collisions / episode | episodes with a collision | stuck (< 1 m flown) | "
            "coverage |", "|---|---|---|---|---|---|"]
    for i, name in enumerate(SGBA_ROWS):
        rows.append(f"| {name} | {r.fitness[i].mean():.1f} | {r.collisions[i].mean():.2f} | "
                    f"{_pct(np.mean(r.collisions[i] > 0))} | {_pct(np.mean(r.distance[i] < 1.0))} | "
                    f"{_pct(r.coverage[i].mean())} |")
    return {"sgba.table": "\n" + "\n".join(rows) + "\n",
            "sgba.bare_stuck": _pct(np.mean(r.distance[1] < 1.0))}


def navigation_figures() -> dict[str, str]:
    """docs/navigation.md's tables: the two navigation baselines (the thesis's seven sensors, the extended
    set), the full SGBA, SGBA's wall-follower and the wall-following baseline's tree on held-out navigation maps
    0..99 (600 s, the task's defaults: the wall start, crash model stop; the seven-sensor baseline under block
    too); and the start placement's measurement (tools/navigation_placement.py: both placements, the
    wall-followers and SGBA)."""
    import runpy

    import numpy as np

    from gebt.controllers import SGBAController
    from gebt.sim.simulation import simulate
    from gebt.trees import builtin_path, load_tree
    from gebt.sensors import EXTENDED

    follower = SGBAController()
    follower.name = "SGBA wall-follower"
    rows = {"baseline": "baseline", "baseline, extended sensors": str(builtin_path("baseline", EXTENDED)),
            "sgba": "sgba", "SGBA wall-follower": follower, "wall-following baseline tree": load_tree("baseline")}
    r = simulate(list(rows.values()), range(100), task="navigation")
    at = {name: i for i, name in enumerate(rows)}
    found = ~np.isnan(r.start_found_time)
    crashed = ~np.isnan(r.crash_time)
    lines = ["| controller | start found (0.3 m) | within 1 m | within 2.5 m | back in the start room | mean fitness | "
             "rooms visited | furthest from the start (m) | flown (m) | collisions / episode | "
             "episodes with a crash |", "|---|---|---|---|---|---|---|---|---|---|---|"]
    for i, name in enumerate(rows):
        lines.append(f"| {name} | {_pct(found[i].mean())} | {_pct(np.mean(~np.isnan(r.found_1m_time[i])))} | "
                     f"{_pct(np.mean(~np.isnan(r.found_2_5m_time[i])))} | "
                     f"{_pct(np.mean(~np.isnan(r.return_time[i])))} | {r.fitness[i].mean():.2f} | "
                     f"{r.rooms_visited[i].mean():.2f} | {r.furthest_distance[i].mean():.1f} | "
                     f"{r.distance[i].mean():.0f} | {r.collisions[i].mean():.2f} | {_pct(crashed[i].mean())} |")
    b, e = at["baseline"], at["baseline, extended sensors"]
    block = simulate(["baseline"], range(100), task="navigation", crash="block")
    tool = runpy.run_path(str(ROOT / "tools" / "navigation_placement.py"))
    measured = tool["measure"](100)
    open_c, wall_c = tool["clearances"](100)
    follower = "SGBA wall-follower"
    return {"navigation.table": "\n" + "\n".join(lines) + "\n",
            "navigation.sgba_rooms": f"{r.rooms_visited[at['sgba']].mean():.1f}",
            "navigation.block_found": _pct(np.mean(~np.isnan(block.start_found_time[0]))),
            "navigation.block_mean": f"{block.fitness[0].mean():.2f}",
            "navigation.block_rooms": f"{block.rooms_visited[0].mean():.2f}",
            "navigation.baseline_found": _pct(found[b].mean()),
            "navigation.baseline_mean": f"{r.fitness[b].mean():.2f}",
            "navigation.baseline_rooms": f"{r.rooms_visited[b].mean():.2f}",
            "navigation.baseline_crash": _pct(crashed[b].mean()),
            "navigation.baseline_found_uncrashed": _pct(found[b][~crashed[b]].mean()),
            "navigation.extended_found": _pct(found[e].mean()),
            "navigation.extended_mean": f"{r.fitness[e].mean():.2f}",
            "navigation.extended_crash": _pct(crashed[e].mean()),
            "navigation.extended_time_at_start": f"{np.mean(r.time_at_start[e]):.0f}",
            "navigation.baseline_time_at_start": f"{np.mean(r.time_at_start[b]):.0f}",
            "navigation.placement": "\n" + tool["table"](measured) + "\n",
            "navigation.open_clearance": f"{open_c:.2f}", "navigation.wall_clearance": f"{wall_c:.2f}",
            "navigation.follower_open": _pct(measured[("open", follower)]["found"]),
            "navigation.follower_wall": _pct(measured[("wall", follower)]["found"]),
            "navigation.follower_reentered": _pct(measured[("open", follower)]["reentered"]),
            "navigation.sgba_wall_1m": _pct(measured[("wall", "sgba")]["found_1m"]),
            "navigation.sgba_wall_2_5m": _pct(measured[("wall", "sgba")]["found_2_5m"]),
            "navigation.sgba_wall_noarrive": _pct(measured[("wall", "sgba:arrive=0")]["found"]),
            "navigation.baseline_open_found": _pct(measured[("open", "baseline")]["found"])}


def export_figures() -> dict[str, str]:
    """docs/export.md's BehaviorTree.CPP example: the head of the baseline's real export."""
    from gebt.export import to_btcpp
    from gebt.sensors import WALL_FOLLOWING
    from gebt.trees import load_tree

    lines = to_btcpp(load_tree("baseline"), WALL_FOLLOWING, tree_id="baseline").splitlines()
    root = next(i for i, line in enumerate(lines) if line.startswith("<root"))
    first = next(i for i, line in enumerate(lines) if "</ReactiveSequence>" in line)
    close = [line for line in lines if line.strip() in ("</ReactiveFallback>", "</BehaviorTree>")]
    models = ["  <TreeNodesModel>",
              '    <Condition ID="CompareSensor"> input ports sensor, comparison, threshold </Condition>',
              '    <Action ID="SetCommand"> input ports speed, yaw_rate </Action>', "  </TreeNodesModel>", "</root>"]
    block = "\n".join([*lines[root:first + 1], "      ...", *close, *models])
    return {"export.btcpp_example": f"\n```xml\n{block}\n```\n",
            "export.first_condition": next(line for line in lines if "<CompareSensor" in line).split('name="')[1]
            .split('"')[0].replace("&lt;", "<").replace("&gt;", ">")}


def evolved_figures() -> dict[str, str]:
    """README and docs/evolution.md: four thesis-setup runs and four recommended runs (seeds 1-4), their best
    trees on held-out maps 0..99 against the baseline, all under the default crash model (stop)."""
    import tempfile

    import numpy as np

    from gebt.comparison import compare
    from gebt.evolution import EvolveConfig, evolve

    recommended = EvolveConfig.from_toml(ROOT / "examples" / "recommended.toml")
    out = {}
    with tempfile.TemporaryDirectory() as tmp:
        for setup, cfg in (("thesis", EvolveConfig()), ("recommended", recommended)):
            runs = []
            for seed in (1, 2, 3, 4):
                folder = Path(tmp) / f"{setup}{seed}"
                import dataclasses

                evolve(config=dataclasses.replace(cfg, seed=seed), out=folder, progress=False)
                runs.append(str(folder))
            c = compare(["baseline", *runs], maps=100)
            means = [c.metrics[n]["fitness"].mean() for n in c.names[1:]]
            lows = [c.metrics[n]["fitness"].min() for n in c.names[1:]]
            ps = [p["p_value"] for p in c.pairs()]
            out[f"evolved.{setup}.means"] = ", ".join(f"{m:.1f}" for m in means)
            out[f"evolved.{setup}.range"] = f"{min(means):.0f}-{max(means):.0f}"
            out[f"evolved.{setup}.lowest"] = f"{min(lows):.2f}"
            from gebt.analysis import format_p

            out[f"evolved.{setup}.p_range"] = (f"{format_p(max(ps), 100_000)} to {format_p(min(ps), 100_000)}"
                                               if len(set(ps)) > 1 else format_p(ps[0], 100_000))
            out[f"evolved.{setup}.all_better"] = "yes" if all(m > np.mean(c.fitness["baseline"]) for m in means) else "no"
            base = np.mean(c.fitness["baseline"])
            out[f"evolved.{setup}.ratio_range"] = f"{min(means) / base:.2f}-{max(means) / base:.2f}"
            out[f"evolved.{setup}.significant"] = f"{sum(p < 0.05 for p in ps)} of {len(ps)}"
            crashes = [np.mean(~np.isnan(c.metrics[n]["crash_time"])) for n in c.names]
            out[f"evolved.{setup}.crash_range"] = f"{100 * min(crashes[1:]):.0f}-{_pct(max(crashes[1:]))}"
            out["evolved.baseline_crash_share"] = _pct(crashes[0])
    return out


GROUPS = {"baseline": baseline_figures, "sgba": sgba_figures, "export": export_figures,
          "navigation": navigation_figures}
EXPENSIVE = {"evolved": evolved_figures}


def documents() -> list[Path]:
    return [ROOT / "README.md", *sorted((ROOT / "docs").glob("*.md"))]


def spans(text: str) -> list[tuple[str, str]]:
    """(name, shown value) of every marked span in `text`."""
    return SPAN.findall(text)


def rewrite(text: str, figures: dict[str, str]) -> str:
    def sub(m):
        if m.group(1) not in figures:
            raise KeyError(f"unknown figure {m.group(1)!r}")
        return f"<!-- fig:{m.group(1)} -->{figures[m.group(1)]}<!-- /fig -->"

    return SPAN.sub(sub, text)


def compute(groups) -> dict[str, str]:
    figures = {}
    for g in groups:
        figures.update({**GROUPS, **EXPENSIVE}[g]())
    return figures


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--evolved", action="store_true", help="also recompute the evolved-run figures (minutes)")
    ap.add_argument("--check", action="store_true", help="change nothing; exit 1 when a figure drifted")
    ap.add_argument("--only", action="append", choices=[*GROUPS, *EXPENSIVE], metavar="GROUP",
                    help=f"recompute only this group ({', '.join([*GROUPS, *EXPENSIVE])}; repeatable); the others keep "
                         "their values from docs/figures.json")
    args = ap.parse_args(argv)
    sys.path.insert(0, str(ROOT / "src"))
    stored = json.loads(FIGURES_JSON.read_text()) if FIGURES_JSON.is_file() else {}
    fresh = compute(args.only or [*GROUPS, *(EXPENSIVE if args.evolved else ())])
    figures = {**stored, **fresh}
    if args.check:
        drift = [f"{k}: docs/figures.json has {stored.get(k)!r}, the code gives {v!r}"
                 for k, v in fresh.items() if stored.get(k) != v]
        for doc in documents():
            for name, shown in spans(doc.read_text()):
                if shown != figures.get(name):
                    drift.append(f"{doc.relative_to(ROOT)}: {name} shows {shown!r}, not {figures.get(name)!r}")
        print("\n".join(drift) or "every quoted figure is current")
        return 1 if drift else 0
    from gebt.fileio import write_json, write_text

    write_json(FIGURES_JSON, dict(sorted(figures.items())))
    for doc in documents():
        text = doc.read_text()
        new = rewrite(text, figures)
        if new != text:
            write_text(doc, new)
            print(f"rewrote {doc.relative_to(ROOT)}", file=sys.stderr)
    return 0


if __name__ == "__main__":
    sys.exit(main())
