"""Behavior trees compiled to the flat leaf programs the kernel runs.

A memoryless tree tick is a walk over its leaves in pre-order where each leaf's outcome decides the next leaf:
a Sequence child's success continues with its next sibling and its failure jumps to whatever follows the
failed Sequence; a Selector's mirror image. So every leaf gets a success target and a failure target (the
next leaf to evaluate, or -1: the tick is over), computed once here; empty composites and the composites'
own bookkeeping disappear. The kernel then ticks a tree with no stack:

    pc = entry; while pc >= 0: pc = on_success[pc] if leaf_ok(pc) else on_failure[pc]

Targets always point to a later leaf, so the loop ends. Actions write the command and succeed. Many trees
are concatenated into one `Program`, their targets offset to global leaf indices.
"""

from __future__ import annotations

from typing import NamedTuple, Sequence as Seq

import numpy as np

from . import trees as T
from .errors import GebtError

DONE = -1


class Program(NamedTuple):
    """Leaves of all trees: kind (LESS, GREATER, ACTION), sensor, a (threshold or speed), b (yaw),
    on_success, on_failure (global leaf indices or DONE); `entry[i]` is tree i's first leaf (DONE when the
    tree has no leaf at all)."""

    kind: np.ndarray
    sensor: np.ndarray
    a: np.ndarray
    b: np.ndarray
    on_success: np.ndarray
    on_failure: np.ndarray
    entry: np.ndarray

    @property
    def n_trees(self) -> int:
        return len(self.entry)


def _children(flat: T.FlatTree) -> list[list[int]]:
    depth = flat.depth.tolist()
    kids: list[list[int]] = [[] for _ in depth]
    open_: list[int] = []
    for i, d in enumerate(depth):
        if d > len(open_) or (i > 0 and d == 0) or (i == 0 and d != 0):
            raise GebtError(f"flat tree: node {i} has depth {d}, which does not follow its parent")
        del open_[d:]
        if open_:
            if flat.kind[open_[-1]] not in (T.SEQUENCE, T.SELECTOR):
                raise GebtError(f"flat tree: node {i} is the child of a leaf")
            kids[open_[-1]].append(i)
        open_.append(i)
    return kids


def _leaf_rows(flat: T.FlatTree, n_sensors: int | None) -> tuple[list, int]:
    """The leaves of one tree in pre-order as (kind, sensor, a, b, on_success, on_failure), local indices."""
    kinds = flat.kind.tolist()
    if not kinds:
        raise GebtError("cannot compile an empty tree")
    if kinds[0] not in (T.SEQUENCE, T.SELECTOR):
        raise GebtError("a tree's root must be a sequence or a selector")
    kids = _children(flat)
    rows: list = []  # built in reverse pre-order: children are compiled right to left

    def compile_node(i: int, on_success: int, on_failure: int) -> int:
        k = kinds[i]
        if k == T.SEQUENCE:
            entry = on_success
            for c in reversed(kids[i]):
                entry = compile_node(c, entry, on_failure)
            return entry
        if k == T.SELECTOR:
            entry = on_failure
            for c in reversed(kids[i]):
                entry = compile_node(c, on_success, entry)
            return entry
        if k in (T.LESS, T.GREATER):
            s = int(flat.sensor[i])
            if n_sensors is not None and not 0 <= s < n_sensors:
                raise GebtError(f"a condition reads sensor {s}, but the task has {n_sensors} sensors")
            rows.append([k, s, float(flat.a[i]), 0.0, on_success, on_failure])
        elif k == T.ACTION:
            rows.append([k, -1, float(flat.a[i]), float(flat.b[i]), on_success, on_success])
        else:
            raise GebtError(f"flat tree: node {i} has an unknown kind {k}")
        return len(rows) - 1

    entry = compile_node(0, DONE, DONE)
    n = len(rows)
    # reverse pre-order -> pre-order, so a tick walks the leaves forward through memory
    flip = lambda j: DONE if j == DONE else n - 1 - j  # noqa: E731
    out = [[k, s, a, b, flip(ok), flip(ko)] for k, s, a, b, ok, ko in reversed(rows)]
    return out, flip(entry)


def as_flat(tree) -> T.FlatTree:
    if isinstance(tree, T.FlatTree):
        return tree
    if isinstance(tree, (T.Sequence, T.Selector)):
        return T.to_flat(tree)
    if hasattr(tree, "tree"):  # a BT controller
        return as_flat(tree.tree)
    raise GebtError(f"expected a behavior tree, not {type(tree).__name__}")


def compile_trees(trees: Seq, n_sensors: int | None = None) -> Program:
    """One program holding every tree (Node or FlatTree)."""
    rows: list = []
    entries = []
    for tree in trees:
        leaves, entry = _leaf_rows(as_flat(tree), n_sensors)
        off = len(rows)
        shift = lambda j: DONE if j == DONE else j + off  # noqa: E731
        rows += [[k, s, a, b, shift(ok), shift(ko)] for k, s, a, b, ok, ko in leaves]
        entries.append(shift(entry))
    if rows:
        cols = list(zip(*rows))
    else:
        cols = [[]] * 6
    return Program(
        np.array(cols[0], np.int8), np.array(cols[1], np.int32), np.array(cols[2], np.float64),
        np.array(cols[3], np.float64), np.array(cols[4], np.int32), np.array(cols[5], np.int32),
        np.array(entries, np.int32),
    )


def run_program(program: Program, tree: int, sensors, command=(0.0, 0.0)) -> tuple[float, float]:
    """One tick of compiled tree `tree` in Python: the kernel's loop, for tests and inspection."""
    speed, yaw = command
    pc = int(program.entry[tree])
    while pc >= 0:
        k = program.kind[pc]
        if k == T.ACTION:
            speed, yaw = float(program.a[pc]), float(program.b[pc])
            pc = int(program.on_success[pc])
            continue
        v = sensors[program.sensor[pc]]
        ok = v < program.a[pc] if k == T.LESS else v > program.a[pc]
        pc = int(program.on_success[pc] if ok else program.on_failure[pc])
    return speed, yaw
