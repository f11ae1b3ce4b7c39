"""The numba tree compiler agrees with its pure-Python reference, and refuses malformed trees the same way."""

import numpy as np
import pytest

from gebt import trees as T
from gebt.sim.compile import compile_trees, compile_trees_reference
from gebt.errors import GebtError
from gebt.mapping import Mapper
from helpers import random_trees

ODD = T.parse_tree("""
sequence
    selector
    sequence
    selector
        sequence
            front < 0.3
        action speed=0.1 yaw=0.2
    left > 0.5
    selector
        sequence
        right < 1.0
    action speed=0.2 yaw=-0.5
""")


def assert_same(p, q):
    assert len(p) == len(q)
    for x, y in zip(p, q):
        assert x.dtype == y.dtype and np.array_equal(x, y)


def test_numba_compile_matches_reference_on_many_trees():
    trees = random_trees(300, 1, flat=True) + [T.load_tree("baseline"), ODD, T.Selector(), T.Sequence()]
    assert_same(compile_trees(trees, 4), compile_trees_reference(trees, 4))
    for tree in trees[-6:]:
        assert_same(compile_trees([tree], 4), compile_trees_reference([tree], 4))


def test_baseline_mutants_compile_alike():
    mapper = Mapper()
    base = mapper.encode(T.load_tree("baseline"), seed=3)
    rng = np.random.default_rng(0)
    trees = []
    for _ in range(200):
        bits = base.copy()
        bits[rng.random(bits.size) < 0.01] ^= 1
        trees.append(mapper.decode(bits).flat)
    assert_same(compile_trees(trees, 4), compile_trees_reference(trees, 4))


def test_malformed_trees_are_refused_with_the_reason():
    bad_sensor = T.Selector((T.Condition(7, "<", 0.1), T.Action(0.1, 0.0)))
    with pytest.raises(GebtError, match="sensor 7"):
        compile_trees([T.load_tree("baseline"), bad_sensor], 4)
    flat = T.to_flat(T.load_tree("baseline"))
    broken = flat._replace(depth=flat.depth.copy())
    broken.depth[3] = 5
    with pytest.raises(GebtError, match="does not follow its parent"):
        compile_trees([broken], 4)
    leaf_root = T.FlatTree(np.array([T.ACTION], np.int8), np.array([0], np.int32), np.array([-1], np.int32),
                           np.array([0.1]), np.array([0.0]))
    with pytest.raises(GebtError, match="root must be a sequence or a selector"):
        compile_trees([leaf_root], 4)
