"""Evolution: the thesis's grammatical-evolution loop on DEAP (SPEC 8), with run folders you can resume.

One generation, read whole in `Engine.step`:
    select (tournament, with replacement) -> vary (DEAP's varAnd: one-point crossover of consecutive pairs,
    flip-bit mutation) -> [optional: undo variation that made a degenerate tree] -> [optional: elites] ->
    decode every genotype -> fly every distinct tree on this generation's training map(s) in one kernel call
    -> fitness = mean over the maps -> statistics, hall of fame, best tree of the generation.

The generation count includes the initial population: `generations=100` evaluates generations 0..99, so a
100 x 100 run flies 10,000 episodes, as the thesis's. Every random draw comes from the run seed: the initial
population from a numpy Generator, DEAP's operators from Python's `random` module (DEAP's own source of
randomness; each run points DEAP at its own `random.Random` while it varies, since other threads, such as
Dask's, draw from the shared one at any time), whose state every checkpoint stores, so a resumed run ends
bit-identical to an unbroken one.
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
from contextlib import contextmanager
from dataclasses import dataclass, field
from pathlib import Path
from typing import Callable

import numpy as np
import tomli_w
from deap import algorithms, base, creator, tools
from deap.tools import crossover as _deap_crossover
from deap.tools import selection as _deap_selection

from . import trees as T
from .errors import GebtError
from .fileio import write_json, write_text
from .grammar import DEFAULT_GRAMMAR, Grammar, Mapper

CHECKPOINT_FORMAT = "gebt-checkpoint"
CHECKPOINT_VERSION = 1
TIMING_FIELDS = ["generation", "seconds", "kernel_seconds"]
LOGBOOK_FIELDS = ["generation", "map_seed", "min", "mean", "max", "std", "best_size", "mean_size",
                  "distinct_genotypes", "distinct_trees", "mean_codons"]
VALIDATION_GENERATION = 2 ** 20 - 1  # validation maps: a training-seed generation no run reaches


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
        from .simulation import check_settings

        check_settings(self.task, self.duration, self.dt, self.sensor_noise, self.seed)
        return self

    # -- TOML ---------------------------------------------------------------------------------------------

    def to_toml(self) -> str:
        return tomli_w.dumps({"evolve": dataclasses.asdict(self)})

    @classmethod
    def from_mapping(cls, values: dict, source: str) -> "EvolveConfig":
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
        return cls(**out)

    @classmethod
    def from_toml(cls, path: str | Path) -> "EvolveConfig":
        import tomllib

        from .fileio import read_text

        path = Path(path)
        try:
            data = tomllib.loads(read_text(path, "config file"))
        except tomllib.TOMLDecodeError as e:
            raise GebtError(f"{path}: not valid TOML ({e})") from None
        if isinstance(data.get("evolve"), dict):
            others = sorted(set(data) - {"evolve"})
            if others:
                raise GebtError(f"{path}: only an [evolve] table is read; '{others[0]}' is not an evolve setting")
            data = data["evolve"]
        cfg = cls.from_mapping(data, str(path))
        if cfg.grammar and not Path(cfg.grammar).is_absolute():  # relative to the config file, as written
            cfg = dataclasses.replace(cfg, grammar=str(path.parent / cfg.grammar))
        return cfg

    def digest(self) -> str:
        """What a checkpoint must match: every setting, the grammar by its text (a copied file is the same)."""
        fields = dataclasses.asdict(self)
        if self.grammar:
            fields["grammar"] = hashlib.sha256(Path(self.grammar).read_bytes()).hexdigest()
        return hashlib.sha256(tomli_w.dumps(fields).encode()).hexdigest()[:16]


# --- DEAP set-up -----------------------------------------------------------------------------------------

def clone(ind):
    """A copy of an individual and its fitness (and its cached decoding)."""
    out = creator.GebtIndividual(ind)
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


def mut_flip_bits(individual, indpb: float, rng=random):
    """Flip each bit independently with probability `indpb`: the distribution of DEAP's `mutFlipBit`, drawn
    as geometric gaps between flipped bits (about 5 draws for 2,000 bits at 0.002, not 2,000), from the same
    `random` stream. DEAP's version was a third of a thesis run's time outside the kernel."""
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


def make_toolbox(cfg: EvolveConfig, rng=random) -> base.Toolbox:
    """The DEAP operators of SPEC 8, registered under DEAP's usual names (mutation draws from `rng`)."""
    tb = base.Toolbox()
    tb.register("clone", clone)
    tb.register("mate", tools.cxOnePoint)  # cut uniform in 1..L-1
    tb.register("mutate", mut_flip_bits, indpb=cfg.bit_flip_prob, rng=rng)
    tb.register("select", tools.selTournament, tournsize=cfg.tournament)
    return tb


def _individual(bits):
    return creator.GebtIndividual(np.asarray(bits, dtype=np.uint8).tobytes())


def pack_bits(bits) -> str:
    return np.packbits(np.asarray(bits, dtype=np.uint8)).tobytes().hex()


def unpack_bits(text: str, n: int) -> list:
    return np.unpackbits(np.frombuffer(bytes.fromhex(text), dtype=np.uint8))[:n].tolist()


def flat_key(flat: T.FlatTree) -> bytes:
    return b"".join(np.ascontiguousarray(x).tobytes() for x in flat)


def degenerate(flat: T.FlatTree) -> bool:
    """A tree that cannot react to anything: no condition (thesis V-B's 'very poor BT structures')."""
    return not np.any((flat.kind == T.LESS) | (flat.kind == T.GREATER))


@contextmanager
def _deap_draws(rng: random.Random):
    """Point DEAP's operators (which call the `random` module they import) at `rng` for a `with` block."""
    modules = (algorithms, _deap_selection, _deap_crossover)
    saved = [m.random for m in modules]
    for m in modules:
        m.random = rng
    try:
        yield
    finally:
        for m, r in zip(modules, saved):
            m.random = r


Evaluator = Callable[[list, list], np.ndarray]  # (flat trees, map seeds) -> fitness (n_trees, n_maps)


def kernel_evaluator(cfg: EvolveConfig, threads: int | None = None, run_batch=None) -> Evaluator:
    """Fly trees on maps with the batched kernel: the evaluation every generation uses (`run_batch`: where
    the kernel's episodes fly, as `simulate` takes it)."""
    from .simulation import simulate

    def evaluate(flats, map_seeds):
        result = simulate(flats, list(map_seeds), task=cfg.task, duration=cfg.duration, dt=cfg.dt,
                          sensor_noise=cfg.sensor_noise, noise_seed=cfg.seed, threads=threads,
                          run_batch=run_batch)
        return np.asarray(result.fitness, dtype=np.float64)

    return evaluate


# --- the engine ------------------------------------------------------------------------------------------

@dataclass
class GenerationRecord:
    row: dict  # the logbook row
    best: T.FlatTree  # best tree of the generation
    best_fitness: float
    seconds: float
    kernel_seconds: float


@dataclass
class Engine:
    """The state of a run between generations; `step` makes the next generation."""

    cfg: EvolveConfig
    mapper: Mapper
    evaluate: Evaluator
    population: list = field(default_factory=list)
    generation: int = -1  # the last evaluated generation
    hof: tools.HallOfFame = None
    logbook: list = field(default_factory=list)
    random_state: tuple = None  # the state of `rng` after the last whole generation
    rng: random.Random = field(default_factory=random.Random, repr=False)  # every DEAP draw of this run

    def __post_init__(self):
        self.toolbox = make_toolbox(self.cfg, self.rng)
        if self.hof is None:
            # distinct trees, not genotypes: many genotypes decode to one tree, and it flies the same
            self.hof = tools.HallOfFame(self.cfg.hall_of_fame,
                                        similar=lambda a, b: self.decoding(a)[2] == self.decoding(b)[2])

    def map_seeds(self, generation: int) -> list[int]:
        from .world import training_seed

        return [training_seed(self.cfg.seed, generation, k) for k in range(self.cfg.maps_per_generation)]

    def initial_population(self) -> list:
        cfg = self.cfg
        rng = np.random.default_rng([cfg.seed, 0])
        if cfg.init == "random":
            return [_individual(rng.integers(0, 2, cfg.genome_bits)) for _ in range(cfg.population)]
        baseline = T.load_tree("baseline")
        pop, seen = [], set()
        while len(pop) < cfg.population:
            bits = self.mapper.encode(baseline, seed=int(rng.integers(2 ** 63)))
            key = bits.tobytes()
            if key not in seen:  # distinct genotypes, one tree
                seen.add(key)
                pop.append(_individual(bits))
        return pop

    def start(self) -> GenerationRecord:
        self.rng.seed(self.cfg.seed)
        return self._evaluate_generation(self.initial_population(), 0, time.perf_counter())

    def step(self) -> GenerationRecord:
        t0 = time.perf_counter()
        cfg, tb = self.cfg, self.toolbox
        n_elite = cfg.elitism
        elites = [tb.clone(ind) for ind in tools.selBest(self.population, n_elite)] if n_elite else []
        with _deap_draws(self.rng):
            parents = tb.select(self.population, len(self.population) - n_elite)
            offspring = algorithms.varAnd(parents, tb, cfg.crossover_prob, cfg.mutation_prob)
        if cfg.reject_degenerate:
            for i, child in enumerate(offspring):
                if degenerate(self.decoding(child)[1].flat):
                    offspring[i] = tb.clone(parents[i])
        return self._evaluate_generation(elites + offspring, self.generation + 1, t0)

    def decoding(self, ind) -> tuple:
        """(genome bytes, Decoded, tree key) of an individual, kept on it while its bits stay the same: most
        individuals of a generation are unchanged copies, and comparing 2,000 bytes is cheaper than decoding."""
        genome = bytes(ind)
        cached = getattr(ind, "decoded", None)
        if cached is None or cached[0] != genome:
            d = self.mapper.decode(np.frombuffer(genome, dtype=np.uint8))
            ind.decoded = cached = (genome, d, flat_key(d.flat))
        return cached

    def _evaluate_generation(self, population: list, generation: int, t0: float) -> GenerationRecord:
        genomes, decoded, keys = zip(*(self.decoding(ind) for ind in population))
        unique: dict[bytes, int] = {}
        for key in keys:
            unique.setdefault(key, len(unique))
        flats = [None] * len(unique)
        for d, key in zip(decoded, keys):
            flats[unique[key]] = d.flat
        seeds = self.map_seeds(generation)
        t_kernel = time.perf_counter()
        fitness_unique = self.evaluate(flats, seeds).mean(axis=1)  # identical trees fly identically (CRN)
        kernel_seconds = time.perf_counter() - t_kernel
        fitness = [float(fitness_unique[unique[k]]) for k in keys]
        for ind, f in zip(population, fitness):
            ind.fitness.values = (f,)
        sizes = np.array([d.flat.n_nodes for d in decoded])
        f = np.array(fitness)
        best = int(np.argmax(f))
        row = {
            "generation": generation, "map_seed": seeds[0], "min": float(f.min()), "mean": float(f.mean()),
            "max": float(f.max()), "std": float(f.std()), "best_size": int(sizes[best]),
            "mean_size": float(sizes.mean()),
            "distinct_genotypes": len(set(genomes)),
            "distinct_trees": len(unique), "mean_codons": float(np.mean([d.codons_used for d in decoded])),
        }
        # commit the generation in one place, so an interrupt leaves the last whole generation to checkpoint
        self.population, self.generation = population, generation
        self.hof.update(population)
        self.logbook.append(row)
        self.random_state = self.rng.getstate()
        return GenerationRecord(row, decoded[best].flat, float(f[best]), time.perf_counter() - t0, kernel_seconds)

    def best_of_generation(self) -> tuple[T.FlatTree, float]:
        f = [ind.fitness.values[0] for ind in self.population]
        i = int(np.argmax(f))
        return self.decoding(self.population[i])[1].flat, f[i]

    # -- checkpoints --------------------------------------------------------------------------------------

    def checkpoint(self) -> dict:
        state = self.random_state
        return {
            "format": CHECKPOINT_FORMAT, "version": CHECKPOINT_VERSION, "config_digest": self.cfg.digest(),
            "generation": self.generation,
            "population": [pack_bits(ind) for ind in self.population],
            "fitness": [ind.fitness.values[0] for ind in self.population],
            "hall_of_fame": [{"genotype": pack_bits(ind), "fitness": ind.fitness.values[0]} for ind in self.hof],
            "logbook": self.logbook,
            "random_state": [state[0], list(state[1]), state[2]],
        }

    def restore(self, data: dict, source: str) -> None:
        cfg = self.cfg

        def bad(reason: str):
            raise GebtError(f"{source}: {reason}; the run folder was left as it was")

        if not isinstance(data, dict) or data.get("format") != CHECKPOINT_FORMAT:
            bad("not a gebt checkpoint")
        if data.get("version") != CHECKPOINT_VERSION:
            bad(f"checkpoint version {data.get('version')!r}, this gebt reads {CHECKPOINT_VERSION}")
        if data.get("config_digest") != cfg.digest():
            bad("the checkpoint belongs to another configuration than config.toml (foreign checkpoint)")
        try:
            generation = int(data["generation"])
            genomes = [unpack_bits(g, cfg.genome_bits) for g in data["population"]]
            fitness = [float(x) for x in data["fitness"]]
            hof = [(unpack_bits(e["genotype"], cfg.genome_bits), float(e["fitness"])) for e in data["hall_of_fame"]]
            logbook = [dict(row) for row in data["logbook"]]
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
        if any(list(row) != LOGBOOK_FIELDS or not all(isinstance(v, (int, float)) and math.isfinite(v)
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
        if not all(math.isfinite(f) for f in fitness) or not all(math.isfinite(f) for _, f in hof):
            bad("corrupt checkpoint (a fitness is not a finite number)")
        self.population = []
        for g, f in zip(genomes, fitness):
            ind = _individual(g)
            ind.fitness.values = (f,)
            self.population.append(ind)
        self.hof.clear()
        for g, f in reversed(hof):  # inserting worst first rebuilds the same order, ties included
            ind = _individual(g)
            ind.fitness.values = (f,)
            self.hof.insert(ind)
        self.logbook = logbook
        self.generation = generation
        self.random_state = random_state
        self.rng.setstate(random_state)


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

    @property
    def max_fitness(self) -> list[float]:
        return [row["max"] for row in self.logbook]

    @classmethod
    def load(cls, directory: str | Path) -> "Run":
        directory = Path(directory)
        cfg = EvolveConfig.from_toml(directory / "config.toml")
        sensors = _task(cfg).sensors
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


def _task(cfg: EvolveConfig):
    from .tasks import get_task

    return get_task(cfg.task)


def make_mapper(cfg: EvolveConfig) -> Mapper:
    grammar = Grammar.load(cfg.grammar) if cfg.grammar else DEFAULT_GRAMMAR
    return Mapper(grammar, _task(cfg).sensors, cfg.genome_bits, cfg.codon_bits, cfg.max_wraps, cfg.max_nodes)


LOGBOOK_INTS = {"generation", "map_seed", "best_size", "distinct_genotypes", "distinct_trees"}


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
                for key in LOGBOOK_FIELDS:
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
        raise GebtError(f"{out}: exists and is not empty; pick another -o, or continue it with --resume {out}")
    out.mkdir(parents=True, exist_ok=True)
    if cfg.grammar:
        write_text(out / "grammar.txt", Path(cfg.grammar).read_text(encoding="utf-8"))
        write_text(out / "config.toml", dataclasses.replace(cfg, grammar="grammar.txt").to_toml())
        return dataclasses.replace(cfg, grammar=str(out / "grammar.txt"))
    write_text(out / "config.toml", cfg.to_toml())
    return cfg


def _load_resume(out: Path) -> tuple[EvolveConfig, dict]:
    if not (out / "config.toml").is_file():
        raise GebtError(f"{out}: not a gebt run folder (no config.toml)")
    cfg = EvolveConfig.from_toml(out / "config.toml").validate()
    from .fileio import read_text

    path = out / "checkpoint.json"
    if not path.exists():
        return cfg, None  # stopped before its first checkpoint: everything follows from config.toml, so start again
    try:
        data = json.loads(read_text(path, "checkpoint"))
    except json.JSONDecodeError as e:
        raise GebtError(f"{path}: corrupt checkpoint ({e}); the run folder was left as it was")
    return cfg, data


def evolve(config: EvolveConfig | None = None, out: str | Path | None = None, *, resume: bool = False,
           threads: int | None = None, progress: bool = False, evaluate: Evaluator | None = None,
           run_batch=None, **options) -> Run:
    """Run grammatical evolution (SPEC 8) and return the Run.

    `config` (or keyword `options` overriding EvolveConfig's defaults) says what to run; `out` is the run
    folder (None: nothing is written, no checkpoints); `resume=True` continues the run in `out` from its last
    checkpoint; `evaluate(flat_trees, map_seeds) -> fitness[n_trees, n_maps]` replaces the simulator (for
    other tasks or tests); `run_batch` flies each generation's episodes elsewhere, as `simulate` takes it
    (`gebt.distributed.DaskBatch`: over a Dask cluster)."""
    out = Path(out) if out is not None else None
    if resume:
        if out is None:
            raise GebtError("resume needs the run folder")
        if config is not None or options:
            raise GebtError("a resumed run takes its settings from its config.toml; give no other settings")
        cfg, checkpoint = _load_resume(out)
    else:
        cfg = (dataclasses.replace(config, **options) if config else EvolveConfig(**options)).validate()
        checkpoint = None
    from .simulation import Threads

    Threads(threads)  # refuse an impossible thread count before any work
    mapper = make_mapper(cfg)
    if cfg.init == "baseline" and checkpoint is None:
        try:
            mapper.encode(T.load_tree("baseline"))
        except GebtError as e:
            raise GebtError(f"--init baseline: the baseline tree does not fit this genome layout ({e})") from None
    if out is not None and not resume:
        cfg = _prepare_fresh(cfg, out)
    engine = Engine(cfg, mapper, evaluate or kernel_evaluator(cfg, threads, run_batch))
    timing: list[dict] = []
    if checkpoint is not None:
        engine.restore(checkpoint, str(out / "checkpoint.json"))
        timing = [row for row in checkpoint.get("timing", []) if row.get("generation", 1e9) <= engine.generation]

    def save_checkpoint():
        if out is not None and engine.generation >= 0:
            data = engine.checkpoint()
            data["timing"] = timing
            write_json(out / "checkpoint.json", data)
            write_text(out / "logbook.csv", _csv_text(LOGBOOK_FIELDS, engine.logbook))

    def record(rec: GenerationRecord):
        timing.append({"generation": rec.row["generation"], "seconds": rec.seconds,
                       "kernel_seconds": rec.kernel_seconds})
        if out is not None:
            T.save_tree(T.from_flat(rec.best), out / "generations" / f"gen_{rec.row['generation']:04d}.bt",
                        mapper.sensors, header=f"best of generation {rec.row['generation']}: fitness "
                        f"{rec.best_fitness!r} on map {rec.row['map_seed']}")
        bar.advance(rec.row)
        if (rec.row["generation"] + 1) % cfg.checkpoint_every == 0:
            save_checkpoint()

    bar = _Progress(cfg, enabled=progress, done=engine.generation + 1)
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
    run = _finish(engine, out, timing, threads)
    save_checkpoint()
    return run


def _finish(engine: Engine, out: Path | None, timing: list[dict], threads: int | None) -> Run:
    cfg, mapper = engine.cfg, engine.mapper
    last_best, last_fitness = engine.best_of_generation()
    hof = [(engine.decoding(ind)[1].flat, ind.fitness.values[0]) for ind in engine.hof]
    selection = {"method": cfg.select_final}
    best, best_fitness = last_best, last_fitness
    if cfg.select_final == "validate":
        candidates = [last_best] + [flat for flat, _ in hof]
        from .world import training_seed

        seeds = [training_seed(cfg.seed, VALIDATION_GENERATION, k) for k in range(cfg.validation_maps)]
        scores = engine.evaluate(candidates, seeds).mean(axis=1)
        i = int(np.argmax(scores))
        best, best_fitness = candidates[i], float(scores[i])
        selection.update({"validation_map_seeds": seeds, "validation_scores": [float(s) for s in scores],
                          "chosen": "last generation's best" if i == 0 else f"hall of fame #{i}"})
    best_tree = T.from_flat(best)
    generation_best = []
    if out is not None:
        sensors = mapper.sensors
        T.save_tree(best_tree, out / "best.bt", sensors,
                    header=f"gebt evolve, seed {cfg.seed}: best tree ({selection['method']}), fitness {best_fitness!r}")
        hof_entries = []
        for rank, (flat, fit) in enumerate(hof, 1):
            name = f"rank_{rank:02d}.bt"
            T.save_tree(T.from_flat(flat), out / "hall_of_fame" / name, sensors,
                        header=f"hall of fame #{rank}: fitness {fit!r} on its generation's map")
            hof_entries.append({"file": name, "fitness": fit})
        write_text(out / "logbook.csv", _csv_text(LOGBOOK_FIELDS, engine.logbook))
        write_text(out / "timing.csv", _csv_text(TIMING_FIELDS, timing))
        write_json(out / "result.json", {"best_fitness": best_fitness, "selection": selection,
                                         "hall_of_fame": hof_entries, "generations": cfg.generations})
        from .fileio import save_figure
        from .plots import fitness_figure, tree_figure

        save_figure(fitness_figure(engine.logbook, title=f"{out.name}: seed {cfg.seed}"), out / "fitness.png", dpi=110)
        save_figure(tree_figure(best_tree, sensors, title=f"best tree, fitness {best_fitness:.2f}"),
                    out / "best.png", dpi=110)
        generation_best = [T.load_tree(p, sensors) for p in _generation_files(out / "generations")]
    return Run(out, cfg, engine.logbook, best_tree, best_fitness, generation_best,
               [(T.from_flat(flat), fit) for flat, fit in hof], selection)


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


class _Progress:
    """A rich progress bar over generations (generation, best and mean fitness, time left); or nothing."""

    def __init__(self, cfg: EvolveConfig, enabled: bool, done: int):
        self.enabled, self.cfg, self.done = enabled, cfg, done
        self.progress = None

    def __enter__(self):
        if self.enabled:
            from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeRemainingColumn

            self.progress = Progress(TextColumn("generation"), MofNCompleteColumn(), BarColumn(),
                                     TextColumn("{task.fields[stats]}"), TimeRemainingColumn(), transient=False)
            self.progress.__enter__()
            self.task = self.progress.add_task("evolve", total=self.cfg.generations, completed=self.done,
                                               stats="")
        return self

    def advance(self, row: dict):
        if self.progress is not None:
            self.progress.update(self.task, advance=1,
                                 stats=f"best {row['max']:8.3f}  mean {row['mean']:8.3f}")

    def __exit__(self, *exc):
        if self.progress is not None:
            self.progress.__exit__(*exc)
        return False
