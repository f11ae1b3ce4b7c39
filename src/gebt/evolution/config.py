"""The configuration of an evolution: `EvolveConfig`, its checks, its TOML form and its digest.

Each setting is one field with its metadata, the one place a new setting is written: `help` (the words the
`gebt evolve` option shows), the bounds a value alone must keep (`min`, `max`, `min_open`; the checks that
depend on other settings are `validate`'s) and `choices` (a tuple, or a function returning the registry's
names when it is expensive to import). The CLI builds its evolve options from them (gebt.cli.evolve).
"""

from __future__ import annotations

import dataclasses
import hashlib
import math
from dataclasses import dataclass, field
from pathlib import Path

import tomli_w

from ..errors import GebtError
from ..grammar import DEFAULT_GRAMMAR, Grammar
from ..mapping import Mapper
from ..world import CRASH_MODEL_NAMES, DEFAULT_CRASH, RECORDED_CRASH

VALIDATION_GENERATION = 2 ** 20 - 1  # validation maps: a training-seed generation no run reaches
ADDED_SETTINGS = ("crash", "crash_threshold", "sensor_period", "objectives", "collision_penalty",
                  "final_rule", "randomize", "start", "sensors", "rssi_rule",
                  "rssi_window")  # settings newer than the first run folders
# What a run folder's config.toml that lacks a setting was run with, where that differs from today's default:
# the crash model became `stop` after run folders had been written without one, under `block`; the navigation
# task's start placement became `wall` after run folders had been written without one, under the open-floor
# start (wall-following has only that one)
RECORDED_DEFAULTS = {"crash": RECORDED_CRASH, "start": "open"}


def _tasks() -> tuple[str, ...]:
    from ..tasks import TASKS  # loads the numba kernel: only when the choices are asked for

    return tuple(TASKS)


def _start_placements() -> tuple[str, ...]:
    """Every task's start placements, a task with a choice first (its first is its default)."""
    from ..tasks import TASKS

    ordered = sorted(TASKS.values(), key=lambda t: -len(t.starts))
    return tuple(dict.fromkeys(s for t in ordered for s in t.starts))


def _sensor_sets() -> tuple[str, ...]:
    """Every registered task's sensor sets, by name (gebt.sensors.SENSOR_SETS, each task's default first)."""
    from ..sensors import SENSOR_SETS

    return tuple(SENSOR_SETS)


def _rssi_rules() -> tuple[str, ...]:
    """Every task's RSSI rules (`Task.rssi_rules`: navigation's), each task's default first."""
    from ..tasks import TASKS

    return tuple(dict.fromkeys(r for t in TASKS.values() for r in t.rssi_rules))


def _objectives_help() -> str:
    """What --objectives offers: the common objectives, then each registered task's own."""
    from ..objectives import COMMON
    from ..tasks import TASKS

    own = "".join(f"; {t.name} also {', '.join(t.objectives)}" for t in TASKS.values() if t.objectives)
    return f" Every task offers {', '.join(COMMON)}{own}."


def setting(default, help: str, **meta):
    """A field of EvolveConfig: its default, the help the CLI shows, and what `meta` adds (min, max,
    min_open, choices; `words`: how messages name it, when not its name in words; `default_help`: what the
    help says the default is, when that is not the default's value; `more_help`: a function returning what
    the help adds from a registry, read when the help is shown)."""
    return field(default=default, metadata={"help": help, **meta})


PROB = {"min": 0, "max": 1}  # (whole numbers: the CLI shows its bounds as written, 0<=x<=1)
MODEL_HELP = {
    "crash": "Crash model: stop (the first touch or true range below the threshold ends the flight), block (a "
             "blocked move stops the drone for a tick, SPEC 2), hold (no motion while the smallest reading is at "
             "most the threshold, the Swarmulator fork's rule) or predict (no motion while the next second at the "
             "drone's velocity would meet an obstacle, upstream Swarmulator's rule).",
    "crash_threshold": "Crash threshold in m from the body centre (stop: a true range below it ends the flight; "
                       "hold: a reading at or below it holds the drone).",
    "sensor_period": "Seconds between ranger readings, held in between (0: every tick; 0.1: the Multi-ranger).",
}
START_HELP = ("Navigation start placement: wall (0.3-0.5 m from a wall of the south-west room, heading along it; "
              "the default) or open (SPEC 11's open floor, >= 0.5 m from every wall, any heading; what runs and "
              "maps that name none were made with); docs/navigation.md#start-placement.")


@dataclass
class EvolveConfig:
    """Everything a run needs to be reproduced; written to the run folder as config.toml."""

    task: str = setting("wall-following", "Task to evolve for (it sets the episode length unless --duration is "
                        "given: navigation 600 s).", choices=_tasks)
    population: int = setting(100, "Individuals per generation.", min=2)
    generations: int = setting(100, "Generations, the initial one included.", min=1)
    seed: int = setting(0, "Run seed: every random draw follows it.", min=0, max=2 ** 32 - 1)
    init: str = setting("baseline", "Initial population: 'baseline' (all decode to the baseline tree) or 'random' "
                        "bits.", choices=("baseline", "random"))
    duration: float = setting(300.0, "Seconds each episode flies (navigation's default: 600).", min=0,
                              min_open=True)
    dt: float = setting(0.05, "Control tick (s).", min=0, min_open=True)
    sensor_noise: float = setting(0.02, "Ranger noise sigma (m).", min=0)
    crash: str = setting(DEFAULT_CRASH, MODEL_HELP["crash"], choices=CRASH_MODEL_NAMES)  # docs/simulator.md
    crash_threshold: float = setting(0.1, MODEL_HELP["crash_threshold"])  # m from the body centre
    sensor_period: float = setting(0.0, MODEL_HELP["sensor_period"])
    genome_bits: int = setting(2000, "Genotype length in bits.", min=2)
    codon_bits: int = setting(8, "Bits per codon (1-16).", min=1, max=16, words="codon size")
    max_wraps: int = setting(2, "Times decoding may wrap the genome.", min=0)
    max_nodes: int = setting(250, "Tree size that forces completion.", min=1)
    # empty: Table I; else a grammar file, copied into the run folder as grammar.txt
    grammar: str = setting("", "Grammar file (default: Table I).")
    maps_per_generation: int = setting(1, "Training maps per generation (mean).", min=1, max=2048)
    elitism: int = setting(0, "Best individuals copied unchanged into the next generation.", min=0)
    crossover_prob: float = setting(0.25, "Crossover probability of a consecutive pair.", **PROB)
    mutation_prob: float = setting(0.5, "Mutation probability.", **PROB)
    bit_flip_prob: float = setting(0.002, "Per-bit flip probability of a mutation.", **PROB)
    # 0: the thesis's rule (`tournament`)
    tournament_size: int = setting(0, "Tournament size (0: 0.06 x population rounded, at least 2).", min=0)
    hall_of_fame: int = setting(10, "Trees kept in the hall of fame.", min=1)
    select_final: str = setting("last", "Final tree: 'last' (best of the last generation) or 'validate' (hall of "
                                "fame re-flown on validation maps).", choices=("last", "validate"))
    validation_maps: int = setting(20, "Maps for --select-final validate.", min=1, max=2048)
    reject_degenerate: bool = setting(False, "Undo variation that yields a tree without a condition.")
    checkpoint_every: int = setting(10, "Checkpoint every K generations.", min=1)
    # one: the thesis's GE; several: NSGA-II (gebt.objectives)
    objectives: str = setting("fitness", "Comma-separated metrics to optimise (several: NSGA-II), of the run's "
                              "task's objectives (docs/evolution.md#several-objectives-better-and-safe).",
                              more_help=_objectives_help)
    collision_penalty: float = setting(0.0, "Fitness subtracted per collision.", min=0)  # from the task's fitness
    # several objectives: how the final tree is chosen from the front (gebt.objectives)
    final_rule: str = setting("knee", "Several objectives: the final tree from the front, 'knee' or a constraint "
                              "like 'collisions<=0.5' (best first other objective among those meeting it).")
    # domain randomisation: the perturbation ranges every training episode draws from (gebt.sim.perturb; a preset
    # name or file is turned into its ranges by `validate`, so config.toml records the ranges themselves)
    randomize: str = setting("", "Domain randomisation: every training episode draws its perturbations from these "
                             "ranges, a preset (crazyflie), a TOML file or name=lo:hi pairs "
                             "(docs/simulator.md#perturbations); config.toml records the ranges.")
    # the start placement of the task's maps (gebt.tasks.Task.starts); empty: the task's default, which
    # `validate` writes in for a task with a choice
    start: str = setting("", START_HELP, choices=_start_placements, default_help="the task's: wall on navigation")
    # the sensor set the trees read (gebt.tasks.Task.sensor_sets) and, for navigation, rssi_direction's rule and
    # window (s); empty or 0: the set's, which `validate` writes in for a task with a choice
    sensors: str = setting("", "Sensor set the trees read: navigation's exploration (the thesis's seven) or "
                           "extended (+ rssi_level, returning); docs/navigation.md#the-rssi-sensors [default: the "
                           "task's].", choices=_sensor_sets)
    rssi_rule: str = setting("", "Navigation: rssi_direction's rule, second-difference (the thesis's) or "
                             "first-difference [default: the sensor set's: exploration second-difference, extended "
                             "first-difference].", choices=_rssi_rules)
    rssi_window: float = setting(0.0, "Navigation: the first-difference rule's and rssi_level's window, whole "
                                 "seconds 1-8 [default: the sensor set's: 1 s, extended 2 s].", min=0)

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
        from ..objectives import parse_objectives, parse_rule

        names = parse_objectives(self.objectives, self.task)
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
        from ..sim.simulation import check_model, check_settings

        _, duration, *_ = check_settings(self.task, self.duration, self.dt, self.sensor_noise, self.seed)
        check_model(self.crash, self.crash_threshold, self.sensor_period, self.dt, duration)
        from ..sim.perturb import resolve

        try:
            randomize = resolve(self.randomize)
            randomize.array(self.dt)
        except GebtError as e:
            raise GebtError(f"randomize is not valid: {e}") from None
        self.randomize = randomize.to_text()
        from ..tasks import get_task

        placement = self.placement()  # checked for every task; written in where the task has a choice
        if get_task(self.task).start_choice:  # (so a validated wall-following config switched to navigation
            self.start = placement  # by dataclasses.replace still gets navigation's default)
        sensors = self.sensor_set()
        if len(get_task(self.task).sensor_sets) > 1:
            self.sensors, self.rssi_rule, self.rssi_window = sensors.name, sensors.rssi_rule, sensors.rssi_window
        return self

    def sensor_set(self):
        """The sensor set the run's trees read: `sensors` (empty: the task's default) with `rssi_rule` and
        `rssi_window` (empty, 0: the set's), checked against the task's."""
        from ..tasks import get_task

        return get_task(self.task).sensor_set(self.sensors or None, self.rssi_rule or None, self.rssi_window or None)

    def placement(self) -> str:
        """The start placement: `start`, or the task's default when empty (checked against the task's)."""
        from ..tasks import get_task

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
        return cls(**task_duration(out))

    @classmethod
    def from_toml(cls, path: str | Path, recorded: bool = False) -> "EvolveConfig":
        """A config file's settings; `recorded`: a run folder's config.toml (see `from_mapping`)."""
        from ..fileio import read_toml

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
        from ..fileio import read_run_config

        path = Path(folder) / "config.toml"
        cfg = cls.from_mapping(read_run_config(folder), str(path), recorded=True)
        if cfg.grammar and not Path(cfg.grammar).is_absolute():  # relative to the config file, as written
            cfg = dataclasses.replace(cfg, grammar=str(path.parent / cfg.grammar))
        return cfg

    def digest(self, with_generations: bool = False) -> str:
        """What a checkpoint must match: every setting but the generation count (a run can be continued for
        more generations: nothing before the last generation depends on it), the grammar by its text (a
        copied file is the same). `with_generations`: the digest of checkpoints written before runs could be
        continued (generations counted in), which still resume."""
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


def task_duration(settings: dict) -> dict:
    """`settings` with its task's episode length when it names a task but no duration (navigation: 600 s)."""
    if "task" in settings and "duration" not in settings:
        from ..tasks import get_task

        return {**settings, "duration": get_task(settings["task"]).duration}
    return settings


def make_mapper(cfg: EvolveConfig) -> Mapper:
    """The genotype-to-tree mapping the run's settings describe."""
    grammar = Grammar.load(cfg.grammar) if cfg.grammar else DEFAULT_GRAMMAR
    return Mapper(grammar, cfg.sensor_set(), cfg.genome_bits, cfg.codon_bits, cfg.max_wraps, cfg.max_nodes)
