"""The navigation task's start placement as a setting (issue 23): `start` in the API, `--start` on the commands,
recorded in run folders, comparisons and episodes; run folders from before it read as the open floor, keep
their checkpoints' digests and fly as they did. (The placement's geometry: tests/test_navigation_world.py.)"""

import json
from pathlib import Path

import numpy as np
import pytest

from gebt.comparison import compare
from gebt.errors import GebtError
from gebt.evolution import EvolveConfig, Run, evolve
from gebt.sim.simulation import fly, simulate
from gebt.tasks import infer_start, make_map, run_start
from helpers import run

NAV = "navigation"


def test_simulate_and_fly_take_the_placement_for_maps_given_by_seed():
    a = simulate(["sgba"], [3], task=NAV, duration=10.0)
    b = simulate(["sgba"], [make_map(NAV, 3, "wall")], task=NAV, duration=10.0)
    c = simulate(["sgba"], [3], task=NAV, duration=10.0, start="open")
    d = simulate(["sgba"], [make_map(NAV, 3, "open")], task=NAV, duration=10.0, start="wall")  # a Map keeps its own
    assert a.start == "wall" and c.start == "open"
    assert a.fitness[0, 0] == b.fitness[0, 0] and c.fitness[0, 0] == d.fitness[0, 0] != a.fitness[0, 0]
    ep = fly("sgba", 3, task=NAV, duration=5.0, start="open")
    assert ep.settings["start"] == "open" and ep.map.start == make_map(NAV, 3, "open").start
    assert "start" not in fly("baseline", 3, duration=1.0).settings  # wall-following settings as they were
    with pytest.raises(GebtError, match="wall-following task has one start placement, open; not 'wall'"):
        simulate(["baseline"], [1], duration=1.0, start="wall")
    with pytest.raises(GebtError, match="start placement must be one of wall, open"):
        fly("sgba", 1, task=NAV, duration=1.0, start="corner")


# digests of gebt before start placements (main cb11968, whose default crash model was block): a run folder
# written then must still match its checkpoint
OLD_DIGESTS = {"wall-following": "f69bc107803a6a6e", "navigation": "9abc8fe066069990"}


def test_evolve_config_records_the_placement_and_old_run_folders_read_as_open(tmp_path):
    assert EvolveConfig().validate().start == "" and EvolveConfig().placement() == "open"  # its only one
    assert EvolveConfig(start="open").validate().start == "open"  # as a wall-following run folder reads
    cfg = EvolveConfig(task=NAV, duration=600.0)
    assert cfg.start == "" and cfg.placement() == "wall" and cfg.validate().start == "wall"
    old = EvolveConfig(crash="block")
    assert old.validate().digest() == old.digest() == OLD_DIGESTS["wall-following"]
    assert EvolveConfig(task=NAV, duration=600.0, start="open", crash="block").digest() == OLD_DIGESTS["navigation"]
    assert EvolveConfig(task=NAV, duration=600.0, crash="block").digest() != OLD_DIGESTS["navigation"]
    with pytest.raises(GebtError, match="start placement must be one of"):
        EvolveConfig(task=NAV, start="floor").validate()
    with pytest.raises(GebtError, match="one start placement"):
        EvolveConfig(start="wall").validate()
    # a config.toml without `start` is a run folder from before placements: the open floor
    (tmp_path / "config.toml").write_text(EvolveConfig(task=NAV, duration=600.0).validate().to_toml()
                                          .replace('start = "wall"\n', ""))
    assert EvolveConfig.from_run(tmp_path).start == "open" and run_start(tmp_path) == "open"
    assert EvolveConfig.from_toml(tmp_path / "config.toml").start == ""  # a settings file: today's default
    assert EvolveConfig.from_toml(tmp_path / "config.toml", recorded=True).start == "open"


def _tiny(task=NAV, **kw):
    return EvolveConfig(task=task, population=4, generations=2, duration=20.0, **kw)


def _make_old(folder: Path) -> None:
    """Rewrite a run folder's config.toml as gebt wrote it before start placements: no `start`."""
    p = folder / "config.toml"
    text = p.read_text()
    assert 'start = "open"\n' in text
    p.write_text(text.replace('start = "open"\n', ""))


def test_an_old_navigation_run_folder_resumes_and_is_compared_on_its_open_start_maps(tmp_path):
    old, new = tmp_path / "old", tmp_path / "new"
    evolve(_tiny(start="open"), old, progress=False)
    evolve(_tiny(), new, progress=False)
    _make_old(old)
    assert run_start(old) == "open" and run_start(new) == "wall" and Run.load(old).config.start == "open"
    # resumed for more generations: the checkpoint's digest still matches, and it goes on under the open start
    grown = evolve(out=old, resume=True, progress=False, generations=3)
    assert grown.config.start == "open" and len(grown.logbook) == 3
    assert 'start = "open"' in (old / "config.toml").read_text()  # the rewritten file names what it was
    # a comparison flies the maps the run folders record when they agree, else the default; --start decides
    assert infer_start(NAV, None, [str(old)]) == "open" and infer_start(NAV, None, [str(new)]) == "wall"
    assert infer_start(NAV, None, [str(old), str(new)]) == "wall" and infer_start(NAV, "open", [str(new)]) == "open"
    c = compare([str(old), "sgba"], maps=2, duration=20.0, n_resamples=10)
    assert c.summary["settings"]["start"] == "open"
    want = simulate([str(old), "sgba"], range(2), task=NAV, duration=20.0, start="open").fitness
    assert np.array_equal(np.vstack([c.fitness[n] for n in c.names]), want)
    assert compare(["baseline", "sgba"], maps=1, duration=2.0, n_resamples=10).summary["settings"].get("start") \
        is None  # wall-following summaries as they were


def test_start_on_the_command_line(tmp_path):
    r = run("simulate", "sgba", "--task", NAV, "--map-seed", 2, "--duration", 4, "--start", "open",
            "-o", tmp_path / "s")
    assert r.exit_code == 0, r.output
    metrics = json.loads((tmp_path / "s" / "metrics.json").read_text())
    assert metrics["start"] == "open"
    r = run("simulate", "sgba", "--task", NAV, "--map-seed", 2, "--duration", 4, "-o", tmp_path / "w")
    assert json.loads((tmp_path / "w" / "metrics.json").read_text())["start"] == "wall"
    r = run("map", "--task", NAV, "--seed", 2, "--start", "open", "-o", tmp_path / "m.json")
    assert r.exit_code == 0
    r = run("simulate", "sgba", "--map", tmp_path / "m.json", "--start", "wall", "-o", tmp_path / "x")
    assert r.exit_code == 2 and "a --map file or --empty room has its own" in r.output
    r = run("compare", "sgba", "baseline", "--task", NAV, "--maps", 2, "--duration", 4, "--start", "open",
            "--resamples", 10, "-q", "-o", tmp_path / "c")
    assert r.exit_code == 0, r.output
    assert json.loads((tmp_path / "c" / "summary.json").read_text())["settings"]["start"] == "open"
    r = run("evolve", "--task", NAV, "--population", 4, "--generations", 1, "--duration", 4, "--start", "open",
            "-q", "-o", tmp_path / "e")
    assert r.exit_code == 0, r.output
    assert 'start = "open"' in (tmp_path / "e" / "config.toml").read_text()
    r = run("evolve", "--population", 4, "--generations", 1, "--duration", 4, "--start", "wall", "-q",
            "-o", tmp_path / "f")
    assert r.exit_code == 2 and "one start placement" in r.output
    r = run("compare", "--help")
    assert "--start [wall|open]" in r.output
