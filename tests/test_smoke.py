from gebt import load_tree
from gebt.mapping import Mapper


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


def test_a_moved_modules_old_path_imports_the_same_module_and_says_where_it_went():
    import importlib
    import subprocess
    import sys

    from gebt import MOVED_MODULES

    for old, new in MOVED_MODULES.items():
        assert importlib.import_module(new).__name__ == new
    # a fresh interpreter: the old path is imported for the first time there, so the warning is raised
    code = ("import warnings, gebt.sim.kernel\nwith warnings.catch_warnings(record=True) as w:\n"
            "    warnings.simplefilter('always')\n    import gebt.kernel as old\n    from gebt import plots\n"
            "print(old is gebt.sim.kernel, plots.__name__, [str(x.message) for x in w])")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout
    assert out.strip() == ("True gebt.views.plots ['gebt.kernel is now gebt.sim.kernel', "
                           "'gebt.plots is now gebt.views.plots']")
