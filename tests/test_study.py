"""Studies: a grid of runs and their held-out comparison give the same files in-process, on 2 workers, after
a SIGKILLed worker and after an interrupted study resumed; bad study files are one-line errors."""

import dataclasses
import os
import signal
import sys
from pathlib import Path

import pytest
from click.testing import CliRunner

import gebt
from gebt.cli import main
from gebt.evolution import EvolveConfig, kernel_evaluator
from gebt.study import StudySpec, run_one

SPEC = {
    "study": {"name": "tiny"},
    "base": {"population": 8, "generations": 6, "duration": 6.0, "checkpoint_every": 2},
    "grid": {"seed": [1, 2], "elitism": [0, 1]},
    "heldout": {"maps": 4, "duration": 10.0, "resamples": 500},
}
FILES = ["study.csv", "summary.csv", "summary.json", "comparison/wall-following/results.csv",
         "comparison/wall-following/summary.json"]
TARGET = "seed-2_elitism-0"  # the run a fault hits


def files(folder: Path) -> dict:
    """The study's result files; the comparison names its controllers' files, so the folder is cut out."""
    out = {f: (folder / f).read_bytes().replace(str(folder).encode(), b"<study>") for f in FILES}
    for run in sorted((folder / "runs").iterdir()):
        for f in ("logbook.csv", "best.bt", "result.json"):
            out[f"{run.name}/{f}"] = (run / f).read_bytes()
    return out


@pytest.fixture(scope="module")
def straight(tmp_path_factory):
    out = tmp_path_factory.mktemp("straight") / "study"
    result = gebt.study(SPEC, out)
    assert set(result.statuses.values()) == {"new"}
    return out


def test_a_study_writes_a_row_per_run_a_summary_by_setting_and_figures(straight):
    lines = (straight / "study.csv").read_text().splitlines()
    header = lines[0].split(",")
    assert header[:5] == ["run", "setting", "task", "seed", "elitism"] and "heldout_mean" in header
    assert [line.split(",")[0] for line in lines[1:]] == [r.name for r in StudySpec.from_mapping(SPEC).runs]
    summary = (straight / "summary.csv").read_text().splitlines()
    assert [s.split(",")[:2] for s in summary[1:]] == [["elitism=0", "2"], ["elitism=1", "2"]]
    for name in ("heldout.png", "fitness_elitism_0.png", "fitness_elitism_1.png"):
        assert (straight / "figures" / name).read_bytes()[:4] == b"\x89PNG"
    results = (straight / "comparison" / "wall-following" / "results.csv").read_text()
    controllers = [line.split(",")[0] for line in results.splitlines()[1:]]
    # both references and every final tree, each on the same 4 maps
    assert sorted(set(controllers)) == sorted(["baseline", "sgba", *(r.name for r in
                                               StudySpec.from_mapping(SPEC).runs)])
    assert all(controllers.count(c) == 4 for c in controllers)


def _faulty(marker: str, fault: str):
    """A run task that, the first time it meets TARGET, flies it until generation 4 (checkpoints after
    generations 1 and 3 are on disk) and then SIGKILLs its own process or raises KeyboardInterrupt (Ctrl-C)."""

    def task(out, config, threads):
        if Path(out).name == TARGET:
            try:
                fd = os.open(marker, os.O_CREAT | os.O_EXCL | os.O_WRONLY)
            except FileExistsError:
                return run_one(out, config, threads)
            os.write(fd, str(os.getpid()).encode())
            os.close(fd)
            cfg = EvolveConfig(**config)
            real, calls = kernel_evaluator(cfg, threads), []

            def evaluate(flats, seeds):
                calls.append(1)
                if len(calls) == 5:
                    if fault == "kill":
                        os.kill(os.getpid(), signal.SIGKILL)
                    raise KeyboardInterrupt
                return real(flats, seeds)

            gebt.evolve(cfg, out, evaluate=evaluate, threads=threads)
        return run_one(out, config, threads)

    return task


def test_two_workers_and_a_killed_worker_give_the_straight_study(straight, tmp_path):
    distributed = pytest.importorskip("distributed")
    import cloudpickle

    from gebt.sim.distributed import cluster

    cloudpickle.register_pickle_by_value(sys.modules[__name__])
    marker = tmp_path / "killed"
    with cluster(workers=2) as client:
        assert isinstance(client, distributed.Client)
        plain = gebt.study(SPEC, tmp_path / "two", client=client)
        assert files(tmp_path / "two") == files(straight) and set(plain.statuses.values()) == {"new"}
        hit = gebt.study(SPEC, tmp_path / "killed_study", client=client, run_task=_faulty(str(marker), "kill"))
    with pytest.raises(ProcessLookupError):  # the worker flying TARGET really died mid-run
        os.kill(int(marker.read_text()), 0)
    assert hit.statuses[TARGET] == "resumed"  # Dask re-ran the task; it went on from the checkpoint
    assert files(tmp_path / "killed_study") == files(straight)


def test_an_interrupted_study_resumes_to_the_same_files(straight, tmp_path):
    out = tmp_path / "study"
    with pytest.raises(KeyboardInterrupt):
        gebt.study(SPEC, out, run_task=_faulty(str(tmp_path / "interrupted"), "interrupt"))
    target = out / "runs" / TARGET
    assert (target / "checkpoint.json").is_file() and not (target / "result.json").exists()
    result = gebt.study(SPEC, out)
    names = [r.name for r in StudySpec.from_mapping(SPEC).runs]
    before = names[: names.index(TARGET)]
    assert result.statuses == {n: "finished earlier" if n in before else "resumed" if n == TARGET else "new"
                               for n in names}
    assert files(out) == files(straight)
    again = gebt.study(SPEC, out)
    assert set(again.statuses.values()) == {"finished earlier"} and files(out) == files(straight)


def test_a_run_folder_of_another_configuration_is_refused(straight, tmp_path):
    import shutil

    out = tmp_path / "study"
    shutil.copytree(straight, out)
    changed = {**SPEC, "base": {**SPEC["base"], "population": 9}}
    with pytest.raises(gebt.GebtError, match="another configuration"):
        gebt.study(changed, out)


def test_more_generations_continue_the_finished_runs(straight, tmp_path):
    import shutil

    from gebt.evolution import read_logbook

    out = tmp_path / "study"
    shutil.copytree(straight, out)
    longer = gebt.study({**SPEC, "base": {**SPEC["base"], "generations": 7}}, out)
    assert set(longer.statuses.values()) == {"continued"}
    for run in longer.statuses:
        before = read_logbook(straight / "runs" / run / "logbook.csv")
        after = read_logbook(out / "runs" / run / "logbook.csv")
        assert len(after) == 7 and after[:6] == before


BAD = {
    "unknown evolve option": ("[base]\npopulaton = 5\n[grid]\nseed = [1]\n", "[base]: unknown setting 'populaton'"),
    "unknown grid option": ("[grid]\nseeds = [1, 2]\n", "[grid]: unknown setting 'seeds'"),
    "unknown held-out option": ("[grid]\nseed = [1]\n[heldout]\nmap = 5\n", "[heldout]: unknown option 'map'"),
    "unknown table": ("[grid]\nseed = [1]\n[compare]\nmaps = 5\n", "unknown table [compare]"),
    "no grid": ("[base]\npopulation = 5\n", "the grid is empty"),
    "an empty grid": ("[grid]\n", "the grid is empty"),
    "an empty grid list": ("[grid]\nseed = []\n", "'seed' is an empty list"),
    "a grid value, not a list": ("[grid]\nseed = 3\n", "'seed' must be a list"),
    "a bad grid value": ("[grid]\npopulation = [1, 10]\n", "run population-1: population must be at least 2"),
    "a wrong type": ("[grid]\npopulation = [\"ten\"]\n", "'population' must be int"),
    "an unknown reference": ("[grid]\nseed = [1]\n[heldout]\nreferences = [\"nope\"]\n", "nope"),
    "not TOML": ("[grid\n", "not valid TOML"),
    "more held-out maps than memory holds": ("[grid]\nseed = [1]\n[heldout]\nmaps = 100000000\n",
                                             "[heldout] maps: the wall-following comparison of 3 controllers on "
                                             "100,000,000 maps needs about"),
    "a reference one task of the grid does not know": (
        "[grid]\ntask = [\"wall-following\", \"navigation\"]\n[heldout]\n"
        "references = [\"baseline\", \"sgba:start=forward\"]\n",
        "'sgba:start=forward' on the navigation runs: sgba (navigation): unknown parameter 'start'"),
}


@pytest.mark.parametrize("case", list(BAD))
def test_bad_study_files_are_one_line_errors_and_write_nothing(tmp_path, case):
    text, message = BAD[case]
    path = tmp_path / "study.toml"
    path.write_text(text)
    r = CliRunner().invoke(main, ["study", str(path), "-o", str(tmp_path / "out"), "-q"])
    assert r.exit_code == 2, r.output
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("error: ") and message in lines[0], r.stderr
    assert not (tmp_path / "out").exists()


@pytest.mark.parametrize("kind", ["an evolve run folder", "a folder of other files"])
def test_a_folder_that_is_not_a_study_is_refused_before_any_run(tmp_path, kind):
    path = tmp_path / "study.toml"
    path.write_text("[base]\npopulation = 4\ngenerations = 1\nduration = 2.0\n[grid]\nseed = [1]\n")
    out = tmp_path / "out"
    if kind == "an evolve run folder":
        gebt.evolve(EvolveConfig(population=4, generations=1, duration=2.0), out)
    else:
        out.mkdir()
        (out / "notes.txt").write_text("mine")
    before = sorted(p.relative_to(out) for p in out.rglob("*"))
    r = CliRunner().invoke(main, ["study", str(path), "-o", str(out), "-q"])
    assert r.exit_code == 2 and "not a study folder" in r.stderr and len(r.stderr.strip().splitlines()) == 1
    assert sorted(p.relative_to(out) for p in out.rglob("*")) == before


def test_the_example_study_file_reads():
    spec = StudySpec.load(Path(__file__).parent.parent / "examples" / "study.toml")
    assert len(spec.runs) == 8 and spec.settings == ["maps_per_generation=1", "maps_per_generation=3"]
    assert spec.runs[0].config.population == 100 and spec.heldout["maps"] == 100


@pytest.mark.parametrize("name, runs", [("navigation-study.toml", 16), ("navigation-study-recommended.toml", 16),
                                        ("navigation-study-more-maps.toml", 8)])
def test_the_navigation_study_files_read(name, runs):
    spec = StudySpec.load(Path(__file__).parent.parent / "examples" / name)
    assert len(spec.runs) == runs and {r.config.task for r in spec.runs} == {"navigation"}
    assert spec.heldout["references"] == ["baseline", "baseline:sensors=extended", "sgba"]


def test_the_best_navigation_setup_is_seed_4_of_the_more_maps_study():
    """examples/navigation.toml with --seed 4 is that study's run of penalty 20: the same settings, field by field."""
    from gebt.evolution import EvolveConfig

    examples = Path(__file__).parent.parent / "examples"
    best = dataclasses.replace(EvolveConfig.from_toml(examples / "navigation.toml"), seed=4).validate()
    study = StudySpec.load(examples / "navigation-study-more-maps.toml")
    assert best in [r.config for r in study.runs if r.config.seed == 4 and r.config.collision_penalty == 20.0]


def test_a_two_task_study_draws_a_panel_per_task_with_its_own_references(tmp_path):
    import csv
    import json

    from figure_checks import checked_figures

    spec = {"study": {"name": "two tasks"}, "base": {"population": 8, "generations": 2, "duration": 10.0},
            "grid": {"seed": [1, 2], "task": ["wall-following", "navigation"]},
            "heldout": {"maps": 3, "duration": 20.0, "resamples": 300}}
    out = tmp_path / "study"
    with checked_figures() as checked:
        gebt.study(spec, out)
    fig = checked.figures[out / "figures" / "heldout.png"]
    panels = [ax for ax in fig.axes if ax.axison]
    assert [ax.get_title() for ax in panels] == ["wall-following", "navigation"]
    references = json.loads((out / "summary.json").read_text())["references"]
    runs = list(csv.DictReader((out / "study.csv").open()))
    for ax, task in zip(panels, ("wall-following", "navigation")):
        dashed = {line.get_label() for line in ax.get_lines() if line.get_linestyle() == "--"}
        assert dashed == {f"{c['name']} ({c['mean']:.2f})" for c in references[task]}
        lo, hi = ax.get_ylim()  # its own scale: every value of its task in view
        values = [c["mean"] for c in references[task]] + [float(r["heldout_mean"]) for r in runs if r["task"] == task]
        assert all(lo <= v <= hi for v in values)
        assert [t.get_text() for t in ax.get_xticklabels()] == [f"task={task}"]
