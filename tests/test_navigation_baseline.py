"""The built-in navigation baseline (issue 12 item 7): `baseline` resolves per task (sensor set), the
navigation tree lies on the codon grid (an evolution initialised from it starts from exactly it), it finds the
start on held-out maps, and the wall-following baseline is the tree it always was."""

import hashlib

import numpy as np
import pytest

from gebt import trees as T
from gebt.controllers import resolve
from gebt.errors import GebtError
from gebt.evolution import EvolveConfig, Engine, make_mapper
from gebt.grammar import Mapper
from gebt.sensors import EXPLORATION, WALL_FOLLOWING, SensorSet
from gebt.simulation import simulate

NAV = T.load_tree("baseline", EXPLORATION)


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
    assert NAV.name == "baseline" and NAV != T.load_tree("baseline")
    used = {EXPLORATION[n.sensor].name for n, _ in T.walk(NAV) if isinstance(n, T.Condition)}
    assert {"wall_direction", "rssi_direction", "left", "right", "d_left", "d_right", "front"} <= used
    assert resolve("baseline", task="navigation").tree == NAV
    assert resolve("baseline").tree == T.load_tree("baseline")
    with pytest.raises(GebtError, match="no version over the odd sensors"):
        T.load_tree("baseline", SensorSet("odd", WALL_FOLLOWING.sensors[:2]))


def test_navigation_baseline_is_on_the_codon_grid():
    mapper = Mapper(sensors=EXPLORATION)
    assert mapper.quantize(NAV) == NAV
    assert mapper.decode(mapper.encode(NAV, seed=4)).tree == NAV


def test_navigation_evolution_starts_from_the_navigation_baseline():
    cfg = EvolveConfig(task="navigation", population=6, duration=600.0).validate()
    engine = Engine(cfg, make_mapper(cfg), lambda flats, seeds: np.zeros((len(flats), len(seeds))))
    pop = engine.initial_population()
    assert len({tuple(ind) for ind in pop}) == 6
    assert all(engine.mapper.decode(ind).tree == NAV for ind in pop)


def test_navigation_baseline_finds_the_start_on_held_out_maps():
    r = simulate(["baseline"], range(20), task="navigation")
    found = ~np.isnan(r.start_found_time[0])
    assert found.sum() >= 1  # of 20 (3 today; docs/navigation.md gives the held-out share; a return needs leaving room 0)
    assert np.all(r.start_found_time[0][found] >= 300.0)  # only while returning
    assert r.rooms_visited[0].mean() > 1.5  # it leaves the start room (3.0 rooms today)
