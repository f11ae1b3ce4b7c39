"""Arenas: the `Map` data type, its JSON file format, the helpers the map generators share, and the map-seed
scheme (SPEC 4). Each task's map generator lives in its task module (gebt.tasks.wall_following's random room,
gebt.tasks.navigation's nine rooms).

A map is plain data: the room size, every wall as a line segment (the four room walls included), every round
obstacle as a circle, and the start pose. The simulator reads nothing else, so any map a user writes by hand
flies the same way as a generated one. A map also records its task (files without one are wall-following
maps) and, for arenas made of rooms (the navigation task's nine rooms), the room grid and its doorways
(`RoomGrid`), which metrics and figures read; the walls alone decide the flight.

Seeds: held-out (evaluation) maps use seeds below 2**32, by default 0..N-1; training maps use
`training_seed(run_seed, generation, index)`, which is always >= 2**32 and distinct for every triple, so an
evolution never trains on an evaluation map.
"""

from __future__ import annotations

import hashlib
import json
import math
import os
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from .errors import GebtError

START_CLEARANCE = 0.5  # generated start poses keep this distance from everything
BODY_RADIUS = 0.07  # SPEC 2; a move closer than this to an obstacle is a collision
MIN_START_CLEARANCE = 0.1  # a loaded map's start must be at least this far from everything (body + 3 cm)
HELD_OUT_LIMIT = 2**32
MAP_FORMAT = "gebt-map"
MAP_VERSION = 1
DEFAULT_TASK = "wall-following"  # the task of a map file that names none (files from before tasks)
# The crash model a flight or run flies when none is named: a real Crazyflie that touches a wall falls, and under
# `block` evolution learns to bump along walls (docs/crash.md). A run folder whose config.toml names none was
# written before the crash models existed, when every flight was `block`: read so, it keeps its results.
DEFAULT_CRASH = "stop"
RECORDED_CRASH = "block"
CRASH_MODEL_NAMES = ("block", "stop", "hold", "predict")  # gebt.sim.simulation.CRASH_MODELS: their kernel codes


@dataclass(frozen=True, eq=False)
class Map:
    """An arena. `segments` rows are (x0, y0, x1, y1), `circles` rows (cx, cy, r), `start` is (x, y, psi).
    `seed` is the generator seed (None for a hand-made map); `generator` names the generator; `task` the task
    the map is for; `rooms` the room grid of an arena made of rooms (None otherwise); `start_placement` how a
    task with several start placements placed the start (the navigation task: "wall" or "open"; None for a
    task with one)."""

    width: float
    height: float
    segments: np.ndarray
    circles: np.ndarray
    start: tuple
    seed: int | None = None
    generator: str = "custom"
    task: str = DEFAULT_TASK
    rooms: "RoomGrid | None" = None
    start_placement: str | None = None

    def __post_init__(self):
        seg = np.array(self.segments, dtype=np.float64).reshape(-1, 4) if len(self.segments) else np.zeros((0, 4))
        cir = np.array(self.circles, dtype=np.float64).reshape(-1, 3) if len(self.circles) else np.zeros((0, 3))
        seg.setflags(write=False)
        cir.setflags(write=False)
        object.__setattr__(self, "segments", seg)
        object.__setattr__(self, "circles", cir)
        object.__setattr__(self, "start", tuple(float(v) for v in self.start))
        object.__setattr__(self, "width", float(self.width))
        object.__setattr__(self, "height", float(self.height))
        if self.seed is not None:
            object.__setattr__(self, "seed", int(self.seed))
        _validate(self)

    @property
    def noise_key(self) -> int:
        """The integer that, with the noise seed, seeds an episode's noise stream: the generator seed, or for
        a hand-made map a stable hash of its geometry (so the same file always gets the same noise)."""
        if self.seed is not None:
            return self.seed % 2**64
        h = hashlib.sha256(np.ascontiguousarray(self.segments).tobytes()
                           + np.ascontiguousarray(self.circles).tobytes()
                           + np.array(self.start + (self.width, self.height)).tobytes())
        return int.from_bytes(h.digest()[:8], "little")

    def clearance(self, x: float, y: float) -> float:
        """Distance from the point to the nearest wall or obstacle surface (negative inside a circle)."""
        return point_clearance(self.segments, self.circles, x, y)

    def is_room_wall(self) -> np.ndarray:
        """Which segments lie on the room's border (walls seen from one side only)."""
        s = self.segments
        on = lambda a, b, v: np.isclose(a, v) & np.isclose(b, v)  # noqa: E731
        return (on(s[:, 0], s[:, 2], 0.0) | on(s[:, 0], s[:, 2], self.width)
                | on(s[:, 1], s[:, 3], 0.0) | on(s[:, 1], s[:, 3], self.height))

    def to_dict(self) -> dict:
        """The map as a map file's JSON object (`map_from_dict` reads it back)."""
        d = {
            "format": MAP_FORMAT, "version": MAP_VERSION, "task": self.task, "generator": self.generator,
            "seed": self.seed, "width": self.width, "height": self.height,
            "segments": self.segments.tolist(), "circles": self.circles.tolist(), "start": list(self.start),
        }
        if self.rooms is not None:
            d["rooms"] = self.rooms.to_dict()
        if self.start_placement is not None:
            d["start_placement"] = self.start_placement
        return d

    def same_as(self, other: "Map") -> bool:
        """Whether `other` is the same arena: size, walls, obstacles, start, task and rooms (not its generator or seed)."""
        return (self.width == other.width and self.height == other.height and self.start == other.start
                and self.segments.shape == other.segments.shape and np.array_equal(self.segments, other.segments)
                and self.circles.shape == other.circles.shape and np.array_equal(self.circles, other.circles)
                and self.task == other.task
                and (self.rooms is None) == (other.rooms is None)
                and (self.rooms is None or self.rooms.same_as(other.rooms)))


@dataclass(frozen=True, eq=False)
class RoomGrid:
    """Rooms on a grid: columns between `x_edges` (0 .. width), rows between `y_edges` (0 .. height),
    numbered row by row from the south-west (room = row x columns + column: 0 is the SW room). `doorways`
    rows are (room_a, room_b, x0, y0, x1, y1): the gap, on their shared wall line, joining two adjacent rooms
    (room_a < room_b)."""

    x_edges: tuple
    y_edges: tuple
    doorways: np.ndarray

    def __post_init__(self):
        object.__setattr__(self, "x_edges", tuple(float(v) for v in self.x_edges))
        object.__setattr__(self, "y_edges", tuple(float(v) for v in self.y_edges))
        d = np.array(self.doorways, dtype=np.float64).reshape(-1, 6) if len(self.doorways) else np.zeros((0, 6))
        d.setflags(write=False)
        object.__setattr__(self, "doorways", d)

    @property
    def columns(self) -> int:
        return len(self.x_edges) - 1

    @property
    def n_rooms(self) -> int:
        return self.columns * (len(self.y_edges) - 1)

    def room_of(self, x, y):
        """The room number of each point (an array for arrays); a point on an inner wall line belongs to the
        room east or north of it, the outer walls to the rooms inside them."""
        cx = np.clip(np.searchsorted(self.x_edges, x, side="right") - 1, 0, self.columns - 1)
        cy = np.clip(np.searchsorted(self.y_edges, y, side="right") - 1, 0, len(self.y_edges) - 2)
        room = cy * self.columns + cx
        return int(room) if np.ndim(room) == 0 else room

    def bounds(self, room: int) -> tuple[float, float, float, float]:
        """(x_lo, y_lo, x_hi, y_hi) of a room."""
        row, col = divmod(int(room), self.columns)
        return self.x_edges[col], self.y_edges[row], self.x_edges[col + 1], self.y_edges[row + 1]

    def to_dict(self) -> dict:
        return {"x_edges": list(self.x_edges), "y_edges": list(self.y_edges),
                "doorways": [[int(a), int(b), x0, y0, x1, y1] for a, b, x0, y0, x1, y1 in self.doorways.tolist()]}

    def same_as(self, other: "RoomGrid") -> bool:
        return (self.x_edges == other.x_edges and self.y_edges == other.y_edges
                and self.doorways.shape == other.doorways.shape and np.array_equal(self.doorways, other.doorways))


def point_clearance(segments: np.ndarray, circles: np.ndarray, x: float, y: float) -> float:
    """The distance (m) from (x, y) to the nearest wall segment or obstacle circle's edge."""
    best = math.inf
    for x0, y0, x1, y1 in segments:
        ex, ey = x1 - x0, y1 - y0
        s = ((x - x0) * ex + (y - y0) * ey) / (ex * ex + ey * ey)
        s = min(1.0, max(0.0, s))
        best = min(best, math.hypot(x - x0 - s * ex, y - y0 - s * ey))
    for cx, cy, r in circles:
        best = min(best, math.hypot(x - cx, y - cy) - r)
    return best


def _validate(m: Map) -> None:
    name = f"map ({m.generator}{'' if m.seed is None else f' seed {m.seed}'})"
    if not (math.isfinite(m.width) and math.isfinite(m.height) and m.width > 0 and m.height > 0):
        raise GebtError(f"{name}: width and height must be positive numbers")
    if not np.all(np.isfinite(m.segments)) or not np.all(np.isfinite(m.circles)):
        raise GebtError(f"{name}: segment and circle coordinates must be finite numbers")
    if len(m.start) != 3 or not all(math.isfinite(v) for v in m.start):
        raise GebtError(f"{name}: the start pose must be three finite numbers x, y, psi")
    lengths = np.hypot(m.segments[:, 2] - m.segments[:, 0], m.segments[:, 3] - m.segments[:, 1])
    if np.any(lengths < 1e-6):
        i = int(np.argmax(lengths < 1e-6))
        raise GebtError(f"{name}: segment {i} has zero length")
    if np.any(m.circles[:, 2] <= 0):
        i = int(np.argmax(m.circles[:, 2] <= 0))
        raise GebtError(f"{name}: circle {i} has a radius that is not positive")
    if len(m.segments) + len(m.circles) == 0:
        raise GebtError(f"{name}: it has no walls")
    # the room's size is its walls' extent: plots, the coverage of room walls and the start check read it
    xs = np.concatenate([m.segments[:, [0, 2]].ravel(), m.circles[:, 0] - m.circles[:, 2], m.circles[:, 0] + m.circles[:, 2]])
    ys = np.concatenate([m.segments[:, [1, 3]].ravel(), m.circles[:, 1] - m.circles[:, 2], m.circles[:, 1] + m.circles[:, 2]])
    tol = 1e-9 * max(1.0, m.width, m.height)
    if xs.min() < -tol or ys.min() < -tol or xs.max() > m.width + tol or ys.max() > m.height + tol:
        raise GebtError(f"{name}: walls or obstacles reach outside the {m.width:g} x {m.height:g} m room")
    if xs.min() > tol or ys.min() > tol or xs.max() < m.width - tol or ys.max() < m.height - tol:
        raise GebtError(f"{name}: the walls span {xs.max() - xs.min():g} x {ys.max() - ys.min():g} m, not the "
                        f"declared {m.width:g} x {m.height:g} m room (from 0, 0)")
    x, y, _ = m.start
    if not (0 < x < m.width and 0 < y < m.height):
        raise GebtError(f"{name}: the start position ({x:g}, {y:g}) is outside the {m.width:g} x {m.height:g} m room")
    c = m.clearance(x, y)
    if c < MIN_START_CLEARANCE:
        where = "inside an obstacle" if c < 0 else f"only {c:.3f} m from an obstacle"
        raise GebtError(f"{name}: the start position ({x:g}, {y:g}) is {where} "
                        f"(it must be at least {MIN_START_CLEARANCE} m clear)")
    if not isinstance(m.task, str) or not m.task:
        raise GebtError(f"{name}: the task must be a name")
    if m.rooms is not None:
        _validate_rooms(m, name)
    if m.start_placement is not None and not (isinstance(m.start_placement, str) and m.start_placement):
        raise GebtError(f"{name}: the start placement must be a name")


def _validate_rooms(m: Map, name: str) -> None:
    """The room grid spans the map, and every doorway is an open gap in the wall between two adjacent rooms."""
    g = m.rooms
    for axis, edges, size in (("x", g.x_edges, m.width), ("y", g.y_edges, m.height)):
        if len(edges) < 2 or not all(math.isfinite(v) for v in edges):
            raise GebtError(f"{name}: rooms: {axis}_edges must be at least two finite numbers")
        if edges[0] != 0.0 or abs(edges[-1] - size) > 1e-9 * max(1.0, size):
            raise GebtError(f"{name}: rooms: {axis}_edges must run from 0 to the room's {size:g} m")
        if any(b <= a for a, b in zip(edges, edges[1:])):
            raise GebtError(f"{name}: rooms: {axis}_edges must increase")
    if not np.all(np.isfinite(g.doorways)):
        raise GebtError(f"{name}: rooms: doorway rows must be finite numbers")
    tol = 1e-9 * max(1.0, m.width, m.height)
    for i, (a, b, x0, y0, x1, y1) in enumerate(g.doorways.tolist()):
        where = f"{name}: rooms: doorway {i}"
        if not (a == int(a) and b == int(b) and 0 <= a < b < g.n_rooms):
            raise GebtError(f"{where}: rooms {a:g} and {b:g} are not two rooms 0..{g.n_rooms - 1}, smaller first")
        ra, rb = g.bounds(int(a)), g.bounds(int(b))
        if b - a == 1 and int(a) % g.columns != g.columns - 1:  # east neighbours: a gap on x = edge
            line, lo, hi, on = ra[2], max(ra[1], rb[1]), min(ra[3], rb[3]), (x0, x1)
            span = (y0, y1)
        elif b - a == g.columns:  # north neighbours: a gap on y = edge
            line, lo, hi, on = ra[3], max(ra[0], rb[0]), min(ra[2], rb[2]), (y0, y1)
            span = (x0, x1)
        else:
            raise GebtError(f"{where}: rooms {int(a)} and {int(b)} are not adjacent")
        if abs(on[0] - line) > tol or abs(on[1] - line) > tol:
            raise GebtError(f"{where}: the gap is not on the wall between rooms {int(a)} and {int(b)}")
        if not (lo - tol <= min(span) < max(span) <= hi + tol):
            raise GebtError(f"{where}: the gap does not lie within the wall between rooms {int(a)} and {int(b)}")
        mx, my = (x0 + x1) / 2, (y0 + y1) / 2
        if point_clearance(m.segments, np.zeros((0, 3)), mx, my) < 1e-6:
            raise GebtError(f"{where}: a wall closes the gap at ({mx:g}, {my:g})")


# --- file format -----------------------------------------------------------------------------------------


def save_map(m: Map, path: str | os.PathLike) -> Path:
    """Write `m` as a map file (JSON), atomically; `load_map` reads it back."""
    from .fileio import write_json

    return write_json(path, m.to_dict())


def map_from_dict(d, source: str = "<map>") -> Map:
    """The Map of a map file's JSON object, checked field by field (GebtError naming `source` and the field)."""
    def fail(reason: str):
        raise GebtError(f"{source}: {reason}")

    if not isinstance(d, dict):
        fail("a map file holds a JSON object")
    if d.get("format") != MAP_FORMAT:
        fail(f"not a gebt map (its \"format\" must be \"{MAP_FORMAT}\")")
    if d.get("version") != MAP_VERSION:
        fail(f"map format version {d.get('version')!r} is not supported (this gebt reads version {MAP_VERSION})")
    for key in ("width", "height", "segments", "circles", "start"):
        if key not in d:
            fail(f"the key \"{key}\" is missing")

    def number(v, what):
        if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
            fail(f"{what} must be a finite number, not {json.dumps(v)}")
        return float(v)

    def rows(key, n):
        value = d[key]
        if not isinstance(value, list):
            fail(f"\"{key}\" must be a list of [{n} numbers] rows")
        out = []
        for i, row in enumerate(value):
            if not isinstance(row, list) or len(row) != n:
                fail(f"{key}[{i}] must be a list of {n} numbers")
            out.append([number(v, f"{key}[{i}]") for v in row])
        return np.array(out, dtype=np.float64).reshape(-1, n)

    width, height = number(d["width"], "width"), number(d["height"], "height")
    segments, circles = rows("segments", 4), rows("circles", 3)
    start = d["start"]
    if not isinstance(start, list) or len(start) != 3:
        fail("\"start\" must be [x, y, psi]")
    start = tuple(number(v, "start") for v in start)
    seed = d.get("seed")
    if seed is not None and (isinstance(seed, bool) or not isinstance(seed, int) or seed < 0):
        fail("\"seed\" must be a non-negative integer or null")
    generator = d.get("generator", "custom")
    if not isinstance(generator, str):
        fail("\"generator\" must be a string")
    task = d.get("task", DEFAULT_TASK)
    from .tasks import MAP_GENERATORS  # gebt.tasks reads gebt.world: imported when a file is read

    if task not in MAP_GENERATORS:
        fail(f"unknown task {json.dumps(task)} (tasks: {', '.join(MAP_GENERATORS)})")
    rooms = d.get("rooms")
    if rooms is not None:
        if not isinstance(rooms, dict) or set(rooms) != {"x_edges", "y_edges", "doorways"}:
            fail("\"rooms\" must be an object with the keys x_edges, y_edges and doorways")
        edges = {}
        for key in ("x_edges", "y_edges"):
            if not isinstance(rooms[key], list):
                fail(f"rooms.{key} must be a list of numbers")
            edges[key] = [number(v, f"rooms.{key}") for v in rooms[key]]
        doorways = rooms["doorways"]
        if not isinstance(doorways, list):
            fail("rooms.doorways must be a list of [room_a, room_b, x0, y0, x1, y1] rows")
        for i, row in enumerate(doorways):
            if not isinstance(row, list) or len(row) != 6:
                fail(f"rooms.doorways[{i}] must be a list of 6 numbers [room_a, room_b, x0, y0, x1, y1]")
            for v in row[:2]:
                if isinstance(v, bool) or not isinstance(v, int):
                    fail(f"rooms.doorways[{i}]: the two rooms must be integers, not {json.dumps(v)}")
            [number(v, f"rooms.doorways[{i}]") for v in row[2:]]
        rooms = RoomGrid(edges["x_edges"], edges["y_edges"], np.array(doorways, dtype=np.float64).reshape(-1, 6))
    # a navigation map file written before start placements were named had the open-floor start
    from .tasks import TASKS

    placements, placement = TASKS[task].starts, None
    if len(placements) > 1:
        placement = d.get("start_placement", TASKS[task].recorded_start)
        if placement not in placements:
            fail(f"\"start_placement\" must be one of {', '.join(json.dumps(p) for p in placements)}, "
                 f"not {json.dumps(placement)}")
    elif "start_placement" in d:
        fail(f"\"start_placement\" is for tasks with several start placements, not the {task} task")
    try:
        return Map(width, height, segments, circles, start, seed, generator, task, rooms, placement)
    except GebtError as e:
        fail(str(e))


def load_map(path: str | os.PathLike) -> Map:
    """Read a map file; a malformed file, or a start pose inside or too close to an obstacle, raises
    GebtError with the reason."""
    from .fileio import read_text

    path = Path(path)
    try:
        d = json.loads(read_text(path, "map file"))
    except json.JSONDecodeError as e:
        raise GebtError(f"{path}: not valid JSON ({e.msg} at line {e.lineno})")
    return map_from_dict(d, str(path))


# --- what the generators share (each task's generator is in its module under gebt.tasks) ------------------


def room_walls(width: float, height: float) -> list:
    """The four walls (x0, y0, x1, y1) of a width x height room with a corner at the origin."""
    return [[0.0, 0.0, width, 0.0], [width, 0.0, width, height], [width, height, 0.0, height],
            [0.0, height, 0.0, 0.0]]


# the wall-following room's generator and constants moved to gebt.tasks.wall_following; read here they still work
_MOVED = ("ROOM", "QUADRANT_MARGIN", "OBSTACLE_TYPES", "empty_room", "random_room")


def __getattr__(name):
    if name in _MOVED:  # imported on use: gebt.tasks reads gebt.world
        from .tasks import wall_following

        return getattr(wall_following, name)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


def _check_seed(seed) -> int:
    if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)) or seed < 0:
        raise GebtError(f"a map seed is a non-negative integer, not {seed!r}")
    return int(seed)


# --- seeds -----------------------------------------------------------------------------------------------

_M63 = (1 << 63) - 1


def _mix63(z: int) -> int:
    """A bijection on 63-bit integers (xor-shifts and odd multipliers are invertible mod 2**63)."""
    z &= _M63
    z = ((z ^ (z >> 31)) * 0x7FB5D329728EA185) & _M63
    z = ((z ^ (z >> 27)) * 0x41D3B8F3E0C5A87B) & _M63
    return z ^ (z >> 33)


def training_seed(run_seed: int, generation: int, index: int = 0) -> int:
    """The seed of the index-th training map of `generation` in the run seeded `run_seed`: always >= 2**32
    (never a held-out map) and distinct for every (run_seed < 2**32, generation < 2**20, index < 2**11),
    since it is 2**32 plus a bijective mix of the three packed into 63 bits."""
    for name, value, bits in (("run seed", run_seed, 32), ("generation", generation, 20), ("map index", index, 11)):
        if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or not 0 <= value < 2**bits:
            raise GebtError(f"{name} must be an integer in 0..2**{bits}-1, not {value!r}")
    packed = (int(run_seed) << 31) | (int(generation) << 11) | int(index)
    return HELD_OUT_LIMIT + _mix63(packed)


def held_out_seeds(n: int, first: int = 0) -> list[int]:
    """The held-out map seeds first .. first + n - 1 (a comparison's maps, never a training generation's)."""
    if first < 0 or first + n > HELD_OUT_LIMIT:
        raise GebtError(f"held-out map seeds lie in 0..2**32-1, not {first}..{first + n - 1}")
    return list(range(first, first + n))
