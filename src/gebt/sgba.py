"""SGBA's wall-follower, the literature controller `sgba` (SPEC 9, reference/sgba-wall-follower.md), and
the full SGBA around it for the navigation task (`SGBANavigator` / `sgba_nav_step`, at the end of this
module; docs/navigation.md).

It owns the state machine and its parameters in two equivalent forms:
- `SGBAReference`: a plain-Python object, written to read like the reference page, that the fast form is
  tested against state for state;
- `sgba_step` / `sgba_command`: njit functions over a small float64 state array and a params array, usable
  inside numba kernels (one state row per episode; an all-zero row is a fresh controller).

Each tick takes (front, side, heading, t) and returns the body-frame command (vx, vy, yaw_rate). `side` is
the LEFT ranger for direction -1 (wall on the left, the default and the thesis's side) and the RIGHT one for
direction +1 (`command` / `sgba_command` pick it from front, left, right); lateral and yaw commands carry the
factor `direction`. `heading` must lie in (-pi, pi], as the Crazyflie's estimator reports it (`command` /
`sgba_command` wrap it there). `t` is the episode time in s.

Tick order: first the transitions of the state in force at the start of the tick are checked in the table's
order, each one that holds applying its assignments and entering its target (so a later one overrides an
earlier one); then the commands of the state now in force are output. Only one state's transitions are
checked per tick.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numba
import numpy as np

from .sim import numba_cache
from .errors import GebtError

# State codes, as numbered on the reference page.
FORWARD = 0
HOVER = 1
TURN_TO_FIND_WALL = 2
TURN_TO_ALIGN_TO_WALL = 3
FORWARD_ALONG_WALL = 4
ROTATE_AROUND_WALL = 5
ROTATE_IN_CORNER = 6
FIND_CORNER = 7
STATE_NAMES = (
    "forward", "hover", "turnToFindWall", "turnToAlignToWall",
    "forwardAlongWall", "rotateAroundWall", "rotateInCorner", "findCorner",
)
# `sgba` flies forward to a wall first, as the follower does inside SGBA (whose outer FORWARD state brings the
# drone to a wall before it starts the follower); the bare follower is `sgba:start=turnToFindWall`
INITIAL_STATE = FORWARD

# atan(front / side) is taken as atan2(front, side): the same for positive ranges, and defined (pi/2, what a
# float division to infinity gives) when the side ranger reads 0.
# The page's constants, kept as written (0.78 and 1.57, not pi/4 and pi/2).
_DIAGONAL = 0.78
_QUARTER = 1.57
_HOVER_TIME = 1.0  # s: turnToAlignToWall hovers while time in state < this

# Layout of the per-episode state array used by the njit form.
S_STATE = 0        # current state code
S_START = 1        # time the current state was entered
S_PREV_HEADING = 2
S_WALL_ANGLE = 3
S_BACKTRACK = 4    # 0.0 or 1.0
S_STARTED = 5      # 0.0 until the first call has set the initial state, prevHeading, backtrack, start time
STATE_SIZE = 6

# Layout of the params array.
P_REF = 0
P_MAX = 1
P_RATE = 2
P_DIRECTION = 3
P_INITIAL = 4      # the state the first call starts in
PARAMS_SIZE = 5


# -- parameters ------------------------------------------------------------------------------------------

@dataclass(frozen=True)
class SGBAParams:
    """ref: distance kept from the wall (m); speed: max forward speed (m/s); rate: max turn rate (rad/s);
    direction: -1 follows the wall on the left, +1 on the right; start: the state of the first tick
    (`forward`, the default, first flies straight to a wall as SGBA does; `turnToFindWall` is the bare
    follower, which turns on the spot until a wall is within 0.76 m)."""

    ref: float = 0.4
    speed: float = 0.5
    rate: float = 0.5
    direction: int = -1
    start: int = INITIAL_STATE

    def __post_init__(self):
        for key in ("ref", "speed", "rate"):
            value = getattr(self, key)
            if not (isinstance(value, (int, float)) and math.isfinite(value) and value > 0):
                raise GebtError(f"sgba: {key} must be a positive number, got {value!r}")
        # beyond the drone model's limits (SPEC 2) a command would be clipped: say so instead
        if self.speed > 1.0:
            raise GebtError(f"sgba: speed must be at most 1.0 m/s (the drone's limit), got {self.speed!r}")
        if self.rate > 3.0:
            raise GebtError(f"sgba: rate must be at most 3.0 rad/s (the drone's limit), got {self.rate!r}")
        if self.direction not in (-1, 1):
            raise GebtError(f"sgba: direction must be -1 (wall on the left) or 1 (wall on the right), "
                            f"got {self.direction!r}")
        _check_state(self.start)

    def array(self, initial_state: int | None = None) -> np.ndarray:
        """The params array `sgba_step` reads (starting in `initial_state`, default `start`)."""
        initial_state = self.start if initial_state is None else _check_state(initial_state)
        p = np.empty(PARAMS_SIZE)
        p[P_REF], p[P_MAX], p[P_RATE], p[P_DIRECTION] = self.ref, self.speed, self.rate, self.direction
        p[P_INITIAL] = initial_state
        return p

    def label(self) -> str:
        """`sgba`, followed by the parameters that differ from the defaults."""
        default = SGBAParams()
        changed = [f"{k}={getattr(self, k):g}" for k in ("ref", "speed", "rate", "direction")
                   if getattr(self, k) != getattr(default, k)]
        if self.start != default.start:
            changed.append(f"start={STATE_NAMES[self.start]}")
        return "sgba" + (":" + ",".join(changed) if changed else "")

    def spec(self) -> str:
        """The controller name that gives these parameters back through `parse_sgba_spec`."""
        return (f"sgba:ref={self.ref:g},speed={self.speed:g},rate={self.rate:g},"
                f"direction={self.direction:d},start={STATE_NAMES[self.start]}")


def _check_state(state) -> int:
    if isinstance(state, bool) or not isinstance(state, (int, np.integer)) or not 0 <= state < len(STATE_NAMES):
        raise GebtError(f"sgba: no state {state!r} (states 0..{len(STATE_NAMES) - 1})")
    return int(state)


_KEYS = {"ref": "ref", "speed": "speed", "max": "speed", "rate": "rate", "direction": "direction",
         "start": "start"}


def parse_sgba_spec(spec: str) -> SGBAParams:
    """Parse `sgba` or `sgba:key=value,...` (keys ref, speed (alias max), rate, direction, start)."""
    name, sep, rest = spec.strip().partition(":")
    if name.strip() != "sgba":
        raise GebtError(f"not an sgba controller: {spec!r}")
    if sep and not rest.strip():
        raise GebtError(f"sgba: no parameters after ':' in {spec!r} (write `sgba` or `sgba:ref=0.3,...`)")
    options: dict[str, str] = {}
    for item in rest.split(",") if sep else ():
        key, eq, text = (part.strip() for part in item.partition("="))
        if not eq or not key:
            raise GebtError(f"sgba: expected key=value, got {item.strip()!r} in {spec!r}")
        if key in options:
            raise GebtError(f"sgba: parameter {key!r} given twice in {spec!r}")
        options[key] = text
    return sgba_params(options)


def _option_number(prefix: str, key: str, text: str) -> float:
    """A controller option's value as a finite number (`prefix` names the controller in the error)."""
    try:
        value = float(text)
    except ValueError:
        raise GebtError(f"{prefix}: {key} must be a number, got {text!r}") from None
    if not math.isfinite(value):
        raise GebtError(f"{prefix}: {key} must be a finite number, got {text!r}")
    return value


def sgba_params(options: dict) -> SGBAParams:
    """SGBAParams from {key: text} options (as gebt.controllers splits a controller name)."""
    values: dict[str, float] = {}
    for key, text in options.items():
        if key not in _KEYS:
            raise GebtError(f"sgba: unknown parameter {key!r} (known: ref, speed (or max), rate, direction, "
                            f"start)")
        field = _KEYS[key]
        if field in values:
            raise GebtError(f"sgba: parameter {field!r} given twice (max is another name for speed)")
        if field == "start":
            if text not in STATE_NAMES:
                raise GebtError(f"sgba: start must be a state name ({', '.join(STATE_NAMES)}), got {text!r}")
            values["start"] = STATE_NAMES.index(text)
            continue
        values[field] = _option_number("sgba", key, text)
    if "direction" in values:
        d = values["direction"]
        if d not in (-1.0, 1.0):
            raise GebtError(f"sgba: direction must be -1 (wall on the left) or 1 (wall on the right), "
                            f"got {d:g}")
        values["direction"] = int(d)
    return SGBAParams(**values)


# -- helpers shared by both forms ------------------------------------------------------------------------

def wrap_heading(a: float) -> float:
    """Any angle into (-pi, pi] (a full modulo, for the drone's unbounded heading)."""
    w = a - 2.0 * math.pi * math.floor((a + math.pi) / (2.0 * math.pi))
    if w > math.pi:
        w -= 2.0 * math.pi
    elif w <= -math.pi:
        w += 2.0 * math.pi
    return w


def _wrap_once(a: float) -> float:
    """The page's wrap: add or subtract 2 pi once to bring a into (-pi, pi]."""
    if a > math.pi:
        return a - 2.0 * math.pi
    if a <= -math.pi:
        return a + 2.0 * math.pi
    return a


def _close_to(a: float, b: float, margin: float) -> bool:
    return b - margin < a < b + margin


_wrap_once_nb = numba.njit(cache=True)(_wrap_once)
_close_to_nb = numba.njit(cache=True)(_close_to)
wrap_heading_nb = numba.njit(cache=True)(wrap_heading)


# -- the pure-Python reference ---------------------------------------------------------------------------

class SGBAReference:
    """The wall-follower state machine, one method per state's transitions and commands."""

    def __init__(self, params: SGBAParams | None = None, initial_state: int | None = None):
        self.params = params or SGBAParams()
        self.state = self.params.start if initial_state is None else _check_state(initial_state)
        self.state_start = 0.0
        self.prev_heading = 0.0
        self.wall_angle = 0.0
        self.backtrack = False
        self.started = False

    @property
    def state_name(self) -> str:
        return STATE_NAMES[self.state]

    def command(self, front: float, left: float, right: float, heading: float, t: float):
        """A tick from the three rangers and any heading: the side ranger and (-pi, pi] as `step` wants."""
        side = left if self.params.direction < 0 else right
        if not -math.pi < heading <= math.pi:
            heading = wrap_heading(heading)
        return self.step(front, side, heading, t)

    def as_array(self) -> np.ndarray:
        """The state in the njit form's layout (S_STATE, S_START, ...), for comparing the two."""
        st = np.empty(STATE_SIZE)
        st[S_STATE], st[S_START] = self.state, self.state_start
        st[S_PREV_HEADING], st[S_WALL_ANGLE] = self.prev_heading, self.wall_angle
        st[S_BACKTRACK], st[S_STARTED] = float(self.backtrack), float(self.started)
        return st

    def _enter(self, state: int, t: float) -> None:
        self.state = state
        self.state_start = t

    def step(self, front: float, side: float, heading: float, t: float) -> tuple[float, float, float]:
        if not self.started:
            self.prev_heading = heading
            self.backtrack = False
            self.state_start = t
            self.started = True
        transitions = getattr(self, f"_leave_{self.state}")
        transitions(front, side, heading, t)
        commands = getattr(self, f"_command_{self.state}")
        return commands(front, side, heading, t)

    # Transitions, checked in the table's order; each that holds applies its assignments and enters its
    # target, so a later one overrides an earlier one.
    def _leave_0(self, front, side, heading, t):  # forward
        if front < self.params.ref + 0.2:
            self._enter(TURN_TO_FIND_WALL, t)

    def _leave_1(self, front, side, heading, t):  # hover
        pass

    def _leave_2(self, front, side, heading, t):  # turnToFindWall
        p = self.params
        near = p.ref / math.cos(_DIAGONAL) + 0.2
        if side < near and front < near:
            self.prev_heading = heading
            self.wall_angle = p.direction * (_QUARTER - math.atan2(front, side) + 0.1)
            self._enter(TURN_TO_ALIGN_TO_WALL, t)
        if side < 1.0 and front > 2.0:
            self.backtrack = False
            self.prev_heading = heading
            self._enter(FIND_CORNER, t)

    def _leave_3(self, front, side, heading, t):  # turnToAlignToWall
        if _close_to(_wrap_once(heading - self.prev_heading), self.wall_angle, 0.1):
            self._enter(FORWARD_ALONG_WALL, t)

    def _leave_4(self, front, side, heading, t):  # forwardAlongWall
        p = self.params
        if side > p.ref + 0.3:
            self._enter(FIND_CORNER, t)
        if front < p.ref + 0.2:
            self.prev_heading = heading
            self._enter(ROTATE_IN_CORNER, t)

    def _leave_5(self, front, side, heading, t):  # rotateAroundWall
        if front < self.params.ref + 0.2:
            self._enter(TURN_TO_FIND_WALL, t)

    def _leave_6(self, front, side, heading, t):  # rotateInCorner
        if _close_to(abs(_wrap_once(heading - self.prev_heading)), 0.8, 0.1):
            self._enter(TURN_TO_FIND_WALL, t)

    def _leave_7(self, front, side, heading, t):  # findCorner
        if side <= self.params.ref:
            self._enter(ROTATE_AROUND_WALL, t)

    # Commands of each state: (vx, vy, yaw_rate); whatever is not set is 0.
    def _command_0(self, front, side, heading, t):
        return self.params.speed, 0.0, 0.0

    def _command_1(self, front, side, heading, t):
        return 0.0, 0.0, 0.0

    def _command_2(self, front, side, heading, t):
        return 0.0, 0.0, self.params.direction * self.params.rate

    def _command_3(self, front, side, heading, t):
        if t - self.state_start < _HOVER_TIME:
            return 0.0, 0.0, 0.0
        return 0.0, 0.0, self.params.direction * self.params.rate

    def _command_4(self, front, side, heading, t):
        p = self.params
        if abs(side - p.ref) < 0.1:
            vy = 0.0
        elif side > p.ref:
            vy = p.direction * (-p.speed / 2)  # toward the wall
        else:
            vy = p.direction * (p.speed / 2)
        return p.speed, vy, 0.0

    def _command_5(self, front, side, heading, t):
        p = self.params
        if side > p.ref + 0.5:  # wall lost: sweep one way by 0.8 rad, then back
            if _wrap_once(abs(heading - self.prev_heading)) > 0.8:
                self.backtrack = True
            yaw = p.direction * (-p.rate) if self.backtrack else p.direction * p.rate
            return 0.0, 0.0, yaw
        self.prev_heading = heading
        self.backtrack = False
        if side > p.ref + 0.1:
            vy = p.direction * (-p.speed / 3)
        elif side < p.ref - 0.1:
            vy = p.direction * (p.speed / 3)
        else:
            vy = 0.0
        return p.speed, vy, p.direction * (-p.speed / p.ref)

    def _command_6(self, front, side, heading, t):
        return 0.0, 0.0, self.params.direction * self.params.rate

    def _command_7(self, front, side, heading, t):
        p = self.params
        if side > p.ref + 0.3:
            return 0.0, 0.0, p.direction * (-p.rate)  # turn toward the lost wall
        vy = p.direction * (-p.speed / 3) if side > p.ref else p.direction * (p.speed / 3)
        return 0.0, vy, 0.0


# -- the njit form ---------------------------------------------------------------------------------------

@numba.njit(cache=True)
def _enter(st, state, t):
    st[S_STATE] = state
    st[S_START] = t


@numba.njit(cache=True)
def _transitions(st, p, front, side, heading, t):
    state = int(st[S_STATE])
    ref = p[P_REF]
    if state == FORWARD:
        if front < ref + 0.2:
            _enter(st, TURN_TO_FIND_WALL, t)
    elif state == TURN_TO_FIND_WALL:
        near = ref / math.cos(_DIAGONAL) + 0.2
        if side < near and front < near:
            st[S_PREV_HEADING] = heading
            st[S_WALL_ANGLE] = p[P_DIRECTION] * (_QUARTER - math.atan2(front, side) + 0.1)
            _enter(st, TURN_TO_ALIGN_TO_WALL, t)
        if side < 1.0 and front > 2.0:
            st[S_BACKTRACK] = 0.0
            st[S_PREV_HEADING] = heading
            _enter(st, FIND_CORNER, t)
    elif state == TURN_TO_ALIGN_TO_WALL:
        if _close_to_nb(_wrap_once_nb(heading - st[S_PREV_HEADING]), st[S_WALL_ANGLE], 0.1):
            _enter(st, FORWARD_ALONG_WALL, t)
    elif state == FORWARD_ALONG_WALL:
        if side > ref + 0.3:
            _enter(st, FIND_CORNER, t)
        if front < ref + 0.2:
            st[S_PREV_HEADING] = heading
            _enter(st, ROTATE_IN_CORNER, t)
    elif state == ROTATE_AROUND_WALL:
        if front < ref + 0.2:
            _enter(st, TURN_TO_FIND_WALL, t)
    elif state == ROTATE_IN_CORNER:
        if _close_to_nb(abs(_wrap_once_nb(heading - st[S_PREV_HEADING])), 0.8, 0.1):
            _enter(st, TURN_TO_FIND_WALL, t)
    elif state == FIND_CORNER:
        if side <= ref:
            _enter(st, ROTATE_AROUND_WALL, t)


@numba.njit(cache=True)
def sgba_step(st, p, front, side, heading, t):
    """One control tick on state row `st` with params `p`; returns (vx, vy, yaw_rate)."""
    if st[S_STARTED] == 0.0:
        st[S_STATE] = p[P_INITIAL]
        st[S_PREV_HEADING] = heading
        st[S_BACKTRACK] = 0.0
        st[S_START] = t
        st[S_STARTED] = 1.0
    _transitions(st, p, front, side, heading, t)

    state = int(st[S_STATE])
    ref, vmax, rate, d = p[P_REF], p[P_MAX], p[P_RATE], p[P_DIRECTION]
    vx = 0.0
    vy = 0.0
    yaw = 0.0
    if state == FORWARD:
        vx = vmax
    elif state == TURN_TO_FIND_WALL or state == ROTATE_IN_CORNER:
        yaw = d * rate
    elif state == TURN_TO_ALIGN_TO_WALL:
        if not t - st[S_START] < _HOVER_TIME:
            yaw = d * rate
    elif state == FORWARD_ALONG_WALL:
        vx = vmax
        if not abs(side - ref) < 0.1:
            vy = d * (-vmax / 2) if side > ref else d * (vmax / 2)
    elif state == ROTATE_AROUND_WALL:
        if side > ref + 0.5:
            if _wrap_once_nb(abs(heading - st[S_PREV_HEADING])) > 0.8:
                st[S_BACKTRACK] = 1.0
            yaw = d * (-rate) if st[S_BACKTRACK] != 0.0 else d * rate
        else:
            st[S_PREV_HEADING] = heading
            st[S_BACKTRACK] = 0.0
            vx = vmax
            yaw = d * (-vmax / ref)
            if side > ref + 0.1:
                vy = d * (-vmax / 3)
            elif side < ref - 0.1:
                vy = d * (vmax / 3)
    elif state == FIND_CORNER:
        if side > ref + 0.3:
            yaw = d * (-rate)
        else:
            vy = d * (-vmax / 3) if side > ref else d * (vmax / 3)
    return vx, vy, yaw


@numba.njit(cache=True)
def sgba_command(st, p, front, left, right, heading, t):
    """`sgba_step` from the three rangers and any heading (the kernels' entry point)."""
    side = left if p[P_DIRECTION] < 0.0 else right
    if not -math.pi < heading <= math.pi:
        heading = wrap_heading_nb(heading)
    return sgba_step(st, p, front, side, heading, t)


# -- the full SGBA around the follower, for one drone (exploration and return, SPEC 11) -------------------
#
# The outer state machine of reference/sgba-wall-follower.md, "SGBA around it", as the published code
# (tudelft/SGBA_CF2_App_layer: SGBA.c's SGBA_controller and fillHeadingArray, state_machine.c's appMain, which
# feeds it; docs/sgba.md#the-full-sgba-navigation) runs it: rotate to the wanted heading (the turn direction
# fixed on entry), fly forward with side nudges, follow a wall (the follower above, restarted at every wall in
# turnToFindWall on the side chosen there), leave the wall toward the wanted heading, reverse the side after a
# loop around the hit point (judged by the wanted heading at the hit); outbound (wanted heading pi/4) until
# half time, then inbound with the gradient histogram, fed the radio's whole-dB attenuation through a
# 13-sample median; inbound with the filtered attenuation below 41 it has arrived and holds its position.
# One drone: no MOVE_OUT_OF_WAY.

NAV_FORWARD = 0
NAV_ROTATE_TO_GOAL = 1
NAV_WALL_FOLLOWING = 2
NAV_STATE_NAMES = ("forward", "rotateToGoal", "wallFollowing")
NAV_BINS = 8  # heading bins of 45 degrees; bin i is centred on i x 45 degrees
_LOOP_TURN = 3.14  # the published constant for the reversed hit heading
MEDIAN_SIZE = 13  # state_machine.c: init_median_filter_f(&medFilt_3, 13) on the beacon's RSSI
ATTENUATION_MAX = 255.0  # the radio's RSSI is a uint8: -RSSI in whole dB, 0..255

# Layout of the njit form's state row (the follower's state and params rows inside it).
NS_STATE = 0
NS_DIRECTION = 1
NS_WANTED = 2       # the wanted heading
NS_HIT_X = 3        # the last hit point (FORWARD meeting a wall) and the wanted heading there
NS_HIT_Y = 4
NS_HIT_WANTED = 5
NS_HAS_HIT = 6
NS_LOOP = 7         # a loop was seen: reverse the side at the next wall
NS_CANNOT = 8       # cannot_go_to_goal
NS_INBOUND = 9
NS_SAMPLE_X = 10    # where and what the last gradient sample was (the filtered attenuation)
NS_SAMPLE_Y = 11
NS_SAMPLE_ATT = 12
NS_SAMPLE_RESET = 13  # the next forwardAlongWall tick starts a new sample point
NS_FOLLOWER = 14    # the follower's state after its last tick
NS_TURN = 15        # rotateToGoal's turn, fixed on entry: wrap(heading - wanted) then (< 0: turn left)
NS_STARTED = 16     # 0 until the first tick has fixed the first turn
NS_ARRIVED = 17     # 1 once arrived: it holds its position (the published code lands)
NS_ATT = 18         # the filtered attenuation of the last tick (the median)
NS_MEDIAN_INDEX = 19  # the median filter's next slot (round robin) and its 13 samples (the first tick's at first)
NS_MEDIAN = 20
NS_BINS = NS_MEDIAN + MEDIAN_SIZE
NS_WF = NS_BINS + NAV_BINS            # the follower's state row
NS_WFP = NS_WF + STATE_SIZE           # the follower's params row
NAV_STATE_SIZE = NS_WFP + PARAMS_SIZE

NP_REF = 0
NP_SPEED = 1
NP_RATE = 2
NP_NUDGE = 3
NP_OUTBOUND = 4
NP_HALF_TIME = 5
NP_SAMPLE = 6
NP_CAP = 7
NP_DIRECTION = 8
NP_ARRIVE = 9
NAV_PARAMS_SIZE = 10


@dataclass(frozen=True)
class SGBANavParams:
    """ref, speed, rate: the follower's and the outer machine's (0.4 m, 0.5 m/s, 0.5 rad/s); nudge: FORWARD's
    side speed near a wall (0.2 m/s); outbound: the wanted heading while outbound (pi/4, toward the far
    north-east corner); half_time: when inbound starts (s); sample: gradient samples are taken each time
    the drone is farther than this from the last one, flying along a wall (1.0 m); cap: a bin above this
    makes every positive bin lose 1 (5); direction: the wall side before the first choice (-1: left);
    arrive: inbound, a filtered attenuation below this (dB) is arrival (41, state_machine.c's
    rssi_beacon_threshold; 0 never arrives)."""

    ref: float = 0.4
    speed: float = 0.5
    rate: float = 0.5
    nudge: float = 0.2
    outbound: float = math.pi / 4
    half_time: float = 300.0
    sample: float = 1.0
    cap: int = 5
    direction: int = -1
    arrive: float = 41.0

    def __post_init__(self):
        SGBAParams(self.ref, self.speed, self.rate, self.direction)  # the follower's checks
        for key in ("nudge", "half_time", "sample"):
            value = getattr(self, key)
            if not (isinstance(value, (int, float)) and math.isfinite(value) and value > 0):
                raise GebtError(f"sgba: {key} must be a positive number, got {value!r}")
        if not (isinstance(self.outbound, (int, float)) and -math.pi < self.outbound <= math.pi):
            raise GebtError(f"sgba: outbound must be a heading in (-pi, pi], got {self.outbound!r}")
        if isinstance(self.cap, bool) or not isinstance(self.cap, int) or self.cap < 1:
            raise GebtError(f"sgba: cap must be a positive integer, got {self.cap!r}")
        if not (isinstance(self.arrive, (int, float)) and 0.0 <= self.arrive <= ATTENUATION_MAX + 1.0):
            raise GebtError(f"sgba: arrive must be an attenuation in 0..256 dB (0: never), got {self.arrive!r}")

    def follower(self, direction: int) -> SGBAParams:
        """The follower's parameters at a wall on `direction`'s side (starting in turnToFindWall)."""
        return SGBAParams(self.ref, self.speed, self.rate, direction, TURN_TO_FIND_WALL)

    def array(self) -> np.ndarray:
        p = np.empty(NAV_PARAMS_SIZE)
        p[NP_REF], p[NP_SPEED], p[NP_RATE], p[NP_NUDGE] = self.ref, self.speed, self.rate, self.nudge
        p[NP_OUTBOUND], p[NP_HALF_TIME], p[NP_SAMPLE] = self.outbound, self.half_time, self.sample
        p[NP_CAP], p[NP_DIRECTION], p[NP_ARRIVE] = self.cap, self.direction, self.arrive
        return p


_NAV_KEYS = ("ref", "speed", "rate", "nudge", "outbound", "sample", "cap", "direction", "arrive")


def sgba_nav_params(options: dict) -> SGBANavParams:
    """SGBANavParams from {key: text} options (`sgba:outbound=0.5,cap=4` on the navigation task). The half
    time is the episode's (gebt.sim.simulation sets it), not an option."""
    values: dict = {}
    for key, text in options.items():
        key = "speed" if key == "max" else key
        if key not in _NAV_KEYS:
            raise GebtError(f"sgba (navigation): unknown parameter {key!r} (known: {', '.join(_NAV_KEYS)})")
        if key in values:
            raise GebtError(f"sgba (navigation): parameter {key!r} given twice (max is another name for speed)")
        value = _option_number("sgba (navigation)", key, text)
        if key in ("cap", "direction"):
            if value != int(value):
                raise GebtError(f"sgba (navigation): {key} must be a whole number, got {text!r}")
            value = int(value)
        values[key] = value
    return SGBANavParams(**values)


def nav_label(p: SGBANavParams) -> str:
    """`sgba`, followed by the navigation parameters that differ from the defaults."""
    default = SGBANavParams()
    changed = [f"{k}={getattr(p, k):g}" for k in _NAV_KEYS if getattr(p, k) != getattr(default, k)]
    return "sgba" + (":" + ",".join(changed) if changed else "")


def attenuation(rssi: float) -> float:
    """The radio's reading of an RSSI sample (dBm): the attenuation -RSSI rounded to a whole dB (half to even)
    and held in 0..255, as the Crazyflie's uint8 `radio.rssi` reports it."""
    return min(ATTENUATION_MAX, max(0.0, float(round(-rssi))))


def median_of(values) -> float:
    """The middle one of an odd number of values (median_filter.h's sortData[size >> 1])."""
    return sorted(values)[len(values) // 2]


def heading_bin(heading: float) -> int:
    """The 45-degree bin of a heading in (-pi, pi]: bin i holds [i x 45 - 22.5, i x 45 + 22.5) degrees."""
    return int(math.floor((heading + math.pi / 8) / (math.pi / 4))) % NAV_BINS


def update_bins(bins, heading: float, diff: float, cap: int) -> None:
    """One gradient sample into the histogram (in place): diff > 0 (attenuation fell: toward the beacon)
    adds 1 to the heading's bin and takes 1 from the opposite one (not below 0), diff < 0 the reverse;
    then, when a bin exceeds `cap`, every positive bin loses 1."""
    i = int(math.floor((heading + math.pi / 8) / (math.pi / 4))) % NAV_BINS  # heading_bin, inline for numba
    j = (i + NAV_BINS // 2) % NAV_BINS
    if diff > 0.0:
        bins[i] += 1.0
        bins[j] = max(0.0, bins[j] - 1.0)
    elif diff < 0.0:
        bins[i] = max(0.0, bins[i] - 1.0)
        bins[j] += 1.0
    over = False
    for k in range(NAV_BINS):
        over = over or bins[k] > cap
    if over:
        for k in range(NAV_BINS):
            if bins[k] > 0.0:
                bins[k] -= 1.0


def bins_heading(bins) -> float:
    """The circular mean of the bins' centres weighted by their counts; 0 when all are 0 (fillHeadingArray's
    wanted_angle_return when its count is 0)."""
    sx = sy = 0.0
    for k in range(NAV_BINS):
        if bins[k] > 0.0:
            sx += bins[k] * math.cos(k * math.pi / 4)
            sy += bins[k] * math.sin(k * math.pi / 4)
    if sx == 0.0 and sy == 0.0:
        return 0.0
    return math.atan2(sy, sx)


_update_bins_nb = numba.njit(cache=True)(update_bins)
_bins_heading_nb = numba.njit(cache=True)(bins_heading)


class SGBANavigator:
    """The full SGBA for one drone, in plain Python; `step` is one control tick."""

    def __init__(self, params: SGBANavParams | None = None):
        self.params = params or SGBANavParams()
        p = self.params
        self.state = NAV_ROTATE_TO_GOAL
        self.direction = p.direction
        self.wanted = p.outbound
        self.hit = (0.0, 0.0, 0.0)  # x, y, the wanted heading there
        self.has_hit = False
        self.loop = False
        self.cannot_go_to_goal = False
        self.inbound = False
        self.sample = (0.0, 0.0, 0.0)  # x, y, filtered attenuation
        self.sample_reset = False
        self.turn = 0.0  # rotateToGoal's wrap(heading - wanted) on entry: its sign fixes the turn
        self.started = False
        self.arrived = False
        self.filtered = 0.0  # the median of the last MEDIAN_SIZE attenuations (0 before the first tick)
        self.median_index = 0
        self.median = [0.0] * MEDIAN_SIZE  # the first tick fills it with its attenuation
        self.bins = [0.0] * NAV_BINS
        self.follower = SGBAReference(p.follower(self.direction))
        self.follower_state = TURN_TO_FIND_WALL

    @property
    def state_name(self) -> str:
        return NAV_STATE_NAMES[self.state]

    def as_array(self) -> np.ndarray:
        """The state in the njit form's layout, for comparing the two."""
        st = np.zeros(NAV_STATE_SIZE)
        st[NS_STATE], st[NS_DIRECTION], st[NS_WANTED] = self.state, self.direction, self.wanted
        st[NS_HIT_X], st[NS_HIT_Y], st[NS_HIT_WANTED] = self.hit
        st[NS_HAS_HIT], st[NS_LOOP], st[NS_CANNOT] = self.has_hit, self.loop, self.cannot_go_to_goal
        st[NS_INBOUND] = self.inbound
        st[NS_SAMPLE_X], st[NS_SAMPLE_Y], st[NS_SAMPLE_ATT] = self.sample
        st[NS_SAMPLE_RESET], st[NS_FOLLOWER] = self.sample_reset, self.follower_state
        st[NS_TURN], st[NS_STARTED], st[NS_ARRIVED] = self.turn, self.started, self.arrived
        st[NS_ATT], st[NS_MEDIAN_INDEX] = self.filtered, self.median_index
        st[NS_MEDIAN:NS_MEDIAN + MEDIAN_SIZE] = self.median
        st[NS_BINS:NS_BINS + NAV_BINS] = self.bins
        st[NS_WF:NS_WF + STATE_SIZE] = self.follower.as_array()
        st[NS_WFP:NS_WFP + PARAMS_SIZE] = self.follower.params.array()
        return st

    def _follow_wall(self) -> None:
        """Enter WALL_FOLLOWING: a fresh follower on the current side; gradient samples start afresh."""
        self.state = NAV_WALL_FOLLOWING
        self.follower = SGBAReference(self.params.follower(self.direction))
        self.follower_state = TURN_TO_FIND_WALL
        self.sample_reset = True

    def _rotate_to_goal(self, heading: float) -> None:
        """Enter ROTATE_TO_GOAL, its turn direction fixed now (SGBA.c: wanted_angle_dir)."""
        self.state = NAV_ROTATE_TO_GOAL
        self.turn = wrap_heading(heading - self.wanted)

    def step(self, front: float, left: float, right: float, heading: float, x: float, y: float, rssi: float,
             t: float) -> tuple[float, float, float]:
        """One tick: the rangers (m), the heading (any angle), the position (m), the beacon's RSSI (dBm, noise
        included) and the time (s); returns (vx, vy, yaw_rate)."""
        if self.arrived:  # the published code lands; here it holds its position
            return 0.0, 0.0, 0.0
        p = self.params
        if not -math.pi < heading <= math.pi:
            heading = wrap_heading(heading)
        # the radio's whole-dB attenuation through the 13-sample median, every tick (state_machine.c)
        att = attenuation(rssi)
        if not self.started:  # the first tick fixes the first turn toward the outbound heading, and fills
            self.started = True  # the filter (on the drone it has listened since power-on, at the start)
            self.turn = wrap_heading(heading - self.wanted)
            self.median = [att] * MEDIAN_SIZE
        self.median[self.median_index] = att
        self.median_index = (self.median_index + 1) % MEDIAN_SIZE
        self.filtered = median_of(self.median)
        if not self.inbound and t >= p.half_time:  # inbound: turn back, the histogram starts empty
            self.inbound = True
            self.wanted = wrap_heading(p.outbound + math.pi)
            self.bins = [0.0] * NAV_BINS
            self._rotate_to_goal(heading)
        if self.inbound and self.filtered < p.arrive:  # state_machine.c: rssi_beacon_threshold
            self.arrived = True
            return 0.0, 0.0, 0.0

        # transitions of the state in force, in the page's order (a later one overrides)
        if self.state == NAV_ROTATE_TO_GOAL:
            if _close_to(wrap_heading(heading - self.wanted), 0.0, 0.1):
                self.state = NAV_FORWARD
            if front < p.ref + 0.2:
                self.cannot_go_to_goal = True
                self._follow_wall()
        elif self.state == NAV_FORWARD:
            if front < p.ref + 0.2:
                if self.loop:
                    self.direction = -self.direction
                    self.loop = False
                elif left < right and left < 2.0:
                    self.direction = -1
                elif right < left and right < 2.0:
                    self.direction = 1
                elif left > 2.0 and right > 2.0:
                    self.direction = 1
                self.hit = (x, y, self.wanted)
                self.has_hit = True
                self.bins = [0.0] * NAV_BINS  # each wall met from forward starts a new histogram
                self._follow_wall()
        elif self.state == NAV_WALL_FOLLOWING:
            if self.follower_state == FORWARD_ALONG_WALL:
                self.cannot_go_to_goal = False
            if self.inbound and self.follower_state != FORWARD_ALONG_WALL:
                self.sample_reset = True  # samples are taken flying straight along a wall only
            elif self.inbound:
                if self.sample_reset:
                    self.sample = (x, y, self.filtered)
                    self.sample_reset = False
                sx, sy, att = self.sample
                if math.hypot(x - sx, y - sy) > p.sample:
                    update_bins(self.bins, heading, att - self.filtered, p.cap)
                    self.wanted = bins_heading(self.bins)
                    self.sample = (x, y, self.filtered)
            hx, hy, hw = self.hit
            if self.has_hit and (x != hx or y != hy):
                if abs(wrap_heading(hw + _LOOP_TURN - math.atan2(y - hy, x - hx))) < 1.0:
                    self.loop = True
            bearing = wrap_heading(self.wanted - heading)
            toward = -1.5 < bearing < 0.0 if self.direction < 0 else 0.0 < bearing < 1.5
            if (self.follower_state in (ROTATE_AROUND_WALL, FIND_CORNER) and toward
                    and front > p.ref + 0.4 and not self.cannot_go_to_goal):
                self._rotate_to_goal(heading)

        # commands of the state now in force
        if self.state == NAV_FORWARD:
            vy = 0.0
            if left < p.ref:
                vy = -p.nudge
            if right < p.ref:
                vy = p.nudge
            return p.speed, vy, 0.0
        if self.state == NAV_ROTATE_TO_GOAL:
            return 0.0, 0.0, p.rate if self.turn < 0.0 else -p.rate
        cmd = self.follower.command(front, left, right, heading, t)
        self.follower_state = self.follower.state
        return cmd


@numba.njit(cache=True)
def _nav_fresh_follower(st, p, direction):
    """A fresh follower row on `direction`'s side (its state code as the Python form's before a first tick)."""
    for k in range(STATE_SIZE):
        st[NS_WF + k] = 0.0
    st[NS_WF + S_STATE] = TURN_TO_FIND_WALL
    st[NS_WFP + P_REF] = p[NP_REF]
    st[NS_WFP + P_MAX] = p[NP_SPEED]
    st[NS_WFP + P_RATE] = p[NP_RATE]
    st[NS_WFP + P_DIRECTION] = direction
    st[NS_WFP + P_INITIAL] = TURN_TO_FIND_WALL
    st[NS_FOLLOWER] = TURN_TO_FIND_WALL


@numba.njit(cache=True)
def _nav_follow_wall(st, p):
    st[NS_STATE] = NAV_WALL_FOLLOWING
    _nav_fresh_follower(st, p, st[NS_DIRECTION])
    st[NS_SAMPLE_RESET] = 1.0


@numba.njit(cache=True)
def _nav_rotate_to_goal(st, heading):
    st[NS_STATE] = NAV_ROTATE_TO_GOAL
    st[NS_TURN] = wrap_heading_nb(heading - st[NS_WANTED])


@numba.njit(cache=True)
def _nav_median(st):
    """The middle one of the filter's MEDIAN_SIZE samples, without sorting a copy (the kernel allocates
    nothing): the sample with fewer than half below it and at least half at or below it."""
    mid = MEDIAN_SIZE // 2
    for i in range(MEDIAN_SIZE):
        v = st[NS_MEDIAN + i]
        below = 0
        at = 0
        for j in range(MEDIAN_SIZE):
            w = st[NS_MEDIAN + j]
            if w < v:
                below += 1
            elif w == v:
                at += 1
        if below <= mid < below + at:
            return v
    return st[NS_MEDIAN]  # not reached


@numba.njit(cache=True)
def sgba_nav_init(st, p):
    """A fresh navigator in state row `st` (the Python form's state before its first tick)."""
    for k in range(NAV_STATE_SIZE):
        st[k] = 0.0
    st[NS_STATE] = NAV_ROTATE_TO_GOAL
    st[NS_DIRECTION] = p[NP_DIRECTION]
    st[NS_WANTED] = p[NP_OUTBOUND]
    _nav_fresh_follower(st, p, p[NP_DIRECTION])


@numba.njit(cache=True)
def sgba_nav_step(st, p, front, left, right, heading, x, y, rssi, t):
    """`SGBANavigator.step` on state row `st` (from `sgba_nav_init`) with params `p`; returns
    (vx, vy, yaw_rate)."""
    if st[NS_ARRIVED] != 0.0:
        return 0.0, 0.0, 0.0
    ref = p[NP_REF]
    if not -math.pi < heading <= math.pi:
        heading = wrap_heading_nb(heading)
    att = min(ATTENUATION_MAX, max(0.0, np.rint(-rssi)))
    if st[NS_STARTED] == 0.0:
        st[NS_STARTED] = 1.0
        st[NS_TURN] = wrap_heading_nb(heading - st[NS_WANTED])
        for k in range(MEDIAN_SIZE):
            st[NS_MEDIAN + k] = att
    i = int(st[NS_MEDIAN_INDEX])
    st[NS_MEDIAN + i] = att
    st[NS_MEDIAN_INDEX] = (i + 1) % MEDIAN_SIZE
    filtered = _nav_median(st)
    st[NS_ATT] = filtered
    if st[NS_INBOUND] == 0.0 and t >= p[NP_HALF_TIME]:
        st[NS_INBOUND] = 1.0
        st[NS_WANTED] = wrap_heading_nb(p[NP_OUTBOUND] + math.pi)
        for k in range(NAV_BINS):
            st[NS_BINS + k] = 0.0
        _nav_rotate_to_goal(st, heading)
    if st[NS_INBOUND] != 0.0 and filtered < p[NP_ARRIVE]:
        st[NS_ARRIVED] = 1.0
        return 0.0, 0.0, 0.0

    state = int(st[NS_STATE])
    if state == NAV_ROTATE_TO_GOAL:
        if _close_to_nb(wrap_heading_nb(heading - st[NS_WANTED]), 0.0, 0.1):
            st[NS_STATE] = NAV_FORWARD
        if front < ref + 0.2:
            st[NS_CANNOT] = 1.0
            _nav_follow_wall(st, p)
    elif state == NAV_FORWARD:
        if front < ref + 0.2:
            if st[NS_LOOP] != 0.0:
                st[NS_DIRECTION] = -st[NS_DIRECTION]
                st[NS_LOOP] = 0.0
            elif left < right and left < 2.0:
                st[NS_DIRECTION] = -1.0
            elif right < left and right < 2.0:
                st[NS_DIRECTION] = 1.0
            elif left > 2.0 and right > 2.0:
                st[NS_DIRECTION] = 1.0
            st[NS_HIT_X] = x
            st[NS_HIT_Y] = y
            st[NS_HIT_WANTED] = st[NS_WANTED]
            st[NS_HAS_HIT] = 1.0
            for k in range(NAV_BINS):
                st[NS_BINS + k] = 0.0
            _nav_follow_wall(st, p)
    elif state == NAV_WALL_FOLLOWING:
        wf = int(st[NS_FOLLOWER])
        if wf == FORWARD_ALONG_WALL:
            st[NS_CANNOT] = 0.0
        if st[NS_INBOUND] != 0.0 and wf != FORWARD_ALONG_WALL:
            st[NS_SAMPLE_RESET] = 1.0
        elif st[NS_INBOUND] != 0.0:
            if st[NS_SAMPLE_RESET] != 0.0:
                st[NS_SAMPLE_X] = x
                st[NS_SAMPLE_Y] = y
                st[NS_SAMPLE_ATT] = filtered
                st[NS_SAMPLE_RESET] = 0.0
            if math.hypot(x - st[NS_SAMPLE_X], y - st[NS_SAMPLE_Y]) > p[NP_SAMPLE]:
                bins = st[NS_BINS:NS_BINS + NAV_BINS]
                _update_bins_nb(bins, heading, st[NS_SAMPLE_ATT] - filtered, int(p[NP_CAP]))
                st[NS_WANTED] = _bins_heading_nb(bins)
                st[NS_SAMPLE_X] = x
                st[NS_SAMPLE_Y] = y
                st[NS_SAMPLE_ATT] = filtered
        hx, hy = st[NS_HIT_X], st[NS_HIT_Y]
        if st[NS_HAS_HIT] != 0.0 and (x != hx or y != hy):
            if abs(wrap_heading_nb(st[NS_HIT_WANTED] + _LOOP_TURN - math.atan2(y - hy, x - hx))) < 1.0:
                st[NS_LOOP] = 1.0
        bearing = wrap_heading_nb(st[NS_WANTED] - heading)
        if st[NS_DIRECTION] < 0.0:
            toward = -1.5 < bearing < 0.0
        else:
            toward = 0.0 < bearing < 1.5
        if ((wf == ROTATE_AROUND_WALL or wf == FIND_CORNER) and toward and front > ref + 0.4
                and st[NS_CANNOT] == 0.0):
            _nav_rotate_to_goal(st, heading)

    state = int(st[NS_STATE])
    if state == NAV_FORWARD:
        vy = 0.0
        if left < ref:
            vy = -p[NP_NUDGE]
        if right < ref:
            vy = p[NP_NUDGE]
        return p[NP_SPEED], vy, 0.0
    if state == NAV_ROTATE_TO_GOAL:
        if st[NS_TURN] < 0.0:
            return 0.0, 0.0, p[NP_RATE]
        return 0.0, 0.0, -p[NP_RATE]
    vx, vy, yaw = sgba_command(st[NS_WF:NS_WF + STATE_SIZE], st[NS_WFP:NS_WFP + PARAMS_SIZE], front, left, right,
                               heading, t)
    st[NS_FOLLOWER] = st[NS_WF + S_STATE]
    return vx, vy, yaw


numba_cache.key_on_imports(__name__)  # its cached kernels are keyed on the modules they inline too
