"""Lockstep groups (issue 16): `run_batch` flies the episodes of a map together, their rays cast at once
(vectorised from kernel.VECTOR_MIN lanes, lane by lane below) and the map's random draws shared. An
episode's results must not depend on the group it flies in: every batch shape, task, controller kind, crash
model, sensor period, noise and perturbation gives the bits of each episode flown alone."""

import functools

import numpy as np
import pytest

from gebt.sim import kernel as K
from gebt.bench import baseline_mutants
from gebt.mapping import Mapper
from gebt.sim.simulation import fly, simulate
from gebt.tasks import get_task, make_map

FIELDS = ("fitness", "collisions", "band_time", "distance", "coverage", "lap_time", "crash_time", "final_pose")
OPTIONS = [{"crash": "block"}, {"sensor_noise": 0.0, "crash": "block"}, {"crash": "stop", "noise_seed": 3},
           {"crash": "hold", "sensor_period": 0.1}, {"sensor_period": 0.15, "sensor_noise": 0.1, "crash": "block"},
           {"dt": 0.04, "crash": "stop"}, {"perturb": "crazyflie", "crash": "block"},
           {"perturb": "crazyflie", "crash": "hold", "crash_threshold": 0.2, "sensor_period": 0.1},
           {"crash": "predict"}, {"crash": "predict", "perturb": "crazyflie", "noise_seed": 2}]


def _alone():
    return functools.partial(K.run_batch, group_max=1)  # every episode a group of its own


def _random_trees(rng, n, task):
    mapper = Mapper(sensors=get_task(task).sensors)
    return [mapper.decode(rng.integers(0, 2, mapper.genome_bits)).tree for _ in range(n)]


def _assert_same(a, b, rows_a=slice(None), rows_b=slice(None)):
    for name in FIELDS + tuple(a.extra):
        np.testing.assert_array_equal(getattr(a, name)[rows_a], getattr(b, name)[rows_b], err_msg=name)


@pytest.mark.parametrize("case", range(len(OPTIONS)))
def test_an_episode_gives_the_same_bits_in_any_group(case):
    rng = np.random.default_rng(200 + case)
    task = ("wall-following", "navigation")[case % 2]
    n_trees = int(rng.choice([3, 17, 24, 40]))  # groups below and above VECTOR_MIN lanes
    trees = baseline_mutants(n_trees // 2, seed=case, task=task) + _random_trees(rng, n_trees - n_trees // 2, task)
    maps = [make_map(task, int(s)) for s in rng.choice(500, int(rng.integers(1, 4)), replace=False)]
    options = OPTIONS[case]
    together = simulate(trees, maps, task=task, duration=20.0, **options)
    alone = simulate(trees, maps, task=task, duration=20.0, threads=1, run_batch=_alone(), **options)
    _assert_same(together, alone)
    cut = simulate(trees, maps, task=task, duration=20.0, threads=2,
                   run_batch=functools.partial(K.run_batch, group_max=int(rng.integers(2, 20))), **options)
    _assert_same(together, cut)
    ep = fly(trees[0], maps[0], task=task, duration=20.0, **options)  # the recorded path: a group of one
    assert ep.metrics["fitness"] == together.fitness[0, 0]
    assert ep.metrics["collisions"] == together.collisions[0, 0]


@pytest.mark.parametrize("task", ["wall-following", "navigation"])
def test_sgba_flies_the_same_in_a_group(task):
    maps = [make_map(task, 7), make_map(task, 8)]
    specs = ["sgba"] * 17 + (["sgba:outbound=0.5"] if task == "navigation" else ["sgba:speed=0.4"])
    together = simulate(specs, maps, task=task, duration=30.0, crash="block")
    alone = simulate(specs[-2:], maps, task=task, duration=30.0, crash="block", run_batch=_alone())
    _assert_same(together, alone, slice(-2, None))


@pytest.mark.parametrize("task", ["wall-following", "navigation"])
def test_a_small_group_padded_for_the_vector_cast_flies_as_alone(task):
    n = K.PAD_MIN + 3  # cast as VECTOR_MIN lanes, the extra ones copies of the first
    assert K.PAD_MIN <= n < K.VECTOR_MIN
    trees = baseline_mutants(n, seed=4, task=task)
    maps = [make_map(task, 21), make_map(task, 22)]
    together = simulate(trees, maps, task=task, duration=30.0, threads=1, crash="stop")
    alone = simulate(trees, maps, task=task, duration=30.0, threads=1, crash="stop", run_batch=_alone())
    _assert_same(together, alone)


def test_the_vector_cast_equals_the_lane_by_lane_cast():
    """`_sense` from VECTOR_MIN lanes on against `_cast_one`, over random poses on maps with circles: the same
    capped ranges, and the same left hit wherever the left range is below RANGE_MAX."""
    rng = np.random.default_rng(5)
    maps = [make_map("wall-following", s) for s in range(40)] + [make_map("navigation", 3)]
    pack = K.pack_maps(maps, 0)
    seg, circ = pack.geo[0], pack.geo[5]
    assert np.diff(pack.map_circ).max() > 0  # some maps have pillars
    n = 3 * K.VECTOR_MIN + 1
    for j, m in enumerate(maps):
        st = np.zeros((K.N_LANE, n))
        ends = seg[pack.map_seg[j]:pack.map_seg[j + 1], :2]
        lo, hi = ends.min(0), ends.max(0)
        st[K.L_X] = rng.uniform(lo[0], hi[0], n)
        st[K.L_Y] = rng.uniform(lo[1], hi[1], n)
        heading = rng.uniform(-np.pi, np.pi, n)
        heading[:4] = [0.0, np.pi / 2, -np.pi / 2, np.pi]  # axis-aligned rays meet walls edge-on
        st[K.L_COS], st[K.L_SIN] = np.cos(heading), np.sin(heading)
        rays = np.empty((K.N_RAYS, n))
        args = (seg, pack.map_seg[j], pack.map_seg[j + 1], circ, pack.map_circ[j], pack.map_circ[j + 1])
        K._sense(st, n, *args[:3], *args[3:], rays)
        for g in range(n):
            one = K._cast_one.py_func(st[K.L_X, g], st[K.L_Y, g], st[K.L_COS, g], st[K.L_SIN, g], *args)
            np.testing.assert_array_equal(np.minimum(rays[:4, g], K.RANGE_MAX), np.minimum(one[:4], K.RANGE_MAX))
            if one[2] < K.RANGE_MAX:
                assert rays[K.R_HIT, g] == one[4]


def test_groups_cut_each_maps_episodes_into_near_equal_parts():
    rng = np.random.default_rng(1)
    ep_map = rng.integers(0, 5, 300)
    for group_max, threads in [(32, 1), (32, 2), (7, 2), (1, 2), (64, 100)]:
        order, bounds = K._groups(ep_map, 5, group_max, threads)
        assert sorted(order.tolist()) == list(range(300))
        sizes = np.diff(bounds)
        assert sizes.min() >= 1 and sizes.max() <= group_max
        for a, b in zip(bounds[:-1], bounds[1:]):
            group = order[a:b]
            assert len(set(ep_map[group].tolist())) == 1  # one map a group
            assert np.all(np.diff(group) > 0)  # in batch order
        per_map = np.bincount(ep_map[order[bounds[:-1]]], minlength=5)
        for m in range(5):  # a map's groups differ in size by at most one
            mine = sizes[ep_map[order[bounds[:-1]]] == m]
            assert mine.max() - mine.min() <= 1 and per_map[m] == len(mine)
    # few episodes, many threads: cut smaller, down to GROUP_MIN
    order, bounds = K._groups(np.zeros(100, np.int64), 1, 32, 2)
    assert list(np.diff(bounds)) == [25, 25, 25, 25]
    order, bounds = K._groups(np.zeros(20, np.int64), 1, 32, 8)
    assert list(np.diff(bounds)) == [7, 7, 6]  # 8 a group would be 3 groups; near-equal parts
