"""The numba kernel: flies a batch of episodes (controller i on map j) in one call, in parallel over lockstep
groups of episodes.

Layout. Maps are packed into flat arrays (`pack_maps`): every map's segments as rows (x0, y0, ex, ey) with
ex, ey the segment's direction vector, their 1/|e|^2, circles as rows (cx, cy, r), and per map the index
ranges into them, the start pose and the noise key. The outline bins of the wall-coverage metric (about
5 cm each; obstacle segments have two faces, room walls one) are numbered per map.

Lockstep. `run_batch` cuts each map's episodes into groups (`_groups`, up to GROUP_MAX), numba's threads take
them one at a time (`_run_groups`), and `_fly` flies a group tick by tick, its episodes as lanes: the lanes'
rays are cast at once (`_sense`, vectorised over the lanes from VECTOR_MIN on), the map's random draws of the
tick are drawn once for all, the lanes' trees tick side by side, and each lane's state between ticks is a
column of `st`. A lane does exactly what the episode alone would (a group of one: recorded flights,
`group_max=1`), so results do not depend on the grouping, the thread count or the batch's shape
(tests/test_lockstep.py).

One tick, in this order (SPEC 2, 3, 7; docs/simulator.md):
 1. true ranges at the current pose: two lines (front/back, left/right) cast in one pass over the obstacles;
 2. metrics and the task's fitness increment on the current state (true ranges, speeds, theta);
 3. noisy readings (Gaussian, clipped to [0, 4]) and the task's derived sensors;
 4. the controller turns the sensor vector into a command (u_c, v_c, r_c);
 5. first-order response, heading, then the move, unless it would bring the body within 0.07 m of an
    obstacle: then the drone stays with u = v = 0, and a collision counts unless it is still in contact
    (a contact ends once the drone is one full-speed step plus CONTACT_RELEASE clear of everything).

Crash models (`crash`; docs/simulator.md): CRASH_BLOCK is the above. Under every model the episode's crash time
is the first tick at which the body touched (a blocked move) or a true range was below `crash_thr`; under
CRASH_STOP the flight ends at that tick (nothing moves or scores after it), under CRASH_HOLD (the Swarmulator
fork's rule) a tick whose smallest reading the controller saw is at most `crash_thr` applies no motion at all,
under CRASH_PREDICT (upstream Swarmulator's rule) nor does a tick whose move, continued for PREDICT_HORIZON at the
new velocity, would bring the body within its radius of an obstacle.
Sensor period: the noisy readings are taken every `period` ticks and held in between (1: every tick).

Perturbations (gebt.sim.perturb; docs/simulator.md#perturbations): `perturb` is one flat float64 array of (lo, hi)
per parameter in gebt.sim.perturb.PARAMS order, empty when every parameter is nominal (then nothing below runs and
the episode is today's, bit for bit). Its draws come from a second splitmix64 stream per episode, seeded from
the noise stream's seed and PERTURB_SALT, so the sensor noise stream is untouched; the draws are a fixed
sequence for a given `perturb` whatever the controller does (common random numbers): at the start one uniform
per ranged parameter, then on every fresh reading 4 dropout uniforms (when dropout's hi > 0) and on every tick
2 drift normals (when drift's hi > 0). Every episode on a map gets the same draws, so a group draws them once.

Noise. Each episode's splitmix64 counter stream is seeded from (map noise key, noise seed) only, so every
controller on a map sees the same noise (common random numbers), and a group draws its map's stream once for
all its lanes: each would draw the same numbers in the same order alone. Gaussians come from a ziggurat.

Reference counts. numba counts references to an array each time a function binds it (an atomic increment
and decrement), and in a tick loop this large its pruning pass cannot remove the pairs: with the tree's
program arrays bound every tick, the kernel was about 25 % slower. So `_fly` and `_sense` are compiled
without numba's runtime (`_nrt=False`): they allocate nothing (their scratch arrays come from the caller)
and count no references, and the task hooks and the lanes' rows (`tstate[g]`) cost nothing to bind.

Hooks.
- Tasks: each task module owns its part of the kernel, a gebt.sim.layout.TaskHooks (`HOOKS`) of inlined njit
  functions with one signature contract (init, geometry, fitness, sensors, final, record; gebt.sim.layout says
  what each gets), found through the task registry (gebt.tasks.register_task) by the task's kernel id and made
  the `task_*` globals of the task's copy of `_fly` (`_flyer_callback`); geometry, dynamics and controllers
  are shared, and nothing here names a task. A task keeps its private state (histories, metrics) in `tstate`,
  its per-map data after the start pose in the map's `starts` row (`TaskHooks.map_data`), and writes up to
  N_TASK_OUT per-episode outputs. A task's random draws come after the four rangers' in a fixed number per
  tick (common random numbers).
- Controllers: KIND (one per batch) selects the branch in `_control`. CTRL_BT runs the compiled leaf
  programs of gebt.sim.compile (`_fly` runs them itself, lane after lane); CTRL_SGBA the SGBA wall-follower of
  gebt.sgba. A new controller is one more branch there: an njit function from its own module taking its
  parameter row `params[ctrl]`, its scratch state `cstate` (CSTATE_SIZE floats, zero at the start), the
  noisy ranges, heading and time, and returning (u_c, v_c, r_c); plus its kind number below and its entry in
  gebt.controllers.

Specialisations. TASK, KIND, PERTURBED (a non-empty `perturb`) and RECORDED (a trajectory) are not arguments
of `_fly` but constants of each compiled copy of it (`_flyer`), and the task's hooks its globals: numba removes
the branches they rule out before typing, so a run compiles only the task, controller and options it flies (a
nominal wall-following evolution: the tree path alone).

Steps. `_fly` is a short driver over the tick's steps (`_start` ... `_finish`, each documented with the arrays
it reads and writes): the per-lane steps and the hot steps over all lanes are inlined into it (`_STEP`), the
once-a-tick draws and once-an-episode steps are functions of their own, compiled once for every copy and
cached (`_BLOCK`).
"""

from __future__ import annotations

import math
import threading
from typing import NamedTuple

import numba
import numpy as np
from numba import njit, prange

from . import numba_cache
from ..sgba import NAV_STATE_SIZE, sgba_command, sgba_nav_init, sgba_nav_step
from ..sgba import STATE_SIZE as SGBA_STATE_SIZE
from .compile import Program
from .drone import K_R, K_V, R_MAX, V_MAX
from .layout import (D_PSI, D_R, D_THETA, D_TURN, D_U, D_V, D_YAW_STEP, L_AWAY, L_BAND, L_COLLISIONS, L_CONTACT,
                     L_COS, L_CRASH_T, L_CRASHED, L_DISTANCE, L_FITNESS, L_FREE, L_LAP, L_LIVE, L_MOVE, L_NB,
                     L_NEAR, L_NF, L_NL, L_NR, L_PSI, L_R, L_RC, L_SB, L_SF, L_SIN, L_SL, L_SR, L_THETA, L_TURN,
                     L_U, L_UC, L_V, L_VC, L_X, L_Y, L_YAW_STEP, MAP_ROW_WIDTH, N_DYN, N_LANE, N_RAYS, N_RESULTS,
                     N_SENSORS_MAX, N_TASK_OUT, N_TRAJ, R_BACK, R_FRONT, R_HIT, R_LEFT, R_RIGHT, R_TASK, RES_BAND,
                     RES_COLLISIONS, RES_COVERAGE, RES_CRASH_T, RES_DISTANCE, RES_FITNESS, RES_LAP, RES_PSI, RES_X,
                     RES_Y, SENS_RSSI, TRAJ_COLUMNS, TSTATE_SIZE, VECTOR_MIN, TaskHooks)
from ..trees import ACTION, LESS
from ..world import BODY_RADIUS, Map

# controller kinds (one branch each in `_control`)
CTRL_BT = 0
CTRL_SGBA = 1  # SGBA's wall-follower (gebt.sgba): params row = SGBAParams.array(), cstate = its state row
CTRL_SGBA_NAV = 2  # the full SGBA (gebt.sgba, navigation): params row = SGBANavParams.array()
CONTROLLER_KINDS = {CTRL_BT: "behavior tree", CTRL_SGBA: "SGBA wall-follower", CTRL_SGBA_NAV: "SGBA navigator"}

RANGE_MAX = 4.0
CULL = RANGE_MAX + 1e-9  # m: _sense skips segments wholly farther than this in x or in y
FITNESS_DT = 0.05  # fitness increments are weighted by dt / FITNESS_DT
BIN_LENGTH = 0.05  # m, wall-coverage outline bins
LAP_AWAY = 1.0  # m, a lap starts counting once the drone is this far from the start
LAP_RADIUS = 0.3  # m, and ends when it is back this close
BAND = (0.2, 0.6)  # m, the wall-following band on the left

# perturbation parameters: their row in the `perturb` array (gebt.sim.perturb.PARAMS has the same order)
P_CMD_LATENCY, P_SENSE_LATENCY, P_BIAS, P_SCALE, P_DROPOUT, P_YAW_GAIN, P_SPEED_GAIN, P_KV, P_KR, P_DRIFT = range(10)
N_PERTURB = 10
LATENCY_MAX = 20  # ticks (gebt.sim.perturb refuses more)
PERTURB_SALT = 0x5EED0F9A7B3C2D1E  # the perturbation stream's seed is mix64(noise stream seed ^ this)
U_PERTURB_SALT = np.uint64(PERTURB_SALT)

CONTACT_RELEASE = 0.01  # m of clearance, beyond one full-speed step, that ends a contact

# crash models (gebt.sim.simulation.CRASH_MODELS binds names to them)
CRASH_BLOCK = 0  # a blocked move stops the drone for that tick; it turns and flies on (SPEC 2)
CRASH_STOP = 1  # the first touch or true range below the threshold ends the flight
CRASH_HOLD = 2  # no motion on a tick whose smallest reading seen is at most the threshold (the fork's rule)
CRASH_PREDICT = 3  # no motion on a tick whose move and the next PREDICT_HORIZON at its velocity meet an obstacle
CRASH_THRESHOLD = 0.1  # m from the body centre
PREDICT_HORIZON = 1.0  # s: upstream Swarmulator looks one second ahead at the updated velocity


@njit(cache=True)
def contact_release(dt):
    """Clearance that ends a contact: a blocked move leaves the drone up to one step (V_MAX dt) short of the
    obstacle, so a release within one step would let the same push count twice, depending on millimetres."""
    return V_MAX * dt + CONTACT_RELEASE
SAFE_MARGIN = 1e-9  # m; moves shorter than the known free distance minus this skip the collision test

CSTATE_SIZE = 56  # the full SGBA's row (gebt.sgba.NAV_STATE_SIZE, 52 with its 13-sample median) fits
assert SGBA_STATE_SIZE <= CSTATE_SIZE and NAV_STATE_SIZE <= CSTATE_SIZE
# The rows and columns of a group's arrays (L_*, R_*, D_*, RES_*), the trajectory's columns and what a task
# may use are gebt.sim.layout's, shared with the task hooks.
PAD_MIN = 8  # lanes: a group of PAD_MIN..VECTOR_MIN - 1 casts VECTOR_MIN, its extra columns copies of lane 0

_M64 = (1 << 64) - 1
_GOLDEN = 0x9E3779B97F4A7C15
_MIX1 = 0xBF58476D1CE4E5B9
_MIX2 = 0x94D049BB133111EB
U_GOLDEN, U_MIX1, U_MIX2 = np.uint64(_GOLDEN), np.uint64(_MIX1), np.uint64(_MIX2)
U30, U27, U31, U11 = np.uint64(30), np.uint64(27), np.uint64(31), np.uint64(11)
INV53 = 1.0 / 9007199254740992.0  # 2**-53
TWO_PI = 2.0 * math.pi


# --- noise -----------------------------------------------------------------------------------------------


def mix64(z: int) -> int:
    """splitmix64's output function of z + golden ratio (a bijection on 64-bit integers); Python ints."""
    z = (z + _GOLDEN) & _M64
    z = ((z ^ (z >> 30)) * _MIX1) & _M64
    z = ((z ^ (z >> 27)) * _MIX2) & _M64
    return z ^ (z >> 31)


def stream_seed(map_key: int, noise_seed: int) -> int:
    """The first state of an episode's noise stream: a function of the map's noise key and the noise seed."""
    return mix64(mix64(map_key & _M64) ^ (noise_seed & _M64))


def perturb_seed(noise_stream_seed: int) -> int:
    """The first state of an episode's perturbation stream, from its noise stream's first state."""
    return mix64((noise_stream_seed ^ PERTURB_SALT) & _M64)


@njit(cache=True, inline="always")
def _splitmix(state):
    state = state + U_GOLDEN
    z = state
    z = (z ^ (z >> U30)) * U_MIX1
    z = (z ^ (z >> U27)) * U_MIX2
    return state, z ^ (z >> U31)


# Ziggurat tables for the standard normal (Marsaglia & Tsang 2000 with Doornik's 2005 layout): 128 layers
# of equal area ZIG_V; x[0] = V / f(R) is the base layer's virtual width, x[1] = R starts the tail.
ZIG_N = 128
ZIG_R = 3.442619855899
ZIG_V = 9.91256303526217e-3


def _ziggurat_tables() -> tuple[np.ndarray, np.ndarray]:
    x = [0.0] * (ZIG_N + 1)
    f = math.exp(-0.5 * ZIG_R * ZIG_R)
    x[0], x[1] = ZIG_V / f, ZIG_R
    for i in range(2, ZIG_N):
        x[i] = math.sqrt(-2.0 * math.log(ZIG_V / x[i - 1] + f))
        f = math.exp(-0.5 * x[i] * x[i])
    ratio = [x[i + 1] / x[i] for i in range(ZIG_N)]
    return np.array(x), np.array(ratio)


ZIG_X, ZIG_RATIO = _ziggurat_tables()
U_LAYER = np.uint64(ZIG_N - 1)


@njit(cache=True, inline="always")
def _uniform(state):
    """A uniform in (0, 1) from the top 53 bits of the next draw, and the draw's low 7 bits."""
    state, z = _splitmix(state)
    return state, (float(z >> U11) + 0.5) * INV53, int(z & U_LAYER)


@njit(cache=True)
def _normal_slow(state, i, u):
    """The ziggurat's rare cases (about 1.2 % of draws): the tail beyond R, or a wedge test; then retry."""
    while True:
        if i == 0:
            while True:
                state, a, _ = _uniform(state)
                state, b, _ = _uniform(state)
                xt = math.log(a) / ZIG_R
                y = math.log(b)
                if -2.0 * y >= xt * xt:
                    return state, (xt - ZIG_R) if u < 0.0 else (ZIG_R - xt)
        x = u * ZIG_X[i]
        f0 = math.exp(-0.5 * (ZIG_X[i] * ZIG_X[i] - x * x))
        f1 = math.exp(-0.5 * (ZIG_X[i + 1] * ZIG_X[i + 1] - x * x))
        state, c, _ = _uniform(state)
        if f1 + c * (f0 - f1) < 1.0:
            return state, x
        state, w, i = _uniform(state)
        u = 2.0 * w - 1.0
        if abs(u) < ZIG_RATIO[i]:
            return state, u * ZIG_X[i]


@njit(cache=True, inline="always")
def _normal(state):
    """One standard normal by the ziggurat: one 64-bit draw and a table look-up in 98.8 % of cases."""
    state, w, i = _uniform(state)
    u = 2.0 * w - 1.0
    if abs(u) < ZIG_RATIO[i]:
        return state, u * ZIG_X[i]
    return _normal_slow(state, i, u)


@njit(cache=True, inline="always")
def _perturb_value(perturb, i, pstate):
    """Parameter i's value for this episode: lo when fixed, else a uniform draw in [lo, hi] (latencies: a
    whole number of ticks, each equally likely); gebt.sim.perturb.draw is the same in Python."""
    lo = perturb[2 * i]
    hi = perturb[2 * i + 1]
    if hi > lo:
        pstate, w, _ = _uniform(pstate)
        if i <= P_SENSE_LATENCY:
            value = float(math.floor(lo + w * (hi - lo + 1.0)))
        else:
            value = lo + w * (hi - lo)
        return pstate, min(value, hi)
    return pstate, lo


# --- geometry --------------------------------------------------------------------------------------------


@njit(cache=True, inline="always")
def _check(px, py, seg, il2, s0, s1, circ, c0, c1):
    """(blocked, free): blocked when the body centre at (px, py) is closer than the body radius to any
    obstacle (the exact SPEC test, on squared distances); free = clearance - body radius, a distance the
    drone can surely move from here without a check."""
    rr = BODY_RADIUS * BODY_RADIUS
    blocked = False
    d2min = np.inf
    for i in range(s0, s1):
        q2 = _dist2_to_segment(px, py, seg[i, 0], seg[i, 1], seg[i, 2], seg[i, 3], il2[i])
        if q2 < rr:
            blocked = True
        if q2 < d2min:
            d2min = q2
    free = math.sqrt(d2min)
    for i in range(c0, c1):
        wx = px - circ[i, 0]
        wy = py - circ[i, 1]
        w2 = wx * wx + wy * wy
        rb = circ[i, 2] + BODY_RADIUS
        if w2 < rb * rb:
            blocked = True
        fc = math.sqrt(w2) - circ[i, 2]
        if fc < free:
            free = fc
    return blocked, free - BODY_RADIUS


@njit(cache=True, inline="always")
def _sweep_blocked(ax, ay, bx, by, seg, il2, s0, s1, circ, c0, c1):
    """True when the body, swept along the straight line from (ax, ay) to (bx, by), comes closer than its radius
    to a segment or circle (strictly, as `_check`): the line meets the obstacle, or the distance between them,
    reached at an end of the line or of the segment, is below the body radius."""
    rr = BODY_RADIUS * BODY_RADIUS
    dx = bx - ax
    dy = by - ay
    d2 = dx * dx + dy * dy
    inv = 1.0 / d2 if d2 > 0.0 else 0.0
    for i in range(s0, s1):
        x0 = seg[i, 0]
        y0 = seg[i, 1]
        ex = seg[i, 2]
        ey = seg[i, 3]
        den = dx * ey - dy * ex
        if den != 0.0:
            wx = x0 - ax
            wy = y0 - ay
            along = (wx * ey - wy * ex) / den  # where the line meets the segment's line, along the line
            on = (wx * dy - wy * dx) / den  # and along the segment
            if 0.0 <= along <= 1.0 and 0.0 <= on <= 1.0:
                return True
        if (_dist2_to_segment(ax, ay, x0, y0, ex, ey, il2[i]) < rr
                or _dist2_to_segment(bx, by, x0, y0, ex, ey, il2[i]) < rr
                or _dist2_to_segment(x0, y0, ax, ay, dx, dy, inv) < rr
                or _dist2_to_segment(x0 + ex, y0 + ey, ax, ay, dx, dy, inv) < rr):
            return True
    for i in range(c0, c1):
        rb = circ[i, 2] + BODY_RADIUS
        if _dist2_to_segment(circ[i, 0], circ[i, 1], ax, ay, dx, dy, inv) < rb * rb:
            return True
    return False


@njit(cache=True, inline="always")
def _dist2_to_segment(px, py, x0, y0, ex, ey, il2):
    """Squared distance from (px, py) to the segment from (x0, y0) along (ex, ey) (il2 = 1 / |e|^2, 0 for a
    point): the one rounding `_check` and `_sweep_blocked` share."""
    wx = px - x0
    wy = py - y0
    s = (wx * ex + wy * ey) * il2
    if s < 0.0:
        s = 0.0
    elif s > 1.0:
        s = 1.0
    qx = wx - s * ex
    qy = wy - s * ey
    return qx * qx + qy * qy


@njit(cache=True, inline="always")
def _clip(v, lo, hi):
    if v < lo:
        return lo
    if v > hi:
        return hi
    return v


# --- controllers -----------------------------------------------------------------------------------------


@njit(cache=True, inline="always")
def _control(kind, ctrl, params, cstate, sens, front, left, right, back, psi, x, y, t, dt):
    """The command (u_c, v_c, r_c) of controller `ctrl` this tick, for every kind but CTRL_BT (whose leaf
    programs `_fly` runs itself). Add new controller kinds here."""
    if kind == CTRL_SGBA:
        # heading: the true psi (the Crazyflie's estimator tracks yaw closely), ranges: the noisy ones
        return sgba_command(cstate, params[ctrl], front, left, right, psi, t)
    if kind == CTRL_SGBA_NAV:
        # the true position (flow-deck odometry) and the tick's raw RSSI sample, noise included
        return sgba_nav_step(cstate, params[ctrl], front, left, right, psi, x, y, sens[SENS_RSSI], t)
    return 0.0, 0.0, 0.0


# --- a group of episodes on one map, in lockstep (its arrays' rows: L_*, D_*, R_* above) -----------------


@njit(cache=True, inline="always")
def _cast_one(px, py, c, s, seg, s0, s1, circ, c0, c1):
    """One lane's four true ranges from (px, py) at heading (cos, sin) = (c, s), uncapped (inf: no hit), and
    the left ray's hit (R_HIT's code): `_sense`'s form for small groups, with branches. The same float
    operations in the same order as `_sense`'s vector form, so the two agree bit for bit (tested)."""
    ms = -s
    front = np.inf
    back = np.inf
    left = np.inf
    right = np.inf
    hit = -1.0
    for i in range(s0, s1):
        ex = seg[i, 2]
        ey = seg[i, 3]
        wx = seg[i, 0] - px
        wy = seg[i, 1] - py
        if (wx > CULL and wx + ex > CULL) or (wx < -CULL and wx + ex < -CULL) or \
                (wy > CULL and wy + ey > CULL) or (wy < -CULL and wy + ey < -CULL):
            continue
        nt = wx * ey - wy * ex  # the hit's distance along a line is nt / den
        # front/back line
        den = c * ey - s * ex
        if den != 0.0:
            ns = wx * s - wy * c  # the hit's segment parameter is ns / den: tested without dividing
            if (0.0 <= ns <= den) if den > 0.0 else (den <= ns <= 0.0):
                t = nt / den
                if t > 0.0:
                    if t < front:
                        front = t
                elif t < 0.0:
                    if -t < back:
                        back = -t
        # left/right line
        den = ms * ey - c * ex
        if den != 0.0:
            ns = wx * c - wy * ms
            if (0.0 <= ns <= den) if den > 0.0 else (den <= ns <= 0.0):
                t = nt / den
                if t > 0.0:
                    if t < left:
                        left = t
                        hit = float(i)
                elif t < 0.0:
                    if -t < right:
                        right = -t
    for i in range(c0, c1):
        wx = px - circ[i, 0]
        wy = py - circ[i, 1]
        cc = wx * wx + wy * wy - circ[i, 2] * circ[i, 2]
        for line in range(2):
            b = wx * c + wy * s if line == 0 else wx * ms + wy * c
            disc = b * b - cc
            if disc < 0.0:
                continue
            sq = math.sqrt(disc)
            t1 = -b - sq
            t2 = -b + sq
            ahead = t1 if t1 > 0.0 else (t2 if t2 > 0.0 else np.inf)
            behind = -t2 if t2 < 0.0 else (-t1 if t1 < 0.0 else np.inf)
            if line == 0:
                if ahead < front:
                    front = ahead
                if behind < back:
                    back = behind
            else:
                if ahead < left:
                    left = ahead
                    hit = -2.0 - i
                if behind < right:
                    right = behind
    return front, back, left, right, hit


@njit(cache=True, error_model="numpy", _nrt=False)
def _sense(st, n, seg, s0, s1, circ, c0, c1, rays):
    """The true ranges of lanes 0..n-1 (rows L_X, L_Y, L_COS, L_SIN of `st`: position and heading) into
    `rays`: two lines cast both ways, front/back along (cos, sin) and left/right along (-sin, cos), in one
    pass over the obstacles.

    From VECTOR_MIN lanes on, the obstacles are the outer loop and the lanes the inner one, branch-free
    (selects, a division by zero masked: hence error_model="numpy"; the hit code is blended arithmetically,
    because LLVM does not vectorise two selects on one mask here), so LLVM vectorises over the lanes: 2.5x
    faster a lane than `_cast_one`, which smaller groups use (`_fly` pads groups of PAD_MIN lanes or more to
    VECTOR_MIN: casting 16 lanes costs less than casting 8 one by one). Both keep the first obstacle on ties
    and do the same float operations in the same order, so a lane's ranges do not depend on its group.

    A segment lying wholly more than CULL (RANGE_MAX + 1e-9 m for rounding) away in x or in y is skipped:
    its hits would be capped to RANGE_MAX anyway, so an uncapped range beyond RANGE_MAX may read inf instead
    (the kernel caps them), and capped ranges and the hit of a left range below RANGE_MAX are exactly as
    without the skip. In the vector form a segment is culled against the lanes' bounding box, which skips
    less than per lane (float subtraction is monotone, so it never skips one a lane needs)."""
    if n < VECTOR_MIN:
        for g in range(n):
            front, back, left, right, hit = _cast_one(st[L_X, g], st[L_Y, g], st[L_COS, g], st[L_SIN, g], seg,
                                                      s0, s1, circ, c0, c1)
            rays[R_FRONT, g] = front
            rays[R_BACK, g] = back
            rays[R_LEFT, g] = left
            rays[R_RIGHT, g] = right
            rays[R_HIT, g] = hit
        return
    xlo = np.inf
    xhi = -np.inf
    ylo = np.inf
    yhi = -np.inf
    for g in range(n):
        rays[R_FRONT, g] = np.inf
        rays[R_BACK, g] = np.inf
        rays[R_LEFT, g] = np.inf
        rays[R_RIGHT, g] = np.inf
        rays[R_HIT, g] = -1.0
        xlo = min(xlo, st[L_X, g])
        xhi = max(xhi, st[L_X, g])
        ylo = min(ylo, st[L_Y, g])
        yhi = max(yhi, st[L_Y, g])
    for i in range(s0, s1):
        x0 = seg[i, 0]
        y0 = seg[i, 1]
        ex = seg[i, 2]
        ey = seg[i, 3]
        if (x0 - xhi > CULL and x0 - xhi + ex > CULL) or (x0 - xlo < -CULL and x0 - xlo + ex < -CULL) or \
                (y0 - yhi > CULL and y0 - yhi + ey > CULL) or (y0 - ylo < -CULL and y0 - ylo + ey < -CULL):
            continue
        for g in range(n):
            c = st[L_COS, g]
            s = st[L_SIN, g]
            wx = x0 - st[L_X, g]
            wy = y0 - st[L_Y, g]
            nt = wx * ey - wy * ex
            den = c * ey - s * ex
            ns = wx * s - wy * c
            on = ((den > 0.0) & (0.0 <= ns) & (ns <= den)) | ((den < 0.0) & (den <= ns) & (ns <= 0.0))
            t = nt / den
            front = rays[R_FRONT, g]
            rays[R_FRONT, g] = t if on & (t > 0.0) & (t < front) else front
            back = rays[R_BACK, g]
            rays[R_BACK, g] = -t if on & (t < 0.0) & (-t < back) else back
            ms = -s
            den = ms * ey - c * ex
            ns = wx * c - wy * ms
            on = ((den > 0.0) & (0.0 <= ns) & (ns <= den)) | ((den < 0.0) & (den <= ns) & (ns <= 0.0))
            t = nt / den
            left = rays[R_LEFT, g]
            nearer = on & (t > 0.0) & (t < left)
            rays[R_LEFT, g] = t if nearer else left
            hit = rays[R_HIT, g]
            rays[R_HIT, g] = hit + (float(i) - hit) * nearer  # exact: whole numbers
            right = rays[R_RIGHT, g]
            rays[R_RIGHT, g] = -t if on & (t < 0.0) & (-t < right) else right
    for i in range(c0, c1):
        cx = circ[i, 0]
        cy = circ[i, 1]
        rr = circ[i, 2] * circ[i, 2]
        code = -2.0 - i
        for g in range(n):
            c = st[L_COS, g]
            s = st[L_SIN, g]
            wx = st[L_X, g] - cx
            wy = st[L_Y, g] - cy
            cc = wx * wx + wy * wy - rr
            b = wx * c + wy * s
            disc = b * b - cc
            meets = disc >= 0.0
            sq = math.sqrt(disc)  # NaN where the line misses (masked by `meets`)
            t1 = -b - sq
            t2 = -b + sq
            ahead = t1 if t1 > 0.0 else (t2 if t2 > 0.0 else np.inf)
            behind = -t2 if t2 < 0.0 else (-t1 if t1 < 0.0 else np.inf)
            front = rays[R_FRONT, g]
            rays[R_FRONT, g] = ahead if meets & (ahead < front) else front
            back = rays[R_BACK, g]
            rays[R_BACK, g] = behind if meets & (behind < back) else back
            b = wx * -s + wy * c
            disc = b * b - cc
            meets = disc >= 0.0
            sq = math.sqrt(disc)
            t1 = -b - sq
            t2 = -b + sq
            ahead = t1 if t1 > 0.0 else (t2 if t2 > 0.0 else np.inf)
            behind = -t2 if t2 < 0.0 else (-t1 if t1 < 0.0 else np.inf)
            left = rays[R_LEFT, g]
            nearer = meets & (ahead < left)
            rays[R_LEFT, g] = ahead if nearer else left
            hit = rays[R_HIT, g]
            rays[R_HIT, g] = hit + (code - hit) * nearer
            right = rays[R_RIGHT, g]
            rays[R_RIGHT, g] = behind if meets & (behind < right) else right


# --- the steps of a tick (`_fly` calls them in order; each works on a group's arrays, documented here once) ---
#
# Arrays of a group of n lanes (`Scratch`; cast = n, or VECTOR_MIN for a group `_sense` pads):
#   st : (N_LANE, cast) float64, the lanes' state, row L_* (a lane's column is its episode's whole state)
#   rays : (N_RAYS, cast) float64, this tick's rays, row R_*
#   dyn : (N_DYN, n) float64, the response's new values, row D_*
#   hits : (n, bins) uint8, the map's outline bins each lane has followed within the band
#   ring : (n, 7 (LATENCY_MAX + 1)) float64 when perturbed, per tick slot: the 4 readings, then the 3 commands
#   traj : (n_ticks, N_TRAJ + the task's columns [+ 1]) float64, the recorded flight (one lane), or (0, N_TRAJ)
# A map's obstacles (MapPack): seg (segments, 4) rows s0..s1 - 1 with il2; circ (circles, 3) rows c0..c1 - 1.
# Lane g is live while st[L_LIVE, g] != 0 (CRASH_STOP ends a lane at its crash).
# How they are compiled: the steps over all lanes, called once a tick (`_BLOCK`), are functions of their own,
# compiled once for every copy of `_fly` and cached, without numba's runtime as `_fly` (they allocate nothing
# and count no references); the steps of one lane, called lane after lane (`_STEP`), are inlined into
# `_fly` by numba: called apart, the kernel ran 1.6x slower (LLVM does not inline them).

_BLOCK = njit(cache=True, _nrt=False)
_STEP = njit(cache=True, inline="always")


@_BLOCK
def _start(st, n, x, y, psi, seg, il2, s0, s1, circ, c0, c1):
    """Every lane at rest at the start pose.

    st : (N_LANE, cast) float64, zero; the lanes' rows L_X..L_SIN, L_PSI, L_LAP, L_CRASH_T, L_FREE, L_LIVE set
    n : int, lanes
    x, y, psi : float, the map's start pose
    seg, il2, s0, s1, circ, c0, c1 : the map's obstacles"""
    free = _check(x, y, seg, il2, s0, s1, circ, c0, c1)[1]  # clearance - body radius, a bound
    for g in range(n):
        st[L_X, g] = x
        st[L_Y, g] = y
        st[L_PSI, g] = psi
        st[L_COS, g] = math.cos(psi)
        st[L_SIN, g] = math.sin(psi)
        st[L_LAP, g] = np.nan
        st[L_CRASH_T, g] = np.nan
        st[L_FREE, g] = free
        st[L_LIVE, g] = 1.0


@_STEP
def _nominal(state):
    """The nominal drone, as `_perturbation` returns the perturbed one (pstate: `state`, never drawn from)."""
    return state, 0, 0, 0.0, 1.0, 0.0, 1.0, 1.0, K_V, K_R, 0.0, False, False


@_BLOCK
def _perturbation(perturb, state, dt):
    """The episode's perturbed parameters (the same for every lane), drawn once at the start from the
    perturbation stream seeded from the map's noise stream's first state (a parameter whose range is one
    value is that value, drawing nothing).

    perturb : (2 N_PERTURB,) float64, (lo, hi) per parameter P_* (gebt.sim.perturb.Perturbation.array)
    state : uint64, the map's noise stream's first state
    dt : float, s a tick
    Returns (pstate, cmd_lat, sense_lat, bias, scale, dropout, yaw_gain, speed_gain, kv, kr, drift,
    draw_dropout, draw_drift): the perturbation stream's state after the draws, latencies in ticks, the
    rangers' bias (m) and scale factor, dropout probability, command gains, response rates (1/s), the drift's
    sigma a tick (m), and whether dropouts and drift draw every tick (their range, not the value drawn)."""
    _, pstate = _splitmix(state ^ U_PERTURB_SALT)
    pstate, pv = _perturb_value(perturb, P_CMD_LATENCY, pstate)
    cmd_lat = int(pv)
    pstate, pv = _perturb_value(perturb, P_SENSE_LATENCY, pstate)
    sense_lat = int(pv)
    pstate, bias = _perturb_value(perturb, P_BIAS, pstate)
    pstate, pv = _perturb_value(perturb, P_SCALE, pstate)
    scale = 1.0 + pv
    pstate, dropout = _perturb_value(perturb, P_DROPOUT, pstate)
    pstate, yaw_gain = _perturb_value(perturb, P_YAW_GAIN, pstate)
    pstate, speed_gain = _perturb_value(perturb, P_SPEED_GAIN, pstate)
    pstate, kv = _perturb_value(perturb, P_KV, pstate)
    pstate, kr = _perturb_value(perturb, P_KR, pstate)
    pstate, drift = _perturb_value(perturb, P_DRIFT, pstate)
    drift *= math.sqrt(dt)
    draw_dropout = perturb[2 * P_DROPOUT + 1] > 0.0
    draw_drift = perturb[2 * P_DRIFT + 1] > 0.0
    return (pstate, cmd_lat, sense_lat, bias, scale, dropout, yaw_gain, speed_gain, kv, kr, drift, draw_dropout,
            draw_drift)


@_BLOCK
def _draws(state, pstate, fresh, sigma, task_normals, draw_dropout, draw_drift):
    """The tick's random draws, every lane's (common random numbers): on a fresh reading the rangers' four
    normals (when sigma > 0), the task's normals (task_normals: 0 or 1), then from the perturbation stream
    on a fresh reading four dropout uniforms and every tick two drift normals (when they draw). Returns
    (state, pstate, (front, left, right, back) normals, the task's normal, the four dropout uniforms, the two
    drift normals (x, y)); what is not drawn is 0 (uniforms 1), and not read."""
    g1 = g2 = g3 = g4 = gt = 0.0
    w1 = w2 = w3 = w4 = 1.0
    gx = gy = 0.0
    if fresh and sigma > 0.0:
        state, g1 = _normal(state)
        state, g2 = _normal(state)
        state, g3 = _normal(state)
        state, g4 = _normal(state)
    if task_normals > 0:
        state, gt = _normal(state)
    if fresh and draw_dropout:
        pstate, w1, _ = _uniform(pstate)
        pstate, w2, _ = _uniform(pstate)
        pstate, w3, _ = _uniform(pstate)
        pstate, w4, _ = _uniform(pstate)
    if draw_drift:
        pstate, gx = _normal(pstate)
        pstate, gy = _normal(pstate)
    return state, pstate, (g1, g2, g3, g4), gt, (w1, w2, w3, w4), gx, gy


@_STEP
def _true_ranges(st, rays, n, cast, seg, s0, s1, circ, c0, c1):
    """Step 1: every lane's four true ranges at its pose (rows L_X..L_SIN of `st`) into rays[R_FRONT..R_RIGHT]
    (capped at RANGE_MAX) and the left ray's hit into rays[R_HIT], by `_sense`; lanes n..cast - 1 pad the
    vector cast with lane 0's pose (they change no bounding box)."""
    for g in range(n, cast):
        st[L_X, g] = st[L_X, 0]
        st[L_Y, g] = st[L_Y, 0]
        st[L_COS, g] = st[L_COS, 0]
        st[L_SIN, g] = st[L_SIN, 0]
    _sense(st, cast, seg, s0, s1, circ, c0, c1, rays)
    for g in range(n):
        rays[R_FRONT, g] = min(rays[R_FRONT, g], RANGE_MAX)
        rays[R_BACK, g] = min(rays[R_BACK, g], RANGE_MAX)
        rays[R_LEFT, g] = min(rays[R_LEFT, g], RANGE_MAX)
        rays[R_RIGHT, g] = min(rays[R_RIGHT, g], RANGE_MAX)


@_STEP
def _readings(st, rays, n, sigma, normals, scale, bias, dropout, draw_dropout, uniforms, pert):
    """Step 3: every lane's noisy readings at once into st[L_NF..L_NB]: the true ranges perturbed (x scale +
    bias; nominal, not `pert`: x 1 + 0, the same numbers), plus sigma x the tick's `normals`, clipped to
    [0, RANGE_MAX]; a reading whose dropout uniform is below `dropout` reads RANGE_MAX (the same for every
    lane)."""
    g1, g2, g3, g4 = normals
    w1, w2, w3, w4 = uniforms
    scale_k = scale if pert else 1.0
    bias_k = bias if pert else 0.0
    noise_f = sigma * g1 if sigma > 0.0 else 0.0  # nominal: + 0.0, the same numbers
    noise_l = sigma * g2 if sigma > 0.0 else 0.0
    noise_r = sigma * g3 if sigma > 0.0 else 0.0
    noise_b = sigma * g4 if sigma > 0.0 else 0.0
    drop_f = draw_dropout and w1 < dropout
    drop_l = draw_dropout and w2 < dropout
    drop_r = draw_dropout and w3 < dropout
    drop_b = draw_dropout and w4 < dropout
    for g in range(n):
        nf = _clip(rays[R_FRONT, g] * scale_k + bias_k + noise_f, 0.0, RANGE_MAX)
        nl = _clip(rays[R_LEFT, g] * scale_k + bias_k + noise_l, 0.0, RANGE_MAX)
        nr = _clip(rays[R_RIGHT, g] * scale_k + bias_k + noise_r, 0.0, RANGE_MAX)
        nb = _clip(rays[R_BACK, g] * scale_k + bias_k + noise_b, 0.0, RANGE_MAX)
        st[L_NF, g] = RANGE_MAX if drop_f else nf
        st[L_NL, g] = RANGE_MAX if drop_l else nl
        st[L_NR, g] = RANGE_MAX if drop_r else nr
        st[L_NB, g] = RANGE_MAX if drop_b else nb


@_STEP
def _metrics(st, rays, hits, g, t, dt, sx, sy, crash_thr, seg, seg_bin, seg_nb, seg_two, circ, circ_bin, circ_nb):
    """Step 2 for live lane g, on the state the sensors see: time in the band on the left and the outline bin
    the left ray followed there (hits[g]), the lap (away beyond LAP_AWAY, then back within LAP_RADIUS of the
    start (sx, sy)), and the crash test on true ranges (below `crash_thr`: L_CRASHED, L_CRASH_T at t).
    Returns whether a true range is below the threshold this tick (for a lane not crashed before)."""
    x = st[L_X, g]
    y = st[L_Y, g]
    c = st[L_COS, g]
    s = st[L_SIN, g]
    crashed = st[L_CRASHED, g] != 0.0
    front = rays[R_FRONT, g]
    back = rays[R_BACK, g]
    left = rays[R_LEFT, g]
    right = rays[R_RIGHT, g]
    if BAND[0] < left < BAND[1]:
        st[L_BAND, g] += dt
        hit = int(rays[R_HIT, g])
        if hit >= 0:  # segment `hit`: its outline bin from the hit's segment parameter
            x0 = seg[hit, 0]
            y0 = seg[hit, 1]
            ex = seg[hit, 2]
            ey = seg[hit, 3]
            nbin = seg_nb[hit]
            b = int(((x0 - x) * c - (y0 - y) * -s) / (-s * ey - c * ex) * nbin)
            if b >= nbin:
                b = nbin - 1
            if seg_two[hit] and ex * (y - y0) - ey * (x - x0) < 0.0:
                b += nbin
            hits[g, seg_bin[hit] + b] = 1
        elif hit <= -2:  # circle -2 - hit: its bin from the hit's angle
            ci = -2 - hit
            nbin = circ_nb[ci]
            angle = math.atan2(y + left * c - circ[ci, 1], x - left * s - circ[ci, 0])
            b = int((angle + math.pi) / TWO_PI * nbin)
            if b >= nbin:
                b = nbin - 1
            hits[g, circ_bin[ci] + b] = 1
    d2 = (x - sx) * (x - sx) + (y - sy) * (y - sy)
    if d2 > LAP_AWAY * LAP_AWAY:
        st[L_AWAY, g] = 1.0
    elif st[L_AWAY, g] != 0.0 and d2 < LAP_RADIUS * LAP_RADIUS and np.isnan(st[L_LAP, g]):
        st[L_LAP, g] = t
    near = not crashed and (front < crash_thr or left < crash_thr or right < crash_thr or back < crash_thr)
    if near:
        st[L_CRASHED, g] = 1.0
        st[L_CRASH_T, g] = t
    return near


@_STEP
def _seen(st, ring, g, k, sense_lat, pert, near):
    """Step 3 for live lane g: the readings its controller sees into st[L_SF..L_SB], the latest, or with
    sensing latency (`pert`) those of `sense_lat` ticks ago (before tick `sense_lat`: tick 0's), kept in
    ring[g]; and the crash test's outcome `near` into st[L_NEAR]."""
    sf = st[L_NF, g]
    sl = st[L_NL, g]
    sr = st[L_NR, g]
    sb = st[L_NB, g]
    if pert:
        slot = 7 * (k % (LATENCY_MAX + 1))
        ring[g, slot] = sf
        ring[g, slot + 1] = sl
        ring[g, slot + 2] = sr
        ring[g, slot + 3] = sb
        old = 7 * ((k - sense_lat) % (LATENCY_MAX + 1)) if k >= sense_lat else 0
        sf = ring[g, old]
        sl = ring[g, old + 1]
        sr = ring[g, old + 2]
        sb = ring[g, old + 3]
    st[L_SF, g] = sf
    st[L_SL, g] = sl
    st[L_SR, g] = sr
    st[L_SB, g] = sb
    st[L_NEAR, g] = 1.0 if near else 0.0


@_STEP
def _walk_trees(st, cstate, sens, ctrls, n, prog):
    """Step 4 for behavior trees: every live lane's tree ticked once over its sensor vector sens[g], its leaf
    program from prog.entry[ctrls[g]] on (gebt.sim.compile: `pc = on_success[pc] if leaf_ok(pc) else
    on_failure[pc]`); the command it leaves (or the one held in cstate[g, 0:2]) into st[L_UC..L_RC]. The
    walks run back to back, lane after lane: faster than between the other steps' branches."""
    p_kind = prog.kind
    p_sensor = prog.sensor
    p_a = prog.a
    p_b = prog.b
    p_ok = prog.on_success
    p_ko = prog.on_failure
    p_entry = prog.entry
    for g in range(n):
        if st[L_LIVE, g] == 0.0:
            continue
        speed = cstate[g, 0]
        yaw = cstate[g, 1]
        pc = p_entry[ctrls[g]]
        while pc >= 0:
            kk = p_kind[pc]
            if kk == ACTION:
                speed = p_a[pc]
                yaw = p_b[pc]
                pc = p_ok[pc]
            else:
                val = sens[g, p_sensor[pc]]
                if kk == LESS:
                    ok = val < p_a[pc]
                else:  # GREATER
                    ok = val > p_a[pc]
                pc = p_ok[pc] if ok else p_ko[pc]
        cstate[g, 0] = speed
        cstate[g, 1] = yaw
        st[L_UC, g] = speed
        st[L_VC, g] = 0.0
        st[L_RC, g] = yaw


@_STEP
def _command(st, ring, g, k, cmd_lat, speed_gain, yaw_gain):
    """Step 5a for live lane g under perturbation: the command the drone acts on into st[L_UC..L_RC], the one
    chosen `cmd_lat` ticks ago x the gains (kept in ring[g]; before it arrives the start command, at rest)."""
    slot = 7 * (k % (LATENCY_MAX + 1))
    ring[g, slot + 4] = st[L_UC, g]
    ring[g, slot + 5] = st[L_VC, g]
    ring[g, slot + 6] = st[L_RC, g]
    if k >= cmd_lat:
        old = 7 * ((k - cmd_lat) % (LATENCY_MAX + 1))
        st[L_UC, g] = ring[g, old + 4] * speed_gain
        st[L_VC, g] = ring[g, old + 5] * speed_gain
        st[L_RC, g] = ring[g, old + 6] * yaw_gain
    else:
        st[L_UC, g] = 0.0
        st[L_VC, g] = 0.0
        st[L_RC, g] = 0.0


@_STEP
def _record(traj, k, t, st, rays, g, uc, vc, rc):
    """Tick k of the recorded lane g into traj[k, 0:18] (TRAJ_COLUMNS up to cmd_r: the state at the tick's
    start, the true and the seen ranges, the command (uc, vc, rc) its controller chose); `_halt` and `_move`
    write the fitness and collision columns."""
    traj[k, 0] = t
    traj[k, 1] = st[L_X, g]
    traj[k, 2] = st[L_Y, g]
    traj[k, 3] = st[L_PSI, g]
    traj[k, 4] = st[L_U, g]
    traj[k, 5] = st[L_V, g]
    traj[k, 6] = st[L_R, g]
    traj[k, 7] = rays[R_FRONT, g]
    traj[k, 8] = rays[R_LEFT, g]
    traj[k, 9] = rays[R_RIGHT, g]
    traj[k, 10] = rays[R_BACK, g]
    traj[k, 11] = st[L_SF, g]
    traj[k, 12] = st[L_SL, g]
    traj[k, 13] = st[L_SR, g]
    traj[k, 14] = st[L_SB, g]
    traj[k, 15] = uc
    traj[k, 16] = vc
    traj[k, 17] = rc


@_STEP
def _rest(st, traj, g, k, record):
    """Lane g at rest where it is this tick (no motion applied: u, v, r and the heading step zero), its
    fitness and no collision recorded."""
    st[L_U, g] = 0.0
    st[L_V, g] = 0.0
    st[L_R, g] = 0.0
    st[L_YAW_STEP, g] = 0.0
    if record:
        traj[k, 18] = st[L_FITNESS, g]
        traj[k, 19] = 0.0


@_STEP
def _halt(st, traj, g, k, crash, crash_thr, record):
    """Step 5a for live lane g: the crash models' halt. Under CRASH_STOP a lane whose true range fell below the
    threshold this tick (st[L_NEAR]) stops for good; under CRASH_HOLD a tick whose smallest seen reading is
    at most `crash_thr` applies no motion (position and heading kept). A halted lane is at rest and does
    not move this tick (st[L_MOVE] = 0; else 1). Returns 1 when the lane's flight ended, else 0."""
    st[L_MOVE, g] = 1.0
    halt = crash == CRASH_STOP and st[L_NEAR, g] != 0.0
    if crash == CRASH_HOLD:
        halt = min(min(st[L_SF, g], st[L_SL, g]), min(st[L_SR, g], st[L_SB, g])) <= crash_thr
    if not halt:
        return 0
    st[L_MOVE, g] = 0.0
    _rest(st, traj, g, k, record)
    if crash == CRASH_STOP:
        st[L_LIVE, g] = 0.0
        return 1
    return 0


@_STEP
def _respond(st, dyn, n, kv, kr, dt):
    """Step 5b, every lane at once (it vectorises; lanes that do not move leave `dyn` unread): the first-order
    response of u, v (rate kv) and r (rate kr) to the command, clipped to V_MAX and R_MAX; theta, the heading
    turned since the turn direction last changed, and the turn's sign; the heading step and the new heading
    in (-pi, pi], into dyn[D_*]."""
    for g in range(n):
        u = st[L_U, g]
        v = st[L_V, g]
        r = _clip(st[L_R, g] + kr * (st[L_RC, g] - st[L_R, g]) * dt, -R_MAX, R_MAX)
        dyn[D_U, g] = _clip(u + kv * (st[L_UC, g] - u) * dt, -V_MAX, V_MAX)
        dyn[D_V, g] = _clip(v + kv * (st[L_VC, g] - v) * dt, -V_MAX, V_MAX)
        dyn[D_R, g] = r
        pos = r > 0.0
        neg = r < 0.0
        theta = st[L_THETA, g]
        turn_sign = st[L_TURN, g]
        base = 0.0 if (pos & (turn_sign < 0.0)) | (neg & (turn_sign > 0.0)) else theta
        dyn[D_THETA, g] = base + r * dt if pos else (base - r * dt if neg else theta)
        dyn[D_TURN, g] = 1.0 if pos else (-1.0 if neg else turn_sign)
        yaw_step = r * dt
        dyn[D_YAW_STEP, g] = yaw_step
        psi = st[L_PSI, g] + yaw_step
        dyn[D_PSI, g] = psi - TWO_PI if psi > math.pi else (psi + TWO_PI if psi <= -math.pi else psi)


@_STEP
def _move(st, dyn, traj, g, k, t, dt, crash, record, draw_drift, drift, gx, gy, seg, il2, s0, s1, circ, c0, c1):
    """Step 5c for live lane g that moves: the new heading's cos and sin, the move by the new velocity (plus
    the flow deck's drift, drift x (gx, gy), when it draws) and its collision test, then the lane's new state
    from `dyn`. Under CRASH_PREDICT a move whose line, continued PREDICT_HORIZON, meets an obstacle is not
    made (the lane rests, as under hold). A blocked move leaves the lane where it was at rest; a collision
    counts when contact begins, and contact ends `contact_release` clear of everything; under CRASH_STOP the
    touch ends the flight at the pose it came from. Returns 1 when the lane's flight ended, else 0."""
    x = st[L_X, g]
    y = st[L_Y, g]
    u = dyn[D_U, g]
    v = dyn[D_V, g]
    r = dyn[D_R, g]
    psi = dyn[D_PSI, g]
    contact = st[L_CONTACT, g] != 0.0
    free = st[L_FREE, g]
    bump = 0.0
    ended = 0
    c = math.cos(psi)  # also the next tick's sensing direction
    s = math.sin(psi)
    vx = c * u - s * v
    vy = s * u + c * v
    if crash == CRASH_PREDICT:
        # upstream Swarmulator's rule; within the known free distance nothing can be met
        reach = dt + PREDICT_HORIZON
        ahead = math.sqrt(vx * vx + vy * vy) * reach
        if not ahead < free - SAFE_MARGIN and _sweep_blocked(
                x, y, x + vx * reach, y + vy * reach, seg, il2, s0, s1, circ, c0, c1):
            _rest(st, traj, g, k, record)  # frozen as under hold: position and heading stay, theta is not turned
            return 0
    mx = vx * dt
    my = vy * dt
    if draw_drift:  # flow-deck drift: a random walk added to the motion (world frame)
        mx += drift * gx
        my += drift * gy
    step = math.sqrt(mx * mx + my * my)
    if step < free - SAFE_MARGIN and not contact:  # far from everything: surely free (exact skip)
        x += mx
        y += my
        st[L_DISTANCE, g] += step
        free -= step
    else:
        blocked, free_there = _check(x + mx, y + my, seg, il2, s0, s1, circ, c0, c1)
        if blocked:
            u = 0.0
            v = 0.0
            if not contact:
                st[L_COLLISIONS, g] += 1.0
                bump = 1.0
            contact = True
            if st[L_CRASHED, g] == 0.0:
                st[L_CRASHED, g] = 1.0
                st[L_CRASH_T, g] = t
            if crash == CRASH_STOP:  # the touch ends the flight at the pose and heading it came from
                r = 0.0
                psi = st[L_PSI, g]
                st[L_LIVE, g] = 0.0
                ended = 1
        else:
            x += mx
            y += my
            st[L_DISTANCE, g] += step
            free = free_there
            # a contact lasts until the drone is clear of everything by `contact_release`, so a drone
            # scraping or pushing against an obstacle counts one collision, not one per creeping step
            if free_there > contact_release(dt):
                contact = False
    if record:
        traj[k, 18] = st[L_FITNESS, g]
        traj[k, 19] = bump
    st[L_X, g] = x
    st[L_Y, g] = y
    st[L_COS, g] = c
    st[L_SIN, g] = s
    st[L_PSI, g] = psi
    st[L_U, g] = u
    st[L_V, g] = v
    st[L_R, g] = r
    st[L_THETA, g] = dyn[D_THETA, g]
    st[L_TURN, g] = dyn[D_TURN, g]
    st[L_CONTACT, g] = 1.0 if contact else 0.0
    st[L_FREE, g] = free
    st[L_YAW_STEP, g] = dyn[D_YAW_STEP, g]
    return ended


@_BLOCK
def _finish(st, hits, results, g, end_term):
    """Lane g's results (columns RES_*) after the flight: its fitness plus the task's end term, collisions,
    band time, distance, the share of the outline followed, lap time, final pose and crash time."""
    covered = 0
    for i in range(hits.shape[1]):
        covered += hits[g, i]
    results[g, RES_FITNESS] = st[L_FITNESS, g] + end_term
    results[g, RES_COLLISIONS] = st[L_COLLISIONS, g]
    results[g, RES_BAND] = st[L_BAND, g]
    results[g, RES_DISTANCE] = st[L_DISTANCE, g]
    results[g, RES_COVERAGE] = covered / hits.shape[1] if hits.shape[1] > 0 else 0.0
    results[g, RES_LAP] = st[L_LAP, g]
    results[g, RES_X] = st[L_X, g]
    results[g, RES_Y] = st[L_Y, g]
    results[g, RES_PSI] = st[L_PSI, g]
    results[g, RES_CRASH_T] = st[L_CRASH_T, g]


def _fly(prog, params, pack, j, ctrls, settings, traj, scratch):
    """Fly controllers ctrls[0..n-1] on map j together, tick by tick, each step of the tick for every lane
    before the next (the steps above, in the order of the module docstring). Compiled by `_flyer` only, for
    given TASK, KIND, PERTURBED and RECORDED (globals of its copy; see "Specialisations" above), without
    numba's runtime (it allocates nothing: its arrays come from the caller, see "Reference counts").

    prog : Program, the trees' leaf programs (KIND == CTRL_BT; else empty)
    params : (controllers, width) float64, each controller's parameter row (SGBA's)
    pack : MapPack, the maps; j : int, the map flown
    ctrls : (n,) int64, lane g flies controller ctrls[g]
    settings : Settings
    traj : the recorded flight when RECORDED (n == 1), else (0, N_TRAJ)
    scratch : Scratch of n lanes, zeroed (task_out NaN); results[g] and task_out[g] get lane g's results"""
    seg, il2, seg_bin, seg_nb, seg_two, circ, circ_bin, circ_nb, map_seg, map_circ, _, starts, keys = pack
    n_ticks, dt, sigma, crash, crash_thr, period, perturb, sensing = settings
    st, rays, dyn, hits, tstate, cstate, sens, ring, results, task_out = scratch
    n = ctrls.shape[0]
    cast = st.shape[1]
    s0 = map_seg[j]
    s1 = map_seg[j + 1]
    c0 = map_circ[j]
    c1 = map_circ[j + 1]
    record = RECORDED
    pert = PERTURBED
    sx = starts[j, 0]  # the start pose, every lane's
    sy = starts[j, 1]
    state = keys[j]  # the map's noise stream
    weight = dt / FITNESS_DT
    _start(st, n, sx, sy, starts[j, 2], seg, il2, s0, s1, circ, c0, c1)
    for g in range(n):
        task_init(tstate[g])
        if KIND == CTRL_SGBA_NAV:
            sgba_nav_init(cstate[g], params[ctrls[g]])
    if pert:  # (a branch of PERTURBED's: a nominal copy compiles no draws)
        (pstate, cmd_lat, sense_lat, bias, scale, dropout, yaw_gain, speed_gain, kv, kr, drift, draw_dropout,
         draw_drift) = _perturbation(perturb, state, dt)
    else:
        (pstate, cmd_lat, sense_lat, bias, scale, dropout, yaw_gain, speed_gain, kv, kr, drift, draw_dropout,
         draw_drift) = _nominal(state)
    live = n
    for k in range(n_ticks):
        if live == 0:
            break
        t = k * dt
        fresh = period == 1 or k % period == 0
        state, pstate, normals, gt, uniforms, gx, gy = _draws(state, pstate, fresh, sigma, TASK_NORMALS,
                                                              draw_dropout, draw_drift)
        # 1. true ranges, and the task's geometry
        _true_ranges(st, rays, n, cast, seg, s0, s1, circ, c0, c1)
        task_geometry(seg, s0, s1, sx, sy, st, cast, rays)
        # 2. the task's fitness on the state the sensors see
        task_fitness(k, n_ticks, n, weight, st, rays, starts, j, tstate)
        # 3. the noisy readings (every `period` ticks, held in between)
        if fresh:
            _readings(st, rays, n, sigma, normals, scale, bias, dropout, draw_dropout, uniforms, pert)
        # 2.-3. per lane: the metrics, the readings the controller sees and the task's sensors
        for g in range(n):
            if st[L_LIVE, g] == 0.0:
                continue
            near = _metrics(st, rays, hits, g, t, dt, sx, sy, crash_thr, seg, seg_bin, seg_nb, seg_two, circ,
                            circ_bin, circ_nb)
            _seen(st, ring, g, k, sense_lat, pert, near)
            task_sensors(k, n_ticks, dt, st[L_SF, g], st[L_SL, g], st[L_SR, g], st[L_X, g], st[L_Y, g],
                         st[L_PSI, g], st[L_YAW_STEP, g], starts[j], gt, rays[R_TASK, g], tstate[g], sens[g],
                         sensing)
        # 4. controllers
        if KIND == CTRL_BT:
            _walk_trees(st, cstate, sens, ctrls, n, prog)
        else:
            for g in range(n):
                if st[L_LIVE, g] != 0.0:
                    st[L_UC, g], st[L_VC, g], st[L_RC, g] = _control(
                        KIND, ctrls[g], params, cstate[g], sens[g], st[L_SF, g], st[L_SL, g], st[L_SR, g],
                        st[L_SB, g], st[L_PSI, g], st[L_X, g], st[L_Y, g], t, dt)
        # 5a. per lane: the command's latency, the recording, the crash models' halt
        for g in range(n):
            if st[L_LIVE, g] == 0.0:
                continue
            uc = st[L_UC, g]
            vc = st[L_VC, g]
            rc = st[L_RC, g]
            if pert:
                _command(st, ring, g, k, cmd_lat, speed_gain, yaw_gain)
            if record:
                _record(traj, k, t, st, rays, g, uc, vc, rc)
                if traj.shape[1] > task_record(sens[g], traj, k):
                    traj[k, traj.shape[1] - 1] = cstate[g, 0]  # the controller's discrete state
            live -= _halt(st, traj, g, k, crash, crash_thr, record)
        # 5b. the response, every lane at once
        _respond(st, dyn, n, kv, kr, dt)
        # 5c. per lane that moves: the move and its collision test
        for g in range(n):
            if st[L_LIVE, g] != 0.0 and st[L_MOVE, g] != 0.0:
                live -= _move(st, dyn, traj, g, k, t, dt, crash, record, draw_drift, drift, gx, gy, seg, il2, s0,
                              s1, circ, c0, c1)
    for g in range(n):
        _finish(st, hits, results, g, task_final(tstate[g], dt, task_out[g]))


GROUP_MAX = 32  # episodes a lockstep group: enough lanes for the vectorised cast, few enough for the cache
GROUP_MIN = 8  # a map's episodes are cut into smaller groups (down to this) when there are fewer than threads


def _groups(ep_map, n_maps, group_max, threads):
    """The episodes in lockstep groups: `order` (the episode indices, map by map, each map's in batch order)
    and group g = order[bounds[g]:bounds[g + 1]], all on one map. Each map's episodes are cut into near-equal
    groups of at most `group_max`, into more (down to GROUP_MIN episodes, or `group_max` when smaller) while
    there are fewer groups than `threads`."""
    count = np.bincount(ep_map, minlength=n_maps).astype(np.int64)
    size = group_max
    floor = min(GROUP_MIN, group_max)
    while True:
        n_groups = int(((count + size - 1) // size).sum())
        if n_groups >= threads or size <= floor:
            break
        size = max(floor, size // 2)
    order = np.argsort(ep_map, kind="stable").astype(np.int64)
    parts = (count + size - 1) // size
    used = parts > 0
    parts, count = parts[used], count[used]
    # near-equal parts: the first count % parts of a map's get one more
    within = np.arange(n_groups) - np.repeat(np.cumsum(parts) - parts, parts)
    sizes = np.repeat(count // parts, parts) + (within < np.repeat(count % parts, parts))
    return order, np.concatenate(([0], np.cumsum(sizes))).astype(np.int64)


class Scratch(NamedTuple):
    """A group's scratch arrays for `_fly` (n lanes, `cast` of them cast: n, or VECTOR_MIN for a small group)."""

    st: np.ndarray  # (N_LANE, cast): the lanes' state, row L_* (see above)
    rays: np.ndarray  # (N_RAYS, cast): the tick's rays, row R_*
    dyn: np.ndarray  # (N_DYN, n): the dynamics' new values, row D_*
    hits: np.ndarray  # (n, the map's outline bins) uint8: bins followed within the band
    tstate: np.ndarray  # (n, TSTATE_SIZE): the task's state per lane
    cstate: np.ndarray  # (n, CSTATE_SIZE): the controller's state per lane (a tree's: the command held)
    sens: np.ndarray  # (n, N_SENSORS_MAX): the sensor vector the controller reads
    ring: np.ndarray  # (n, 7 (LATENCY_MAX + 1)) when perturbed, else (n, 0): the latencies' past readings, commands
    results: np.ndarray  # (n, N_RESULTS): per lane, columns RES_*
    task_out: np.ndarray  # (n, N_TASK_OUT): the task's per-episode outputs (NaN where it has fewer)


@njit(cache=True)
def _scratch(n, nbins, pert):
    """A group's `Scratch` of n lanes: zeros, but task_out NaN. (All by one np.zeros: each numpy constructor
    and dtype is a compile of its own.)"""
    cast = VECTOR_MIN if PAD_MIN <= n < VECTOR_MIN else n  # the lanes `_sense` casts (st and rays' width)
    task_out = np.zeros((n, N_TASK_OUT))
    for i in range(n):
        for c in range(N_TASK_OUT):
            task_out[i, c] = np.nan
    return Scratch(np.zeros((N_LANE, cast)), np.zeros((N_RAYS, cast)), np.zeros((N_DYN, n)),
                   np.zeros((n, nbins), np.uint8),
                   np.zeros((n, TSTATE_SIZE)), np.zeros((n, CSTATE_SIZE)), np.zeros((n, N_SENSORS_MAX)),
                   np.zeros((n, 7 * (LATENCY_MAX + 1) if pert else 0)), np.zeros((n, N_RESULTS)), task_out)


# --- the records passed whole from gebt.sim.simulation to `_fly` --------------------------------------------


class MapPack(NamedTuple):
    """Maps packed into flat arrays (`pack_maps`): map j's segments are rows map_seg[j]:map_seg[j + 1] of the
    segment arrays, its circles rows map_circ[j]:map_circ[j + 1] of the circle arrays."""

    seg: np.ndarray  # (segments, 4): x0, y0, ex, ey (the direction vector)
    il2: np.ndarray  # (segments,): 1 / |e|^2
    seg_bin: np.ndarray  # (segments,) int64: the segment's first outline bin (of its map's)
    seg_nb: np.ndarray  # (segments,) int64: its bins per face
    seg_two: np.ndarray  # (segments,) int64: 1 for an obstacle (two faces), 0 for a room wall (one)
    circ: np.ndarray  # (circles, 3): cx, cy, r
    circ_bin: np.ndarray  # (circles,) int64: the circle's first outline bin
    circ_nb: np.ndarray  # (circles,) int64: its bins
    map_seg: np.ndarray  # (maps + 1,) int64
    map_circ: np.ndarray  # (maps + 1,) int64
    map_nbins: np.ndarray  # (maps,) int64: outline bins per map
    starts: np.ndarray  # (maps, MAP_ROW_WIDTH): the start pose (x, y, psi), then the task's map data
    keys: np.ndarray  # (maps,) uint64: the first state of each map's noise stream

    @property
    def geo(self) -> tuple:
        """The geometry arrays (seg .. circ_nb), as the kernel's arguments were before MapPack was passed whole."""
        return tuple(self[:8])


class Settings(NamedTuple):
    """An episode's settings as the kernel reads them (gebt.sim.simulation checks them)."""

    n_ticks: int  # ticks flown
    dt: float  # s a tick
    sigma: float  # m, the rangers' Gaussian noise
    crash: int  # the crash model, CRASH_*
    crash_threshold: float  # m
    period: int  # ticks between fresh sensor readings (1: every tick)
    perturb: np.ndarray  # (2 N_PERTURB,) or (0,): gebt.sim.perturb.Perturbation.array, empty when nominal
    sensing: np.ndarray  # the task's sensing settings (`Task.sensing_row`; empty for wall-following)


class Results(NamedTuple):
    """Per-episode results of `run_batch` (and of `run_recorded`, its one episode), arrays of n episodes."""

    fitness: np.ndarray
    collisions: np.ndarray  # int64
    band_time: np.ndarray  # s
    distance: np.ndarray  # m
    coverage: np.ndarray  # 0..1
    lap_time: np.ndarray  # s, NaN: no lap
    final_pose: np.ndarray  # (n, 3): x, y, psi
    crash_time: np.ndarray  # s, NaN: no crash
    task_out: np.ndarray  # (n, N_TASK_OUT): the task's outputs, NaN where the task has none


def _results(res: np.ndarray, task_out: np.ndarray) -> Results:
    column = lambda c: np.ascontiguousarray(res[:, c])  # noqa: E731
    return Results(column(RES_FITNESS), res[:, RES_COLLISIONS].astype(np.int64), column(RES_BAND),
                   column(RES_DISTANCE), column(RES_COVERAGE), column(RES_LAP),
                   np.ascontiguousarray(res[:, RES_X:RES_PSI + 1]), column(RES_CRASH_T), task_out)


# --- the compiled entry points -------------------------------------------------------------------------
# `_fly` is compiled for each (task, controller kind, perturbed, recorded) a run needs, as a C callback
# (`_flyer`) in whose globals TASK, KIND, PERTURBED and RECORDED are constants, so numba prunes the other
# tasks' hooks, the other controllers and the unused perturbation and recording code before typing them: a
# nominal wall-following evolution compiles only the tree path. The batch and recorded runners take the
# callback as an argument and call it through its address: they are compiled once for all, and do not link
# `_fly`'s code into their own (numba re-optimises and re-generates a linked callee's code in every caller, and
# a parallel loop's gufunc adds three such callers).

_T = numba.types


def _a1(dtype):
    return _T.Array(dtype, 1, "C")


_F2 = _T.Array(_T.float64, 2, "C")
_I1 = _a1(_T.int64)
PROGRAM_TYPE = _T.NamedTuple((_a1(_T.int8), _a1(_T.int32), _a1(_T.float64), _a1(_T.float64), _a1(_T.int32),
                              _a1(_T.int32), _a1(_T.int32)), Program)
MAP_PACK_TYPE = _T.NamedTuple((_F2, _a1(_T.float64), _I1, _I1, _I1, _F2, _I1, _I1, _I1, _I1, _I1, _F2,
                               _a1(_T.uint64)), MapPack)
SETTINGS_TYPE = _T.NamedTuple((_T.int64, _T.float64, _T.float64, _T.int64, _T.float64, _T.int64,
                               _a1(_T.float64), _a1(_T.float64)), Settings)
SCRATCH_TYPE = _T.NamedTuple((_F2, _F2, _F2, _T.Array(_T.uint8, 2, "C"), _F2, _F2, _F2, _F2, _F2, _F2), Scratch)
# `_fly`'s arguments: prog, params, pack, j, ctrls, settings, traj, scratch
FLY_ARGS = (PROGRAM_TYPE, _F2, MAP_PACK_TYPE, _T.int64, _I1, SETTINGS_TYPE, _F2, SCRATCH_TYPE)

_FLYERS: dict = {}
_FLYERS_LOCK = threading.Lock()


def task_hooks(task: int) -> TaskHooks:
    """The kernel hooks of the registered task whose kernel id is `task` (gebt.tasks)."""
    from ..tasks import task_of_kernel_id

    return task_of_kernel_id(task).hooks


def _flyer_callback(task: int, kind: int, perturbed: bool, recorded: bool):
    """`_fly` for (task, kind, perturbed, recorded) as a C callback, neither compiled nor loaded yet: the
    constants, and the task's hooks (`task_hooks`) as its `task_*` globals. Its own qualified name gives it its
    own file in numba's cache, whose index key is otherwise the same for all; it is keyed on the files of this
    module's and the task module's imports (gebt.sim.numba_cache). A task defined outside gebt (a test's, a
    user's) is compiled afresh each run: its file's name could be anyone's."""
    import types

    from numba.core.ccallback import CFunc

    task, kind, perturbed, recorded = int(task), int(kind), bool(perturbed), bool(recorded)
    hooks = task_hooks(task)
    constants = {"TASK": task, "KIND": kind, "PERTURBED": perturbed, "RECORDED": recorded,
                 "task_init": hooks.init, "task_geometry": hooks.geometry, "task_fitness": hooks.fitness,
                 "task_sensors": hooks.sensors, "task_final": hooks.final, "task_record": hooks.record,
                 "TASK_NORMALS": int(hooks.normals)}
    source = types.FunctionType(_fly.__code__, {**globals(), **constants}, "_fly")
    source.__qualname__ = f"_fly_task{task}_kind{kind}_p{int(perturbed)}_r{int(recorded)}"
    cb = CFunc(source, (FLY_ARGS, _T.void), locals={}, options={"_nrt": False})
    module = hooks.init.py_func.__module__
    if module.partition(".")[0] == __name__.partition(".")[0]:
        cb.enable_caching()
        numba_cache.key(cb, __name__, module)
    return cb


def _flyer(task: int, kind: int, perturbed: bool, recorded: bool):
    """`_fly` for (task, kind, perturbed, recorded), compiled or loaded from numba's cache on first use."""
    key = (int(task), int(kind), bool(perturbed), bool(recorded))
    hooks = task_hooks(key[0])  # a task registered anew under an old id gets its own copy
    with _FLYERS_LOCK:
        cb = _FLYERS.get((*key, hooks))
        if cb is None:
            cb = _flyer_callback(*key)
            cb.compile()
            _FLYERS[(*key, hooks)] = cb
    return cb


def flyer_cached(task: int, kind: int, perturbed: bool = False, recorded: bool = False) -> bool:
    """Whether numba's cache holds `_fly` for (task, kind, perturbed, recorded) for this source (numba's cache
    internals; False for a task that is not cached)."""
    cb = _flyer_callback(task, kind, perturbed, recorded)
    if type(cb._cache).__name__ == "NullCache":
        return False
    index = cb._cache._cache_file._load_index()
    return cb._cache._index_key(cb._sig, cb._targetdescr.target_context.codegen()) in index


def _c(a, dtype):
    """`a` as the callback's signature needs it: C-contiguous, writeable, of `dtype` (a copy only if not)."""
    return np.require(a, dtype, ("C", "W"))


def _typed(record, record_type):
    """A NamedTuple's arrays and numbers as `record_type` (a numba NamedTuple type) needs them."""
    return record_type.instance_class(*(_c(v, t.dtype.name) if isinstance(t, _T.Array)
                                        else int(v) if t == _T.int64 else float(v)
                                        for v, t in zip(record, record_type.types)))


def run_batch(task, kind, prog, params, pack, ep_ctrl, ep_map, settings, group_max=GROUP_MAX):
    """Fly episodes e = (controller ep_ctrl[e], map ep_map[e]): `prog` the trees' compiled `Program` (kind
    CTRL_BT; else empty), `params` one row per controller, `pack` the maps' `MapPack`, `settings` the
    episodes' `Settings`. Returns `Results`. The episodes of a map fly in lockstep groups of up to `group_max`
    (`_groups`, for numba's current thread count; 1: each alone); an episode's results do not depend on its
    group."""
    settings = _typed(settings, SETTINGS_TYPE)
    fly = _flyer(task, kind, settings.perturb.shape[0] > 0, False)
    ep_map = _c(ep_map, np.int64)
    pack = _typed(pack, MAP_PACK_TYPE)
    order, bounds = _groups(ep_map, pack.keys.shape[0], max(1, group_max), numba.get_num_threads())
    n = ep_map.shape[0]
    results = np.empty((n, N_RESULTS))
    task_out = np.empty((n, N_TASK_OUT))
    with numba.parallel_chunksize(1):  # the groups handed out one at a time: their costs differ by map
        _run_groups(fly, _typed(prog, PROGRAM_TYPE), _c(params, np.float64), pack, _c(ep_ctrl, np.int64), ep_map,
                    settings, order, bounds, results, task_out)
    return _results(results, task_out)


@njit(cache=True, parallel=True)
def _run_groups(fly, prog, params, pack, ep_ctrl, ep_map, settings, order, bounds, results, task_out):
    """`run_batch`'s kernel: group g is the episodes order[bounds[g]:bounds[g + 1]], all on one map; episode e's
    results (N_RESULTS) go to results[e], its task outputs to task_out[e]."""
    no_traj = np.empty((0, N_TRAJ))
    for grp in prange(bounds.shape[0] - 1):
        eps = order[bounds[grp]:bounds[grp + 1]]
        j = ep_map[eps[0]]
        scratch = _scratch(eps.shape[0], pack.map_nbins[j], settings.perturb.shape[0] > 0)
        fly(prog, params, pack, j, ep_ctrl[eps], settings, no_traj, scratch)
        res = scratch.results
        out = scratch.task_out
        for g in range(eps.shape[0]):
            for c in range(N_RESULTS):  # element by element: a row copy compiles a shape check and its message
                results[eps[g], c] = res[g, c]
            for c in range(N_TASK_OUT):
                task_out[eps[g], c] = out[g, c]


def run_recorded(task, kind, ctrl, prog, params, pack, settings, traj) -> Results:
    """One episode (controller ctrl on map 0 of the pack) writing every tick into traj (n_ticks, N_TRAJ + the
    task's columns [+ 1]); under CRASH_STOP the rows after the crash tick stay as they were. Returns its
    `Results` (arrays of one)."""
    if traj.dtype != np.float64 or not traj.flags.c_contiguous or not traj.flags.writeable:  # written in place
        raise ValueError("traj must be a writeable C-contiguous float64 array")
    settings = _typed(settings, SETTINGS_TYPE)
    fly = _flyer(task, kind, settings.perturb.shape[0] > 0, True)
    pack = _typed(pack, MAP_PACK_TYPE)
    scratch = _run_recorded(fly, int(ctrl), _typed(prog, PROGRAM_TYPE), _c(params, np.float64), pack, settings,
                            traj)
    return _results(scratch.results, scratch.task_out)


@njit(cache=True)
def _run_recorded(fly, ctrl, prog, params, pack, settings, traj):
    """`run_recorded`'s kernel: its group of one's `Scratch`, results filled in."""
    scratch = _scratch(1, pack.map_nbins[0], settings.perturb.shape[0] > 0)
    fly(prog, params, pack, 0, np.full(1, ctrl, np.int64), settings, traj, scratch)
    return scratch


# --- packing ---------------------------------------------------------------------------------------------


def outline_bins(m: Map) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray, int]:
    """Per segment: first bin, bins per face, faces (2 for obstacles, 1 for room walls); per circle: first
    bin and bins; the map's bin count."""
    lengths = np.hypot(m.segments[:, 2] - m.segments[:, 0], m.segments[:, 3] - m.segments[:, 1])
    seg_nb = np.maximum(1, np.ceil(lengths / BIN_LENGTH - 1e-9)).astype(np.int64)
    seg_two = (~m.is_room_wall()).astype(np.int64)
    seg_size = seg_nb * (1 + seg_two)
    seg_bin = np.concatenate([[0], np.cumsum(seg_size)[:-1]]).astype(np.int64) if len(seg_size) else seg_nb
    circ_nb = np.maximum(1, np.ceil(TWO_PI * m.circles[:, 2] / BIN_LENGTH - 1e-9)).astype(np.int64)
    base = int(seg_size.sum())
    circ_bin = (base + np.concatenate([[0], np.cumsum(circ_nb)[:-1]])).astype(np.int64) if len(circ_nb) else circ_nb
    return seg_bin, seg_nb, seg_two, circ_bin, circ_nb, base + int(circ_nb.sum())


def _map_row(m: Map) -> list[float]:
    """The map's row of `starts`: its start pose, then its task's map data (`TaskHooks.map_data`), zeros after."""
    from ..tasks import get_task

    data = list(get_task(m.task).hooks.map_data(m))
    return [*m.start, *data, *[0.0] * (MAP_ROW_WIDTH - 3 - len(data))]


def pack_maps(maps: list[Map], noise_seed: int) -> MapPack:
    """The maps' `MapPack`, their noise streams seeded from `noise_seed`."""
    segs, il2s, sbins, snbs, stwos, circs, cbins, cnbs = [], [], [], [], [], [], [], []
    map_seg, map_circ, nbins = [0], [0], []
    for m in maps:
        s = m.segments
        e = np.column_stack([s[:, 0], s[:, 1], s[:, 2] - s[:, 0], s[:, 3] - s[:, 1]])
        segs.append(e)
        il2s.append(1.0 / (e[:, 2] ** 2 + e[:, 3] ** 2))
        seg_bin, seg_nb, seg_two, circ_bin, circ_nb, total = outline_bins(m)
        sbins.append(seg_bin)
        snbs.append(seg_nb)
        stwos.append(seg_two)
        circs.append(m.circles)
        cbins.append(circ_bin)
        cnbs.append(circ_nb)
        nbins.append(total)
        map_seg.append(map_seg[-1] + len(s))
        map_circ.append(map_circ[-1] + len(m.circles))
    cat = lambda xs, dt, w=None: (np.ascontiguousarray(np.concatenate(xs), dtype=dt) if xs and sum(map(len, xs))  # noqa: E731
                                  else np.zeros((0,) if w is None else (0, w), dt))
    return MapPack(
        cat(segs, np.float64, 4), cat(il2s, np.float64), cat(sbins, np.int64), cat(snbs, np.int64),
        cat(stwos, np.int64), cat(circs, np.float64, 3), cat(cbins, np.int64), cat(cnbs, np.int64),
        np.array(map_seg, np.int64), np.array(map_circ, np.int64), np.array(nbins, np.int64),
        np.array([_map_row(m) for m in maps], np.float64).reshape(-1, MAP_ROW_WIDTH),
        np.array([stream_seed(m.noise_key, noise_seed) for m in maps], np.uint64),
    )


def __getattr__(name):
    # the task ids and d_left's lag this module named before each task module owned its kernel part
    old = {"TASK_WALL_FOLLOWING": ("wall_following", "TASK_ID"), "TASK_NAVIGATION": ("navigation", "TASK_ID"),
           "D_LEFT_LAG": ("wall_following", "CHANGE_LAG")}
    if name in old:
        import importlib

        module, attr = old[name]
        return getattr(importlib.import_module(f"..tasks.{module}", __package__), attr)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


numba_cache.key_on_imports(__name__)  # the modules it inlines are part of its cache key
