"""The exploration-and-return navigation task (thesis section III-F, SPEC 11): its nine-room arenas, and the
pure-Python reference of its sensors, fitness and metrics that a kernel will be tested against.

Not yet flown: gebt.kernel has no navigation branch, so the task is not in gebt.tasks.TASKS; its map
generator is (`gebt map --task navigation`). docs/navigation.md lists every choice the SPEC leaves open.

Arena (`nine_rooms`): 18 x 18 m, a 3 x 3 grid of rooms whose column widths and row heights are drawn in
[4, 8] m; the 12 interior wall pieces between adjacent rooms each have one doorway or none: the pieces of a
uniform random spanning tree of the room graph always (every room reachable), every other piece with
probability 0.4. A piece with a doorway is two wall segments. The start (and the radio beacon) lies in the
south-west room, room 0.
"""

from __future__ import annotations

import math

import numpy as np

from ..errors import GebtError
from ..sensors import EXPLORATION
from ..world import START_CLEARANCE, Map, RoomGrid, _check_seed, point_clearance, room_walls

TASK_NAME = "navigation"
GENERATOR = "nine-rooms"
SENSORS = EXPLORATION  # front, left, right, d_left, d_right, rssi_direction, wall_direction
DURATION = 600.0  # s
HALF_TIME = 300.0  # s: exploring before, returning from here on

ARENA = 18.0  # m, the arena is ARENA x ARENA
GRID = 3  # rooms per row and per column
ROOM_SIZE = (4.0, 8.0)  # m, every column width and row height
DOOR_WIDTH = (0.8, 1.5)  # m
DOOR_END_CLEARANCE = 0.3  # m, a doorway keeps this far from its wall piece's ends
EXTRA_DOOR_P = 0.4  # the chance of a doorway in a piece off the spanning tree
START_ROOM = 0  # the south-west room


def pieces(grid: int = GRID) -> list[tuple[int, int]]:
    """The interior wall pieces as (room_a, room_b) pairs of adjacent rooms, room_a < room_b, in the
    generator's order: by room_a, its east neighbour before its north one."""
    out = []
    for a in range(grid * grid):
        row, col = divmod(a, grid)
        if col < grid - 1:
            out.append((a, a + 1))
        if row < grid - 1:
            out.append((a, a + grid))
    return out


def _sizes(rng: np.random.Generator) -> tuple[float, float, float]:
    """Three sizes in ROOM_SIZE summing to ARENA: the first two drawn, the third the rest, redrawn until it
    is in range too."""
    lo, hi = ROOM_SIZE
    while True:
        a, b = rng.uniform(lo, hi), rng.uniform(lo, hi)
        if lo <= ARENA - a - b <= hi:
            return a, b, ARENA - a - b


def spanning_tree(rng: np.random.Generator, grid: int = GRID) -> set[tuple[int, int]]:
    """A uniform random spanning tree of the grid's room graph (Aldous-Broder: a random walk from a random
    room; the edge by which the walk first enters a room is a tree edge)."""
    neighbours = {a: [] for a in range(grid * grid)}
    for a, b in pieces(grid):
        neighbours[a].append(b)
        neighbours[b].append(a)
    here = int(rng.integers(grid * grid))
    seen, tree = {here}, set()
    while len(seen) < grid * grid:
        nxt = neighbours[here][int(rng.integers(len(neighbours[here])))]
        if nxt not in seen:
            seen.add(nxt)
            tree.add((min(here, nxt), max(here, nxt)))
        here = nxt
    return tree


def nine_rooms(seed: int) -> Map:
    """The nine-room arena of SPEC 11, a pure function of `seed` (numpy's PCG64 generator). Draws in a fixed
    order: column widths, row heights (each pair redrawn until the third size is in range), the spanning
    tree's walk, one coin for each piece off the tree (in `pieces` order), each doorway's width then its
    offset along its piece (in `pieces` order), start positions in the south-west room until one has
    0.5 m clearance, the heading."""
    seed = _check_seed(seed)
    rng = np.random.default_rng(seed)
    w, h = _sizes(rng), _sizes(rng)
    xs = (0.0, w[0], w[0] + w[1], ARENA)
    ys = (0.0, h[0], h[0] + h[1], ARENA)
    tree = spanning_tree(rng)
    door = {p: p in tree or bool(rng.random() < EXTRA_DOOR_P) for p in pieces()}  # tree pieces draw no coin
    segments, doorways = room_walls(ARENA, ARENA), []
    for a, b in pieces():
        ra, ca = divmod(a, GRID)
        east = b == a + 1
        line = xs[ca + 1] if east else ys[ra + 1]  # the wall line between the two rooms
        lo, hi = (ys[ra], ys[ra + 1]) if east else (xs[ca], xs[ca + 1])  # the piece's extent along it
        at = (lambda s: (line, s)) if east else (lambda s: (s, line))  # noqa: E731
        if not door[(a, b)]:
            segments.append([*at(lo), *at(hi)])
            continue
        width = rng.uniform(*DOOR_WIDTH)
        g0 = lo + rng.uniform(DOOR_END_CLEARANCE, hi - lo - DOOR_END_CLEARANCE - width)
        g1 = g0 + width
        segments += [[*at(lo), *at(g0)], [*at(g1), *at(hi)]]
        doorways.append([a, b, *at(g0), *at(g1)])
    seg = np.array(segments)
    x_lo, y_lo, x_hi, y_hi = xs[0], ys[0], xs[1], ys[1]  # room 0
    for _ in range(10000):
        x, y = rng.uniform(x_lo, x_hi), rng.uniform(y_lo, y_hi)
        if point_clearance(seg, np.zeros((0, 3)), x, y) >= START_CLEARANCE:
            break
    else:  # cannot happen: the room is at least 4 x 4 m
        raise GebtError(f"nine rooms {seed}: no start position with {START_CLEARANCE} m clearance")
    psi = rng.uniform(-math.pi, math.pi)
    return Map(ARENA, ARENA, seg, [], (x, y, psi), seed, GENERATOR, TASK_NAME, RoomGrid(xs, ys, doorways))


def beacon(m: Map) -> tuple[float, float]:
    """The radio beacon's position: the start (SPEC 11)."""
    return m.start[0], m.start[1]


def reachable_rooms(grid: RoomGrid, start: int = START_ROOM) -> set[int]:
    """The rooms reachable from `start` through doorways."""
    links: dict[int, set[int]] = {r: set() for r in range(grid.n_rooms)}
    for a, b, *_ in grid.doorways.tolist():
        links[int(a)].add(int(b))
        links[int(b)].add(int(a))
    seen, todo = {start}, [start]
    while todo:
        for nxt in links[todo.pop()] - seen:
            seen.add(nxt)
            todo.append(nxt)
    return seen


def describe(m: Map) -> list[str]:
    """Lines describing a map of rooms: size, rooms, doorways, start, beacon (`gebt map --task navigation`)."""
    g = m.rooms
    lines = [f"{m.generator}{'' if m.seed is None else f' seed {m.seed}'} ({m.task}): {m.width:g} x {m.height:g} m, "
             f"{len(m.segments)} segments (4 room walls), {len(g.doorways)} doorways"]
    widths = [b - a for a, b in zip(g.x_edges, g.x_edges[1:])]
    heights = [b - a for a, b in zip(g.y_edges, g.y_edges[1:])]
    lines.append("columns (m, west to east): " + " ".join(f"{v:.3f}" for v in widths))
    lines.append("rows (m, south to north): " + " ".join(f"{v:.3f}" for v in heights))
    for a, b, x0, y0, x1, y1 in g.doorways.tolist():
        lines.append(f"doorway rooms {int(a)}-{int(b)}: ({x0:.3f}, {y0:.3f})-({x1:.3f}, {y1:.3f}), "
                     f"{math.hypot(x1 - x0, y1 - y0):.3f} m wide")
    x, y, psi = m.start
    lines.append(f"start x={x:.3f} y={y:.3f} psi={psi:.3f} (room {g.room_of(x, y)})")
    bx, by = beacon(m)
    lines.append(f"beacon x={bx:.3f} y={by:.3f} (at the start)")
    return lines

