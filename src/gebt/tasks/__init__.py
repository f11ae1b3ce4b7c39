"""Tasks: what a controller is asked to do (SPEC 11: a map generator, a sensor set, a fitness, a duration).

One module per task owns its parts: `wall_following` (the thesis's first experiment) and `navigation` (the
exploration-and-return experiment of SPEC 11: its nine-room arenas, sensors, fitness and metrics). Each has
its map generator, its pure-Python references and its kernel hooks (njit functions gebt.kernel inlines,
dispatching on the task's TASK_ID). A `Task` binds a name to its sensor set (gebt.sensors), its default
episode duration, its map generator, its kernel id and the names of its per-episode outputs. Adding a task:
a module here with those parts, one dispatch line per hook in gebt.kernel, and an entry in TASKS.
"""

from __future__ import annotations

from ..errors import GebtError
from ..world import Map
from .task import Task
from .navigation import NAVIGATION_TASK
from .wall_following import WALL_FOLLOWING_TASK

TASKS: dict[str, Task] = {t.name: t for t in (WALL_FOLLOWING_TASK, NAVIGATION_TASK)}

# every task's map generator (map files name one of these)
MAP_GENERATORS = {t.name: t.make_map for t in TASKS.values()}


def make_map(task: str, seed: int) -> Map:
    """The map of `task`'s generator for `seed`."""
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


__all__ = ["MAP_GENERATORS", "NAVIGATION_TASK", "TASKS", "Task", "WALL_FOLLOWING_TASK", "get_task", "make_map"]
