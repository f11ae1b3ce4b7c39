"""A third task defined here alone flies through gebt (issue 22): adding a task is one module (this one: its
map generator, sensor set with a sensor of its own, kernel hooks, their pure-Python twin and the `Task`) and one
registry call, nothing in gebt edited.

The "goal" task: an empty 5 x 5 m room, the start in the south-west, a goal whose place is map data (north-
east, drawn from the seed); the sensors are the three rangers and the goal's bearing (its own); the fitness
counts the time within GOAL_RADIUS of the goal and ends with minus the closest approach; its metric is that
approach, declared with its direction (less is better), so an evolution can optimise it as an objective with
nothing else written. Its twin (`GoalReference`) flies through gebt.sim.reference's episode against the
kernel, and its `sensor_rows` let gebt.sim.trace re-tick a tree over a recorded episode.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from numba import njit

from gebt.sim import kernel as K
from gebt import tasks
from gebt.errors import GebtError
from gebt.objectives import LESS, Metric
from gebt.sim.layout import L_FITNESS, L_LIVE, L_X, L_Y, N_TRAJ, TaskHooks
from gebt.sim.reference import reference_episode
from gebt.sensors import Sensor, SensorSet
from gebt.sim.simulation import fly, simulate
from gebt.tasks import Task, TaskReference
from gebt.sim.trace import episode_sensor_rows, trace_episode
from gebt.trees import parse_tree
from gebt.world import Map

SIZE = 5.0
GOAL_RADIUS = 0.5
GOAL_SENSORS = SensorSet("goal", (Sensor("front", 0.0, 2.55, False), Sensor("left", 0.0, 2.55, False),
                                  Sensor("right", 0.0, 2.55, False), Sensor("bearing", 0.0, math.pi, True, "rad")))
TASK_ID = 7


def goal_room(seed: int) -> Map:
    rng = np.random.default_rng(seed)
    walls = [(0, 0, SIZE, 0), (SIZE, 0, SIZE, SIZE), (SIZE, SIZE, 0, SIZE), (0, SIZE, 0, 0)]
    goal = rng.uniform(3.0, 4.5, 2)
    m = Map(SIZE, SIZE, walls, [], (1.0, 1.0, float(rng.uniform(-math.pi, math.pi))), seed, "goal-room", "goal")
    object.__setattr__(m, "goal", tuple(goal))
    return m


def map_data(m: Map) -> list:
    return list(goal_room(m.seed).goal if m.seed is not None else (4.0, 4.0))


@njit(inline="always")
def init(tstate):
    tstate[0] = np.inf  # the closest approach so far


@njit(inline="always")
def geometry(seg, s0, s1, sx, sy, st, n, rays):
    pass


@njit(inline="always")
def fitness(k, n_ticks, n, weight, st, rays, starts, j, tstate):
    gx = starts[j, 3]
    gy = starts[j, 4]
    for g in range(n):
        if st[L_LIVE, g] == 0.0:
            continue
        dx = st[L_X, g] - gx
        dy = st[L_Y, g] - gy
        d = math.sqrt(dx * dx + dy * dy)
        if d < tstate[g, 0]:
            tstate[g, 0] = d
        if d < GOAL_RADIUS:
            st[L_FITNESS, g] += 0.01 * weight


@njit(inline="always")
def sensors(k, n_ticks, dt, front, left, right, x, y, psi, yaw_step, row, normal, geometry, tstate, sens,
            sensing):
    sens[0] = front
    sens[1] = left
    sens[2] = right
    b = math.atan2(row[4] - y, row[3] - x) - psi
    sens[3] = math.atan2(math.sin(b), math.cos(b))


@njit(inline="always")
def final(tstate, dt, out):
    out[0] = tstate[0]
    return -tstate[0]


@njit(inline="always")
def record(sens, traj, k):
    traj[k, N_TRAJ] = sens[3]
    return N_TRAJ + 1


class GoalReference(TaskReference):
    """The hooks above in plain Python, written apart from them (gebt.sim.reference flies it)."""

    def __init__(self, m):
        self.gx, self.gy = map_data(m)
        self.closest = math.inf

    def fitness(self, total, k, weight, front, left, right, x, y, v_tot, theta):
        d = math.hypot(x - self.gx, y - self.gy)
        self.closest = min(self.closest, d)
        return total + 0.01 * weight if d < GOAL_RADIUS else total

    def sense(self, k, front, left, right, x, y, psi, yaw_step, noise):
        b = bearing(self.gx, self.gy, x, y, psi)
        return (front, left, right, b), (b,)

    def finish(self):
        return -self.closest, {"closest": self.closest}


def bearing(gx, gy, x, y, psi):
    """The goal's bearing from the body's heading, in (-pi, pi] (numpy arrays or floats)."""
    b = np.arctan2(gy - y, gx - x) - psi
    return np.arctan2(np.sin(b), np.cos(b))


class GoalTask(Task):
    """Reach the goal: what the commands print of its maps and episodes, its Python twin, its trace rows."""

    def reference(self, m, sensors, dt, n_ticks):
        return GoalReference(m)

    def sensor_rows(self, front, left, right, recorded):
        if recorded.get("bearing") is None:
            raise GebtError("goal sensor rows need the recorded bearing")
        return np.column_stack([front, left, right, recorded["bearing"]]).astype(np.float64)

    def describe_map(self, m):
        return [f"goal room {m.width:g} x {m.height:g} m, goal at ({m.goal[0]:.2f}, {m.goal[1]:.2f})"]

    def outcome(self, metrics):
        return f"closest {metrics['closest']:.2f} m"

    def summary_line(self, metrics, brief=False):
        return f"closest {metrics['closest']:.2f} m, distance {metrics['distance']:.1f} m"


HOOKS = TaskHooks(init, geometry, fitness, sensors, final, record, map_data=map_data, state_size=1)
GOAL_TASK = GoalTask("goal", GOAL_SENSORS, 30.0, goal_room, TASK_ID, "reach the goal in an empty room",
                     metrics=(Metric("closest", LESS),), record=("bearing",), hooks=HOOKS)
HOMER = """selector
    sequence
        front < 0.3
        action speed=0.0 yaw=1.5
    sequence
        bearing > 0.15
        action speed=0.2 yaw=1.0
    sequence
        bearing < -0.15
        action speed=0.2 yaw=-1.0
    action speed=0.4 yaw=0.0
"""


@pytest.fixture
def goal_task():
    tasks.register_task(GOAL_TASK)
    yield GOAL_TASK
    tasks.unregister_task("goal")


def _expected(episode) -> tuple[float, float]:
    """The fitness and closest approach of a recorded episode, from its trajectory, in Python."""
    gx, gy = episode.map.goal
    d = np.sqrt((episode["x"] - gx) ** 2 + (episode["y"] - gy) ** 2)
    total = 0.0
    for dk in d:
        if dk < GOAL_RADIUS:
            total += 0.01
    return total - d.min(), d.min()


def test_a_task_from_one_module_flies_through_simulate_and_fly(goal_task):
    tree = parse_tree(HOMER, GOAL_SENSORS)
    ep = fly(tree, 3, task="goal")
    assert ep.columns[-1] == "bearing" and len(ep.trajectory) == 600
    fitness, closest = _expected(ep)
    assert ep.metrics["closest"] == pytest.approx(closest, abs=1e-12)
    assert ep.metrics["fitness"] == pytest.approx(fitness, abs=1e-12)
    assert closest < GOAL_RADIUS  # the homer gets there
    assert np.allclose(ep["bearing"], bearing(*ep.map.goal, ep["x"], ep["y"], ep["psi"]), atol=1e-12)
    res = simulate([tree, "sgba"], range(4), task="goal")
    assert res.task == "goal" and res.fitness.shape == (2, 4) and res.closest.shape == (2, 4)
    assert res.fitness[0, 3] == ep.metrics["fitness"] and res.closest[0, 3] == ep.metrics["closest"]
    assert (res.closest[0] < res.closest[1]).all()  # homing beats following walls


def test_a_task_outside_gebt_is_not_cached_and_leaves_the_built_in_kernels_alone(goal_task):
    assert type(K._flyer_callback(TASK_ID, K.CTRL_BT, False, False)._cache).__name__ == "NullCache"
    assert not K.flyer_cached(TASK_ID, K.CTRL_BT)
    wall = tasks.get_task("wall-following").kernel_id
    assert type(K._flyer_callback(wall, K.CTRL_BT, False, False)._cache).__name__ != "NullCache"


def test_registering_refuses_a_taken_name_or_kernel_id_and_what_the_kernel_cannot_hold(goal_task):
    with pytest.raises(GebtError, match="already"):
        tasks.register_task(GOAL_TASK)
    with pytest.raises(GebtError, match="kernel id"):
        tasks.register_task(GoalTask("other", GOAL_SENSORS, 30.0, goal_room, tasks.get_task("navigation").kernel_id,
                                     hooks=HOOKS))
    with pytest.raises(GebtError, match="state"):
        tasks.register_task(GoalTask("big", GOAL_SENSORS, 30.0, goal_room, 8, hooks=HOOKS._replace(
            state_size=10 ** 6)))
    with pytest.raises(GebtError, match="hooks"):
        tasks.register_task(GoalTask("none", GOAL_SENSORS, 30.0, goal_room, 9))


def test_the_task_flies_through_compare_and_evolve_too(goal_task, tmp_path):
    import gebt

    homer, straight = tmp_path / "homer.bt", tmp_path / "straight.bt"
    homer.write_text(HOMER)
    straight.write_text("sequence\n    action speed=0.4 yaw=0.0\n")
    cmp = gebt.compare([homer, straight, "sgba"], maps=3, task="goal", n_resamples=100)
    assert cmp.task == "goal" and {r["controller"] for r in cmp.rows()} == {"homer", "straight", "sgba"}
    assert all("closest" in r for r in cmp.rows())  # its own metric, in every row
    files = {p.name for p in cmp.write(tmp_path / "cmp")}
    assert {"results.csv", "summary.json", "bootstrap_straight_vs_homer.png"} <= files
    with pytest.raises(GebtError, match="has no version over the goal sensors"):  # no baseline to start from
        gebt.evolve(None, tmp_path / "refused", task="goal", population=4, generations=2, duration=5.0,
                    progress=False)
    run = gebt.evolve(None, tmp_path / "run", task="goal", population=4, generations=2, duration=5.0,
                      init="random", progress=False)
    assert run.config.task == "goal" and len(run.logbook) == 2
    assert gebt.compare([tmp_path / "run", homer], maps=2, n_resamples=10).task == "goal"  # the folder names it


@pytest.mark.parametrize("options", [{"crash": "block"}, {"crash": "stop", "sensor_noise": 0.0},
                                     {"crash": "block", "sensor_period": 0.12, "noise_seed": 4, "dt": 0.04}])
def test_its_python_twin_flies_through_the_reference_episode_as_the_kernel_does(goal_task, options):
    """gebt.sim.reference asks the task's twin: the whole trajectory (its bearing column too) and every metric as
    the kernel's, for the homer and a tree that runs into the wall."""
    crasher = parse_tree("selector\n    bearing > 3.0\n    action speed=0.5 yaw=0.1\n", GOAL_SENSORS)
    for tree, seed in ((parse_tree(HOMER, GOAL_SENSORS), 3), (crasher, 5)):
        m = goal_room(seed)
        ref, rows = reference_episode(tree, m, duration=20.0, task=GOAL_TASK, **options)
        ep = fly(tree, m, duration=20.0, task="goal", **options)
        rows = np.array(rows)
        assert ep.trajectory.shape == rows.shape and ep.columns[-1] == "bearing"
        np.testing.assert_allclose(ep.trajectory, rows, rtol=0, atol=1e-9)
        for key in ("fitness", "closest", "distance", "band_time"):
            assert ep.metrics[key] == pytest.approx(ref[key], abs=1e-9), key
        for key in ("collisions", "crash_time", "lap_time"):
            assert ep.metrics[key] == ref[key], key
    assert ref["crash_time"] is not None  # the crasher reached the wall


def test_a_task_without_a_twin_is_refused_by_the_reference(goal_task):
    bare = GoalTask.__mro__[1]  # Task: its default refuses
    with pytest.raises(GebtError, match="no pure-Python reference"):
        bare.reference(GOAL_TASK, goal_room(0), GOAL_SENSORS, 0.05, 10)
    with pytest.raises(GebtError, match="no sensor derivation"):
        bare.sensor_rows(GOAL_TASK, [0.0], [0.0], [0.0], {})


def test_its_trace_rows_come_from_its_recorded_bearing(goal_task):
    tree = parse_tree(HOMER, GOAL_SENSORS)
    ep = fly(tree, 2, task="goal", duration=15.0)
    rows = episode_sensor_rows(ep, "goal")
    np.testing.assert_array_equal(rows, np.column_stack([ep["front_noisy"], ep["left_noisy"], ep["right_noisy"],
                                                         ep["bearing"]]))
    tr = trace_episode(ep, tree, "goal")  # re-ticked over them, the tree gives the kernel's commands
    assert tr.sensors is GOAL_SENSORS and len(tr.writer) == len(ep.trajectory)
    with pytest.raises(GebtError, match="recorded bearing"):
        GOAL_TASK.sensor_rows(ep["front_noisy"], ep["left_noisy"], ep["right_noisy"], {})


def test_its_sensor_set_is_known_by_name_while_it_is_registered(goal_task, tmp_path):
    from gebt import sensors
    from gebt.trees import file_sensors, load_tree

    assert sensors.SENSOR_SETS["goal"] is GOAL_SENSORS
    path = tmp_path / "homer.bt"
    path.write_text("# sensors: goal\n" + HOMER)
    assert file_sensors(path) is GOAL_SENSORS and tasks.resolve_task(controllers=[path]) is GOAL_TASK
    assert load_tree(path, GOAL_SENSORS) == parse_tree(HOMER, GOAL_SENSORS)
    clash = SensorSet("goal", GOAL_SENSORS.sensors[:3])  # its name, other sensors
    with pytest.raises(GebtError, match="sensor set named 'goal' is already goal's"):
        tasks.register_task(GoalTask("clash", clash, 30.0, goal_room, 11, hooks=HOOKS))
    assert "clash" not in tasks.TASKS and sensors.SENSOR_SETS["goal"] is GOAL_SENSORS
    tasks.unregister_task("goal")
    assert "goal" not in sensors.SENSOR_SETS and "wall-following" in sensors.SENSOR_SETS
    tasks.register_task(GOAL_TASK)  # for the fixture to unregister


def test_the_tasks_own_metric_is_an_objective_nsga2_optimises(goal_task, tmp_path):
    """Its metric, declared with a direction in its module alone, is an objective: NSGA-II minimises it, and
    the logbook, the front's files and the run's records carry it, its values those of the episodes."""
    import csv
    import json

    import gebt
    from gebt.evolution import Engine, EvolveConfig, make_mapper
    from gebt.world import training_seed

    settings = dict(task="goal", population=8, generations=3, duration=6.0, init="random", seed=5,
                    objectives="fitness,closest", checkpoint_every=1)
    cfg = EvolveConfig(**settings).validate()
    assert Engine(cfg, make_mapper(cfg), None).individual.fitness.weights == (1.0, -1.0)  # closest: less is better
    run = gebt.evolve(None, tmp_path / "run", progress=False, **settings)
    out = tmp_path / "run"
    assert 'objectives = "fitness,closest"' in (out / "config.toml").read_text()
    assert json.loads((out / "result.json").read_text())["selection"]["objectives"] == ["fitness", "closest"]
    assert list(run.logbook[0])[-4:] == ["closest_min", "closest_mean", "closest_max", "front_size"]
    assert (out / "pareto/fronts.csv").read_text().splitlines()[0] == "generation,fitness,closest"
    table = list(csv.DictReader((out / "pareto/pareto.csv").open()))
    assert list(table[0]) == ["file", "chosen", "train_fitness", "train_closest"]
    # each front tree's values are its episodes' on the last generation's training map, computed in Python
    seed = training_seed(5, 2, 0)
    for row in table:
        ep = fly(gebt.load_tree(out / "pareto" / row["file"], GOAL_SENSORS), seed, task="goal", duration=6.0,
                 noise_seed=5)
        fitness, closest = _expected(ep)
        assert float(row["train_closest"]) == pytest.approx(closest, abs=1e-12)
        assert float(row["train_fitness"]) == pytest.approx(fitness, abs=1e-12)
    assert run.logbook[-1]["closest_min"] == min(float(r["train_closest"]) for r in table)  # the front holds it


def test_gebt_evolve_offers_the_tasks_metric_in_its_help_and_errors(goal_task, tmp_path):
    from click.testing import CliRunner

    from gebt.cli import main

    text = " ".join(CliRunner().invoke(main, ["evolve", "--help"]).output.split())
    assert "; goal also closest." in text
    r = CliRunner().invoke(main, ["evolve", "--task", "goal", "--objectives", "fitness,closer", "-q", "-o",
                                  str(tmp_path / "r")])
    assert r.exit_code == 2 and r.output.strip().endswith("band_time, distance, closest)"), r.output
    assert len(r.output.strip().splitlines()) == 1 and not (tmp_path / "r").exists()


def test_a_metric_without_a_direction_is_not_an_objective():
    plain = GoalTask("plain", GOAL_SENSORS, 30.0, goal_room, TASK_ID, metrics=("closest",), hooks=HOOKS)
    from gebt.objectives import parse_objectives

    assert parse_objectives("fitness,closest", GOAL_TASK) == ("fitness", "closest")
    with pytest.raises(GebtError, match=r"unknown objective 'closest' \(objectives of the plain task: fitness, "):
        parse_objectives("fitness,closest", plain)
    with pytest.raises(GebtError, match="a common objective, distance"):
        GoalTask("clash", GOAL_SENSORS, 30.0, goal_room, TASK_ID, metrics=(Metric("distance", LESS),), hooks=HOOKS)
    with pytest.raises(GebtError, match="its direction is MORE"):
        Metric("closest", 2.0)
