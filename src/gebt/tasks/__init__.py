"""Tasks: what a controller is asked to do (SPEC 11: a map generator, a sensor set, a fitness, a duration).

One module per task owns its parts: `wall_following` (the thesis's first experiment, runnable) and
`navigation` (the exploration-and-return experiment of SPEC 11: its nine-room arenas, the reference of its
sensors and fitness; not yet flown by the kernel, so not registered in TASKS). A `Task` binds a name to its
sensor set (gebt.sensors), its default episode duration, its map generator and the kernel id that selects
its derived sensors and fitness inside gebt.kernel. Adding a task: a module here with its generator, sensor
set and references, one branch per hook in gebt.kernel under a new id, and an entry in TASKS.
"""

from __future__ import annotations

from ..errors import GebtError
from ..world import Map, random_room
from . import navigation
from .task import Task
from .wall_following import WALL_FOLLOWING_TASK

TASKS: dict[str, Task] = {t.name: t for t in (WALL_FOLLOWING_TASK,)}

# every task's map generator, also of the tasks the kernel cannot fly yet (map files name one of these)
MAP_GENERATORS = {**{t.name: t.make_map for t in TASKS.values()}, navigation.TASK_NAME: navigation.nine_rooms}


def make_map(task: str, seed: int) -> Map:
    """The map of `task`'s generator for `seed` (the navigation task's too, before it is runnable)."""
    if task not in MAP_GENERATORS:
        raise GebtError(f"unknown task {task!r} (tasks with maps: {', '.join(MAP_GENERATORS)})")
    return MAP_GENERATORS[task](seed)


def get_task(task: str | Task) -> Task:
    if isinstance(task, Task):
        return task
    try:
        return TASKS[task]
    except (KeyError, TypeError):
        raise GebtError(f"unknown task {task!r} (tasks: {', '.join(TASKS)})") from None


__all__ = ["MAP_GENERATORS", "TASKS", "Task", "WALL_FOLLOWING_TASK", "get_task", "make_map"]
