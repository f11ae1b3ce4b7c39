"""The algorithms: one function per shape of evolution, over a run's state (`Engine`) between generations.

`ea_generational` is the thesis's GE (SPEC 8, one objective), read like DEAP's `eaSimple`; `ea_nsga2` is
NSGA-II (several objectives) in the (mu + lambda) shape of DEAP's NSGA-II example. Both continue a run from
its last whole generation to `ngen`, calling `on_generation` after each: that is the seam run folders,
checkpoints and resume use (gebt.evolution.runs). `Engine` holds what a checkpoint stores (population, hall
of fame, logbook, the stream's state) and what both shapes share: the initial population, decoding, flying
each distinct tree once, and committing a generation in one place.

The generation count includes the initial population: `generations=100` evaluates generations 0..99, so a
100 x 100 run flies 10,000 episodes, as the thesis's. Every random draw comes from the run seed: the initial
population from a numpy Generator, selection and variation from the run's own `random.Random`, whose state
every checkpoint stores, so a resumed run ends bit-identical to an unbroken one.
"""

from __future__ import annotations

import random
import time
from dataclasses import dataclass, field
from typing import Callable

import numpy as np
from deap import tools

from .. import trees
from ..errors import GebtError
from ..mapping import Mapper
from .config import EvolveConfig
from .operators import (Evaluator, assign_crowding, degenerate, flat_key, individual_class, make_individual,
                        make_toolbox, sel_tournament_dcd, var_and)

LOGBOOK_FIELDS = ["generation", "map_seed", "min", "mean", "max", "std", "best_size", "mean_size",
                  "distinct_genotypes", "distinct_trees", "mean_codons"]


@dataclass
class GenerationRecord:
    row: dict  # the logbook row
    best: trees.FlatTree  # best tree of the generation (by the first objective)
    best_fitness: float  # its task fitness
    seconds: float
    kernel_seconds: float


@dataclass
class Flown:
    """One evaluation of a list of individuals: per individual, the mean of every metric over the maps."""

    genomes: tuple
    decoded: tuple
    distinct_trees: int
    map_seeds: list
    means: dict  # metric -> (n_individuals,)
    kernel_seconds: float

    def select(self, idx: list) -> "Flown":
        """The same evaluation, for the individuals at `idx` (distinct trees: as many as were flown)."""
        return Flown(tuple(self.genomes[i] for i in idx), tuple(self.decoded[i] for i in idx), self.distinct_trees,
                     self.map_seeds, {n: v[idx] for n, v in self.means.items()}, self.kernel_seconds)


# --- the algorithms --------------------------------------------------------------------------------------

def ea_generational(run: "Engine", ngen: int, on_generation: Callable[[GenerationRecord], None]) -> None:
    """The thesis's generational GE (SPEC 8), in the shape of DEAP's `eaSimple` with elitism:

        population = initial population            # generation 0
        evaluate(population)                       # on generation 0's training map(s)
        for g in 1 .. ngen - 1:
            elites = toolbox.elite(population, elitism)
            offspring = toolbox.select(population, len(population) - elitism)
            offspring = varAnd(offspring, toolbox, crossover_prob, mutation_prob)
            population = elites + offspring
            evaluate(population)                   # on generation g's training map(s)

    It expects the toolbox aliases `clone`, `mate`, `mutate`, `select`, `elite` and `evaluate` (`make_toolbox`).
    Unlike eaSimple every individual is evaluated each generation, each distinct tree once: every generation
    flies a new map, so an old fitness does not compare. `reject_degenerate` undoes variation whose tree has
    no condition. The run continues from its last whole generation (none: generation 0)."""
    cfg, tb, rng = run.cfg, run.toolbox, run.rng
    if run.generation < 0:
        # Build and evaluate the initial population
        t0 = time.perf_counter()
        stream = run.seed_stream()
        population = run.initial_population()
        on_generation(run.commit(population, run.evaluate(population, 0), 0, t0, stream))
    while run.generation < ngen - 1:
        t0 = time.perf_counter()
        # from the last whole generation's state: a generation interrupted mid-variation is made again
        rng.setstate(run.random_state)
        generation = run.generation + 1
        # Keep the elites, select the parents by tournament
        elites = [tb.clone(ind) for ind in tb.elite(run.population, cfg.elitism)] if cfg.elitism else []
        parents = tb.select(run.population, len(run.population) - cfg.elitism)
        # Vary the pool of individuals
        offspring = run.vary(parents)
        stream = rng.getstate()
        # Evaluate the new generation on its training map(s)
        population = elites + offspring
        on_generation(run.commit(population, run.evaluate(population, generation), generation, t0, stream))


def ea_nsga2(run: "Engine", ngen: int, on_generation: Callable[[GenerationRecord], None]) -> None:
    """NSGA-II for several objectives, in the (mu + lambda) shape of DEAP's NSGA-II example (mu = lambda =
    the population):

        population = initial population            # generation 0
        evaluate(population)                       # on generation 0's training map(s)
        assign crowding distances                  # what the first mating selection reads
        for g in 1 .. ngen - 1:
            offspring = selTournamentDCD(population, len(population))
            offspring = varAnd(offspring, toolbox, crossover_prob, mutation_prob)
            evaluate(population + offspring)       # together, on generation g's training map(s)
            population = selNSGA2(population + offspring, len(population))

    Parents are evaluated again with their offspring: a new map each generation, and fitnesses from another
    map do not compare. The toolbox aliases are `clone`, `mate`, `mutate` and `evaluate`; the logbook adds
    every other objective's statistics and the front's size, and `run.fronts` each generation's front."""
    rng = run.rng
    if run.generation < 0:
        # Build and evaluate the initial population
        t0 = time.perf_counter()
        stream = run.seed_stream()
        population = run.initial_population()
        flown = run.evaluate(population, 0)
        assign_crowding(population)
        on_generation(run.commit(population, flown, 0, t0, stream, *_front_log(run, population, flown, 0)))
    while run.generation < ngen - 1:
        t0 = time.perf_counter()
        rng.setstate(run.random_state)  # as ea_generational: from the last whole generation's state
        generation = run.generation + 1
        # Select the parents by dominance and crowding, then vary them
        offspring = run.vary(sel_tournament_dcd(run.population, len(run.population), rng))
        stream = rng.getstate()
        # Evaluate parents and offspring together on this generation's map(s)
        union = run.population + offspring
        flown = run.evaluate(union, generation)
        # The best half survives (selNSGA2 sets the crowding distances the next selection reads)
        survivors = tools.selNSGA2(union, len(run.population), nd="log")
        where = {id(ind): i for i, ind in enumerate(union)}
        flown = flown.select([where[id(ind)] for ind in survivors])
        on_generation(run.commit(survivors, flown, generation, t0, stream,
                                 *_front_log(run, survivors, flown, generation)))


def _front_log(run: "Engine", population: list, flown: Flown, generation: int) -> tuple[dict, list]:
    """NSGA-II's logbook columns (each other objective's min/mean/max, the front's size) and the front's
    distinct points, for the figure of fronts by generation."""
    row = {}
    for n in run.other_objectives:
        v = flown.means[n]
        row.update({f"{n}_min": float(v.min()), f"{n}_mean": float(v.mean()), f"{n}_max": float(v.max())})
    front = run.front(population)
    row["front_size"] = len(front)
    return row, [[generation, *p] for p in sorted({ind.fitness.values for ind in front})]


# --- the state of a run ----------------------------------------------------------------------------------

@dataclass
class Engine:
    """The state of a run between generations, and what both algorithms share; `start` makes generation 0,
    `step` the next, `run(ngen, on_generation)` goes on to `ngen` generations.

    The algorithm is `ea_generational` for one objective, `ea_nsga2` for several; the toolbox (`make_toolbox`)
    binds the operators, and `rng` is the run's stream: every draw of selection and variation, and nothing
    else's."""

    cfg: EvolveConfig
    mapper: Mapper
    evaluator: Evaluator
    population: list = field(default_factory=list)
    generation: int = -1  # the last evaluated generation
    hof: tools.HallOfFame = None
    logbook: list = field(default_factory=list)
    random_state: tuple = None  # `rng`'s state after the last whole generation's variation
    fronts: list = field(default_factory=list)  # several objectives: [generation, objective values...] rows

    def __post_init__(self):
        from ..objectives import parse_objectives, weights

        self.rng = random.Random()
        self.toolbox = make_toolbox(self.cfg, self.rng, self.evaluator)
        self.objectives = parse_objectives(self.cfg.objectives, self.cfg.task)  # the common ones or the task's
        self.multi = len(self.objectives) > 1
        self.algorithm = ea_nsga2 if self.multi else ea_generational
        self.individual = individual_class(weights(self.objectives, self.cfg.task))
        self.other_objectives = [n for n in self.objectives if n != "fitness"]  # fitness has its statistics
        if self.hof is None:
            # distinct trees, not genotypes: many genotypes decode to one tree, and it flies the same
            self.hof = tools.HallOfFame(self.cfg.hall_of_fame,
                                        similar=lambda a, b: self.decoding(a)[2] == self.decoding(b)[2])

    def run(self, ngen: int, on_generation: Callable[[GenerationRecord], None]) -> None:
        """Continue the run to `ngen` generations, `on_generation` after each."""
        self.algorithm(self, ngen, on_generation)

    def start(self) -> GenerationRecord:
        """Generation 0 (of a run that has none)."""
        records = []
        self.run(1, records.append)
        return records[-1]

    def step(self) -> GenerationRecord:
        """The next generation."""
        records = []
        self.run(self.generation + 2, records.append)
        return records[-1]

    @property
    def log_fields(self) -> list[str]:
        """The logbook's columns: fitness statistics always; per-objective ones with several objectives."""
        if not self.multi:
            return LOGBOOK_FIELDS
        return LOGBOOK_FIELDS + [f"{n}_{s}" for n in self.other_objectives for s in ("min", "mean", "max")] \
            + ["front_size"]

    def map_seeds(self, generation: int) -> list[int]:
        from ..world import training_seed

        return [training_seed(self.cfg.seed, generation, k) for k in range(self.cfg.maps_per_generation)]

    def seed_stream(self) -> tuple:
        """Seed the run's stream, as random.seed(seed) seeded DEAP's global stream (the same draws); its state
        is what generation 1 starts from (the initial population draws from numpy, not from `rng`)."""
        self.rng.seed(self.cfg.seed)
        return self.rng.getstate()

    def initial_population(self) -> list:
        cfg = self.cfg
        rng = np.random.default_rng([cfg.seed, 0])
        if cfg.init == "random":
            return [make_individual(rng.integers(0, 2, cfg.genome_bits), self.individual)
                    for _ in range(cfg.population)]
        baseline = trees.load_tree("baseline", self.mapper.sensors)
        pop, seen = [], set()
        while len(pop) < cfg.population:
            bits = self.mapper.encode(baseline, seed=int(rng.integers(2 ** 63)))
            key = bits.tobytes()
            if key not in seen:  # distinct genotypes, one tree
                seen.add(key)
                pop.append(make_individual(bits, self.individual))
        return pop

    def vary(self, parents: list) -> list:
        """DEAP's varAnd on the run's stream; with `reject_degenerate`, a child whose tree has no condition is
        its parent again."""
        cfg, tb = self.cfg, self.toolbox
        offspring = var_and(parents, tb, cfg.crossover_prob, cfg.mutation_prob, self.rng)
        if cfg.reject_degenerate:
            for i, child in enumerate(offspring):
                if degenerate(self.decoding(child)[1].flat):
                    offspring[i] = tb.clone(parents[i])
        return offspring

    def decoding(self, ind) -> tuple:
        """(genome bytes, Decoded, tree key) of an individual, kept on it while its bits stay the same: most
        individuals of a generation are unchanged copies, and comparing 2,000 bytes is cheaper than decoding."""
        genome = bytes(ind)
        cached = getattr(ind, "decoded", None)
        if cached is None or cached[0] != genome:
            d = self.mapper.decode(np.frombuffer(genome, dtype=np.uint8))
            ind.decoded = cached = (genome, d, flat_key(d.flat))
        return cached

    def means(self, flats: list, map_seeds: list) -> dict:
        """Every metric the run reads, per tree, as the mean over the maps (the toolbox's `evaluate`)."""
        results = self.toolbox.evaluate(flats, map_seeds)
        if not isinstance(results, dict):
            results = {"fitness": results}
        missing = [n for n in ("fitness", *self.objectives) if n not in results]
        if missing:
            raise GebtError(f"the evaluator gave no {', '.join(missing)}")
        return {name: np.asarray(v, np.float64).mean(axis=1) for name, v in results.items()}

    def evaluate(self, population: list, generation: int) -> Flown:
        """Fly every distinct tree once on the generation's map(s) (identical trees fly identically: CRN) and
        set every fitness."""
        genomes, decoded, keys = zip(*(self.decoding(ind) for ind in population))
        unique: dict[bytes, int] = {}
        for key in keys:
            unique.setdefault(key, len(unique))
        flats = [None] * len(unique)
        for d, key in zip(decoded, keys):
            flats[unique[key]] = d.flat
        seeds = self.map_seeds(generation)
        t_kernel = time.perf_counter()
        per_tree = self.means(flats, seeds)
        kernel_seconds = time.perf_counter() - t_kernel
        index = np.array([unique[k] for k in keys])
        means = {name: v[index] for name, v in per_tree.items()}
        for i, ind in enumerate(population):
            ind.fitness.values = tuple(float(means[n][i]) for n in self.objectives)
        return Flown(genomes, decoded, len(unique), seeds, means, kernel_seconds)

    def commit(self, population: list, flown: Flown, generation: int, t0: float, stream: tuple,
               extra_row: dict | None = None, front_rows: list = ()) -> GenerationRecord:
        """Make `population` the run's generation `generation`: its logbook row (fitness statistics, then
        `extra_row`), the hall of fame, and `stream`, the state the next generation starts from."""
        f = flown.means["fitness"]
        sizes = np.array([d.flat.n_nodes for d in flown.decoded])
        best = self._best_index(population)
        row = {
            "generation": generation, "map_seed": flown.map_seeds[0], "min": float(f.min()),
            "mean": float(f.mean()), "max": float(f.max()), "std": float(f.std()), "best_size": int(sizes[best]),
            "mean_size": float(sizes.mean()),
            "distinct_genotypes": len(set(flown.genomes)),
            "distinct_trees": flown.distinct_trees,
            "mean_codons": float(np.mean([d.codons_used for d in flown.decoded])),
            **(extra_row or {}),
        }
        # commit the generation in one place, so an interrupt leaves the last whole generation to checkpoint
        self.fronts.extend(front_rows)
        self.population, self.generation = population, generation
        self.hof.update(population)
        self.logbook.append(row)
        self.random_state = stream
        return GenerationRecord(row, flown.decoded[best].flat, float(f[best]), time.perf_counter() - t0,
                                flown.kernel_seconds)

    def _best_index(self, population: list) -> int:
        """The best individual by the first objective (its direction), the first such on a tie."""
        w = population[0].fitness.weights[0]
        return int(np.argmax([ind.fitness.values[0] * w for ind in population]))

    def front(self, population: list | None = None) -> list:
        """The non-dominated individuals (DEAP's non-dominated sort, first front)."""
        population = self.population if population is None else population
        return tools.sortLogNondominated(population, len(population), first_front_only=True)

    def best_of_generation(self) -> tuple[trees.FlatTree, float]:
        i = self._best_index(self.population)
        return self.decoding(self.population[i])[1].flat, self.population[i].fitness.values[0]
