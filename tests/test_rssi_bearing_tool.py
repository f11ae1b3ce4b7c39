"""tools/rssi_bearing.py's rules on scripted RSSI sequences (no flights): the first difference, rssi_level, the
thesis's rule against the reference (gebt.tasks.navigation.DirectionSensors), the truth and the scores."""

from __future__ import annotations

import importlib.util
import math
from pathlib import Path

import numpy as np
import pytest

from gebt.tasks import navigation as nav

_spec = importlib.util.spec_from_file_location("rssi_bearing", Path(__file__).parents[1] / "tools" / "rssi_bearing.py")
rb = importlib.util.module_from_spec(_spec)
_spec.loader.exec_module(rb)


def free_space(d):
    return -40.0 - 20.0 * np.log10(np.maximum(d, 0.1))


def straight(d0, d1, seconds):
    """The true distance per tick flying straight from d0 to d1 m from the beacon in `seconds`."""
    return np.linspace(d0, d1, int(seconds * 20))


@pytest.mark.parametrize("m", rb.WINDOWS)
def test_noise_free_approach_is_always_right(m):
    d = straight(10.0, 1.0, 30)
    r = rb.window_means(free_space(d))
    reading, diff = rb.first_difference(r, m)
    assert np.all(reading[:2 * m - 1] == 0) and np.all(np.isnan(diff[:2 * m - 1]))
    assert np.all(reading[2 * m - 1:] == 1.0)
    right, n = rb.agreement(reading, rb.true_change(rb.window_means(d), m))
    assert n == len(r) - (2 * m - 1) and right == n  # sign-right 1.0
    # against the future, over the closes whose next m s are flown
    right, n = rb.agreement(reading, rb.future_change(d[19::20], m))
    assert n == len(r) - (2 * m - 1) - m and right == n
    # the same trajectory flown outward reads -1 and is as right
    out = rb.first_difference(rb.window_means(free_space(d[::-1])), m)[0]
    assert np.all(out[2 * m - 1:] == -1.0)
    assert rb.agreement(out, rb.true_change(rb.window_means(d[::-1]), m))[0] == n + m


@pytest.mark.parametrize("m", rb.WINDOWS)
def test_constant_signal_reads_zero(m):
    samples = np.full(400, -57.3)
    reading, diff = rb.first_difference(rb.window_means(samples), m)
    assert np.all(reading == 0.0)
    assert np.all(diff[2 * m - 1:] == 0.0)
    assert np.allclose(rb.rssi_level(samples, m), -57.3)


def test_first_difference_by_hand():
    r = np.array([0.0, 1.0, 3.0, 3.0, 3.0, 2.0, 2.0, 5.0])
    reading, d = rb.first_difference(r, 1)
    assert np.isnan(d[0]) and d[1:].tolist() == [1.0, 2.0, 0.0, 0.0, -1.0, 0.0, 3.0]
    assert reading.tolist() == [0.0, 1.0, 1.0, 1.0, 1.0, -1.0, -1.0, 1.0]  # held when D = 0
    reading, d = rb.first_difference(r, 2)
    # D_3 = (3 + 3) - (1 + 0), D_4 = (3 + 3) - (3 + 1), D_5 = (2 + 3) - (3 + 3), D_6 = 4 - 6, D_7 = 7 - 5
    assert np.all(np.isnan(d[:3])) and d[3:].tolist() == [5.0, 2.0, -1.0, -2.0, 2.0]
    assert reading.tolist() == [0.0, 0.0, 0.0, 1.0, 1.0, -1.0, -1.0, 1.0]
    # a zero before any nonzero difference leaves the reading at 0
    assert rb.first_difference(np.array([1.0, 1.0, 1.0, 2.0]), 1)[0].tolist() == [0.0, 0.0, 0.0, 1.0]
    # the per-tick reading changes on the closing tick and holds between closes
    ticks = rb.per_tick(reading, 8 * 20)
    assert np.all(ticks[:79] == 0.0) and np.all(ticks[79:119] == 1.0) and ticks[119] == -1.0


def test_window_means_are_the_references():
    rng = np.random.default_rng(3)
    samples = rng.normal(-60.0, 2.0, 1013)  # a flight that ended mid-window: the open window is not counted
    ref, rs = nav.RSSIDirection(), []
    for s in samples:
        ref.add(s, False)
        if ref.count == 0:
            rs.append(ref.means[-1])
    r = rb.window_means(samples)
    assert len(r) == 50 and r.tolist() == rs  # bit for bit: summed in tick order


def test_rssi_level_by_hand():
    # window j's samples all read -50 - j, except window 0, which ramps
    samples = np.repeat(-50.0 - np.arange(6.0), 20)
    samples[:20] = -50.0 + np.arange(20.0)
    level = rb.rssi_level(samples, 3)
    assert level[0] == -50.0 and level[5] == pytest.approx(-47.5)  # the running mean of the open window
    r0 = np.mean(samples[:20])
    assert level[19] == pytest.approx(r0) and level[38] == pytest.approx(r0)  # one window closed
    assert level[39] == pytest.approx((r0 - 51.0) / 2)
    assert level[59] == pytest.approx((r0 - 51.0 - 52.0) / 3)
    assert level[79] == pytest.approx((-51.0 - 52.0 - 53.0) / 3)  # the last three
    assert level[119] == pytest.approx(-54.0)
    # m = 1: the last closed window's R, from its closing tick to the next one's
    assert np.array_equal(rb.rssi_level(samples, 1)[39:119], np.repeat(-50.0 - np.arange(1.0, 5.0), 20))
    assert rb.free_space_distance(-60.0) == pytest.approx(10.0)


def test_thesis_rule_is_the_reference():
    """The vectorised thesis reading equals DirectionSensors tick for tick, across the half time and two
    Wall_direction flips (their forced 40 s read from the wall_direction column)."""
    rng = np.random.default_rng(7)
    n = 9000
    samples = -55.0 + 2.0 * rng.standard_normal(n) + np.sin(np.arange(n) / 150.0)
    yaw = np.zeros(n)
    yaw[1000:1300] = 4.0 * math.pi / 300 + 1e-9  # one flip near tick 1300
    yaw[6500:6550] = -4.0 * math.pi / 50 - 1e-9  # one back, while returning
    ref = nav.DirectionSensors()
    readings, walls, *_ = zip(*(ref.update(s, y) for s, y in zip(samples, yaw)))
    walls = np.array(walls)
    assert np.sum(walls[1:] != walls[:-1]) == 2
    assert np.array_equal(rb.thesis_reading_ticks(samples, walls), np.array(readings))


def test_thesis_flips_do_not_care_for_the_direction():
    # a noise-free approach along a log-distance curve: DD > 0 all along, so no flip and the state stays +1
    d = straight(10.0, 1.0, 40)
    r = rb.window_means(free_space(d))
    state, flips = rb.thesis_state(r, np.zeros(len(r), bool))
    assert not flips.any() and np.all(state == 1.0)
    # and flown away it is convex too (DD > 0): still +1, so "+1 = approaching" is wrong all the way out
    state, _ = rb.thesis_state(rb.window_means(free_space(d[::-1])), np.zeros(len(r), bool))
    assert np.all(state == 1.0)


def test_truth_and_scores():
    dbar = np.array([5.0, 4.0, 3.0, 3.0, 4.0, 6.0])
    assert np.isnan(rb.true_change(dbar, 1)[0])
    assert rb.true_change(dbar, 1)[1:].tolist() == [1.0, 1.0, 0.0, -1.0, -1.0]  # falling = +1, none = 0
    assert np.all(np.isnan(rb.true_change(dbar, 2)[:3]))
    assert rb.true_change(dbar, 2)[3:].tolist() == [1.0, 0.0, -1.0]  # (3+3)-(4+5), (4+3)-(3+4), (6+4)-(3+3)
    d_close = np.array([5.0, 4.0, 4.0, 6.0])
    f = rb.future_change(d_close, 1)
    assert f[:3].tolist() == [1.0, 0.0, -1.0] and np.isnan(f[3])
    reading = np.array([0.0, 1.0, -1.0, 1.0, -1.0, 1.0])
    assert rb.agreement(reading, rb.true_change(dbar, 1)) == (2, 4)  # zero readings and no-change closes left out
    assert rb.mutual_information([[50, 0], [0, 0], [0, 50]]) == pytest.approx(1.0)
    assert rb.mutual_information([[25, 25], [0, 0], [25, 25]]) == pytest.approx(0.0)
    j = rb.joint(reading, rb.true_change(dbar, 1))
    assert j.tolist() == [[1.0, 1.0], [0.0, 0.0], [1.0, 1.0]]  # (reading -1, 0, +1) x (truth -1, +1)


def test_noise_free_rssi_is_the_model():
    m = nav.nine_rooms(5)
    bx, by = m.start[:2]
    rng = np.random.default_rng(1)
    x, y = rng.uniform(0.2, 17.8, 200), rng.uniform(0.2, 17.8, 200)
    ref = [nav.rssi_mean(math.hypot(a - bx, b - by), nav.walls_crossed(m.segments, bx, by, a, b)) for a, b in zip(x, y)]
    assert np.allclose(rb.noise_free_rssi(x, y, m.segments, bx, by), ref, rtol=0, atol=1e-12)


def test_rank_and_spearman():
    assert rb.rank(np.array([3.0, 1.0, 2.0, 1.0])).tolist() == [3.0, 0.5, 2.0, 0.5]
    a = np.arange(50.0)
    assert rb.spearman(a, a ** 3) == pytest.approx(1.0) and rb.spearman(a, -a) == pytest.approx(-1.0)


@pytest.mark.parametrize("m", [1, 2, 5])
def test_the_new_rules_are_the_references(m):
    """The tool's first difference and rssi_level, tick by tick, are DirectionSensors' (the kernel's oracle)
    under the first-difference rule: two implementations of the definitions agree."""
    rng = np.random.default_rng(m)
    n = 3000
    samples = -55.0 + 2.0 * rng.standard_normal(n) + 3.0 * np.sin(np.arange(n) / 200.0)
    ref = nav.DirectionSensors(0.05, n // 2 * 0.05, rule="first-difference", window=float(m))
    readings, _, levels, returning = map(np.array, zip(*(ref.update(s, 0.0) for s in samples)))
    want = rb.per_tick(rb.first_difference(rb.window_means(samples), m)[0], n)
    assert np.array_equal(readings, want)
    assert np.allclose(levels, rb.rssi_level(samples, m), rtol=0, atol=1e-9)
    assert returning.tolist() == [0.0] * (n // 2) + [1.0] * (n - n // 2)
