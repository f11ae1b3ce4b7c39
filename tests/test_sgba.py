"""SGBA's wall-follower: every state, every transition at its threshold, reference vs njit, mirroring."""

import math

import numpy as np
import pytest

from gebt.errors import GebtError
from gebt.sgba import (
    FIND_CORNER, FORWARD, FORWARD_ALONG_WALL, HOVER, ROTATE_AROUND_WALL, ROTATE_IN_CORNER,
    S_BACKTRACK, S_PREV_HEADING, S_START, S_WALL_ANGLE, STATE_NAMES, STATE_SIZE, TURN_TO_ALIGN_TO_WALL,
    TURN_TO_FIND_WALL, SGBAParams, SGBAReference, parse_sgba_spec, sgba_command, sgba_step, wrap_heading,
)



def bare(**kw):
    """The bare follower (starting in turnToFindWall), which the state-machine scripts below drive."""
    return SGBAParams(start=TURN_TO_FIND_WALL, **kw)


P = bare()  # ref 0.4, speed 0.5, rate 0.5, direction -1 (wall on the left)
FRONT_NEAR = P.ref + 0.2                   # forward / forwardAlongWall / rotateAroundWall: front < this
DIAG_NEAR = P.ref / math.cos(0.78) + 0.2   # turnToFindWall (a): side and front < this
LOST = P.ref + 0.3                         # forwardAlongWall: side > this; findCorner turns when side > this
FAR = 3.0


def below(x):
    return math.nextafter(x, -math.inf)


def above(x):
    return math.nextafter(x, math.inf)


class Njit:
    """The njit form behind the reference's interface, so every script runs against both."""

    def __init__(self, params=P, initial_state=None):
        self.p = params.array(initial_state)
        self.st = np.zeros(STATE_SIZE)  # a fresh controller

    def step(self, front, side, heading, t):
        return sgba_step(self.st, self.p, front, side, heading, t)

    @property
    def state(self):
        return int(self.st[0])

    @property
    def prev_heading(self):
        return self.st[S_PREV_HEADING]

    @property
    def wall_angle(self):
        return self.st[S_WALL_ANGLE]

    @property
    def backtrack(self):
        return bool(self.st[S_BACKTRACK])

    @property
    def state_start(self):
        return self.st[S_START]

    def as_array(self):
        return self.st.copy()


@pytest.fixture(params=["reference", "njit"])
def make(request):
    cls = SGBAReference if request.param == "reference" else Njit
    return lambda params=P, initial_state=None: cls(params, initial_state)


class Driver:
    """Feeds ticks to a controller with a running clock (dt 0.05 s) and checks state and command."""

    def __init__(self, ctl, t0=0.0):
        self.ctl = ctl
        self.k = 0
        self.t0 = t0

    def tick(self, front, side, heading=0.0, expect_state=None, expect_cmd=None, t=None):
        if t is None:
            t = self.t0 + self.k * 0.05
        self.k += 1
        cmd = self.ctl.step(front, side, heading, t)
        if expect_state is not None:
            assert STATE_NAMES[self.ctl.state] == STATE_NAMES[expect_state]
        if expect_cmd is not None:
            assert cmd == pytest.approx(expect_cmd, abs=1e-12)
        return cmd


# -- the states' commands --------------------------------------------------------------------------------

def test_starts_in_turn_to_find_wall_turning_away_from_the_wall_side(make):
    c = make()
    d = Driver(c)
    # Nothing near: keeps turning at -rate (clockwise: with the wall on the left, turning right brings a wall
    # that is ahead round to the left side).
    for _ in range(5):
        d.tick(FAR, FAR, expect_state=TURN_TO_FIND_WALL, expect_cmd=(0, 0, -0.5))


def test_forward_flies_until_front_below_ref_plus_0_2(make):
    d = Driver(make(P, initial_state=FORWARD))
    d.tick(FAR, FAR, expect_state=FORWARD, expect_cmd=(0.5, 0, 0))
    d.tick(FRONT_NEAR, FAR, expect_state=FORWARD, expect_cmd=(0.5, 0, 0))  # at the threshold: not yet
    # just below: turnToFindWall, and its command already this tick
    d.tick(below(FRONT_NEAR), FAR, expect_state=TURN_TO_FIND_WALL, expect_cmd=(0, 0, -0.5))


def test_hover_never_leaves(make):
    d = Driver(make(P, initial_state=HOVER))
    for front, side in [(FAR, FAR), (0.1, 0.1), (0.0, 0.0), (3.0, 0.5)]:
        d.tick(front, side, expect_state=HOVER, expect_cmd=(0, 0, 0))


def test_turn_to_find_wall_a_needs_both_ranges_strictly_below_the_diagonal_distance(make):
    c = make()
    d = Driver(c)
    d.tick(DIAG_NEAR, 0.3, expect_state=TURN_TO_FIND_WALL)
    d.tick(0.3, DIAG_NEAR, expect_state=TURN_TO_FIND_WALL)
    d.tick(below(DIAG_NEAR), DIAG_NEAR, expect_state=TURN_TO_FIND_WALL)
    front, side = below(DIAG_NEAR), below(DIAG_NEAR)
    # enters turnToAlignToWall and hovers (time in state 0 < 1.0 s)
    d.tick(front, side, heading=0.7, expect_state=TURN_TO_ALIGN_TO_WALL, expect_cmd=(0, 0, 0))
    assert c.prev_heading == 0.7
    assert c.wall_angle == pytest.approx(-(1.57 - math.atan(front / side) + 0.1), abs=1e-15)


def test_turn_to_find_wall_b_side_below_1_and_front_above_2_goes_to_find_corner(make):
    c = make()
    d = Driver(c)
    d.tick(FAR, 1.0, expect_state=TURN_TO_FIND_WALL)
    d.tick(2.0, below(1.0), expect_state=TURN_TO_FIND_WALL)
    # findCorner with side 0.9 > ref + 0.3: turns toward the lost wall (left, +rate)
    d.tick(above(2.0), below(1.0), heading=-1.2, expect_state=FIND_CORNER, expect_cmd=(0, 0, 0.5))
    assert c.prev_heading == -1.2 and not c.backtrack


def test_turn_to_find_wall_later_transition_overrides_the_earlier(make):
    # With ref 1.5 both (a) and (b) can hold at once; (b) is checked later and wins, (a)'s wallAngle stays.
    params = bare(ref=1.5)
    c = make(params)
    c.step(2.1, 0.5, 0.3, 0.0)
    assert c.state == FIND_CORNER
    assert c.prev_heading == 0.3
    assert c.wall_angle == pytest.approx(-(1.57 - math.atan(2.1 / 0.5) + 0.1))


def test_only_the_state_in_force_at_the_tick_start_is_checked(make):
    d = Driver(make())
    # turnToFindWall -> findCorner; findCorner's own transition (side <= ref) waits for the next tick, and
    # the output is findCorner's: side 0.3 < ref, so move away from the wall (right, -max/3).
    d.tick(FAR, 0.3, expect_state=FIND_CORNER, expect_cmd=(0, -0.5 / 3, 0))
    d.tick(FAR, 0.3, expect_state=ROTATE_AROUND_WALL)


def test_turn_to_align_hovers_for_1_s_after_entry_then_turns(make):
    c = make()
    d = Driver(c)
    d.tick(0.5, 0.5, heading=0.0, expect_state=TURN_TO_ALIGN_TO_WALL, t=0.5)
    d.tick(0.5, 0.5, heading=0.0, expect_cmd=(0, 0, 0), t=below(1.5))   # 1.0 s in state minus one ulp
    d.tick(0.5, 0.5, heading=0.0, expect_cmd=(0, 0, -0.5), t=1.5)       # exactly 1.0 s: turning
    d.tick(0.5, 0.5, heading=-0.1, expect_cmd=(0, 0, -0.5), t=1.55)
    assert c.state == TURN_TO_ALIGN_TO_WALL


def test_turn_to_align_fires_strictly_inside_wall_angle_plus_minus_0_1(make):
    for side_of_window in ("low", "high"):
        c = make()
        d = Driver(c)
        d.tick(0.5, 0.5, heading=0.0, expect_state=TURN_TO_ALIGN_TO_WALL)
        w = c.wall_angle
        assert w == pytest.approx(-(1.57 - math.atan(1.0) + 0.1))
        edge = w - 0.1 if side_of_window == "low" else w + 0.1
        inside = above(edge) if side_of_window == "low" else below(edge)
        d.tick(0.5, 0.5, heading=edge, expect_state=TURN_TO_ALIGN_TO_WALL)
        # forwardAlongWall's command at once: forward, side 0.5 - ref is (just) inside the 0.1 dead band
        d.tick(0.5, 0.5, heading=inside, expect_state=FORWARD_ALONG_WALL, expect_cmd=(0.5, 0, 0))


def test_turn_to_align_wraps_the_heading_difference(make):
    c = make()
    d = Driver(c)
    d.tick(0.5, 0.5, heading=-3.0, expect_state=TURN_TO_ALIGN_TO_WALL)
    w = c.wall_angle  # about -0.88: turning clockwise from -3.0 crosses -pi
    d.tick(0.5, 0.5, heading=wrap_heading(-3.0 + w + 0.2), expect_state=TURN_TO_ALIGN_TO_WALL)
    d.tick(0.5, 0.5, heading=wrap_heading(-3.0 + w), expect_state=FORWARD_ALONG_WALL)


def along_wall(make, params=P, heading=0.0):
    c = make(params)
    d = Driver(c)
    d.tick(0.5, 0.5, heading=heading, expect_state=TURN_TO_ALIGN_TO_WALL)
    d.tick(0.5, 0.5, heading=heading + c.wall_angle, expect_state=FORWARD_ALONG_WALL)
    return c, d


def first_float(pred, near, towards):
    """The first float, stepping one ulp at a time towards `towards` from a few ulps before `near`, where
    pred holds (pred must not hold at the start)."""
    x = near
    for _ in range(8):
        x = math.nextafter(x, -towards)
    assert not pred(x)
    for _ in range(16):
        if pred(x):
            return x
        x = math.nextafter(x, towards)
    raise AssertionError("no edge within 8 ulps")


def test_forward_along_wall_commands_keep_ref_with_a_0_1_dead_band(make):
    c, d = along_wall(make)
    d.tick(FAR, P.ref, expect_cmd=(0.5, 0, 0))
    d.tick(FAR, 0.45, expect_cmd=(0.5, 0, 0))
    d.tick(FAR, 0.55, expect_cmd=(0.5, 0.25, 0))    # too far: left, toward the wall
    d.tick(FAR, 0.25, expect_cmd=(0.5, -0.25, 0))   # too close: right
    hi = first_float(lambda s: not abs(s - P.ref) < 0.1, P.ref + 0.1, math.inf)
    lo = first_float(lambda s: not abs(s - P.ref) < 0.1, P.ref - 0.1, -math.inf)
    d.tick(FAR, below(hi), expect_cmd=(0.5, 0, 0))
    d.tick(FAR, hi, expect_cmd=(0.5, 0.25, 0))
    d.tick(FAR, above(lo), expect_cmd=(0.5, 0, 0))
    d.tick(FAR, lo, expect_cmd=(0.5, -0.25, 0))
    assert c.state == FORWARD_ALONG_WALL


def test_forward_along_wall_to_find_corner_when_side_above_ref_plus_0_3(make):
    c, d = along_wall(make)
    d.tick(FAR, LOST, expect_state=FORWARD_ALONG_WALL, expect_cmd=(0.5, 0.25, 0))
    d.tick(FAR, above(LOST), expect_state=FIND_CORNER, expect_cmd=(0, 0, 0.5))


def test_forward_along_wall_to_rotate_in_corner_when_front_below_ref_plus_0_2(make):
    c, d = along_wall(make)
    d.tick(FRONT_NEAR, P.ref, heading=1.0, expect_state=FORWARD_ALONG_WALL)
    d.tick(below(FRONT_NEAR), P.ref, heading=1.1, expect_state=ROTATE_IN_CORNER, expect_cmd=(0, 0, -0.5))
    assert c.prev_heading == 1.1


def test_forward_along_wall_front_overrides_side(make):
    c, d = along_wall(make)
    d.tick(below(FRONT_NEAR), above(LOST), heading=0.2, expect_state=ROTATE_IN_CORNER)
    assert c.prev_heading == 0.2


def in_corner(make, heading):
    c, d = along_wall(make)
    d.tick(0.3, P.ref, heading=heading, expect_state=ROTATE_IN_CORNER)
    return c, d


def test_rotate_in_corner_fires_strictly_inside_0_8_plus_minus_0_1(make):
    lo, hi = 0.8 - 0.1, 0.8 + 0.1
    for edge, inside in [(lo, above(lo)), (hi, below(hi))]:
        c, d = in_corner(make, 0.0)
        d.tick(0.3, P.ref, heading=-edge, expect_state=ROTATE_IN_CORNER, expect_cmd=(0, 0, -0.5))
        d.tick(0.3, P.ref, heading=-inside, expect_state=TURN_TO_FIND_WALL, expect_cmd=(0, 0, -0.5))
    # |difference| counts, whichever way it turned
    c, d = in_corner(make, 0.0)
    d.tick(0.3, P.ref, heading=0.8, expect_state=TURN_TO_FIND_WALL)
    # a jump over the whole window does not fire (the page's note on rate x dt)
    c, d = in_corner(make, 0.0)
    d.tick(0.3, P.ref, heading=-0.5, expect_state=ROTATE_IN_CORNER)
    d.tick(0.3, P.ref, heading=-0.95, expect_state=ROTATE_IN_CORNER)


def test_rotate_in_corner_wraps_the_heading_difference(make):
    c, d = in_corner(make, -3.0)
    d.tick(0.3, P.ref, heading=wrap_heading(-3.0 - 0.6), expect_state=ROTATE_IN_CORNER)
    d.tick(0.3, P.ref, heading=wrap_heading(-3.0 - 0.8), expect_state=TURN_TO_FIND_WALL)


def find_corner(make, heading=0.0):
    c = make()
    d = Driver(c)
    d.tick(FAR, 0.9, heading=heading, expect_state=FIND_CORNER)
    return c, d


def test_find_corner_commands(make):
    c, d = find_corner(make)
    d.tick(FAR, above(LOST), expect_cmd=(0, 0, 0.5))       # wall lost: turn toward it (left)
    d.tick(FAR, LOST, expect_cmd=(0, 0.5 / 3, 0))          # close enough: slide left toward the wall
    d.tick(FAR, above(P.ref), expect_cmd=(0, 0.5 / 3, 0))
    assert c.state == FIND_CORNER


def test_find_corner_to_rotate_around_wall_when_side_at_most_ref(make):
    c, d = find_corner(make)
    d.tick(FAR, above(P.ref), expect_state=FIND_CORNER)
    # side == ref fires (<=); rotateAroundWall's command: forward, circling toward the wall at max/ref
    d.tick(FAR, P.ref, heading=0.4, expect_state=ROTATE_AROUND_WALL, expect_cmd=(0.5, 0, 0.5 / 0.4))
    assert c.prev_heading == 0.4 and not c.backtrack


def around_wall(make, heading=0.0):
    c, d = find_corner(make, heading)
    d.tick(FAR, P.ref, heading=heading, expect_state=ROTATE_AROUND_WALL)
    return c, d


def test_rotate_around_wall_commands_with_the_wall_in_sight(make):
    c, d = around_wall(make)
    circle = 0.5 / 0.4
    d.tick(FAR, P.ref + 0.1, heading=0.1, expect_cmd=(0.5, 0, circle))
    d.tick(FAR, above(P.ref + 0.1), heading=0.2, expect_cmd=(0.5, 0.5 / 3, circle))
    d.tick(FAR, P.ref - 0.1, heading=0.3, expect_cmd=(0.5, 0, circle))
    d.tick(FAR, below(P.ref - 0.1), heading=0.4, expect_cmd=(0.5, -0.5 / 3, circle))
    d.tick(FAR, P.ref + 0.5, heading=0.5, expect_cmd=(0.5, 0.5 / 3, circle))  # not lost at exactly +0.5
    assert c.prev_heading == 0.5
    assert c.state == ROTATE_AROUND_WALL


def test_rotate_around_wall_sweeps_0_8_rad_then_backtracks_when_the_wall_is_lost(make):
    c, d = around_wall(make, heading=0.0)
    lost = above(P.ref + 0.5)
    d.tick(FAR, lost, heading=0.0, expect_cmd=(0, 0, -0.5))      # first sweep: direction x (+rate)
    assert c.prev_heading == 0.0 and not c.backtrack
    d.tick(FAR, lost, heading=-0.8, expect_cmd=(0, 0, -0.5))     # |difference| 0.8: not yet
    d.tick(FAR, lost, heading=below(-0.8), expect_cmd=(0, 0, 0.5))  # beyond 0.8: back the other way
    assert c.backtrack
    d.tick(FAR, lost, heading=-0.3, expect_cmd=(0, 0, 0.5))      # backtrack sticks while the wall is lost
    d.tick(FAR, P.ref, heading=-0.2, expect_cmd=(0.5, 0, 0.5 / 0.4))  # wall again: cleared, heading stored
    assert not c.backtrack and c.prev_heading == -0.2
    assert c.state == ROTATE_AROUND_WALL


def test_rotate_around_wall_backtrack_check_wraps_the_absolute_difference_as_the_page_writes(make):
    # wrap(abs(heading - prevHeading)): a sweep that crosses the +-pi seam gives a raw difference near
    # -2 pi, which wraps to a negative number and never exceeds 0.8 (a quirk kept from the page).
    c, d = around_wall(make, heading=3.0)
    lost = above(P.ref + 0.5)
    d.tick(FAR, lost, heading=wrap_heading(3.0 + 1.0))
    assert not c.backtrack
    c, d = around_wall(make, heading=0.5)
    d.tick(FAR, lost, heading=0.5 - 1.0)
    assert c.backtrack


def test_rotate_around_wall_to_turn_to_find_wall_when_front_below_ref_plus_0_2(make):
    for side in (P.ref, FAR):  # with the wall in sight or lost
        c, d = around_wall(make)
        d.tick(FRONT_NEAR, side, expect_state=ROTATE_AROUND_WALL)
        d.tick(below(FRONT_NEAR), side, expect_state=TURN_TO_FIND_WALL, expect_cmd=(0, 0, -0.5))


def test_turn_to_find_wall_b_clears_backtrack(make):
    c, d = around_wall(make, heading=0.0)
    d.tick(FAR, FAR, heading=-1.0)
    assert c.backtrack
    d.tick(0.3, FAR, heading=-0.9, expect_state=TURN_TO_FIND_WALL)
    d.tick(FAR, 0.9, heading=-0.8, expect_state=FIND_CORNER)
    assert not c.backtrack and c.prev_heading == -0.8


def test_first_call_initialises_prev_heading_and_state_start(make):
    c = make()
    d = Driver(c)
    d.tick(FAR, FAR, heading=1.25, t=2.0, expect_state=TURN_TO_FIND_WALL)
    assert c.prev_heading == 1.25 and c.state_start == 2.0 and not c.backtrack
    d.tick(FAR, FAR, heading=1.3, t=2.05)
    assert c.prev_heading == 1.25 and c.state_start == 2.0


def test_side_reading_zero_is_defined():
    for make_ in (SGBAReference, Njit):
        c = make_(P)
        c.step(0.5, 0.0, 0.0, 0.0)
        assert c.state == TURN_TO_ALIGN_TO_WALL
        assert c.wall_angle == pytest.approx(-(1.57 - math.pi / 2 + 0.1))


# -- reference vs njit, and mirroring, on long scripts ---------------------------------------------------

def random_script(seed, n, params=P, dt=0.05, initial_state=None):
    """Sensor readings as reflected random walks with jumps, and a heading that follows the reference's own
    yaw command (plus noise), so the script walks the controller through its states."""
    rng = np.random.default_rng(seed)
    ctl = SGBAReference(params, initial_state)
    front, side, psi = 1.5, 1.5, rng.uniform(-math.pi, math.pi)
    rows = []
    for k in range(n):
        h = wrap_heading(psi)
        rows.append((front, side, h, k * dt))
        _, _, yaw = ctl.step(front, side, h, k * dt)
        psi += yaw * dt + rng.normal(0, 0.01)
        front, side = (float(np.clip(v + rng.normal(0, 0.02), 0.05, 3.5)) for v in (front, side))
        if rng.random() < 0.02:
            front = jump(rng, params)
        if rng.random() < 0.02:
            side = jump(rng, params)
    return rows


def jump(rng, p):
    """A new reading: anywhere, or close to one of the table's thresholds."""
    if rng.random() < 0.3:
        return float(rng.uniform(0.05, 3.5))
    edges = (p.ref - 0.1, p.ref, p.ref + 0.1, p.ref + 0.2, p.ref + 0.3, p.ref / math.cos(0.78) + 0.2,
             p.ref + 0.5, 1.0, 2.0)
    return float(np.clip(edges[rng.integers(len(edges))] + rng.normal(0, 0.03), 0.05, 3.5))


def run_both(rows, params=P, initial_state=None):
    ref, fast = SGBAReference(params, initial_state), Njit(params, initial_state)
    states, cmds = [], []
    for k, (front, side, h, t) in enumerate(rows):
        a = ref.step(front, side, h, t)
        b = fast.step(front, side, h, t)
        assert a == b, f"tick {k}: reference {a} njit {b}"
        assert np.array_equal(ref.as_array(), fast.as_array()), f"tick {k}"
        states.append(ref.state)
        cmds.append(a)
    return np.array(states), np.array(cmds)


TABLE_EDGES = {(2, 3), (2, 7), (3, 4), (4, 7), (4, 6), (5, 2), (6, 2), (7, 5)}


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_njit_and_reference_agree_tick_for_tick(seed):
    params = [P, bare(ref=0.3, speed=0.3, rate=0.7, direction=1), bare(ref=0.6, speed=0.8)][seed]
    rows = random_script(seed, 6000, params)
    states, _ = run_both(rows, params)
    edges = set(zip(states[:-1].tolist(), states[1:].tolist())) - {(s, s) for s in range(8)}
    assert edges == TABLE_EDGES  # nothing outside the table, and the script reaches every transition


def test_njit_and_reference_agree_from_forward():
    rows = random_script(5, 400, initial_state=FORWARD)
    states, _ = run_both(rows, initial_state=FORWARD)
    assert states[0] == FORWARD and TURN_TO_FIND_WALL in states


def test_direction_plus_one_mirrors_minus_one():
    left = bare(direction=-1)
    right = bare(direction=1)
    rows = random_script(7, 6000, left)
    mirrored = [(f, s, -h, t) for f, s, h, t in rows]
    states_l, cmds_l = run_both(rows, left)
    states_r, cmds_r = run_both(mirrored, right)
    assert np.array_equal(states_l, states_r)
    assert np.array_equal(cmds_r, cmds_l * np.array([1.0, -1.0, -1.0]))
    assert set(states_l.tolist()) == {2, 3, 4, 5, 6, 7}


# -- parameters from the controller name -----------------------------------------------------------------

def test_parse_sgba_spec():
    assert parse_sgba_spec("sgba") == SGBAParams(0.4, 0.5, 0.5, -1, FORWARD)
    assert parse_sgba_spec("sgba:start=turnToFindWall") == P
    assert parse_sgba_spec("sgba:start=forward") == SGBAParams()
    assert parse_sgba_spec("sgba:ref=0.3,speed=0.3,direction=1") == SGBAParams(0.3, 0.3, 0.5, 1)
    assert parse_sgba_spec(" sgba: max=0.2 , rate=1 ,direction=-1") == SGBAParams(0.4, 0.2, 1.0, -1)
    p = SGBAParams(0.35, 0.45, 0.6, 1)
    assert parse_sgba_spec(p.spec()) == p
    assert isinstance(parse_sgba_spec("sgba:direction=1.0").direction, int)


@pytest.mark.parametrize("spec, reason", [
    ("sgba:speeed=0.3", "unknown parameter 'speeed'"),
    ("sgba:start=sideways", "start must be a state name"),
    ("sgba:start=0", "start must be a state name"),
    ("sgba:ref=abc", "ref must be a number, got 'abc'"),
    ("sgba:ref=", "ref must be a number"),
    ("sgba:ref=nan", "finite"),
    ("sgba:rate=inf", "finite"),
    ("sgba:direction=0", "direction must be -1"),
    ("sgba:direction=2", "direction must be -1"),
    ("sgba:direction=0.5", "direction must be -1"),
    ("sgba:ref=0", "ref must be a positive number"),
    ("sgba:speed=-0.1", "speed must be a positive number"),
    ("sgba:rate=0", "rate must be a positive number"),
    ("sgba:ref=0.3,ref=0.4", "given twice"),
    ("sgba:speed=0.3,max=0.4", "given twice"),
    ("sgba:ref", "expected key=value"),
    ("sgba:ref=0.3,", "expected key=value"),
    ("sgba:", "no parameters"),
    ("sgbax", "not an sgba controller"),
])
def test_parse_sgba_spec_refuses_with_the_reason(spec, reason):
    with pytest.raises(GebtError) as e:
        parse_sgba_spec(spec)
    assert reason in str(e.value)
    assert "\n" not in str(e.value)


def test_wrap_heading():
    assert wrap_heading(math.pi) == math.pi
    assert wrap_heading(-math.pi) == math.pi
    assert wrap_heading(3 * math.pi / 2) == pytest.approx(-math.pi / 2)
    assert wrap_heading(41 * math.pi + 0.1) == pytest.approx(-math.pi + 0.1)


def test_command_picks_the_side_ranger_and_wraps_the_heading():
    for direction, side in ((-1, "left"), (1, "right")):
        params = bare(direction=direction)
        ref, fast = SGBAReference(params), Njit(params)
        ranges = {"left": 0.5, "right": 3.0} if side == "left" else {"left": 3.0, "right": 0.5}
        a = ref.command(0.5, ranges["left"], ranges["right"], 0.25 + 4 * math.pi, 0.0)
        b = sgba_command(fast.st, fast.p, 0.5, ranges["left"], ranges["right"], 0.25 + 4 * math.pi, 0.0)
        assert a == b and ref.state == fast.state == TURN_TO_ALIGN_TO_WALL  # side 0.5 was read
        assert ref.prev_heading == pytest.approx(0.25) and fast.prev_heading == ref.prev_heading


def test_labels():
    assert SGBAParams().label() == "sgba"
    assert SGBAParams(ref=0.3, direction=1).label() == "sgba:ref=0.3,direction=1"
    assert P.label() == "sgba:start=turnToFindWall" and SGBAParams(start=FORWARD).label() == "sgba"
    with pytest.raises(GebtError, match="no state 8"):
        SGBAParams(start=8)
    assert parse_sgba_spec(SGBAParams(ref=0.3, direction=1).label()) == SGBAParams(ref=0.3, direction=1)
