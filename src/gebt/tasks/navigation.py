"""The exploration-and-return navigation task (thesis section III-F, SPEC 11): its nine-room arenas, its sensor
sets (the thesis's seven, `EXPLORATION`, and `EXTENDED`), the pure-Python reference of its sensors, fitness and
metrics (flown whole by gebt.sim.reference as `NavigationReference`), the kernel hooks gebt.sim.kernel inlines for it
(tested against those references), and its `Task`: summary columns, the coming-home table, outcome text,
the sensor rows of a recorded episode, baseline trees and the drawing of its rooms, doorways and beacon.
docs/navigation.md lists every choice the SPEC leaves open.

Arena (`nine_rooms`): 18 x 18 m, a 3 x 3 grid of rooms whose column widths and row heights are drawn in
[4, 8] m; the 12 interior wall pieces between adjacent rooms each have one doorway or none: the pieces of a
uniform random spanning tree of the room graph always (every room reachable), every other piece with
probability 0.4. A piece with a doorway is two wall segments. The start (and the radio beacon) lies in the
south-west room, room 0: by default on the wall-following band (`start="wall"`: 0.3-0.5 m from one of its
walls, at least 0.5 m from every other wall, corner and doorway post, heading along that wall with the wall
on the left), or on the open floor (`start="open"`: at least 0.5 m from every wall, heading uniform; SPEC
11's first reading, and what every map and run folder that names no placement was made with).
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from ..sim import numba_cache
from ..errors import GebtError
from ..sim.layout import L_FITNESS, L_LIVE, L_U, L_V, L_X, L_Y, N_TRAJ, R_FRONT, R_LEFT, R_RIGHT, R_TASK, SENS_RSSI, \
    VECTOR_MIN, TaskHooks
from ..objectives import LESS, MORE, WHOLE_EPISODE, Metric
from ..sensors import Sensor, SensorSet, change_sensor, range_sensor
from ..world import START_CLEARANCE, Map, RoomGrid, _check_seed, point_clearance, room_walls
from .task import Task, TaskReference
from .wall_following import change as change_ring
from .wall_following import changes, recent_change

TASK_NAME = "navigation"
GENERATOR = "nine-rooms"
_THESIS_SEVEN = (
    range_sensor("front"),
    range_sensor("left"),
    range_sensor("right"),
    change_sensor("d_left"),
    change_sensor("d_right"),
    Sensor("rssi_direction", -1.0, 1.0, True, ""),
    Sensor("wall_direction", -1.0, 1.0, True, ""),
)

# the thesis's seven, its RSSI_direction the second difference of 1 s means (SPEC 11)
EXPLORATION = SensorSet("exploration", _THESIS_SEVEN, "second-difference", 1.0)

# issue 23: the seven (their indices kept, so a thesis tree reads the same here), rssi_direction the sign of
# the first difference of two 2 s means (the window tools/rssi_bearing.py measured best against the next
# second's change of distance), then the mean RSSI of the last 2 s in dBm (about 0.3 m to 30 m through walls)
# and 0 while exploring, 1 while returning
EXTENDED = SensorSet(
    "extended",
    (*_THESIS_SEVEN, Sensor("rssi_level", -80.0, -30.0, False, "dBm"), Sensor("returning", 0.0, 1.0, False, "")),
    "first-difference", 2.0,
)

SENSORS = EXPLORATION  # front, left, right, d_left, d_right, rssi_direction, wall_direction
SENSOR_SETS = (EXPLORATION, EXTENDED)  # the default first; `extended` adds rssi_level and returning
DURATION = 600.0  # s
HALF_TIME = 300.0  # s: exploring before, returning from here on

ARENA = 18.0  # m, the arena is ARENA x ARENA
GRID = 3  # rooms per row and per column
ROOM_SIZE = (4.0, 8.0)  # m, every column width and row height
DOOR_WIDTH = (0.8, 1.5)  # m
DOOR_END_CLEARANCE = 0.3  # m, a doorway keeps this far from its wall piece's ends
EXTRA_DOOR_P = 0.4  # the chance of a doorway in a piece off the spanning tree
START_ROOM = 0  # the south-west room
# start placements (docs/navigation.md#start-placement): the first is the default; a map file, run folder or
# comparison that names none was made before placements existed, with the open-floor start
START_PLACEMENTS = ("wall", "open")
DEFAULT_START = "wall"
RECORDED_START = "open"
BAND = (0.3, 0.5)  # m: a wall start's distance from its wall (the wall-following band around 0.4 m)
BAND_CLEARANCE = 0.5  # m: and from every other wall, corner and doorway post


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


def check_start(start) -> str:
    """A start placement's name, checked (GebtError naming the choices)."""
    if start not in START_PLACEMENTS:
        raise GebtError(f"the start placement must be one of {', '.join(START_PLACEMENTS)}, not {start!r}")
    return start


def nine_rooms(seed: int, start: str = DEFAULT_START) -> Map:
    """The nine-room arena of SPEC 11, a pure function of `seed` (numpy's PCG64 generator) and the start
    placement. Draws in a fixed order: column widths, row heights (each pair redrawn until the third size is
    in range), the spanning tree's walk, one coin for each piece off the tree (in `pieces` order), each
    doorway's width then its offset along its piece (in `pieces` order); then the start: `open`, positions
    in the south-west room until one has 0.5 m clearance, then the heading; `wall`, positions in that room
    until one is on the wall-following band (`band_pose`), its heading along its wall. The walls of a seed
    are the same under both placements."""
    seed = _check_seed(seed)
    start = check_start(start)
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
    grid = RoomGrid(xs, ys, doorways)
    pose = _open_start(rng, seg, xs, ys, seed) if start == "open" else _wall_start(rng, seg, grid, seed)
    return Map(ARENA, ARENA, seg, [], pose, seed, GENERATOR, TASK_NAME, grid, start)


def _open_start(rng: np.random.Generator, seg: np.ndarray, xs, ys, seed: int) -> tuple[float, float, float]:
    """SPEC 11's first reading: uniform in room 0 until 0.5 m from every wall, the heading U(-pi, pi)."""
    x_lo, y_lo, x_hi, y_hi = xs[0], ys[0], xs[1], ys[1]  # room 0
    for _ in range(10000):
        x, y = rng.uniform(x_lo, x_hi), rng.uniform(y_lo, y_hi)
        if point_clearance(seg, np.zeros((0, 3)), x, y) >= START_CLEARANCE:
            break
    else:  # cannot happen: the room is at least 4 x 4 m
        raise GebtError(f"nine rooms {seed}: no start position with {START_CLEARANCE} m clearance")
    return x, y, rng.uniform(-math.pi, math.pi)


def _wall_start(rng: np.random.Generator, seg: np.ndarray, grid: RoomGrid, seed: int) -> tuple[float, float, float]:
    """Uniform in room 0 until a position is on the band (`band_pose`): uniform over the band's area."""
    lines, n_walls = band_lines(seg, grid), len(seg)
    x_lo, y_lo, x_hi, y_hi = grid.bounds(START_ROOM)
    for _ in range(100000):  # about one draw in ten is on the band of a 4-8 m room
        x, y = rng.uniform(x_lo, x_hi), rng.uniform(y_lo, y_hi)
        pose = band_pose(lines, n_walls, x, y)
        if pose is not None:
            return pose
    raise GebtError(f"nine rooms {seed}: no start position on the wall-following band")  # cannot happen


def band_lines(segments: np.ndarray, grid: RoomGrid) -> np.ndarray:
    """The lines a wall start keeps its distances from: every wall segment, then every doorway's gap as if
    closed (so a start keeps 0.5 m from a doorway's opening, not only from its posts)."""
    gaps = grid.doorways[:, 2:6] if len(grid.doorways) else np.zeros((0, 4))
    return np.vstack([np.asarray(segments, dtype=np.float64).reshape(-1, 4), gaps])


def band_pose(lines: np.ndarray, n_walls: int, x: float, y: float) -> tuple[float, float, float] | None:
    """The wall start at (x, y), or None when (x, y) is not on the band: its nearest line (`band_lines`, the
    first `n_walls` of them walls, the rest doorways' openings) must be a wall segment BAND (0.3-0.5 m) away, with the foot of the perpendicular inside it and both of its
    ends (corners, doorway posts) at least 0.5 m away, and every other line at least 0.5 m away. The heading
    is along that wall, with the wall on the left (the side the thesis's trees and SGBA follow first)."""
    best, best_i, best_s, others = math.inf, -1, 0.0, math.inf
    for i, (x0, y0, x1, y1) in enumerate(lines.tolist()):
        ex, ey = x1 - x0, y1 - y0
        s = ((x - x0) * ex + (y - y0) * ey) / (ex * ex + ey * ey)
        c = min(1.0, max(0.0, s))
        d = math.hypot(x - x0 - c * ex, y - y0 - c * ey)
        if d < best:
            best, best_i, best_s, others = d, i, s, min(others, best)
        else:
            others = min(others, d)
    x0, y0, x1, y1 = lines[best_i].tolist()
    if not (best_i < n_walls and BAND[0] <= best <= BAND[1] and 0.0 < best_s < 1.0 and others >= BAND_CLEARANCE
            and math.hypot(x - x0, y - y0) >= BAND_CLEARANCE and math.hypot(x - x1, y - y1) >= BAND_CLEARANCE):
        return None
    ex, ey = x1 - x0, y1 - y0
    # the wall is on the left of heading (ex, ey) when it lies toward (-ey, ex) from the point
    on_left = (x0 - x) * -ey + (y0 - y) * ex > 0.0
    psi = math.atan2(ey, ex) if on_left else math.atan2(-ey, -ex)
    return x, y, psi + 2.0 * math.pi if psi <= -math.pi else psi  # in (-pi, pi], as the kernel keeps it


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
    placed = "" if m.start_placement is None else f", {m.start_placement} start"
    lines.append(f"start x={x:.3f} y={y:.3f} psi={psi:.3f} (room {g.room_of(x, y)}{placed})")
    bx, by = beacon(m)
    lines.append(f"beacon x={bx:.3f} y={by:.3f} (at the start)")
    return lines


# --- the radio beacon and the direction sensors (SPEC 11) ---------------------------------------------------

RSSI_AT_1M = -40.0  # dBm
PATH_LOSS = 20.0  # dB a decade of distance
WALL_LOSS = 3.0  # dB a wall crossed by the line of sight
RSSI_SIGMA = 2.0  # dBm
RSSI_MIN_RANGE = 0.1  # m: nearer reads as this near
RSSI_WINDOW = 1.0  # s: R is the mean of one window's samples (20 at 20 Hz)
WALL_TURNS = 4.0 * math.pi  # rad of yaw odometry one way that flip Wall_direction
FORCED_TIME = 40.0  # s after a Wall_direction flip during which RSSI_direction reads 0 (the thesis's rule)
RSSI_RULES = ("second-difference", "first-difference")  # rssi_direction's rules: the thesis's, issue 23's
WINDOW_MAX = 8  # s: the longest window of the first-difference rule and of rssi_level
CHANGE_LAG = 10  # ticks: d_left and d_right are changes over 10 readings (SPEC 3)


def check_sensing(sensors: SensorSet) -> SensorSet:
    """A navigation sensor set's RSSI rule and window, checked (GebtError naming the problem)."""
    rule, window = sensors.rssi_rule, sensors.rssi_window
    if rule not in RSSI_RULES:
        raise GebtError(f"the RSSI rule must be one of {', '.join(RSSI_RULES)}, not {rule!r}")
    if rule == "second-difference" and window != RSSI_WINDOW:
        raise GebtError(f"the second-difference rule is the thesis's, over {RSSI_WINDOW:g} s means: its window "
                        f"is {RSSI_WINDOW:g} s, not {window:g} s")
    if not (math.isfinite(window) and window == round(window) and 1 <= window <= WINDOW_MAX):
        raise GebtError(f"the RSSI window must be a whole number of seconds from 1 to {WINDOW_MAX}, not {window:g} s")
    return sensors


def sensing_row(sensors: SensorSet) -> np.ndarray:
    """The kernel's sensing settings for `sensors` (`tparams`): the rule's index in RSSI_RULES and the window
    in 1 s means."""
    check_sensing(sensors)
    return np.array([RSSI_RULES.index(sensors.rssi_rule), round(sensors.rssi_window / RSSI_WINDOW)], np.float64)


def walls_crossed(segments: np.ndarray, ax: float, ay: float, bx: float, by: float) -> int:
    """How many wall segments the line of sight from (ax, ay) to (bx, by) crosses: those it properly
    crosses, each end of either strictly on its own side of the other's line (a sight line through a wall's
    end point, or along a wall, crosses nothing: neither happens but on a set of measure zero, since the
    beacon and the drone both keep clear of the walls)."""
    n = 0
    for x0, y0, x1, y1 in np.asarray(segments).tolist():
        d1 = (x1 - x0) * (ay - y0) - (y1 - y0) * (ax - x0)
        d2 = (x1 - x0) * (by - y0) - (y1 - y0) * (bx - x0)
        if not (d1 < 0.0 < d2 or d2 < 0.0 < d1):
            continue
        d3 = (bx - ax) * (y0 - ay) - (by - ay) * (x0 - ax)
        d4 = (bx - ax) * (y1 - ay) - (by - ay) * (x1 - ax)
        if d3 < 0.0 < d4 or d4 < 0.0 < d3:
            n += 1
    return n


def rssi_mean(d: float, walls: int) -> float:
    """The noise-free RSSI in dBm at distance d (m) through `walls` walls."""
    return RSSI_AT_1M - PATH_LOSS * math.log10(max(d, RSSI_MIN_RANGE)) - WALL_LOSS * walls


def rssi(d: float, walls: int, stream) -> float:
    """One RSSI sample: `rssi_mean` plus N(0, 2) dBm, the normal drawn from `stream` (an object whose
    `normal()` gives a standard normal, such as gebt.sim.reference.NoiseStream, the kernel's stream)."""
    return rssi_mean(d, walls) + RSSI_SIGMA * stream.normal()


def beacon_rssi(m: Map, x: float, y: float, stream) -> float:
    """The RSSI sample the drone at (x, y) reads from the beacon at `m`'s start."""
    bx, by = beacon(m)
    return rssi(math.hypot(x - bx, y - by), walls_crossed(m.segments, bx, by, x, y), stream)


change = recent_change  # d_left / d_right at tick k: readings[k] - readings[k - lag] (early ticks: the oldest)


class RSSIDirection:
    """RSSI_direction's internal state under the thesis's rule, +1 at the start. RSSI samples are grouped in
    windows of round(1 s / dt) ticks (ticks 0..19 are window 0 at 20 Hz); when window j closes (its last sample
    added), R_j is the sum of its samples, in order, over their number; D1_j = R_j - R_(j-1) from j = 1 on;
    DD_j = D1_j - D1_(j-1) from j = 2 on; from j = 3 on the direction flips when DD turned: while
    exploring from DD_(j-1) <= 0 to DD_j > 0, while returning from DD_(j-1) >= 0 to DD_j < 0 (the phase of
    the tick that closes the window). `means` keeps every R (the first-difference rule and rssi_level read
    them)."""

    def __init__(self, dt: float = 0.05):
        self.window = max(1, round(RSSI_WINDOW / dt))
        self.direction = 1
        self.total = 0.0  # the open window's sum
        self.count = 0
        self.means: list[float] = []  # R of every window closed
        self.d1: float | None = None  # D1, DD of the last window closed
        self.dd: float | None = None

    def add(self, sample: float, returning: bool) -> bool:
        """Add one tick's sample; True when it closed a window and the direction flipped."""
        self.total += sample
        self.count += 1
        if self.count < self.window:
            return False
        r = self.total / self.count
        self.total, self.count = 0.0, 0
        d1 = None if not self.means else r - self.means[-1]
        dd = None if d1 is None or self.d1 is None else d1 - self.d1
        flip = False
        if dd is not None and self.dd is not None:
            flip = (self.dd >= 0.0 > dd) if returning else (self.dd <= 0.0 < dd)
        if flip:
            self.direction = -self.direction
        self.means.append(r)
        self.d1, self.dd = d1, dd
        return flip

    def first_difference(self, m: int, last: float) -> float:
        """The first-difference rule over m windows: once 2m windows have closed, +1 when the sum of the last
        m R's (oldest first) exceeds the sum of the m before them (the signal rose: nearer), -1 when it is
        below, `last` (the reading so far) when equal; 0 before."""
        if len(self.means) < 2 * m:
            return last
        new = sum(self.means[-m:])
        old = sum(self.means[-2 * m:-m])
        return 1.0 if new > old else -1.0 if new < old else last

    def level(self, m: int) -> float:
        """rssi_level: the mean of the last min(m, closed) R's (summed oldest first), dBm; before any window
        closed, the mean of the open window's samples."""
        if not self.means:
            return self.total / self.count
        last = self.means[-m:]
        return sum(last) / len(last)


class WallDirection:
    """Wall_direction, +1 (follow the wall on the left) at the start, -1 on the right: yaw odometry sums the
    heading steps r dt since the last flip; when it reaches +-4 pi (|sum| >= 4 pi) the direction flips and
    the sum restarts at 0."""

    def __init__(self):
        self.direction = 1
        self.odometry = 0.0

    def turn(self, yaw_step: float) -> bool:
        """Add one move's heading step (rad); True when the direction flipped."""
        self.odometry += yaw_step
        if abs(self.odometry) < WALL_TURNS:
            return False
        self.direction = -self.direction
        self.odometry = 0.0
        return True


class DirectionSensors:
    """The RSSI and direction sensors of one episode, updated once a tick (tick k at time k dt; returning from
    tick round(300 s / dt) on). `update(sample, yaw_step)` takes the tick's RSSI sample and the heading step
    r dt of the move made since the last tick (0 on the first), turns the odometry first, then adds the
    sample, and returns the readings (rssi_direction, wall_direction, rssi_level, returning).
    Under `rule` "second-difference" (the thesis's) rssi_direction is RSSIDirection's, read as 0 on the tick of
    a Wall_direction flip and the round(40 s / dt) - 1 ticks after it (a new flip starts the 40 s again), while
    its own state keeps following the flip rules; under "first-difference" it is
    `RSSIDirection.first_difference` over `window` s, updated as each window closes. rssi_level is
    `RSSIDirection.level` over `window` s; returning is 0 before the half-time tick and 1 from it on."""

    def __init__(self, dt: float = 0.05, half_time: float = HALF_TIME, rule: str = "second-difference",
                 window: float = RSSI_WINDOW):
        self.rssi = RSSIDirection(dt)
        self.wall = WallDirection()
        self.forced_ticks = round(FORCED_TIME / dt)
        self.half_tick = round(half_time / dt)
        self.first = rule == "first-difference"
        self.m = round(window / RSSI_WINDOW)
        self.first_reading = 0.0
        self.k = 0
        self.forced_until = 0  # the first tick no longer forced

    def update(self, sample: float, yaw_step: float) -> tuple[float, float, float, float]:
        k = self.k
        self.k += 1
        if self.wall.turn(yaw_step):
            self.forced_until = k + self.forced_ticks
        self.rssi.add(sample, returning=k >= self.half_tick)
        if self.first:
            self.first_reading = reading = self.rssi.first_difference(self.m, self.first_reading)
        else:
            reading = 0.0 if k < self.forced_until else float(self.rssi.direction)
        return reading, float(self.wall.direction), self.rssi.level(self.m), float(k >= self.half_tick)


# --- fitness (thesis Eq. 2, SPEC 11) and the episode's metrics ----------------------------------------------

START_RADIUS = 0.3  # m: "at the start" is strictly nearer than this
# m: the wider "found" radii reported beside the thesis's 0.3 m (SGBA's experiments count home within 2.5 m)
FOUND_RADII = (1.0, 2.5)
FOUND_BONUS = 10.0
AT_START_REWARD = 0.001  # a tick at the start while returning
FITNESS_DT = 0.05  # s: per-tick terms are weighted by dt / this (SPEC 2)


def tick_fitness(front: float, left: float, right: float, v_tot: float, at_start: bool, returning: bool,
                 found: bool, weight: float, away: bool) -> tuple[float, float, bool]:
    """One tick of Eq. 2 on true distances S0 = front, S1 = left, S2 = right and v_tot in dm/s:
    (the weighted per-tick terms, the once-only bonus, found after this tick). The thesis's typos corrected
    (SPEC 11): the right band uses S2, the front penalty's lower bound is on S0. The start terms count only
    once the drone has been `away` (out of the start room): a drone that never leaves finds nothing."""
    f = 0.0
    if 0.2 < left < 0.6:
        f += 0.001 * v_tot * (0.6 - left)
    if 0.2 < right < 0.6:
        f += 0.001 * v_tot * (0.6 - right)
    if 0.0 < front < 0.1:
        f -= 0.01 * v_tot * (0.2 - front)
    if 0.0 < left < 0.1:
        f -= 0.01 * v_tot * (0.2 - left)
    if 0.0 < right < 0.1:
        f -= 0.01 * v_tot * (0.2 - right)
    home = returning and at_start and away
    if home:
        f += AT_START_REWARD
    bonus = FOUND_BONUS if home and not found else 0.0
    return f * weight, bonus, found or home


def final_fitness(x_max: float, y_max: float) -> float:
    """The once-only end term: X_max / 20 + Y_max / 20 (m)."""
    return x_max / 20.0 + y_max / 20.0


def _phase(n: int, dt: float, half_time: float) -> np.ndarray:
    """Per tick: returning (tick k >= round(half_time / dt))."""
    return np.arange(n) >= round(half_time / dt)


def _at_start(x, y, start) -> np.ndarray:
    return (np.asarray(x) - start[0]) ** 2 + (np.asarray(y) - start[1]) ** 2 < START_RADIUS * START_RADIUS


def away_from_start(x, y, rooms: RoomGrid | None) -> np.ndarray:
    """Per tick: whether the drone has been out of the start room by then (that tick included); without a
    room grid (scripted checks of the other terms) it counts as away from the first tick."""
    if rooms is None:
        return np.ones(len(x), bool)
    return np.logical_or.accumulate(np.atleast_1d(rooms.room_of(np.asarray(x), np.asarray(y))) != START_ROOM)


def episode_fitness(x, y, u, v, front, left, right, start, dt: float = 0.05,
                    half_time: float = HALF_TIME, rooms: RoomGrid | None = None) -> float:
    """Eq. 2 summed over an episode: one entry per tick k (time k dt) of the pose (x, y) and body speeds
    (u, v) at the tick's start and the true ranges there, as the wall-following reference reads them;
    plus the end term over the exploring half. Summed in tick order, the weighted terms then the bonus."""
    n = len(x)
    returning, home = _phase(n, dt, half_time), _at_start(x, y, start)
    away = away_from_start(x, y, rooms)
    weight = dt / FITNESS_DT
    fitness, found = 0.0, False
    for k in range(n):
        v_tot = 10.0 * math.sqrt(u[k] * u[k] + v[k] * v[k])
        shaped, bonus, found = tick_fitness(front[k], left[k], right[k], v_tot, bool(home[k]),
                                            bool(returning[k]), found, weight, bool(away[k]))
        fitness += shaped
        fitness += bonus
    m = episode_metrics(x, y, start, rooms, dt, half_time)
    return fitness + final_fitness(m["x_max"], m["y_max"])


def _first(flags, dt: float) -> float | None:
    """The time of the first tick a flag holds (s), None if none."""
    return int(np.argmax(flags)) * dt if flags.any() else None


def episode_metrics(x, y, start, rooms: RoomGrid | None, dt: float = 0.05,
                    half_time: float = HALF_TIME) -> dict:
    """The navigation metrics of one path (one (x, y) a tick, at the tick's start): whether the start was
    found (within 0.3 m while returning, having been out of the start room) and when (s, None if not), the
    rooms visited (of the grid's, when given), the furthest distance from the start (m, the whole episode),
    X_max and Y_max (m east and north of the start, the furthest reached while exploring, at least 0: the
    start itself counts) and the seconds spent at the start while returning. Issue 23's return metrics, on
    the same ticks as "found" (returning, having been out of the start room): `closest_return`, the closest
    approach to the start (m, None if no such tick); `found_1m_time` and `found_2_5m_time`, the first such
    tick strictly within 1 m and 2.5 m (s, None if none); and with a room grid `reentry_time`, the first tick
    back in the start room after leaving it (the whole episode), and `return_time`, the first returning tick
    in the start room having left it (300 s if it is there at half time), each None if none."""
    x, y = np.asarray(x, dtype=np.float64), np.asarray(y, dtype=np.float64)
    n = len(x)
    returning = _phase(n, dt, half_time)
    away = away_from_start(x, y, rooms)
    home = _at_start(x, y, start) & returning & away
    first = int(np.argmax(home)) if home.any() else None
    exploring = ~returning
    d2 = (x - start[0]) ** 2 + (y - start[1]) ** 2
    back = returning & away
    out = {
        "start_found": first is not None,
        "start_found_time": None if first is None else first * dt,
        "furthest_distance": float(np.max(np.hypot(x - start[0], y - start[1]))) if n else 0.0,
        "x_max": float(max(0.0, np.max(x[exploring] - start[0]))) if exploring.any() else 0.0,
        "y_max": float(max(0.0, np.max(y[exploring] - start[1]))) if exploring.any() else 0.0,
        "time_at_start": int(home.sum()) * dt,
        "closest_return": math.sqrt(float(np.min(d2[back]))) if back.any() else None,
    }
    for r, key in zip(FOUND_RADII, ("found_1m_time", "found_2_5m_time")):
        out[key] = _first(back & (d2 < r * r), dt)
    if rooms is not None:
        room = np.atleast_1d(rooms.room_of(x, y))
        out["rooms_visited"] = len(set(room.tolist()))
        out["reentry_time"] = _first((room == START_ROOM) & away, dt)
        out["return_time"] = _first((room == START_ROOM) & back, dt)
    return out


class NavigationReference(TaskReference):
    """The references above over one episode, as gebt.sim.reference flies them: Eq. 2 a tick (`tick_fitness`, the
    start terms once the drone has left the start room), the nine sensors (`DirectionSensors`, the beacon's
    RSSI sample drawn from the map's stream after the four rangers'), and at the end `final_fitness` and
    `episode_metrics` over the path flown."""

    def __init__(self, m: Map, sensors: SensorSet, dt: float, n_ticks: int):
        self.m, self.dt, self.half = m, dt, n_ticks // 2  # returning from tick n_ticks // 2 on, as the kernel
        self.directions = DirectionSensors(dt, self.half * dt, sensors.rssi_rule, sensors.rssi_window)
        self.found = self.away = False
        self.lefts: list[float] = []
        self.rights: list[float] = []
        self.xs: list[float] = []
        self.ys: list[float] = []

    def fitness(self, total, k, weight, front, left, right, x, y, v_tot, theta):
        sx, sy = self.m.start[:2]
        home = (x - sx) ** 2 + (y - sy) ** 2 < START_RADIUS * START_RADIUS
        self.away = self.away or self.m.rooms.room_of(x, y) != START_ROOM
        shaped, bonus, self.found = tick_fitness(front, left, right, v_tot, home, k >= self.half, self.found, weight,
                                                 self.away)
        self.xs.append(x)
        self.ys.append(y)
        total += shaped
        return total + bonus

    def sense(self, k, front, left, right, x, y, psi, yaw_step, noise):
        self.lefts.append(left)
        self.rights.append(right)
        self.rssi = beacon_rssi(self.m, x, y, noise)
        rssi_direction, wall_direction, level, returning = self.directions.update(self.rssi, yaw_step)
        readings = (front, left, right, change(self.lefts, k), change(self.rights, k), rssi_direction,
                    wall_direction, level, returning)
        return readings, (self.rssi, rssi_direction, wall_direction, level, returning)

    def finish(self):
        metrics = episode_metrics(self.xs, self.ys, self.m.start, self.m.rooms, self.dt, self.half * self.dt)
        return final_fitness(metrics["x_max"], metrics["y_max"]), metrics


# --- kernel hooks (HOOKS, inlined into the kernel's tick loop; the references above are the oracle) --------

TASK_ID = 1  # the kernel's task id (its copies of the tick loop are named by it)

# the episode's task state row (kernel tstate) while flying this task
T_DLEFT = 0  # 10 left readings (d_left)
T_DRIGHT = 10  # 10 right readings (d_right)
T_RSUM = 20  # RSSI_direction: the open window's sum and count, the last closed window's R, D1, DD,
T_RCOUNT = 21  # the windows closed so far, the direction
T_R = 22
T_D1 = 23
T_DD = 24
T_WINDOWS = 25
T_RDIR = 26
T_WDIR = 27  # Wall_direction and its yaw odometry
T_ODOMETRY = 28
T_FORCED = 29  # the first tick RSSI_direction is no longer forced to 0
T_FOUND = 30  # the tick the start was found (-1: not yet)
T_XMAX = 31
T_YMAX = 32
T_FAR = 33
T_HOME = 34  # ticks at the start while returning
T_ROOMS = 35  # nine flags: room visited
T_AWAY = T_ROOMS + GRID * GRID  # out of the start room by now
T_CLOSEST = T_AWAY + 1  # the smallest squared distance to the start while returning, having been away (inf)
T_FOUND_1M = T_CLOSEST + 1  # the first such tick within 1 m and within 2.5 m (-1: not yet)
T_FOUND_2_5M = T_FOUND_1M + 1
T_REENTRY = T_FOUND_2_5M + 1  # the first tick back in the start room after leaving it (-1: not yet)
T_RETURN = T_REENTRY + 1  # the first returning tick in the start room, having left it (-1: not yet)
T_FDIR = T_RETURN + 1  # the first-difference rssi_direction (0 until 2m windows closed)
T_LEVEL = T_FDIR + 1  # rssi_level as of the last window closed
RING = 2 * WINDOW_MAX  # the last RING windows' R, window i at T_MEANS + i % RING
T_MEANS = T_LEVEL + 1
T_STATE_SIZE = T_MEANS + RING

# the sensor vector: the extended set's nine (the thesis's seven first), then the tick's raw RSSI sample
# (SGBA reads it)
SENS_RSSI_DIRECTION = 5
SENS_LEVEL = 7
SENS_RETURNING = 8
assert SENS_RSSI == 9  # gebt.sim.layout's slot for the raw RSSI sample, after the nine
MAP_ROW = 3  # the kernel's per-map row: (x, y, psi) of the start, then the column edges, then the row edges
# extra columns of a recorded trajectory: the raw RSSI sample, then the sensors past the ranges' five
RECORD = ("rssi", "rssi_direction", "wall_direction", "rssi_level", "returning")
# the episode's metrics (`episode_metrics`, the kernel's `final`), each with its direction as an objective and
# what a "never" (NaN) counts as there: a time never reached the whole episode, a return that never left the
# start room the arena's diagonal (no nearer than its far corner)
METRICS = (Metric("start_found_time", LESS, WHOLE_EPISODE), Metric("rooms_visited", MORE),
           Metric("furthest_distance", MORE), Metric("x_max", MORE), Metric("y_max", MORE),
           Metric("time_at_start", MORE), Metric("closest_return", LESS, ARENA * math.sqrt(2.0)),
           Metric("found_1m_time", LESS, WHOLE_EPISODE), Metric("found_2_5m_time", LESS, WHOLE_EPISODE),
           Metric("reentry_time", LESS, WHOLE_EPISODE), Metric("return_time", LESS, WHOLE_EPISODE))


def map_row(m: Map) -> list[float]:
    """The room grid's edges as the kernel reads them after the start pose."""
    return [*m.rooms.x_edges, *m.rooms.y_edges]


@njit(cache=True, inline="always")
def init(tstate):
    tstate[T_RDIR] = 1.0
    tstate[T_WDIR] = 1.0
    tstate[T_FOUND] = -1.0
    tstate[T_CLOSEST] = np.inf
    tstate[T_FOUND_1M] = -1.0
    tstate[T_FOUND_2_5M] = -1.0
    tstate[T_REENTRY] = -1.0
    tstate[T_RETURN] = -1.0


BOX_MARGIN = 1e-9  # m: see _walls_crossed


@njit(cache=True, inline="always")
def _walls_crossed(seg, s0, s1, ax, ay, bx, by):
    """`walls_crossed` on the kernel's segment rows (x0, y0, ex, ey). A segment whose bounding box lies more
    than BOX_MARGIN beyond the sight line's is skipped before the four cross products (most walls of an
    18 m arena are). Skipping changes no count: two segments that properly cross meet inside both boxes, and
    the products' rounding (~1e-13 for coordinates of tens of metres) can only mistake a crossing within
    about that distance of the boxes, far inside the margin."""
    x_lo = min(ax, bx) - BOX_MARGIN
    x_hi = max(ax, bx) + BOX_MARGIN
    y_lo = min(ay, by) - BOX_MARGIN
    y_hi = max(ay, by) + BOX_MARGIN
    n = 0
    for i in range(s0, s1):
        x0 = seg[i, 0]
        y0 = seg[i, 1]
        ex = seg[i, 2]
        ey = seg[i, 3]
        x1 = x0 + ex
        y1 = y0 + ey
        if (x0 < x_lo and x1 < x_lo) or (x0 > x_hi and x1 > x_hi) or (y0 < y_lo and y1 < y_lo) or \
                (y0 > y_hi and y1 > y_hi):
            continue
        d1 = ex * (ay - y0) - ey * (ax - x0)
        d2 = ex * (by - y0) - ey * (bx - x0)
        if not (d1 < 0.0 < d2 or d2 < 0.0 < d1):
            continue
        d3 = (bx - ax) * (y0 - ay) - (by - ay) * (x0 - ax)
        d4 = (bx - ax) * (y0 + ey - ay) - (by - ay) * (x0 + ex - ax)
        if d3 < 0.0 < d4 or d4 < 0.0 < d3:
            n += 1
    return n


@njit(cache=True, _nrt=False)
def walls_crossed_lanes(seg, s0, s1, ax, ay, bx, by, n, vector, out):
    """`_walls_crossed` from (ax, ay) to each of the n points (bx[g], by[g]) into out[:n] (the kernel's lanes).
    With `vector` the segments are the outer loop and the points the inner one, branch-free and with no box
    skip, so LLVM vectorises it over the points; the same four cross products give the same count (the skip
    changes none). Without, point by point (`_walls_crossed`, which the skip makes faster alone)."""
    if not vector:
        for g in range(n):
            out[g] = _walls_crossed(seg, s0, s1, ax, ay, bx[g], by[g])
        return
    for g in range(n):
        out[g] = 0.0
    for i in range(s0, s1):
        x0 = seg[i, 0]
        y0 = seg[i, 1]
        ex = seg[i, 2]
        ey = seg[i, 3]
        d1 = ex * (ay - y0) - ey * (ax - x0)
        for g in range(n):
            d2 = ex * (by[g] - y0) - ey * (bx[g] - x0)
            d3 = (bx[g] - ax) * (y0 - ay) - (by[g] - ay) * (x0 - ax)
            d4 = (bx[g] - ax) * (y0 + ey - ay) - (by[g] - ay) * (x0 + ex - ax)
            out[g] += ((((d1 < 0.0) & (0.0 < d2)) | ((d2 < 0.0) & (0.0 < d1))) &
                       (((d3 < 0.0) & (0.0 < d4)) | ((d4 < 0.0) & (0.0 < d3))))


@njit(cache=True, inline="always")
def _rssi_add(tstate, sample, returning, window, first, m):
    """RSSIDirection.add on the task state; when a window closes, also the first-difference rule over m windows
    (with `first`) and rssi_level (`RSSIDirection.first_difference`, `.level`)."""
    tstate[T_RSUM] += sample
    tstate[T_RCOUNT] += 1.0
    if tstate[T_RCOUNT] < window:
        return
    r = tstate[T_RSUM] / tstate[T_RCOUNT]
    tstate[T_RSUM] = 0.0
    tstate[T_RCOUNT] = 0.0
    n = tstate[T_WINDOWS]  # windows closed before this one
    d1 = r - tstate[T_R]
    dd = d1 - tstate[T_D1]
    if n >= 3.0:
        prev = tstate[T_DD]
        if (prev >= 0.0 > dd) if returning else (prev <= 0.0 < dd):
            tstate[T_RDIR] = -tstate[T_RDIR]
    tstate[T_R] = r
    tstate[T_D1] = d1
    tstate[T_DD] = dd
    i = int(n)  # this window's index
    tstate[T_MEANS + i % RING] = r
    tstate[T_WINDOWS] = n + 1.0
    have = min(i + 1, m)
    new = 0.0
    for w in range(i - have + 1, i + 1):  # oldest first, as the reference sums
        new += tstate[T_MEANS + w % RING]
    tstate[T_LEVEL] = new / have
    if first and i + 1 >= 2 * m:
        old = 0.0
        for w in range(i - 2 * m + 1, i - m + 1):
            old += tstate[T_MEANS + w % RING]
        if new > old:
            tstate[T_FDIR] = 1.0
        elif new < old:
            tstate[T_FDIR] = -1.0


@njit(cache=True, inline="always")
def sensors(k, half, dt, front, left, right, x, y, sx, sy, yaw_step, g, walls, tstate, sens, sensing):
    """The extended set's nine sensors from the noisy ranges, the beacon's RSSI sample (g: its standard normal;
    walls: the walls between the drone and the beacon, `walls_crossed_lanes`) and the heading step of the last
    move; `half`: the first returning tick; `sensing`: `sensing_row` (a tree of the thesis's seven reads the
    first seven)."""
    sens[0] = front
    sens[1] = left
    sens[2] = right
    sens[3] = change_ring(tstate, T_DLEFT, k, left)
    sens[4] = change_ring(tstate, T_DRIGHT, k, right)
    d = math.hypot(x - sx, y - sy)
    sample = rssi_mean_nb(d, walls) + RSSI_SIGMA * g
    tstate[T_ODOMETRY] += yaw_step
    if abs(tstate[T_ODOMETRY]) >= WALL_TURNS:
        tstate[T_WDIR] = -tstate[T_WDIR]
        tstate[T_ODOMETRY] = 0.0
        tstate[T_FORCED] = k + np.rint(FORCED_TIME / dt)
    first = sensing[0] == 1.0
    m = int(sensing[1])
    _rssi_add(tstate, sample, k >= half, max(1.0, np.rint(RSSI_WINDOW / dt)), first, m)
    if first:
        sens[SENS_RSSI_DIRECTION] = tstate[T_FDIR]
    else:
        sens[SENS_RSSI_DIRECTION] = 0.0 if k < tstate[T_FORCED] else tstate[T_RDIR]
    sens[SENS_RSSI_DIRECTION + 1] = tstate[T_WDIR]
    # before the first window closes, the open window's mean (it holds this tick's sample)
    sens[SENS_LEVEL] = tstate[T_LEVEL] if tstate[T_WINDOWS] > 0.0 else tstate[T_RSUM] / tstate[T_RCOUNT]
    sens[SENS_RETURNING] = 1.0 if k >= half else 0.0
    sens[SENS_RSSI] = sample


@njit(cache=True, inline="always")
def rssi_mean_nb(d, walls):
    return RSSI_AT_1M - PATH_LOSS * math.log10(max(d, RSSI_MIN_RANGE)) - WALL_LOSS * walls


@njit(cache=True, inline="always")
def fitness(k, half, front, left, right, v_tot, x, y, sx, sy, starts, j, tstate):
    """Eq. 2's increment for tick k (before the dt / 0.05 weight) and its once-only bonus, on the true ranges
    and the pose at the tick's start; also the episode's metrics so far (starts[j]: the map's kernel row)."""
    f = 0.0
    if 0.2 < left < 0.6:
        f += 0.001 * v_tot * (0.6 - left)
    if 0.2 < right < 0.6:
        f += 0.001 * v_tot * (0.6 - right)
    if 0.0 < front < 0.1:
        f -= 0.01 * v_tot * (0.2 - front)
    if 0.0 < left < 0.1:
        f -= 0.01 * v_tot * (0.2 - left)
    if 0.0 < right < 0.1:
        f -= 0.01 * v_tot * (0.2 - right)
    dx = x - sx
    dy = y - sy
    col = 0
    for i in range(1, GRID):
        if x >= starts[j, MAP_ROW + i]:
            col = i
    line = 0
    for i in range(1, GRID):
        if y >= starts[j, MAP_ROW + GRID + 1 + i]:
            line = i
    room = line * GRID + col
    tstate[T_ROOMS + room] = 1.0
    if room != START_ROOM:
        tstate[T_AWAY] = 1.0
    elif tstate[T_AWAY] != 0.0:
        if tstate[T_REENTRY] < 0.0:
            tstate[T_REENTRY] = k
        if k >= half and tstate[T_RETURN] < 0.0:
            tstate[T_RETURN] = k
    bonus = 0.0
    if k >= half:
        d2 = dx * dx + dy * dy
        if tstate[T_AWAY] != 0.0:
            if d2 < tstate[T_CLOSEST]:
                tstate[T_CLOSEST] = d2
            if d2 < FOUND_RADII[0] * FOUND_RADII[0] and tstate[T_FOUND_1M] < 0.0:
                tstate[T_FOUND_1M] = k
            if d2 < FOUND_RADII[1] * FOUND_RADII[1] and tstate[T_FOUND_2_5M] < 0.0:
                tstate[T_FOUND_2_5M] = k
        if d2 < START_RADIUS * START_RADIUS and tstate[T_AWAY] != 0.0:
            f += AT_START_REWARD
            tstate[T_HOME] += 1.0
            if tstate[T_FOUND] < 0.0:
                tstate[T_FOUND] = k
                bonus = FOUND_BONUS
    else:
        if dx > tstate[T_XMAX]:
            tstate[T_XMAX] = dx
        if dy > tstate[T_YMAX]:
            tstate[T_YMAX] = dy
    far = math.hypot(dx, dy)
    if far > tstate[T_FAR]:
        tstate[T_FAR] = far
    return f, bonus


@njit(cache=True, inline="always")
def final(tstate):
    """The once-only end term: X_max / 20 + Y_max / 20."""
    return tstate[T_XMAX] / 20.0 + tstate[T_YMAX] / 20.0


@njit(cache=True, inline="always")
def outputs(tstate, dt, out):
    """The episode's METRICS into `out`."""
    out[0] = tstate[T_FOUND] * dt if tstate[T_FOUND] >= 0.0 else np.nan
    rooms = 0.0
    for i in range(GRID * GRID):
        rooms += tstate[T_ROOMS + i]
    out[1] = rooms
    out[2] = tstate[T_FAR]
    out[3] = tstate[T_XMAX]
    out[4] = tstate[T_YMAX]
    out[5] = tstate[T_HOME] * dt
    out[6] = math.sqrt(tstate[T_CLOSEST]) if tstate[T_CLOSEST] < np.inf else np.nan
    for i, slot in enumerate((T_FOUND_1M, T_FOUND_2_5M, T_REENTRY, T_RETURN)):
        out[7 + i] = tstate[slot] * dt if tstate[slot] >= 0.0 else np.nan


@njit(cache=True, inline="always")
def kernel_geometry(seg, s0, s1, sx, sy, st, n, rays):
    """The walls between each lane and the beacon at the start, into rays[R_TASK] (`walls_crossed_lanes`)."""
    walls_crossed_lanes(seg, s0, s1, sx, sy, st[L_X], st[L_Y], n, n >= VECTOR_MIN, rays[R_TASK])


@njit(cache=True, inline="always")
def kernel_fitness(k, n_ticks, n, weight, st, rays, starts, j, tstate):
    """`fitness` of every live lane, lane by lane: Eq. 2's increment x weight, then its once-only bonus."""
    sx = starts[j, 0]
    sy = starts[j, 1]
    for g in range(n):
        if st[L_LIVE, g] == 0.0:
            continue
        u = st[L_U, g]
        v = st[L_V, g]
        v_tot = 10.0 * math.sqrt(u * u + v * v)
        shaped, bonus = fitness(k, n_ticks // 2, rays[R_FRONT, g], rays[R_LEFT, g], rays[R_RIGHT, g], v_tot,
                                st[L_X, g], st[L_Y, g], sx, sy, starts, j, tstate[g])
        st[L_FITNESS, g] += shaped * weight
        st[L_FITNESS, g] += bonus


@njit(cache=True, inline="always")
def kernel_sensors(k, n_ticks, dt, front, left, right, x, y, psi, yaw_step, row, normal, geometry, tstate, sens,
                   sensing):
    """`sensors`, returning from half time on."""
    sensors(k, n_ticks // 2, dt, front, left, right, x, y, row[0], row[1], yaw_step, normal, geometry, tstate,
            sens, sensing)


@njit(cache=True, inline="always")
def kernel_final(tstate, dt, out):
    """The METRICS into `out`; the end term `final`."""
    outputs(tstate, dt, out)
    return final(tstate)


@njit(cache=True, inline="always")
def kernel_record(sens, traj, k):
    """RECORD: the raw RSSI sample, then rssi_direction, wall_direction, rssi_level and returning."""
    traj[k, N_TRAJ] = sens[SENS_RSSI]
    for c in range(4):
        traj[k, N_TRAJ + 1 + c] = sens[SENS_RSSI_DIRECTION + c]
    return N_TRAJ + 1 + 4


HOOKS = TaskHooks(init, kernel_geometry, kernel_fitness, kernel_sensors, kernel_final, kernel_record, normals=1,
                  map_data=map_row, state_size=T_STATE_SIZE, sensor_slots=1)


def outcome(metrics: dict) -> str:
    """An episode's navigation metrics (as `fly` gives them) in a few words, for figure titles and summaries."""
    t = metrics.get("start_found_time")
    found = "start not found" if t is None else f"start found at {t:.1f} s"
    return f"{found}, rooms {metrics['rooms_visited']:.0f} of {GRID * GRID}"


# --- the task: its summaries, texts and drawing (gebt.tasks.task.Task) ---------------------------------------

# the summary's second table, coming home (issue 23): (summary.json key, header, format; "{}": a mean in m or s
# that may be undefined, "-")
RETURN_COLUMNS = (("start_found_share", "found 0.3 m", "{:.0%}"), ("found_1m_share", "1 m", "{:.0%}"),
                  ("found_2_5m_share", "2.5 m", "{:.0%}"), ("reentry_share", "re-entered", "{:.0%}"),
                  ("return_share", "returned", "{:.0%}"), ("mean_return_time", "first return (s)", "{:.0f}"),
                  ("mean_closest_return", "closest (m)", "{:.2f}"), ("mean_distance", "flown (m)", "{:.0f}"))
RETURN_LEGEND = ("found: share of maps where the drone came strictly within 0.3 m (the thesis's), 1 m or 2.5 m (SGBA's "
                 "home) of the start while returning, having left the start room; re-entered: back in the start room "
                 "after leaving it, at any time; returned: in it while returning, having left it; first return: its "
                 "mean time over those maps; closest: the closest approach while returning, over the maps that left "
                 "the start room; flown: distance flown")


class NavigationTask(Task):
    """Explore, then come home: episodes in two halves (exploring, returning), maps with a room grid, the
    beacon at the start; the summary adds the start-found share, the rooms visited and a coming-home table."""

    summary_columns = (("start_found_share", "{:.0%}"), ("mean_rooms_visited", "{:.2f}"))
    summary_legend = ("start_found_share: share of maps where the drone found the start while returning; "
                      "mean_rooms_visited: rooms entered, of nine")
    fitness_name = "Eq. 2"
    rssi_rules = RSSI_RULES
    # metrics whose NaN means "never": the summary's share of maps where it happened
    never_shares = {"start_found_time": "start_found_share", "found_1m_time": "found_1m_share",
                    "found_2_5m_time": "found_2_5m_share", "reentry_time": "reentry_share",
                    "return_time": "return_share"}
    # study.csv's columns for its runs (the found shares within 0.3, 1 and 2.5 m, the share back in the start
    # room while returning, the mean closest approach then: docs/navigation.md#metrics)
    study_fields = (("start_found_share", "start_found_share"), ("rooms_visited", "mean_rooms_visited"),
                    ("found_1m_share", "found_1m_share"), ("found_2_5m_share", "found_2_5m_share"),
                    ("return_share", "return_share"), ("closest_return", "mean_closest_return"))
    # the navigation tree (thesis III-F), and the one that also reads returning and rssi_level (issue 23)
    baselines = {"exploration": "baseline_navigation.bt", "extended": "baseline_extended.bt"}
    replay_rows = (("rssi", "beacon RSSI"), ("phase", "phase"), ("home", "distance to the start"),
                   ("room", "room"), ("found", "start found"))
    phases = ("exploring", "returning")

    def check_map(self, m: Map) -> Map:
        super().check_map(m)
        if m.rooms is None:
            raise GebtError("a navigation map needs its room grid (rooms)")
        return m

    def describe_map(self, m: Map) -> list[str]:
        return describe(m)

    def reference(self, m, sensors, dt, n_ticks) -> TaskReference:
        return NavigationReference(m, sensors, dt, n_ticks)

    def sensor_rows(self, front, left, right, recorded):
        """(front, left, right, d_left, d_right) from the ranges, d_right like d_left; rssi_direction and
        wall_direction (and the extended set's rssi_level and returning, recorded since issue 23) as recorded:
        they depend on the RSSI samples and the yaw odometry, which the ranges do not hold."""
        if recorded.get("rssi_direction") is None or recorded.get("wall_direction") is None:
            raise GebtError("navigation sensor rows need the recorded rssi_direction and wall_direction")
        columns = [front, left, right, changes(left), changes(right), recorded["rssi_direction"],
                   recorded["wall_direction"]]
        if recorded.get("rssi_level") is not None and recorded.get("returning") is not None:
            columns += [recorded["rssi_level"], recorded["returning"]]
        return np.column_stack(columns).astype(np.float64)

    def outcome(self, metrics: dict) -> str:
        return outcome(metrics)

    def summary_line(self, metrics: dict, brief: bool = False) -> str:
        if brief:
            return f"distance {metrics['distance']:.1f} m, {outcome(metrics)}"
        crashed = "none" if metrics["crash_time"] is None else f"{metrics['crash_time']:.2f} s"
        return (f"distance {metrics['distance']:.1f} m, furthest {metrics['furthest_distance']:.1f} m, "
                f"{outcome(metrics)}, crash {crashed}")

    def return_row(self, settings: dict) -> int | None:
        """Tick n_ticks // 2, as the kernel turns (HALF_TIME at the default duration)."""
        return int(round(settings["duration"] / settings["dt"])) // 2

    def found_time(self, metrics: dict) -> float | None:
        return metrics.get("start_found_time")

    goal_text = "found the start"

    def summary_tables(self) -> tuple:
        return (("coming home", RETURN_LEGEND, RETURN_COLUMNS),)

    def comparison_figures(self, metrics: dict) -> dict:
        """The found-radius curve (issue 23) from each controller's closest approach while returning."""
        from functools import partial

        from ..views import plots

        if not all("closest_return" in m for m in metrics.values()):  # a table without it (none of compare's)
            return {}
        return {"found_radius.png": partial(plots.found_radius, {n: m["closest_return"] for n, m in metrics.items()},
                                            radii=(START_RADIUS, *FOUND_RADII))}

    def draw_arena(self, ax, m: Map) -> None:
        """The room numbers, the doorways (dotted green) and the beacon at the start (a red star)."""
        for room in range(m.rooms.n_rooms):
            x0, y0, x1, y1 = m.rooms.bounds(room)
            ax.text((x0 + x1) / 2, (y0 + y1) / 2, str(room), color="0.6", fontsize=14, ha="center",
                    va="center", zorder=1)
        for i, (_, _, x0, y0, x1, y1) in enumerate(m.rooms.doorways):
            ax.plot([x0, x1], [y0, y1], color="tab:green", lw=1.2, ls=":", zorder=2,
                    label="doorway" if i == 0 else None)
        ax.plot([m.start[0]], [m.start[1]], marker="*", ms=18, mfc="none", mec="tab:red", ls="none", zorder=6,
                label="beacon")

    def svg_arena(self, m: Map, px, scale: float) -> tuple[list[str], list[str]]:
        """Under the walls the room numbers; over them the doorways, the START_RADIUS circle that counts as at
        the start and the beacon."""
        from ..views.replay import _star

        under = []
        for room in range(m.rooms.n_rooms):
            x0, y0, x1, y1 = m.rooms.bounds(room)
            a, b = px((x0 + x1) / 2, (y0 + y1) / 2)
            under.append(f'<text class="room" x="{a:.1f}" y="{b:.1f}">{room}</text>')
        over = []
        for _, _, x0, y0, x1, y1 in m.rooms.doorways.tolist():
            (a, b), (c, d) = px(x0, y0), px(x1, y1)
            over.append(f'<line x1="{a:.1f}" y1="{b:.1f}" x2="{c:.1f}" y2="{d:.1f}" class="doorway"/>')
        sx, sy = px(*m.start[:2])
        over.append(f'<circle cx="{sx:.1f}" cy="{sy:.1f}" r="{START_RADIUS * scale:.1f}" class="home"/>')
        over.append(f'<polygon class="beacon" transform="translate({sx:.1f},{sy:.1f})" points="{_star(11)}"/>')
        return under, over

    def replay_key(self) -> str:
        return ("; the dashed red circle round it the 0.3 m that count as at the start, the red star the beacon, "
                "green dashes the doorways, grey numbers the rooms, a gold diamond where the start was found")

    def replay_data(self, episode, m: Map) -> list[dict]:
        """The beacon's RSSI, how far from the start, the room, per tick."""
        x, y = episode["x"], episode["y"]
        sx, sy = m.start[:2]
        return [{"field": "rssi", "values": [round(v, 1) for v in np.asarray(episode["rssi"], np.float64).tolist()],
                 "digits": 1, "unit": " dBm"},
                {"field": "home", "values": [round(v, 2) for v in np.hypot(x - sx, y - sy).tolist()],
                 "digits": 2, "unit": " m"},
                {"field": "room", "values": np.atleast_1d(m.rooms.room_of(x, y)).astype(int).tolist(),
                 "digits": 0, "unit": ""}]

    def sgba(self, options: dict):
        """The full SGBA navigator (outbound, wall-following with loop detection, RSSI gradient homing)."""
        from ..controllers import SGBANavController
        from ..sgba import sgba_nav_params

        return SGBANavController(sgba_nav_params(options))


NAVIGATION_TASK = NavigationTask(
    TASK_NAME, SENSORS, DURATION, nine_rooms, TASK_ID,
    "explore nine rooms for the first half, then find the start by a noisy radio beacon (thesis Eq. 2)",
    METRICS, RECORD, START_PLACEMENTS, RECORDED_START, SENSOR_SETS, sensing_row, HOOKS,
)


numba_cache.key_on_imports(__name__)  # its cached kernels are keyed on the modules they inline too
