"""Runs: `evolve`, which steps an algorithm and writes its run folder, the folder's files (config.toml,
checkpoint.json, logbook.csv, timing.csv, result.json, generations/, hall_of_fame/), resuming and continuing
a run from its checkpoint, and `Run`, a finished run read back.

A checkpoint is versioned JSON (no pickle): the population's genotypes (packed bits) and fitnesses, the hall
of fame, the logbook, the run stream's state and, for NSGA-II, the crowding distances and the fronts; its
config digest ties it to config.toml. `restore` checks every field before anything is changed, so a refused
resume leaves the run folder as it was.
"""

from __future__ import annotations

import csv
import dataclasses
import io
import json
import math
import signal
import threading
import time
from dataclasses import dataclass
from pathlib import Path

from .. import trees
from ..errors import GebtError
from ..fileio import Writer, write_json, write_text
from ..progress import Progress, show_progress
from .algorithms import LOGBOOK_FIELDS, Engine, GenerationRecord
from .config import EvolveConfig, make_mapper, task_duration
from .operators import Evaluator, kernel_evaluator, make_individual, pack_bits, unpack_bits
from .selection import choose_from_front, choose_one, named_values, write_front

CHECKPOINT_FORMAT = "gebt-checkpoint"
CHECKPOINT_VERSION = 1
TIMING_FIELDS = ["generation", "seconds", "kernel_seconds"]


# --- checkpoints -----------------------------------------------------------------------------------------

def _values(engine: Engine, ind):
    """A fitness as the checkpoint holds it: a number for one objective (as 0.1), else a list."""
    return list(ind.fitness.values) if engine.multi else ind.fitness.values[0]


def checkpoint_data(engine: Engine) -> dict:
    """The run's state after its last whole generation, as checkpoint.json holds it."""
    state = engine.random_state
    data = {
        "format": CHECKPOINT_FORMAT, "version": CHECKPOINT_VERSION, "config_digest": engine.cfg.digest(),
        "generation": engine.generation,
        "population": [pack_bits(ind) for ind in engine.population],
        "fitness": [_values(engine, ind) for ind in engine.population],
        "hall_of_fame": [{"genotype": pack_bits(ind), "fitness": _values(engine, ind)} for ind in engine.hof],
        "logbook": engine.logbook,
        "random_state": [state[0], list(state[1]), state[2]],
    }
    if engine.multi:  # what selTournamentDCD reads next; inf (a front's end) as null: JSON has no infinity
        data["crowding"] = [None if math.isinf(d) else d
                            for d in (ind.fitness.crowding_dist for ind in engine.population)]
        data["fronts"] = engine.fronts
    return data


def restore(engine: Engine, data: dict, source: str) -> None:
    """Set `engine` to the state checkpoint `data` holds, each field checked first (GebtError, naming
    `source`, for a foreign or corrupt checkpoint)."""
    cfg, k, multi = engine.cfg, len(engine.objectives), engine.multi

    def bad(reason: str):
        raise GebtError(f"{source}: {reason}; the run folder was left as it was")

    def values(x) -> tuple:
        v = tuple(float(y) for y in x) if multi else (float(x),)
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
        fronts = [[int(r[0]), *values(r[1:])] for r in data["fronts"]] if multi else []
        crowding = [math.inf if d is None else float(d) for d in data["crowding"]] if multi else []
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
    if any(list(row) != engine.log_fields or not all(isinstance(v, (int, float)) and math.isfinite(v)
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
    engine.population = []
    for g, f in zip(genomes, fitness):
        ind = make_individual(g, engine.individual)
        ind.fitness.values = f
        engine.population.append(ind)
    if multi and (len(crowding) != len(genomes) or any(math.isnan(d) or d < 0 for d in crowding)):
        bad("corrupt checkpoint (crowding distances do not match the population)")
    for ind, d in zip(engine.population, crowding):
        ind.fitness.crowding_dist = d
    engine.hof.clear()
    for g, f in reversed(hof):  # inserting worst first rebuilds the same order, ties included
        ind = make_individual(g, engine.individual)
        ind.fitness.values = f
        engine.hof.insert(ind)
    engine.logbook = logbook
    engine.fronts = fronts
    engine.generation = generation
    engine.random_state = random_state


# --- runs ------------------------------------------------------------------------------------------------

@dataclass
class Run:
    """A finished (or loaded) evolution: what `gebt.evolve` returns and `Run.load` reads back."""

    dir: Path | None
    config: EvolveConfig
    logbook: list[dict]
    best: trees.Node
    best_fitness: float
    generation_best: list[trees.Node]
    hall_of_fame: list[tuple[trees.Node, float]]
    selection: dict

    def __repr__(self) -> str:
        where = f"{self.dir}" if self.dir is not None else "not written"
        return (f"Run({where}: {len(self.logbook)} generations, best fitness {self.best_fitness:.3f} "
                f"({self.selection.get('method')}), best tree of {len(list(trees.walk(self.best)))} nodes, "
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
            trees.load_tree(directory / "best.bt", sensors), float(result["best_fitness"]),
            [trees.load_tree(p, sensors) for p in _generation_files(directory / "generations")],
            [(trees.load_tree(directory / "hall_of_fame" / e["file"], sensors), e["fitness"])
             for e in result["hall_of_fame"]],
            result["selection"],
        )


def _generation_files(folder: Path) -> list[Path]:
    """generations/gen_N.bt in generation order (by number: gen_10000 comes after gen_9999)."""
    return sorted(folder.glob("gen_*.bt"), key=lambda p: int(p.stem.split("_")[1]))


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


def csv_text(fields: list[str], rows: list[dict]) -> str:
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
    from ..fileio import read_text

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
    (`gebt.sim.distributed.DaskBatch`: over a Dask cluster)."""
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
        cfg = dataclasses.replace(config, **options) if config else EvolveConfig(**task_duration(options))
        cfg = cfg.validate()
        checkpoint = None
    from ..sim.simulation import Threads

    Threads(threads)  # refuse an impossible thread count before any work
    _check_memory(cfg)
    mapper = make_mapper(cfg)
    if cfg.init == "baseline" and checkpoint is None:
        try:
            mapper.encode(trees.load_tree("baseline", mapper.sensors))
        except GebtError as e:
            raise GebtError(f"--init baseline: the baseline tree does not fit this genome layout ({e})") from None
    if out is not None and not resume:
        cfg = _prepare_fresh(cfg, out)
    engine = Engine(cfg, mapper, evaluate or kernel_evaluator(cfg, threads, run_batch))
    timing: list[dict] = []
    if checkpoint is not None:
        restore(engine, checkpoint, str(out / "checkpoint.json"))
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
            data = checkpoint_data(engine)
            data["timing"] = timing
            writer.flush()
            write_json(out / "checkpoint.json", data)
            write_text(out / "logbook.csv", csv_text(engine.log_fields, engine.logbook))

    def record(rec: GenerationRecord):
        timing.append({"generation": rec.row["generation"], "seconds": rec.seconds,
                       "kernel_seconds": rec.kernel_seconds})
        if out is not None:
            writer.write_text(out / "generations" / f"gen_{rec.row['generation']:04d}.bt", trees.tree_file_text(
                trees.from_flat(rec.best), mapper.sensors, header=f"best of generation {rec.row['generation']}: "
                f"fitness {float(rec.best_fitness)!r} on map {rec.row['map_seed']}"))
        bar.advance(rec.row)
        if (rec.row["generation"] + 1) % cfg.checkpoint_every == 0:
            save_checkpoint()

    def on_generation(rec: GenerationRecord):
        record(rec)
        # Ctrl-C takes effect here, between whole generations (and not after the last: the run finishes)
        if interrupt.requested and engine.generation < cfg.generations - 1:
            raise KeyboardInterrupt

    bar = _GenerationBar(cfg, enabled=show_progress() if progress is None else progress,
                         done=engine.generation + 1)
    with writer:
        try:
            with bar, DeferredInterrupt() as interrupt:
                engine.run(cfg.generations, on_generation)
        except KeyboardInterrupt:
            save_checkpoint()
            raise
        run = _finish(engine, out, timing, threads, writer)
        save_checkpoint()
    return run


def _finish(engine: Engine, out: Path | None, timing: list[dict], threads: int | None, writer: Writer) -> Run:
    cfg, mapper = engine.cfg, engine.mapper
    hof = [(engine.decoding(ind)[1].flat, _values(engine, ind)) for ind in engine.hof]
    if engine.multi:
        best, best_fitness, selection, front = choose_from_front(engine)
    else:
        best, best_fitness, selection = choose_one(engine, hof)
    best_tree = trees.from_flat(best)
    generation_best = []
    if out is not None:
        sensors = mapper.sensors
        chosen = selection.get("chosen_values", {"fitness": best_fitness})
        judged = " on the validation maps" if selection["method"] == "validate" else ""
        trees.save_tree(best_tree, out / "best.bt", sensors,
                    header=f"gebt evolve, seed {cfg.seed}: best tree ({selection['method']}), "
                    f"{named_values(chosen.keys(), chosen.values())}{judged}")
        hof_entries = []
        for rank, (flat, fit) in enumerate(hof, 1):
            name = f"rank_{rank:02d}.bt"
            values = fit if engine.multi else [fit]
            writer.write_text(out / "hall_of_fame" / name, trees.tree_file_text(
                trees.from_flat(flat), sensors,
                f"hall of fame #{rank}: {named_values(engine.objectives, values)} on its generation's map"))
            hof_entries.append({"file": name, "fitness": fit})
        writer.write_text(out / "logbook.csv", csv_text(engine.log_fields, engine.logbook))
        writer.write_text(out / "timing.csv", csv_text(TIMING_FIELDS, timing))
        from ..views.plots import fitness_figure, tree_figure

        if engine.multi:
            write_front(engine, out, front, selection)
        writer.save_figure(fitness_figure(engine.logbook, title=f"{out.name}: seed {cfg.seed}"), out / "fitness.png",
                           dpi=110)
        writer.save_figure(tree_figure(best_tree, sensors, title=f"best tree, fitness {best_fitness:.2f}"),
                           out / "best.png", dpi=110)
        writer.flush()
        # written last: a run folder with result.json is a finished run (`run_status`)
        write_json(out / "result.json", {"best_fitness": best_fitness, "selection": selection,
                                         "hall_of_fame": hof_entries, "generations": cfg.generations,
                                         "task": _task_description(cfg)})
        generation_best = [trees.load_tree(p, sensors) for p in _generation_files(out / "generations")]
    return Run(out, cfg, engine.logbook, best_tree, best_fitness, generation_best,
               [(trees.from_flat(flat), fit) for flat, fit in hof], selection)


def _task_description(cfg: EvolveConfig) -> dict:
    """What the run optimised, in words and settings (result.json)."""
    from ..objectives import parse_objectives

    from ..tasks import get_task

    task = get_task(cfg.task)
    fitness = task.description + (f"; minus {cfg.collision_penalty:g} per collision" if cfg.collision_penalty else "")
    return {"name": task.name, "fitness": fitness, "collision_penalty": cfg.collision_penalty,
            "objectives": list(parse_objectives(cfg.objectives, task))}


class DeferredInterrupt:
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




class _GenerationBar:
    """The bar over generations (generation, best and mean fitness, time left) on stderr; or nothing. Before
    generation 0 it says what the wait is: building the population and, on a machine whose numba cache lacks
    the kernels, compiling them (once: later runs load them in a fraction of a second)."""

    def __init__(self, cfg: EvolveConfig, enabled: bool, done: int):
        # redrawn 4 times a second, not rich's 10: each redraw costs the run ~2 ms of its one Python thread
        # (0.1 s of a 4 s run at 10), and the generations it shows pass faster than a reader reads them
        self.bar = Progress(enabled, ("generation", "count", "bar", "{task.fields[stats]}", "remaining"),
                            refresh_per_second=4)
        self.cfg, self.done, self.compiling = cfg, done, False

    def __enter__(self):
        if self.bar.enabled:
            from ..sim.simulation import kernels_cached

            self.compiling = not kernels_cached(self.cfg.task, perturb=self.cfg.randomize)
            # numba compiles on one core: the time depends on one being free (30-45 s here at load 3-4)
            waiting = ("compiling the simulator (first run only; 15-25 s with a core free)" if self.compiling
                       else "starting" if self.done else f"building generation 0 ({self.cfg.population} individuals)")
            self.started = time.perf_counter()
            self.bar.__enter__()
            if self.compiling:  # a line of its own too, for logs where the bar shows only its last state
                self.bar.print(f"{waiting} ...")
            self.task = self.bar.add("evolve", total=self.cfg.generations, completed=self.done, stats=waiting)
        return self

    def advance(self, row: dict):
        if self.bar.shown:
            if self.compiling:
                self.compiling = False
                self.bar.print(f"compiled the simulator in {time.perf_counter() - self.started:.1f} s "
                               "(kept in numba's cache for later runs)")
            self.bar.advance(self.task, stats=f"best {row['max']:8.3f}  mean {row['mean']:8.3f}")

    def __exit__(self, *exc):
        return self.bar.__exit__(*exc)
