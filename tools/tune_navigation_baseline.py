"""Tune the hand-made navigation baselines on TRAINING maps only: src/gebt/data/baseline_navigation.bt (the
thesis's seven sensors, `--sensors exploration`) and src/gebt/data/baseline_extended.bt (`--sensors extended`).

Both trees are a template (`tree_text`) over a few named numbers: a fast left-wall follower (the start is on
the wall band with the wall on the left, and a follower's lap of the arena's walls passes it;
docs/navigation.md, "The baseline trees"), a root selector over eleven sequences, each a condition and an
action. The extended tree puts one sequence before them: at home while returning (`returning` and a
`rssi_level` above a threshold), stop there (SGBA's landing). The search is a coordinate climb
over the numbers, each on the 8-bit codon grid of the set, until a sweep changes nothing, then seeded rounds
of random variants moving 1-3 numbers at once. Every candidate flies the training maps
gebt.world.training_seed(TUNING_RUN, 0, k), k < --maps (never the held-out seeds 0..2**32-1 that `compare`
uses), 600 s with the task's defaults (the wall start, crash model `stop`, noise 0.02 m, noise seed 0), and is
ranked by the share of maps where it finds the start, then by the share where it does not crash, then by mean
fitness. The result is checked on other training maps (generation 1 of the same run seed).

    python tools/tune_navigation_baseline.py --sensors exploration            # print the tuned tree and figures
    python tools/tune_navigation_baseline.py --sensors extended --write       # also write baseline_extended.bt
    python tools/tune_navigation_baseline.py --sensors extended --evaluate    # the committed tree, both map sets

docs/navigation.md ("The baseline trees") gives the procedure, the commands that made the files and the figures.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

from gebt import trees as T
from gebt.mapping import Mapper, param_value
from gebt.sensors import EXPLORATION, EXTENDED
from gebt.sim.simulation import simulate
from gebt.world import training_seed

TUNING_RUN = 4_000_000_000  # a run seed no evolution here uses (any < 2**32 would do: all are training maps)
DATA = Path(__file__).resolve().parents[1] / "src" / "gebt" / "data"
SETS = {"exploration": EXPLORATION, "extended": EXTENDED}
OUT = {"exploration": DATA / "baseline_navigation.bt", "extended": DATA / "baseline_extended.bt"}

# the follower's numbers (m, m/s, rad/s; yaw > 0 turns left, toward the wall) with their start values: the
# numbers an exploratory search of this kind reached on the same tuning maps (from the wall-following
# baseline's roles, through earlier versions of the template; docs/navigation.md)
FOLLOWER = {
    "front_stop": 0.45, "stop_yaw": 0.75,  # a. a wall just ahead: stop, turn right
    "near": 0.14, "near_speed": 0.5, "near_yaw": 1.75,  # b. the wall on the left too close: veer right hard
    "right_near": 0.25, "right_speed": 0.2, "right_yaw": 1.984375,  # c. something close on the right: turn left
    "corner": 0.7, "corner_speed": 0.2, "corner_yaw": 2.0,  # d. a wall ahead: turn right (an inner corner)
    "lost": 1.0, "lost_speed": 0.5, "lost_yaw": 1.984375,  # e. the wall ended (a door post): U-turn left round it
    "far": 0.65, "far_yaw": 0.75,  # f. the wall far off: turn back toward it
    "receding": 0.06, "receding_speed": 0.1, "receding_yaw": 0.5,  # g. the left reading growing fast: turn right
    "approach": 0.03, "approach_yaw": 0.375,  # h. the left reading shrinking: veer right
    "band_hi": 0.23, "band_lo": 0.16, "band_yaw": 0.25,  # i, j. outside the band: steer back into it
    "cruise": 0.5,  # k. otherwise straight on
}
# the extended set's sequence: while returning, with rssi_level above `home`, fly (speed, yaw): a hover, or a
# turn on the spot; SGBA lands when its filtered attenuation says it is home. Its start: a hover at the level
# an exploratory flight of the follower chose
HOME = {"home": param_value(226, -80.0, -30.0, False, 8), "home_speed": 0.0, "home_yaw": 0.0}
START = {"exploration": dict(FOLLOWER), "extended": {**FOLLOWER, **HOME}}

HEADER = {
    "exploration": """The hand-made navigation baseline over the thesis's seven sensors (issue 12 item 7, re-tuned for issue 23):
a fast left-wall follower. The start lies on the wall band with the wall on the left, so the follower's lap
of the arena's walls brings it back past the start, in the return half on most maps; it reads front, left,
right and d_left (wall_direction flips only near the end of a lap, rssi_direction carries no bearing).
Eleven sequences, a condition and an action each; the first whose condition holds sets the command. Numbers
lie on the 8-bit codon grid of the exploration sensors, so an evolution initialised from it decodes to exactly
this tree. Tuned on training maps only by tools/tune_navigation_baseline.py; docs/navigation.md, "The
baseline trees".""",
    "extended": """The hand-made navigation baseline over the extended sensors (issue 23): the same kind of fast left-wall
follower, and before it one sequence: while returning, once rssi_level (the mean RSSI of the last 2 s) says the
beacon is within about half a metre, stop there, turning on the spot (SGBA lands when its filtered attenuation
says it is home). Numbers lie on the 8-bit codon grid of the extended sensors, so an evolution initialised
from it decodes to exactly this tree. Tuned on training maps only by tools/tune_navigation_baseline.py
--sensors extended; docs/navigation.md, "The baseline trees".""",
}


def tree_text(p: dict, sensors: str = "exploration") -> str:
    """The tree's .bt text for the numbers `p` (as START[sensors])."""
    act = lambda speed, yaw: f"action speed={speed!r} yaw={yaw!r}"  # noqa: E731
    sequences = [
        [f"front < {p['front_stop']!r}", act(0.0, -p["stop_yaw"])],
        [f"left < {p['near']!r}", act(p["near_speed"], -p["near_yaw"])],
        [f"right < {p['right_near']!r}", act(p["right_speed"], p["right_yaw"])],
        [f"front < {p['corner']!r}", act(p["corner_speed"], -p["corner_yaw"])],
        [f"left > {p['lost']!r}", act(p["lost_speed"], p["lost_yaw"])],
        [f"left > {p['far']!r}", act(p["cruise"], p["far_yaw"])],
        [f"d_left > {p['receding']!r}", act(p["receding_speed"], -p["receding_yaw"])],
        [f"d_left < {-p['approach']!r}", act(p["cruise"], -p["approach_yaw"])],
        [f"left > {p['band_hi']!r}", act(p["cruise"], p["band_yaw"])],
        [f"left < {p['band_lo']!r}", act(p["cruise"], -p["band_yaw"])],
        ["front > 0.0", act(p["cruise"], 0.0)],  # always, once a. has not fired
    ]
    if sensors == "extended":
        sequences.insert(0, ["returning > 0.0", f"rssi_level > {p['home']!r}", act(p["home_speed"], p["home_yaw"])])
    lines = ["selector"]
    for seq in sequences:
        lines.append("    sequence")
        lines += [f"        {line}" for line in seq]
    return "\n".join(lines) + "\n"


def build(p: dict, sensors: str = "exploration") -> T.Node:
    """The tree for the numbers `p`, on the codon grid of the set."""
    s = SETS[sensors]
    return Mapper(sensors=s).quantize(T.parse_tree(tree_text(p, sensors), s))


def _steps(lo: float, hi: float, step: float) -> list[float]:
    return [round(lo + i * step, 4) for i in range(int(round((hi - lo) / step)) + 1)]


# the values the search tries for each number, all on the codon grids: distances in 0.01 m, changes of a
# reading in 0.01 m, speeds in 0.1 m/s, yaw rates in 1/8 rad/s (a left turn's largest is 127/64: the signed
# grid stops there), rssi_level in its own steps (50/255 dB)
_SPEEDS, _YAWS = _steps(0.0, 0.5, 0.1), _steps(0.125, 2.0, 0.125)  # _YAWS: right turns (yaw = -value)
_LEFT = [*_steps(0.125, 1.875, 0.125), 1.984375]  # left turns (yaw = +value)
CANDIDATES = {
    "front_stop": _steps(0.15, 0.6, 0.05), "stop_yaw": _YAWS,
    "near": _steps(0.08, 0.25, 0.01), "near_speed": _SPEEDS, "near_yaw": _YAWS,
    "right_near": [0.0, *_steps(0.1, 0.4, 0.05)], "right_speed": _SPEEDS, "right_yaw": _LEFT,
    "corner": _steps(0.4, 1.2, 0.1), "corner_speed": _SPEEDS, "corner_yaw": _YAWS,
    "lost": _steps(0.5, 2.0, 0.1), "lost_speed": _SPEEDS, "lost_yaw": _LEFT,
    "far": _steps(0.3, 1.0, 0.05), "far_yaw": _LEFT,
    "receding": _steps(0.02, 0.15, 0.01), "receding_speed": _SPEEDS, "receding_yaw": _YAWS,
    "approach": _steps(0.02, 0.2, 0.01), "approach_yaw": _YAWS,
    "band_hi": _steps(0.12, 0.4, 0.01), "band_lo": _steps(0.1, 0.35, 0.01), "band_yaw": [y for y in _YAWS if y in _LEFT],
    "cruise": _steps(0.3, 0.5, 0.1),
    "home": [param_value(c, -80.0, -30.0, False, 8) for c in range(184, 256, 3)],  # -44 to -30 dBm
    "home_speed": _SPEEDS, "home_yaw": [0.0, *_LEFT, *(-y for y in _YAWS)],
}


def tuning_maps(n: int, generation: int = 0) -> list[int]:
    return [training_seed(TUNING_RUN, generation, k) for k in range(n)]


def score(trees: list, maps: list[int], sensors: str = "exploration") -> list[tuple[float, float, float, float, float]]:
    """Per tree: (start-found share, crash-free share, mean fitness, mean rooms visited, mean collisions) on
    `maps` (600 s, the task's defaults: the wall start, crash model stop, sensor noise 0.02 m, noise seed 0)."""
    r = simulate(trees, maps, task="navigation", sensors=sensors)
    found, crashed = ~np.isnan(r.start_found_time), ~np.isnan(r.crash_time)
    return [(float(found[i].mean()), float(1.0 - crashed[i].mean()), float(r.fitness[i].mean()),
             float(r.rooms_visited[i].mean()), float(r.collisions[i].mean())) for i in range(len(trees))]


def describe(s: tuple) -> str:
    return (f"found {s[0]:.1%}, crash-free {s[1]:.1%}, fitness {s[2]:.2f}, rooms {s[3]:.2f}, "
            f"collisions {s[4]:.2f}")


def better(s: tuple, best: tuple, min_rooms: float) -> bool:
    """Ranked by found share, then crash-free share, then mean fitness; a tree visiting fewer than `min_rooms`
    rooms on average never wins (0: no floor)."""
    return s[3] >= min_rooms and (best[3] < min_rooms or s[:3] > best[:3])


def tune(maps: list[int], sweeps: int, sensors: str = "exploration", min_rooms: float = 0.0,
         log=print) -> tuple[dict, tuple]:
    """Coordinate search from START[sensors]: for each number in turn, every candidate value is flown (the
    others held) and the best kept (`better`); `sweeps` passes over all numbers, stopping early when a pass
    changes nothing."""
    p = dict(START[sensors])
    best = score([build(p, sensors)], maps, sensors)[0]
    log(f"start: {describe(best)}")
    for sweep in range(sweeps):
        changed = False
        for name in p:
            trials = [dict(p, **{name: v}) for v in CANDIDATES[name] if v != p[name]]
            for trial, s in zip(trials, score([build(t, sensors) for t in trials], maps, sensors)):
                if better(s, best, min_rooms):
                    p, best, changed = trial, s, True
            log(f"sweep {sweep + 1} {name} = {p[name]!r}: {describe(best)}")
        if not changed:
            break
    return p, best


def perturb(maps: list[int], p: dict, best: tuple, rounds: int, per_round: int, sensors: str = "exploration",
            min_rooms: float = 0.0, seed: int = 0, log=print) -> tuple[dict, tuple]:
    """Seeded random search around `p`: each round flies `per_round` variants that each move 1 to 3 numbers
    to other candidate values, and keeps the best if it is `better` than `best`."""
    rng = np.random.default_rng(seed)
    names = list(p)
    for r in range(rounds):
        trials = []
        for _ in range(per_round):
            trial = dict(p)
            for name in rng.choice(names, int(rng.integers(1, 4)), replace=False):
                trial[name] = CANDIDATES[name][int(rng.integers(len(CANDIDATES[name])))]
            trials.append(trial)
        for trial, s in zip(trials, score([build(t, sensors) for t in trials], maps, sensors)):
            if better(s, best, min_rooms):
                p, best = trial, s
        log(f"round {r + 1}: {describe(best)}")
    return p, best


def mirrored(text: str) -> str:
    """A follower's .bt text for the wall on the right: left <-> right, d_left <-> d_right, yaw rates negated."""
    out = []
    for line in text.splitlines():
        line = line.replace("d_left", "D_R").replace("left", "RIGHT").replace("right", "left")
        line = line.replace("D_R", "d_right").replace("RIGHT", "right")
        if line.strip().startswith("action"):
            head, yaw = line.rsplit("yaw=", 1)
            line = f"{head}yaw={-float(yaw) + 0.0!r}"
        out.append(line)
    return "\n".join(out) + "\n"


def _nested(condition: str, text: str, indent: str) -> list[str]:
    """A sequence of `condition` and the tree `text` (a selector) as its second child, indented."""
    return [f"{indent}sequence", f"{indent}    {condition}", *(f"{indent}    {line}" for line in text.splitlines())]


def alternatives(maps: list[int], log=print) -> None:
    """What the uses of the extended sensors and of wall_direction that were tried give, beside the two
    baselines, on `maps` (docs/navigation.md): the thesis's side rule (the follower mirrored for
    wall_direction -1), a reversal at half time (the mirrored follower while returning: back the way it came),
    the same after a slower outbound half, the extended tree without its home sequence, and how often and when
    wall_direction flips under the seven-sensor baseline. Trees of two followers need more than the genome's
    250 codons: they are flown, not encoded."""
    base = T.load_tree(OUT["exploration"], EXPLORATION)
    follower = T.format_tree(base, EXPLORATION)
    ext = T.load_tree(OUT["extended"], EXTENDED)
    slow = {**_numbers(base), "cruise": 0.3, "lost_speed": 0.3, "near_speed": 0.3}
    trees = {
        "baseline (exploration)": ("exploration", base),
        "thesis side rule: wall_direction > 0 -> follower, else mirrored": ("exploration", T.parse_tree(
            "\n".join(["selector", *_nested("wall_direction > 0.0", follower, "    "),
                       *("    " + line for line in mirrored(follower).splitlines())]) + "\n", EXPLORATION)),
        "reversal: returning -> mirrored follower": ("extended", T.parse_tree(
            "\n".join(["selector", *_nested("returning > 0.0", mirrored(follower), "    "),
                       *("    " + line for line in follower.splitlines())]) + "\n", EXTENDED)),
        "reversal after a 0.3 m/s outbound half": ("extended", T.parse_tree(
            "\n".join(["selector", *_nested("returning > 0.0", mirrored(follower), "    "),
                       *("    " + line for line in tree_text(slow).splitlines())]) + "\n", EXTENDED)),
        "baseline (extended)": ("extended", ext),
        "baseline (extended) without its home sequence": ("extended", T.Selector(ext.children[1:])),
    }
    for name, (sensors, tree) in trees.items():
        r = simulate([tree], maps, task="navigation", sensors=sensors)
        s = score([tree], maps, sensors)[0]
        log(f"{name}: {describe(s)}, {np.mean(r.time_at_start[0]):.0f} s at the start, "
            f"{r.distance[0].mean():.0f} m flown")
    from gebt.sim.simulation import fly
    from gebt.tasks import make_map

    r = simulate([base], maps, task="navigation")
    found, crashed = ~np.isnan(r.start_found_time[0]), ~np.isnan(r.crash_time[0])
    near_post, stubs = 0, []
    for k in np.nonzero(crashed)[0]:
        d, stub = _nearest_post(make_map("navigation", maps[k]), *r.final_pose[0][k, :2])
        near_post += d < 0.2
        stubs.append(stub)
    log(f"the exploration baseline: found on {found[~crashed].mean():.1%} of the flights without a crash; "
        f"{crashed.sum()} crashes, {near_post} within 0.2 m of a door post, {np.mean(np.array(stubs) < 0.6):.0%} "
        f"at the end of a wall piece shorter than 0.6 m")
    flips = []
    for seed in maps:
        ep = fly(base, seed, task="navigation")
        changed = np.nonzero(np.diff(ep["wall_direction"]))[0]
        flips.append(float(ep["t"][changed[0] + 1]) if len(changed) else np.nan)
    flips = np.array(flips)
    log(f"wall_direction flips in {np.mean(~np.isnan(flips)):.0%} of the baseline's flights, first at "
        f"{np.nanmedian(flips):.0f} s (median; quartiles {np.nanpercentile(flips, 25):.0f}-"
        f"{np.nanpercentile(flips, 75):.0f} s)")


def _nearest_post(m, x: float, y: float) -> tuple[float, float]:
    """The distance from (x, y) to the nearest door post of map `m`, and the length of the wall segment that
    ends at that post (a short one is a stub)."""
    best = (np.inf, np.inf)
    for _, _, x0, y0, x1, y1 in m.rooms.doorways.tolist():
        for px, py in ((x0, y0), (x1, y1)):
            length = min((np.hypot(sx1 - sx0, sy1 - sy0) for sx0, sy0, sx1, sy1 in m.segments.tolist()
                          if np.isclose([sx0, sy0], [px, py]).all() or np.isclose([sx1, sy1], [px, py]).all()),
                         default=np.inf)
            best = min(best, (float(np.hypot(px - x, py - y)), float(length)))
    return best


def _numbers(tree: T.Node) -> dict:
    """The follower numbers of a tree of the template (the exploration one): read back from its nodes."""
    p = dict(START["exploration"])
    seqs = tree.children
    cond = lambda i: seqs[i].children[0].threshold  # noqa: E731
    act = lambda i: seqs[i].children[-1]  # noqa: E731
    p.update(front_stop=cond(0), stop_yaw=-act(0).yaw, near=cond(1), near_speed=act(1).speed, near_yaw=-act(1).yaw,
             right_near=cond(2), right_speed=act(2).speed, right_yaw=act(2).yaw, corner=cond(3),
             corner_speed=act(3).speed, corner_yaw=-act(3).yaw, lost=cond(4), lost_speed=act(4).speed,
             lost_yaw=act(4).yaw, far=cond(5), far_yaw=act(5).yaw, receding=cond(6), receding_speed=act(6).speed,
             receding_yaw=-act(6).yaw, approach=-cond(7), approach_yaw=-act(7).yaw, band_hi=cond(8),
             band_yaw=act(8).yaw, band_lo=cond(9), cruise=act(10).speed)
    assert build(p) == tree, "the tree is not of the template"
    return p


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--sensors", choices=list(SETS), default="exploration",
                    help="the sensor set, and so the tree: exploration (baseline_navigation.bt) or extended "
                         "(baseline_extended.bt)")
    ap.add_argument("--maps", type=int, default=200, help="tuning maps (training seeds of run TUNING_RUN)")
    ap.add_argument("--sweeps", type=int, default=3)
    ap.add_argument("--rounds", type=int, default=4, help="random-search rounds after the sweeps")
    ap.add_argument("--per-round", type=int, default=60, help="variants flown a round")
    ap.add_argument("--min-rooms", type=float, default=0.0,
                    help="only trees visiting at least this many rooms on average may win (default: no floor)")
    ap.add_argument("--write", action="store_true", help="write the tuned tree to the set's file in src/gebt/data")
    ap.add_argument("--evaluate", action="store_true",
                    help="only score the committed tree on the tuning maps and the check maps")
    ap.add_argument("--alternatives", action="store_true",
                    help="only fly the other uses of the sensors that were tried, on the tuning maps")
    args = ap.parse_args(argv)
    sensors, out = args.sensors, OUT[args.sensors]
    maps = tuning_maps(args.maps)
    check = tuning_maps(args.maps, 1)  # other training maps: overfitting?
    if args.alternatives:
        alternatives(maps)
        return 0
    if args.evaluate:
        tree = T.load_tree(out, SETS[sensors])
        for what, m in (("tuning", maps), ("check", check)):
            print(f"{out.name} on {len(m)} {what} maps: {describe(score([tree], m, sensors)[0])}")
        return 0
    p, best = tune(maps, args.sweeps, sensors, args.min_rooms)
    p, best = perturb(maps, p, best, args.rounds, args.per_round, sensors, args.min_rooms)
    print("tuned numbers:", p)
    for what, numbers in (("start", START[sensors]), ("tuned", p)):
        s = score([build(numbers, sensors)], check, sensors)[0]
        print(f"{what} tree on {len(check)} check maps (generation 1 of the tuning run): {describe(s)}")
    tree = build(p, sensors)
    text = T.tree_file_text(tree, SETS[sensors], HEADER[sensors])
    print(text)
    if args.write:
        from gebt.fileio import write_text

        write_text(out, text)
        print(f"wrote {out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
