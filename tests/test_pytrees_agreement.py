"""Our reference tick agrees with py_trees, an independent behavior-tree library (SPEC 5).

The py_trees tree is built node for node from ours: memoryless Sequence/Selector composites and leaf
Behaviours that read a shared sensor vector (conditions) or write a shared command (actions). Both trees are
ticked over the same long sequence of sensor vectors, each from the command the previous tick left, so a
difference in command persistence would show.
"""

from __future__ import annotations

import functools

import numpy as np
import py_trees
import pytest
from py_trees.common import Status

from gebt import trees as T
from gebt.mapping import Mapper

N_TICKS = 10_000


class Shared:
    """The blackboard both kinds of leaf share."""

    def __init__(self):
        self.sensors = None
        self.command = [0.0, 0.0]


class ConditionLeaf(py_trees.behaviour.Behaviour):
    def __init__(self, node: T.Condition, shared: Shared):
        super().__init__(f"S{node.sensor} {node.op} {node.threshold}")
        self.node, self.shared = node, shared

    def update(self):
        value = self.shared.sensors[self.node.sensor]
        holds = value < self.node.threshold if self.node.op == "<" else value > self.node.threshold
        return Status.SUCCESS if holds else Status.FAILURE


class ActionLeaf(py_trees.behaviour.Behaviour):
    def __init__(self, node: T.Action, shared: Shared):
        super().__init__(f"action {node.speed} {node.yaw}")
        self.node, self.shared = node, shared

    def update(self):
        self.shared.command[:] = [self.node.speed, self.node.yaw]
        return Status.SUCCESS


def to_py_trees(node, shared: Shared, path="0"):
    if isinstance(node, T.Sequence):
        return py_trees.composites.Sequence(f"sequence {path}", memory=False, children=[
            to_py_trees(c, shared, f"{path}.{i}") for i, c in enumerate(node.children)])
    if isinstance(node, T.Selector):
        return py_trees.composites.Selector(f"selector {path}", memory=False, children=[
            to_py_trees(c, shared, f"{path}.{i}") for i, c in enumerate(node.children)])
    if isinstance(node, T.Condition):
        return ConditionLeaf(node, shared)
    return ActionLeaf(node, shared)


def sensor_stream(tree, n, seed):
    """Random sensor vectors in and around the threshold ranges; one in ten readings sits exactly on one of
    the tree's thresholds, so strict comparisons are exercised."""
    rng = np.random.default_rng(seed)
    vectors = np.column_stack([rng.uniform(-0.1, 2.7, (n, 3)), rng.uniform(-1.4, 1.4, n)])
    thresholds = [(node.sensor, node.threshold) for node, _ in T.walk(tree) if isinstance(node, T.Condition)]
    if thresholds:
        hits = np.flatnonzero(rng.random(n) < 0.1)
        for i, k in zip(hits, rng.integers(0, len(thresholds), hits.size)):
            sensor, value = thresholds[k]
            vectors[i, sensor] = value
    return vectors.tolist()


def changes(tree, stream) -> int:
    command, n = T.Command(), 0
    for sensors in stream:
        new = T.tick(tree, sensors, command)
        n += new != command
        command = new
    return n


def agree(tree, seed, n=N_TICKS):
    shared = Shared()
    root = to_py_trees(tree, shared)
    ours = T.Command()
    changes = 0
    for sensors in sensor_stream(tree, n, seed):
        shared.sensors = sensors
        root.tick_once()
        command = [ours[0], ours[1]]
        status = tree.tick(sensors, command)
        new = T.Command(*command)
        assert new == T.tick(tree, sensors, ours)  # the public tick says the same
        assert (status, new) == (root.status == Status.SUCCESS, tuple(shared.command)), sensors
        changes += new != ours
        ours = new
    return changes


def test_baseline_agrees_with_py_trees():
    changes = agree(T.load_tree("baseline"), seed=0)
    assert changes > 100  # the stream really moves the command around


@functools.lru_cache(maxsize=None)
def interesting_decoded_trees(count):
    """Decoded trees with several actions and conditions whose command changes often, from fixed seeds."""
    mapper = Mapper()
    rng = np.random.default_rng(2024)
    found = []
    while len(found) < count:
        tree = mapper.decode(rng.integers(0, 2, 2000)).tree
        if T.count(tree, T.Action) >= 2 and T.count(tree, T.Condition) >= 3 and T.size(tree) <= 120:
            if changes(tree, sensor_stream(tree, 300, seed=len(found))) >= 10:  # a tree that steers
                found.append(tree)
    return tuple(found)


N_RANDOM = 12


@pytest.mark.parametrize("index", range(N_RANDOM))
def test_random_decoded_trees_agree_with_py_trees(index):
    tree = interesting_decoded_trees(N_RANDOM)[index]
    assert agree(tree, seed=100 + index) > 100


def test_forced_trees_with_empty_composites_agree_with_py_trees():
    mapper = Mapper(genome_bits=16, max_wraps=1)
    forced = mapper.decode_codons([193, 7])
    assert forced.forced and forced.tree.children[0] == T.Sequence((T.Sequence(),))
    assert agree(forced.tree, seed=7, n=500) >= 1
    c, a = T.Condition(1, "<", 1.0), T.Action(0.3, 0.5)
    tree = T.Selector((T.Selector(), T.Sequence((T.Selector(), a)), T.Sequence((T.Sequence(), c, a)),
                       T.Sequence((T.Condition(0, ">", 1.0), T.Action(0.1, -0.5))), T.Sequence()))
    assert agree(tree, seed=8, n=2000) > 10


def test_command_persists_when_no_action_runs_in_both():
    tree = T.Selector((T.Sequence((T.Condition(0, "<", 0.5), T.Action(0.1, -1.0))),
                       T.Sequence((T.Condition(1, "<", 0.5), T.Action(0.2, 1.0)))))
    shared = Shared()
    root = to_py_trees(tree, shared)
    ours = T.Command()
    for sensors, expected in [((0.4, 1, 1, 0), (0.1, -1.0)), ((1, 1, 1, 0), (0.1, -1.0)),
                              ((1, 0.4, 1, 0), (0.2, 1.0)), ((1, 1, 1, 0), (0.2, 1.0))]:
        shared.sensors = sensors
        root.tick_once()
        ours = T.tick(tree, sensors, ours)
        assert ours == expected == tuple(shared.command)
