from gebt import load_tree
from gebt.grammar import Mapper


def test_baseline_round_trips_through_the_genotype():
    tree = load_tree("baseline")
    mapper = Mapper()
    assert mapper.decode(mapper.encode(tree, seed=1)).tree == tree
