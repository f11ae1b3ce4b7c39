"""The wall-following task (thesis section II, SPEC 3, 4 and 7): the random 6 x 6 m room of gebt.world, the
four wall-following sensors, Eq. 1, 300 s. Its kernel hooks (`HOOKS`: `sensors`, `fitness` over a group's
lanes) are inlined into the kernel's tick loop; their pure-Python form is gebt.reference."""

from __future__ import annotations

import math

from numba import njit

from .. import numba_cache
from ..layout import L_FITNESS, L_LIVE, L_THETA, L_U, L_V, N_TRAJ, R_FRONT, R_LEFT, R_RIGHT, TaskHooks
from ..sensors import WALL_FOLLOWING
from ..world import random_room
from .task import Task

TASK_ID = 0  # the kernel's task id (its copies of the tick loop are named by it)
CHANGE_LAG = 10  # ticks: d_left is the change of the left reading over 10 ticks (SPEC 3)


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


# --- kernel hooks (gebt.layout.TaskHooks: what gebt.kernel's tick loop calls for this task) ---------------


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


WALL_FOLLOWING_TASK = Task(
    "wall-following", WALL_FOLLOWING, 300.0, random_room, TASK_ID,
    "follow the wall on the left in a random 6 x 6 m room with four obstacles (thesis Eq. 1)", hooks=HOOKS,
)


numba_cache.key_on_imports(__name__)  # its cached kernels are keyed on the modules they inline too
