"""Every figure a command writes, drawn for real evolved trees on both tasks, gives a reader what it needs: axes
labelled (or deliberately bare), no legend or text cut off at the figure's edge, no matplotlib warning
(figure_checks.checked_figures: every warning an error)."""

from pathlib import Path

import pytest
from click.testing import CliRunner

from figure_checks import checked_figures
from gebt.cli import main

TASKS = ("wall-following", "navigation")
DURATION = {"wall-following": 20, "navigation": 40}  # s: long enough to turn, return and collide


def run(*args):
    r = CliRunner().invoke(main, [str(a) for a in args])
    if r.exception is not None and not isinstance(r.exception, SystemExit):
        raise r.exception  # the failed check or the warning itself, with its traceback
    assert r.exit_code == 0, r.output
    return r


@pytest.fixture(scope="module")
def evolved(tmp_path_factory):
    """Per task a small evolved run (single objective) and a Pareto run validated on other maps, the trees
    mutated from the baseline as a real run's are; their own figures are checked as they are written."""
    root = tmp_path_factory.mktemp("evolved")
    runs, seen = {}, {}
    with checked_figures() as checked:
        for task in TASKS:
            common = ["--task", task, "--population", 12, "--generations", 4, "--duration", DURATION[task],
                      "--seed", 3]
            run("evolve", *common, "-o", root / f"{task}-run")
            run("evolve", *common, "--objectives", "fitness,collisions", "--select-final", "validate",
                "--validation-maps", 3, "-o", root / f"{task}-pareto")
            runs[task] = (root / f"{task}-run", root / f"{task}-pareto")
    seen["evolve"] = checked
    return runs, seen


def written(folder):
    """The figures written under `folder`: a PNG by its path, a GIF as "animation" (its frames are checked as
    it is made, through a temporary file)."""
    return sorted((p if p.suffix == ".png" else "animation" for p in folder.rglob("*")
                   if p.suffix in (".png", ".gif")), key=str)


def all_checked(files, checked):
    return set(files) <= set(checked) and sum(f == "animation" for f in files) <= checked.count("animation")


def test_evolve_writes_readable_figures(evolved):
    runs, seen = evolved
    names = {p.relative_to(p.parents[1]).as_posix() if p.parent.name == "pareto" else p.name
             for p in seen["evolve"] if isinstance(p, Path)}
    assert {"fitness.png", "best.png", "pareto/front.png"} <= names
    for single, pareto in runs.values():
        assert all_checked(written(single) + written(pareto), seen["evolve"])


@pytest.mark.parametrize("task", TASKS)
def test_every_flight_figure_is_readable(evolved, task, tmp_path):
    single, pareto = evolved[0][task]
    d = DURATION[task]
    with checked_figures() as checked:
        run("show", single / "best.bt", "--task", task, "-o", tmp_path / "tree.png")
        run("map", "--task", task, "--seed", 3, "-o", tmp_path / "map.png")
        run("simulate", single, "--map-seed", 3, "--duration", d, "--trace", "-o", tmp_path / "traced")
        # the animation draws a frame a tick (at most 240): a short flight keeps it quick, the frame the same
        run("simulate", single, "--map-seed", 3, "--duration", 2, "--gif", "-o", tmp_path / "animated")
        run("simulate", pareto, "--map-seed", 3, "--duration", d, "-o", tmp_path / "plain")
        run("simulate", "sgba", "--task", task, "--map-seed", 3, "--duration", d, "--trace", "-o", tmp_path / "sgba")
        run("trajectories", "baseline", "sgba", single, pareto, "--task", task, "--map-seed", 3, "--duration", d,
            "-o", tmp_path / "trajectories.png")
        run("plot-evolution", single, pareto, "-o", tmp_path / "evolution.png")
        run("compare", "baseline", "sgba", single, pareto, "--task", task, "--maps", 3, "--duration", d,
            "--resamples", 500, "-o", tmp_path / "compare")
        run("robustness", "baseline", single, "--task", task, "--maps", 1, "--duration", 10, "-q",
            "-o", tmp_path / "robustness")
    files = written(tmp_path)
    assert len(files) >= 16 and "animation" in files and all_checked(files, checked)


def test_a_study_sized_comparison_writes_readable_figures(tmp_path):
    """A study compares a tree per run (16 and more, long names): each figure's key stays off its data and its
    title and inside the figure."""
    from gebt import format_tree, load_tree

    text = format_tree(load_tree("baseline"))
    trees = [tmp_path / f"seed-{seed}_sensors-exploration_collision_penalty-5.0.bt" for seed in range(1, 10)]
    for tree in trees:
        tree.write_text(text)
    with checked_figures() as checked:
        run("compare", "baseline", "sgba", *trees, "--maps", 2, "--duration", 5, "--resamples", 200,
            "-o", tmp_path / "compare")
    files = written(tmp_path / "compare")
    assert len(files) == 3 + 10 and all_checked(files, checked)


def test_the_flight_figure_is_readable(evolved, tmp_path):
    single, _ = evolved[0]["wall-following"]
    log = tmp_path / ("a_long_folder_name_" * 4) / "flight.csv"  # the title names the log, not its long path
    with checked_figures() as checked:
        run("simulate", single, "--map-seed", 3, "--duration", 30, "--log-csv", log, "-o", tmp_path / "sim")
        run("flight", log, "--map-seed", 3, "--tree", single, "-o", tmp_path / "with-tree")
        run("flight", log, "-o", tmp_path / "bare")
    assert len(written(tmp_path)) == 3 and all_checked(written(tmp_path), checked)


@pytest.mark.parametrize("task", TASKS)
def test_the_report_embeds_readable_figures(evolved, task, tmp_path):
    single, pareto = evolved[0][task]
    with checked_figures() as checked:
        for folder in (single, pareto):
            run("report", folder, "--maps", 2, "--resamples", 200, "-o", tmp_path / f"{folder.name}.html")
    assert checked.count("embedded") >= 8


def test_a_two_task_study_writes_readable_figures(tmp_path):
    spec = tmp_path / "study.toml"
    spec.write_text('[study]\nname = "two tasks"\n[base]\npopulation = 8\ngenerations = 3\nduration = 20.0\n'
                    '[grid]\nseed = [1, 2]\ntask = ["wall-following", "navigation"]\n'
                    '[heldout]\nmaps = 3\nduration = 30.0\nresamples = 300\n')
    with checked_figures() as checked:
        run("study", spec, "-o", tmp_path / "study")
    files = written(tmp_path / "study" / "figures")
    assert [p.name for p in files] == ["fitness_task_navigation.png", "fitness_task_wall-following.png",
                                       "heldout.png"]
    assert all_checked(files, checked)
