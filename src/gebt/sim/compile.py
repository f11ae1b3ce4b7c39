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

import numba
import numpy as np

from . import numba_cache
from ..trees import ACTION, GREATER, LESS, SELECTOR, SEQUENCE, FlatTree, Selector, Sequence, to_flat
from ..errors import GebtError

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


def _children(flat: FlatTree) -> list[list[int]]:
    depth = flat.depth.tolist()
    kids: list[list[int]] = [[] for _ in depth]
    open_: list[int] = []
    for i, d in enumerate(depth):
        if d > len(open_) or (i > 0 and d == 0) or (i == 0 and d != 0):
            raise GebtError(f"flat tree: node {i} has depth {d}, which does not follow its parent")
        del open_[d:]
        if open_:
            if flat.kind[open_[-1]] not in (SEQUENCE, SELECTOR):
                raise GebtError(f"flat tree: node {i} is the child of a leaf")
            kids[open_[-1]].append(i)
        open_.append(i)
    return kids


def _leaf_rows(flat: FlatTree, n_sensors: int | None) -> tuple[list, int]:
    """The leaves of one tree in pre-order as (kind, sensor, a, b, on_success, on_failure), local indices."""
    kinds = flat.kind.tolist()
    if not kinds:
        raise GebtError("cannot compile an empty tree")
    if kinds[0] not in (SEQUENCE, SELECTOR):
        raise GebtError("a tree's root must be a sequence or a selector")
    kids = _children(flat)
    rows: list = []  # built in reverse pre-order: children are compiled right to left

    def compile_node(i: int, on_success: int, on_failure: int) -> int:
        k = kinds[i]
        if k == SEQUENCE:
            entry = on_success
            for c in reversed(kids[i]):
                entry = compile_node(c, entry, on_failure)
            return entry
        if k == SELECTOR:
            entry = on_failure
            for c in reversed(kids[i]):
                entry = compile_node(c, on_success, entry)
            return entry
        if k in (LESS, GREATER):
            s = int(flat.sensor[i])
            if n_sensors is not None and not 0 <= s < n_sensors:
                raise GebtError(f"a condition reads sensor {s}, but the task has {n_sensors} sensors")
            rows.append([k, s, float(flat.a[i]), 0.0, on_success, on_failure])
        elif k == ACTION:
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


def as_flat(tree) -> FlatTree:
    if isinstance(tree, FlatTree):
        return tree
    if isinstance(tree, (Sequence, Selector)):
        return to_flat(tree)
    if hasattr(tree, "tree"):  # a BT controller
        return as_flat(tree.tree)
    raise GebtError(f"expected a behavior tree, not {type(tree).__name__}")


@numba.njit(cache=True)
def _compile_kernel(kind, depth, sensor, a, b, node_start, leaf_start, n_sensors,
                    out_kind, out_sensor, out_a, out_b, out_ok, out_ko, entry):
    """`_leaf_rows` for many concatenated trees at once, its recursion run on explicit stacks. Returns -1, or
    the index of the first tree that is malformed (the caller asks `_leaf_rows` for the reason)."""
    n_trees = node_start.shape[0] - 1
    cap = 1
    for t in range(n_trees):
        cap = max(cap, node_start[t + 1] - node_start[t])
    last_child = np.empty(cap, np.int64)
    prev_sib = np.empty(cap, np.int64)
    open_ = np.empty(cap + 1, np.int64)
    st_node = np.empty(cap, np.int64)
    st_s = np.empty(cap, np.int64)
    st_f = np.empty(cap, np.int64)
    st_child = np.empty(cap, np.int64)
    st_entry = np.empty(cap, np.int64)
    r_ok = np.empty(cap, np.int64)
    r_ko = np.empty(cap, np.int64)
    r_node = np.empty(cap, np.int64)
    for t in range(n_trees):
        s0 = node_start[t]
        n = node_start[t + 1] - s0
        if n == 0 or depth[s0] != 0 or kind[s0] > SELECTOR:  # the root is a composite
            return t
        # structure: each node's last child and previous sibling; a leaf opens no level below it
        n_open = 0
        for i in range(n):
            last_child[i] = -1
            prev_sib[i] = -1
            d = depth[s0 + i]
            k = kind[s0 + i]
            if k > ACTION or k < SEQUENCE:
                return t
            if i > 0:
                if d < 1 or d > n_open:
                    return t
                parent = open_[d - 1]
                prev_sib[i] = last_child[parent]
                last_child[parent] = i
            if LESS <= k <= GREATER and not 0 <= sensor[s0 + i] < n_sensors:
                return t
            open_[d] = i
            n_open = d + 1 if k <= SELECTOR else d  # composites (kinds up to SELECTOR) open a level
        # the recursion compile_node(i, on_success, on_failure), children right to left
        n_leaf = 0
        sp = 0
        st_node[0] = 0
        st_s[0] = -1
        st_f[0] = -1
        st_child[0] = last_child[0]
        st_entry[0] = -1
        result = -1
        while sp >= 0:
            c = st_child[sp]
            if c == -1:
                result = st_entry[sp]
                sp -= 1
                if sp >= 0:
                    st_entry[sp] = result
                    st_child[sp] = prev_sib[st_child[sp]]
                continue
            if kind[s0 + st_node[sp]] == SEQUENCE:  # a sequence child succeeds into its right sibling
                cs, cf = st_entry[sp], st_f[sp]
            else:  # a selector child fails into its right sibling
                cs, cf = st_s[sp], st_entry[sp]
            k = kind[s0 + c]
            if k <= SELECTOR:  # a composite
                sp += 1
                st_node[sp] = c
                st_s[sp] = cs
                st_f[sp] = cf
                st_child[sp] = last_child[c]
                st_entry[sp] = cs if k == SEQUENCE else cf
            else:
                r_node[n_leaf] = c
                r_ok[n_leaf] = cs
                r_ko[n_leaf] = cs if k == ACTION else cf
                st_entry[sp] = n_leaf
                n_leaf += 1
                st_child[sp] = prev_sib[c]
        # leaves were made in reverse pre-order: flip them, and offset to global indices
        l0 = leaf_start[t]
        for j in range(n_leaf):
            g = l0 + n_leaf - 1 - j
            i = s0 + r_node[j]
            out_kind[g] = kind[i]
            out_a[g] = a[i]
            if kind[i] == ACTION:
                out_sensor[g] = -1
                out_b[g] = b[i]
            else:
                out_sensor[g] = sensor[i]
                out_b[g] = 0.0
            out_ok[g] = -1 if r_ok[j] == -1 else l0 + n_leaf - 1 - r_ok[j]
            out_ko[g] = -1 if r_ko[j] == -1 else l0 + n_leaf - 1 - r_ko[j]
        entry[t] = -1 if result == -1 else l0 + n_leaf - 1 - result
    return -1


def compile_trees(trees: Seq, n_sensors: int | None = None) -> Program:
    """One program holding every tree (Node or FlatTree), compiled by the numba kernel; `_leaf_rows` is its
    pure-Python reference and names the problem in a malformed tree."""
    flats = [as_flat(tree) for tree in trees]
    if not flats:
        empty_i, empty_f = np.zeros(0, np.int32), np.zeros(0, np.float64)
        return Program(np.zeros(0, np.int8), empty_i, empty_f, empty_f.copy(), empty_i.copy(), empty_i.copy(),
                       empty_i.copy())
    sizes = np.array([len(f.kind) for f in flats], np.int64)
    for i in np.flatnonzero(sizes == 0):
        _leaf_rows(flats[i], n_sensors)  # raises: an empty tree
    node_start = np.concatenate(([0], np.cumsum(sizes)))
    kind = np.concatenate([f.kind for f in flats]).astype(np.int8)
    leaves = np.add.reduceat((kind >= LESS).astype(np.int64), node_start[:-1])
    leaf_start = np.concatenate(([0], np.cumsum(leaves)))
    n = int(leaf_start[-1])
    prog = Program(np.empty(n, np.int8), np.empty(n, np.int32), np.empty(n, np.float64),
                   np.empty(n, np.float64), np.empty(n, np.int32), np.empty(n, np.int32),
                   np.empty(len(flats), np.int32))
    bad = _compile_kernel(kind, np.concatenate([f.depth for f in flats]).astype(np.int64),
                          np.concatenate([f.sensor for f in flats]).astype(np.int64),
                          np.concatenate([f.a for f in flats]).astype(np.float64),
                          np.concatenate([f.b for f in flats]).astype(np.float64),
                          node_start, leaf_start, n_sensors if n_sensors is not None else 2 ** 31 - 1, *prog)
    if bad >= 0:
        _leaf_rows(flats[bad], n_sensors)  # raises with the reason
        raise GebtError(f"tree {bad + 1} cannot be compiled")
    return prog


def compile_trees_reference(trees: Seq, n_sensors: int | None = None) -> Program:
    """The pure-Python compile that tests compare `compile_trees` against."""
    rows: list = []
    entries = []
    for tree in trees:
        leaves, entry = _leaf_rows(as_flat(tree), n_sensors)
        off = len(rows)
        shift = lambda j: DONE if j == DONE else j + off  # noqa: E731
        rows += [[k, s, a, b, shift(ok), shift(ko)] for k, s, a, b, ok, ko in leaves]
        entries.append(shift(entry))
    cols = list(zip(*rows)) if rows else [[]] * 6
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
        if k == ACTION:
            speed, yaw = float(program.a[pc]), float(program.b[pc])
            pc = int(program.on_success[pc])
            continue
        v = sensors[program.sensor[pc]]
        ok = v < program.a[pc] if k == LESS else v > program.a[pc]
        pc = int(program.on_success[pc] if ok else program.on_failure[pc])
    return speed, yaw


numba_cache.key_on_imports(__name__)  # its cached kernels are keyed on the modules they inline too
