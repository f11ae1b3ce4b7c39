"""The numba kernel: flies a batch of episodes (controller i on map j) in one call, in parallel over episodes.

Layout. Maps are packed into flat arrays (`pack_maps`): every map's segments as rows (x0, y0, ex, ey) with
ex, ey the segment's direction vector, their 1/|e|^2, circles as rows (cx, cy, r), and per map the index
ranges into them, the start pose and the noise key. The outline bins of the wall-coverage metric (about
5 cm each; obstacle segments have two faces, room walls one) are numbered per map.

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
fork's rule) a tick whose smallest reading the controller saw is at most `crash_thr` applies no motion at all.
Sensor period: the noisy readings are taken every `period` ticks and held in between (1: every tick).

Perturbations (gebt.perturb; docs/simulator.md#perturbations): `perturb` is one flat float64 array of (lo, hi)
per parameter in gebt.perturb.PARAMS order, empty when every parameter is nominal (then nothing below runs and
the episode is today's, bit for bit). Its draws come from a second splitmix64 stream per episode, seeded from
the noise stream's seed and PERTURB_SALT, so the sensor noise stream is untouched; the draws are a fixed
sequence for a given `perturb` whatever the controller does (common random numbers): at the start one uniform
per ranged parameter, then on every fresh reading 4 dropout uniforms (when dropout's hi > 0) and on every tick
2 drift normals (when drift's hi > 0).

Noise. Each episode has its own splitmix64 counter stream seeded from (map noise key, noise seed) only, so
every controller on a map sees the same noise (common random numbers) and results do not depend on how
episodes are spread over threads. Gaussians come from a ziggurat.

Reference counts. numba counts references to an array each time an inlined function binds it as an
argument (an atomic increment and decrement), and its pruning pass cannot remove the pairs in a loop body
this large: so the tick loop binds as few arrays as it can. The tree's leaf program is unpacked once and
its tick written out in the loop, and wall-following's hooks are called at the call site with only the
arrays they use (with 7 program arrays bound a tick, the kernel was about 25 % slower).

Hooks.
- Tasks: `task` selects the task module (gebt.tasks.wall_following, gebt.tasks.navigation) whose inlined
  hooks `_task_init`, `_task_sensors`, `_task_fitness`, `_task_final` and `_task_record` call; geometry,
  dynamics and controllers are shared. A task keeps its private state (histories, metrics) in `tstate`, its
  per-map data after the start pose in the map's `starts` row, and writes N_TASK_OUT per-episode outputs.
  A task's random draws come after the four rangers' in a fixed number per tick (common random numbers).
- Controllers: `kind` (one per batch) selects the branch in `_control`. CTRL_BT runs the compiled leaf
  program of gebt.compile; CTRL_SGBA the SGBA wall-follower of gebt.sgba. A new controller is one more
  branch there: an njit function from its own module taking its parameter row `params[ctrl]`, its scratch
  state `cstate` (CSTATE_SIZE floats, zero at the start), the noisy ranges, heading and time, and
  returning (u_c, v_c, r_c); plus its kind number below and its entry in gebt.controllers.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np
from numba import njit, prange

from .sgba import NAV_STATE_SIZE, sgba_command, sgba_nav_init, sgba_nav_step
from .sgba import STATE_SIZE as SGBA_STATE_SIZE
from .tasks import navigation as NAV
from .tasks import wall_following as WF
from .world import BODY_RADIUS, Map

# task kernel ids (each task module owns its id and hooks; gebt.tasks binds names to them)
TASK_WALL_FOLLOWING = WF.TASK_ID
TASK_NAVIGATION = NAV.TASK_ID
N_TASK_OUT = len(NAV.METRICS)  # per-episode task outputs (the widest task's; NaN where a task has fewer)

# controller kinds (one branch each in `_control`)
CTRL_BT = 0
CTRL_SGBA = 1  # SGBA's wall-follower (gebt.sgba): params row = SGBAParams.array(), cstate = its state row
CTRL_SGBA_NAV = 2  # the full SGBA (gebt.sgba, navigation): params row = SGBANavParams.array()
CONTROLLER_KINDS = {CTRL_BT: "behavior tree", CTRL_SGBA: "SGBA wall-follower", CTRL_SGBA_NAV: "SGBA navigator"}

K_V = 2.0  # 1/s, speed response (Swarmulator's particle model)
K_R = 10.0  # 1/s, yaw-rate response
V_MAX = 1.0
R_MAX = 3.0
RANGE_MAX = 4.0
CULL = RANGE_MAX + 1e-9  # m: _sense skips segments wholly farther than this in x or in y
D_LEFT_LAG = WF.CHANGE_LAG  # ticks
FITNESS_DT = 0.05  # fitness increments are weighted by dt / FITNESS_DT
BIN_LENGTH = 0.05  # m, wall-coverage outline bins
LAP_AWAY = 1.0  # m, a lap starts counting once the drone is this far from the start
LAP_RADIUS = 0.3  # m, and ends when it is back this close
BAND = (0.2, 0.6)  # m, the wall-following band on the left

# perturbation parameters: their row in the `perturb` array (gebt.perturb.PARAMS has the same order)
P_CMD_LATENCY, P_SENSE_LATENCY, P_BIAS, P_SCALE, P_DROPOUT, P_YAW_GAIN, P_SPEED_GAIN, P_KV, P_KR, P_DRIFT = range(10)
N_PERTURB = 10
LATENCY_MAX = 20  # ticks (gebt.perturb refuses more)
PERTURB_SALT = 0x5EED0F9A7B3C2D1E  # the perturbation stream's seed is mix64(noise stream seed ^ this)
U_PERTURB_SALT = np.uint64(PERTURB_SALT)

CONTACT_RELEASE = 0.01  # m of clearance, beyond one full-speed step, that ends a contact

# crash models (gebt.simulation.CRASH_MODELS binds names to them)
CRASH_BLOCK = 0  # a blocked move stops the drone for that tick; it turns and flies on (SPEC 2)
CRASH_STOP = 1  # the first touch or true range below the threshold ends the flight
CRASH_HOLD = 2  # no motion on a tick whose smallest reading seen is at most the threshold (the fork's rule)
CRASH_THRESHOLD = 0.1  # m from the body centre


@njit(cache=True)
def contact_release(dt):
    """Clearance that ends a contact: a blocked move leaves the drone up to one step (V_MAX dt) short of the
    obstacle, so a release within one step would let the same push count twice, depending on millimetres."""
    return V_MAX * dt + CONTACT_RELEASE
SAFE_MARGIN = 1e-9  # m; moves shorter than the known free distance minus this skip the collision test

N_SENSORS_MAX = 8
CSTATE_SIZE = 40
assert SGBA_STATE_SIZE <= CSTATE_SIZE and NAV_STATE_SIZE <= CSTATE_SIZE
TSTATE_SIZE = 48
assert NAV.T_STATE_SIZE <= TSTATE_SIZE and NAV.SENS_RSSI < N_SENSORS_MAX
MAP_ROW_WIDTH = NAV.MAP_ROW + 8  # per map (`starts`): the start pose, then the task's map data (the room edges)

TRAJ_COLUMNS = ("t", "x", "y", "psi", "u", "v", "r",
                "front", "left", "right", "back",
                "front_noisy", "left_noisy", "right_noisy", "back_noisy",
                "cmd_u", "cmd_v", "cmd_r", "fitness", "collision")
N_TRAJ = len(TRAJ_COLUMNS)
# A recorded trajectory has the task's columns after these (Task.record; navigation: the RSSI sample and the
# two direction sensors); one column wider still gets the controller's discrete state after each tick's
# control step, cstate[0], in its last column (the SGBA state code; kinds without states leave whatever
# cstate[0] holds).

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
    whole number of ticks, each equally likely); gebt.perturb.draw is the same in Python."""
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
def _sense(px, py, c, s, seg, s0, s1, circ, c0, c1):
    """The four true ranges from (px, py) at heading (cos, sin) = (c, s), uncapped (inf: no hit): two lines
    cast both ways, front/back along (c, s) and left/right along (-s, c), in one pass over the obstacles.
    Also what the left ray hit: kind (0 none, 1 segment, 2 circle), index and the segment parameter of
    the hit (0..1) or the circle's hit angle (for the coverage bins). A segment lying wholly more than
    RANGE_MAX (+ 1e-9 m for rounding) away in x or in y is skipped: its hits would be capped to RANGE_MAX
    anyway, so a range beyond RANGE_MAX may read inf instead, and the capped ranges and the hit info of a
    left range below RANGE_MAX are exactly as without the skip."""
    ms = -s
    front = np.inf
    back = np.inf
    left = np.inf
    right = np.inf
    hit_kind = 0
    hit_i = -1
    hit_s = 0.0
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
                        hit_kind = 1
                        hit_i = i
                        hit_s = ns / den
                elif t < 0.0:
                    if -t < right:
                        right = -t
    for i in range(c0, c1):
        wx = px - circ[i, 0]
        wy = py - circ[i, 1]
        cc = wx * wx + wy * wy - circ[i, 2] * circ[i, 2]
        for line in range(2):
            if line == 0:
                b = wx * c + wy * s
            else:
                b = wx * ms + wy * c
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
                    hit_kind = 2
                    hit_i = i
                if behind < right:
                    right = behind
    if hit_kind == 2:
        hit_s = math.atan2(py + left * c - circ[hit_i, 1], px + left * ms - circ[hit_i, 0])
    return front, back, left, right, hit_kind, hit_i, hit_s


@njit(cache=True, inline="always")
def _check(px, py, seg, il2, s0, s1, circ, c0, c1):
    """(blocked, free): blocked when the body centre at (px, py) is closer than the body radius to any
    obstacle (the exact SPEC test, on squared distances); free = clearance - body radius, a distance the
    drone can surely move from here without a check."""
    rr = BODY_RADIUS * BODY_RADIUS
    blocked = False
    d2min = np.inf
    for i in range(s0, s1):
        ex = seg[i, 2]
        ey = seg[i, 3]
        wx = px - seg[i, 0]
        wy = py - seg[i, 1]
        s = (wx * ex + wy * ey) * il2[i]
        if s < 0.0:
            s = 0.0
        elif s > 1.0:
            s = 1.0
        qx = wx - s * ex
        qy = wy - s * ey
        q2 = qx * qx + qy * qy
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
def _clip(v, lo, hi):
    if v < lo:
        return lo
    if v > hi:
        return hi
    return v


# --- task hooks: dispatch to the task modules (gebt.tasks.*), which own them -------------------------------


@njit(cache=True, inline="always")
def _task_init(task, tstate):
    if task == TASK_NAVIGATION:
        NAV.init(tstate)


@njit(cache=True, inline="always")
def _task_normals(task):
    """The standard normals a task draws every tick, after the rangers' (navigation: the RSSI sample's)."""
    return 1 if task == TASK_NAVIGATION else 0


@njit(cache=True, inline="always")
def _task_sensors(task, k, n_ticks, dt, front, left, right, x, y, sx, sy, yaw_step, g, seg, s0, s1, tstate, sens):
    """Fill `sens` with the task's sensor vector from the noisy ranges and the task's normal of this tick, g
    (wall-following's hook is called in the loop)."""
    if task == TASK_NAVIGATION:
        NAV.sensors(k, n_ticks // 2, dt, front, left, right, x, y, sx, sy, yaw_step, g, seg, s0, s1, tstate, sens)


@njit(cache=True, inline="always")
def _task_fitness(task, k, n_ticks, front, left, right, v_tot, x, y, sx, sy, starts, j, tstate):
    """The task's fitness increment for tick k (before the dt / 0.05 weight) on true distances and the pose
    at the tick's start, and its unweighted once-only bonus (wall-following's Eq. 1 is called in the loop)."""
    if task == TASK_NAVIGATION:
        return NAV.fitness(k, n_ticks // 2, front, left, right, v_tot, x, y, sx, sy, starts, j, tstate)
    return 0.0, 0.0


@njit(cache=True, inline="always")
def _task_final(task, tstate, dt, out):
    """The task's once-per-episode fitness term at the end; its per-episode outputs into `out`."""
    if task == TASK_NAVIGATION:
        NAV.outputs(tstate, dt, out)
        return NAV.final(tstate)
    return 0.0


@njit(cache=True, inline="always")
def _task_record(task, sens, traj, k):
    if task == TASK_NAVIGATION:
        traj[k, N_TRAJ] = sens[NAV.SENS_RSSI]
        traj[k, N_TRAJ + 1] = sens[5]
        traj[k, N_TRAJ + 2] = sens[6]
        return N_TRAJ + 3
    return N_TRAJ


# --- controllers -----------------------------------------------------------------------------------------


@njit(cache=True, inline="always")
def _control(kind, ctrl, params, cstate, sens, front, left, right, back, psi, x, y, t, dt):
    """The command (u_c, v_c, r_c) of controller `ctrl` this tick, for every kind but CTRL_BT (whose tick is
    written out in `_episode`'s loop). Add new controller kinds here."""
    if kind == CTRL_SGBA:
        # heading: the true psi (the Crazyflie's estimator tracks yaw closely), ranges: the noisy ones
        return sgba_command(cstate, params[ctrl], front, left, right, psi, t)
    if kind == CTRL_SGBA_NAV:
        # the true position (flow-deck odometry) and the tick's raw RSSI sample, noise included
        return sgba_nav_step(cstate, params[ctrl], front, left, right, psi, x, y, sens[NAV.SENS_RSSI], t)
    return 0.0, 0.0, 0.0


# --- one episode -----------------------------------------------------------------------------------------


@njit(cache=True)
def _episode(task, kind, ctrl, prog, params, geo, j, map_seg, map_circ, map_nbins, starts, keys, noise,
             n_ticks, dt, sigma, crash, crash_thr, period, perturb, traj, out):
    seg, il2, seg_bin, seg_nb, seg_two, circ, circ_bin, circ_nb = geo
    s0 = map_seg[j]
    s1 = map_seg[j + 1]
    c0 = map_circ[j]
    c1 = map_circ[j + 1]
    record = traj.shape[0] > 0
    x = starts[j, 0]
    y = starts[j, 1]
    psi = starts[j, 2]
    sx = x
    sy = y
    u = 0.0
    v = 0.0
    r = 0.0
    state = keys[j]
    tabled = noise.shape[0] > 0  # the map's normals drawn beforehand (`_map_normals`), read in order from cur
    cur = 0
    task_normals = _task_normals(task)
    weight = dt / FITNESS_DT
    fitness = 0.0
    theta = 0.0
    turn_sign = 0
    collisions = 0
    contact = False
    band_time = 0.0
    distance = 0.0
    away = False
    lap = np.nan
    crash_t = np.nan
    crashed = False  # the crash condition has held (crash_t is set)
    hits = np.zeros(map_nbins[j], np.uint8)
    tstate = np.zeros(TSTATE_SIZE)
    cstate = np.zeros(CSTATE_SIZE)
    sens = np.zeros(N_SENSORS_MAX)
    _task_init(task, tstate)
    if kind == CTRL_SGBA_NAV:
        sgba_nav_init(cstate, params[ctrl])
    p_kind, p_sensor, p_a, p_b, p_ok, p_ko, p_entry = prog
    entry = p_entry[ctrl] if kind == CTRL_BT else -1
    yaw_step = 0.0  # the heading step of the last move (navigation's yaw odometry)
    nf = 0.0
    nl = 0.0
    nr = 0.0
    nb = 0.0
    c = math.cos(psi)
    s = math.sin(psi)
    _, free = _check(x, y, seg, il2, s0, s1, circ, c0, c1)  # free: lower bound of clearance - body radius
    # perturbations (nominal unless `perturb` is non-empty): this episode's values, from its own stream
    pert = perturb.shape[0] > 0
    kv = K_V
    kr = K_R
    cmd_lat = 0
    sense_lat = 0
    bias = 0.0
    scale = 1.0
    dropout = 0.0
    yaw_gain = 1.0
    speed_gain = 1.0
    drift = 0.0
    draw_dropout = False
    draw_drift = False
    pstate = state
    gx = 0.0
    gy = 0.0
    if pert:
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
        draw_dropout = perturb[2 * P_DROPOUT + 1] > 0.0  # the draws depend on the range, not the value drawn
        draw_drift = perturb[2 * P_DRIFT + 1] > 0.0
    # rings of the last LATENCY_MAX + 1 readings (4 each) and commands (3 each), slot k % (LATENCY_MAX + 1)
    ring = np.zeros(7 * (LATENCY_MAX + 1) if pert else 0)
    for k in range(n_ticks):
        t = k * dt
        # 1. true ranges (c, s: the heading's cosine and sine)
        front, back, left, right, lk, li, ls = _sense(x, y, c, s, seg, s0, s1, circ, c0, c1)
        if front > RANGE_MAX:
            front = RANGE_MAX
        if back > RANGE_MAX:
            back = RANGE_MAX
        if left > RANGE_MAX:
            left = RANGE_MAX
        if right > RANGE_MAX:
            right = RANGE_MAX
        # 2. metrics and fitness on the state the sensors see
        v_tot = 10.0 * math.sqrt(u * u + v * v)
        if task == TASK_WALL_FOLLOWING:
            fitness += WF.fitness(front, left, right, v_tot, theta) * weight
        else:
            shaped, bonus = _task_fitness(task, k, n_ticks, front, left, right, v_tot, x, y, sx, sy, starts, j,
                                          tstate)
            fitness += shaped * weight
            fitness += bonus
        if BAND[0] < left < BAND[1]:
            band_time += dt
            if lk == 1:
                nbin = seg_nb[li]
                b = int(ls * nbin)
                if b >= nbin:
                    b = nbin - 1
                if seg_two[li] and seg[li, 2] * (y - seg[li, 1]) - seg[li, 3] * (x - seg[li, 0]) < 0.0:
                    b += nbin
                hits[seg_bin[li] + b] = 1
            elif lk == 2:
                nbin = circ_nb[li]
                b = int((ls + math.pi) / TWO_PI * nbin)
                if b >= nbin:
                    b = nbin - 1
                hits[circ_bin[li] + b] = 1
        d2 = (x - sx) * (x - sx) + (y - sy) * (y - sy)
        if d2 > LAP_AWAY * LAP_AWAY:
            away = True
        elif away and d2 < LAP_RADIUS * LAP_RADIUS and np.isnan(lap):
            lap = t
        near = False  # a true range below the crash threshold: the flight ends here under CRASH_STOP
        if not crashed and (front < crash_thr or left < crash_thr or right < crash_thr or back < crash_thr):
            crashed = True
            near = True
            crash_t = t
        # 3. noisy readings (taken every `period` ticks, held in between) and derived sensors
        fresh = period == 1 or k % period == 0
        mf = front  # what the rangers measure before noise: the true ranges unless perturbed
        ml = left
        mr = right
        mb = back
        if pert:
            mf = front * scale + bias
            ml = left * scale + bias
            mr = right * scale + bias
            mb = back * scale + bias
        if fresh and sigma > 0.0:
            if tabled:
                g1 = noise[j, cur]
                g2 = noise[j, cur + 1]
                g3 = noise[j, cur + 2]
                g4 = noise[j, cur + 3]
                cur += 4
            else:
                state, g1 = _normal(state)
                state, g2 = _normal(state)
                state, g3 = _normal(state)
                state, g4 = _normal(state)
            nf = _clip(mf + sigma * g1, 0.0, RANGE_MAX)
            nl = _clip(ml + sigma * g2, 0.0, RANGE_MAX)
            nr = _clip(mr + sigma * g3, 0.0, RANGE_MAX)
            nb = _clip(mb + sigma * g4, 0.0, RANGE_MAX)
        elif fresh:
            nf = _clip(mf, 0.0, RANGE_MAX)  # the true ranges are in [0, RANGE_MAX] already
            nl = _clip(ml, 0.0, RANGE_MAX)
            nr = _clip(mr, 0.0, RANGE_MAX)
            nb = _clip(mb, 0.0, RANGE_MAX)
        sf = nf  # what the controller sees: the latest reading, or with sensing latency an older one
        sl = nl
        sr = nr
        sb = nb
        if pert:
            if fresh and draw_dropout:  # 4 uniforms on every fresh reading, whatever the values
                pstate, w1, _ = _uniform(pstate)
                pstate, w2, _ = _uniform(pstate)
                pstate, w3, _ = _uniform(pstate)
                pstate, w4, _ = _uniform(pstate)
                if w1 < dropout:
                    nf = RANGE_MAX
                if w2 < dropout:
                    nl = RANGE_MAX
                if w3 < dropout:
                    nr = RANGE_MAX
                if w4 < dropout:
                    nb = RANGE_MAX
            slot = 7 * (k % (LATENCY_MAX + 1))
            ring[slot] = nf
            ring[slot + 1] = nl
            ring[slot + 2] = nr
            ring[slot + 3] = nb
            old = 7 * ((k - sense_lat) % (LATENCY_MAX + 1)) if k >= sense_lat else 0  # before: tick 0's
            sf = ring[old]
            sl = ring[old + 1]
            sr = ring[old + 2]
            sb = ring[old + 3]
        if task == TASK_WALL_FOLLOWING:
            WF.sensors(k, sf, sl, sr, tstate, sens)
        else:
            g = 0.0
            if task_normals > 0:
                if tabled:
                    g = noise[j, cur]
                    cur += 1
                else:
                    state, g = _normal(state)
            _task_sensors(task, k, n_ticks, dt, sf, sl, sr, x, y, sx, sy, yaw_step, g, seg, s0, s1, tstate, sens)
        # 4. controller: a tree's leaf program right here (see "Reference counts" above), other kinds by `_control`
        if kind == CTRL_BT:
            speed = cstate[0]  # the blackboard: the previous command holds when no action runs
            yaw = cstate[1]
            pc = entry
            while pc >= 0:
                kk = p_kind[pc]
                if kk == 4:  # ACTION
                    speed = p_a[pc]
                    yaw = p_b[pc]
                    pc = p_ok[pc]
                else:
                    val = sens[p_sensor[pc]]
                    if kk == 2:  # LESS
                        ok = val < p_a[pc]
                    else:  # GREATER
                        ok = val > p_a[pc]
                    pc = p_ok[pc] if ok else p_ko[pc]
            cstate[0] = speed
            cstate[1] = yaw
            uc = speed
            vc = 0.0
            rc = yaw
        else:
            uc, vc, rc = _control(kind, ctrl, params, cstate, sens, sf, sl, sr, sb, psi, x, y, t, dt)
        ua = uc  # the command the drone acts on: this tick's, or with command latency an older one
        va = vc
        ra = rc
        if pert:
            slot = 7 * (k % (LATENCY_MAX + 1))
            ring[slot + 4] = uc
            ring[slot + 5] = vc
            ring[slot + 6] = rc
            if k >= cmd_lat:
                old = 7 * ((k - cmd_lat) % (LATENCY_MAX + 1))
                ua = ring[old + 4] * speed_gain
                va = ring[old + 5] * speed_gain
                ra = ring[old + 6] * yaw_gain
            else:  # before the first command arrives the drone holds the start command (at rest)
                ua = 0.0
                va = 0.0
                ra = 0.0
            if draw_drift:  # 2 normals every tick, also on ticks without motion
                pstate, gx = _normal(pstate)
                pstate, gy = _normal(pstate)
        if record:
            traj[k, 0] = t
            traj[k, 1] = x
            traj[k, 2] = y
            traj[k, 3] = psi
            traj[k, 4] = u
            traj[k, 5] = v
            traj[k, 6] = r
            traj[k, 7] = front
            traj[k, 8] = left
            traj[k, 9] = right
            traj[k, 10] = back
            traj[k, 11] = sf
            traj[k, 12] = sl
            traj[k, 13] = sr
            traj[k, 14] = sb
            traj[k, 15] = uc
            traj[k, 16] = vc
            traj[k, 17] = rc
            if traj.shape[1] > _task_record(task, sens, traj, k):
                traj[k, traj.shape[1] - 1] = cstate[0]
        # 5. dynamics
        if crash != CRASH_BLOCK and ((near and crash == CRASH_STOP) or
                                     (crash == CRASH_HOLD and min(min(sf, sl), min(sr, sb)) <= crash_thr)):
            u = 0.0  # no motion: stop freezes the drone for good; hold (the fork) keeps position and heading
            v = 0.0
            r = 0.0
            yaw_step = 0.0
            if record:
                traj[k, 18] = fitness
                traj[k, 19] = 0.0
            if crash == CRASH_STOP:
                break
            continue
        psi0 = psi
        u = _clip(u + kv * (ua - u) * dt, -V_MAX, V_MAX)
        v = _clip(v + kv * (va - v) * dt, -V_MAX, V_MAX)
        r = _clip(r + kr * (ra - r) * dt, -R_MAX, R_MAX)
        if r > 0.0:
            if turn_sign < 0:
                theta = 0.0
            theta += r * dt
            turn_sign = 1
        elif r < 0.0:
            if turn_sign > 0:
                theta = 0.0
            theta -= r * dt
            turn_sign = -1
        yaw_step = r * dt
        psi += yaw_step
        if psi > math.pi:
            psi -= TWO_PI
        elif psi <= -math.pi:
            psi += TWO_PI
        c = math.cos(psi)  # also the next tick's sensing direction
        s = math.sin(psi)
        mx = (c * u - s * v) * dt
        my = (s * u + c * v) * dt
        if draw_drift:  # flow-deck drift: a random walk added to the motion (world frame)
            mx += drift * gx
            my += drift * gy
        step = math.sqrt(mx * mx + my * my)
        bump = 0.0
        if step < free - SAFE_MARGIN and not contact:  # far from everything: surely free (exact skip)
            x += mx
            y += my
            distance += step
            free -= step
        else:
            blocked, free_there = _check(x + mx, y + my, seg, il2, s0, s1, circ, c0, c1)
            if blocked:
                u = 0.0
                v = 0.0
                if not contact:
                    collisions += 1
                    bump = 1.0
                contact = True
                if not crashed:
                    crashed = True
                    crash_t = t
                if crash == CRASH_STOP:  # the touch ends the flight at the pose and heading it came from
                    r = 0.0
                    psi = psi0
                    if record:
                        traj[k, 18] = fitness
                        traj[k, 19] = bump
                    break
            else:
                x += mx
                y += my
                distance += step
                free = free_there
                # a contact lasts until the drone is clear of everything by `contact_release`, so a drone
                # scraping or pushing against an obstacle counts one collision, not one per creeping step
                if free_there > contact_release(dt):
                    contact = False
        if record:
            traj[k, 18] = fitness
            traj[k, 19] = bump
    fitness += _task_final(task, tstate, dt, out)
    covered = 0
    for i in range(hits.shape[0]):
        covered += hits[i]
    coverage = covered / hits.shape[0] if hits.shape[0] > 0 else 0.0
    return fitness, collisions, band_time, distance, coverage, lap, x, y, psi, crash_t


NOISE_TABLE_MAX = 8 * 2 ** 20  # normals (64 MB): a batch whose maps' normals need more draws them per episode


@njit(cache=True)
def _map_normals(state, n_ticks, period, ranged, task_normals, out):
    """A map's noise stream drawn in the order every episode on it draws it (every one draws the same
    sequence: the rangers' four normals on each fresh tick when the noise is on, then the task's), so the
    episodes can read it instead of each drawing it again."""
    c = 0
    for k in range(n_ticks):
        if ranged and (period == 1 or k % period == 0):
            for _ in range(4):
                state, out[c] = _normal(state)
                c += 1
        for _ in range(task_normals):
            state, out[c] = _normal(state)
            c += 1


@njit(cache=True, parallel=True)
def run_batch(task, kind, prog, params, geo, map_seg, map_circ, map_nbins, starts, keys,
              ep_ctrl, ep_map, n_ticks, dt, sigma, crash, crash_thr, period, perturb):
    """Fly episodes e = (controller ep_ctrl[e], map ep_map[e]). Returns per-episode arrays: fitness,
    collisions, band time, distance, coverage, lap time, final pose (n, 3), crash time, and the task's outputs
    (n, N_TASK_OUT; NaN where the task has none). `perturb`: the perturbation array
    (gebt.perturb.Perturbation.array; empty: none)."""
    n = ep_ctrl.shape[0]
    fitness = np.empty(n)
    collisions = np.empty(n, np.int64)
    band = np.empty(n)
    distance = np.empty(n)
    coverage = np.empty(n)
    lap = np.empty(n)
    pose = np.empty((n, 3))
    crash_time = np.empty(n)
    task_out = np.full((n, N_TASK_OUT), np.nan)
    no_traj = np.empty((0, N_TRAJ))
    # common random numbers: every episode on a map draws the same normals, so with more episodes than maps
    # each map's are drawn once, into a table the episodes read (the same numbers in the same order)
    n_maps = keys.shape[0]
    ranged = sigma > 0.0
    per_map = (4 * ((n_ticks + period - 1) // period) if ranged else 0) + _task_normals(task) * n_ticks
    tabled = n > n_maps and n_maps * per_map <= NOISE_TABLE_MAX
    noise = np.empty((n_maps if tabled else 0, per_map))
    if tabled:
        used = np.zeros(n_maps, np.bool_)
        for e in range(n):
            used[ep_map[e]] = True
        for m in prange(n_maps):
            if used[m]:
                _map_normals(keys[m], n_ticks, period, ranged, _task_normals(task), noise[m])
    for e in prange(n):
        f, col, bt, dist, cov, lp, x, y, psi, ct = _episode(
            task, kind, ep_ctrl[e], prog, params, geo, ep_map[e], map_seg, map_circ, map_nbins, starts, keys,
            noise, n_ticks, dt, sigma, crash, crash_thr, period, perturb, no_traj, task_out[e])
        fitness[e] = f
        collisions[e] = col
        band[e] = bt
        distance[e] = dist
        coverage[e] = cov
        lap[e] = lp
        pose[e, 0] = x
        pose[e, 1] = y
        pose[e, 2] = psi
        crash_time[e] = ct
    return fitness, collisions, band, distance, coverage, lap, pose, crash_time, task_out


@njit(cache=True)
def run_recorded(task, kind, ctrl, prog, params, geo, map_seg, map_circ, map_nbins, starts, keys,
                 n_ticks, dt, sigma, crash, crash_thr, period, perturb, traj, out):
    """One episode (controller ctrl on map 0 of the pack) writing every tick into traj (n_ticks, N_TRAJ + the
    task's columns [+ 1]) and its task outputs into out (N_TASK_OUT); under CRASH_STOP the rows after the
    crash tick stay as they were."""
    return _episode(task, kind, ctrl, prog, params, geo, 0, map_seg, map_circ, map_nbins, starts, keys,
                    np.empty((0, 0)), n_ticks, dt, sigma, crash, crash_thr, period, perturb, traj, out)


# --- packing ---------------------------------------------------------------------------------------------


class MapPack(NamedTuple):
    geo: tuple  # (seg, il2, seg_bin, seg_nb, seg_two, circ, circ_bin, circ_nb)
    map_seg: np.ndarray
    map_circ: np.ndarray
    map_nbins: np.ndarray
    starts: np.ndarray  # per map: start pose (x, y, psi), then the task's map data (MAP_ROW_WIDTH floats)
    keys: np.ndarray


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
    """The map's row of `starts`: its start pose, then the room grid's edges (zeros for a map without rooms)."""
    return [*m.start, *(NAV.map_row(m) if m.rooms is not None else [0.0] * (MAP_ROW_WIDTH - 3))]


def pack_maps(maps: list[Map], noise_seed: int) -> MapPack:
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
    geo = (cat(segs, np.float64, 4), cat(il2s, np.float64), cat(sbins, np.int64), cat(snbs, np.int64),
           cat(stwos, np.int64), cat(circs, np.float64, 3), cat(cbins, np.int64), cat(cnbs, np.int64))
    return MapPack(
        geo, np.array(map_seg, np.int64), np.array(map_circ, np.int64), np.array(nbins, np.int64),
        np.array([_map_row(m) for m in maps], np.float64).reshape(-1, MAP_ROW_WIDTH),
        np.array([stream_seed(m.noise_key, noise_seed) for m in maps], np.uint64),
    )


def _key_caches_on_inlined_sources() -> None:
    """numba keys a cached function on its own source file only, but the kernel inlines the task modules' hooks
    and gebt.sgba's controllers: an edit there alone would load a stale compiled kernel. So the kernel's caches
    are keyed on all those files (numba's cache internals; without them, the files' own stamps stay)."""
    import os

    from . import sgba, world
    from .tasks import navigation, wall_following

    files = (__file__, sgba.__file__, world.__file__, navigation.__file__, wall_following.__file__)
    try:
        stamp = tuple((os.stat(f).st_mtime, os.stat(f).st_size) for f in files)
    except OSError:  # sources not on disk (a frozen install): nothing to go stale
        return
    for obj in list(globals().values()):
        cache_file = getattr(getattr(obj, "_cache", None), "_cache_file", None)
        if cache_file is not None and hasattr(cache_file, "_source_stamp"):
            cache_file._source_stamp = stamp


_key_caches_on_inlined_sources()
