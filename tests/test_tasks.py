"""gebt.tasks: every registered task implements the Task interface, nothing outside the package asks for a task's
name, and a new task is one module plus one `register_task` line."""

import ast
import dataclasses
import inspect
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
import pytest  # noqa: E402
from helpers import run  # noqa: E402

import gebt  # noqa: E402
from gebt.sim import simulation as sim  # noqa: E402
from gebt.errors import GebtError  # noqa: E402
from gebt.sensors import SENSOR_SETS  # noqa: E402
from gebt.tasks import (MAP_GENERATORS, TASKS, Task, get_task, infer_task, register_task, resolve_task,  # noqa: E402
                        unregister_task)
from gebt.tasks.task import SHARED_SUMMARY_COLUMNS  # noqa: E402

SRC = Path(gebt.__file__).parent
# gebt.world re-exports the wall-following generator it held before the task module did (its old import path)
ALLOWED = {("world.py", "from .tasks import wall_following")}


@pytest.mark.parametrize("name", list(TASKS))
def test_every_registered_task_implements_the_task_interface(name, tmp_path):
    task = get_task(name)
    assert isinstance(task, Task) and task.name == name and not inspect.isabstract(type(task))
    assert task.sensor_sets[0] == task.sensors and task.check_start(None) == task.starts[0]
    assert task.recorded_start in task.starts and MAP_GENERATORS[name] is task.make_map
    for s in task.sensor_sets:
        assert s.name in SENSOR_SETS and task.sensor_set(s.name) == s
        file = task.baseline_file(s)
        assert file is None or (SRC / "data" / file).is_file()
    assert set(task.baselines) <= {s.name for s in task.sensor_sets}
    assert set(task.never_shares) <= set(task.metrics)
    # its maps: made, checked, described, drawn (matplotlib and the replay's SVG)
    m = task.map(0)
    assert m.task == name and task.check_map(m) is m
    lines = task.describe_map(m)
    assert lines and all(isinstance(line, str) and line for line in lines)
    fig, ax = plt.subplots()
    task.draw_arena(ax, m)
    plt.close(fig)
    under, over = task.svg_arena(m, lambda x, y: (x, y), 10.0)
    assert all(isinstance(e, str) and e.startswith("<") for e in [*under, *over])
    other = next((t for t in TASKS.values() if t is not task), None)
    if other is not None:
        with pytest.raises(GebtError, match=f"cannot be flown in the {name} task"):
            task.check_map(other.map(0))
    # an episode: its outcome and summary lines; a comparison: every summary column and study field it names
    from gebt.comparison import compare

    ep = sim.fly("baseline" if task.baselines else "sgba", 0, task=task, duration=2.0)
    assert task.outcome(ep.metrics) and task.summary_line(ep.metrics) and task.summary_line(ep.metrics, brief=True)
    half = task.return_row(ep.settings)
    assert half is None or 0 < half <= len(ep["x"])
    cmp = compare(["sgba", "sgba:ref=0.5"] if not task.baselines else ["baseline", "sgba"], maps=2, duration=2.0,
                  task=task, n_resamples=10)
    columns, legend = task.summary_table_columns()
    assert columns[:len(SHARED_SUMMARY_COLUMNS)] == SHARED_SUMMARY_COLUMNS and legend
    for c in cmp.summary["controllers"]:
        assert all(key in c for key, _ in columns) and all(key in c for _, key in task.study_fields)
        for _, _, more in task.summary_tables():
            assert all(key in c for key, _, _ in more)
    assert cmp.task == name
    figures = cmp.figures()
    for fig in figures.values():
        plt.close(fig)


def test_a_task_that_is_not_a_task_is_refused_and_an_unknown_name_is_named():
    with pytest.raises(GebtError, match="a task is a gebt.tasks.Task"):
        register_task("corridor")
    with pytest.raises(GebtError, match="unknown task 'corridor'"):
        get_task("corridor")


def test_resolve_task_returns_the_task_object_and_infer_task_its_name():
    nav = get_task("navigation")
    assert resolve_task(nav) is nav and resolve_task("navigation") is nav
    assert resolve_task() is get_task("wall-following")
    assert infer_task(nav) == "navigation" and infer_task(None, ["baseline:sensors=extended"]) == "navigation"


# --- nothing outside gebt.tasks asks for a task's name -------------------------------------------------------

def _names_a_task(node, names) -> bool:
    """A constant naming a task or a sensor set, or a tuple/list/set of them."""
    if isinstance(node, ast.Constant):
        return node.value in names
    if isinstance(node, (ast.Tuple, ast.List, ast.Set)):
        return any(_names_a_task(e, names) for e in node.elts)
    return False


def _task_id(node) -> bool:
    """A task id or a task-specific flag: TASK_NAVIGATION, NAV.TASK_ID, task.kernel_id, is_nav..."""
    name = node.id if isinstance(node, ast.Name) else node.attr if isinstance(node, ast.Attribute) else ""
    return name.startswith(("TASK_NAVIGATION", "TASK_WALL")) or name in ("TASK_ID", "kernel_id", "TASK_NAME") \
        or name.startswith("is_nav")


TASK_MODULES = ("navigation", "wall_following")


def task_name_questions(source: str) -> list[tuple[int, str]]:
    """(line, what) for each place `source` asks which task it is in: a comparison with a task's or a sensor
    set's name or with a task id, or an import from one task's module."""
    names = set(TASKS) | set(SENSOR_SETS)
    out = []
    for node in ast.walk(ast.parse(source)):
        if isinstance(node, ast.Compare):
            operands = [node.left, *node.comparators]
            if any(_names_a_task(o, names) or _task_id(o) for o in operands):
                out.append((node.lineno, ast.unparse(node)))
        elif isinstance(node, ast.ImportFrom):
            module = (node.module or "").split(".")[-1]
            if module in TASK_MODULES or module == "tasks" and any(a.name in TASK_MODULES for a in node.names):
                imported = ", ".join(a.name for a in node.names)
                out.append((node.lineno, f"from {'.' * node.level}{node.module or ''} import {imported}"))
    return out


def test_the_check_finds_the_questions_it_is_for():
    found = task_name_questions('if task == "navigation":\n    pass\nx = t.name in ("wall-following", "x")\n'
                                'y = task.kernel_id == K.TASK_NAVIGATION\nfrom .tasks.navigation import outcome\n'
                                'z = sensors.name != "exploration"\nok = task == DEFAULT_TASK\n'
                                'from .tasks import get_task, navigation\n')
    assert sorted(line for line, _ in found) == [1, 3, 4, 5, 6, 8]


def test_nothing_outside_gebt_tasks_asks_for_a_tasks_name():
    """Code outside gebt.tasks asks the Task: its methods and attributes, never `task == "navigation"` (the
    kernel, its pure-Python twin and the trace included: each takes the task's hooks, twin and sensor rows)."""
    found = []
    for path in sorted(SRC.rglob("*.py")):
        rel = path.relative_to(SRC)
        if rel.parts[0] == "tasks":
            continue
        found += [f"{rel}:{line}: {what}" for line, what in task_name_questions(path.read_text(encoding="utf-8"))
                  if (str(rel), what) not in ALLOWED]
    assert not found, "ask the Task instead:\n" + "\n".join(found)


# --- a new task is one module plus one registry line ---------------------------------------------------------

def _corridor(seed: int):
    """A 6 x 1.2 m corridor, the start at its west end (the seed only moves the start along it)."""
    from gebt.world import Map, room_walls

    rng = np.random.default_rng(seed)
    return Map(6.0, 1.2, room_walls(6.0, 1.2), [], (float(rng.uniform(0.5, 1.0)), 0.6, 0.0), seed, "corridor",
               "corridor")


@pytest.fixture
def corridor():
    """A third task, as its module would define it: the wall-following sensors and fitness (its kernel hooks)
    in a corridor; registered for the test only."""
    from gebt.tasks.wall_following import HOOKS, TASK_ID, WallFollowingTask

    class CorridorTask(WallFollowingTask):
        named_in_titles = True
        empty_map = None

        def describe_map(self, m):
            return [f"corridor {m.width:g} x {m.height:g} m, start x={m.start[0]:.3f}"]

    task = CorridorTask("corridor", get_task("wall-following").sensors, 20.0, _corridor, TASK_ID, "a corridor",
                        hooks=HOOKS)
    register_task(task)
    yield task
    unregister_task("corridor")


def test_a_third_task_flies_through_the_commands_from_its_registration_alone(corridor, tmp_path):
    r = run("map", "--task", "corridor", "--seed", 3)
    assert r.exit_code == 0 and r.output.startswith("corridor 6 x 1.2 m"), r.output
    assert run("map", "--task", "corridor", "--empty").output.count("wall-following task's empty room") == 1
    saved = tmp_path / "c.json"
    assert run("map", "--task", "corridor", "-o", saved).exit_code == 0
    from gebt.world import load_map

    assert load_map(saved).task == "corridor"
    ep = sim.fly("baseline", 0, task="corridor", duration=5.0)
    assert ep.settings["task"] == "corridor" and ep.map.generator == "corridor"
    res = sim.simulate(["baseline"], [0, 1], task=corridor, duration=5.0)
    assert res.fitness.shape == (1, 2)
    cmp = gebt.compare(["baseline", "sgba"], maps=2, duration=5.0, task="corridor", n_resamples=10)
    assert cmp.task == "corridor" and len(cmp.rows()) == 4
    r = run("compare", "baseline", "sgba", "--task", "corridor", "--maps", 2, "--duration", 5, "--resamples", 10,
            "-o", tmp_path / "cmp")
    assert r.exit_code == 0 and "task corridor" in r.output, r.output
    from gebt.views.replay import replay_html

    page = replay_html(["baseline", "sgba"], 1, task="corridor", duration=5.0)
    assert "corridor seed 1" in page and 'class="room"' not in page
    fig, episodes = gebt.comparison.trajectories(["baseline"], 1, task="corridor", duration=5.0)
    plt.close(fig)
    assert episodes["baseline"].settings["task"] == "corridor"
    run_ = gebt.evolve(None, tmp_path / "run", task="corridor", population=4, generations=2, duration=5.0,
                       progress=False)
    assert run_.config.task == "corridor" and infer_task(None, [tmp_path / "run"]) == "corridor"
    assert gebt.compare([tmp_path / "run", "baseline"], maps=2, n_resamples=10).task == "corridor"
    with pytest.raises(GebtError, match="cannot be flown in the corridor task"):
        sim.simulate(["baseline"], [get_task("wall-following").map(0)], task="corridor", duration=1.0)
    assert dataclasses.is_dataclass(corridor)


def test_the_summary_constants_moved_to_the_tasks_still_read_from_their_old_modules_with_a_warning():
    import sys

    import gebt.comparison as comparison

    study = sys.modules["gebt.study"]
    nav, wf = get_task("navigation"), get_task("wall-following")
    with pytest.warns(DeprecationWarning, match="SUMMARY_COLUMNS is deprecated"):
        assert comparison.SUMMARY_COLUMNS == wf.summary_table_columns()[0]
    with pytest.warns(DeprecationWarning, match="RETURN_COLUMNS is deprecated"):
        assert comparison.RETURN_COLUMNS == nav.summary_tables()[0][2]
    with pytest.warns(DeprecationWarning, match="NAVIGATION_FIELDS is deprecated"):
        assert study.NAVIGATION_FIELDS[:2] == ["start_found_share", "rooms_visited"]
    from gebt.world import random_room  # the generator's old home

    assert random_room(3).same_as(wf.map(3))


def test_a_sensor_set_that_would_overwrite_a_slot_the_hooks_fill_is_refused():
    from gebt.sensors import SensorSet, change_sensor
    from gebt.tasks import NAVIGATION_TASK

    extended = NAVIGATION_TASK.sensor_set("extended")  # nine sensors, and the raw RSSI sample in the tenth slot
    ten = SensorSet("ten", (*extended.sensors, change_sensor("d_front")), extended.rssi_rule, extended.rssi_window)
    with pytest.raises(GebtError, match=r"its sensors need 11 floats of the kernel's 10 \(its hooks fill 1 past"):
        register_task(dataclasses.replace(NAVIGATION_TASK, name="nav10", sensor_sets=(*NAVIGATION_TASK.sensor_sets,
                                                                                       ten)))
    assert "nav10" not in TASKS and "ten" not in SENSOR_SETS
