"""The full SGBA for one drone (reference/sgba-wall-follower.md, "SGBA around it", as the published SGBA.c and
state_machine.c run it): every outer transition at its threshold, the side choice, loop detection and
reversal, inbound and the gradient histogram, the published rules (issue 23: the whole-dB attenuation through
a 13-sample median, arrival, heading 0 from an empty histogram, the loop check on the wanted heading at the
hit, rotate-to-goal's turn fixed on entry), in the Python reference and the njit form; and the two agreeing
tick by tick on long random input streams."""

import math

import numpy as np
import pytest

from gebt.errors import GebtError
from gebt.sgba import (
    FIND_CORNER, FORWARD_ALONG_WALL, NAV_FORWARD, NAV_ROTATE_TO_GOAL, NAV_STATE_NAMES, NAV_STATE_SIZE,
    NAV_WALL_FOLLOWING, NS_ARRIVED, NS_ATT, NS_BINS, NS_CANNOT, NS_DIRECTION, NS_FOLLOWER, NS_HAS_HIT,
    NS_HIT_WANTED, NS_HIT_X, NS_HIT_Y, NS_INBOUND, NS_LOOP, NS_MEDIAN, NS_STATE, NS_TURN, NS_WANTED,
    ROTATE_AROUND_WALL, TURN_TO_FIND_WALL, SGBANavigator, SGBANavParams, attenuation, bins_heading, heading_bin,
    median_of, sgba_nav_init, sgba_nav_step, update_bins, wrap_heading,
)

P = SGBANavParams()
P0 = SGBANavParams(outbound=0.0)  # wanted heading 0: exact bearings at the thresholds
FAR = 3.0
NEAR = 0.4 + 0.2  # front < ref + 0.2 meets a wall (0.6000000000000001 in floats)


def below(x):
    return math.nextafter(x, -math.inf)


def above(x):
    return math.nextafter(x, math.inf)


class Njit:
    """The njit form behind the reference's attribute names."""

    def __init__(self, params=P):
        self.params = params
        self.p = params.array()
        self.st = np.zeros(NAV_STATE_SIZE)
        sgba_nav_init(self.st, self.p)

    def step(self, *args):
        return sgba_nav_step(self.st, self.p, *args)

    def as_array(self):
        return self.st.copy()

    state = property(lambda self: int(self.st[NS_STATE]))
    direction = property(lambda self: int(self.st[NS_DIRECTION]))
    wanted = property(lambda self: self.st[NS_WANTED])
    loop = property(lambda self: bool(self.st[NS_LOOP]))
    cannot_go_to_goal = property(lambda self: bool(self.st[NS_CANNOT]))
    inbound = property(lambda self: bool(self.st[NS_INBOUND]))
    follower_state = property(lambda self: int(self.st[NS_FOLLOWER]))
    has_hit = property(lambda self: bool(self.st[NS_HAS_HIT]))
    hit = property(lambda self: (self.st[NS_HIT_X], self.st[NS_HIT_Y], self.st[NS_HIT_WANTED]))
    bins = property(lambda self: self.st[NS_BINS:NS_BINS + 8].tolist())
    turn = property(lambda self: self.st[NS_TURN])
    arrived = property(lambda self: bool(self.st[NS_ARRIVED]))
    filtered = property(lambda self: self.st[NS_ATT])
    median = property(lambda self: self.st[NS_MEDIAN:NS_MEDIAN + 13].tolist())


@pytest.fixture(params=["reference", "njit"])
def make(request):
    return SGBANavigator if request.param == "reference" else Njit


class Drive:
    """Ticks at 20 Hz with defaults for what a test does not set."""

    def __init__(self, ctl):
        self.ctl, self.k = ctl, 0

    def __call__(self, front=FAR, left=FAR, right=FAR, heading=0.0, x=1.0, y=1.0, rssi=-50.0, t=None,
                 state=None, cmd=None):
        t = self.k * 0.05 if t is None else t
        self.k += 1
        out = self.ctl.step(front, left, right, heading, x, y, rssi, t)
        if state is not None:
            assert NAV_STATE_NAMES[self.ctl.state] == NAV_STATE_NAMES[state]
        if cmd is not None:
            assert out == pytest.approx(cmd, abs=1e-12)
        return out


# -- ROTATE_TO_GOAL ------------------------------------------------------------------------------------------

def test_starts_rotating_toward_the_outbound_heading_the_short_way(make):
    c = make(P)
    assert c.state == NAV_ROTATE_TO_GOAL and c.wanted == pytest.approx(math.pi / 4) and c.direction == -1
    for heading, yaw in ((0.0, 0.5), (1.5, -0.5), (-3.0, -0.5), (-2.0, 0.5)):  # the short way crosses +-pi
        Drive(make(P))(heading=heading, state=NAV_ROTATE_TO_GOAL, cmd=(0, 0, yaw))


def test_rotate_to_goal_fixes_its_turn_direction_on_entry(make):
    """SGBA.c: wanted_angle_dir = wraptopi(current_heading - wanted_angle) on entering rotate-to-goal (the first
    tick, inbound, and leaving a wall), and the turn follows its sign until the goal is reached; the port
    had re-chosen the short way every tick."""
    c = make(P)
    d = Drive(c)
    d(heading=0.0, state=NAV_ROTATE_TO_GOAL, cmd=(0, 0, 0.5))  # pi/4 to the left: a left turn
    assert c.turn == pytest.approx(-math.pi / 4)
    d(heading=1.5, state=NAV_ROTATE_TO_GOAL, cmd=(0, 0, 0.5))  # past the goal: still left, the long way
    d(heading=-2.0, state=NAV_ROTATE_TO_GOAL, cmd=(0, 0, 0.5))
    d(heading=math.pi / 4 + 0.05, state=NAV_FORWARD)
    # leaving a wall: the turn is fixed from that tick's heading (wanted 0: from 0.7 a right turn)
    c, d = in_find_corner(make)
    d(front=2.5, left=0.9, heading=0.7, state=NAV_ROTATE_TO_GOAL, cmd=(0, 0, -0.5))
    assert c.turn == pytest.approx(0.7)
    d(heading=-0.5, state=NAV_ROTATE_TO_GOAL, cmd=(0, 0, -0.5))  # past it: still right


def test_rotate_to_goal_goes_forward_strictly_within_0_1_rad(make):
    for edge in (-0.1, 0.1):
        d = Drive(make(P0))
        d(heading=edge, state=NAV_ROTATE_TO_GOAL)
        d(heading=edge * below(1.0), state=NAV_FORWARD, cmd=(0.5, 0, 0))  # FORWARD's command this tick


def test_rotate_to_goal_meets_a_wall_and_follows_it_unable_to_go_to_goal(make):
    c = make(P0)
    d = Drive(c)
    d(front=NEAR, heading=1.0, state=NAV_ROTATE_TO_GOAL)
    # below ref + 0.2: wall-following, the follower's first tick (turnToFindWall, direction -1: yaw -rate)
    d(front=below(NEAR), heading=1.0, state=NAV_WALL_FOLLOWING, cmd=(0, 0, -0.5))
    assert c.cannot_go_to_goal and c.follower_state == TURN_TO_FIND_WALL and not c.has_hit
    # the later transition overrides: aligned and blocked is wall-following
    c = make(P0)
    Drive(c)(front=0.3, heading=0.0, state=NAV_WALL_FOLLOWING)


# -- FORWARD -------------------------------------------------------------------------------------------------

def forward(make, params=P0):
    c = make(params)
    d = Drive(c)
    d(heading=0.0, state=NAV_FORWARD)
    return c, d


def test_forward_nudges_away_from_near_side_walls(make):
    c, d = forward(make)
    d(left=0.4, right=0.4, cmd=(0.5, 0, 0))           # at ref: no nudge
    d(left=below(0.4), cmd=(0.5, -0.2, 0))
    d(right=below(0.4), cmd=(0.5, 0.2, 0))
    d(left=0.1, right=0.1, cmd=(0.5, 0.2, 0))          # both: the right one, checked later, wins
    assert c.state == NAV_FORWARD


@pytest.mark.parametrize("left, right, side", [
    (1.0, 1.5, -1),   # left nearer and within 2 m
    (1.5, 1.0, 1),    # right nearer and within 2 m
    (2.5, 3.0, 1),    # both beyond 2 m
    (1.0, 1.0, None),  # a tie: the side stays
    (2.0, 3.0, None),  # left nearer but not within 2 m, and not both beyond: the side stays
])
def test_forward_picks_the_wall_side_at_a_wall(make, left, right, side):
    for before in (-1, 1):
        c, d = forward(make, SGBANavParams(outbound=0.0, direction=before))
        d(front=NEAR, left=left, right=right, state=NAV_FORWARD)
        d(front=below(NEAR), left=left, right=right, heading=0.02, x=2.0, y=3.0, state=NAV_WALL_FOLLOWING)
        assert c.direction == (before if side is None else side)
        assert c.has_hit and c.hit == (2.0, 3.0, 0.0) and not c.cannot_go_to_goal  # the wanted heading, 0


# -- WALL_FOLLOWING ------------------------------------------------------------------------------------------

def at_wall(make, params=P0, heading=0.0):
    """Forward into a wall at (1, 1) with heading 0; direction -1 (left nearer)."""
    c, d = forward(make, params)
    d(front=0.3, left=1.0, right=1.5, heading=heading, state=NAV_WALL_FOLLOWING)
    assert c.direction == -1
    return c, d


def in_find_corner(make, params=P0, heading=0.0):
    c, d = at_wall(make, params, heading)
    d(front=2.5, left=0.9, heading=heading)  # the follower: turnToFindWall (b) -> findCorner
    assert c.follower_state == FIND_CORNER and c.state == NAV_WALL_FOLLOWING
    return c, d


def test_wall_following_leaves_toward_the_goal_only_inside_the_bearing_window(make):
    # direction -1: the goal bearing wrap(wanted - heading) must lie in (-1.5, 0); wanted is 0
    for heading, leaves in [(0.0, False), (1.5, False), (below(1.5), True), (0.7, True), (-0.5, False)]:
        c, d = in_find_corner(make)
        d(front=2.5, left=0.9, heading=heading)
        assert (c.state == NAV_ROTATE_TO_GOAL) == leaves, heading


def test_wall_following_leaves_only_with_front_beyond_ref_plus_0_4_and_in_corner_states(make):
    c, d = in_find_corner(make)
    d(front=0.8, left=0.9, heading=0.7, state=NAV_WALL_FOLLOWING)
    d(front=above(0.8), left=0.9, heading=0.7, state=NAV_ROTATE_TO_GOAL, cmd=(0, 0, -0.5))
    # rotateAroundWall too: findCorner with side <= ref goes there
    c, d = in_find_corner(make)
    d(front=2.5, left=0.4, heading=-0.5)
    assert c.follower_state == ROTATE_AROUND_WALL and c.state == NAV_WALL_FOLLOWING
    d(front=2.5, left=0.4, heading=0.7, state=NAV_ROTATE_TO_GOAL)
    # not from turnToFindWall (the follower's state on the first tick at the wall)
    c, d = at_wall(make)
    d(front=2.5, left=FAR, heading=0.7, state=NAV_WALL_FOLLOWING)


def test_cannot_go_to_goal_holds_until_the_follower_flies_along_the_wall(make):
    c = make(P0)
    d = Drive(c)
    d(front=0.3, heading=0.7, state=NAV_WALL_FOLLOWING)  # from ROTATE_TO_GOAL: cannot
    d(front=2.5, left=0.9, heading=0.7)
    assert c.follower_state == FIND_CORNER
    d(front=2.5, left=0.9, heading=0.7, state=NAV_WALL_FOLLOWING)  # would leave, but cannot
    # into forwardAlongWall: turnToFindWall (a) -> turnToAlignToWall -> forwardAlongWall
    c = make(P0)
    d = Drive(c)
    d(front=0.5, left=0.5, heading=0.0, state=NAV_WALL_FOLLOWING)  # the follower: -> turnToAlignToWall
    wall_angle = -(1.57 - math.atan2(0.5, 0.5) + 0.1)
    d(front=0.5, left=0.5, heading=wall_angle)
    assert c.follower_state == FORWARD_ALONG_WALL and c.cannot_go_to_goal
    d(front=FAR, left=0.45, heading=wall_angle)  # the tick after: cleared
    assert not c.cannot_go_to_goal


def test_a_loop_around_the_hit_point_reverses_the_side_at_the_next_wall(make):
    c, d = at_wall(make)  # hit at (1, 1), heading 0: a loop is being behind the hit point (bearing ~ pi)
    assert c.hit == (1.0, 1.0, 0.0)
    d(front=FAR, left=0.4, x=1.0, y=1.0)  # at the hit point itself: no bearing, no check
    assert not c.loop
    for angle, loop in [(0.0, False), (2.13, False), (2.15, True)]:
        c, d = at_wall(make)
        d(front=FAR, left=0.4, x=1.0 + math.cos(angle), y=1.0 + math.sin(angle))
        assert c.loop == loop, angle
    # leave the wall, go forward to the next wall: the side flips whatever the ranges say, the flag clears
    c, d = in_find_corner(make)
    d(front=FAR, left=0.9, x=-2.0, y=1.0, heading=0.7)
    assert c.loop and c.state == NAV_ROTATE_TO_GOAL
    d(heading=0.0, state=NAV_FORWARD)
    d(front=0.3, left=1.0, right=1.5, x=-3.0, state=NAV_WALL_FOLLOWING)
    assert c.direction == 1 and not c.loop and c.hit == (-3.0, 1.0, 0.0)


def test_the_loop_check_uses_the_wanted_heading_at_the_hit_point(make):
    """SGBA.c stores wanted_angle_hit = wanted_angle at the hit and tests
    fabs(wraptopi(wanted_angle_hit + 3.14 - loop_angle)) < 1.0; the port had used the drone's heading there.
    Hit with wanted heading 0 while flying at heading 0.9: a drone at bearing 2.2 from the hit point has
    looped (|3.14 - 2.2| < 1), one at bearing -2.0 has not (the heading's rule would say the reverse)."""
    for angle, loop in ((2.2, True), (-2.0, False)):
        c, d = forward(make)
        d(front=0.3, left=1.0, right=1.5, heading=0.9, state=NAV_WALL_FOLLOWING)
        assert c.hit == (1.0, 1.0, 0.0)
        d(front=FAR, left=0.4, heading=0.9, x=1.0 + math.cos(angle), y=1.0 + math.sin(angle))
        assert c.loop == loop, angle


def test_no_loop_check_before_the_first_hit(make):
    c = make(P0)
    d = Drive(c)
    d(front=0.3, heading=3.0, x=5.0, y=5.0, state=NAV_WALL_FOLLOWING)  # from ROTATE_TO_GOAL: no hit point
    d(front=FAR, heading=3.0, x=0.0, y=5.0)
    assert not c.loop and not c.has_hit


# -- inbound and the gradient --------------------------------------------------------------------------------

def test_inbound_at_half_time_turns_back_with_an_empty_histogram(make):
    params = SGBANavParams(half_time=10.0)
    c = make(params)
    d = Drive(c)
    d(front=0.3, left=1.0, right=1.5, heading=0.0, t=0.0, state=NAV_WALL_FOLLOWING)
    d(front=FAR, left=0.4, t=below(10.0), state=NAV_WALL_FOLLOWING)
    assert not c.inbound
    d(front=FAR, left=0.4, heading=0.0, t=10.0, state=NAV_ROTATE_TO_GOAL, cmd=(0, 0, -0.5))
    assert c.inbound and c.wanted == pytest.approx(-3 * math.pi / 4) and c.bins == [0.0] * 8


def _along_wall_inbound(make, rssi=-60.0):
    """Inbound (half time 1 s, wanted heading pi), flying along a wall at (0, 0) with the filter full of
    `rssi`'s attenuation; the sample point is (0, 0)."""
    c = make(SGBANavParams(outbound=0.0, half_time=1.0))
    d = Drive(c)
    d(rssi=rssi, t=0.0)
    d(rssi=rssi, t=1.0)  # inbound: wanted wrap(0 + pi) = pi, rotating
    assert c.wanted == pytest.approx(math.pi) and c.inbound
    d(front=0.5, left=0.5, x=0.0, y=0.0, rssi=rssi, t=1.05, state=NAV_WALL_FOLLOWING)  # -> turnToAlignToWall
    wall_angle = -(1.57 - math.atan2(0.5, 0.5) + 0.1)
    d(front=FAR, left=0.45, heading=wall_angle, x=0.0, y=0.0, rssi=rssi, t=1.1)
    assert c.follower_state == FORWARD_ALONG_WALL
    d(front=FAR, left=0.45, heading=0.1, x=0.0, y=0.0, rssi=rssi, t=1.15)  # the first tick along: the sample point
    return c, d


def test_inbound_gradient_samples_every_metre_flying_along_a_wall(make):
    c, d = _along_wall_inbound(make)
    for _ in range(7):  # 1.0 m along, attenuation 58 now: 7 of the 13 filtered samples, the median is 58
        d(front=FAR, left=0.45, heading=0.1, x=1.0, y=0.0, rssi=-58.0)  # 1.0 m: not farther than 1.0
    assert c.filtered == 58.0 and c.bins == [0.0] * 8 and c.wanted == pytest.approx(math.pi)
    # beyond 1.0 m, attenuation 60 -> 58 fell: the heading's bin (0) gains, the wanted heading is its centre
    d(front=FAR, left=0.45, heading=0.1, x=above(1.0), y=0.0, rssi=-58.0)
    assert c.bins == [1.0] + [0.0] * 7 and c.wanted == 0.0
    # at that point the attenuation rises to 61; the next metre heads north-west (bin 3): bin 3 stays at 0,
    # bin 7 gains
    for _ in range(7):
        d(front=FAR, left=0.45, heading=2.4, x=above(1.0), y=0.0, rssi=-61.0)
    d(front=FAR, left=0.45, heading=2.4, x=1.0, y=1.5, rssi=-61.0)
    assert c.bins == [1.0, 0, 0, 0, 0, 0, 0, 1.0] and c.wanted == pytest.approx(-math.pi / 8)
    # out of forwardAlongWall (into rotateInCorner): no samples however far it goes
    d(front=0.3, left=0.45, heading=2.4, x=1.0, y=1.5, rssi=-61.0)
    assert c.follower_state != FORWARD_ALONG_WALL
    d(front=0.3, left=0.45, heading=2.4, x=5.0, y=5.0, rssi=-50.0)
    assert c.bins == [1.0, 0, 0, 0, 0, 0, 0, 1.0]


def test_the_gradient_reads_the_whole_db_attenuation_through_a_13_sample_median(make):
    """state_machine.c feeds SGBA `(uint8_t)update_median_filter_f(&medFilt_3, (float)rssi_beacon)`: the
    radio's uint8 attenuation, every control loop, through a 13-sample median; one noisy sample moves nothing,
    and the gradient's diff is between two filtered whole-dB values."""
    assert [attenuation(r) for r in (-57.5, -58.5, -58.4, -58.6, 3.0, -300.0)] == [58, 58, 58, 59, 0, 255]
    assert median_of([3, 1, 2]) == 2 and median_of([5] * 6 + [1] * 7) == 1
    c, d = _along_wall_inbound(make, rssi=-60.2)
    assert c.filtered == 60.0 and c.median == [60.0] * 13  # the first tick filled the filter
    d(front=FAR, left=0.45, heading=0.1, x=0.5, y=0.0, rssi=-30.0)  # one outlier: the median stays
    assert c.filtered == 60.0
    for _ in range(5):
        d(front=FAR, left=0.45, heading=0.1, x=0.5, y=0.0, rssi=-58.7)  # 59 after rounding
    assert c.filtered == 60.0  # 6 of 13 below 60: not yet
    d(front=FAR, left=0.45, heading=0.1, x=0.5, y=0.0, rssi=-58.7)
    assert c.filtered == 59.0
    # the sample beyond 1 m: raw -70 this tick, but the filtered 59 against the sample point's 60: toward
    d(front=FAR, left=0.45, heading=0.1, x=above(1.0), y=0.0, rssi=-70.0)
    assert c.filtered == 59.0 and c.bins == [1.0] + [0.0] * 7


def test_an_empty_histogram_wants_heading_0(make):
    """fillHeadingArray returns wanted_angle_return = 0 when every bin is 0 (count 0); the port had kept the
    last wanted heading. A sample with no change of attenuation on a fresh histogram gives 0."""
    c, d = _along_wall_inbound(make)
    assert c.wanted == pytest.approx(math.pi) and c.bins == [0.0] * 8
    d(front=FAR, left=0.45, heading=0.1, x=above(1.0), y=0.0, rssi=-60.0)  # diff 0: no bin moves
    assert c.bins == [0.0] * 8 and c.wanted == 0.0


def test_inbound_with_the_filtered_attenuation_below_41_it_arrives_and_holds_its_position(make):
    """state_machine.c: keep_flying = 0 (land) when !outbound and rssi_beacon_filtered < 41; here the drone
    holds its position: zero command from then on, whatever it reads."""
    c = make(SGBANavParams(half_time=1.0))
    d = Drive(c)
    for k in range(20):  # outbound, next to the beacon: no arrival
        d(rssi=-39.0, t=k * 0.04)
    assert not c.arrived and c.filtered == 39.0
    c = make(SGBANavParams(half_time=1.0))
    d = Drive(c)
    d(rssi=-45.0, t=0.0)
    d(rssi=-45.0, t=1.0, state=NAV_ROTATE_TO_GOAL, cmd=(0, 0, -0.5))  # inbound, 45 dB: on it goes
    for _ in range(6):
        d(rssi=-41.0, t=1.05)  # 41 is not below 41
    for _ in range(6):
        d(rssi=-40.0, t=1.05)
    assert c.filtered == 41.0 and not c.arrived
    out = d(rssi=-40.0, t=1.1)
    assert c.filtered == 40.0 and c.arrived and out == (0.0, 0.0, 0.0)
    assert d(front=0.1, left=0.1, rssi=-80.0, heading=2.0, t=5.0) == (0.0, 0.0, 0.0)  # held for good
    assert c.arrived and c.state == NAV_ROTATE_TO_GOAL
    # arrive=0: never (the port's behaviour before the rule)
    c = make(SGBANavParams(half_time=1.0, arrive=0.0))
    d = Drive(c)
    for k in range(30):
        d(rssi=-20.0, t=1.0 + k * 0.05)
    assert not c.arrived


def test_outbound_takes_no_gradient_samples(make):
    c = make(P0)
    d = Drive(c)
    d(front=0.5, left=0.5, state=NAV_WALL_FOLLOWING)
    d(front=FAR, left=0.45, heading=-(1.57 - math.atan2(0.5, 0.5) + 0.1))
    assert c.follower_state == FORWARD_ALONG_WALL
    for k in range(1, 6):
        d(front=FAR, left=0.45, heading=0.0, x=1.0 + 2.0 * k, rssi=-50.0 - k)
    assert c.bins == [0.0] * 8 and not c.inbound


def test_a_wall_met_from_forward_empties_the_histogram(make):
    c = make(P0)
    if isinstance(c, Njit):
        c.st[NS_BINS + 2] = 3.0
        c.st[NS_STATE] = NAV_FORWARD
    else:
        c.bins[2] = 3.0
        c.state = NAV_FORWARD
    d = Drive(c)
    d(front=0.3, left=1.0, right=1.5, state=NAV_WALL_FOLLOWING)
    assert c.bins == [0.0] * 8


def test_heading_bins():
    assert heading_bin(0.0) == 0 and heading_bin(math.pi / 8 - 1e-9) == 0 and heading_bin(math.pi / 8) == 1
    assert heading_bin(-math.pi / 8) == 0 and heading_bin(-math.pi / 8 - 1e-9) == 7
    assert heading_bin(math.pi) == 4 and heading_bin(above(-math.pi)) == 4
    assert heading_bin(-3 * math.pi / 4) == 5 and heading_bin(math.pi / 2) == 2


def test_update_bins_floor_and_cap():
    b = [0.0] * 8
    update_bins(b, 0.0, 0.5, 5)
    assert b == [1.0, 0, 0, 0, 0, 0, 0, 0]
    update_bins(b, math.pi, 3.0, 5)  # bin 4 up, bin 0 down
    assert b == [0.0, 0, 0, 0, 1.0, 0, 0, 0]
    update_bins(b, math.pi, -1.0, 5)  # bin 4 down, bin 0 up
    assert b == [1.0, 0, 0, 0, 0, 0, 0, 0]
    update_bins(b, 0.0, 0.0, 5)  # no change in attenuation: nothing
    assert b == [1.0, 0, 0, 0, 0, 0, 0, 0]
    b = [5.0, 2.0, 0, 0, 0, 0, 0, 0]
    update_bins(b, 0.0, 1.0, 5)  # bin 0 would be 6 > 5: every positive bin loses 1
    assert b == [5.0, 1.0, 0, 0, 0, 0, 0, 0]
    b = [4.0, 0, 0, 0, 0, 0, 0, 0]
    update_bins(b, 0.0, 1.0, 5)  # 5 is not above the cap
    assert b == [5.0, 0, 0, 0, 0, 0, 0, 0]


def test_bins_heading_is_the_weighted_circular_mean():
    assert bins_heading([0.0] * 8) == 0.0
    assert bins_heading([0, 0, 3.0, 0, 0, 0, 0, 0]) == pytest.approx(math.pi / 2)
    assert bins_heading([1.0, 1.0, 0, 0, 0, 0, 0, 0]) == pytest.approx(math.pi / 8)
    assert bins_heading([0, 0, 0, 0, 1.0, 1.0, 0, 0]) == pytest.approx(-7 * math.pi / 8)


# -- reference vs njit on long random streams ------------------------------------------------------------------

OUTER_EDGES = {(NAV_ROTATE_TO_GOAL, NAV_FORWARD), (NAV_ROTATE_TO_GOAL, NAV_WALL_FOLLOWING),
               (NAV_FORWARD, NAV_WALL_FOLLOWING), (NAV_WALL_FOLLOWING, NAV_ROTATE_TO_GOAL),
               (NAV_FORWARD, NAV_ROTATE_TO_GOAL)}  # the last only at half time, turning inbound


def random_stream(seed, n, params, dt=0.05):
    """Ranges as reflected random walks with jumps near the thresholds, a pose integrated from the
    reference's own command (plus noise), a noisy RSSI falling 1.5 dB a metre from the origin (steep enough
    that the filtered whole-dB attenuation changes between gradient samples)."""
    rng = np.random.default_rng(seed)
    ctl = SGBANavigator(params)
    f, l, r = 1.5, 1.5, 1.5
    x, y, psi = 0.0, 0.0, rng.uniform(-math.pi, math.pi)
    edges = (0.3, 0.4, 0.5, 0.6, 0.7, 0.8, 0.9, 1.0, 2.0)
    rows = []
    for k in range(n):
        t = k * dt
        h = wrap_heading(psi)
        rssi = -40.0 - 1.5 * math.hypot(x, y) + rng.normal(0, 2)
        row = (f, l, r, h, x, y, rssi, t)
        rows.append(row)
        vx, vy, yaw = ctl.step(*row)
        psi += yaw * dt + rng.normal(0, 0.01)
        x += (math.cos(psi) * vx - math.sin(psi) * vy) * dt
        y += (math.sin(psi) * vx + math.cos(psi) * vy) * dt
        f, l, r = (float(np.clip(v + rng.normal(0, 0.03), 0.05, 3.5)) for v in (f, l, r))
        for which in range(3):
            if rng.random() < 0.015:
                v = float(rng.uniform(0.05, 3.5)) if rng.random() < 0.3 else edges[rng.integers(len(edges))]
                f, l, r = [(v if i == which else old) for i, old in enumerate((f, l, r))]
    return rows


@pytest.mark.parametrize("seed", [0, 1, 2, 3])
def test_njit_and_reference_agree_tick_for_tick(seed):
    params = [SGBANavParams(half_time=300.0), SGBANavParams(half_time=200.0, direction=1),
              SGBANavParams(ref=0.3, speed=0.4, outbound=-1.0, half_time=250.0, sample=0.5),
              SGBANavParams(half_time=200.0, arrive=58.0)][seed]  # the last arrives before the stream ends
    rows = random_stream(seed, 12000, params)
    ref, fast = SGBANavigator(params), Njit(params)
    assert np.array_equal(ref.as_array(), fast.as_array())
    states, loops, samples, sides = [], 0, 0, set()
    for k, row in enumerate(rows):
        bins_before = list(ref.bins)
        a, b = ref.step(*row), fast.step(*row)
        assert a == b, f"tick {k}: reference {a} njit {b}"
        assert np.array_equal(ref.as_array(), fast.as_array()), f"tick {k}"
        states.append(ref.state)
        loops += ref.loop
        samples += ref.bins != bins_before
        sides.add(ref.direction)
    edges = set(zip(states[:-1], states[1:])) - {(s, s) for s in range(3)}
    assert OUTER_EDGES - {(NAV_FORWARD, NAV_ROTATE_TO_GOAL)} <= edges <= OUTER_EDGES  # all, nothing else
    assert loops > 0 and samples > 0 and sides == {-1, 1} and ref.inbound
    assert ref.arrived == (seed in (0, 3)) and len(set(ref.median)) > 1  # 0 comes back near the origin


def test_params_are_checked():
    for kw, reason in [({"nudge": 0.0}, "nudge must be a positive number"),
                       ({"half_time": -1.0}, "half_time"), ({"sample": float("nan")}, "sample"),
                       ({"outbound": 4.0}, "outbound must be a heading"), ({"cap": 0}, "cap"),
                       ({"cap": 2.5}, "cap"), ({"direction": 0}, "direction must be -1"),
                       ({"speed": 2.0}, "at most 1.0")]:
        with pytest.raises(GebtError, match=reason):
            SGBANavParams(**kw)


# -- closed loop, in the kernel -------------------------------------------------------------------------------

def test_the_full_sgba_leaves_the_start_room_outbound():
    from gebt.sim.simulation import simulate

    res = simulate(["sgba"], [0, 1, 2], task="navigation", duration=150.0, crash="block")  # 75 s out, 75 s back
    assert np.all(res.rooms_visited >= 2) and np.all(res.furthest_distance > 6.0), res
