"""Tune the hand-made navigation baseline (src/gebt/data/baseline_navigation.bt) on TRAINING maps only.

The tree is a template (`tree_text`) over a few named numbers: two mirrored wall-followers (the
wall-following baseline's roles, on the side wall_direction says), each with a "leave the wall" sequence
that fires while rssi_direction reads `leave` (turn away from the hugged wall while it is nearer than
`leave_dist`; farther, the follower's last sequence flies straight on). The search is a coordinate hill
climb over those numbers, each on the 8-bit codon grid, then a seeded random search moving 1-3 numbers at
once, both scored on training maps
(gebt.world.training_seed(TUNING_RUN, 0, k), never the held-out seeds 0..2**32-1 that `compare` uses): first
by the share of episodes that find the start, then by mean fitness. The result is checked on other training
maps (generation 1 of the same run seed).

    python tools/tune_navigation_baseline.py                 # print the tuned tree and its training figures
    python tools/tune_navigation_baseline.py --write         # also write src/gebt/data/baseline_navigation.bt
    python tools/tune_navigation_baseline.py --evaluate      # the committed tree on the tuning maps only

docs/navigation.md ("The baseline tree") gives the procedure and the figures.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

from gebt import trees as T
from gebt.grammar import Mapper
from gebt.sensors import EXPLORATION
from gebt.simulation import simulate
from gebt.world import training_seed

TUNING_RUN = 4_000_000_000  # a run seed no evolution here uses (any < 2**32 would do: all are training maps)
OUT = Path(__file__).resolve().parents[1] / "src" / "gebt" / "data" / "baseline_navigation.bt"

# the numbers the search moves, with their start values (m, m/s, rad/s; sides for the left follower)
START = {
    "front_stop": 0.15, "turn_stop": 1.0,  # a. a wall straight ahead, very close: stop, turn away
    "near_wall": 0.15,  # b. too close to the hugged wall: stop, turn away hard
    "leave": -1.0,  # c. the rssi_direction reading that means "leave the wall" (+1 or -1): then turn away
    "leave_dist": 1.5, "leave_speed": 0.1, "leave_yaw": 1.0,  # while the wall is nearer than leave_dist
    "end_jump": 0.2, "end_yaw": 1.25,  # d. the wall ended (its reading jumped): turn round it
    "slow_front": 0.8, "corner_yaw": 1.25,  # e. a wall ahead: slow down, turn away (inner corner)
    "veer_dist": 0.25,  # f. close to the wall: veer away
    "realign_dist": 0.5, "lost_dist": 1.5, "realign_yaw": 0.5,  # g. drifted off, wall in sight: turn back
    "cruise": 0.3,  # h. nothing ahead: fly on
}
HEADER = """The hand-made navigation baseline (issue 12 item 7; thesis III-F): follow the wall on the side
wall_direction says (+1: on the left, -1: on the right); leave it while rssi_direction says so. Two
mirrored followers, each a selector over eight sequences in the roles of the wall-following baseline, the
third of them the "leave the wall" one: turn away from it while it is nearer than a threshold. The right
follower needs no guard: the left one always succeeds. Numbers lie on the 8-bit codon grid of the
exploration sensors, so an evolution initialised from it decodes to exactly this tree. Tuned on training
maps only by tools/tune_navigation_baseline.py; docs/navigation.md, "The baseline tree"."""


def tree_text(p: dict) -> str:
    """The tree's .bt text for the numbers `p` (as START)."""
    leave = f"rssi_direction {'<' if p['leave'] < 0 else '>'} {0.5 * p['leave']!r}"

    def follower(wall: str, d_wall: str, sign: float, indent: str) -> list[str]:
        yaw = lambda v: repr(sign * v)  # noqa: E731 -- positive: toward the hugged wall
        sequences = [
            [f"front < {p['front_stop']!r}", f"action speed=0.0 yaw={yaw(-p['turn_stop'])}"],
            [f"{wall} < {p['near_wall']!r}", f"action speed=0.0 yaw={yaw(-1.5)}"],
            [leave, f"{wall} < {p['leave_dist']!r}",
             f"action speed={p['leave_speed']!r} yaw={yaw(-p['leave_yaw'])}"],
            [f"{d_wall} > {p['end_jump']!r}", f"action speed=0.1 yaw={yaw(p['end_yaw'])}"],
            [f"front < {p['slow_front']!r}", f"action speed=0.1 yaw={yaw(-p['corner_yaw'])}"],
            [f"{wall} < {p['veer_dist']!r}", f"action speed={p['cruise']!r} yaw={yaw(-0.25)}"],
            [f"{wall} > {p['realign_dist']!r}", f"{wall} < {p['lost_dist']!r}",
             f"action speed={p['cruise']!r} yaw={yaw(p['realign_yaw'])}"],
            ["front > 0.0", f"action speed={p['cruise']!r} yaw=0.0"],  # always, once a. has not fired
        ]
        out = [f"{indent}selector"]
        for seq in sequences:
            out.append(f"{indent}    sequence")
            out += [f"{indent}        {line}" for line in seq]
        return out

    # the left follower always succeeds (its last sequence holds whenever its first did not), so the right
    # one runs only when wall_direction is -1 and needs no guard of its own
    lines = ["selector", "    sequence", "        wall_direction > 0.0"]
    lines += follower("left", "d_left", 1.0, " " * 8)
    lines += follower("right", "d_right", -1.0, " " * 4)
    return "\n".join(lines) + "\n"


MAPPER = Mapper(sensors=EXPLORATION)


def build(p: dict) -> T.Node:
    """The tree for the numbers `p`, on the codon grid."""
    return MAPPER.quantize(T.parse_tree(tree_text(p), EXPLORATION))


def _steps(lo: float, hi: float, step: float) -> list[float]:
    return [round(lo + i * step, 4) for i in range(int(round((hi - lo) / step)) + 1)]


# the values the search tries for each number (all on the codon grid: thresholds in 0.01 m, speeds in
# 0.1 m/s, yaw rates in 1/8 rad/s)
CANDIDATES = {
    "front_stop": _steps(0.1, 0.4, 0.05), "turn_stop": _steps(0.5, 2.0, 0.25),
    "near_wall": _steps(0.1, 0.3, 0.05), "leave": [-1.0, 1.0],
    "leave_dist": _steps(0.5, 2.5, 0.25), "leave_speed": _steps(0.0, 0.5, 0.1),
    "leave_yaw": _steps(0.25, 2.0, 0.25),
    "end_jump": _steps(0.1, 0.6, 0.1), "end_yaw": _steps(0.5, 2.0, 0.25),
    "slow_front": _steps(0.4, 1.2, 0.1), "corner_yaw": _steps(0.5, 2.0, 0.25),
    "veer_dist": _steps(0.2, 0.5, 0.05),
    "realign_dist": _steps(0.3, 0.8, 0.1), "lost_dist": _steps(0.8, 2.5, 0.25), "realign_yaw": _steps(0.25, 1.5, 0.25),
    "cruise": _steps(0.2, 0.5, 0.1),
}


def tuning_maps(n: int) -> list[int]:
    return [training_seed(TUNING_RUN, 0, k) for k in range(n)]


def score(trees: list, maps: list[int]) -> list[tuple[float, float, float, float]]:
    """Per tree: (start-found share, mean fitness, mean rooms visited, mean collisions) on `maps` (600 s,
    the task's defaults: sensor noise 0.02 m, noise seed 0; crash model block, the default the baseline was
    tuned under, so that this search still finds it)."""
    r = simulate(trees, maps, task="navigation", crash="block")
    found = ~np.isnan(r.start_found_time)
    return [(float(found[i].mean()), float(r.fitness[i].mean()), float(r.rooms_visited[i].mean()),
             float(r.collisions[i].mean())) for i in range(len(trees))]


def better(s: tuple, best: tuple, min_rooms: float) -> bool:
    """Ranked by found share, then mean fitness; a tree visiting fewer than `min_rooms` rooms on average
    never wins (0: no floor), so the trade of exploration against finding the start can be shown."""
    return s[2] >= min_rooms and (best[2] < min_rooms or s[:2] > best[:2])


def tune(maps: list[int], sweeps: int, min_rooms: float = 0.0, log=print) -> tuple[dict, tuple]:
    """Coordinate search from START: for each number in turn, every candidate value is flown (the others
    held) and the best kept (`better`); `sweeps` passes over all numbers, stopping early when a pass changes
    nothing."""
    p = dict(START)
    best = score([build(p)], maps)[0]
    log(f"start: found {best[0]:.0%}, fitness {best[1]:.2f}, rooms {best[2]:.2f}, collisions {best[3]:.2f}")
    for sweep in range(sweeps):
        changed = False
        for name, values in CANDIDATES.items():
            trials = [dict(p, **{name: v}) for v in values if v != p[name]]
            if not trials:
                continue
            for trial, s in zip(trials, score([build(t) for t in trials], maps)):
                if better(s, best, min_rooms):
                    p, best, changed = trial, s, True
            log(f"sweep {sweep + 1} {name} = {p[name]!r}: found {best[0]:.0%}, fitness {best[1]:.2f}, "
                f"rooms {best[2]:.2f}, collisions {best[3]:.2f}")
        if not changed:
            break
    return p, best


def perturb(maps: list[int], p: dict, best: tuple, rounds: int, per_round: int, min_rooms: float = 0.0,
            seed: int = 0, log=print) -> tuple[dict, tuple]:
    """Seeded random search around `p`: each round flies `per_round` variants that each move 1 to 3 numbers
    to other candidate values, and keeps the best if it is `better` than `best`."""
    rng = np.random.default_rng(seed)
    names = list(CANDIDATES)
    for r in range(rounds):
        trials = []
        for _ in range(per_round):
            trial = dict(p)
            for name in rng.choice(names, int(rng.integers(1, 4)), replace=False):
                trial[name] = CANDIDATES[name][int(rng.integers(len(CANDIDATES[name])))]
            trials.append(trial)
        for trial, s in zip(trials, score([build(t) for t in trials], maps)):
            if better(s, best, min_rooms):
                p, best = trial, s
        log(f"round {r + 1}: found {best[0]:.0%}, fitness {best[1]:.2f}, rooms {best[2]:.2f}, "
            f"collisions {best[3]:.2f}")
    return p, best


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--maps", type=int, default=200, help="tuning maps (training seeds of run TUNING_RUN)")
    ap.add_argument("--sweeps", type=int, default=4)
    ap.add_argument("--rounds", type=int, default=4, help="random-search rounds after the sweeps")
    ap.add_argument("--per-round", type=int, default=100, help="variants flown a round")
    ap.add_argument("--min-rooms", type=float, default=0.0,
                    help="only trees visiting at least this many rooms on average may win (default: no floor)")
    ap.add_argument("--write", action="store_true", help="write the tuned tree to " + str(OUT))
    ap.add_argument("--evaluate", action="store_true", help="only score the committed tree on the tuning maps")
    args = ap.parse_args(argv)
    maps = tuning_maps(args.maps)
    if args.evaluate:
        s = score([T.load_tree(OUT, EXPLORATION)], maps)[0]
        print(f"{OUT.name} on {len(maps)} tuning maps: found {s[0]:.0%}, fitness {s[1]:.2f}, rooms {s[2]:.2f}, "
              f"collisions {s[3]:.2f}")
        return 0
    p, best = tune(maps, args.sweeps, args.min_rooms)
    p, best = perturb(maps, p, best, args.rounds, args.per_round, args.min_rooms)
    print("tuned numbers:", p)
    check = [training_seed(TUNING_RUN, 1, k) for k in range(args.maps)]  # other training maps: overfitting?
    for what, numbers in (("start", START), ("tuned", p)):
        s = score([build(numbers)], check)[0]
        print(f"{what} tree on {len(check)} check maps (generation 1 of the tuning run): found {s[0]:.0%}, "
              f"fitness {s[1]:.2f}, rooms {s[2]:.2f}, collisions {s[3]:.2f}")
    tree = build(p)
    text = T.tree_file_text(tree, EXPLORATION, HEADER)
    print(text)
    if args.write:
        from gebt.fileio import write_text

        write_text(OUT, text)
        print(f"wrote {OUT}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
