"""Tasks: what a controller is asked to do (SPEC 11), each one module that owns all of it.

`Task` (gebt.tasks.task) is the interface: the task's sensors and sensor sets, its map generator and map
checks, its fitness (the kernel hooks, njit, beside their pure-Python references), its metrics and their
summary columns, its outcome text, its baseline trees and the drawing of its arena. `wall_following` (the
thesis's first experiment) and `navigation` (the exploration-and-return experiment of SPEC 11) implement it.
Code outside this package asks the Task, never for a task's name: a command resolves its task once where it
enters (`resolve_task`, or `get_task` for a name) and passes the Task object down.

Adding a task (tests/test_tasks.py's corridor does 1 and 2 alone, and flies through map, simulate, compare and
evolve):

1. a module here: its map generator, its sensor sets (gebt.sensors.SensorSet; registering the task makes them
   known by name: `# sensors:` lines, --sensors, run folders), a `Task` subclass implementing the abstract
   methods (`describe_map`, `outcome`, `summary_line`) and overriding what it has more to say about (the
   defaults say nothing), and its instance (its `metrics` declared as gebt.objectives.Metric with a direction
   are objectives too);
2. one line in this file: `register_task(MY_TASK)`;
3. when it has a baseline tree: the `.bt` file in gebt/data, named in `Task.baselines`;
4. when it flies kernel hooks of its own (rather than an existing task's: a subclass of that task's class, its
   `kernel_id` and `hooks`): in its module, its njit hooks as a gebt.sim.layout.TaskHooks (`HOOKS`: init, geometry,
   fitness, sensors, final, record, map_data, within gebt.sim.layout's sizes) and a `kernel_id` of its own; the
   kernel compiles a copy of its tick loop with them; and, in the same module, their pure-Python twin
   (`Task.reference`, a gebt.tasks.task.TaskReference, which gebt.sim.reference's episode flies for the tests'
   tick-by-tick comparison) and `Task.sensor_rows` (the sensor vectors of a recorded episode, for `simulate
   --trace`, the replay and `flight --tree`); tests/test_third_task.py's goal task does all of 4 in its test
   file.

Nothing else: the simulator, its pure-Python reference, the trace, compare, study, robustness, the replay, the
plots and the CLI read the task through `Task` (gebt/export/c.py too, but for a sensor the Crazyflie app must
compute from its rangers: docs/design.md, "a sensor").
"""

from __future__ import annotations

import os
from pathlib import Path

from ..errors import GebtError
from ..world import DEFAULT_TASK, Map
from .task import Task, TaskReference
from .navigation import NAVIGATION_TASK
from .wall_following import WALL_FOLLOWING_TASK

TASKS: dict[str, Task] = {}  # by name, in registration order (a file that names no task: DEFAULT_TASK's)
MAP_GENERATORS: dict = {}  # every task's map generator, by task name (map files name one of these)


def register_task(task: Task) -> Task:
    """Make `task` known by its name to every command, map file and run folder (`get_task`, `--task`), checked
    against what the kernel holds (gebt.sim.layout), its sensor sets known by name (gebt.sensors.SENSOR_SETS);
    GebtError naming the problem. A task that flies another's kernel hooks shares its kernel id and its
    `hooks`; a kernel id of its own needs hooks of its own. A sensor set's name is one set's: another task
    may read it, not other sensors under it."""
    from .. import sensors
    from ..sim import layout

    if not isinstance(task, Task):
        raise GebtError(f"a task is a gebt.tasks.Task, not {type(task).__name__}")
    if task.name in TASKS:
        raise GebtError(f"a task named {task.name!r} is already registered")
    owner = next((t for t in TASKS.values() if t.kernel_id == task.kernel_id), None)
    if owner is not None and task.hooks is not owner.hooks:
        raise GebtError(f"task {task.name!r}: kernel id {task.kernel_id} is {owner.name}'s, which flies other hooks")
    if not isinstance(task.hooks, layout.TaskHooks):
        raise GebtError(f"task {task.name!r} has no kernel hooks (a gebt.sim.layout.TaskHooks)")
    for what, n, most in (("state", task.hooks.state_size, layout.TSTATE_SIZE),
                          ("sensors", max(len(s) for s in task.sensor_sets) + task.hooks.sensor_slots,
                           layout.N_SENSORS_MAX),
                          ("metrics", len(task.metrics), layout.N_TASK_OUT)):
        if n > most:
            more = f" (its hooks fill {task.hooks.sensor_slots} past them)" if what == "sensors" and \
                task.hooks.sensor_slots else ""
            raise GebtError(f"task {task.name!r}: its {what} need {n} floats of the kernel's {most}{more}; "
                            "gebt.sim.layout sets how many")
    sensors.add_sensor_sets(task.name, task.sensor_sets)  # (checked first: nothing registered on a refusal)
    TASKS[task.name] = task
    MAP_GENERATORS[task.name] = task.make_map
    return task


def unregister_task(name: str) -> None:
    """Forget the task `name` registered, and the sensor sets no other task reads (tests)."""
    from .. import sensors

    TASKS.pop(name, None)
    MAP_GENERATORS.pop(name, None)
    sensors.remove_sensor_sets(name)


def task_of_kernel_id(kernel_id: int) -> Task:
    """The first registered task whose kernel id is `kernel_id` (tasks sharing one share its hooks)."""
    for t in TASKS.values():
        if t.kernel_id == kernel_id:
            return t
    raise GebtError(f"no task has kernel id {kernel_id} (tasks: {', '.join(TASKS)})")


register_task(WALL_FOLLOWING_TASK)
register_task(NAVIGATION_TASK)


def make_map(task: str, seed: int, start: str | None = None) -> Map:
    """The map of `task`'s generator for `seed`, with the start placement `start` (None: the task's default;
    only the navigation task has several, `Task.starts`)."""
    if isinstance(task, Task):
        return task.map(seed, start)
    if task not in MAP_GENERATORS:
        raise GebtError(f"unknown task {task!r} (tasks with maps: {', '.join(MAP_GENERATORS)})")
    return TASKS[task].map(seed, start)


def get_task(task: str | Task) -> Task:
    """The registered task called `task` (a Task is returned as is); GebtError naming the tasks otherwise."""
    if isinstance(task, Task):
        return task
    try:
        return TASKS[task]
    except (KeyError, TypeError):
        raise GebtError(f"unknown task {task!r} (tasks: {', '.join(TASKS)})") from None


def run_task(path) -> str | None:
    """The task an evolve run folder records (config.toml's `task`; a run from before tasks: wall-following);
    None when `path` is not a folder with a config.toml."""
    from ..fileio import read_run_config

    if not Path(path).is_dir() or not (Path(path) / "config.toml").is_file():
        return None
    config = Path(path) / "config.toml"
    task = read_run_config(path).get("task", DEFAULT_TASK)
    if task not in TASKS:
        raise GebtError(f"{config}: unknown task {task!r} (tasks: {', '.join(TASKS)})")
    return task


def run_start(path) -> str | None:
    """The start placement an evolve run folder records (config.toml's `start`; a run from before placements:
    its task's `recorded_start`, the open floor); None when `path` is not a run folder."""
    from ..fileio import read_run_config

    task = run_task(path)
    if task is None:
        return None
    return read_run_config(path).get("start", TASKS[task].recorded_start) or TASKS[task].starts[0]


def run_sensors(path):
    """The sensor set an evolve run folder's trees read (config.toml's `sensors`, `rssi_rule`, `rssi_window`;
    a run from before sensor sets: its task's default, the thesis's); None when `path` is not a run folder."""
    from ..fileio import read_run_config

    task = run_task(path)
    if task is None:
        return None
    config = read_run_config(path)
    try:
        return TASKS[task].sensor_set(config.get("sensors") or None, config.get("rssi_rule") or None,
                                      config.get("rssi_window") or None)
    except GebtError as e:
        raise GebtError(f"{Path(path) / 'config.toml'}: {e}") from None


def infer_start(task: str, start=None, controllers=()) -> str:
    """The start placement a command flies `task`'s maps with: `start` when given (checked); else the one every
    run folder among `controllers` records, when they agree (so an old run's comparison flies the maps it was
    judged on); else the task's default."""
    t = get_task(task)
    if start is not None:
        return t.check_start(start)
    recorded = {s for c in controllers if isinstance(c, (str, os.PathLike)) and (s := run_start(c)) is not None}
    if len(recorded) == 1:
        return t.check_start(recorded.pop())
    return t.check_start(None)


def task_of_sensor_set(name: str) -> str | None:
    """The task one of whose sensor sets is called `name`, when it is one task's alone (else None)."""
    owners = [t.name for t in TASKS.values() if name in [s.name for s in t.sensor_sets]]
    return owners[0] if len(owners) == 1 else None


def _task_of_spec(spec: str) -> str | None:
    """The task a built-in tree's spec names by its sensor set (`baseline:sensors=extended`: navigation)."""
    from ..controllers import _options
    from ..trees import BUILTIN_TREES

    family, sep, rest = spec.partition(":")
    if family not in BUILTIN_TREES or not sep:
        return None
    try:
        name = _options(rest, spec).get("sensors")
    except GebtError:  # malformed: resolving the spec says so
        return None
    return None if name is None else task_of_sensor_set(name)


def resolve_task(task=None, controllers=(), maps=()) -> Task:
    """The Task a command flies in: `task` when given (a Task or a name; None: inferred), else the one every
    run folder and every `.bt` file with a `# sensors:` line among `controllers` (specs) and every Map among
    `maps` records, else wall-following. A run folder or map of another task than `task`, or run folders and
    maps of different tasks, are refused (GebtError naming them): their trees read another task's sensors,
    their maps are another task's arenas."""
    from ..trees import file_sensors

    found = []  # (what, its task)
    for c in controllers:
        if isinstance(c, (str, os.PathLike)) and (t := run_task(c)) is not None:
            found.append((f"run folder {c}", t))
        elif isinstance(c, (str, os.PathLike)) and Path(c).is_file() and (s := file_sensors(c)) is not None and \
                (t := task_of_sensor_set(s.name)) is not None:  # a controller file is a tree file
            found.append((f"tree file {c} ({s.name} sensors)", t))
        elif isinstance(c, str) and (t := _task_of_spec(c)) is not None:
            found.append((f"controller {c}", t))
    for m in maps:
        if isinstance(m, Map):
            found.append((f"map {m.generator}{'' if m.seed is None else f' seed {m.seed}'}", m.task))
    if task is not None:
        task = get_task(task)
        for what, t in found:
            if t != task.name:
                raise GebtError(f"{what} is of the {t} task, not the {task.name} task asked for")
        return task
    tasks = dict.fromkeys(t for _, t in found)
    if len(tasks) > 1:
        raise GebtError("mixed tasks: " + ", ".join(f"{what} is {t}" for what, t in found)
                        + "; give things of one task")
    return TASKS[next(iter(tasks), DEFAULT_TASK)]


def infer_task(task=None, controllers=(), maps=()) -> str:
    """The name of the task `resolve_task` resolves (kept for callers that want the name)."""
    return resolve_task(task, controllers, maps).name


__all__ = ["MAP_GENERATORS", "NAVIGATION_TASK", "TASKS", "Task", "TaskReference", "WALL_FOLLOWING_TASK", "get_task",
           "infer_start", "infer_task", "make_map", "register_task", "resolve_task", "run_sensors", "run_start",
           "run_task", "task_of_kernel_id", "task_of_sensor_set", "unregister_task"]
