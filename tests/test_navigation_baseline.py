"""The built-in navigation baselines (issue 12 item 7, re-tuned for issue 23): `baseline` resolves per task and
sensor set (the thesis's seven: baseline_navigation.bt; the extended set: baseline_extended.bt), both trees lie
on their set's codon grid (an evolution initialised from either starts from exactly it), the extended one reads
returning and rssi_level and holds still at home while returning, both find the start on held-out maps, and
the wall-following baseline is the tree it always was."""

import hashlib

import numpy as np
import pytest

from gebt import trees as T
from gebt.controllers import resolve
from gebt.errors import GebtError
from gebt.evolution import EvolveConfig, Engine, make_mapper
from gebt.mapping import Mapper
from gebt.sensors import EXPLORATION, EXTENDED, WALL_FOLLOWING, SensorSet
from gebt.sim.simulation import simulate

NAV = T.load_tree("baseline", EXPLORATION)
EXT = T.load_tree("baseline", EXTENDED)


def used(tree, sensors):
    return {sensors[n.sensor].name for n, _ in T.walk(tree) if isinstance(n, T.Condition)}


def test_wall_following_baseline_is_unchanged():
    # the file and the tree of before the navigation baseline existed (sha256 of each)
    assert T.builtin_path("baseline").name == "baseline.bt"
    assert hashlib.sha256(T.builtin_path("baseline").read_bytes()).hexdigest() == \
        "006242d9c7099a202f9df51bf59630a3ad126c4030a6440022c971d88c2176da"
    assert hashlib.sha256(T.format_tree(T.load_tree("baseline")).encode()).hexdigest() == \
        "5f577674ab49834e78a8f0c5af7931d6a17dcbb68053333eef314e6adaddd9e0"
    assert T.load_tree("baseline", WALL_FOLLOWING) == T.load_tree("baseline")


def test_baseline_resolves_per_sensor_set_and_task():
    assert T.builtin_path("baseline", EXPLORATION).name == "baseline_navigation.bt"
    assert T.builtin_path("baseline", EXTENDED).name == "baseline_extended.bt"
    # a set of another rssi_direction rule or window keeps its name, and so its tree
    assert T.builtin_path("baseline", EXTENDED.with_rssi(window=3.0)).name == "baseline_extended.bt"
    assert T.builtin_path("baseline", EXPLORATION.with_rssi("first-difference", 2.0)).name == "baseline_navigation.bt"
    assert NAV.name == EXT.name == "baseline" and NAV != T.load_tree("baseline") and EXT != NAV
    assert resolve("baseline", task="navigation").tree == NAV
    assert resolve("baseline", task="navigation", sensors=EXTENDED).tree == EXT
    assert resolve("baseline").tree == T.load_tree("baseline")
    # the extended file records its set, so a command given the file reads it over that set
    assert T.file_sensors(T.builtin_path("baseline", EXTENDED)) == EXTENDED
    assert T.file_sensors(T.builtin_path("baseline", EXPLORATION)) is None  # the task's default set
    assert resolve(str(T.builtin_path("baseline", EXTENDED)), task="navigation").tree == EXT
    with pytest.raises(GebtError, match="no version over the odd sensors"):
        T.load_tree("baseline", SensorSet("odd", WALL_FOLLOWING.sensors[:2]))


def test_the_baselines_are_left_wall_followers_and_the_extended_one_reads_returning_and_rssi_level():
    follower = {"front", "left", "right", "d_left"}
    assert used(NAV, EXPLORATION) == follower  # wall_direction and rssi_direction do not help it (docs)
    assert used(EXT, EXTENDED) == follower | {"returning", "rssi_level"}
    # the extended tree is its home sequence, then a follower of the same rules (its numbers tuned on its own)
    assert len(EXT.children) == len(NAV.children) + 1
    assert [used(s, EXTENDED) for s in EXT.children[1:]] == [used(s, EXPLORATION) for s in NAV.children]


def _reading(sensors, **values):
    row = [0.0] * len(sensors)
    for name, value in values.items():
        row[sensors.index(name)] = value
    return row


def test_the_extended_baseline_holds_still_at_home_only_while_returning():
    home = EXT.children[0].children
    level = next(n.threshold for n in home if isinstance(n, T.Condition) and EXTENDED[n.sensor].name == "rssi_level")
    action = home[-1]
    along = dict(front=3.0, left=0.2, right=3.0)  # following a wall, nothing ahead
    before = T.Command(0.3, 0.1)  # a command no action of the tree writes
    at_home = T.tick(EXT, _reading(EXTENDED, returning=1.0, rssi_level=level + 0.5, **along), before)
    assert at_home == (action.speed, action.yaw)
    follower = T.Selector(EXT.children[1:])
    for reading in (dict(returning=0.0, rssi_level=level + 0.5), dict(returning=1.0, rssi_level=level - 0.5)):
        command = T.tick(EXT, _reading(EXTENDED, **reading, **along), before)
        assert command == T.tick(follower, _reading(EXTENDED, **along), before) != before
        assert command.speed > 0.0  # it flies on, following the wall


@pytest.mark.parametrize("tree,sensors", [(NAV, EXPLORATION), (EXT, EXTENDED)], ids=["exploration", "extended"])
def test_navigation_baselines_are_on_their_codon_grid_and_encode_exactly(tree, sensors):
    mapper = Mapper(sensors=sensors)
    assert mapper.quantize(tree) == tree
    for seed in (0, 4):
        decoded = mapper.decode(mapper.encode(tree, seed=seed))
        assert decoded.tree == tree and not decoded.forced and decoded.wraps == 0


@pytest.mark.parametrize("sensors,tree", [("", NAV), ("extended", EXT)], ids=["exploration", "extended"])
def test_navigation_evolution_starts_from_the_navigation_baseline(sensors, tree):
    cfg = EvolveConfig(task="navigation", population=6, duration=600.0, sensors=sensors).validate()
    engine = Engine(cfg, make_mapper(cfg), lambda flats, seeds: np.zeros((len(flats), len(seeds))))
    pop = engine.initial_population()
    assert len({tuple(ind) for ind in pop}) == 6
    assert all(engine.mapper.decode(ind).tree == tree for ind in pop)


def test_navigation_baselines_find_the_start_on_held_out_maps():
    r = simulate(["baseline"], range(20), task="navigation")
    e = simulate(["baseline"], range(20), task="navigation", sensors="extended")
    for res in (r, e):
        found = ~np.isnan(res.start_found_time[0])
        assert found.sum() >= 12  # of 20 (docs/navigation.md gives the held-out shares on 100 maps)
        assert np.all(res.start_found_time[0][found] >= 300.0)  # only while returning
        assert res.rooms_visited[0].mean() > 6.0  # the follower's lap goes through most rooms


def test_the_tuning_tools_template_makes_both_files():
    """tools/tune_navigation_baseline.py's template gives each committed tree back from its numbers (so the
    tool's search is over the trees the files hold), and every candidate value lies on the set's grid."""
    import importlib.util
    from pathlib import Path

    spec = importlib.util.spec_from_file_location(
        "tune_navigation_baseline", Path(__file__).parents[1] / "tools" / "tune_navigation_baseline.py")
    tool = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(tool)
    numbers = tool._numbers(NAV)
    assert tool.build(numbers) == NAV
    home = EXT.children[0].children
    ext_numbers = {**tool._numbers(T.Selector(EXT.children[1:])), "home": home[1].threshold,
                   "home_speed": home[2].speed, "home_yaw": home[2].yaw}
    assert tool.build(ext_numbers, "extended") == EXT
    for sensors in ("exploration", "extended"):
        p = tool.START[sensors]
        assert T.parse_tree(tool.tree_text(p, sensors), tool.SETS[sensors]) == tool.build(p, sensors)
        for name in p:
            for value in tool.CANDIDATES[name][::3]:
                trial = dict(p, **{name: value})
                assert T.parse_tree(tool.tree_text(trial, sensors), tool.SETS[sensors]) == tool.build(trial, sensors)
