"""Issue 23's measurement of the start placement: wall-followers and the full SGBA on held-out navigation maps,
from the open-floor start (SPEC 11's first reading) and from the wall start (the default), with the return
metrics (docs/navigation.md#start-placement).

    python tools/navigation_placement.py                  # maps 0..99, 600 s, the default crash model: a table
    python tools/navigation_placement.py --crash stop --maps 100

Controllers: SGBA's wall-follower alone (gebt.sgba's follower, `sgba` of the wall-following task: forward to a
wall, then the wall on its left), the full SGBA as published (`sgba`) and without its arrival rule
(`sgba:arrive=0`), the navigation baseline tree and the wall-following baseline's tree (its four sensors).
"""

from __future__ import annotations

import argparse

import numpy as np

from gebt.controllers import SGBAController
from gebt.sim.simulation import simulate
from gebt.tasks import make_map
from gebt.trees import load_tree
from gebt.world import point_clearance

HEADER = ("| start | controller | found 0.3 m | 1 m | 2.5 m | re-entered | returned | closest (m) | flown (m) | "
          "rooms | collisions |")


def controllers() -> dict:
    follower = SGBAController()
    follower.name = "SGBA wall-follower"
    return {"SGBA wall-follower": follower, "sgba": "sgba", "sgba:arrive=0": "sgba:arrive=0",
            "baseline": "baseline",
            "wall-following baseline tree": load_tree("baseline")}  # its four sensors are the first four here


def measure(maps: int = 100, first: int = 0, crash: str | None = None) -> dict:
    """{(start, controller): {column: value}} on held-out maps first .. first + maps - 1, 600 s (crash None: the
    default model)."""
    out = {}
    ctl = controllers()
    model = {} if crash is None else {"crash": crash}
    for start in ("open", "wall"):
        res = simulate(list(ctl.values()), range(first, first + maps), task="navigation", start=start, **model)
        for i, name in enumerate(ctl):
            share = lambda a: float(np.mean(~np.isnan(a[i])))  # noqa: E731
            out[(start, name)] = {
                "found": share(res.start_found_time), "found_1m": share(res.found_1m_time),
                "found_2_5m": share(res.found_2_5m_time), "reentered": share(res.reentry_time),
                "returned": share(res.return_time), "closest": float(np.nanmean(res.closest_return[i])),
                "flown": float(res.distance[i].mean()), "rooms": float(res.rooms_visited[i].mean()),
                "collisions": float(res.collisions[i].mean())}
    return out


def rows(measured: dict) -> list[str]:
    """The markdown table's rows of `measure`'s result."""
    out = []
    for (start, name), m in measured.items():
        pct = {k: f"{100 * m[k]:.0f} %" for k in ("found", "found_1m", "found_2_5m", "reentered", "returned")}
        out.append(f"| {start} | {name} | {pct['found']} | {pct['found_1m']} | {pct['found_2_5m']} | "
                   f"{pct['reentered']} | {pct['returned']} | {m['closest']:.2f} | {m['flown']:.0f} | "
                   f"{m['rooms']:.2f} | {m['collisions']:.2f} |")
    return out


def table(measured: dict) -> str:
    return "\n".join([HEADER, "|" + "---|" * (HEADER.count("|") - 1), *rows(measured)])


def clearances(maps: int, first: int = 0) -> tuple[float, float]:
    """The median clearance of the open-floor start, and of the wall start (m)."""
    out = []
    for start in ("open", "wall"):
        out.append(float(np.median([point_clearance(m.segments, m.circles, *m.start[:2])
                                    for m in (make_map("navigation", s, start) for s in range(first, first + maps))])))
    return out[0], out[1]


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--maps", type=int, default=100)
    parser.add_argument("--first", type=int, default=0)
    parser.add_argument("--crash", help="the crash model [default: the simulator's]")
    args = parser.parse_args(argv)
    open_c, wall_c = clearances(args.maps, args.first)
    print(f"held-out maps {args.first}..{args.first + args.maps - 1}, 600 s, crash model "
          f"{args.crash or 'default'}; median start clearance: open {open_c:.2f} m, wall {wall_c:.2f} m")
    print(table(measure(args.maps, args.first, args.crash)))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
