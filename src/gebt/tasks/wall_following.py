"""The wall-following task (thesis section II, SPEC 3, 4 and 7): the random 6 x 6 m room of gebt.world, the
four wall-following sensors, Eq. 1, 300 s. Its kernel hooks (`sensors`, `fitness`) are inlined into
gebt.kernel, which dispatches on TASK_ID; their pure-Python form is gebt.reference."""

from __future__ import annotations

from numba import njit

from .. import numba_cache
from ..sensors import WALL_FOLLOWING
from ..world import random_room
from .task import Task

TASK_ID = 0  # the kernel's task id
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


WALL_FOLLOWING_TASK = Task(
    "wall-following", WALL_FOLLOWING, 300.0, random_room, TASK_ID,
    "follow the wall on the left in a random 6 x 6 m room with four obstacles (thesis Eq. 1)",
)


numba_cache.key_on_imports(__name__)  # its cached kernels are keyed on the modules they inline too
