"""The crash models (stop, the default; block, hold, predict) and the sensor update period: kernel against the
reference, scripted crashes, the options through the API, the CLI and run folders, and run folders written when
the default was block (docs/simulator.md)."""

import json
import math
import re

import numpy as np
import pytest
from click.testing import CliRunner

from gebt import EvolveConfig, evolve, load_tree, parse_tree
from gebt.cli import main
from gebt.errors import GebtError
from gebt.sim.reference import reference_episode
from gebt.sim.simulation import fly, simulate
from gebt.study import StudySpec
from gebt.world import Map, empty_room, random_room
from helpers import interrupting, mutants, random_trees

from test_simulator import agree_with_reference as agree

BASELINE = load_tree("baseline")
PUSH = parse_tree("selector\n    action speed=0.5 yaw=0.0\n")  # straight ahead, into the east wall
PUSH_START = (5.0, 3.0, 0.0)


# --- a scripted crash --------------------------------------------------------------------------------------


def test_a_scripted_crash_freezes_the_drone_under_stop_and_not_under_block():
    m = empty_room(start=PUSH_START)
    lap = empty_room(start=(0.4, 3.0, math.pi / 2))  # the baseline follows the walls round without a crash
    block = fly(BASELINE, lap, duration=150.0, sensor_noise=0.0, crash="block")
    stop = fly(BASELINE, lap, duration=150.0, sensor_noise=0.0, crash="stop")
    assert block.metrics["crash_time"] is None and block.metrics == stop.metrics
    np.testing.assert_array_equal(block.trajectory, stop.trajectory)
    # a push straight on reaches the threshold before the body touches
    block = fly(PUSH, m, duration=20.0, sensor_noise=0.0, crash="block")
    stop = fly(PUSH, m, duration=20.0, sensor_noise=0.0, crash="stop")
    t_crash = stop.metrics["crash_time"]
    assert t_crash is not None and t_crash == block.metrics["crash_time"]
    assert stop["front"][-1] < 0.1 <= stop["front"][-2]  # the flight ended on the first tick closer than 0.1 m
    assert stop["t"][-1] == t_crash and len(stop["t"]) == round(t_crash / 0.05) + 1
    assert stop.metrics["final_pose"][0] == stop["x"][-1] and stop.metrics["collisions"] == 0
    assert 6.0 - 0.1 < stop.metrics["final_pose"][0] < 6.0 - 0.07
    # under block the drone flies on: it reaches the wall, collides, and the episode runs its 20 s
    assert len(block["t"]) == 400 and block.metrics["collisions"] == 1
    assert block.metrics["final_pose"][0] > stop.metrics["final_pose"][0]
    # the same crash in the batch kernel
    res = simulate([PUSH], [m], duration=20.0, sensor_noise=0.0, crash="stop")
    assert res.crash_time[0, 0] == t_crash and res.final_pose[0, 0, 0] == stop.metrics["final_pose"][0]


def test_a_touch_without_a_near_ray_ends_the_flight_under_stop():
    """Flying diagonally into a corner post, no ray passes within the threshold before the body touches."""
    post = Map(6.0, 6.0, empty_room().segments, [[4.0, 4.0, 0.05]], (3.0, 3.0, math.pi / 4 + 0.3))
    stop = agree(PUSH, post, duration=10.0, sensor_noise=0.0, crash="stop", crash_threshold=0.0)
    assert stop.metrics["collisions"] == 1 and stop["collision"][-1] == 1
    assert stop.metrics["crash_time"] == stop["t"][-1]
    # frozen at the pose the blocked move came from: the last row's pose is the final one
    np.testing.assert_array_equal(stop.metrics["final_pose"], [stop["x"][-1], stop["y"][-1], stop["psi"][-1]])
    block = fly(PUSH, post, duration=10.0, sensor_noise=0.0, crash="block")
    assert block.metrics["crash_time"] == stop.metrics["crash_time"]


def test_hold_releases_on_noise_where_stop_ends_the_flight():
    m = empty_room(start=PUSH_START)
    hold = fly(PUSH, m, duration=20.0, sensor_noise=0.02, crash="hold")
    stop = fly(PUSH, m, duration=20.0, sensor_noise=0.02, crash="stop")
    held = (hold["u"][1:] == 0.0) & (hold["x"][1:] == hold["x"][:-1])
    assert held.sum() > 10  # ticks with no motion at all...
    first = np.argmax(held) + 1
    assert hold["x"][-1] > hold["x"][first]  # ...from which noise released it to creep on, up to the wall
    assert len(hold["t"]) == 400 and len(stop["t"]) < 400
    assert hold.metrics["crash_time"] > stop.metrics["crash_time"]  # held (on noisy readings) before it got there


def test_predict_freezes_the_drone_short_of_the_wall_without_a_touch():
    """Upstream Swarmulator's rule: no motion while the move and the second after it meet the wall. From rest,
    the first step's speed (0.05 m/s for a 0.5 m/s command) over 1.05 s is the margin it stops at."""
    m = empty_room(start=PUSH_START)
    ep = agree(PUSH, m, duration=20.0, sensor_noise=0.0, crash="predict")
    assert len(ep["t"]) == 400 and ep.metrics["collisions"] == 0 and ep.metrics["crash_time"] is None
    frozen = (ep["x"][1:] == ep["x"][:-1]) & (ep["u"][1:] == 0.0)
    assert frozen.sum() > 100  # ...on most ticks once there, released for one slow step in between
    margin = 0.07 + 0.05 * (0.05 + 1.0)  # its last free line ended short of this; then one step of 2.5 mm
    assert 6.0 - margin < ep.metrics["final_pose"][0] <= 6.0 - margin + 0.05 * 0.05
    assert ep["front"].min() > 0.1
    # a slow push (0.02 m/s: a line of 2 cm) comes within the threshold: a crash, still without a touch
    slow = parse_tree("selector\n    action speed=0.02 yaw=0.0\n")
    ep = agree(slow, empty_room(start=(5.5, 3.0, 0.0)), duration=40.0, sensor_noise=0.0, crash="predict")
    assert ep.metrics["collisions"] == 0 and ep.metrics["crash_time"] is not None
    k = round(ep.metrics["crash_time"] / 0.05)
    assert ep["front"][k] < 0.1 <= ep["front"][k - 1]  # the crash time: as under every model
    assert len(ep["t"]) == 800 and ep.metrics["final_pose"][0] < 6.0 - 0.07


def test_predict_keeps_pose_and_theta_on_a_frozen_tick_and_lets_a_turn_away_go():
    """A tree that stops and turns near the wall is released (its line is empty); one that turns while it still
    pushes stays frozen, heading and all, as upstream keeps the whole state."""
    turn = parse_tree("selector\n    sequence\n        front < 0.4\n        action speed=0.0 yaw=1.0\n"
                      "    action speed=0.5 yaw=0.0\n")
    push_turn = parse_tree("selector\n    sequence\n        front < 0.8\n        action speed=0.5 yaw=1.0\n"
                           "    action speed=0.5 yaw=0.0\n")
    m = empty_room(start=(4.0, 3.0, 0.0))
    freed = agree(turn, m, duration=20.0, sensor_noise=0.0, crash="predict")
    assert abs(freed["psi"][-1]) > 0.5 and freed.metrics["collisions"] == 0
    stuck = agree(push_turn, m, duration=20.0, sensor_noise=0.0, crash="predict")
    held = (stuck["u"][1:] == 0.0) & (stuck["psi"][1:] == stuck["psi"][:-1])
    assert held.sum() > 50 and stuck.metrics["collisions"] == 0


def test_predict_still_counts_a_touch_from_drift():
    """The prediction follows the velocity; the flow deck's drift is not in it, so a drifting drone can touch:
    then the body test of block applies, and it counts as under every model."""
    res = simulate([PUSH, BASELINE], range(30), duration=60.0, crash="predict",
                   perturb={"position_drift": 0.05})
    assert res.collisions.sum() > 0
    agree(PUSH, empty_room(start=PUSH_START), duration=20.0, crash="predict", perturb={"position_drift": 0.05})


# --- kernel against the reference under every model ------------------------------------------------------


CASES = ([(BASELINE, 0, 0.02), (BASELINE, 5, 0.0), ("sgba:start=forward", 1, 0.02), ("sgba", 22, 0.02)]
         + [(t, s, 0.02) for t, s in zip(random_trees(2, seed=3), [2, 3])]
         + [(t, s, 0.05) for t, s in zip(mutants(2, seed=4), [6, 7])])


@pytest.mark.parametrize("crash", ["block", "stop", "hold", "predict"])
@pytest.mark.parametrize("case", range(len(CASES)))
def test_kernel_matches_the_reference_under_each_crash_model(case, crash):
    t, seed, sigma = CASES[case]
    agree(t, random_room(seed), sensor_noise=sigma, crash=crash, crash_threshold=0.12)


@pytest.mark.parametrize("crash", ["block", "stop", "hold", "predict"])
def test_kernel_matches_the_reference_into_a_wall_and_a_circle(crash):
    agree(PUSH, empty_room(start=PUSH_START), duration=8.0, sensor_noise=0.02, crash=crash)
    circle = Map(6.0, 6.0, empty_room().segments, [[4.0, 3.0, 0.3]], (2.0, 3.0, 0.0))
    agree(PUSH, circle, duration=8.0, sensor_noise=0.0, crash=crash, crash_threshold=0.08)


@pytest.mark.parametrize("period", [0.1, 0.25])
def test_kernel_matches_the_reference_with_a_sensor_period(period):
    for t, seed in ((BASELINE, 0), (mutants(1, seed=9)[0], 4)):
        ep = agree(t, random_room(seed), sensor_noise=0.02, sensor_period=period, crash="block")
        ticks = round(period / 0.05)
        noisy = ep["left_noisy"]
        # readings change only on update ticks and are held in between
        changed = np.flatnonzero(np.diff(noisy) != 0.0) + 1
        assert changed.size > 5 and np.all(changed % ticks == 0)
    agree("sgba:start=forward", random_room(3), sensor_noise=0.02, sensor_period=period, crash="hold")
    agree(mutants(1, seed=5)[0], random_room(6), sensor_noise=0.02, sensor_period=period, crash="predict")


# --- defaults, settings and refusals ---------------------------------------------------------------------


def test_defaults_are_stop_with_a_reading_every_tick():
    trees = [BASELINE] + random_trees(3, seed=5)
    default = simulate(trees, range(6), duration=30.0)
    stop = simulate(trees, range(6), duration=30.0, crash="stop", crash_threshold=0.1, sensor_period=0.05)
    assert default.crash == "stop" and default.sensor_period == 0.0
    for name in ("fitness", "collisions", "band_time", "distance", "coverage", "final_pose", "crash_time"):
        np.testing.assert_array_equal(getattr(default, name), getattr(stop, name))
    for make in (EvolveConfig, lambda: StudySpec.from_mapping({"grid": {"seed": [1]}}).runs[0].config):
        assert make().crash == "stop"
    assert fly(BASELINE, 0, duration=5.0).settings["crash"] == "stop"
    import inspect

    from gebt import compare, robustness
    from gebt.comparison import trajectories

    for f in (simulate, fly, reference_episode, compare, robustness, trajectories):
        assert inspect.signature(f).parameters["crash"].default == "stop", f.__name__


def test_block_records_the_crash_time_stop_ends_the_flight_at():
    trees = [BASELINE] + random_trees(3, seed=5)
    plain = simulate(trees, range(6), duration=30.0, crash="block")
    same = simulate(trees, range(6), duration=30.0, crash="block", crash_threshold=0.3, sensor_period=0.05)
    for name in ("fitness", "collisions", "band_time", "distance", "coverage", "final_pose"):
        np.testing.assert_array_equal(getattr(plain, name), getattr(same, name))
    # the crash time is recorded under block too; it depends on the threshold, the flight does not
    wider = ~np.isnan(same.crash_time)
    assert np.all(wider[~np.isnan(plain.crash_time)]) and wider.sum() > (~np.isnan(plain.crash_time)).sum() > 0
    assert np.all(same.crash_time[~np.isnan(plain.crash_time)] <= plain.crash_time[~np.isnan(plain.crash_time)])
    assert plain.crash == "block" and plain.sensor_period == 0.0
    stop = simulate(trees, range(6), duration=30.0)
    crashed = ~np.isnan(plain.crash_time)
    np.testing.assert_array_equal(crashed, ~np.isnan(stop.crash_time))
    np.testing.assert_array_equal(plain.crash_time[crashed], stop.crash_time[crashed])
    np.testing.assert_array_equal(plain.fitness[~crashed], stop.fitness[~crashed])
    assert np.all(stop.distance <= plain.distance + 1e-9)


# Flown by the code before the crash model and sensor period existed (commit c8518b7): block (then the only
# model) must fly exactly as it did.
BEFORE_FITNESS = [[6.2512355590333, 5.585441262511602, 6.354692465752147],
                  [4.804516483279428, 4.16702624763154, 4.3313603774212055],
                  [6.214095063590865, 5.6433017408348745, 5.731435636941506],
                  [6.2512355590333, 5.585441262511602, 6.354692465752147]]
BEFORE_X = [[2.949381421005504, 2.695982181045516, 5.813415720074211],
            [0.5158964962616948, 0.3782863393852909, 1.3778921849055137],
            [3.150321686394803, 2.827161780610733, 5.781164409297914],
            [2.949381421005504, 2.695982181045516, 5.813415720074211]]


def test_block_flies_as_before_the_options_existed():
    from gebt.bench import baseline_mutants

    r = simulate(["baseline", "sgba:start=forward"] + baseline_mutants(3)[1:], [0, 3, 7], duration=60.0,
                 crash="block")
    np.testing.assert_allclose(r.fitness, BEFORE_FITNESS, rtol=1e-12, atol=0)
    np.testing.assert_allclose(r.final_pose[:, :, 0], BEFORE_X, rtol=1e-12, atol=0)
    assert r.collisions.tolist() == [[1, 0, 0], [0, 0, 0], [1, 0, 0], [1, 0, 0]]
    ep = fly("baseline", 5, duration=30.0, sensor_noise=0.05, noise_seed=2, crash="block")
    assert ep.trajectory.sum() == pytest.approx(21462.469488236733, rel=1e-12)
    assert ep["x"][-1] == pytest.approx(0.4625917768256192, rel=1e-12)


@pytest.mark.parametrize("options, message", [
    ({"crash": "explode"}, "crash model must be one of block, stop, hold, predict"),
    ({"crash_threshold": -0.1}, "crash threshold must be in [0, 4)"),
    ({"crash_threshold": math.nan}, "crash threshold must be a finite number"),
    ({"sensor_period": 0.12}, "whole number of 0.05 s ticks"),
    ({"sensor_period": -1.0}, "sensor period must be 0"),
    ({"sensor_period": 1e9}, "sensor period must be at most the flight's duration"),
])
def test_bad_model_options_are_refused(options, message):
    with pytest.raises(GebtError, match=re.escape(message)):
        simulate([BASELINE], [0], duration=1.0, **options)
    with pytest.raises(GebtError, match=re.escape(message)):
        EvolveConfig(**options).validate()


def test_the_cli_takes_and_refuses_the_options(tmp_path):
    r = CliRunner().invoke(main, ["simulate", "baseline", "--map-seed", "3", "--duration", "20", "--crash", "stop",
                                  "--sensor-period", "0.1", "-o", str(tmp_path / "sim")])
    assert r.exit_code == 0, r.output
    metrics = json.loads((tmp_path / "sim" / "metrics.json").read_text())
    assert metrics["crash"] == "stop" and metrics["sensor_period"] == 0.1 and "crash_time" in metrics
    r = CliRunner().invoke(main, ["compare", "baseline", "sgba:start=forward", "--maps", "3", "--duration", "20",
                                  "--crash", "stop", "--resamples", "100", "-o", str(tmp_path / "cmp")])
    assert r.exit_code == 0, r.output
    summary = json.loads((tmp_path / "cmp" / "summary.json").read_text())
    assert summary["settings"]["crash"] == "stop"
    import csv

    rows = [r for r in csv.DictReader((tmp_path / "cmp" / "results.csv").open()) if r["controller"] == "baseline"]
    times = [float(r["crash_time"]) if r["crash_time"] else None for r in rows]
    base = summary["controllers"][0]
    assert base["crash_share"] == pytest.approx(sum(t is not None for t in times) / 3)
    assert base["mean_time_before_crash"] == pytest.approx(sum(20.0 if t is None else t for t in times) / 3)
    for args, message in ((["--crash", "explode"], "'explode' is not one of 'block', 'stop', 'hold', 'predict'"),
                          (["--sensor-period", "0.07"], "whole number of 0.05 s ticks")):
        r = CliRunner().invoke(main, ["simulate", "baseline", "--duration", "1", "-o", str(tmp_path / "x"), *args])
        assert r.exit_code == 2 and message in r.output and len(r.output.strip().splitlines()) == 1


def test_every_command_that_flies_takes_predict(tmp_path):
    """simulate, compare, trajectories, robustness, replay, bench, evolve, report and a study: each takes the
    new model and records it where it records one."""
    def ok(*args):
        r = CliRunner().invoke(main, [str(a) for a in args])
        assert r.exit_code == 0, (args, r.output)

    short = ["--duration", 6, "--crash", "predict"]
    ok("simulate", "baseline", "--map-seed", 2, *short, "-o", tmp_path / "sim")
    assert json.loads((tmp_path / "sim" / "metrics.json").read_text())["crash"] == "predict"
    ok("compare", "baseline", "sgba", "--maps", 2, "--resamples", 50, *short, "-o", tmp_path / "cmp")
    assert json.loads((tmp_path / "cmp" / "summary.json").read_text())["settings"]["crash"] == "predict"
    ok("trajectories", "baseline", "--map-seed", 2, *short, "-o", tmp_path / "t.png")
    ok("robustness", "baseline", "--maps", 2, *short, "-o", tmp_path / "rob")
    ok("replay", "baseline", "--map-seed", 2, *short, "-o", tmp_path / "r.html")
    ok("bench", "--trees", 2, "--maps", 2, "--no-decode", *short)
    ok("evolve", "--population", 4, "--generations", 2, "-q", *short, "-o", tmp_path / "run")
    assert EvolveConfig.from_toml(tmp_path / "run" / "config.toml").crash == "predict"
    ok("report", tmp_path / "run", "--maps", 2, "--resamples", 50, "-o", tmp_path / "report.html")
    assert "crash model predict" in (tmp_path / "report.html").read_text()
    import gebt

    spec = {"base": {"population": 4, "generations": 2, "duration": 6.0, "crash": "predict"},
            "grid": {"seed": [1]}, "heldout": {"maps": 2, "resamples": 50, "duration": 6.0}}
    gebt.study(spec, tmp_path / "study")
    assert json.loads((tmp_path / "study" / "summary.json").read_text())["heldout"]["crash"] == "predict"
    with pytest.raises(GebtError, match="crash must be one of block, stop, hold, predict"):
        StudySpec.from_mapping({**spec, "heldout": {"crash": "explode"}})


# --- run folders -----------------------------------------------------------------------------------------


def test_run_folders_record_the_model_and_resume_with_it(tmp_path):
    from gebt.evolution import kernel_evaluator

    options = dict(population=6, generations=5, duration=10.0, checkpoint_every=1, crash="stop",
                   crash_threshold=0.15, sensor_period=0.1, seed=3)
    whole = evolve(out=tmp_path / "whole", **options)
    cfg = EvolveConfig.from_toml(tmp_path / "whole" / "config.toml")
    assert (cfg.crash, cfg.crash_threshold, cfg.sensor_period) == ("stop", 0.15, 0.1)
    # the model matters: the same run under block differs
    block = evolve(**{**options, "crash": "block"})
    assert [r["max"] for r in block.logbook] != [r["max"] for r in whole.logbook]
    # interrupted during generation 3, then resumed with the simulator the run folder describes
    flying = kernel_evaluator(EvolveConfig(**options).validate())

    with pytest.raises(KeyboardInterrupt):
        evolve(out=tmp_path / "broken", evaluate=interrupting(flying), **options)
    resumed = evolve(out=tmp_path / "broken", resume=True)
    assert resumed.logbook == whole.logbook
    assert (tmp_path / "broken" / "best.bt").read_bytes() == (tmp_path / "whole" / "best.bt").read_bytes()


def test_configs_without_the_model_keep_their_digest():
    """Run folders written before these settings existed still resume: defaults do not enter the digest."""
    import dataclasses
    import hashlib

    import tomli_w

    from gebt.evolution import ADDED_SETTINGS

    cfg = EvolveConfig(population=8, crash="block")  # what every run was before the crash models
    old = {k: v for k, v in dataclasses.asdict(cfg).items() if k not in ADDED_SETTINGS}  # 0.1's digest
    assert cfg.digest(with_generations=True) == hashlib.sha256(tomli_w.dumps(old).encode()).hexdigest()[:16]
    assert EvolveConfig(population=8, crash="stop").digest() != cfg.digest()
    assert EvolveConfig(population=8).digest() != cfg.digest()  # the default is stop now
    assert EvolveConfig(population=8, collision_penalty=1.0).digest() != cfg.digest()


def test_report_flies_with_the_runs_model_unless_told_otherwise(tmp_path):
    from gebt.views.report import build_report

    evolve(out=tmp_path / "run", population=4, generations=2, duration=5.0, crash="stop", sensor_period=0.1)
    text = build_report(tmp_path / "run", maps=2, n_resamples=50)
    assert "crash model stop (threshold 0.1 m), sensor period 0.1 s" in text
    text = build_report(tmp_path / "run", maps=2, n_resamples=50, crash="hold", sensor_period=0.0)
    assert "crash model hold (threshold 0.1 m), sensor period 0 s" in text


# --- folders written when block was the default ----------------------------------------------------------


def _written_before_the_crash_models(run):
    """`run`'s config.toml as gebt wrote it before the crash models and the later settings existed (then every
    flight was block): without those keys."""
    from gebt.evolution import ADDED_SETTINGS

    path = run / "config.toml"
    kept = [line for line in path.read_text().splitlines() if line.split(" = ")[0] not in ADDED_SETTINGS]
    path.write_text("\n".join(kept) + "\n")
    assert "crash" not in path.read_text()


@pytest.mark.parametrize("crash_key", ["recorded", "absent"])
def test_a_run_folder_from_the_block_default_resumes_and_reevaluates_as_it_ran(tmp_path, crash_key):
    """Folders written with block as the default: config.toml says crash = "block" (since the crash models) or
    nothing (before them). They resume bit-identical to an unbroken block run, continue under block, and report
    and re-evaluate under it; the new default does not leak in."""
    from gebt import Run
    from gebt.evolution import kernel_evaluator
    from gebt.views.report import build_report
    from gebt.world import training_seed

    options = dict(population=6, generations=5, duration=10.0, checkpoint_every=1, seed=3)
    whole = evolve(out=tmp_path / "whole", crash="block", **options)
    flying = kernel_evaluator(EvolveConfig(crash="block", **options).validate())
    with pytest.raises(KeyboardInterrupt):
        evolve(out=tmp_path / "old", evaluate=interrupting(flying), crash="block", **options)
    if crash_key == "absent":
        _written_before_the_crash_models(tmp_path / "old")
    resumed = evolve(out=tmp_path / "old", resume=True)
    assert resumed.logbook == whole.logbook and resumed.config.crash == "block"
    assert (tmp_path / "old" / "best.bt").read_bytes() == (tmp_path / "whole" / "best.bt").read_bytes()
    assert evolve(**{**options, "crash": "stop"}).logbook != whole.logbook  # the model does matter here
    run = Run.load(tmp_path / "old")
    assert run.config.crash == "block"
    # the final tree re-flown on its last training map, as the run flew it, gives the fitness it recorded
    again = simulate([run.best], [training_seed(3, 4)], duration=10.0, noise_seed=3, crash=run.config.crash)
    assert again.fitness[0, 0] == run.best_fitness == whole.best_fitness
    assert "crash model block (threshold 0.1 m)" in build_report(tmp_path / "old", maps=2, n_resamples=50)
    # continued for more generations (config.toml rewritten): as an unbroken longer block run
    longer = evolve(out=tmp_path / "old", resume=True, generations=7)
    assert longer.logbook == evolve(**{**options, "generations": 7, "crash": "block"}).logbook
    assert EvolveConfig.from_toml(tmp_path / "old" / "config.toml", recorded=True).crash == "block"
    # its config.toml as an evolve --config file is read as the run recorded it; a settings file is not
    r = CliRunner().invoke(main, ["evolve", "--config", str(tmp_path / "old" / "config.toml"), "-q",
                                  "-o", str(tmp_path / "again")])
    assert r.exit_code == 0, r.output
    assert EvolveConfig.from_toml(tmp_path / "again" / "config.toml").crash == "block"
    settings = tmp_path / "settings.toml"
    settings.write_text("population = 6\n")
    assert EvolveConfig.from_toml(settings).crash == "stop"


def test_a_study_folder_from_the_block_default_keeps_its_runs_and_results(tmp_path):
    """A study made when block was the default, run again with its study file (which names no model): its runs
    are finished under block and its held-out comparison flies block again, so every file comes out the same."""
    import gebt

    spec = {"base": {"population": 4, "generations": 3, "duration": 6.0, "checkpoint_every": 1},
            "grid": {"seed": [1, 2]}, "heldout": {"maps": 3, "duration": 10.0, "resamples": 200}}
    old = {**spec, "base": {**spec["base"], "crash": "block"}, "heldout": {**spec["heldout"], "crash": "block"}}
    out = tmp_path / "study"
    gebt.study(old, out)
    summary = json.loads((out / "summary.json").read_text())
    del summary["heldout"]["crash"]  # summary.json before the option
    (out / "summary.json").write_text(json.dumps(summary))
    _written_before_the_crash_models(out / "runs" / "seed-1")
    before = {f: (out / f).read_bytes() for f in ("study.csv", "comparison/wall-following/results.csv")}
    # one run interrupted: removed with its results, to be made again under the study's recorded model
    import shutil

    shutil.rmtree(out / "runs" / "seed-2")
    result = gebt.study(spec, out)
    assert result.statuses == {"seed-1": "finished earlier", "seed-2": "new"}
    assert {f: (out / f).read_bytes() for f in before} == before
    assert EvolveConfig.from_toml(out / "runs" / "seed-2" / "config.toml").crash == "block"
    assert json.loads((out / "summary.json").read_text())["heldout"]["crash"] == "block"
    # a new study under the same file flies the new default throughout
    fresh = gebt.study(spec, tmp_path / "fresh")
    assert {r.config.crash for r in fresh.spec.runs} == {"stop"}
    assert json.loads((tmp_path / "fresh" / "summary.json").read_text())["heldout"]["crash"] == "stop"
