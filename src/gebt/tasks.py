"""Tasks: what a controller is asked to do (SPEC 11: a map generator, a sensor set, a fitness, a duration).

A `Task` binds a name to its sensor set (gebt.sensors), its default episode duration, its map generator and
the kernel id that selects its derived sensors and fitness inside gebt.kernel. Adding a task: a generator in
gebt.world, a sensor set in gebt.sensors, one branch per hook in gebt.kernel (`_task_sensors`,
`_task_fitness`, `_task_final`) under a new id, and an entry here.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Callable

from . import kernel
from .errors import GebtError
from .sensors import WALL_FOLLOWING, SensorSet
from .world import Map, random_room


@dataclass(frozen=True)
class Task:
    name: str
    sensors: SensorSet
    duration: float  # s, the default episode length
    make_map: Callable[[int], Map]  # seed -> map
    kernel_id: int
    description: str = ""


WALL_FOLLOWING_TASK = Task(
    "wall-following", WALL_FOLLOWING, 300.0, random_room, kernel.TASK_WALL_FOLLOWING,
    "follow the wall on the left in a random 6 x 6 m room with four obstacles (thesis Eq. 1)",
)

TASKS: dict[str, Task] = {t.name: t for t in (WALL_FOLLOWING_TASK,)}


def get_task(task: str | Task) -> Task:
    if isinstance(task, Task):
        return task
    try:
        return TASKS[task]
    except (KeyError, TypeError):
        raise GebtError(f"unknown task {task!r} (tasks: {', '.join(TASKS)})") from None
