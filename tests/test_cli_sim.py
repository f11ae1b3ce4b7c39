import csv
import json

import pytest

from gebt.errors import GebtError
from gebt.world import load_map, random_room
from helpers import run


def test_map_describe_save_and_draw(tmp_path):
    r = run("map", "--seed", 4)
    assert r.exit_code == 0 and "random-room seed 4" in r.output and "start x=" in r.output
    r = run("map", "--seed", 4, "-o", tmp_path / "m.json")
    assert r.exit_code == 0
    assert load_map(tmp_path / "m.json").same_as(random_room(4))
    r = run("map", "--empty", "-o", tmp_path / "e.png")
    assert r.exit_code == 0 and (tmp_path / "e.png").read_bytes()[:4] == b"\x89PNG"


def test_map_bad_options(tmp_path):
    r = run("map", "--seed", 1, "--empty")
    assert r.exit_code == 2 and "error: --seed and --empty exclude each other" in r.output
    r = run("map", "-o", tmp_path / "m.txt")
    assert r.exit_code == 2 and "error:" in r.output and ".json" in r.output
    assert not (tmp_path / "m.txt").exists()


def test_simulate_writes_trajectory_metrics_and_plots(tmp_path):
    out = tmp_path / "run"
    r = run("simulate", "baseline", "--map-seed", 2, "--duration", 6, "-o", out, "--gif")
    assert r.exit_code == 0, r.output
    assert "fitness" in r.output
    rows = list(csv.reader((out / "trajectory.csv").open()))
    assert rows[0][:4] == ["t", "x", "y", "psi"] and "cmd_r" in rows[0] and "left_noisy" in rows[0]
    assert len(rows) == 1 + 120
    metrics = json.loads((out / "metrics.json").read_text())
    assert metrics["map_seed"] == 2 and metrics["controller"] == "baseline" and metrics["duration"] == 6.0
    assert {"fitness", "collisions", "band_time", "distance", "coverage", "lap_time", "final_pose"} <= set(metrics)
    assert (out / "trajectory.png").read_bytes()[:4] == b"\x89PNG"
    assert (out / "trajectory.gif").read_bytes()[:3] == b"GIF"


def test_simulate_on_a_map_file_and_a_tree_file(tmp_path):
    run("map", "--seed", 9, "-o", tmp_path / "m.json")
    (tmp_path / "straight.bt").write_text("selector\n    action speed=0.2 yaw=0.0\n")
    r = run("simulate", tmp_path / "straight.bt", "--map", tmp_path / "m.json", "--duration", 3,
            "--sensor-noise", 0, "-o", tmp_path / "o")
    assert r.exit_code == 0, r.output
    metrics = json.loads((tmp_path / "o" / "metrics.json").read_text())
    assert metrics["controller"] == "straight" and metrics["sensor_noise"] == 0.0 and metrics["map_seed"] == 9


def test_simulate_refuses_bad_input_without_writing(tmp_path):
    bad = tmp_path / "bad.json"
    bad.write_text('{"format": "gebt-map", "version": 1, "width": 6, "height": 6, "segments": [[0, 0, 6]], '
                   '"circles": [], "start": [3, 3, 0]}')
    inside = random_room(0).to_dict()
    inside["circles"] = [[3.0, 3.0, 0.5]]
    inside["start"] = [3.0, 3.2, 0.0]
    (tmp_path / "inside.json").write_text(json.dumps(inside))
    (tmp_path / "broken.json").write_text("{not json")
    (tmp_path / "bad.bt").write_text("selector\n    wings > 3\n")
    cases = [
        (["simulate", "baseline", "--map", bad], "segments[0] must be a list of 4 numbers"),
        (["simulate", "baseline", "--map", tmp_path / "inside.json"], "inside an obstacle"),
        (["simulate", "baseline", "--map", tmp_path / "broken.json"], "not valid JSON"),
        (["simulate", "baseline", "--map", tmp_path / "none.json"], "no such map file"),
        (["simulate", "nothing-here"], "nothing-here: no such controller file or run folder"),
        (["simulate", tmp_path / "bad.bt"], "unknown sensor 'wings'"),
        (["simulate", "baseline", "--sensor-noise", -1], "noise"),
        (["simulate", "baseline", "--duration", 0], "duration"),
        (["simulate", "baseline", "--dt", 0.5], "time step"),
        (["simulate", "baseline", "--map-seed", 1, "--empty"], "choose one of"),
        (["simulate", "baseline", "--map-seed", -1], "--map-seed"),
    ]
    for args, reason in cases:
        r = run(*args, "-o", tmp_path / "out")
        assert r.exit_code == 2, (args, r.output)
        assert r.output.startswith("error: ") and reason in r.output and "Traceback" not in r.output, r.output
        assert not (tmp_path / "out").exists()
    r = run("simulate", "baseline", "--frobnicate")
    assert r.exit_code == 2 and "No such option" in r.output


def test_bench_prints_its_figures():
    r = run("bench", "--trees", 2, "--maps", 2, "--duration", 2)
    assert r.exit_code == 0, r.output
    for word in ("agent-steps per second", "wall time", "peak resident memory", "compile / cache load"):
        assert word in r.output
    import re

    # what was measured, not a label; no threshold on speed: CI machines are loaded
    assert "2 trees x 2 maps x 2 s = 160 agent-steps" in r.output
    steps = float(re.search(r"agent-steps per second\s+([\d.e+-]+) million", r.output)[1])
    assert steps > 0.0
    assert float(re.search(r"per-episode path\s+([\d.e+-]+) million per CPU-second", r.output)[1]) > 0.0
    r = run("bench", "--trees", 2, "--maps", 2, "--duration", 2, "--perturb", "crazyflie")
    assert r.exit_code == 0, r.output
    assert "perturbation crazyflie: 160 agent-steps a batch" in r.output
    assert re.search(r"perturbed / nominal  [\d.]+ \(best\)", r.output)


def test_the_command_s_own_figures_come_from_a_run_of_its_own(tmp_path, monkeypatch):
    from gebt.bench import command_figures

    monkeypatch.chdir(tmp_path)  # a run folder left behind would show here
    f = command_figures(seed=3, population=4, generations=3, duration=2.0)
    assert f["wall_s"] > f["kernel_s"] > 0 and f["ratio"] == f["wall_s"] / f["kernel_s"]
    assert list(tmp_path.iterdir()) == []
    with pytest.raises(GebtError, match=r"as a command failed \(2\): error: threads must be"):
        command_figures(threads=10_000, population=4, generations=2, duration=2.0)


def test_an_episode_writes_the_files_gebt_simulate_writes(tmp_path):
    import gebt

    r = run("simulate", "baseline", "--map-seed", "2", "--duration", "4", "--trace", "--gif",
            "-o", str(tmp_path / "cli"))
    assert r.exit_code == 0, r.output
    names = gebt.fly("baseline", 2, duration=4.0, trace=True).write(tmp_path / "api", gif=True)
    assert sorted(names) == sorted(p.name for p in (tmp_path / "cli").iterdir())
    for name in ("trajectory.csv", "metrics.json", "trace.csv"):
        assert (tmp_path / "api" / name).read_text() == (tmp_path / "cli" / name).read_text(), name


def test_a_log_path_it_cannot_write_leaves_no_episode_files(tmp_path):
    blocker = tmp_path / "a_file"
    blocker.write_text("")
    r = run("simulate", "baseline", "--duration", "3", "-o", str(tmp_path / "out"), "--log-csv",
            str(blocker / "log.csv"))
    assert r.exit_code == 2 and f"({blocker} is a file, not a folder)" in r.output, r.output
    assert len(r.output.strip().splitlines()) == 1 and not (tmp_path / "out").exists()
