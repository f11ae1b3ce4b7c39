"""Evolution: the thesis's grammatical-evolution loop on DEAP (SPEC 8), with run folders you can resume.

One generation, read whole in `Engine.step`:
    select (tournament, with replacement) -> vary (as DEAP's varAnd: one-point crossover of consecutive pairs,
    flip-bit mutation) -> [optional: undo variation that made a degenerate tree] -> [optional: elites] ->
    decode every genotype -> fly every distinct tree on this generation's training map(s) in one kernel call
    -> fitness = mean over the maps -> statistics, hall of fame, best tree of the generation.

The generation count includes the initial population: `generations=100` evaluates generations 0..99, so a
100 x 100 run flies 10,000 episodes, as the thesis's. Every random draw comes from the run seed: the initial
population from a numpy Generator, selection and variation from the run's own `random.Random`, whose state
every checkpoint stores, so a resumed run ends bit-identical to an unbroken one.

The operators are DEAP's (selTournament, cxOnePoint, mutFlipBit's distribution, varAnd, selTournamentDCD),
rewritten here to draw from that private stream: DEAP's draw from the global `random`, which anything else
in the process (a Dask client's thread, an import) may draw from meanwhile and so shift the run. They make
the same calls in the same order as DEAP's, so a run is bit-identical to one on DEAP's operators with the
global `random` seeded alike (every run before these, and their checkpoints). DEAP keeps the rest: NSGA-II's
non-dominated sort and crowding, the hall of fame, the fitness and individual classes.
"""

from __future__ import annotations

import csv
import dataclasses
import hashlib
import io
import json
import math
import random
import signal
import threading
import time
from dataclasses import dataclass, field
from operator import attrgetter
from pathlib import Path
from typing import Callable

import numpy as np
import tomli_w
from deap import base, creator, tools

from . import trees as T
from .errors import GebtError
from .fileio import Writer, write_json, write_text
from .grammar import DEFAULT_GRAMMAR, Grammar, Mapper
from .world import DEFAULT_CRASH, RECORDED_CRASH

CHECKPOINT_FORMAT = "gebt-checkpoint"
CHECKPOINT_VERSION = 1
TIMING_FIELDS = ["generation", "seconds", "kernel_seconds"]
LOGBOOK_FIELDS = ["generation", "map_seed", "min", "mean", "max", "std", "best_size", "mean_size",
                  "distinct_genotypes", "distinct_trees", "mean_codons"]
VALIDATION_GENERATION = 2 ** 20 - 1  # validation maps: a training-seed generation no run reaches
ADDED_SETTINGS = ("crash", "crash_threshold", "sensor_period", "objectives", "collision_penalty",
                  "final_rule", "randomize", "start", "sensors", "rssi_rule",
                  "rssi_window")  # settings newer than the first run folders
# What a run folder's config.toml that lacks a setting was run with, where that differs from today's default:
# the crash model became `stop` after run folders had been written without one, under `block`; the navigation
# task's start placement became `wall` after run folders had been written without one, under the open-floor
# start (wall-following has only that one)
RECORDED_DEFAULTS = {"crash": RECORDED_CRASH, "start": "open"}


@dataclass
class EvolveConfig:
    """Everything a run needs to be reproduced; written to the run folder as config.toml."""

    task: str = "wall-following"
    population: int = 100
    generations: int = 100
    seed: int = 0
    init: str = "baseline"  # "baseline": distinct genotypes that all decode to the baseline; "random" bits
    duration: float = 300.0
    dt: float = 0.05
    sensor_noise: float = 0.02
    crash: str = DEFAULT_CRASH  # the simulator's crash model: stop, block, hold or predict (docs/simulator.md)
    crash_threshold: float = 0.1  # m from the body centre
    sensor_period: float = 0.0  # s between ranger readings (0: every tick)
    genome_bits: int = 2000
    codon_bits: int = 8
    max_wraps: int = 2
    max_nodes: int = 250
    grammar: str = ""  # empty: Table I; else a grammar file, copied into the run folder as grammar.txt
    maps_per_generation: int = 1
    elitism: int = 0
    crossover_prob: float = 0.25
    mutation_prob: float = 0.5
    bit_flip_prob: float = 0.002
    tournament_size: int = 0  # 0: round(0.06 x population), at least 2 (the thesis's rule)
    hall_of_fame: int = 10
    select_final: str = "last"  # "last": best of the last generation (the thesis); "validate": see below
    validation_maps: int = 20  # with select_final="validate": re-fly the hall of fame on this many maps
    reject_degenerate: bool = False  # undo variation whose tree has no condition
    checkpoint_every: int = 10
    objectives: str = "fitness"  # one: the thesis's GE; several ("fitness,collisions"): NSGA-II (gebt.objectives)
    collision_penalty: float = 0.0  # subtracted from the task's fitness per collision
    final_rule: str = "knee"  # several objectives: how the final tree is chosen from the front (gebt.objectives)
    # domain randomisation: the perturbation ranges every training episode draws from (gebt.perturb; a preset
    # name or file is turned into its ranges by `validate`, so config.toml records the ranges themselves)
    randomize: str = ""
    # the start placement of the task's maps (gebt.tasks.Task.starts; navigation: "wall", on the wall-following
    # band, or "open", SPEC 11's open floor); empty: the task's default, which `validate` writes in for a task
    # with a choice
    start: str = ""
    # the sensor set the trees read (gebt.tasks.Task.sensor_sets; navigation: "exploration", the thesis's seven,
    # or "extended") and, for navigation, rssi_direction's rule and window (s); empty or 0: the set's, which
    # `validate` writes in for a task with a choice
    sensors: str = ""
    rssi_rule: str = ""
    rssi_window: float = 0.0

    @property
    def tournament(self) -> int:
        return self.tournament_size or max(2, int(0.06 * self.population + 0.5))  # halves round up

    def validate(self) -> "EvolveConfig":
        def need(ok: bool, message: str):
            if not ok:
                raise GebtError(message)

        need(self.population >= 2, f"population must be at least 2, not {self.population}")
        need(1 <= self.generations < VALIDATION_GENERATION,
             f"generations must be 1 to {VALIDATION_GENERATION - 1}, not {self.generations}")
        need(self.init in ("baseline", "random"), f"init must be 'baseline' or 'random', not {self.init!r}")
        need(1 <= self.codon_bits <= 16, f"codon size must be 1 to 16 bits, not {self.codon_bits}")
        need(self.genome_bits >= self.codon_bits,
             f"a genome of {self.genome_bits} bits is shorter than one {self.codon_bits}-bit codon")
        need(self.genome_bits >= 2, "a genome needs at least 2 bits for one-point crossover")
        need(1 <= self.maps_per_generation <= 2048,
             f"maps per generation must be 1 to 2048, not {self.maps_per_generation}")
        need(0 <= self.elitism < self.population,
             f"elitism must be 0 to population - 1 ({self.population - 1}), not {self.elitism}")
        for name in ("crossover_prob", "mutation_prob", "bit_flip_prob"):
            value = getattr(self, name)
            need(0.0 <= value <= 1.0, f"{name.replace('_', ' ')} must be in [0, 1], not {value}")
        need(self.tournament_size == 0 or 1 <= self.tournament_size <= self.population,
             f"tournament size must be 1 to population ({self.population}), not {self.tournament_size}")
        need(self.hall_of_fame >= 1, f"hall of fame must hold at least 1 tree, not {self.hall_of_fame}")
        need(self.select_final in ("last", "validate"),
             f"select final must be 'last' or 'validate', not {self.select_final!r}")
        need(1 <= self.validation_maps <= 2048, f"validation maps must be 1 to 2048, not {self.validation_maps}")
        need(0 <= self.seed < 2 ** 32, f"seed must be 0 to 2**32 - 1, not {self.seed}")
        need(self.checkpoint_every >= 1, f"checkpoint every must be at least 1, not {self.checkpoint_every}")
        need(self.max_wraps >= 0 and self.max_nodes >= 1, "max wraps must be >= 0 and max nodes >= 1")
        from .objectives import parse_objectives, parse_rule

        names = parse_objectives(self.objectives)
        need(math.isfinite(self.collision_penalty) and self.collision_penalty >= 0.0,
             f"collision penalty must be a finite number >= 0, not {self.collision_penalty}")
        if len(names) > 1:
            parse_rule(self.final_rule, names)
            need(self.population % 4 == 0, "with several objectives the population must be a multiple of 4 "
                 f"(DEAP's selTournamentDCD pairs it in fours), not {self.population}")
            need(self.elitism == 0, "elitism is for one objective: NSGA-II keeps the best of parents and "
                 "offspring anyway")
        else:
            need(names == ("fitness",), f"a single objective is the task's fitness (with --collision-penalty for "
                 f"a collision-aware one), not {names[0]!r}; several objectives run NSGA-II")
            need(self.final_rule == "knee", f"final rule {self.final_rule!r} chooses from a front: it needs "
                 "several objectives")
        from .simulation import check_model, check_settings

        _, duration, *_ = check_settings(self.task, self.duration, self.dt, self.sensor_noise, self.seed)
        check_model(self.crash, self.crash_threshold, self.sensor_period, self.dt, duration)
        from .perturb import resolve

        try:
            randomize = resolve(self.randomize)
            randomize.array(self.dt)
        except GebtError as e:
            raise GebtError(f"randomize is not valid: {e}") from None
        self.randomize = randomize.to_text()
        from .tasks import get_task

        placement = self.placement()  # checked for every task; written in where the task has a choice
        if len(get_task(self.task).starts) > 1:  # (so a validated wall-following config switched to navigation
            self.start = placement  # by dataclasses.replace still gets navigation's default)
        sensors = self.sensor_set()
        if len(get_task(self.task).sensor_sets) > 1:
            self.sensors, self.rssi_rule, self.rssi_window = sensors.name, sensors.rssi_rule, sensors.rssi_window
        return self

    def sensor_set(self):
        """The sensor set the run's trees read: `sensors` (empty: the task's default) with `rssi_rule` and
        `rssi_window` (empty, 0: the set's), checked against the task's."""
        from .tasks import get_task

        return get_task(self.task).sensor_set(self.sensors or None, self.rssi_rule or None, self.rssi_window or None)

    def placement(self) -> str:
        """The start placement: `start`, or the task's default when empty (checked against the task's)."""
        from .tasks import get_task

        return get_task(self.task).check_start(self.start or None)

    # -- TOML ---------------------------------------------------------------------------------------------

    def to_toml(self) -> str:
        return tomli_w.dumps({"evolve": dataclasses.asdict(self)})

    @classmethod
    def from_mapping(cls, values: dict, source: str, recorded: bool = False) -> "EvolveConfig":
        """`values` checked against the settings' types; `recorded`: they are a run folder's, so a setting they
        lack is what the run was made with (RECORDED_DEFAULTS), not today's default."""
        known = {f.name: f for f in dataclasses.fields(cls)}
        out = {}
        for key, value in values.items():
            name = key.replace("-", "_")
            if name not in known:
                raise GebtError(f"{source}: unknown setting '{key}'")
            default = known[name].default
            kind = type(default)
            if kind is float and isinstance(value, int) and not isinstance(value, bool):
                value = float(value)
            if type(value) is not kind:
                raise GebtError(f"{source}: '{key}' must be {kind.__name__}, not {type(value).__name__} ({value!r})")
            out[name] = value
        if recorded:
            out = {**RECORDED_DEFAULTS, **out}
        return cls(**_task_duration(out))

    @classmethod
    def from_toml(cls, path: str | Path, recorded: bool = False) -> "EvolveConfig":
        """A config file's settings; `recorded`: a run folder's config.toml (see `from_mapping`)."""
        from .fileio import read_toml

        path = Path(path)
        data = read_toml(path, "config file")
        if isinstance(data.get("evolve"), dict):
            others = sorted(set(data) - {"evolve"})
            if others:
                raise GebtError(f"{path}: only an [evolve] table is read; '{others[0]}' is not an evolve setting")
            data = data["evolve"]
        cfg = cls.from_mapping(data, str(path), recorded)
        if cfg.grammar and not Path(cfg.grammar).is_absolute():  # relative to the config file, as written
            cfg = dataclasses.replace(cfg, grammar=str(path.parent / cfg.grammar))
        return cfg

    @classmethod
    def from_run(cls, folder: str | Path) -> "EvolveConfig":
        """The configuration an evolve run folder records (fileio.read_run_config's checks)."""
        from .fileio import read_run_config

        path = Path(folder) / "config.toml"
        cfg = cls.from_mapping(read_run_config(folder), str(path), recorded=True)
        if cfg.grammar and not Path(cfg.grammar).is_absolute():  # relative to the config file, as written
            cfg = dataclasses.replace(cfg, grammar=str(path.parent / cfg.grammar))
        return cfg

    def digest(self, with_generations: bool = False) -> str:
        """What a checkpoint must match: every setting but the generation count (a run can be continued for
        more generations: nothing before the last generation depends on it), the grammar by its text (a
        copied file is the same). `with_generations`: the digest checkpoints of gebt 0.1 hold."""
        fields = dataclasses.asdict(self)
        if not with_generations:
            del fields["generations"]
        fields["start"] = self.placement()  # as `validate` writes it in
        defaults = {**{f.name: f.default for f in dataclasses.fields(self)}, **RECORDED_DEFAULTS}
        # these enter only when they differ from what a run folder without them ran, so its checkpoints match
        for name in ADDED_SETTINGS:
            if fields[name] == defaults[name]:
                del fields[name]
        if self.grammar:
            fields["grammar"] = hashlib.sha256(Path(self.grammar).read_bytes()).hexdigest()
        return hashlib.sha256(tomli_w.dumps(fields).encode()).hexdigest()[:16]


# --- DEAP set-up -----------------------------------------------------------------------------------------

def clone(ind):
    """A copy of an individual and its fitness (and its cached decoding)."""
    out = type(ind)(ind)
    out.fitness.values = ind.fitness.values
    out.decoded = getattr(ind, "decoded", None)
    return out


if not hasattr(creator, "GebtFitness"):
    creator.create("GebtFitness", base.Fitness, weights=(1.0,))
    # A genotype is a bytearray of 0/1 values: DEAP's operators slice and index it like a list, while copies,
    # comparisons and the bytes the decoder reads cost a memcpy instead of a walk over 2,000 Python ints.
    # HallOfFame deep-copies what it keeps: make that the clone too.
    creator.create("GebtIndividual", bytearray, fitness=creator.GebtFitness,
                   __deepcopy__=lambda self, memo: clone(self))


# --- the operators, on the run's own stream `rng` (a random.Random) --------------------------------------

def sel_tournament(individuals: list, k: int, tournsize: int, rng: random.Random) -> list:
    """`k` winners of tournaments among `tournsize` individuals drawn with replacement (DEAP's selTournament)."""
    fitness = attrgetter("fitness")
    return [max([rng.choice(individuals) for _ in range(tournsize)], key=fitness) for _ in range(k)]


def sel_tournament_dcd(individuals: list, k: int, rng: random.Random) -> list:
    """NSGA-II's mating selection (DEAP's selTournamentDCD): binary tournaments by dominance, then crowding
    distance, then a coin, over two shuffles of the population."""
    if k > len(individuals):
        raise ValueError("selTournamentDCD: k must be less than or equal to individuals length")
    if k == len(individuals) and k % 4 != 0:
        raise ValueError("selTournamentDCD: k must be divisible by four if k == len(individuals)")

    def tourn(a, b):
        if a.fitness.dominates(b.fitness):
            return a
        if b.fitness.dominates(a.fitness):
            return b
        if a.fitness.crowding_dist < b.fitness.crowding_dist:
            return b
        if a.fitness.crowding_dist > b.fitness.crowding_dist:
            return a
        return a if rng.random() <= 0.5 else b

    first = rng.sample(individuals, len(individuals))
    second = rng.sample(individuals, len(individuals))
    chosen = []
    for i in range(0, k, 4):
        chosen += [tourn(first[i], first[i + 1]), tourn(first[i + 2], first[i + 3]),
                   tourn(second[i], second[i + 1]), tourn(second[i + 2], second[i + 3])]
    return chosen


def cx_one_point(ind1, ind2, rng: random.Random):
    """Swap the tails after a cut uniform in 1..L-1 (DEAP's cxOnePoint), in place."""
    cut = rng.randint(1, min(len(ind1), len(ind2)) - 1)
    ind1[cut:], ind2[cut:] = ind2[cut:], ind1[cut:]
    return ind1, ind2


def var_and(population: list, toolbox: base.Toolbox, cxpb: float, mutpb: float, rng: random.Random) -> list:
    """Copies of `population`, consecutive pairs crossed with probability `cxpb`, then each mutated with
    probability `mutpb` (DEAP's varAnd); a varied child's fitness is cleared."""
    offspring = [toolbox.clone(ind) for ind in population]
    for i in range(1, len(offspring), 2):
        if rng.random() < cxpb:
            offspring[i - 1], offspring[i] = toolbox.mate(offspring[i - 1], offspring[i])
            del offspring[i - 1].fitness.values, offspring[i].fitness.values
    for i in range(len(offspring)):
        if rng.random() < mutpb:
            offspring[i], = toolbox.mutate(offspring[i])
            del offspring[i].fitness.values
    return offspring


def mut_flip_bits(individual, indpb: float, rng: random.Random):
    """Flip each bit independently with probability `indpb`: the distribution of DEAP's `mutFlipBit`, drawn
    as geometric gaps between flipped bits (about 5 draws for 2,000 bits at 0.002, not 2,000). DEAP's
    version was a third of a thesis run's time outside the kernel."""
    n = len(individual)
    if indpb >= 1.0:
        individual[:] = [1 - b for b in individual]
        return (individual,)
    if indpb <= 0.0:
        return (individual,)
    log_keep = math.log1p(-indpb)
    i = -1
    while True:
        i += 1 + int(math.log(1.0 - rng.random()) / log_keep)
        if i >= n:
            return (individual,)
        individual[i] = 1 - individual[i]


def make_toolbox(cfg: EvolveConfig, rng: random.Random) -> base.Toolbox:
    """The operators of SPEC 8 on the stream `rng`, registered under DEAP's usual names."""
    tb = base.Toolbox()
    tb.register("clone", clone)
    tb.register("mate", cx_one_point, rng=rng)
    tb.register("mutate", mut_flip_bits, indpb=cfg.bit_flip_prob, rng=rng)
    tb.register("select", sel_tournament, tournsize=cfg.tournament, rng=rng)
    return tb


def individual_class(objective_weights: tuple = (1.0,)):
    """DEAP's individual class for these fitness weights (+1 maximise, -1 minimise), made once."""
    if objective_weights == (1.0,):
        return creator.GebtIndividual
    suffix = "".join("Max" if w > 0 else "Min" for w in objective_weights)
    if not hasattr(creator, f"GebtIndividual{suffix}"):
        creator.create(f"GebtFitness{suffix}", base.Fitness, weights=objective_weights)
        creator.create(f"GebtIndividual{suffix}", bytearray, fitness=getattr(creator, f"GebtFitness{suffix}"),
                       __deepcopy__=lambda self, memo: clone(self))
    return getattr(creator, f"GebtIndividual{suffix}")


def _individual(bits, cls=None):
    return (cls or creator.GebtIndividual)(np.asarray(bits, dtype=np.uint8).tobytes())


def pack_bits(bits) -> str:
    return np.packbits(np.asarray(bits, dtype=np.uint8)).tobytes().hex()


def unpack_bits(text: str, n: int) -> list:
    return np.unpackbits(np.frombuffer(bytes.fromhex(text), dtype=np.uint8))[:n].tolist()


def flat_key(flat: T.FlatTree) -> bytes:
    return b"".join(np.ascontiguousarray(x).tobytes() for x in flat)


def degenerate(flat: T.FlatTree) -> bool:
    """A tree that cannot react to anything: no condition (thesis V-B's 'very poor BT structures')."""
    return not np.any((flat.kind == T.LESS) | (flat.kind == T.GREATER))


# (flat trees, map seeds) -> {metric: (n_trees, n_maps)} with "fitness" and every objective; a bare
# (n_trees, n_maps) array is the fitness alone
Evaluator = Callable[[list, list], "dict[str, np.ndarray] | np.ndarray"]


def kernel_evaluator(cfg: EvolveConfig, threads: int | None = None, run_batch=None) -> Evaluator:
    """Fly trees on maps with the batched kernel: the evaluation every generation uses (`run_batch`: where
    the kernel's episodes fly, as `simulate` takes it)."""
    from .objectives import episode_metrics, parse_objectives
    from .simulation import simulate

    names = parse_objectives(cfg.objectives)

    def evaluate(flats, map_seeds):
        result = simulate(flats, list(map_seeds), task=cfg.task, duration=cfg.duration, dt=cfg.dt,
                          sensor_noise=cfg.sensor_noise, noise_seed=cfg.seed, threads=threads, crash=cfg.crash,
                          crash_threshold=cfg.crash_threshold, sensor_period=cfg.sensor_period,
                          perturb=cfg.randomize, run_batch=run_batch, start=cfg.placement(),
                          sensors=cfg.sensor_set())
        return episode_metrics(result, names, cfg.collision_penalty)

    return evaluate


# --- the engine ------------------------------------------------------------------------------------------

@dataclass
class GenerationRecord:
    row: dict  # the logbook row
    best: T.FlatTree  # best tree of the generation (by the first objective)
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


@dataclass
class Engine:
    """The state of a run between generations; `step` makes the next generation.

    Toolbox aliases (DEAP's names; `make_toolbox`): `clone`, `mate`, `mutate`, `select`; with several
    objectives, selection is NSGA-II's instead (`sel_tournament_dcd` to mate, DEAP's `tools.selNSGA2` to
    survive), in the (mu + lambda) shape of DEAP's NSGA-II example. `rng` is the run's stream: every draw of
    selection and variation, and nothing else's."""

    cfg: EvolveConfig
    mapper: Mapper
    evaluate: Evaluator
    population: list = field(default_factory=list)
    generation: int = -1  # the last evaluated generation
    hof: tools.HallOfFame = None
    logbook: list = field(default_factory=list)
    random_state: tuple = None  # `rng`'s state after the last whole generation's variation
    fronts: list = field(default_factory=list)  # several objectives: [generation, objective values...] rows

    def __post_init__(self):
        from .objectives import parse_objectives, weights

        self.rng = random.Random()
        self.toolbox = make_toolbox(self.cfg, self.rng)
        self.objectives = parse_objectives(self.cfg.objectives)
        self.multi = len(self.objectives) > 1
        self.individual = individual_class(weights(self.objectives))
        if self.hof is None:
            # distinct trees, not genotypes: many genotypes decode to one tree, and it flies the same
            self.hof = tools.HallOfFame(self.cfg.hall_of_fame,
                                        similar=lambda a, b: self.decoding(a)[2] == self.decoding(b)[2])

    @property
    def log_fields(self) -> list[str]:
        """The logbook's columns: fitness statistics always; per-objective ones with several objectives."""
        if not self.multi:
            return LOGBOOK_FIELDS
        return LOGBOOK_FIELDS + [f"{n}_{s}" for n in self._other_objectives for s in ("min", "mean", "max")] \
            + ["front_size"]

    @property
    def _other_objectives(self) -> list[str]:
        return [n for n in self.objectives if n != "fitness"]  # fitness has min/mean/max/std already

    def map_seeds(self, generation: int) -> list[int]:
        from .world import training_seed

        return [training_seed(self.cfg.seed, generation, k) for k in range(self.cfg.maps_per_generation)]

    def initial_population(self) -> list:
        cfg = self.cfg
        rng = np.random.default_rng([cfg.seed, 0])
        if cfg.init == "random":
            return [_individual(rng.integers(0, 2, cfg.genome_bits), self.individual) for _ in range(cfg.population)]
        baseline = T.load_tree("baseline", self.mapper.sensors)
        pop, seen = [], set()
        while len(pop) < cfg.population:
            bits = self.mapper.encode(baseline, seed=int(rng.integers(2 ** 63)))
            key = bits.tobytes()
            if key not in seen:  # distinct genotypes, one tree
                seen.add(key)
                pop.append(_individual(bits, self.individual))
        return pop

    def start(self) -> GenerationRecord:
        t0 = time.perf_counter()
        self.rng.seed(self.cfg.seed)  # as random.seed(seed) seeded DEAP's global stream: the same draws
        stream = self.rng.getstate()  # the initial population draws from numpy, not from `rng`
        population = self.initial_population()
        flown = self._fly(population, 0)
        if self.multi:
            _assign_crowding(population)
        return self._commit(population, flown, 0, t0, stream)

    def step(self) -> GenerationRecord:
        t0 = time.perf_counter()
        cfg, tb = self.cfg, self.toolbox
        # from the last whole generation's state: a generation interrupted mid-variation is made again
        self.rng.setstate(self.random_state)
        generation = self.generation + 1
        if self.multi:
            # mate by dominance and crowding; parents and offspring fly this generation's map(s) together
            # (a new map each generation: fitnesses from another map do not compare), the best half survives
            offspring = self._vary(sel_tournament_dcd(self.population, len(self.population), self.rng))
            stream = self.rng.getstate()
            union = self.population + offspring
            flown = self._fly(union, generation)
            survivors = tools.selNSGA2(union, len(self.population), nd="log")  # sets the crowding distances
            where = {id(ind): i for i, ind in enumerate(union)}
            return self._commit(survivors, flown.select([where[id(ind)] for ind in survivors]), generation, t0,
                                stream)
        n_elite = cfg.elitism
        elites = [tb.clone(ind) for ind in tools.selBest(self.population, n_elite)] if n_elite else []
        offspring = self._vary(tb.select(self.population, len(self.population) - n_elite))
        stream = self.rng.getstate()
        population = elites + offspring
        return self._commit(population, self._fly(population, generation), generation, t0, stream)

    def _vary(self, parents: list) -> list:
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
        """Every metric the run reads, per tree, as the mean over the maps."""
        results = self.evaluate(flats, map_seeds)
        if not isinstance(results, dict):
            results = {"fitness": results}
        missing = [n for n in ("fitness", *self.objectives) if n not in results]
        if missing:
            raise GebtError(f"the evaluator gave no {', '.join(missing)}")
        return {name: np.asarray(v, np.float64).mean(axis=1) for name, v in results.items()}

    def _fly(self, population: list, generation: int) -> "Flown":
        """Fly every distinct tree once (identical trees fly identically: CRN) and set every fitness."""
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

    def _commit(self, population: list, flown: "Flown", generation: int, t0: float,
                stream: tuple) -> GenerationRecord:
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
        }
        if self.multi:
            for n in self._other_objectives:
                v = flown.means[n]
                row.update({f"{n}_min": float(v.min()), f"{n}_mean": float(v.mean()), f"{n}_max": float(v.max())})
            front = self.front(population)
            row["front_size"] = len(front)
            # the front's distinct points, for the figure of fronts by generation
            self.fronts.extend([generation, *p] for p in sorted({ind.fitness.values for ind in front}))
        # commit the generation in one place, so an interrupt leaves the last whole generation to checkpoint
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

    def best_of_generation(self) -> tuple[T.FlatTree, float]:
        i = self._best_index(self.population)
        return self.decoding(self.population[i])[1].flat, self.population[i].fitness.values[0]

    # -- checkpoints --------------------------------------------------------------------------------------

    def _values(self, ind):
        """A fitness as the checkpoint holds it: a number for one objective (as 0.1), else a list."""
        return list(ind.fitness.values) if self.multi else ind.fitness.values[0]

    def checkpoint(self) -> dict:
        state = self.random_state
        data = {
            "format": CHECKPOINT_FORMAT, "version": CHECKPOINT_VERSION, "config_digest": self.cfg.digest(),
            "generation": self.generation,
            "population": [pack_bits(ind) for ind in self.population],
            "fitness": [self._values(ind) for ind in self.population],
            "hall_of_fame": [{"genotype": pack_bits(ind), "fitness": self._values(ind)} for ind in self.hof],
            "logbook": self.logbook,
            "random_state": [state[0], list(state[1]), state[2]],
        }
        if self.multi:  # what selTournamentDCD reads next; inf (a front's end) as null: JSON has no infinity
            data["crowding"] = [None if math.isinf(d) else d
                                for d in (ind.fitness.crowding_dist for ind in self.population)]
            data["fronts"] = self.fronts
        return data

    def restore(self, data: dict, source: str) -> None:
        cfg, k = self.cfg, len(self.objectives)

        def bad(reason: str):
            raise GebtError(f"{source}: {reason}; the run folder was left as it was")

        def values(x) -> tuple:
            v = tuple(float(y) for y in x) if self.multi else (float(x),)
            if len(v) != k:
                raise ValueError(f"a fitness of {len(v)} values for {k} objectives")
            return v

        if not isinstance(data, dict) or data.get("format") != CHECKPOINT_FORMAT:
            bad("not a gebt checkpoint")
        if data.get("version") != CHECKPOINT_VERSION:
            bad(f"checkpoint version {data.get('version')!r}, this gebt reads {CHECKPOINT_VERSION}")
        if data.get("config_digest") not in (cfg.digest(), cfg.digest(with_generations=True)):
            bad("the checkpoint belongs to another configuration than config.toml (foreign checkpoint)")
        try:
            generation = int(data["generation"])
            genomes = [unpack_bits(g, cfg.genome_bits) for g in data["population"]]
            fitness = [values(x) for x in data["fitness"]]
            hof = [(unpack_bits(e["genotype"], cfg.genome_bits), values(e["fitness"])) for e in data["hall_of_fame"]]
            logbook = [dict(row) for row in data["logbook"]]
            fronts = [[int(r[0]), *values(r[1:])] for r in data["fronts"]] if self.multi else []
            crowding = [math.inf if d is None else float(d) for d in data["crowding"]] if self.multi else []
            version, internal, gauss = data["random_state"]
            if gauss is not None:
                gauss = float(gauss)
            random_state = (int(version), tuple(int(x) for x in internal), gauss)
        except (KeyError, TypeError, ValueError) as e:
            bad(f"corrupt checkpoint ({type(e).__name__}: {e})")
        if len(genomes) != cfg.population or len(fitness) != cfg.population:
            bad(f"the checkpoint holds {len(genomes)} individuals, the config says {cfg.population}")
        if any(len(g) != cfg.genome_bits for g in genomes) or any(len(g) != cfg.genome_bits for g, _ in hof):
            bad("a genotype in the checkpoint has the wrong length")
        if len(logbook) != generation + 1 or not 0 <= generation < cfg.generations:
            bad(f"the checkpoint's generation {generation} does not match its logbook")
        if any(list(row) != self.log_fields or not all(isinstance(v, (int, float)) and math.isfinite(v)
                                                       for v in row.values()) for row in logbook):
            bad("corrupt checkpoint (a logbook row is not a gebt logbook row)")
        if not 1 <= len(hof) <= cfg.hall_of_fame:
            bad(f"the checkpoint's hall of fame holds {len(hof)} trees, the config allows 1 to {cfg.hall_of_fame}")
        timing = data.get("timing", [])
        if not isinstance(timing, list) or not all(isinstance(r, dict) and set(r) == set(TIMING_FIELDS)
                                                   for r in timing):
            bad("corrupt checkpoint (timing is not a list of timing rows)")
        if random_state[0] != 3 or len(random_state[1]) != 625 or not all(0 <= w < 2 ** 32 for w in random_state[1][:624]) \
                or not 0 <= random_state[1][624] <= 624:
            bad("corrupt random-generator state")
        if not all(math.isfinite(v) for f in fitness for v in f) or not all(math.isfinite(v) for _, f in hof for v in f):
            bad("corrupt checkpoint (a fitness is not a finite number)")
        self.population = []
        for g, f in zip(genomes, fitness):
            ind = _individual(g, self.individual)
            ind.fitness.values = f
            self.population.append(ind)
        if self.multi and (len(crowding) != len(genomes) or any(math.isnan(d) or d < 0 for d in crowding)):
            bad("corrupt checkpoint (crowding distances do not match the population)")
        for ind, d in zip(self.population, crowding):
            ind.fitness.crowding_dist = d
        self.hof.clear()
        for g, f in reversed(hof):  # inserting worst first rebuilds the same order, ties included
            ind = _individual(g, self.individual)
            ind.fitness.values = f
            self.hof.insert(ind)
        self.logbook = logbook
        self.fronts = fronts
        self.generation = generation
        self.random_state = random_state


def _assign_crowding(population: list) -> None:
    """Crowding distances within each non-dominated front (DEAP's), which selTournamentDCD reads."""
    for front in tools.sortLogNondominated(population, len(population)):
        tools.emo.assignCrowdingDist(front)


# --- runs ------------------------------------------------------------------------------------------------

@dataclass
class Run:
    """A finished (or loaded) evolution: what `gebt.evolve` returns and `Run.load` reads back."""

    dir: Path | None
    config: EvolveConfig
    logbook: list[dict]
    best: T.Node
    best_fitness: float
    generation_best: list[T.Node]
    hall_of_fame: list[tuple[T.Node, float]]
    selection: dict

    def __repr__(self) -> str:
        where = f"{self.dir}" if self.dir is not None else "not written"
        return (f"Run({where}: {len(self.logbook)} generations, best fitness {self.best_fitness:.3f} "
                f"({self.selection.get('method')}), best tree of {len(list(T.walk(self.best)))} nodes, "
                f"hall of fame of {len(self.hall_of_fame)})")

    @property
    def max_fitness(self) -> list[float]:
        return [row["max"] for row in self.logbook]

    @classmethod
    def load(cls, directory: str | Path) -> "Run":
        directory = Path(directory)
        cfg = EvolveConfig.from_run(directory)
        sensors = cfg.sensor_set()
        result_path = directory / "result.json"
        if not result_path.is_file() or not (directory / "best.bt").is_file():
            raise GebtError(f"{directory}: not a finished gebt run (no result.json / best.bt)")
        try:
            result = json.loads(result_path.read_text(encoding="utf-8"))
            result["best_fitness"], result["selection"], result["hall_of_fame"]
        except (json.JSONDecodeError, UnicodeDecodeError, KeyError, TypeError) as e:
            raise GebtError(f"{result_path}: corrupt result file ({type(e).__name__}: {e})") from None
        return cls(
            directory, cfg, read_logbook(directory / "logbook.csv"),
            T.load_tree(directory / "best.bt", sensors), float(result["best_fitness"]),
            [T.load_tree(p, sensors) for p in _generation_files(directory / "generations")],
            [(T.load_tree(directory / "hall_of_fame" / e["file"], sensors), e["fitness"])
             for e in result["hall_of_fame"]],
            result["selection"],
        )


def _generation_files(folder: Path) -> list[Path]:
    """generations/gen_N.bt in generation order (by number: gen_10000 comes after gen_9999)."""
    return sorted(folder.glob("gen_*.bt"), key=lambda p: int(p.stem.split("_")[1]))


def _task_duration(settings: dict) -> dict:
    """`settings` with its task's episode length when it names a task but no duration (navigation: 600 s)."""
    if "task" in settings and "duration" not in settings:
        from .tasks import get_task

        return {**settings, "duration": get_task(settings["task"]).duration}
    return settings


def _task(cfg: EvolveConfig):
    from .tasks import get_task

    return get_task(cfg.task)


def make_mapper(cfg: EvolveConfig) -> Mapper:
    grammar = Grammar.load(cfg.grammar) if cfg.grammar else DEFAULT_GRAMMAR
    return Mapper(grammar, cfg.sensor_set(), cfg.genome_bits, cfg.codon_bits, cfg.max_wraps, cfg.max_nodes)


LOGBOOK_INTS = {"generation", "map_seed", "best_size", "distinct_genotypes", "distinct_trees", "front_size"}


def read_logbook(path: str | Path) -> list[dict]:
    """logbook.csv as dicts of numbers; a file that is not a gebt logbook is refused with the line and reason."""
    path = Path(path)
    if not path.is_file():
        raise GebtError(f"{path}: no logbook")
    rows = []
    try:
        with path.open(newline="", encoding="utf-8") as f:
            reader = csv.DictReader(f)
            missing = [c for c in LOGBOOK_FIELDS if c not in (reader.fieldnames or [])]
            if missing:
                raise GebtError(f"{path}: not a gebt logbook: the header lacks the column(s) {', '.join(missing)}")
            for line, raw in enumerate(reader, start=2):
                if None in raw or None in raw.values():
                    raise GebtError(f"{path}: line {line} has {'more' if None in raw else 'fewer'} cells than "
                                    "the header")
                row = {}
                for key in LOGBOOK_FIELDS + [c for c in reader.fieldnames if c not in LOGBOOK_FIELDS]:
                    try:
                        row[key] = int(raw[key]) if key in LOGBOOK_INTS else float(raw[key])
                    except ValueError:
                        raise GebtError(f"{path}: line {line}: {key} is not a number ({raw[key]!r})") from None
                    if not math.isfinite(row[key]):
                        raise GebtError(f"{path}: line {line}: {key} is not a finite number ({raw[key]!r})")
                rows.append(row)
    except (UnicodeDecodeError, csv.Error) as e:
        raise GebtError(f"{path}: not a readable CSV file ({e})") from None
    if not rows:
        raise GebtError(f"{path}: no generations logged")
    return rows


def _csv_text(fields: list[str], rows: list[dict]) -> str:
    buf = io.StringIO()
    writer = csv.DictWriter(buf, fieldnames=fields, lineterminator="\n")
    writer.writeheader()
    for row in rows:
        writer.writerow({k: (repr(v) if isinstance(v, float) else v) for k, v in row.items()})
    return buf.getvalue()


def _prepare_fresh(cfg: EvolveConfig, out: Path) -> EvolveConfig:
    """Make the run folder; a grammar file is copied in as grammar.txt, so the folder is all a resume or a
    `--config DIR/config.toml` needs. Returns the config that refers to the copy."""
    if out.exists() and (not out.is_dir() or any(out.iterdir())):
        raise FolderInUse(f"{out}: exists and is not empty; choose another run folder, or resume the run in it "
                          "(resume=True)")
    out.mkdir(parents=True, exist_ok=True)
    if cfg.grammar:
        write_text(out / "grammar.txt", Path(cfg.grammar).read_text(encoding="utf-8"))
        write_text(out / "config.toml", dataclasses.replace(cfg, grammar="grammar.txt").to_toml())
        return dataclasses.replace(cfg, grammar=str(out / "grammar.txt"))
    write_text(out / "config.toml", cfg.to_toml())
    return cfg


class FolderInUse(GebtError):
    """A fresh run was asked for in a folder that holds something (the CLI words it with its flags)."""


def is_run_config(path: str | Path) -> bool:
    """Whether `path` is the config.toml of a run folder (beside what a run writes), not a settings file."""
    path = Path(path)
    return path.name == "config.toml" and any((path.parent / name).is_file()
                                              for name in ("logbook.csv", "checkpoint.json", "result.json"))


def _load_resume(out: Path) -> tuple[EvolveConfig, dict]:
    if not out.exists():
        raise GebtError(f"{out}: no such run folder")
    cfg = EvolveConfig.from_run(out).validate()
    from .fileio import read_text

    path = out / "checkpoint.json"
    if not path.exists():
        return cfg, None  # stopped before its first checkpoint: everything follows from config.toml, so start again
    try:
        data = json.loads(read_text(path, "checkpoint"))
    except json.JSONDecodeError as e:
        raise GebtError(f"{path}: corrupt checkpoint ({e}); the run folder was left as it was")
    return cfg, data


BYTES_PER_INDIVIDUAL = (6, 1000)  # measured: ~12.4 kB an individual at 2,000 bits (two generations alive)


def _check_memory(cfg: EvolveConfig) -> None:
    """Refuse a population this machine cannot hold, before building one for minutes and then failing."""
    import os

    need = cfg.population * (BYTES_PER_INDIVIDUAL[0] * cfg.genome_bits + BYTES_PER_INDIVIDUAL[1])
    try:
        have = os.sysconf("SC_PHYS_PAGES") * os.sysconf("SC_PAGE_SIZE")
    except (ValueError, OSError, AttributeError):
        return
    if need > have:
        raise GebtError(f"population {cfg.population} of {cfg.genome_bits}-bit genotypes needs about "
                        f"{need / 2**30:.0f} GiB of memory; this machine has {have / 2**30:.0f} GiB")


def _generations_done(checkpoint) -> int:
    try:
        return int(checkpoint["generation"]) + 1
    except (KeyError, TypeError, ValueError):
        return 0  # no checkpoint (or one `restore` will refuse)


def _finished(out: Path, cfg: EvolveConfig, checkpoint) -> bool:
    """Every generation config.toml asks for is done and result.json, the last file a run writes, says so."""
    if _generations_done(checkpoint) != cfg.generations or not (out / "result.json").is_file():
        return False
    try:
        return json.loads((out / "result.json").read_text(encoding="utf-8")).get("generations") == cfg.generations
    except (json.JSONDecodeError, UnicodeDecodeError, AttributeError):
        return False


def run_status(out: str | Path) -> tuple[bool, int, int]:
    """(finished, generations done, generations asked) of a run folder; GebtError for a folder that is not
    a run."""
    out = Path(out)
    cfg, checkpoint = _load_resume(out)
    return _finished(out, cfg, checkpoint), _generations_done(checkpoint), cfg.generations


def _clean_stale_temporaries(out: Path) -> None:
    """Remove the temporary files a killed process left mid-write (fileio writes through `.NAME.*.tmp`)."""
    for folder in (out, out / "generations", out / "hall_of_fame"):
        for tmp in folder.glob(".*.tmp"):
            tmp.unlink(missing_ok=True)


def evolve(config: EvolveConfig | None = None, out: str | Path | None = None, *, resume: bool = False,
           threads: int | None = None, progress: bool | None = None, evaluate: Evaluator | None = None,
           run_batch=None, **options) -> Run:
    """Run grammatical evolution (SPEC 8) and return the Run.

    `config` (or keyword `options` overriding EvolveConfig's defaults) says what to run; `out` is the run
    folder (None: nothing is written, no checkpoints); `resume=True` continues the run in `out` from its last
    checkpoint (its settings come from its config.toml; `generations=N` continues a run, finished or not, to
    N generations in all, as a straight N-generation run would have gone; a finished run is loaded, not
    rewritten); `progress`: a progress bar on stderr (default: when stderr is a terminal or a notebook);
    `evaluate(flat_trees, map_seeds) -> fitness[n_trees, n_maps]` replaces the simulator (for other tasks
    or tests); `run_batch` flies each generation's episodes elsewhere, as `simulate` takes it
    (`gebt.distributed.DaskBatch`: over a Dask cluster)."""
    out = Path(out) if out is not None else None
    if resume:
        if out is None:
            raise GebtError("resume needs the run folder")
        if config is not None or set(options) - {"generations"}:
            raise GebtError("a resumed run takes its settings from its config.toml; give none but generations")
        cfg, checkpoint = _load_resume(out)
        asked = options.get("generations", cfg.generations)
        done = _generations_done(checkpoint)
        if asked < max(done, 1):
            raise GebtError(f"{out}: the run already has {done} generations; to continue it, ask for more")
        if asked == cfg.generations and _finished(out, cfg, checkpoint):
            _clean_stale_temporaries(out)  # a kill during the last checkpoint's write leaves one
            return Run.load(out)  # nothing to do: a finished run is not rewritten
        grown = cfg.generations != asked
        cfg = dataclasses.replace(cfg, generations=asked).validate()
    else:
        cfg = dataclasses.replace(config, **options) if config else EvolveConfig(**_task_duration(options))
        cfg = cfg.validate()
        checkpoint = None
    from .simulation import Threads

    Threads(threads)  # refuse an impossible thread count before any work
    _check_memory(cfg)
    mapper = make_mapper(cfg)
    if cfg.init == "baseline" and checkpoint is None:
        try:
            mapper.encode(T.load_tree("baseline", mapper.sensors))
        except GebtError as e:
            raise GebtError(f"--init baseline: the baseline tree does not fit this genome layout ({e})") from None
    if out is not None and not resume:
        cfg = _prepare_fresh(cfg, out)
    engine = Engine(cfg, mapper, evaluate or kernel_evaluator(cfg, threads, run_batch))
    timing: list[dict] = []
    if checkpoint is not None:
        engine.restore(checkpoint, str(out / "checkpoint.json"))
        timing = [row for row in checkpoint.get("timing", []) if row.get("generation", 1e9) <= engine.generation]
    if resume:  # the folder changes only once the checkpoint is known good
        _clean_stale_temporaries(out)
        if checkpoint is not None:  # kept as it was, so a resume that went wrong can be examined
            write_text(out / "checkpoint.prev.json", (out / "checkpoint.json").read_text(encoding="utf-8"))
        if grown:
            on_disk = EvolveConfig.from_toml(out / "config.toml", recorded=True)  # the grammar's name as written
            write_text(out / "config.toml", dataclasses.replace(on_disk, generations=cfg.generations).to_toml())

    # the generations' trees are written in a thread of their own, in order, so that the generations do not
    # wait for their fsyncs; a checkpoint waits for them and is itself on disk when save_checkpoint returns
    writer = Writer()

    def save_checkpoint():
        if out is not None and engine.generation >= 0:
            data = engine.checkpoint()
            data["timing"] = timing
            writer.flush()
            write_json(out / "checkpoint.json", data)
            write_text(out / "logbook.csv", _csv_text(engine.log_fields, engine.logbook))

    def record(rec: GenerationRecord):
        timing.append({"generation": rec.row["generation"], "seconds": rec.seconds,
                       "kernel_seconds": rec.kernel_seconds})
        if out is not None:
            writer.write_text(out / "generations" / f"gen_{rec.row['generation']:04d}.bt", T.tree_file_text(
                T.from_flat(rec.best), mapper.sensors, header=f"best of generation {rec.row['generation']}: "
                f"fitness {float(rec.best_fitness)!r} on map {rec.row['map_seed']}"))
        bar.advance(rec.row)
        if (rec.row["generation"] + 1) % cfg.checkpoint_every == 0:
            save_checkpoint()

    bar = _Progress(cfg, enabled=_show_progress() if progress is None else progress, done=engine.generation + 1)
    with writer:
        try:
            with bar, _DeferredInterrupt() as interrupt:
                if engine.generation < 0:
                    record(engine.start())
                while engine.generation < cfg.generations - 1:
                    if interrupt.requested:
                        raise KeyboardInterrupt
                    record(engine.step())
        except KeyboardInterrupt:
            save_checkpoint()
            raise
        run = _finish(engine, out, timing, threads, writer)
        save_checkpoint()
    return run


def _finish(engine: Engine, out: Path | None, timing: list[dict], threads: int | None, writer: Writer) -> Run:
    cfg, mapper = engine.cfg, engine.mapper
    hof = [(engine.decoding(ind)[1].flat, engine._values(ind)) for ind in engine.hof]
    if engine.multi:
        best, best_fitness, selection, front = _choose_from_front(engine)
    else:
        best, best_fitness, selection = _choose_one(engine, hof)
    best_tree = T.from_flat(best)
    generation_best = []
    if out is not None:
        sensors = mapper.sensors
        chosen = selection.get("chosen_values", {"fitness": best_fitness})
        judged = " on the validation maps" if selection["method"] == "validate" else ""
        T.save_tree(best_tree, out / "best.bt", sensors,
                    header=f"gebt evolve, seed {cfg.seed}: best tree ({selection['method']}), "
                    f"{_named_values(chosen.keys(), chosen.values())}{judged}")
        hof_entries = []
        for rank, (flat, fit) in enumerate(hof, 1):
            name = f"rank_{rank:02d}.bt"
            values = fit if engine.multi else [fit]
            writer.write_text(out / "hall_of_fame" / name, T.tree_file_text(
                T.from_flat(flat), sensors, f"hall of fame #{rank}: {_named_values(engine.objectives, values)} on its "
                "generation's map"))
            hof_entries.append({"file": name, "fitness": fit})
        writer.write_text(out / "logbook.csv", _csv_text(engine.log_fields, engine.logbook))
        writer.write_text(out / "timing.csv", _csv_text(TIMING_FIELDS, timing))
        from .plots import fitness_figure, tree_figure

        if engine.multi:
            _write_front(engine, out, front, selection)
        writer.save_figure(fitness_figure(engine.logbook, title=f"{out.name}: seed {cfg.seed}"), out / "fitness.png",
                           dpi=110)
        writer.save_figure(tree_figure(best_tree, sensors, title=f"best tree, fitness {best_fitness:.2f}"),
                           out / "best.png", dpi=110)
        writer.flush()
        # written last: a run folder with result.json is a finished run (`run_status`)
        write_json(out / "result.json", {"best_fitness": best_fitness, "selection": selection,
                                         "hall_of_fame": hof_entries, "generations": cfg.generations,
                                         "task": _task_description(cfg)})
        generation_best = [T.load_tree(p, sensors) for p in _generation_files(out / "generations")]
    return Run(out, cfg, engine.logbook, best_tree, best_fitness, generation_best,
               [(T.from_flat(flat), fit) for flat, fit in hof], selection)


def _validation_seeds(cfg: EvolveConfig) -> list[int]:
    from .world import training_seed

    return [training_seed(cfg.seed, VALIDATION_GENERATION, k) for k in range(cfg.validation_maps)]


def _choose_one(engine: Engine, hof: list) -> tuple:
    """One objective: the last generation's best, or (validate) the best of it and the hall of fame on the
    validation maps."""
    cfg = engine.cfg
    best, best_fitness = engine.best_of_generation()
    selection = {"method": cfg.select_final}
    if cfg.select_final == "validate":
        candidates = [best] + [flat for flat, _ in hof]
        seeds = _validation_seeds(cfg)
        scores = engine.means(candidates, seeds)["fitness"]  # one objective is always the fitness
        i = int(np.argmax(scores))
        best, best_fitness = candidates[i], float(scores[i])
        selection.update({"validation_map_seeds": seeds, "validation_scores": [float(s) for s in scores],
                          "chosen": "last generation's best" if i == 0 else f"hall of fame #{i}"})
    return best, best_fitness, selection


def _choose_from_front(engine: Engine) -> tuple:
    """Several objectives: the last population's non-dominated trees (distinct), their metrics on the last
    generation's map(s) and, with validate, on the validation maps; the final rule picks one."""
    from .objectives import choose

    cfg, names = engine.cfg, engine.objectives
    flats, seen = [], set()
    for ind in engine.front():
        _, d, key = engine.decoding(ind)
        if key not in seen:
            seen.add(key)
            flats.append(d.flat)
    w0 = engine.population[0].fitness.weights[0]
    train = engine.means(flats, engine.map_seeds(engine.generation))  # what they scored there (CRN: the same)
    order = np.argsort(-train[names[0]] * w0, kind="stable")  # best first objective first
    flats = [flats[i] for i in order]
    front = {"train": {n: train[n][order] for n in ("fitness", *names) if n in train}}
    selection = {"method": cfg.select_final, "objectives": list(names), "rule": cfg.final_rule}
    judged = front["train"]
    if cfg.select_final == "validate":
        seeds = _validation_seeds(cfg)
        valid = engine.means(flats, seeds)
        front["validation"] = judged = {n: valid[n] for n in front["train"]}
        selection["validation_map_seeds"] = seeds
    i = choose(np.column_stack([judged[n] for n in names]), names, cfg.final_rule)
    front["flats"], front["chosen"] = flats, i
    selection["chosen"] = f"pareto/front_{i + 1:02d}.bt"
    selection["chosen_values"] = {n: float(judged[n][i]) for n in judged}
    return flats[i], float(judged["fitness"][i]), selection, front


def _named_values(names, values) -> str:
    """A tree file header's values, each after its name, each a plain float's repr (the exact value; a numpy
    scalar's repr would read np.float64(...))."""
    return ", ".join(f"{n} {float(v)!r}" for n, v in zip(names, values))


def _write_front(engine: Engine, out: Path, front: dict, selection: dict) -> None:
    """pareto/: the front's trees, pareto.csv (their metrics, training and validation), fronts.csv (every
    generation's front) and front.png."""
    from .fileio import save_figure
    from .plots import front_figure

    names, folder = engine.objectives, out / "pareto"
    rows = []
    for i, flat in enumerate(front["flats"]):
        name = f"front_{i + 1:02d}.bt"
        T.save_tree(T.from_flat(flat), folder / name, engine.mapper.sensors,
                    header=f"front #{i + 1} of {len(front['flats'])}: " + "; ".join(
                        f"{_named_values(part, [part[n][i] for n in part])} on {where}" for part, where in
                        ((front["train"], "the last generation's training map" + "s" * (engine.cfg.maps_per_generation > 1)),
                         (front.get("validation"), "the validation maps")) if part is not None))
        row = {"file": name, "chosen": int(i == front["chosen"])}
        for part in ("train", "validation"):
            for n, v in front.get(part, {}).items():
                row[f"{part}_{n}"] = float(v[i])
        rows.append(row)
    write_text(folder / "pareto.csv", _csv_text(list(rows[0]), rows))
    fields = ["generation", *names]
    write_text(folder / "fronts.csv", _csv_text(fields, [dict(zip(fields, r)) for r in engine.fronts]))
    def values(part):
        return None if part not in front else np.column_stack([front[part][n] for n in names])

    cfg = engine.cfg
    per = "map" if cfg.maps_per_generation == 1 else f"{cfg.maps_per_generation} maps"
    save_figure(front_figure(engine.fronts, names, values("train"), front["chosen"], values("validation"),
                             train_maps=f"its generation's training {per}",
                             validation_maps=f"the {cfg.validation_maps} validation maps"),
                folder / "front.png", dpi=110)


def _task_description(cfg: EvolveConfig) -> dict:
    """What the run optimised, in words and settings (result.json)."""
    from .objectives import parse_objectives

    task = _task(cfg)
    fitness = task.description + (f"; minus {cfg.collision_penalty:g} per collision" if cfg.collision_penalty else "")
    return {"name": task.name, "fitness": fitness, "collision_penalty": cfg.collision_penalty,
            "objectives": list(parse_objectives(cfg.objectives))}


class _DeferredInterrupt:
    """Ctrl-C during a run takes effect between generations: a KeyboardInterrupt inside the numba kernel
    would surface as a SystemError, and the checkpoint must hold a whole generation. Only the main thread
    can own the SIGINT handler; elsewhere Ctrl-C keeps Python's default."""

    requested = False

    def __enter__(self):
        self.previous = None
        if threading.current_thread() is threading.main_thread():
            self.previous = signal.signal(signal.SIGINT, self._handle)
        return self

    def _handle(self, signum, frame):
        self.requested = True

    def __exit__(self, *exc):
        if self.previous is not None:
            signal.signal(signal.SIGINT, self.previous)
        return False


def _show_progress() -> bool:
    """The library's default: a progress bar where someone watches (a terminal or a notebook on stderr)."""
    import random

    # rich draws from the global random stream when first imported (rich.style's id counter); a library call
    # leaves its caller's stream as it found it
    state = random.getstate()
    from rich.console import Console

    random.setstate(state)

    console = Console(stderr=True)
    return console.is_terminal or console.is_jupyter


class _Progress:
    """A rich progress bar over generations (generation, best and mean fitness, time left) on stderr; or
    nothing. Before generation 0 it says what the wait is: building the population and, on a machine whose
    numba cache lacks the kernels, compiling them (once: later runs load them in a fraction of a second)."""

    def __init__(self, cfg: EvolveConfig, enabled: bool, done: int):
        self.enabled, self.cfg, self.done = enabled, cfg, done
        self.progress = None

    def __enter__(self):
        if self.enabled:
            from rich.console import Console
            from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeRemainingColumn

            from .simulation import kernels_cached

            self.compiling = not kernels_cached(self.cfg.task, perturb=self.cfg.randomize)
            # numba compiles on one core: the time depends on one being free (30-45 s here at load 3-4)
            waiting = ("compiling the simulator (first run only; 15-25 s with a core free)" if self.compiling
                       else "starting" if self.done else f"building generation 0 ({self.cfg.population} individuals)")
            self.started = time.perf_counter()
            # redrawn 4 times a second, not rich's 10: each redraw costs the run ~2 ms of its one Python thread
            # (0.1 s of a 4 s run at 10), and the generations it shows pass faster than a reader reads them
            self.progress = Progress(TextColumn("generation"), MofNCompleteColumn(), BarColumn(),
                                     TextColumn("{task.fields[stats]}"), TimeRemainingColumn(), transient=False,
                                     console=Console(stderr=True), refresh_per_second=4)
            self.progress.__enter__()
            if self.compiling:  # a line of its own too, for logs where the bar shows only its last state
                self.progress.console.print(f"{waiting} ...")
            self.task = self.progress.add_task("evolve", total=self.cfg.generations, completed=self.done,
                                               stats=waiting)
        return self

    def advance(self, row: dict):
        if self.progress is not None:
            if self.compiling:
                self.compiling = False
                self.progress.console.print(f"compiled the simulator in {time.perf_counter() - self.started:.1f} s "
                                            "(kept in numba's cache for later runs)")
            self.progress.update(self.task, advance=1,
                                 stats=f"best {row['max']:8.3f}  mean {row['mean']:8.3f}")

    def __exit__(self, *exc):
        if self.progress is not None:
            self.progress.__exit__(*exc)
        return False
