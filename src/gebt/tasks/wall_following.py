"""The wall-following task (thesis section II, SPEC 3, 4 and 7): the random 6 x 6 m room of gebt.world, the
four wall-following sensors, Eq. 1 in the kernel (its pure-Python form is gebt.reference), 300 s."""

from __future__ import annotations

from .. import kernel
from ..sensors import WALL_FOLLOWING
from ..world import random_room
from .task import Task

WALL_FOLLOWING_TASK = Task(
    "wall-following", WALL_FOLLOWING, 300.0, random_room, kernel.TASK_WALL_FOLLOWING,
    "follow the wall on the left in a random 6 x 6 m room with four obstacles (thesis Eq. 1)",
)
