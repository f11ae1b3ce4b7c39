"""Multi-objective and collision-aware GE: objectives by name, DEAP's NSGA-II, fronts, final rules, the
collision penalty, resume and determinism."""

import csv
import json
import re

import numpy as np
import pytest
from click.testing import CliRunner
from deap import tools

from gebt import trees as T
from gebt.cli import main
from gebt.errors import GebtError
from gebt.evolution import Engine, EvolveConfig, evolve, individual_class, kernel_evaluator, make_mapper
from gebt.objectives import choose, episode_metrics, parse_objectives, parse_rule
from helpers import interrupting

MO = dict(population=16, generations=6, checkpoint_every=2, hall_of_fame=3, objectives="fitness,collisions")


def two_objectives(flats, map_seeds):
    """A trade-off by construction: fast trees score, and the more conditions the more 'collisions'."""
    n, m = len(flats), len(map_seeds)
    fit, col = np.empty((n, m)), np.empty((n, m))
    for i, flat in enumerate(flats):
        speed = float(np.sum(flat.a[flat.kind == T.ACTION]))
        conds = int(np.sum((flat.kind == T.LESS) | (flat.kind == T.GREATER)))
        for j, seed in enumerate(map_seeds):
            fit[i, j] = speed + 0.05 * conds + (seed % 5) * 0.01
            col[i, j] = 2.0 * speed - 0.02 * conds + (seed % 3) * 0.1
    return {"fitness": fit, "collisions": col}


def test_objectives_are_parsed_with_their_directions_and_bad_ones_refused():
    assert parse_objectives("fitness, collisions") == ("fitness", "collisions")
    for spec, message in (("fitness,colisions", "unknown objective 'colisions'"), ("", "give metric names"),
                          ("fitness,,collisions", "give metric names"), ("fitness,fitness", "twice")):
        with pytest.raises(GebtError, match=message):
            parse_objectives(spec)


def test_bad_objective_settings_are_refused_in_one_line_before_any_folder(tmp_path):
    cases = [(["--objectives", "fitness,colisions"],
              "unknown objective 'colisions' (objectives of the wall-following task: fitness"),
             (["--objectives", "fitness,collisions", "--population", "10"], "multiple of 4"),
             (["--objectives", "fitness,collisions", "--elitism", "2"], "elitism is for one objective"),
             (["--final-rule", "collisions<=1"], "needs several objectives"),
             (["--objectives", "fitness,collisions", "--final-rule", "coverage<=1"], "not one of the run's"),
             (["--objectives", "fitness,collisions", "--final-rule", "collisions<1"], "must be 'knee' or"),
             (["--collision-penalty", "-1"], "'--collision-penalty': -1.0 is not in the range"),
             (["--objectives", "collisions"], "a single objective is the task's fitness"),
             (["--task", "navigation", "--objectives", "fitness,rooms"], "unknown objective 'rooms' (objectives of "
              "the navigation task: fitness, collisions, coverage, lap_time, band_time, distance, start_found_time, "),
             (["--objectives", "fitness,start_found_time"], "start_found_time is an objective of the navigation "
              "task (--task)"),
             (["--task", "navigation", "--objectives", "fitness,x_max", "--population", "8", "--final-rule",
               "y_max>=1"], "'y_max' is not one of the run's objectives (fitness, x_max)")]
    for args, message in cases:
        r = CliRunner().invoke(main, ["evolve", *args, "-q", "-o", str(tmp_path / "r")])
        assert r.exit_code == 2 and message in r.output, (args, r.output)
        assert len(r.output.strip().splitlines()) == 1 and not (tmp_path / "r").exists()


def test_evolve_help_lists_every_tasks_objectives():
    text = " ".join(CliRunner().invoke(main, ["evolve", "--help"]).output.split())
    assert ("Every task offers fitness, collisions, coverage, lap_time, band_time, distance; navigation also "
            "start_found_time, rooms_visited, furthest_distance, x_max, y_max, time_at_start, closest_return, "
            "found_1m_time, found_2_5m_time, reentry_time, return_time. [default: fitness]") in text


def test_choose_knee_and_constraints_on_a_hand_made_front():
    names = ("fitness", "collisions")
    front = np.array([[10.0, 3.0], [8.0, 1.0], [7.5, 0.8], [2.0, 0.0]])
    # scaled to 0..1 (1 best): (1, 0), (.75, .667), (.6875, .733), (0, 1); nearest (1, 1): the third, 0.410
    assert choose(front, names, "knee") == 2
    assert choose(front, names, "collisions<=0.9") == 2  # the fittest that collides at most 0.9
    assert choose(front, names, "collisions<=5") == 0
    assert choose(front, names, "collisions<=-1") == 3  # none meets it: the one that misses it least
    assert choose(front, names, "fitness>=7.9") == 1  # best collisions (least) among fitness >= 7.9
    assert parse_rule("knee", names) == ("knee",)
    # a task's objective by its own direction: less is better as collisions, more is better the other way
    assert choose(front, ("fitness", "start_found_time"), "knee", "navigation") == 2
    assert choose(front, ("fitness", "rooms_visited"), "knee", "navigation") == 0  # the first dominates
    assert choose(front, ("fitness", "found_2_5m_time"), "found_2_5m_time<=0.9", "navigation") == 2


def test_engine_front_is_deaps_first_non_dominated_front_on_a_hand_made_problem():
    cfg = EvolveConfig(**MO).validate()
    engine = Engine(cfg, make_mapper(cfg), two_objectives)
    cls = individual_class((1.0, -1.0))
    values = [(5, 2), (4, 1), (5, 3), (3, 1), (6, 4), (4, 2), (1, 0), (6, 4)]
    pop = []
    for k, v in enumerate(values):
        ind = cls(bytes([k % 2]) * 8)
        ind.fitness.values = v
        pop.append(ind)
    front = {ind.fitness.values for ind in engine.front(pop)}
    # by hand: (5,3), (5,2)>, (4,2) and (3,1) are dominated by (5,2), (5,2), (4,1), (4,1)
    assert front == {(5.0, 2.0), (4.0, 1.0), (6.0, 4.0), (1.0, 0.0)}
    assert front == {ind.fitness.values for ind in tools.sortNondominated(pop, len(pop), first_front_only=True)[0]}


def test_a_multi_objective_run_writes_its_front_and_every_point_is_non_dominated(tmp_path):
    run = evolve(out=tmp_path / "r", evaluate=two_objectives, seed=3, init="random", select_final="validate",
                 validation_maps=3, **MO)
    out = tmp_path / "r"
    rows = (out / "pareto/pareto.csv").read_text().splitlines()
    assert rows[0] == ("file,chosen,train_fitness,train_collisions,validation_fitness,validation_collisions")
    table = [dict(zip(rows[0].split(","), r.split(","))) for r in rows[1:]]
    assert sum(int(r["chosen"]) for r in table) == 1
    points = [(float(r["train_fitness"]), float(r["train_collisions"])) for r in table]
    for a in points:  # maximise fitness, minimise collisions: no point dominates another
        assert not any(b[0] >= a[0] and b[1] <= a[1] and b != a for b in points)
    for r in table:
        assert T.load_tree(out / "pareto" / r["file"])
    chosen = next(r for r in table if r["chosen"] == "1")
    assert T.load_tree(out / "pareto" / chosen["file"]) == run.best == T.load_tree(out / "best.bt")
    assert run.best_fitness == float(chosen["validation_fitness"])
    assert (out / "pareto/front.png").stat().st_size > 0
    fronts = (out / "pareto/fronts.csv").read_text().splitlines()
    assert fronts[0] == "generation,fitness,collisions" and {int(r.split(",")[0]) for r in fronts[1:]} == set(range(6))
    header = (out / "logbook.csv").read_text().splitlines()[0].split(",")
    assert header[-4:] == ["collisions_min", "collisions_mean", "collisions_max", "front_size"]
    result = json.loads((out / "result.json").read_text())
    assert result["selection"]["objectives"] == ["fitness", "collisions"] and result["selection"]["rule"] == "knee"


def test_tree_file_headers_name_each_value_as_a_plain_number(tmp_path):
    evolve(out=tmp_path / "r", evaluate=two_objectives, seed=3, init="random", select_final="validate",
           validation_maps=3, **MO)
    out = tmp_path / "r"
    number = r"-?\d+\.\d+(?:e-?\d+)?"

    def header(path):
        return path.read_text().splitlines()[0]

    table = {r["file"]: r for r in csv.DictReader((out / "pareto/pareto.csv").open())}
    for name, row in table.items():
        line = header(out / "pareto" / name)
        assert re.fullmatch(rf"# front #\d+ of {len(table)}: fitness ({number}), collisions ({number}) on the last "
                            rf"generation's training map; fitness ({number}), collisions ({number}) on the "
                            "validation maps", line), line
        values = [float(v) for v in re.findall(number, line.split(":", 1)[1])]
        assert values == [float(row[k]) for k in ("train_fitness", "train_collisions", "validation_fitness",
                                                   "validation_collisions")]
    for path in sorted((out / "hall_of_fame").iterdir()):
        line = header(path)
        assert re.fullmatch(rf"# hall of fame #\d+: fitness {number}, collisions {number} on its generation's map",
                            line), line
    chosen = json.loads((out / "result.json").read_text())["selection"]["chosen_values"]
    assert header(out / "best.bt") == (f"# gebt evolve, seed 3: best tree (validate), fitness {chosen['fitness']!r}, "
                                       f"collisions {chosen['collisions']!r} on the validation maps")
    assert all("np." not in header(p) for p in out.rglob("*.bt"))


def test_nsga2_keeps_both_ends_of_the_front_and_improves_them(tmp_path):
    """With map-independent objectives, NSGA-II (mu + lambda, a front's ends at infinite crowding) never loses
    the best of either objective."""
    def fixed(flats, map_seeds):
        return two_objectives(flats, [0] * len(map_seeds))

    run = evolve(evaluate=fixed, seed=1, init="random", **dict(MO, generations=15, population=24))
    best_fit = [row["max"] for row in run.logbook]
    least_col = [row["collisions_min"] for row in run.logbook]
    assert all(b >= a for a, b in zip(best_fit, best_fit[1:]))
    assert all(b <= a for a, b in zip(least_col, least_col[1:]))
    assert best_fit[-1] > best_fit[0] or least_col[-1] < least_col[0]


def test_an_interrupted_multi_objective_run_resumes_bit_identical(tmp_path):
    straight = evolve(out=tmp_path / "s", evaluate=two_objectives, seed=4, init="random", **MO)
    stop = interrupting(two_objectives, 4)

    with pytest.raises(KeyboardInterrupt):
        evolve(out=tmp_path / "r", evaluate=stop, seed=4, init="random", **MO)
    resumed = evolve(out=tmp_path / "r", resume=True, evaluate=two_objectives)
    assert resumed.logbook == straight.logbook and resumed.best == straight.best
    for name in ("logbook.csv", "best.bt", "result.json", "pareto/pareto.csv", "pareto/fronts.csv",
                 "pareto/front.png"):
        assert (tmp_path / "r" / name).read_bytes() == (tmp_path / "s" / name).read_bytes(), name


def test_multi_objective_cli_run_is_the_same_on_one_or_two_threads(tmp_path):
    args = ["evolve", "--objectives", "fitness,collisions", "--population", "8", "--generations", "3",
            "--duration", "8", "--seed", "2", "-q"]
    for t in ("1", "2"):
        r = CliRunner().invoke(main, [*args, "--threads", t, "-o", str(tmp_path / t)])
        assert r.exit_code == 0, r.output
    for name in ("logbook.csv", "best.bt", "pareto/pareto.csv", "pareto/fronts.csv", "checkpoint.json"):
        a, b = (tmp_path / "1" / name).read_text(), (tmp_path / "2" / name).read_text()
        if name == "checkpoint.json":
            a, b = (json.loads(x) | {"timing": None} for x in (a, b))
        assert a == b, name


def test_collision_penalty_subtracts_per_collision_and_is_recorded(tmp_path):
    from gebt.sim.simulation import simulate

    flats = [T.to_flat(T.load_tree("baseline"))]
    seeds = [0, 1, 2]
    plain = kernel_evaluator(EvolveConfig(duration=100.0))(flats, seeds)
    penalised = kernel_evaluator(EvolveConfig(duration=100.0, collision_penalty=2.5))(flats, seeds)
    flown = simulate(flats, seeds, duration=100.0, noise_seed=0)
    assert flown.collisions.sum() > 0  # the check below is not vacuous
    np.testing.assert_array_equal(penalised["fitness"], plain["fitness"] - 2.5 * flown.collisions)
    run = evolve(out=tmp_path / "r", population=4, generations=2, duration=5.0, collision_penalty=2.5)
    assert "collision_penalty = 2.5" in (tmp_path / "r/config.toml").read_text()
    task = json.loads((tmp_path / "r/result.json").read_text())["task"]
    assert task["collision_penalty"] == 2.5 and "minus 2.5 per collision" in task["fitness"]
    assert run.config.collision_penalty == 2.5


def test_report_of_a_multi_objective_run_says_how_best_was_chosen(tmp_path):
    run = tmp_path / "run"
    r = CliRunner().invoke(main, ["evolve", "--objectives", "fitness,collisions", "--population", "8",
                                  "--generations", "2", "--duration", "5", "-q", "-o", str(run)])
    assert r.exit_code == 0, r.output
    r = CliRunner().invoke(main, ["report", str(run), "--maps", "2", "--resamples", "200", "--duration", "5"])
    assert r.exit_code == 0, r.output
    html = (run / "report.html").read_text()
    chosen = json.loads((run / "result.json").read_text())["selection"]["chosen"]
    assert f"best.bt is <code>{chosen}</code>" in html and "rule <code>knee</code>" in html
    assert "non-dominated trees by generation (pareto/front.png)" in html


def test_a_run_prints_as_one_line():
    run = evolve(evaluate=two_objectives, seed=1, init="random", **dict(MO, generations=2))
    text = repr(run)
    assert text.startswith("Run(not written: 2 generations, best fitness ") and "\n" not in text and len(text) < 200


def test_the_library_refuses_a_negative_or_non_finite_collision_penalty():
    for bad in (-1.0, float("nan"), float("inf")):
        with pytest.raises(GebtError, match="collision penalty must be a finite number >= 0"):
            EvolveConfig(collision_penalty=bad).validate()


def _starred(ax):
    return [c for c in ax.collections if c.get_paths() and len(c.get_paths()[0].vertices) == 11]  # a 5-point star


def test_the_front_figure_keeps_training_and_validation_apart(tmp_path):
    from figure_checks import checked_figures

    out = tmp_path / "r"
    with checked_figures() as checked:
        evolve(out=out, evaluate=two_objectives, seed=3, init="random", select_final="validate", validation_maps=3,
               **MO)
    fig = checked.figures[out / "pareto" / "front.png"]
    train, valid = [ax for ax in fig.axes if ax.get_label() != "<colorbar>"]
    assert train.get_title().startswith("training: each generation's front, on its generation's training map")
    assert valid.get_title().startswith("validation: the final front on the 3 validation maps")
    table = list(csv.DictReader((out / "pareto/pareto.csv").open()))
    chosen = next(r for r in table if r["chosen"] == "1")
    # the validation panel holds validation values only, the chosen tree starred there and not on training values
    assert not _starred(train)
    (star,) = _starred(valid)
    assert star.get_offsets().tolist() == [[float(chosen["validation_fitness"]), float(chosen["validation_collisions"])]]
    (ring,) = [c for c in valid.collections if c not in _starred(valid)]
    assert sorted(map(tuple, ring.get_offsets().tolist())) == sorted(
        (float(r["validation_fitness"]), float(r["validation_collisions"])) for r in table)
    assert ring.get_zorder() > star.get_zorder()  # the final front's ring shows over the star
    rings = [c for c in train.collections if c.get_facecolor().size == 0]
    assert sorted(map(tuple, rings[0].get_offsets().tolist())) == sorted(
        (float(r["train_fitness"]), float(r["train_collisions"])) for r in table)


def test_a_far_outlier_does_not_squash_the_front():
    from figure_checks import assert_readable

    from gebt.views.plots import front_figure, plt

    rng = np.random.default_rng(1)
    fronts = [[g, rng.uniform(0, 10), float(rng.integers(0, 3))] for g in range(15) for _ in range(3)]
    fronts.append([4, 3.0, 32.0])
    train = np.array([[9.0, 2.0], [6.0, 0.0]])
    fig = front_figure(fronts, ["fitness", "collisions"], train, 1)
    assert_readable(fig, "front.png")
    ax = fig.axes[0]
    assert 2.0 < ax.get_ylim()[1] < 4.0  # the view is the bulk's (0-2 collisions), not 0-32
    assert "1 beyond the view (collisions up to 32)" in ax.get_title()
    (edge,) = [c for c in ax.collections if c.get_offsets().tolist() == [[3.0, ax.get_ylim()[1]]]]
    assert not edge.get_clip_on()  # drawn on the top edge, where it passed out of view
    assert len(_starred(ax)) == 1  # select_final last: the chosen tree on the training panel
    plt.close(fig)


def test_a_navigation_metric_is_an_objective_its_never_counted_as_its_task_declares():
    from gebt.sim.simulation import simulate

    assert parse_objectives("fitness,rooms_visited", "navigation") == ("fitness", "rooms_visited")
    with pytest.raises(GebtError, match="rooms_visited is an objective of the navigation task"):
        parse_objectives("fitness,rooms_visited", "wall-following")
    res = simulate(["baseline"], [0, 1, 2], task="navigation", duration=20.0)
    got = episode_metrics(res, ("fitness", "start_found_time", "rooms_visited", "closest_return"))
    assert np.isnan(res.start_found_time).all() and np.isnan(res.closest_return).any()  # never, in 20 s
    np.testing.assert_array_equal(got["start_found_time"], np.full((1, 3), 20.0))  # the whole episode
    np.testing.assert_array_equal(got["closest_return"], np.where(np.isnan(res.closest_return), 18 * 2 ** 0.5,
                                                                  res.closest_return))  # the arena's diagonal
    np.testing.assert_array_equal(got["rooms_visited"], res.rooms_visited)


def test_a_navigation_run_on_its_own_metrics_writes_them_and_resumes_bit_identical(tmp_path):
    from gebt.sim.simulation import simulate
    from gebt.world import training_seed

    settings = dict(task="navigation", population=8, generations=4, duration=10.0, seed=2, checkpoint_every=1,
                    objectives="fitness,rooms_visited,found_2_5m_time", final_rule="found_2_5m_time<=9")
    cfg = EvolveConfig(**settings).validate()
    straight = evolve(out=tmp_path / "s", **settings)
    with pytest.raises(KeyboardInterrupt):
        evolve(out=tmp_path / "r", evaluate=interrupting(kernel_evaluator(cfg), 3), **settings)
    resumed = evolve(out=tmp_path / "r", resume=True)
    assert resumed.logbook == straight.logbook and resumed.best == straight.best
    for name in ("logbook.csv", "best.bt", "result.json", "pareto/pareto.csv", "pareto/fronts.csv"):
        assert (tmp_path / "r" / name).read_bytes() == (tmp_path / "s" / name).read_bytes(), name
    out = tmp_path / "s"
    assert (out / "pareto/fronts.csv").read_text().splitlines()[0] == "generation,fitness,rooms_visited,found_2_5m_time"
    assert "rooms_visited_mean" in straight.logbook[-1] and "found_2_5m_time_max" in straight.logbook[-1]
    table = list(csv.DictReader((out / "pareto/pareto.csv").open()))
    flown = simulate([out / "pareto" / r["file"] for r in table], [training_seed(2, 3, 0)], task="navigation",
                     duration=10.0, noise_seed=2, sensors=cfg.sensor_set())
    assert [float(r["train_rooms_visited"]) for r in table] == flown.rooms_visited[:, 0].tolist()
    found = np.where(np.isnan(flown.found_2_5m_time), 10.0, flown.found_2_5m_time)[:, 0]  # never: the episode
    assert [float(r["train_found_2_5m_time"]) for r in table] == found.tolist()
