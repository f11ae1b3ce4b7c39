"""The navigation task in the kernel (issue 12): whole episodes against the pure-Python reference (trees over the
seven sensors and the full SGBA), the direction sensors' kernel form against their references on scripted
samples, common random numbers for the beacon's noise, and the batch API."""

import math

import numpy as np
import pytest

from gebt.sim import kernel as K
from gebt.errors import GebtError
from gebt.mapping import Mapper
from gebt.sim.layout import N_SENSORS_MAX, TSTATE_SIZE
from gebt.sim.reference import reference_episode
from gebt.sensors import EXPLORATION, EXTENDED
from gebt.sgba import SGBANavigator, SGBANavParams, sgba_nav_params
from gebt.sim.simulation import fly, simulate
from gebt.tasks import make_map
from gebt.tasks import navigation as N
from gebt.trees import parse_tree
from gebt.world import random_room

NAV = "navigation"
NAV_METRICS = N.METRICS


def random_nav_trees(n, seed=0):
    rng = np.random.default_rng(seed)
    mapper = Mapper(sensors=EXPLORATION)
    return [mapper.decode(rng.integers(0, 2, 2000)).tree for _ in range(n)]


WALL_FOLLOWER = parse_tree("""selector
    sequence
        wall_direction < 0.0
        selector
            sequence
                right < 0.5
                action speed=0.3 yaw=0.6
            action speed=0.3 yaw=-0.8
    sequence
        front < 0.6
        action speed=0.1 yaw=-1.5
    sequence
        rssi_direction > 0.5
        left > 0.9
        action speed=0.4 yaw=0.9
    sequence
        left > 0.5
        action speed=0.3 yaw=0.8
    action speed=0.3 yaw=-0.4
""", EXPLORATION)
SPIN = parse_tree("selector\n    action speed=0.05 yaw=1.5\n", EXPLORATION)


def agree(controller, m, duration, **options):
    """Kernel (recorded and batched) against the reference on the whole trajectory and every metric."""
    nav_sgba = isinstance(controller, str)
    n_ticks = int(round(duration / options.get("dt", 0.05)))
    ref_ctrl = (SGBANavigator(SGBANavParams(half_time=(n_ticks // 2) * options.get("dt", 0.05)))
                if nav_sgba else controller)
    ref, rows = reference_episode(ref_ctrl, m, duration=duration, task=NAV, **options)
    ep = fly(controller, m, task=NAV, duration=duration, trace=nav_sgba, **options)
    rows = np.array(rows)
    assert ep.columns[K.N_TRAJ:K.N_TRAJ + 3] == ("rssi", "rssi_direction", "wall_direction")
    assert ep.trajectory.shape == rows.shape
    np.testing.assert_allclose(ep.trajectory, rows, rtol=0, atol=1e-9)
    assert ep.metrics["fitness"] == pytest.approx(ref["fitness"], abs=1e-9)
    for key in ("collisions", "crash_time", "start_found_time", "rooms_visited", "time_at_start", "closest_return",
                "found_1m_time", "found_2_5m_time", "reentry_time", "return_time"):
        assert ep.metrics[key] == ref[key], key
    for key in ("furthest_distance", "x_max", "y_max", "distance"):
        assert ep.metrics[key] == pytest.approx(ref[key], abs=1e-9), key
    batch = simulate([controller], [m], task=NAV, duration=duration, **options)
    assert batch.fitness[0, 0] == ep.metrics["fitness"]
    for key in NAV_METRICS:
        got = batch.metrics(0, 0)[key]
        assert got == ep.metrics[key], key
    return ep, ref


@pytest.mark.parametrize("case", range(8))
def test_trees_fly_as_the_reference_does(case):
    trees = random_nav_trees(3, seed=case) + [WALL_FOLLOWER, SPIN]
    options = [{"crash": "block"}, {"sensor_noise": 0.0, "crash": "block"}, {"crash": "stop"},
               {"crash": "hold", "crash_threshold": 0.2}, {"sensor_period": 0.15, "noise_seed": 5, "crash": "block"},
               {"dt": 0.04, "crash": "block"}, {"crash": "predict"},
               {"crash": "predict", "perturb": "crazyflie", "sensor_period": 0.1}][case]
    m = make_map(NAV, 100 + case)
    for t in trees[case % 3:case % 3 + 1] + trees[3:]:
        agree(t, m, 50.0, **options)


HOMER = parse_tree("""selector
    sequence
        returning > 0.5
        rssi_level > -52.0
        rssi_direction < 0.0
        action speed=0.1 yaw=1.5
    sequence
        front < 0.6
        action speed=0.1 yaw=-1.5
    sequence
        left > 0.5
        action speed=0.3 yaw=0.8
    action speed=0.3 yaw=-0.4
""", EXTENDED)


@pytest.mark.parametrize("case", range(4))
def test_trees_of_every_sensor_set_and_rule_fly_as_the_reference_does(case):
    """The extended set (first difference over 2 s and 1 s, or the thesis's rule) and the thesis's seven under
    the first difference, from both start placements: whole episodes against the reference."""
    sensors = [EXTENDED, EXTENDED.with_rssi(window=1.0), EXTENDED.with_rssi("second-difference", 1.0),
               EXPLORATION.with_rssi("first-difference", 3.0)][case]
    rng = np.random.default_rng(case)
    trees = [Mapper(sensors=sensors).decode(rng.integers(0, 2, 2000)).tree for _ in range(2)]
    m = make_map(NAV, 200 + case, ("wall", "open")[case % 2])
    for t in trees + ([HOMER] if len(sensors) == len(EXTENDED) else [WALL_FOLLOWER]):
        ep, _ = agree(t, m, 40.0, sensors=sensors, crash=("block", "stop")[case % 2])
    assert ep.columns[K.N_TRAJ + 3:K.N_TRAJ + 5] == ("rssi_level", "returning")
    assert ep.settings["rssi_rule"] == sensors.rssi_rule and ep.settings["sensors"] == sensors.name
    assert sorted(set(ep["returning"].tolist())) == [0.0, 1.0]
    if sensors.rssi_rule == "first-difference":  # 0 until 2m windows closed, then the sign
        m_ticks = int(2 * sensors.rssi_window * 20)
        assert np.all(ep["rssi_direction"][:m_ticks - 1] == 0.0) and {-1.0, 1.0} <= set(ep["rssi_direction"])


def test_the_homer_turns_only_when_returning_near_home_and_the_signal_falls():
    ep = fly(HOMER, make_map(NAV, 1), task=NAV, duration=40.0, sensors=EXTENDED, trace=True, crash="block")
    homing = (ep["returning"] == 1.0) & (ep["rssi_level"] > -52.0) & (ep["rssi_direction"] < 0.0)
    assert homing.sum() > 100 and not homing[:400].any()
    assert ep.trace is not None  # the trace re-ticked the tree over the recorded nine sensors
    np.testing.assert_array_equal(ep["cmd_r"][homing], 1.5)


def test_a_spin_flips_wall_direction_and_forces_rssi_direction_for_40_s():
    ep, _ = agree(SPIN, make_map(NAV, 7), 90.0)
    wall, rssi_dir, t = ep["wall_direction"], ep["rssi_direction"], ep["t"]
    flips = np.flatnonzero(np.diff(wall) != 0) + 1
    assert len(flips) >= 2
    first = flips[0]
    # yaw odometry: the heading steps since the start reach 4 pi at the first flip, not before
    steps = np.diff(ep["psi"])
    steps = (steps + math.pi) % (2 * math.pi) - math.pi
    assert abs(steps[:first - 1].sum()) < N.WALL_TURNS <= abs(steps[:first].sum()) + 1e-9
    # forced: rssi_direction reads 0 from the flip tick on for 800 ticks (restarted by a later flip)
    end = min(first + 800, flips[1]) if flips[1] < first + 800 else first + 800
    assert np.all(rssi_dir[first:end] == 0.0) and rssi_dir[first - 1] != 0.0
    assert t[first] > 0


def test_the_full_sgba_flies_as_its_python_navigator_does():
    for seed, options in ((1, {"crash": "block"}), (2, {"crash": "stop"}),
                          (3, {"sensor_noise": 0.0, "noise_seed": 3, "crash": "block"}), (4, {"crash": "predict"})):
        ep, ref = agree("sgba", make_map(NAV, seed), 80.0, **options)
        states = set(ep["state"].astype(int).tolist())
        assert len(states) >= 2  # it leaves rotateToGoal


def test_the_return_metrics_agree_with_the_reference_where_sgba_comes_back():
    """Issue 23's metrics (closest approach while returning, found within 1 m and 2.5 m, start-room re-entry,
    the first return), kernel against reference, on flights that come back (the wall start) and one from the
    open floor; and their relations: found within 0.3 m implies within 1 m implies within 2.5 m, each no
    earlier than the first return."""
    for seed, start in ((5, "wall"), (11, "wall"), (5, "open")):
        ep, ref = agree("sgba", make_map(NAV, seed, start), 120.0)
        m = ep.metrics
        if start == "wall":
            assert m["reentry_time"] is not None and m["found_2_5m_time"] is not None and m["closest_return"] < 1.0
            assert m["return_time"] <= m["found_1m_time"] and m["found_2_5m_time"] <= m["found_1m_time"]
    res = simulate(["sgba", WALL_FOLLOWER], range(12), task=NAV, duration=120.0)
    for found, wider in ((res.start_found_time, res.found_1m_time), (res.found_1m_time, res.found_2_5m_time)):
        assert np.all(np.isnan(found) | (wider <= found))
    back = ~np.isnan(res.closest_return)
    assert np.array_equal(~np.isnan(res.found_2_5m_time), back & (res.closest_return < 2.5))
    assert np.all(np.isnan(res.return_time) | (res.return_time >= 60.0))
    assert np.all(np.isnan(res.return_time) | (res.reentry_time <= res.return_time))
    assert np.any(~np.isnan(res.found_1m_time))


def test_sgba_turns_inbound_at_the_episodes_half_time():
    ep = fly("sgba", make_map(NAV, 4), task=NAV, duration=60.0, trace=True)
    names = ep.labels["state"]
    k_half = 600
    # at the half-time tick the navigator starts inbound in rotateToGoal
    assert names[int(ep["state"][k_half])] in ("rotateToGoal", "wallFollowing")
    assert names[int(ep["state"][0])] in ("rotateToGoal", "forward", "wallFollowing")


def test_a_drone_that_never_leaves_the_start_room_finds_nothing():
    hover = parse_tree("selector\n    action speed=0.0 yaw=0.0\n", EXPLORATION)
    res = simulate([hover, WALL_FOLLOWER], [make_map(NAV, s) for s in range(3)], task=NAV, duration=60.0)
    assert np.all(np.isnan(res.start_found_time[0])) and np.all(res.time_at_start[0] == 0.0)
    assert np.all(res.rooms_visited[0] == 1.0) and np.all(np.abs(res.fitness[0]) < 1e-12)


def test_direction_sensors_in_the_kernel_follow_their_references_on_scripted_samples():
    rng = np.random.default_rng(4)
    n, dt = 4000, 0.05
    half = n // 2
    samples = np.cumsum(rng.normal(0, 0.4, n)) - 60.0
    steps = rng.choice([0.0, 0.15, -0.1], n) * rng.uniform(0.5, 1.5, n)
    steps[0] = 0.0
    ref = N.DirectionSensors(dt, half * dt)
    tstate = np.zeros(TSTATE_SIZE)
    sens = np.zeros(N_SENSORS_MAX)
    N.HOOKS.init(tstate)
    base = N.rssi_mean(0.0, 0)  # at the beacon: the sample is the mean plus 2 g
    seen_forced = seen_flip = 0
    for k in range(n):
        g = (samples[k] - base) / N.RSSI_SIGMA
        sample = base + N.RSSI_SIGMA * g
        want = ref.update(sample, steps[k])
        N.sensors(k, half, dt, 1.0, 1.0, 1.0, 2.0, 2.0, 2.0, 2.0, steps[k], g, 0.0, tstate, sens,
                  N.sensing_row(EXPLORATION))
        assert tuple(sens[5:9]) == want, k
        assert sens[N.SENS_RSSI] == sample
        seen_forced += sens[5] == 0.0
        seen_flip += k > 0 and want[0] != 0 and want[0] != prev
        prev = want[0]
    assert seen_forced > 0 and seen_flip > 0


def test_walls_crossed_in_the_kernel_is_the_reference_count():
    m = make_map(NAV, 9)
    geo = K.pack_maps([m], 0).geo
    rng = np.random.default_rng(0)
    for _ in range(300):
        ax, ay, bx, by = rng.uniform(0, 18, 4)
        assert N._walls_crossed(geo[0], 0, len(geo[0]), ax, ay, bx, by) == N.walls_crossed(m.segments, ax, ay, bx, by)
    # a lockstep group's form: the sight lines from one point to many, vectorised or point by point
    ax, ay = m.start[:2]
    bx, by = rng.uniform(0, 18, (2, 40))
    bx[:3], by[:3] = ax, [ay, 0.0, 18.0]  # from the point itself, and along its own x
    want = [N.walls_crossed(m.segments, ax, ay, x, y) for x, y in zip(bx, by)]
    for vector in (True, False):
        out = np.full(40, -1.0)
        N.walls_crossed_lanes(geo[0], 0, len(geo[0]), ax, ay, bx, by, 40, vector, out)
        assert out.tolist() == want


def test_every_controller_on_a_map_hears_the_same_beacon_noise():
    m = make_map(NAV, 12)
    noises = []
    for t in random_nav_trees(2, seed=3) + [WALL_FOLLOWER]:
        ep = fly(t, m, task=NAV, duration=30.0, crash="block")  # every flight the whole 30 s, crashes or not
        walls = [N.walls_crossed(m.segments, m.start[0], m.start[1], x, y) for x, y in zip(ep["x"], ep["y"])]
        d = np.hypot(ep["x"] - m.start[0], ep["y"] - m.start[1])
        mean = np.array([N.rssi_mean(di, w) for di, w in zip(d, walls)])
        noises.append((ep["rssi"] - mean) / N.RSSI_SIGMA)
    for other in noises[1:]:
        np.testing.assert_allclose(other, noises[0], atol=1e-9)
    assert 0.8 < np.std(noises[0]) < 1.2


def test_batches_are_per_episode_results_in_any_order_and_thread_count():
    trees = random_nav_trees(3, seed=8) + [WALL_FOLLOWER]
    maps = [make_map(NAV, s) for s in (1, 2)]
    res = simulate(trees + ["sgba"], maps, task=NAV, duration=20.0)
    back = simulate(["sgba"] + trees[::-1], maps[::-1], task=NAV, duration=20.0, threads=1)
    # back's rows are sgba, t3, t2, t1, t0 and its maps reversed
    for name in ("fitness", "collisions") + NAV_METRICS:
        a, b = getattr(res, name), getattr(back, name)
        np.testing.assert_array_equal(a, np.vstack([b[1:][::-1, ::-1], b[:1, ::-1]]), err_msg=name)
    for i in (0, 4):
        ep = fly((trees + ["sgba"])[i], maps[1], task=NAV, duration=20.0)
        assert ep.metrics["fitness"] == res.fitness[i, 1]
        assert ep.metrics["rooms_visited"] == res.rooms_visited[i, 1]
    assert res.start_found_time.shape == (5, 2) and set(res.extra) == set(NAV_METRICS)


def test_a_wall_following_map_is_refused_in_the_navigation_task_and_back():
    with pytest.raises(GebtError, match="wall-following map .* navigation task"):
        simulate([WALL_FOLLOWER], [random_room(1)], task=NAV, duration=1.0)
    with pytest.raises(GebtError, match="navigation map .* wall-following task"):
        simulate(["baseline"], [make_map(NAV, 1)], duration=1.0)


def test_sgba_navigation_options():
    assert sgba_nav_params({"outbound": "0.5", "cap": "4"}) == SGBANavParams(outbound=0.5, cap=4)
    for bad, msg in (({"half_time": "3"}, "unknown parameter 'half_time'"), ({"cap": "1.5"}, "whole number"),
                     ({"ref": "x"}, "must be a number")):
        with pytest.raises(GebtError, match=msg):
            sgba_nav_params(bad)
    res = simulate(["sgba:outbound=0.5"], [make_map(NAV, 2)], task=NAV, duration=5.0)
    assert res.names == ["sgba:outbound=0.5"]
