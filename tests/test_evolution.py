"""The GE engine: SPEC 8 operators, run folders, checkpoints and resume, determinism, refusals.

Most tests use a cheap synthetic evaluator so the engine's mechanics run in milliseconds; the kernel-backed
runs are in test_cli_evolve.py."""

import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from gebt import trees as T
from gebt.errors import GebtError
from gebt.evolution import EvolveConfig, Run, evolve, read_logbook
from helpers import interrupting

SMALL = dict(population=8, generations=6, checkpoint_every=2, hall_of_fame=3)


def synthetic(flats, map_seeds):
    """Fitness from the tree and the map: rewards fast actions and conditions, a little map-dependent."""
    out = np.empty((len(flats), len(map_seeds)))
    for i, flat in enumerate(flats):
        speed = float(np.sum(flat.a[flat.kind == T.ACTION]))
        conditions = int(np.sum(flat.kind >= T.LESS) - np.sum(flat.kind == T.ACTION))
        for j, seed in enumerate(map_seeds):
            out[i, j] = speed + 0.1 * conditions - 0.01 * flat.n_nodes + (seed % 7) * 0.01
    return out


def files(directory: Path) -> dict:
    return {str(p.relative_to(directory)): p.read_bytes() for p in sorted(directory.rglob("*")) if p.is_file()}


def test_run_folder_holds_everything(tmp_path):
    run = evolve(out=tmp_path / "run", evaluate=synthetic, **SMALL)
    out = tmp_path / "run"
    for name in ("config.toml", "logbook.csv", "timing.csv", "best.bt", "fitness.png", "best.png",
                 "checkpoint.json", "result.json"):
        assert (out / name).is_file() and (out / name).stat().st_size > 0, name
    assert len(list((out / "generations").glob("*.bt"))) == 6
    assert 1 <= len(list((out / "hall_of_fame").glob("*.bt"))) <= 3
    rows = read_logbook(out / "logbook.csv")
    assert [r["generation"] for r in rows] == list(range(6))
    assert list(rows[0]) == ["generation", "map_seed", "min", "mean", "max", "std", "best_size", "mean_size",
                             "distinct_genotypes", "distinct_trees", "mean_codons"]
    assert all(r["map_seed"] >= 2 ** 32 for r in rows)  # training never flies a held-out map
    assert T.load_tree(out / "best.bt") == run.best
    loaded = Run.load(out)
    assert loaded.logbook == run.logbook and loaded.best == run.best
    assert EvolveConfig.from_toml(out / "config.toml") == run.config


def test_baseline_init_is_distinct_genotypes_of_one_tree():
    from gebt.evolution import Engine, make_mapper

    cfg = EvolveConfig(population=12).validate()
    engine = Engine(cfg, make_mapper(cfg), synthetic)
    pop = engine.initial_population()
    assert len({tuple(ind) for ind in pop}) == 12
    baseline = T.load_tree("baseline")
    assert all(engine.mapper.decode(ind).tree == baseline for ind in pop)
    first = engine.start()
    assert first.row["distinct_trees"] == 1 and first.row["distinct_genotypes"] == 12


def test_same_seed_same_run_and_other_seed_differs(tmp_path):
    a = evolve(out=tmp_path / "a", evaluate=synthetic, seed=3, **SMALL)
    b = evolve(out=tmp_path / "b", evaluate=synthetic, seed=3, **SMALL)
    c = evolve(out=tmp_path / "c", evaluate=synthetic, seed=4, **SMALL)
    assert (tmp_path / "a/logbook.csv").read_bytes() == (tmp_path / "b/logbook.csv").read_bytes()
    assert (tmp_path / "a/best.bt").read_bytes() == (tmp_path / "b/best.bt").read_bytes()
    assert a.best == b.best and a.logbook == b.logbook
    assert a.logbook != c.logbook


def test_evolution_improves_a_synthetic_fitness():
    run = evolve(evaluate=synthetic, population=30, generations=25, init="random", seed=1,
                 mutation_prob=1.0, bit_flip_prob=0.01)
    assert run.logbook[-1]["max"] > run.logbook[0]["max"]


def test_interrupt_then_resume_is_bit_identical(tmp_path):
    straight = tmp_path / "straight"
    evolve(out=straight, evaluate=synthetic, **SMALL)

    broken = tmp_path / "broken"
    with pytest.raises(KeyboardInterrupt):
        evolve(out=broken, evaluate=interrupting(synthetic), **SMALL)
    assert json.loads((broken / "checkpoint.json").read_text())["generation"] == 2
    evolve(out=broken, resume=True, evaluate=synthetic)
    for name in ("logbook.csv", "best.bt", "result.json"):
        assert (broken / name).read_bytes() == (straight / name).read_bytes(), name


KILLER = """
import os, signal, sys
import numpy as np
sys.path.insert(0, {tests!r})
from test_evolution import synthetic, SMALL
from gebt.evolution import evolve
calls = [0]
def killing(flats, seeds):
    calls[0] += 1
    if calls[0] == 6:
        os.kill(os.getpid(), signal.SIGKILL)
    return synthetic(flats, seeds)
evolve(out={out!r}, evaluate=killing, **SMALL)
"""


def test_sigkill_then_resume_is_bit_identical(tmp_path):
    straight = tmp_path / "straight"
    evolve(out=straight, evaluate=synthetic, **SMALL)
    killed = tmp_path / "killed"
    script = KILLER.format(tests=str(Path(__file__).parent), out=str(killed))
    proc = subprocess.run([sys.executable, "-c", script], capture_output=True, env=os.environ.copy())
    assert proc.returncode == -9, proc.stderr.decode()
    assert json.loads((killed / "checkpoint.json").read_text())["generation"] == 3
    assert not (killed / "best.bt").exists()
    evolve(out=killed, resume=True, evaluate=synthetic)
    for name in ("logbook.csv", "best.bt"):
        assert (killed / name).read_bytes() == (straight / name).read_bytes(), name


@pytest.mark.parametrize("options, message", [
    (dict(population=1), "population must be at least 2"),
    (dict(crossover_prob=1.5), "crossover prob must be in [0, 1]"),
    (dict(mutation_prob=-0.1), "mutation prob must be in [0, 1]"),
    (dict(bit_flip_prob=2.0), "bit flip prob must be in [0, 1]"),
    (dict(genome_bits=4, codon_bits=8), "shorter than one 8-bit codon"),
    (dict(codon_bits=17), "codon size must be 1 to 16"),
    (dict(elitism=8, population=8), "elitism must be 0 to population - 1"),
    (dict(init="clever"), "init must be 'baseline' or 'random'"),
    (dict(select_final="best"), "select final must be"),
    (dict(task="juggling"), "juggling"),
])
def test_impossible_settings_are_refused_before_any_work(tmp_path, options, message):
    with pytest.raises(GebtError, match=message.replace("[", r"\[").replace("]", r"\]")):
        evolve(out=tmp_path / "run", evaluate=synthetic, **options)
    assert not (tmp_path / "run").exists()


def test_existing_output_folder_is_refused(tmp_path):
    (tmp_path / "run").mkdir()
    (tmp_path / "run" / "keep.txt").write_text("mine")
    with pytest.raises(GebtError, match="not empty"):
        evolve(out=tmp_path / "run", evaluate=synthetic, **SMALL)
    assert files(tmp_path / "run") == {"keep.txt": b"mine"}


def corrupt_variants():
    yield "not json", lambda text: text[: len(text) // 2]
    yield "not a gebt checkpoint", lambda text: json.dumps({"hello": 1})
    yield "foreign checkpoint", lambda text: json.dumps({**json.loads(text), "config_digest": "0" * 16})
    yield "wrong length", lambda text: json.dumps({**json.loads(text), "population": ["00"] * 8})
    yield "does not match its logbook", lambda text: json.dumps({**json.loads(text), "generation": 1})


@pytest.mark.parametrize("what, damage", list(corrupt_variants()), ids=[v[0] for v in corrupt_variants()])
def test_corrupt_or_foreign_checkpoint_is_refused_and_folder_left_alone(tmp_path, what, damage):
    out = tmp_path / "run"
    with pytest.raises(KeyboardInterrupt):

        evolve(out=out, evaluate=interrupting(synthetic), **SMALL)
    path = out / "checkpoint.json"
    path.write_text(damage(path.read_text()))
    before = files(out)
    with pytest.raises(GebtError) as info:
        evolve(out=out, resume=True, evaluate=synthetic)
    assert "checkpoint" in str(info.value) and "\n" not in str(info.value)
    assert files(out) == before


def test_resume_refuses_other_settings(tmp_path):
    evolve(out=tmp_path / "run", evaluate=synthetic, **SMALL)
    with pytest.raises(GebtError, match="config.toml"):
        evolve(out=tmp_path / "run", resume=True, evaluate=synthetic, population=10)


def test_elitism_keeps_the_best_genotype():
    from gebt.evolution import Engine, make_mapper

    cfg = EvolveConfig(population=10, elitism=1, init="random", seed=5, mutation_prob=1.0,
                       bit_flip_prob=0.05).validate()
    engine = Engine(cfg, make_mapper(cfg), synthetic)
    engine.start()
    for _ in range(5):
        best = max(engine.population, key=lambda ind: ind.fitness.values[0])
        engine.step()
        assert list(best) in [list(ind) for ind in engine.population]


def test_reject_degenerate_keeps_trees_that_react():
    from gebt.evolution import Engine, degenerate, make_mapper

    cfg = EvolveConfig(population=20, init="baseline", seed=2, mutation_prob=1.0, bit_flip_prob=0.05,
                       reject_degenerate=True).validate()
    engine = Engine(cfg, make_mapper(cfg), synthetic)
    engine.start()
    for _ in range(4):
        engine.step()
        assert not any(degenerate(engine.mapper.decode(ind).flat) for ind in engine.population)


@pytest.mark.parametrize("objectives", ["fitness", "fitness,collisions"])
def test_both_algorithms_continue_a_run_one_generation_at_a_time_as_in_one_call(objectives):
    from gebt.evolution import Engine, ea_generational, ea_nsga2, make_mapper

    def metrics(flats, seeds):  # "collisions" as the tree's size: a second objective against the fitness
        return {"fitness": synthetic(flats, seeds),
                "collisions": np.array([[float(f.n_nodes)] * len(seeds) for f in flats])}

    cfg = EvolveConfig(population=8, init="random", seed=4, objectives=objectives).validate()
    whole, seen = Engine(cfg, make_mapper(cfg), metrics), []
    whole.run(5, seen.append)
    assert whole.algorithm is (ea_nsga2 if "," in objectives else ea_generational)
    assert [r.row["generation"] for r in seen] == [0, 1, 2, 3, 4]
    stepped = Engine(cfg, make_mapper(cfg), metrics)
    stepped.start()
    for _ in range(4):
        stepped.step()
    assert stepped.logbook == whole.logbook and stepped.fronts == whole.fronts
    assert [bytes(i) for i in stepped.population] == [bytes(i) for i in whole.population]
    assert ("front_size" in whole.logbook[-1]) == ("," in objectives)


def test_tournament_size_follows_the_thesis_rule():
    assert EvolveConfig(population=100).tournament == 6
    assert EvolveConfig(population=10).tournament == 2
    assert EvolveConfig(population=100, tournament_size=3).tournament == 3


def test_validate_selection_picks_from_hall_of_fame():
    run = evolve(evaluate=synthetic, select_final="validate", validation_maps=3, **SMALL)
    scores = run.selection["validation_scores"]
    assert run.best_fitness == max(scores)
    assert all(s >= 2 ** 32 for s in run.selection["validation_map_seeds"])


def test_config_file_round_trip_and_refusals(tmp_path):
    cfg = EvolveConfig(population=20, seed=9, select_final="validate")
    path = tmp_path / "c.toml"
    path.write_text(cfg.to_toml())
    assert EvolveConfig.from_toml(path) == cfg
    path.write_text("population = 'many'\n")
    with pytest.raises(GebtError, match="'population' must be int"):
        EvolveConfig.from_toml(path)
    path.write_text("populaton = 3\n")
    with pytest.raises(GebtError, match="unknown setting 'populaton'"):
        EvolveConfig.from_toml(path)
    path.write_text("population = [\n")
    with pytest.raises(GebtError, match="not valid TOML"):
        EvolveConfig.from_toml(path)


def test_flip_bit_mutation_matches_deap_distribution():
    import random

    from deap import tools

    from gebt.evolution import mut_flip_bits

    random.seed(0)
    rng = random.Random(1)
    n, p, trials = 2000, 0.002, 3000
    ours = np.zeros(n)
    for _ in range(trials):
        ind = [0] * n
        mut_flip_bits(ind, p, rng)
        ours += ind
    theirs = np.zeros(n)
    for _ in range(trials):
        ind = [0] * n
        tools.mutFlipBit(ind, p)
        theirs += ind
    expected = n * p * trials  # 12,000 flips
    for total in (ours.sum(), theirs.sum()):
        assert abs(total - expected) < 4 * np.sqrt(expected)
    # flips are spread uniformly: first and second half of the genome get about the same share
    assert abs(ours[: n // 2].sum() - ours[n // 2:].sum()) < 4 * np.sqrt(expected)
    ones = [1] * 10
    assert mut_flip_bits(ones, 1.0, rng)[0] == [0] * 10 and mut_flip_bits([1, 0], 0.0, rng)[0] == [1, 0]


def test_the_operators_make_deaps_draws_on_the_runs_own_stream():
    """Same results and the same stream state after as DEAP's operators on the global `random` seeded alike:
    what keeps runs and checkpoints from before bit-identical."""
    import random

    from deap import algorithms, base, tools

    from gebt.evolution import (clone, cx_one_point, individual_class, sel_tournament, sel_tournament_dcd,
                                var_and)

    cls = individual_class((1.0, -1.0))
    gen = np.random.default_rng(0)
    pop = []
    for i in range(16):
        ind = cls(gen.integers(0, 2, 64, dtype=np.uint8).tobytes())
        ind.fitness.values = (float(i % 5), float(i % 3))  # ties: the coin and max's first-wins both matter
        ind.fitness.crowding_dist = float(i % 4)
        pop.append(ind)

    def twice(deaps, ours):
        random.seed(9)
        expected, expected_state = deaps(), random.getstate()
        rng = random.Random(9)
        assert ours(rng) == expected and rng.getstate() == expected_state

    twice(lambda: tools.selTournament(pop, 16, 3), lambda rng: sel_tournament(pop, 16, 3, rng))
    twice(lambda: tools.selTournamentDCD(pop, 16), lambda rng: sel_tournament_dcd(pop, 16, rng))
    twice(lambda: tools.cxOnePoint(clone(pop[0]), clone(pop[1])),
          lambda rng: cx_one_point(clone(pop[0]), clone(pop[1]), rng))

    def toolbox(mate, mutate):
        tb = base.Toolbox()
        tb.register("clone", clone)
        tb.register("mate", mate)
        tb.register("mutate", mutate)
        return tb

    def flipper(stream):  # a mutation that draws once, from `stream`
        def flip(ind):
            ind[int(stream.random() * len(ind))] ^= 1
            return (ind,)
        return flip

    twice(lambda: algorithms.varAnd(pop, toolbox(tools.cxOnePoint, flipper(random)), 0.5, 0.5),
          lambda rng: var_and(pop, toolbox(lambda a, b: cx_one_point(a, b, rng), flipper(rng)), 0.5, 0.5, rng))


@pytest.mark.parametrize("objectives", ["fitness", "fitness,collisions"])
def test_a_thread_drawing_from_the_global_random_meanwhile_does_not_change_a_run(objectives):
    """Selection and variation draw from the run's own stream: a thread drawing from `random` in a tight loop
    during the run (as a Dask client's thread may) leaves it as it would have gone alone."""
    import random
    import threading

    from test_objectives import two_objectives

    opts = dict(SMALL, population=16, generations=8, seed=5, objectives=objectives,
                evaluate=synthetic if objectives == "fitness" else two_objectives)
    alone = evolve(**opts)
    draws, stop = [0], threading.Event()

    def draw():
        while not stop.is_set():
            random.random()
            draws[0] += 1

    interval = sys.getswitchinterval()
    sys.setswitchinterval(1e-6)  # hand the GIL back and forth as often as it goes: draws land mid-variation
    thread = threading.Thread(target=draw)
    thread.start()
    try:
        crowded = evolve(**opts)
        during = draws[0]
    finally:
        stop.set()
        thread.join()
        sys.setswitchinterval(interval)
    assert during > 0  # the thread drew while the run went on
    assert crowded.logbook == alone.logbook
    assert T.format_tree(crowded.best) == T.format_tree(alone.best)
    assert [(T.format_tree(t), f) for t, f in crowded.hall_of_fame] == [(T.format_tree(t), f) for t, f in alone.hall_of_fame]


def test_a_run_with_its_own_grammar_is_self_contained(tmp_path):
    import shutil

    from gebt.grammar import TABLE_I

    grammar = tmp_path / "mine.grammar"
    grammar.write_text("# my copy of Table I\n" + TABLE_I)
    out = tmp_path / "run"
    straight = evolve(out=out, evaluate=synthetic, grammar=str(grammar), **SMALL)
    assert (out / "grammar.txt").read_text() == grammar.read_text()
    assert 'grammar = "grammar.txt"' in (out / "config.toml").read_text()
    grammar.unlink()  # the run folder alone must do
    moved = tmp_path / "moved"
    shutil.move(str(out), str(moved))
    (moved / "checkpoint.json").unlink()
    (moved / "logbook.csv").unlink()
    evolve(out=moved, resume=True, evaluate=synthetic)
    assert read_logbook(moved / "logbook.csv") == straight.logbook
    again = evolve(EvolveConfig.from_toml(moved / "config.toml"), out=tmp_path / "again", evaluate=synthetic)
    assert again.logbook == straight.logbook


def test_validate_selection_flies_the_validation_maps_and_takes_their_best():
    from gebt.evolution import VALIDATION_GENERATION
    from gebt.world import training_seed

    validation = {training_seed(0, VALIDATION_GENERATION, k) for k in range(3)}

    def reversed_on_validation(flats, seeds):  # what wins in training loses in validation
        f = synthetic(flats, seeds)
        return -f if set(seeds) <= validation else f

    run = evolve(evaluate=reversed_on_validation, select_final="validate", validation_maps=3, **SMALL)
    scores = run.selection["validation_scores"]
    i = int(np.argmax(scores))
    assert i > 0 and run.selection["chosen"] == f"hall of fame #{i}"
    assert run.best == run.hall_of_fame[i - 1][0] and run.best_fitness == scores[i]


def test_several_maps_per_generation_average_the_fitness():
    calls = []

    def by_map(flats, seeds):
        calls.append(list(seeds))
        return np.tile(np.array([s % 5 for s in seeds], float), (len(flats), 1))

    run = evolve(evaluate=by_map, maps_per_generation=3, **SMALL)
    assert len(calls) == SMALL["generations"] and all(len(set(c)) == 3 for c in calls)
    for row, seeds in zip(run.logbook, calls):
        assert row["map_seed"] == seeds[0] and row["max"] == pytest.approx(np.mean([s % 5 for s in seeds]))


def test_generation_files_and_hall_of_fame_hold_the_right_trees(tmp_path):
    run = evolve(out=tmp_path / "run", evaluate=synthetic, **SMALL)
    for row in run.logbook:
        best = T.load_tree(tmp_path / "run" / "generations" / f"gen_{row['generation']:04d}.bt")
        assert T.size(best) == row["best_size"]
        assert synthetic([T.to_flat(best)], [row["map_seed"]])[0, 0] == pytest.approx(row["max"])
    files = sorted((tmp_path / "run" / "hall_of_fame").glob("*.bt"))
    assert len(files) == SMALL["hall_of_fame"]
    assert [T.load_tree(p) for p in files] == [tree for tree, _ in run.hall_of_fame]
    assert len({T.format_tree(tree) for tree, _ in run.hall_of_fame}) == len(files)  # distinct trees
    fitnesses = [f for _, f in run.hall_of_fame]
    assert fitnesses == sorted(fitnesses, reverse=True)


def test_draws_from_the_global_random_between_generations_do_not_change_a_run(tmp_path):
    """DEAP draws from the global `random`; so do other libraries (importing rich draws 24 bits, which once
    made a resumed run with a progress bar diverge). The run's stream is its own."""
    import random

    def noisy(flats, map_seeds):
        random.random()  # e.g. a library the evaluation imports for the first time
        return synthetic(flats, map_seeds)

    quiet = evolve(evaluate=synthetic, seed=5, **SMALL)
    disturbed = evolve(evaluate=noisy, seed=5, **SMALL)
    assert disturbed.logbook == quiet.logbook and disturbed.best == quiet.best


def test_resume_is_immune_to_draws_from_the_global_random_after_restore(tmp_path):
    import random

    straight = evolve(out=tmp_path / "straight", evaluate=synthetic, seed=5, **SMALL)
    stop_after_three = interrupting(synthetic, 4)

    with pytest.raises(KeyboardInterrupt):
        evolve(out=tmp_path / "r", evaluate=stop_after_three, seed=5, **SMALL)

    def first_call_draws(flats, map_seeds, state={"first": True}):
        if state.pop("first", False):
            random.getrandbits(24)  # what `import rich` does once per process
        return synthetic(flats, map_seeds)

    resumed = evolve(out=tmp_path / "r", resume=True, evaluate=first_call_draws)
    assert resumed.logbook == straight.logbook
    assert (tmp_path / "r/best.bt").read_bytes() == (tmp_path / "straight/best.bt").read_bytes()


def test_a_finished_run_continues_to_more_generations_as_a_longer_straight_run(tmp_path):
    settings = dict(SMALL, generations=10, checkpoint_every=3)
    longer = evolve(out=tmp_path / "long", evaluate=synthetic, seed=2, **settings)
    settings["generations"] = 6
    evolve(out=tmp_path / "r", evaluate=synthetic, seed=2, **settings)
    grown = evolve(out=tmp_path / "r", resume=True, generations=10, evaluate=synthetic)
    assert grown.logbook == longer.logbook and grown.best == longer.best
    for name in ("logbook.csv", "best.bt", "result.json", "config.toml"):
        assert (tmp_path / "r" / name).read_bytes() == (tmp_path / "long" / name).read_bytes(), name
    assert json.loads((tmp_path / "r/checkpoint.prev.json").read_text())["generation"] == 5


def test_resuming_a_finished_run_loads_it_and_rewrites_nothing(tmp_path):
    run = evolve(out=tmp_path / "r", evaluate=synthetic, **SMALL)
    before = {p: p.stat().st_mtime_ns for p in (tmp_path / "r").rglob("*")}
    again = evolve(out=tmp_path / "r", resume=True, evaluate=synthetic)
    assert again.logbook == run.logbook and again.best == run.best
    assert {p: p.stat().st_mtime_ns for p in (tmp_path / "r").rglob("*")} == before


def test_fewer_generations_than_done_is_refused_and_the_folder_left_alone(tmp_path):
    evolve(out=tmp_path / "r", evaluate=synthetic, **SMALL)
    before = files(tmp_path / "r")
    with pytest.raises(GebtError, match="already has 6 generations"):
        evolve(out=tmp_path / "r", resume=True, generations=4, evaluate=synthetic)
    with pytest.raises(GebtError, match="give none but generations"):
        evolve(out=tmp_path / "r", resume=True, population=9, evaluate=synthetic)
    assert files(tmp_path / "r") == before


def test_continuing_from_a_foreign_checkpoint_changes_nothing(tmp_path):
    evolve(out=tmp_path / "a", evaluate=synthetic, seed=1, **SMALL)
    evolve(out=tmp_path / "b", evaluate=synthetic, seed=2, **SMALL)
    (tmp_path / "a/checkpoint.json").write_bytes((tmp_path / "b/checkpoint.json").read_bytes())
    before = files(tmp_path / "a")
    with pytest.raises(GebtError, match="foreign checkpoint"):
        evolve(out=tmp_path / "a", resume=True, generations=9, evaluate=synthetic)
    assert files(tmp_path / "a") == before


def test_resume_removes_what_a_killed_write_left_and_keeps_the_checkpoint_it_started_from(tmp_path):
    stop = interrupting(synthetic, 5)

    with pytest.raises(KeyboardInterrupt):
        evolve(out=tmp_path / "r", evaluate=stop, **SMALL)
    started_from = (tmp_path / "r/checkpoint.json").read_bytes()
    (tmp_path / "r/.checkpoint.json.abc123.tmp").write_text("half a checkpoint")
    (tmp_path / "r/generations/.gen_0009.bt.x.tmp").write_text("half a tree")
    evolve(out=tmp_path / "r", resume=True, evaluate=synthetic)
    assert not list((tmp_path / "r").rglob("*.tmp"))
    assert (tmp_path / "r/checkpoint.prev.json").read_bytes() == started_from


def test_a_fresh_run_in_a_used_folder_is_refused_in_library_terms(tmp_path):
    (tmp_path / "r").mkdir()
    (tmp_path / "r/x").write_text("x")
    with pytest.raises(GebtError, match=r"resume=True") as e:
        evolve(out=tmp_path / "r", evaluate=synthetic, **SMALL)
    reason = str(e.value).split(": ", 1)[1]
    assert "--resume" not in reason and "-o" not in reason


def test_checkpoints_of_gebt_0_1_still_resume(tmp_path):
    """0.1's checkpoints digest the generation count too."""
    straight = evolve(out=tmp_path / "s", evaluate=synthetic, **SMALL)
    stop = interrupting(synthetic, 4)

    with pytest.raises(KeyboardInterrupt):
        evolve(out=tmp_path / "r", evaluate=stop, **SMALL)
    path = tmp_path / "r/checkpoint.json"
    data = json.loads(path.read_text())
    data["config_digest"] = EvolveConfig.from_toml(tmp_path / "r/config.toml").digest(with_generations=True)
    path.write_text(json.dumps(data))
    assert evolve(out=tmp_path / "r", resume=True, evaluate=synthetic).logbook == straight.logbook


def test_a_population_this_machine_cannot_hold_is_refused_before_any_work(tmp_path):
    with pytest.raises(GebtError, match=r"population 100000000 of 2000-bit genotypes needs about \d+ GiB"):
        evolve(out=tmp_path / "r", population=100_000_000, evaluate=synthetic)
    assert not (tmp_path / "r").exists()


def test_draws_from_the_shared_random_module_during_a_run_change_nothing():
    # Dask (its client's sizeof, a LocalCluster's scheduler) draws from Python's `random` while a generation
    # flies; the run sets its own stream before variation, so such draws cannot change it
    import random

    from gebt.evolution import kernel_evaluator

    opts = dict(population=10, generations=4, duration=4.0, seed=6, init="random")
    expected = evolve(**opts)
    real = kernel_evaluator(EvolveConfig(**opts))

    def noisy(flats, seeds):
        random.random(), random.shuffle(list(range(10)))
        return real(flats, seeds)

    assert evolve(evaluate=noisy, **opts).logbook == expected.logbook
