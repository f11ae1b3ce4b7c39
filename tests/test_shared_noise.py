"""The kernel's shared noise (issue 16): with more episodes than maps, `run_batch` draws each map's normals
once into a table the episodes read; with one episode a map (and in a recorded flight) each episode draws
its own. The two must give the same bits for every task, controller kind, crash model and sensor period."""

import numpy as np
import pytest

from gebt import kernel as K
from gebt.grammar import Mapper
from gebt.sensors import EXPLORATION, WALL_FOLLOWING
from gebt.simulation import fly, simulate
from gebt.tasks import make_map

FIELDS = ("fitness", "collisions", "band_time", "distance", "coverage", "lap_time", "crash_time", "final_pose")


def _trees(rng, n, sensors):
    mapper = Mapper(sensors=sensors)
    return [mapper.decode(rng.integers(0, 2, 2000)).tree for _ in range(n)]


@pytest.mark.parametrize("case", range(6))
def test_a_shared_table_gives_the_per_episode_bits(case):
    rng = np.random.default_rng(100 + case)
    task = ("wall-following", "navigation")[case % 2]
    sensors = WALL_FOLLOWING if case % 2 == 0 else EXPLORATION
    controllers = _trees(rng, int(rng.integers(2, 7)), sensors) + (["sgba"] if case in (1, 2, 5) else [])
    maps = [make_map(task, int(s)) for s in rng.choice(500, int(rng.integers(1, 4)), replace=False)]
    options = [{}, {"sensor_noise": 0.0}, {"crash": "stop", "noise_seed": 3}, {"crash": "hold", "sensor_period": 0.1},
               {"sensor_period": 0.15, "sensor_noise": 0.1}, {"dt": 0.04, "crash": "stop"}][case]
    duration = 30.0
    together = simulate(controllers, maps, task=task, duration=duration, **options)  # tabled: more episodes than maps
    for i, c in enumerate(controllers):
        alone = simulate([c], maps, task=task, duration=duration, threads=1, **options)  # one episode a map
        for name in FIELDS + tuple(alone.extra):
            np.testing.assert_array_equal(getattr(together, name)[i], getattr(alone, name)[0], err_msg=name)
    ep = fly(controllers[0], maps[0], task=task, duration=duration, **options)  # the recorded path
    assert ep.metrics["fitness"] == together.fitness[0, 0]


def test_the_table_holds_the_streams_normals_in_the_episodes_order():
    from gebt.reference import NoiseStream

    m = make_map("navigation", 3)
    pack = K.pack_maps([m], 9)
    out = np.empty(4 * 5 + 10)  # 10 ticks, a reading every other tick: 5 x 4 range normals + 10 RSSI normals
    K._map_normals(pack.keys[0], 10, 2, True, 1, out)
    stream = NoiseStream(int(pack.keys[0]))
    want = []
    for k in range(10):
        if k % 2 == 0:
            want += [stream.normal() for _ in range(4)]
        want.append(stream.normal())
    np.testing.assert_array_equal(out, want)
