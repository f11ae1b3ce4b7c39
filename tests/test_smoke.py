from gebt import load_tree
from gebt.grammar import Mapper


def test_baseline_round_trips_through_the_genotype():
    tree = load_tree("baseline")
    mapper = Mapper()
    assert mapper.decode(mapper.encode(tree, seed=1)).tree == tree


def test_written_files_are_readable_by_others(tmp_path):
    import stat

    from gebt.fileio import write_text

    path = write_text(tmp_path / "shared.txt", "hello\n")
    assert path.read_text() == "hello\n"
    assert path.stat().st_mode & stat.S_IROTH
    assert not list(tmp_path.glob(".*.tmp"))  # no temporary left behind
