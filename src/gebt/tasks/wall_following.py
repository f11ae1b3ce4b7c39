"""The wall-following task (thesis section II, SPEC 3, 4 and 7): the random 6 x 6 m room (`random_room`, SPEC 4)
and the empty one, the four wall-following sensors, Eq. 1, 300 s, its summary columns (coverage) and outcome
text, its baseline tree (thesis Fig. 1, gebt/data/baseline.bt). Its kernel hooks (`HOOKS`: `sensors`, `fitness`
over a group's lanes) are inlined into the kernel's tick loop; their pure-Python twin (`WallFollowingReference`,
Eq. 1's `fitness` run as Python) is what gebt.sim.reference flies, and `WallFollowingTask.sensor_rows` derives a
recorded episode's sensors for gebt.sim.trace."""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from ..sim import numba_cache
from ..errors import GebtError
from ..sim.layout import L_FITNESS, L_LIVE, L_THETA, L_U, L_V, N_TRAJ, R_FRONT, R_LEFT, R_RIGHT, TaskHooks
from ..sensors import SensorSet, change_sensor, range_sensor
from ..world import START_CLEARANCE, Map, _check_seed, point_clearance, room_walls
from .task import Task, TaskReference

TASK_ID = 0  # the kernel's task id (its copies of the tick loop are named by it)
CHANGE_LAG = 10  # ticks: d_left is the change of the left reading over 10 ticks (SPEC 3)

# the sensors its trees read, in this order (SPEC 3): S0 front, S1 left, S2 right, S3 d_left
WALL_FOLLOWING = SensorSet(
    "wall-following", (range_sensor("front"), range_sensor("left"), range_sensor("right"), change_sensor("d_left"))
)
SENSORS = WALL_FOLLOWING


@njit(cache=True, inline="always")
def change(ring, at, k, value):
    """value - (the reading CHANGE_LAG ticks ago) for tick k, keeping the last CHANGE_LAG readings in
    ring[at:at + CHANGE_LAG] (an offset, not a view: a view in the tick loop costs reference counting); before
    CHANGE_LAG ticks the oldest reading available is the first one."""
    slot = k % CHANGE_LAG
    if k >= CHANGE_LAG:
        old = ring[at + slot]
    elif k == 0:
        old = value
    else:
        old = ring[at]
    ring[at + slot] = value
    return value - old


@njit(cache=True, inline="always")
def sensors(k, front, left, right, tstate, sens):
    """The sensor vector (front, left, right, d_left) from the noisy ranges; tstate[0:10] holds the lefts."""
    sens[0] = front
    sens[1] = left
    sens[2] = right
    sens[3] = change(tstate, 0, k, left)


@njit(cache=True, inline="always")
def fitness(front, left, right, v_tot, theta):
    """Thesis Eq. 1's increment for one tick (before the dt / 0.05 weight), on true distances."""
    f = 0.0
    if 0.2 < left < 0.6:
        f += 0.01 * v_tot * (0.6 - left)
    if 0.0 < front < 0.1:
        f -= 0.1 * v_tot * (0.2 - front)
    if 0.0 < left < 0.1:
        f -= 0.1 * v_tot * (0.2 - left)
    if 0.0 < right < 0.1:
        f -= 0.1 * v_tot * (0.2 - right)
    if theta > 15.0:
        f -= 0.01
    return f


# --- the hooks' pure-Python twin (gebt.sim.reference flies it; written apart from the njit code above) ---------


def recent_change(readings: list, k: int, lag: int = CHANGE_LAG) -> float:
    """d_left at tick k from every reading so far: readings[k] - readings[k - lag] (early ticks: the first)."""
    return readings[k] - readings[max(0, k - lag)]


def changes(readings, lag: int = CHANGE_LAG) -> np.ndarray:
    """`recent_change` of every tick of a recorded series at once."""
    readings = np.asarray(readings, np.float64)
    return readings - readings[np.maximum(np.arange(len(readings)) - lag, 0)]


class WallFollowingReference(TaskReference):
    """Eq. 1 on the current speed; the sensors (front, left, right, d_left); no end term, no metrics of its own.
    Eq. 1 is written once, `fitness`, run here as plain Python (its `py_func`); the tick loop, the lanes and
    d_left's readings are this twin's own."""

    def __init__(self):
        self.lefts: list[float] = []

    def fitness(self, total, k, weight, front, left, right, x, y, v_tot, theta):
        return total + fitness.py_func(front, left, right, v_tot, theta) * weight

    def sense(self, k, front, left, right, x, y, psi, yaw_step, noise):
        self.lefts.append(left)
        return (front, left, right, recent_change(self.lefts, k)), ()


# --- kernel hooks (gebt.sim.layout.TaskHooks: what gebt.sim.kernel's tick loop calls for this task) ---------------


@njit(cache=True, inline="always")
def kernel_init(tstate):
    """Nothing: d_left's ring fills from the first reading (`change`)."""


@njit(cache=True, inline="always")
def kernel_geometry(seg, s0, s1, sx, sy, st, n, rays):
    """Nothing: the task needs no geometry beyond the rangers'."""


@njit(cache=True, inline="always")
def kernel_fitness(k, n_ticks, n, weight, st, rays, starts, j, tstate):
    """Eq. 1 for every lane at once (it vectorises; a stopped lane adds +0.0, which changes no fitness: one is
    never -0.0), on the true ranges and the speeds and theta at the tick's start."""
    for g in range(n):
        u = st[L_U, g]
        v = st[L_V, g]
        v_tot = 10.0 * math.sqrt(u * u + v * v)
        f = fitness(rays[R_FRONT, g], rays[R_LEFT, g], rays[R_RIGHT, g], v_tot, st[L_THETA, g]) * weight
        st[L_FITNESS, g] += f if st[L_LIVE, g] != 0.0 else 0.0


@njit(cache=True, inline="always")
def kernel_sensors(k, n_ticks, dt, front, left, right, x, y, psi, yaw_step, row, normal, geometry, tstate, sens,
                   sensing):
    """`sensors` from the readings the controller sees."""
    sensors(k, front, left, right, tstate, sens)


@njit(cache=True, inline="always")
def kernel_final(tstate, dt, out):
    """No end term and no outputs."""
    return 0.0


@njit(cache=True, inline="always")
def kernel_record(sens, traj, k):
    """No columns of its own."""
    return N_TRAJ


HOOKS = TaskHooks(kernel_init, kernel_geometry, kernel_fitness, kernel_sensors, kernel_final, kernel_record,
                  normals=0, state_size=CHANGE_LAG)


# --- the arena (SPEC 4) -------------------------------------------------------------------------------------

ROOM = 6.0  # the wall-following room is ROOM x ROOM metres (SPEC 4)
QUADRANT_MARGIN = 0.25  # obstacles stay this far inside their quadrant's borders
OBSTACLE_TYPES = ("horizontal", "vertical", "corner", "circle", "diagonal")


def empty_room(start=(3.0, 3.0, 0.0)) -> Map:
    """The 6 x 6 m room without obstacles (the thesis's 'controlled and simple environment')."""
    return Map(ROOM, ROOM, room_walls(ROOM, ROOM), [], start, None, "empty-room")


def _obstacle(rng: np.random.Generator, lo_x: float, lo_y: float, side: float):
    """One obstacle inside the box [lo_x, lo_x + side] x [lo_y, lo_y + side]: (type, segments, circles)."""
    kind = OBSTACLE_TYPES[int(rng.integers(len(OBSTACLE_TYPES)))]
    hi_x, hi_y = lo_x + side, lo_y + side
    if kind in ("horizontal", "vertical"):
        length = rng.uniform(0.6, 1.5)
        a = rng.uniform(lo_x if kind == "horizontal" else lo_y, (hi_x if kind == "horizontal" else hi_y) - length)
        b = rng.uniform(lo_y if kind == "horizontal" else lo_x, hi_y if kind == "horizontal" else hi_x)
        seg = [a, b, a + length, b] if kind == "horizontal" else [b, a, b, a + length]
        return kind, [seg], []
    if kind == "corner":
        arm_x, arm_y = rng.uniform(0.5, 1.2), rng.uniform(0.5, 1.2)
        orientation = int(rng.integers(4))  # which way the two arms point from the shared end
        sx, sy = (1.0 if orientation in (0, 3) else -1.0), (1.0 if orientation in (0, 1) else -1.0)
        cx = rng.uniform(lo_x + (arm_x if sx < 0 else 0.0), hi_x - (arm_x if sx > 0 else 0.0))
        cy = rng.uniform(lo_y + (arm_y if sy < 0 else 0.0), hi_y - (arm_y if sy > 0 else 0.0))
        return kind, [[cx, cy, cx + sx * arm_x, cy], [cx, cy, cx, cy + sy * arm_y]], []
    if kind == "circle":
        r = rng.uniform(0.15, 0.35)
        return kind, [], [[rng.uniform(lo_x + r, hi_x - r), rng.uniform(lo_y + r, hi_y - r), r]]
    length = rng.uniform(0.6, 1.5)
    rising = bool(rng.integers(2))  # +45 or -45 degrees
    d = length / math.sqrt(2.0)
    x0, y0 = rng.uniform(lo_x, hi_x - d), rng.uniform(lo_y, hi_y - d)
    seg = [x0, y0, x0 + d, y0 + d] if rising else [x0, y0 + d, x0 + d, y0]
    return kind, [seg], []


def random_room(seed: int) -> Map:
    """The random 6 x 6 m room of SPEC 4: one obstacle per quadrant, a start pose with 0.5 m clearance.
    A pure function of `seed` (numpy's PCG64 generator); draws in a fixed order: the four quadrants (SW, SE,
    NW, NE) each type then geometry, then start positions until one has clearance, then the heading."""
    seed = _check_seed(seed)
    rng = np.random.default_rng(seed)
    half = ROOM / 2
    segments, circles = room_walls(ROOM, ROOM), []
    for qy in (0.0, half):
        for qx in (0.0, half):
            _, segs, circs = _obstacle(rng, qx + QUADRANT_MARGIN, qy + QUADRANT_MARGIN, half - 2 * QUADRANT_MARGIN)
            segments += segs
            circles += circs
    seg_arr, cir_arr = np.array(segments), np.array(circles).reshape(-1, 3)
    for _ in range(10000):
        x, y = rng.uniform(0.0, ROOM), rng.uniform(0.0, ROOM)
        if point_clearance(seg_arr, cir_arr, x, y) >= START_CLEARANCE:
            break
    else:  # cannot happen for this room: the obstacles leave most of it free
        raise GebtError(f"random room {seed}: no start position with {START_CLEARANCE} m clearance")
    psi = rng.uniform(-math.pi, math.pi)
    return Map(ROOM, ROOM, seg_arr, cir_arr, (x, y, psi), seed, "random-room")


# --- the task ---------------------------------------------------------------------------------------------

class WallFollowingTask(Task):
    """The thesis's first task: fly along the wall on the left. Its episodes have one phase; its summary adds
    the share of the wall outline followed (coverage); the gebt Crazyflie app logs all its sensors."""

    summary_columns = (("mean_coverage", "{:.1%}"),)
    summary_legend = "mean_coverage: share of the wall outline followed in the 0.2-0.6 m band"
    baselines = {"wall-following": "baseline.bt"}
    empty_map = staticmethod(empty_room)
    flight_logs = True
    named_in_titles = False  # its figures and tables are as they were before tasks existed

    def reference(self, m, sensors, dt, n_ticks) -> TaskReference:
        return WallFollowingReference()

    def sensor_rows(self, front, left, right, recorded):
        """(front, left, right, d_left), d_left = left(k) - left(max(0, k - 10)): from the ranges alone."""
        return np.column_stack([front, left, right, changes(left)]).astype(np.float64)

    def describe_map(self, m: Map) -> list[str]:
        x, y, psi = m.start
        return [f"{m.generator}{'' if m.seed is None else f' seed {m.seed}'}: {m.width:g} x {m.height:g} m, "
                f"{len(m.segments)} segments (4 room walls), {len(m.circles)} circles",
                f"start x={x:.3f} y={y:.3f} psi={psi:.3f}"]

    def outcome(self, metrics: dict) -> str:
        return f"coverage {metrics['coverage']:.0%}"

    def summary_line(self, metrics: dict, brief: bool = False) -> str:
        lap = "none" if metrics["lap_time"] is None else f"{metrics['lap_time']:.1f} s"
        if brief:
            return f"coverage {100 * metrics['coverage']:.1f}%, distance {metrics['distance']:.1f} m, lap {lap}"
        crashed = "none" if metrics["crash_time"] is None else f"{metrics['crash_time']:.2f} s"
        return (f"band {metrics['band_time']:.1f} s, distance {metrics['distance']:.1f} m, coverage "
                f"{metrics['coverage']:.1%}, lap {lap}, crash {crashed}")


WALL_FOLLOWING_TASK = WallFollowingTask(
    "wall-following", SENSORS, 300.0, random_room, TASK_ID,
    "follow the wall on the left in a random 6 x 6 m room with four obstacles (thesis Eq. 1)", hooks=HOOKS,
)


numba_cache.key_on_imports(__name__)  # its cached kernels are keyed on the modules they inline too
