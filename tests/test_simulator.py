import functools
import math

import numba
import numpy as np
import pytest

from gebt import load_tree, parse_tree
from gebt.sim.compile import compile_trees, run_program
from gebt.controllers import BTController, Controller, resolve
from gebt.errors import GebtError
from gebt.sim import reference, simulation
from gebt.sim.reference import NoiseStream
from gebt.tasks import get_task
from gebt.trees import Action, Selector, Sequence, tick, to_flat
from gebt.world import Map, empty_room, random_room
from helpers import mutants, random_trees

# SPEC 2's physics (blocked moves, contacts, collisions counted after them) is the block model's: every flight
# here is block unless a test names another (the default, stop, ends a flight at its first crash).
fly = functools.partial(simulation.fly, crash="block")
simulate = functools.partial(simulation.simulate, crash="block")
reference_episode = functools.partial(reference.reference_episode, crash="block")

BASELINE = load_tree("baseline")


def tree(text):
    return parse_tree(text)


# --- compiled trees --------------------------------------------------------------------------------------


def test_compiled_programs_tick_like_the_reference():
    trees = random_trees(30, seed=1) + [BASELINE, Selector(()), Sequence((Selector(()), Action(0.1, 0.2))),
                                        Selector((Sequence(()), Action(0.3, 0.0)))]
    prog = compile_trees(trees + [to_flat(BASELINE)], 4)
    rng = np.random.default_rng(2)
    for _ in range(300):
        sensors = (rng.uniform(0, 2.6), rng.uniform(0, 2.6), rng.uniform(0, 2.6), rng.uniform(-1.3, 1.3))
        prev = (rng.uniform(0, 0.5), rng.uniform(-2, 2))
        for i, t in enumerate(trees):
            assert run_program(prog, i, sensors, prev) == tuple(tick(t, sensors, prev))
        assert run_program(prog, len(trees), sensors, prev) == tuple(tick(BASELINE, sensors, prev))
    # an empty root has no leaf at all; targets always point forward (no loops)
    assert prog.entry[len(trees) - 3] == -1
    for i in range(len(prog.kind)):
        assert prog.on_success[i] == -1 or prog.on_success[i] > i
        assert prog.on_failure[i] == -1 or prog.on_failure[i] > i


# --- kernel against the reference ------------------------------------------------------------------------


CASES = [(BASELINE, 0, 0.02), (BASELINE, 5, 0.0), (BASELINE, "empty", 0.02)] + \
        [(t, s, 0.02) for t, s in zip(random_trees(4, seed=3), [1, 2, 3, 4])] + \
        [(t, s, 0.05) for t, s in zip(mutants(3, seed=4), [6, 7, 8])]


def agree_with_reference(controller, m, duration=12.0, noise_seed=11, **options):
    """Fly `controller` (a tree, or an sgba spec) in the kernel, recorded and batched, and in the reference
    with the same options; assert they agree on the whole trajectory and every metric. Returns the episode."""
    from gebt.sgba import SGBAReference, parse_sgba_spec

    sgba = isinstance(controller, str)
    ref, rows = reference_episode(SGBAReference(parse_sgba_spec(controller)) if sgba else controller, m,
                                  duration=duration, noise_seed=noise_seed, **options)
    ep = fly(controller, m, duration=duration, noise_seed=noise_seed, trace=sgba, **options)
    rows = np.array(rows)
    assert ep.trajectory.shape == rows.shape
    np.testing.assert_allclose(ep.trajectory, rows, rtol=0, atol=1e-9)
    for key in ("fitness", "band_time", "distance"):
        assert ep.metrics[key] == pytest.approx(ref[key], abs=1e-9)
    for key in ("collisions", "lap_time", "crash_time"):
        assert ep.metrics[key] == ref[key]
    np.testing.assert_allclose(ep.metrics["final_pose"], ref["final_pose"], atol=1e-9)
    batch = simulate([controller], [m], duration=duration, noise_seed=noise_seed, **options)
    assert batch.fitness[0, 0] == ep.metrics["fitness"] and batch.collisions[0, 0] == ref["collisions"]
    assert batch.metrics(0, 0)["crash_time"] == ep.metrics["crash_time"]
    np.testing.assert_array_equal(batch.final_pose[0, 0], ep.metrics["final_pose"])
    return ep


@pytest.mark.parametrize("case", range(len(CASES)))
def test_kernel_matches_the_python_reference(case):
    t, seed, sigma = CASES[case]
    agree_with_reference(t, empty_room() if seed == "empty" else random_room(seed), sensor_noise=sigma)


def test_kernel_matches_the_reference_in_a_crash_and_a_spin():
    crash = tree("selector\n    action speed=0.5 yaw=0.0\n")
    spin = tree("selector\n    action speed=0.0 yaw=1.0\n")
    m = empty_room(start=(5.0, 3.0, 0.0))
    for t, duration in ((crash, 8.0), (spin, 20.0)):
        ref, rows = reference_episode(t, m, duration=duration)
        ep = fly(t, m, duration=duration)
        np.testing.assert_allclose(ep.trajectory, np.array(rows), atol=1e-9)
        assert ep.metrics["fitness"] == pytest.approx(ref["fitness"], abs=1e-9)
    assert fly(crash, m, duration=8.0).metrics["collisions"] == 1
    # turning on the spot at 1 rad/s: theta passes 15 rad at about 15.05 s, then every tick costs 0.01
    f = fly(spin, m, duration=20.0, sensor_noise=0.0).metrics["fitness"]
    assert -0.01 * 100 <= f <= -0.01 * 97


# --- physics and metrics ---------------------------------------------------------------------------------


def test_first_order_response_and_integration():
    t = tree("selector\n    action speed=0.3 yaw=0.0\n")
    ep = fly(t, empty_room(start=(1.0, 3.0, 0.0)), duration=2.0, sensor_noise=0.0)
    k = np.arange(40)
    np.testing.assert_allclose(ep["u"], 0.3 * (1 - 0.9 ** k), atol=1e-12)
    np.testing.assert_allclose(ep["y"], 3.0, atol=1e-12)
    assert ep["x"][-1] == pytest.approx(1.0 + 0.05 * np.sum(0.3 * (1 - 0.9 ** k[1:])), abs=1e-12)
    assert ep["front"][0] == pytest.approx(4.0)  # 5 m to the east wall, capped at 4
    assert ep["left"][0] == pytest.approx(3.0) and ep["right"][0] == pytest.approx(3.0)
    assert ep["back"][0] == pytest.approx(1.0)
    np.testing.assert_array_equal(ep["front_noisy"], ep["front"])  # sigma 0: readings are true


def test_noise_is_gaussian_clipped_and_reproducible():
    s = NoiseStream(123)
    g = np.array([s.normal() for _ in range(200000)])
    assert abs(g.mean()) < 0.01 and abs(g.std() - 1) < 0.01
    assert abs(np.mean(g ** 4) - 3.0) < 0.1  # kurtosis of a normal
    for z in (0.5, 1.0, 2.0, 2.5, 3.0, 3.5):  # both tails, including the ziggurat's tail beyond 3.44
        expected = math.erfc(z / math.sqrt(2))
        assert abs(np.mean(np.abs(g) > z) / expected - 1) < (0.05 if z < 3 else 0.25), z
    ep = fly(BASELINE, 2, duration=10.0, sensor_noise=0.05)
    err = ep["left_noisy"] - ep["left"]
    assert 0.035 < err.std() < 0.065
    far = tree("selector\n    action speed=0.0 yaw=0.0\n")
    ep = fly(far, empty_room(start=(0.5, 0.5, math.pi / 4)), duration=5.0, sensor_noise=0.5)
    assert ep["front_noisy"].max() <= 4.0 and ep["front_noisy"].min() >= 0.0
    assert ep["left_noisy"].min() >= 0.0


def test_collisions_stop_the_drone_and_count_once_per_contact():
    t = tree("selector\n    action speed=0.5 yaw=0.0\n")
    m = empty_room(start=(5.0, 3.0, 0.0))
    ep = fly(t, m, duration=10.0, sensor_noise=0.0)
    # the blocked drone keeps its place with zero speed; re-accelerating, it creeps closer in ever smaller
    # steps until none fits: all one contact, since it never gets 1 cm clear again
    assert ep.metrics["collisions"] == 1 and len(ep.collision_points()) == 1
    assert 6.0 - 0.07 - 0.003 < ep["x"].max() <= 6.0 - 0.07
    assert np.all(ep["u"][-100:] < 0.06)
    assert ep.metrics["final_pose"][0] == pytest.approx(ep["x"][-1])
    # circling (1 m radius) through a wall segment: blocked, it turns free, circles on and hits it again;
    # every new impact after getting clear is a new contact
    circling = tree("selector\n    action speed=0.5 yaw=0.5\n")
    wall = Map(6, 6, [[0, 0, 6, 0], [6, 0, 6, 6], [6, 6, 0, 6], [0, 6, 0, 0], [2.5, 5.0, 3.5, 5.0]], [],
               (3.0, 3.0, 0.0))
    ep = fly(circling, wall, duration=60.0, sensor_noise=0.0)
    assert ep.metrics["collisions"] >= 3
    ref, rows = reference_episode(circling, wall, duration=60.0, sensor_noise=0.0)
    assert ref["collisions"] == ep.metrics["collisions"]
    np.testing.assert_allclose(ep.trajectory, np.array(rows), atol=1e-9)
    # backing off only 0.5 cm before pushing in again: still the same contact
    nudge = tree("selector\n    sequence\n        front < 0.075\n        action speed=-0.5 yaw=0.0\n"
                 "    action speed=0.5 yaw=0.0\n")
    ep = fly(nudge, m, duration=30.0, sensor_noise=0.0)
    assert ep.metrics["collisions"] == 1 and ep["u"].min() < 0


def test_lap_time_band_time_and_coverage():
    # a 1 m circle (0.3 m/s, 0.3 rad/s) comes back to its start after about 2 pi / 0.3 s
    circle = tree("selector\n    action speed=0.3 yaw=0.3\n")
    ep = fly(circle, empty_room(), duration=40.0, sensor_noise=0.0)
    assert ep.metrics["lap_time"] == pytest.approx(2 * math.pi / 0.3, abs=1.5)
    assert ep.metrics["coverage"] == 0.0 and ep.metrics["band_time"] == 0.0
    assert fly(circle, empty_room(), duration=10.0).metrics["lap_time"] is None
    # straight along the north wall 0.4 m away, wall on the left: in the band all the time
    straight = tree("selector\n    action speed=0.3 yaw=0.0\n")
    ep = fly(straight, empty_room(start=(0.5, 5.6, 0.0)), duration=10.0, sensor_noise=0.0)
    assert ep.metrics["band_time"] == pytest.approx(10.0)
    walls = 24.0
    assert ep.metrics["coverage"] == pytest.approx(ep.metrics["distance"] / walls, abs=0.1 / walls)
    # an obstacle segment has two faces: following one face covers at most half its outline
    m = Map(6, 6, [[0, 0, 6, 0], [6, 0, 6, 6], [6, 6, 0, 6], [0, 6, 0, 0], [1, 3, 5, 3]], [], (0.5, 2.6, 0.0))
    ep = fly(straight, m, duration=10.0, sensor_noise=0.0)
    outline = 24.0 + 8.0
    assert ep.metrics["coverage"] == pytest.approx((ep["x"][-1] - 1.0) / outline, abs=0.1 / outline)


def test_fitness_is_comparable_across_time_steps():
    t = tree("selector\n    action speed=0.3 yaw=0.0\n")
    m = empty_room(start=(0.5, 5.6, 0.0))
    f05 = fly(t, m, duration=10.0, sensor_noise=0.0).metrics["fitness"]
    f025 = fly(t, m, duration=10.0, dt=0.025, sensor_noise=0.0).metrics["fitness"]
    assert f05 > 1.0 and f025 == pytest.approx(f05, rel=0.03)


# --- batches ---------------------------------------------------------------------------------------------


def test_batch_shapes_common_random_numbers_and_order_independence():
    trees = mutants(3, seed=9) + [BASELINE]
    res = simulate(trees, [0, 1, 2], duration=15.0)
    assert res.fitness.shape == (4, 3) and res.final_pose.shape == (4, 3, 3)
    assert res.map_seeds == [0, 1, 2] and res.names == ["tree 0", "tree 1", "tree 2", "baseline"]
    again = simulate([BASELINE, trees[0]], [2, 0], duration=15.0)
    assert again.fitness[0, 1] == res.fitness[3, 0] and again.fitness[1, 0] == res.fitness[0, 2]
    np.testing.assert_array_equal(again.final_pose[0, 0], res.final_pose[3, 2])
    other_noise = simulate([BASELINE], [0, 1, 2], duration=15.0, noise_seed=1)
    assert not np.array_equal(other_noise.final_pose[0], res.final_pose[3])


def test_results_do_not_depend_on_the_thread_count():
    trees = mutants(6, seed=5)
    one = simulate(trees, [0, 1, 2, 3], duration=8.0, threads=1)
    assert numba.get_num_threads() == numba.config.NUMBA_NUM_THREADS  # restored after the call
    two = simulate(trees, [0, 1, 2, 3], duration=8.0, threads=min(2, numba.config.NUMBA_NUM_THREADS))
    for name in ("fitness", "collisions", "band_time", "distance", "coverage", "final_pose"):
        np.testing.assert_array_equal(getattr(one, name), getattr(two, name))
    np.testing.assert_array_equal(np.isnan(one.lap_time), np.isnan(two.lap_time))


def test_controllers_and_inputs():
    c = resolve("baseline")
    assert isinstance(c, BTController) and c.name == "baseline" and c.tree == BASELINE
    res = simulate([c, BASELINE, to_flat(BASELINE)], [random_room(1)], duration=5.0)
    assert res.names[0] == "baseline"
    assert res.fitness[0, 0] == res.fitness[1, 0] == res.fitness[2, 0]
    assert get_task("wall-following").duration == 300.0
    for kwargs, reason in [(dict(dt=0.2), "time step"), (dict(duration=-1), "duration"),
                           (dict(sensor_noise=-0.1), "noise"), (dict(noise_seed=-1), "noise seed"),
                           (dict(task="swimming"), "unknown task"), (dict(threads=99), "threads")]:
        with pytest.raises(GebtError, match=reason):
            simulate([BASELINE], [0], **{"duration": 1.0, **kwargs})
    with pytest.raises(GebtError, match="no such controller file or run folder"):
        resolve("no-such.bt")
    with pytest.raises(GebtError, match="no maps"):
        simulate([BASELINE], [])

    class Unknown(Controller):
        name, kind = "mystery", 99

    with pytest.raises(GebtError, match="kind 99"):
        simulate([Unknown()], [0], duration=1.0)


# --- the baseline ----------------------------------------------------------------------------------------


def test_baseline_follows_the_empty_room_without_collisions():
    starts = [(3.0, 3.0, 0.0), (1.0, 1.0, 2.0), (5.0, 2.0, -2.5), (3.0, 5.0, 1.0)]
    rooms = [empty_room(start=s) for s in starts]
    for noise_seed in (0, 1):
        res = simulate([BASELINE], rooms, duration=300.0, noise_seed=noise_seed)
        assert np.all(res.collisions == 0)
        assert np.all(res.coverage > 0.85)  # round the whole room, the wall on its left
        assert np.all(res.band_time > 240.0)


def test_baseline_is_reliable_but_improvable_on_random_maps():
    res = simulate([BASELINE], range(40), duration=300.0)
    assert res.fitness.mean() > 10.0
    assert 0.1 < (res.collisions > 0).mean() < 0.9
    assert (res.fitness < 5.0).sum() >= 2  # stuck or trapped on some maps


def test_a_saved_map_flies_like_the_generated_one(tmp_path):
    from gebt.world import load_map, save_map

    m = random_room(12)
    back = load_map(save_map(m, tmp_path / "m.json"))
    a = simulate([BASELINE], [m, 12, back], duration=20.0)
    assert a.fitness[0, 0] == a.fitness[0, 1] == a.fitness[0, 2]
    # a hand-made map (no seed) gets its noise from its geometry: reproducible, and it moves with the map
    hand = Map(6, 6, m.segments, m.circles, m.start)
    h1 = fly(BASELINE, hand, duration=20.0)
    h2 = fly(BASELINE, Map(6, 6, m.segments, m.circles, m.start), duration=20.0)
    np.testing.assert_array_equal(h1.trajectory, h2.trajectory)
    moved = Map(6, 6, m.segments, m.circles, (m.start[0], m.start[1], m.start[2] + 0.1))
    assert moved.noise_key != hand.noise_key != m.noise_key


def test_one_push_against_a_wall_is_one_collision_wherever_it_was_stopped():
    """A blocked move leaves the drone up to one step short of the wall; the count must not depend on that."""
    from gebt import parse_tree
    from gebt.sim.simulation import fly
    from gebt.world import empty_room

    push = parse_tree("selector\n    action speed=0.5 yaw=0.0\n")
    counts = [fly(push, empty_room(start=(x, 3.0, 0.0)), duration=20, sensor_noise=0.0,
                  crash="block").metrics["collisions"]
              for x in (2.99, 3.0, 3.004, 3.007, 3.013, 3.02)]
    assert counts == [1] * 6


def test_a_flight_into_a_circle_matches_the_reference_and_stops_at_its_surface():
    from gebt.world import BODY_RADIUS

    crash = tree("selector\n    action speed=0.5 yaw=0.0\n")
    m = Map(6.0, 6.0, empty_room().segments, [[4.0, 3.0, 0.3]], (2.0, 3.0, 0.0))
    ref, rows = reference_episode(crash, m, duration=8.0, sensor_noise=0.0)
    ep = fly(crash, m, duration=8.0, sensor_noise=0.0)
    np.testing.assert_allclose(ep.trajectory, np.array(rows), rtol=0, atol=1e-9)
    assert ep.metrics["collisions"] == ref["collisions"] == 1
    assert 4.0 - 0.3 - BODY_RADIUS - 0.03 < ep["x"].max() <= 4.0 - 0.3 - BODY_RADIUS


def test_d_left_is_the_change_over_ten_ticks():
    """SPEC 3, checked apart from the reference (which shares the kernel's constant)."""
    from gebt.sim.layout import N_SENSORS_MAX, TSTATE_SIZE
    from gebt.tasks import wall_following as WF

    tstate = np.zeros(TSTATE_SIZE)
    sens = np.zeros(N_SENSORS_MAX)
    for k in range(30):
        left = 0.1 * k
        WF.sensors(k, 1.0, left, 2.0, tstate, sens)
        assert sens[1] == left and sens[3] == pytest.approx(left - 0.1 * max(0, k - 10), abs=1e-12)


def test_lap_time_of_a_lap_round_the_empty_room():
    """Started beside the west wall heading north, the baseline follows the walls round the room and is
    back within 0.3 m of its start after one lap (about 21 m at 0.3 m/s)."""
    ep = fly("baseline", empty_room(start=(0.4, 3.0, math.pi / 2)), duration=150, sensor_noise=0.0)
    assert 60 < ep.metrics["lap_time"] < 80 and ep.metrics["collisions"] == 0
    d = np.hypot(ep["x"] - 0.4, ep["y"] - 3.0)
    first_away = np.argmax(d > 1.0)
    back = first_away + np.argmax(d[first_away:] < 0.3)
    assert ep["t"][back] == pytest.approx(ep.metrics["lap_time"], abs=0.051)


def test_loaded_trees_keep_their_names_and_a_batch_prints_short():
    from gebt.trees import load_tree

    base = load_tree("baseline")
    assert base.name == "baseline" and base == load_tree("baseline").__class__(base.children)  # name not compared
    r = simulate([base, "sgba"], range(3), duration=2.0)
    assert r.names == ["baseline", "sgba"]
    text = repr(r)
    assert text.startswith("BatchResult(2 trees x 3 maps (seeds 0-2), 2 s; arrays (2, 3): fitness,")
    assert "array(" not in text and "baseline" in text
