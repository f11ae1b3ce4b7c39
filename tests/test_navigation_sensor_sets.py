"""The navigation task's sensor sets (issue 23): the thesis's seven (`exploration`) and `extended` (rssi_level,
returning, rssi_direction by the first difference), chosen and recorded by a run, followed by every command
that reads its trees; a set's RSSI rule and window checked; old run folders and tree files read as the
thesis's."""

import re

import numpy as np
import pytest

from gebt.errors import GebtError
from gebt.evolution import EvolveConfig, Run
from gebt.mapping import Mapper
from gebt.sensors import EXPLORATION, EXTENDED
from gebt.sim.simulation import fly, simulate
from gebt.tasks import get_task, run_sensors
from gebt.trees import file_sensors, load_tree, parse_tree
from helpers import refused, run

NAV = "navigation"

# reads rssi_direction: a change of its rule changes the flight
STEERS_BY_DIRECTION = """selector
    sequence
        front < 0.5
        action speed=0.0 yaw=1.2
    sequence
        rssi_direction < 0.0
        action speed=0.2 yaw=1.0
    action speed=0.3 yaw=-0.3
"""


@pytest.fixture(scope="module")
def extended_run(tmp_path_factory):
    out = tmp_path_factory.mktemp("ext") / "run"
    r = run("evolve", "--task", NAV, "--sensors", "extended", "--population", 8, "--generations", 2,
            "--duration", 30, "--init", "random", "--seed", 4, "-o", out, "-q")
    assert r.exit_code == 0, r.output
    return out


def test_a_run_records_its_sensor_set_and_its_trees_name_it(extended_run):
    config = (extended_run / "config.toml").read_text()
    assert 'sensors = "extended"' in config and 'rssi_rule = "first-difference"' in config
    assert "rssi_window = 2.0" in config
    assert "# sensors: extended, rssi_rule=first-difference, rssi_window=2\n" in (extended_run / "best.bt").read_text()
    assert run_sensors(extended_run) == EXTENDED
    loaded = Run.load(extended_run)
    assert loaded.config.sensor_set() == EXTENDED


def test_the_grammar_chooses_among_the_sets_sensors():
    rng = np.random.default_rng(0)
    mapper = Mapper(sensors=EXTENDED)
    used = set()
    for _ in range(40):
        tree = mapper.decode(rng.integers(0, 2, 2000)).tree
        used |= {n.sensor for n in _conditions(tree)}
    assert {7, 8} <= used and used <= set(range(9))


def _conditions(tree):
    from gebt.trees import Condition, walk

    return [n for n, _ in walk(tree) if isinstance(n, Condition)]


def test_commands_fly_and_export_a_run_with_its_own_set(extended_run, tmp_path):
    best = load_tree(extended_run, EXTENDED)
    want = simulate([best], [0, 1], task=NAV, duration=30.0, sensors=EXTENDED).fitness
    got = simulate([str(extended_run)], [0, 1], task=NAV, duration=30.0).fitness  # the folder's set
    assert np.array_equal(got, want)
    xml = run("export", extended_run, "--to", "btcpp")
    assert xml.exit_code == 0 and "rssi_level, returning" in xml.output
    header = run("export", extended_run, "--to", "c", "-o", tmp_path / "tree.c")
    assert header.exit_code == 0 and "BT_SENSOR_RETURNING" in (tmp_path / "tree.h").read_text()
    refused(run("export", extended_run, "--to", "dot", "--sensors", "exploration"), "extended")
    r = run("compare", extended_run, "baseline", "--maps", 2, "--duration", 20, "-o", tmp_path / "cmp")
    assert r.exit_code == 0, r.output


def test_a_tree_file_names_its_set_and_commands_follow_it(tmp_path):
    tree = tmp_path / "t.bt"
    tree.write_text("# sensors: extended, rssi_window=1\n" + STEERS_BY_DIRECTION)
    assert file_sensors(tree) == EXTENDED.with_rssi(window=1.0)
    ep = fly(str(tree), 2, task=NAV, duration=20.0)
    assert ep.settings["sensors"] == "extended" and ep.settings["rssi_window"] == 1.0
    r = run("simulate", tree, "--duration", 20, "--map-seed", 2, "-o", tmp_path / "sim")  # no --task: the file's
    assert r.exit_code == 0 and "start not found" in r.output or "start found" in r.output, r.output
    show = run("show", tree)
    assert show.exit_code == 0 and show.output == STEERS_BY_DIRECTION


@pytest.mark.parametrize("line, words", [
    ("# sensors: extended, rssi_window=2.5", ("t.bt:1", "whole number of seconds")),
    ("# sensors: extended, rssi_rule=third-difference", ("t.bt:1", "third-difference")),
    ("# sensors: extended, window=2", ("t.bt:1", "rssi_window")),
    ("# sensors: extended, rssi_window=soon", ("t.bt:1", "number of seconds")),
    ("# sensors: exploration, rssi_rule=second-difference, rssi_window=3", ("t.bt:1", "1 s")),
    ("# sensors: nonsense", ("t.bt:1", "unknown sensor set")),
])
def test_a_bad_sensors_line_is_refused_in_one_line(tmp_path, line, words):
    tree = tmp_path / "t.bt"
    tree.write_text(line + "\n" + STEERS_BY_DIRECTION)
    refused(run("simulate", tree, "--duration", 5), *words)


@pytest.mark.parametrize("args, words", [
    (("--task", "wall-following", "--sensors", "extended"), ("wall-following", "extended")),
    (("--task", NAV, "--sensors", "wall-following"), ("exploration, extended", "wall-following")),
    (("--task", NAV, "--rssi-window", 2.5), ("second-difference", "1 s", "not 2.5 s")),
    (("--task", NAV, "--sensors", "extended", "--rssi-window", 2.5), ("whole number of seconds",)),
    (("--task", NAV, "--sensors", "extended", "--rssi-window", 12), ("from 1 to 8",)),
    (("--task", NAV, "--rssi-rule", "second-difference", "--rssi-window", 3), ("second-difference", "1 s")),
    (("--task", "wall-following", "--rssi-rule", "first-difference"), ("no RSSI rule",)),
])
def test_evolve_refuses_impossible_sensor_settings(tmp_path, args, words):
    out = tmp_path / "run"
    refused(run("evolve", *args, "--generations", 1, "--population", 4, "-o", out), *words)
    assert not out.exists()


def test_a_thesis_tree_flies_the_same_over_the_extended_set_under_the_thesiss_rule():
    # the baseline, and a tree that steers by rssi_direction (the baseline reads only front, left, right, d_left)
    trees = [load_tree("baseline", EXPLORATION), parse_tree(STEERS_BY_DIRECTION, EXPLORATION)]
    a = simulate(trees, [0, 1, 2], task=NAV, duration=60.0)
    b = simulate(trees, [0, 1, 2], task=NAV, duration=60.0, sensors=EXTENDED.with_rssi("second-difference", 1.0))
    for name in ("fitness", "collisions", "distance", "start_found_time", "closest_return"):
        assert np.array_equal(getattr(a, name), getattr(b, name), equal_nan=True), name


def test_the_rule_and_window_change_what_a_tree_reading_rssi_direction_flies():
    tree = parse_tree(STEERS_BY_DIRECTION, EXPLORATION)
    fitness = [simulate([tree], list(range(4)), task=NAV, duration=60.0, sensors=s).fitness[0]
               for s in (EXPLORATION, EXPLORATION.with_rssi("first-difference", 2.0),
                         EXPLORATION.with_rssi("first-difference", 5.0))]
    assert not np.array_equal(fitness[0], fitness[1]) and not np.array_equal(fitness[1], fitness[2])


def test_one_batch_flies_trees_of_both_sets_each_with_its_own(tmp_path):
    """A comparison of runs of both sets: each tree flies with its own, as it would alone."""
    tree = parse_tree(STEERS_BY_DIRECTION, EXPLORATION)
    first = tmp_path / "first.bt"
    first.write_text("# sensors: exploration, rssi_rule=first-difference, rssi_window=2\n" + STEERS_BY_DIRECTION)
    both = simulate([tree, str(first)], [0, 1, 2], task=NAV, duration=60.0)
    alone = simulate([tree], [0, 1, 2], task=NAV, duration=60.0, sensors=EXPLORATION.with_rssi("first-difference", 2.0))
    assert np.array_equal(both.fitness[1], alone.fitness[0])
    assert np.array_equal(both.fitness[0], simulate([tree], [0, 1, 2], task=NAV, duration=60.0).fitness[0])


def test_an_old_run_folder_reads_as_the_thesiss_set(extended_run, tmp_path):
    import shutil

    old = tmp_path / "old"
    shutil.copytree(extended_run, old)
    config = old / "config.toml"
    config.write_text(re.sub(r"(?m)^(sensors|rssi_rule|rssi_window) = .*\n", "", config.read_text()))
    assert run_sensors(old) == EXPLORATION == EvolveConfig.from_run(old).sensor_set()


def test_the_task_offers_its_sets_and_checks_them():
    task = get_task(NAV)
    assert task.sensor_set() == EXPLORATION and task.sensor_set("extended") == EXTENDED
    assert task.sensor_set("extended", rssi_window=4.0).rssi_window == 4.0
    with pytest.raises(GebtError, match="not 'wall-following'"):
        task.sensor_set("wall-following")
    with pytest.raises(GebtError, match="no RSSI rule"):
        get_task("wall-following").sensor_set(rssi_rule="first-difference")


def test_baseline_names_the_built_in_tree_of_another_set():
    from gebt.controllers import resolve

    c = resolve("baseline:sensors=extended", NAV)
    assert c.sensors == EXTENDED and c.name == "baseline:sensors=extended"
    c = resolve("baseline:sensors=exploration,rssi_rule=first-difference,rssi_window=3", NAV)
    assert c.sensors == EXPLORATION.with_rssi("first-difference", 3.0)
    assert resolve("baseline", NAV).sensors == EXPLORATION
    for spec, words in (("baseline:sensor=extended", "unknown option 'sensor'"),
                        ("baseline:sensors=extended,rssi_window=x", "baseline:sensors=extended,rssi_window=x"),
                        ("baseline:sensors=wall-following", "not 'wall-following'")):
        with pytest.raises(GebtError, match=re.escape(words)):
            resolve(spec, NAV)


def test_the_reality_gap_adjustments_move_distances_only():
    from gebt.transform import transform

    tree = parse_tree("""selector
    sequence
        rssi_level > -50.0
        returning > 0.5
        front < 0.3
        action speed=0.1 yaw=1.0
    action speed=0.3 yaw=0.0
""", EXTENDED)
    moved = transform(tree, threshold_offset=0.1, min_threshold=0.2, sensors=EXTENDED)
    (seq, _) = moved.children
    assert [c.threshold for c in seq.children[:3]] == [-50.0, 0.5, 0.4]


def test_a_built_in_tree_of_a_tasks_set_names_the_task(tmp_path):
    from gebt.tasks import infer_task

    assert infer_task(None, ["baseline:sensors=extended"]) == NAV
    assert infer_task(None, ["baseline"]) == "wall-following"
    assert infer_task(None, ["baseline:sensors=extended", "baseline:sensors=exploration", "sgba"]) == NAV
    with pytest.raises(GebtError, match="controller baseline:sensors=extended is of the navigation task"):
        infer_task("wall-following", ["baseline:sensors=extended"])
    r = run("simulate", "baseline:sensors=extended", "--duration", 5, "--map-seed", 1, "-o", tmp_path / "sim")
    assert r.exit_code == 0 and "nine-rooms" in r.output, r.output
