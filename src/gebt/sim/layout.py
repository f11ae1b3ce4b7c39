"""The kernel's array layouts and the contract of a task's kernel hooks, shared by gebt.sim.kernel and every task
module's njit hooks (gebt.tasks.*): the rows of a lockstep group's arrays, the columns of its results and of a
recorded trajectory, the slots a task may fill, and `TaskHooks`. Numba freezes these module globals into the
machine code of every kernel that reads them; gebt.sim.numba_cache keys those kernels on this file.

A lockstep group of n lanes (gebt.sim.kernel's `Scratch`; `cast` = n, or VECTOR_MIN for a padded group):
  st (N_LANE, cast): lane g's state in column g, row L_*; from L_SF on, what one step of a tick hands the next
    (the readings the controller sees, the crash test's outcome, the command). The sensing reads rows
    L_X..L_SIN of every lane at once.
  rays (N_RAYS, cast): the tick's rays, row R_*: the four true ranges (uncapped from the cast, then capped at
    4 m), what the left ray hit, coded as one float (-1 nothing, i >= 0 segment i, -2 - i circle i), and the
    task's geometry (its `geometry` hook's row).
  dyn (N_DYN, n): the response's new values, row D_*.
  results (n, N_RESULTS): per lane, column RES_*.
  tstate (n, TSTATE_SIZE), sens (n, N_SENSORS_MAX), task_out (n, N_TASK_OUT): a task's state, sensor vector
    and per-episode outputs, per lane.
"""

from __future__ import annotations

from typing import Callable, NamedTuple

(L_X, L_Y, L_COS, L_SIN, L_PSI, L_U, L_V, L_R, L_FITNESS, L_THETA, L_TURN, L_COLLISIONS, L_CONTACT, L_BAND,
 L_DISTANCE, L_AWAY, L_LAP, L_CRASH_T, L_CRASHED, L_NF, L_NL, L_NR, L_NB, L_FREE, L_YAW_STEP, L_LIVE,
 L_SF, L_SL, L_SR, L_SB, L_NEAR, L_UC, L_VC, L_RC, L_MOVE) = range(35)
N_LANE = 35
D_U, D_V, D_R, D_THETA, D_TURN, D_YAW_STEP, D_PSI = range(7)
N_DYN = 7
R_FRONT, R_BACK, R_LEFT, R_RIGHT, R_HIT, R_TASK = range(6)
N_RAYS = 6
RES_FITNESS, RES_COLLISIONS, RES_BAND, RES_DISTANCE, RES_COVERAGE, RES_LAP, RES_X, RES_Y, RES_PSI, RES_CRASH_T = \
    range(10)
N_RESULTS = 10
VECTOR_MIN = 16  # lanes: below this a group casts lane by lane (LLVM's vector loop needs 16 iterations)

TRAJ_COLUMNS = ("t", "x", "y", "psi", "u", "v", "r",
                "front", "left", "right", "back",
                "front_noisy", "left_noisy", "right_noisy", "back_noisy",
                "cmd_u", "cmd_v", "cmd_r", "fitness", "collision")
N_TRAJ = len(TRAJ_COLUMNS)
# A recorded trajectory has the task's columns after these (its `record` hook; navigation: the RSSI sample
# and four sensors); one column wider still gets the controller's discrete state after each tick's control
# step, cstate[0], in its last column (the SGBA state code).

# What a task may use (the registry checks a task's hooks against them)
TSTATE_SIZE = 72  # floats of task state per lane (navigation: 68)
N_SENSORS_MAX = 10  # the sensor vector's slots (navigation: its nine sensors and the raw RSSI sample)
N_TASK_OUT = 16  # per-episode task outputs (navigation: 11)
MAP_DATA_MAX = 8  # floats of per-map task data after the start pose (navigation: the room grid's edges)
MAP_ROW_WIDTH = 3 + MAP_DATA_MAX  # a map's row of MapPack.starts: the start pose (x, y, psi), then its data
SENS_RSSI = N_SENSORS_MAX - 1  # the last slot: a beacon task's raw RSSI sample of the tick (SGBA's navigator reads it)


class TaskHooks(NamedTuple):
    """A task's part of the kernel: njit functions with `inline="always"` (inlined into the kernel's tick
    loop, which is compiled without numba's runtime: they must allocate nothing), and the task's sizes. The
    kernel calls them for every lane of a group, in this order each tick (docs/simulator.md, "Adding a task"):

    init(tstate): lane start; tstate (TSTATE_SIZE,) zeros, the lane's task state.
    geometry(seg, s0, s1, sx, sy, st, n, rays): the tick's own geometry of lanes 0..n-1 into rays[R_TASK]
      (navigation: walls between each lane and the beacon at the start (sx, sy)); seg rows s0..s1 - 1: the
      map's segments (x0, y0, ex, ey).
    fitness(k, n_ticks, n, weight, st, rays, starts, j, tstate): tick k's increment on the true ranges
      (rays, capped) and the state at the tick's start (st), x `weight` (dt / 0.05), plus any unweighted
      bonus, added to st[L_FITNESS, g] of every live lane g (st[L_LIVE, g] != 0) of n; starts[j]: the map's
      row (the start pose, then its `map_data`); tstate (n, TSTATE_SIZE).
    sensors(k, n_ticks, dt, front, left, right, x, y, psi, yaw_step, row, normal, geometry, tstate, sens,
      sensing): one live lane's sensor vector into sens (N_SENSORS_MAX,) from the readings it sees (front,
      left, right), its pose, the heading step of its last move, the map's row (starts[j]), the task's standard
      normal of the tick (`normals` > 0), the lane's rays[R_TASK], its state row (TSTATE_SIZE,) and the
      sensing settings (`Task.sensing_row`).
    final(tstate, dt, out) -> float: the episode's once-only end term of the fitness; its outputs
      (`Task.metrics`, at most N_TASK_OUT) into out.
    record(sens, traj, k) -> int: the task's trajectory columns (`Task.record`) of tick k from column N_TRAJ
      on; returns the column after them.
    normals: the standard normals the task draws a tick (0 or 1), after the rangers', from the map's stream.
    map_data: (Map) -> list of at most MAP_DATA_MAX floats, the task's per-map data (in Python, at packing).
    state_size, sensor_slots: the tstate floats it uses; the slots of the sensor vector it fills past the
      sensors themselves, the vector's last (a beacon task's raw RSSI sample in SENS_RSSI): a set's sensors
      and these share N_SENSORS_MAX.
    """

    init: Callable
    geometry: Callable
    fitness: Callable
    sensors: Callable
    final: Callable
    record: Callable
    normals: int = 0
    map_data: Callable = lambda m: []
    state_size: int = 0  # floats of tstate it uses (checked against TSTATE_SIZE)
    sensor_slots: int = 0  # slots of the sensor vector it fills past the sensors, at its end (beacon: SENS_RSSI)
