"""SGBA's wall-follower, the literature controller `sgba` (SPEC 9, reference/sgba-wall-follower.md).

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
        try:
            value = float(text)
        except ValueError:
            raise GebtError(f"sgba: {key} must be a number, got {text!r}") from None
        if not math.isfinite(value):
            raise GebtError(f"sgba: {key} must be a finite number, got {text!r}")
        values[field] = value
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
