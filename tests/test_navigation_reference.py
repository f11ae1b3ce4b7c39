"""The navigation task's sensor and fitness reference (SPEC 11) on scripted inputs: RSSI and the walls the
line of sight crosses, RSSI_direction's windows and flip rules, Wall_direction's odometry, the 40 s forced
window, Eq. 2 per tick and over scripted paths, and the episode metrics."""

import math

import numpy as np
import pytest

from gebt.sim.reference import NoiseStream
from gebt.tasks import navigation as N
from gebt.world import RoomGrid

# -- RSSI --------------------------------------------------------------------------------------------------


def test_rssi_mean_follows_the_path_loss_model():
    assert N.rssi_mean(1.0, 0) == -40.0
    assert N.rssi_mean(10.0, 0) == pytest.approx(-60.0)
    assert N.rssi_mean(100.0, 3) == pytest.approx(-89.0)
    assert N.rssi_mean(0.05, 0) == N.rssi_mean(0.1, 0) == pytest.approx(-20.0)  # nearer than 0.1 m: 0.1 m
    assert N.rssi_mean(2.0, 2) == pytest.approx(-40 - 20 * math.log10(2) - 6)


def test_rssi_noise_is_two_dbm_drawn_from_the_given_stream():
    a, b = NoiseStream(17), NoiseStream(17)
    for _ in range(5):
        assert N.rssi(3.0, 1, a) == N.rssi_mean(3.0, 1) + 2.0 * b.normal()
    s = NoiseStream(5)
    samples = np.array([N.rssi(1.0, 0, s) for _ in range(20000)])
    assert abs(samples.mean() + 40.0) < 0.06 and abs(samples.std() - 2.0) < 0.04


def test_walls_crossed_counts_proper_crossings_only():
    wall = np.array([[1.0, -1.0, 1.0, 1.0]])
    assert N.walls_crossed(wall, 0, 0, 2, 0) == 1
    assert N.walls_crossed(wall, 2, 0.5, 0, -0.5) == 1
    assert N.walls_crossed(wall, 0, 0, 0.9, 0) == 0  # stops short
    assert N.walls_crossed(wall, 0, 2, 2, 2) == 0  # passes beyond the end
    assert N.walls_crossed(wall, 0, 0, 2, 2) == 0  # through the end point exactly
    assert N.walls_crossed(wall, 1, -2, 1, 2) == 0  # along the wall
    two = np.array([[1.0, -1.0, 1.0, 1.0], [1.5, -1.0, 1.5, 1.0], [0.0, 5.0, 3.0, 5.0]])
    assert N.walls_crossed(two, 0, 0, 2, 0) == 2


def test_walls_crossed_in_the_nine_rooms():
    m = N.nine_rooms(5, "open")  # a start 0.5 m clear of every wall: 1 m diagonally stays in its room
    g = m.rooms
    bx, by = N.beacon(m)
    assert N.walls_crossed(m.segments, bx, by, bx + 1.0, by + 1.0) == 0  # same room
    # straight east at the beacon's height into room 1 and room 2: one wall piece each, unless a doorway
    # gap lies across the sight line
    far = g.x_edges[3] - 0.5
    gaps = [d for d in g.doorways.tolist() if d[2] == d[4] and min(d[3], d[5]) < by < max(d[3], d[5])]
    assert N.walls_crossed(m.segments, bx, by, far, by) == 2 - len(gaps)
    # to the far corner: at least the two lines x = x_edges[1], x_edges[2] and two y lines, minus doorways
    n = N.walls_crossed(m.segments, bx, by, 17.5, 17.5)
    assert 0 <= n <= 4
    s1, s2 = NoiseStream(3), NoiseStream(3)
    assert N.beacon_rssi(m, 17.5, 17.5, s1) == N.rssi(math.hypot(17.5 - bx, 17.5 - by), n, s2)


def test_d_right_is_the_change_over_10_readings():
    r = [float(i) ** 2 for i in range(30)]
    assert N.change(r, 0) == 0.0 and N.change(r, 5) == 25.0 and N.change(r, 10) == 100.0
    assert N.change(r, 25) == 625.0 - 225.0


# -- RSSI_direction ----------------------------------------------------------------------------------------

def feed_windows(d, means, returning=False, window=20):
    """Feed one window per mean (all its samples equal); the flags of every tick."""
    flags = []
    for r in means:
        for _ in range(window):
            flags.append(d.add(r, returning))
    return flags


def test_rssi_direction_flips_exactly_when_dd_turns_positive_while_exploring():
    d = N.RSSIDirection()
    assert d.window == 20 and d.direction == 1
    # R: 0, 0, 0 -> D1_1 = 0, D1_2 = 0 -> DD_2 = 0 (<= 0); window 3 R = 1: D1_3 = 1, DD_3 = 1 > 0: a flip
    flags = feed_windows(d, [0.0, 0.0, 0.0])
    assert not any(flags) and d.dd == 0.0 and d.direction == 1
    for _ in range(19):
        assert not d.add(1.0, False)  # window 3 still open: not before it closes
    assert d.direction == 1
    assert d.add(1.0, False) and d.direction == -1 and d.dd == 1.0
    # DD stays > 0: no new flip; back to <= 0, then > 0 again: a second flip
    assert not any(feed_windows(d, [3.0]))  # D1 2, DD 1
    assert not any(feed_windows(d, [5.0]))  # D1 2, DD 0
    assert not any(feed_windows(d, [6.0]))  # D1 1, DD -1
    flags = feed_windows(d, [8.0])          # D1 2, DD 1: turned
    assert flags == [False] * 19 + [True] and d.direction == 1


def test_rssi_direction_while_returning_flips_when_dd_turns_negative():
    d = N.RSSIDirection()
    feed_windows(d, [0.0, 0.0, 0.0], returning=True)  # DD_2 = 0 (>= 0)
    assert not any(feed_windows(d, [0.0], returning=True))  # DD 0: not < 0
    flags = feed_windows(d, [-1.0], returning=True)  # D1 -1, DD -1 < 0
    assert flags[-1] and d.direction == -1
    # the exploring rule does not fire on this turn, the returning one does not fire on a positive turn
    e = N.RSSIDirection()
    assert not any(feed_windows(e, [0.0, 0.0, 0.0, -1.0], returning=False))
    f = N.RSSIDirection()
    assert not any(feed_windows(f, [0.0, 0.0, 0.0, 1.0], returning=True))


def test_rssi_direction_needs_a_previous_dd():
    d = N.RSSIDirection()
    # DD_2 = 1 - (-1)... R 0, -1, 1: D1_1 = -1, D1_2 = 2, DD_2 = 3 > 0 but there is no DD_1 to turn from
    assert not any(feed_windows(d, [0.0, -1.0, 1.0])) and d.dd == 3.0 and d.direction == 1


def test_rssi_direction_window_is_one_second_and_the_mean_of_its_samples():
    d = N.RSSIDirection(dt=0.1)
    assert d.window == 10
    for i in range(10):
        d.add(float(i), False)
    assert d.means[-1] == pytest.approx(4.5) and d.count == 0


# -- Wall_direction ----------------------------------------------------------------------------------------

def test_wall_direction_flips_at_exactly_4_pi_and_resets():
    w = N.WallDirection()
    assert w.direction == 1
    assert not w.turn(math.nextafter(4 * math.pi, 0.0)) and w.direction == 1
    w = N.WallDirection()
    assert w.turn(4 * math.pi) and w.direction == -1 and w.odometry == 0.0
    assert not w.turn(-math.nextafter(4 * math.pi, 0.0))
    assert w.turn(-1e-9) and w.direction == 1 and w.odometry == 0.0  # reached -4 pi
    w = N.WallDirection()
    for _ in range(100):  # turning back and forth never adds up
        assert not w.turn(3.0) and not w.turn(-3.0)


def test_wall_direction_integrates_small_steps():
    w = N.WallDirection()
    step = 0.5 * 0.05  # 0.5 rad/s at 20 Hz
    ticks = 0
    while not w.turn(step):
        ticks += 1
    assert ticks + 1 == math.ceil(4 * math.pi / step) or ticks + 1 == math.ceil(4 * math.pi / step) + 1
    assert w.direction == -1 and w.odometry == 0.0


# -- both, with the forced window ---------------------------------------------------------------------------

def test_rssi_direction_reads_0_for_40_s_after_a_wall_direction_flip():
    s = N.DirectionSensors()
    assert s.forced_ticks == 800
    for _ in range(100):
        assert s.update(-50.0, 0.0)[:2] == (1.0, 1.0)
    reading, wall, *_ = s.update(-50.0, 4 * math.pi)  # tick 100: a flip
    assert (reading, wall) == (0.0, -1.0)
    for k in range(101, 900):
        assert s.update(-50.0, 0.0)[:2] == (0.0, -1.0), k
    assert s.update(-50.0, 0.0)[:2] == (1.0, -1.0)  # tick 900 = 100 + 800: 40 s later


def test_a_new_flip_restarts_the_forced_window_and_the_rssi_state_goes_on():
    s = N.DirectionSensors()
    s.update(-50.0, 4 * math.pi)  # tick 0
    for _ in range(1, 500):
        s.update(-50.0, 0.0)
    s.update(-50.0, -4 * math.pi)  # tick 500: back to +1, forced until 1300
    readings = [s.update(r, 0.0)[0] for r in [-50.0] * 799]  # ticks 501..1299
    assert set(readings) == {0.0}
    assert s.update(-50.0, 0.0)[:2] == (1.0, 1.0)
    # RSSI_direction's own state follows its rules while forced: R 0, 0, 0, 1 flips it during the window
    s = N.DirectionSensors()
    s.update(0.0, 4 * math.pi)
    for k in range(1, 80):
        s.update(0.0 if k < 60 else 1.0, 0.0)
    assert s.rssi.direction == -1
    for _ in range(80, 800):
        assert s.update(1.0, 0.0)[0] == 0.0
    assert s.update(1.0, 0.0)[0] == -1.0


def test_the_returning_rule_starts_at_the_half_time_tick():
    s = N.DirectionSensors(dt=0.05, half_time=3.0)  # returning from tick 60: window 2 closes at 59
    assert s.half_tick == 60
    means = [0.0, 0.0, 0.0, -1.0]  # window 3 (ticks 60..79) turns DD from 0 to -1: the returning rule
    flips = []
    for r in means:
        for _ in range(20):
            before = s.rssi.direction
            s.update(r, 0.0)
            flips.append(s.rssi.direction != before)
    assert flips.index(True) == 79 and sum(flips) == 1


# -- Eq. 2 -------------------------------------------------------------------------------------------------

def test_tick_fitness_bands_and_penalties():
    tf = N.tick_fitness
    far = 3.0
    assert tf(far, far, far, 5.0, False, False, False, 1.0, True) == (0.0, 0.0, False)
    assert tf(far, 0.4, far, 5.0, False, False, False, 1.0, True)[0] == pytest.approx(0.001 * 5 * 0.2)
    assert tf(far, far, 0.4, 5.0, False, False, False, 1.0, True)[0] == pytest.approx(0.001 * 5 * 0.2)  # S2, typo fixed
    assert tf(far, 0.2, 0.6, 5.0, False, False, False, 1.0, True)[0] == 0.0  # strict band edges
    assert tf(0.05, far, far, 5.0, False, False, False, 1.0, True)[0] == pytest.approx(-0.01 * 5 * 0.15)
    assert tf(0.0, far, far, 5.0, False, False, False, 1.0, True)[0] == 0.0
    assert tf(0.1, far, far, 5.0, False, False, False, 1.0, True)[0] == 0.0
    assert tf(far, 0.05, far, 5.0, False, False, False, 1.0, True)[0] == pytest.approx(-0.01 * 5 * 0.15)
    # left 0.05 is in the penalty, right 0.3 in the band
    assert tf(far, 0.05, 0.3, 5.0, False, False, False, 2.0, True)[0] == pytest.approx(2 * (0.0015 - 0.0075))


def test_tick_fitness_start_terms_only_while_returning_and_the_bonus_once():
    tf = N.tick_fitness
    # never out of the start room: the start terms do not count (a drone that never leaves finds nothing)
    assert tf(3, 3, 3, 0.0, True, True, False, 1.0, False) == (0.0, 0.0, False)
    assert tf(3, 3, 3, 0.0, True, False, False, 1.0, True) == (0.0, 0.0, False)  # exploring: nothing
    shaped, bonus, found = tf(3, 3, 3, 0.0, True, True, False, 0.5, True)
    assert shaped == pytest.approx(0.0005) and bonus == 10.0 and found
    assert tf(3, 3, 3, 0.0, True, True, True, 0.5, True)[1:] == (0.0, True)
    assert tf(3, 3, 3, 0.0, False, True, True, 1.0, True) == (0.0, 0.0, True)


def scripted_path(dt=0.05, half=10.0, total=20.0):
    """East at 0.5 m/s for 4 s from (1, 1), hover, back west 4 s, then hover at the start."""
    n = round(total / dt)
    x = np.empty(n)
    pos, xs = 1.0, []
    for k in range(n):
        t = k * dt
        xs.append(pos)
        if t < 4.0:
            pos += 0.5 * dt
        elif half <= t < half + 4.0:
            pos -= 0.5 * dt
    x[:] = xs
    y = np.full(n, 1.0)
    u = np.where((np.arange(n) * dt < 4.0) | ((np.arange(n) * dt >= half) & (np.arange(n) * dt < half + 4.0)),
                 0.5, 0.0)
    return x, y, u


def test_episode_metrics_on_a_scripted_path():
    dt, half = 0.05, 10.0
    x, y, _ = scripted_path(dt, half)
    m = N.episode_metrics(x, y, (1.0, 1.0, 0.0), None, dt, half)
    assert m["x_max"] == pytest.approx(2.0) and m["y_max"] == 0.0
    assert m["furthest_distance"] == pytest.approx(2.0)
    home = (x - 1.0) ** 2 < 0.09
    first = int(np.argmax(home & (np.arange(len(x)) >= 200)))
    assert m["start_found"] and m["start_found_time"] == pytest.approx(first * dt)
    assert 13.0 < m["start_found_time"] < 14.0
    assert m["time_at_start"] == pytest.approx((len(x) - first) * dt)
    assert "rooms_visited" not in m
    # never back: not found
    m2 = N.episode_metrics(x[:260], y[:260], (1.0, 1.0, 0.0), None, dt, half)
    assert not m2["start_found"] and m2["start_found_time"] is None and m2["time_at_start"] == 0.0
    # a start reached only while exploring is not "found"
    m3 = N.episode_metrics(np.full(100, 1.0), np.full(100, 1.0), (1.0, 1.0, 0.0), None, dt, half)
    assert not m3["start_found"] and m3["x_max"] == 0.0


def test_the_start_is_found_only_after_leaving_the_start_room():
    dt, half = 0.05, 10.0
    x, y, _ = scripted_path(dt, half)  # 2 m east and back
    near = RoomGrid((0, 3.5, 12, 18), (0, 6, 12, 18), [])  # the excursion (x 1 to 3 m) stays in room 0
    far = RoomGrid((0, 2.0, 12, 18), (0, 6, 12, 18), [])  # it crosses into room 1
    assert not N.episode_metrics(x, y, (1.0, 1.0, 0.0), near, dt, half)["start_found"]
    m = N.episode_metrics(x, y, (1.0, 1.0, 0.0), far, dt, half)
    assert m["start_found"] and m["time_at_start"] == N.episode_metrics(x, y, (1.0, 1.0, 0.0), None, dt,
                                                                        half)["time_at_start"]
    np.testing.assert_array_equal(N.away_from_start(x, y, far), np.maximum.accumulate(x) >= 2.0)
    f_near = N.episode_fitness(x, y, *[np.zeros(len(x))] * 2, *[np.full(len(x), 3.0)] * 3, (1.0, 1.0, 0.0), dt,
                               half, near)
    f_far = N.episode_fitness(x, y, *[np.zeros(len(x))] * 2, *[np.full(len(x), 3.0)] * 3, (1.0, 1.0, 0.0), dt,
                              half, far)
    assert f_far - f_near == pytest.approx(10.0 + 0.001 * round(m["time_at_start"] / dt), abs=1e-9)


def test_the_return_metrics_on_a_scripted_path():
    """Closest approach while returning, found within 1 m and 2.5 m, re-entry and the first return (issue 23),
    on the ticks "found" counts: returning, having left the start room (room 0: x < 2 m here)."""
    g = RoomGrid((0, 2.0, 12, 18), (0, 6, 12, 18), [])
    start = (1.0, 1.0, 0.0)
    # ticks 0-4 explore, 5-9 return (dt 1 s, half time 5 s): out to room 1 at tick 1, back in room 0 at tick 3
    x = np.array([1.0, 3.0, 4.0, 1.9, 5.0, 4.0, 3.2, 1.95, 1.6, 1.25])
    y = np.full(10, 1.0)
    m = N.episode_metrics(x, y, start, g, 1.0, 5.0)
    assert m["reentry_time"] == 3.0 and m["return_time"] == 7.0
    assert m["closest_return"] == pytest.approx(0.25) and m["found_1m_time"] == 7.0
    assert m["found_2_5m_time"] == 6.0 and m["start_found_time"] == 9.0
    # never out of the start room: no return, no closest approach, nothing found however near
    m = N.episode_metrics(np.full(10, 1.1), y, start, g, 1.0, 5.0)
    assert m["closest_return"] is None and m["found_2_5m_time"] is None and m["reentry_time"] is None
    assert m["return_time"] is None
    # back in the start room at half time: the first return is the half-time tick
    m = N.episode_metrics(np.array([1.0, 3.0, 1.5, 1.5, 1.5, 1.5, 1.5, 3.0]), np.ones(8), start, g, 1.0, 5.0)
    assert m["reentry_time"] == 2.0 and m["return_time"] == 5.0
    # strictly within the radius: exactly 1 m and 2.5 m away is not within
    m = N.episode_metrics(np.array([1.0, 3.0, 3.5, 2.0]), np.ones(4), start, g, 1.0, 2.0)
    assert m["closest_return"] == 1.0 and m["found_1m_time"] is None and m["found_2_5m_time"] == 3.0
    m = N.episode_metrics(np.array([1.0, 3.0, 3.5, 3.5]), np.ones(4), start, g, 1.0, 2.0)
    assert m["closest_return"] == 2.5 and m["found_2_5m_time"] is None
    # without a room grid: away from the first tick, no room metrics
    m = N.episode_metrics(x, y, start, None, 1.0, 5.0)
    assert m["closest_return"] == pytest.approx(0.25) and "reentry_time" not in m and "return_time" not in m


def test_rooms_visited_and_x_max_y_max_in_the_nine_rooms():
    g = RoomGrid((0, 6, 12, 18), (0, 6, 12, 18), [])
    x = np.array([1.0, 7.0, 13.0, 13.0, 13.0, 7.0])
    y = np.array([1.0, 1.0, 1.0, 7.0, 13.0, 13.0])
    m = N.episode_metrics(x, y, (1.0, 1.0, 0.0), g, 1.0, 3.0)  # ticks 0..2 explore, 3..5 return
    assert m["rooms_visited"] == 6 - 1 + 1  # rooms 0, 1, 2, 5, 8, 7
    assert m["x_max"] == 12.0 and m["y_max"] == 0.0  # only the exploring ticks count
    assert m["furthest_distance"] == pytest.approx(math.hypot(12, 12))


def test_episode_fitness_adds_up_the_ticks_and_the_end_term():
    dt, half = 0.05, 10.0
    x, y, u = scripted_path(dt, half)
    n = len(x)
    v = np.zeros(n)
    left = np.full(n, 0.4)  # in the left band all the way
    front = np.full(n, 3.0)
    right = np.where(np.arange(n) % 2 == 0, 0.05, 3.0)  # in the penalty every other tick
    f = N.episode_fitness(x, y, u, v, front, left, right, (1.0, 1.0, 0.0), dt, half)
    v_tot = 10 * u
    band = np.sum(0.001 * v_tot * 0.2)
    penalty = np.sum(np.where(np.arange(n) % 2 == 0, 0.01 * v_tot * 0.15, 0.0))
    m = N.episode_metrics(x, y, (1.0, 1.0, 0.0), None, dt, half)
    at_start = round(m["time_at_start"] / dt)
    expected = band - penalty + 0.001 * at_start + 10.0 + m["x_max"] / 20
    assert f == pytest.approx(expected, abs=1e-9)
    # half the rate: per-tick terms weighted by dt / 0.05, the bonus and the end term not
    x2, y2, u2 = scripted_path(0.1, half)
    n2 = len(x2)
    f2 = N.episode_fitness(x2, y2, u2, np.zeros(n2), np.full(n2, 3.0), np.full(n2, 0.4), np.full(n2, 3.0),
                           (1.0, 1.0, 0.0), 0.1, half)
    m2 = N.episode_metrics(x2, y2, (1.0, 1.0, 0.0), None, 0.1, half)
    expected2 = 2 * (np.sum(0.001 * 10 * u2 * 0.2) + 0.001 * round(m2["time_at_start"] / 0.1)) + 10 + m2["x_max"] / 20
    assert f2 == pytest.approx(expected2, abs=1e-9)
