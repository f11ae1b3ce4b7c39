"""Tracing a behavior tree: per tick, which nodes were ticked and with what result, and which action's command
is in force (the BT counterpart of SGBA's traced state).

A trace is derived, not recorded: the tree is re-ticked over the sensor vectors the controller saw (a recorded
trajectory's noisy readings, or a flight log's ranges), by a traced tick over the tree's flat pre-order form.
So the kernel stays as it is, and `trace_episode` proves the derivation right on every use: the re-ticked
commands must equal the commands the kernel recorded, tick for tick, or it refuses.

Node status codes follow Groot2's: IDLE (not ticked this tick), SUCCESS, FAILURE.
"""

from __future__ import annotations

from dataclasses import dataclass

import numba
import numpy as np

from . import numba_cache
from .. import trees
from ..errors import GebtError
from ..world import DEFAULT_TASK
from ..sensors import WALL_FOLLOWING, SensorSet

IDLE, SUCCESS, FAILURE = 0, 1, 2
STATUS_LETTERS = ("", "S", "F")  # as trace.csv writes them
INITIAL = "initial command"  # the name of the command in force before any action ran (speed 0, yaw 0)


@dataclass
class TreeTrace:
    """`status` (n_ticks, n_nodes) int8: each node's status after tick k, nodes in pre-order (`gebt.trees.walk`);
    `command` (n_ticks, 2): speed and yaw rate after the tick; `writer` (n_ticks,): the pre-order index of the
    action whose command is in force after the tick (it ran this tick or earlier; -1: none has run yet)."""

    tree: trees.Node
    sensors: SensorSet
    status: np.ndarray
    command: np.ndarray
    writer: np.ndarray

    def labels(self) -> list[str]:
        """Each node as `n<index> <its .bt line>`."""
        return [f"n{i} {trees.describe(node, self.sensors)}" for i, (node, _) in enumerate(trees.walk(self.tree))]

    def action_codes(self) -> tuple[np.ndarray, tuple[str, ...]]:
        """The writer as small codes with their names (an Episode column and its labels): code c < n_actions is
        the c-th action in pre-order, code n_actions the initial command."""
        actions = [i for i, (node, _) in enumerate(trees.walk(self.tree)) if isinstance(node, trees.Action)]
        labels = self.labels()
        lookup = np.full(len(labels) + 1, len(actions), np.int64)  # index -1 (no writer) -> the last code
        lookup[actions] = np.arange(len(actions))
        return lookup[self.writer], tuple(labels[i] for i in actions) + (INITIAL,)

    def to_csv(self, t) -> str:
        """One row a tick: t, the command, the action in force, and every node's status (S, F, or empty:
        not ticked); the node columns are named by `labels()`."""
        labels = self.labels()
        names = [*labels, INITIAL]
        lines = [",".join(["t", "speed", "yaw", "action", *labels])]
        for k in range(len(self.writer)):
            cells = [repr(float(t[k])), repr(float(self.command[k, 0])), repr(float(self.command[k, 1])),
                     names[self.writer[k]]]
            cells += [STATUS_LETTERS[s] for s in self.status[k].tolist()]
            lines.append(",".join(cells))
        return "\n".join(lines) + "\n"


def subtree_ends(flat: trees.FlatTree) -> np.ndarray:
    """end[i]: the pre-order index just past node i's subtree."""
    depth = flat.depth.tolist()
    n = len(depth)
    end = np.full(n, n, np.int64)
    open_: list[int] = []
    for i, d in enumerate(depth):
        while open_ and depth[open_[-1]] >= d:
            end[open_.pop()] = i
        open_.append(i)
    return end


@numba.njit(cache=True)
def _trace_kernel(kind, sensor, a, b, end, rows, speed, yaw, status, command, writer):
    """The tick contract of gebt.trees, iteratively over the pre-order arrays, writing every ticked node's
    status; composites get theirs once their last ticked child has returned."""
    n_ticks = rows.shape[0]
    stack = np.empty(kind.shape[0], np.int64)
    w = -1
    for k in range(n_ticks):
        i = 0
        sp = 0
        while True:
            kk = kind[i]
            if kk <= trees.SELECTOR and end[i] > i + 1:  # a composite with children: tick its first child
                stack[sp] = i
                sp += 1
                i += 1
                continue
            if kk <= trees.SELECTOR:  # an empty composite
                ok = kk == trees.SEQUENCE
            elif kk == trees.ACTION:
                speed = a[i]
                yaw = b[i]
                w = i
                ok = True
            else:
                v = rows[k, sensor[i]]
                ok = v < a[i] if kk == trees.LESS else v > a[i]
            status[k, i] = SUCCESS if ok else FAILURE
            # hand the result up: a sequence stops at a failure, a selector at a success, both after the last child
            while sp > 0:
                p = stack[sp - 1]
                if ok == (kind[p] == trees.SELECTOR) or end[i] >= end[p]:
                    status[k, p] = SUCCESS if ok else FAILURE
                    sp -= 1
                    i = p
                else:
                    i = end[i]  # the next sibling
                    break
            if sp == 0:
                break
        command[k, 0] = speed
        command[k, 1] = yaw
        writer[k] = w


def trace_tree(tree, rows, sensors: SensorSet = WALL_FOLLOWING, command=(0.0, 0.0)) -> TreeTrace:
    """Tick `tree` once per row of `rows` (n_ticks, n_sensors), the command holding between ticks from
    `command` on, and record every tick."""
    from .compile import as_flat

    flat = as_flat(tree)
    node = tree if isinstance(tree, (trees.Sequence, trees.Selector)) else trees.from_flat(flat)
    rows = np.ascontiguousarray(np.asarray(rows, np.float64))
    if rows.ndim != 2:
        raise GebtError(f"sensor rows must be a 2-D array (ticks x sensors), not {rows.ndim}-D")
    conditions = (flat.kind == trees.LESS) | (flat.kind == trees.GREATER)
    if conditions.any() and int(flat.sensor[conditions].max()) >= rows.shape[1]:
        raise GebtError(f"the tree reads a sensor beyond the {rows.shape[1]} columns of the sensor rows")
    n_ticks, n = rows.shape[0], flat.n_nodes
    status = np.zeros((n_ticks, n), np.int8)
    out = np.empty((n_ticks, 2))
    writer = np.empty(n_ticks, np.int64)
    _trace_kernel(flat.kind.astype(np.int64), flat.sensor.astype(np.int64), flat.a, flat.b, subtree_ends(flat),
                  rows, float(command[0]), float(command[1]), status, out, writer)
    return TreeTrace(node, sensors, status, out, writer)


def sensor_rows(task, front, left, right, back=None, **recorded) -> np.ndarray:
    """The task's sensor vectors from per-tick range readings (m) the controller saw, and the task's recorded
    columns at hand (`recorded`: by `Task.record` name, such as navigation's rssi_direction and wall_direction,
    which the ranges do not determine), derived as the task's kernel hook derives them (`Task.sensor_rows`;
    wall-following: front, left, right, d_left = left(k) - left(max(0, k - 10)))."""
    from ..tasks import get_task

    return get_task(task).sensor_rows(front, left, right, recorded)


def episode_sensor_rows(episode, task) -> np.ndarray:
    """The sensor vectors a recorded episode's controller read, tick by tick (its noisy ranges and the task's
    recorded columns)."""
    from ..tasks import get_task

    task = get_task(task)
    recorded = {c: episode[c] for c in task.record if c in episode.columns}
    return task.sensor_rows(episode["front_noisy"], episode["left_noisy"], episode["right_noisy"], recorded)


def trace_episode(episode, tree, task=DEFAULT_TASK, sensors: SensorSet | None = None) -> TreeTrace:
    """The trace of `tree` over a recorded episode it flew, checked against the recorded commands: every
    tick's re-ticked (speed, yaw) must equal the kernel's (cmd_u, cmd_r) exactly. `sensors`: the set the tree
    reads (None: the task's default)."""
    from ..tasks import get_task

    task = get_task(task)
    rows = episode_sensor_rows(episode, task)
    tr = trace_tree(tree, rows, sensors or task.sensors)
    recorded = np.column_stack([episode["cmd_u"], episode["cmd_r"]])
    bad = np.flatnonzero((tr.command != recorded).any(axis=1))
    if len(bad):
        k = int(bad[0])
        raise GebtError(f"trace: re-ticking the tree over the recorded readings gives command "
                        f"{tuple(tr.command[k])} at tick {k}, where the simulator flew {tuple(recorded[k])}; "
                        f"the trace would not show what was flown")
    return tr


numba_cache.key_on_imports(__name__)  # its cached kernels are keyed on the modules they inline too
