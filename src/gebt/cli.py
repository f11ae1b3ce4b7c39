"""The `gebt` command: a thin layer of click commands over the library API.

Every command turns a `GebtError` (bad input, impossible option) or an `OSError` (a path that cannot be read
or written) into a one-line `error: ...` on stderr and exit code 2, with no traceback.

Streams: data (trees, tables, figures of merit) go to stdout, messages ("wrote ...", warnings, progress) to
stderr, so `gebt show baseline > t.bt` or `gebt compare ... > table.txt` capture only the data. A reader that
goes away (`gebt bench | head -1`) ends the command quietly, as it ends Unix tools.

Default outputs: a run and what belongs to it stay together (`evolve` makes `runs/<date-time>/`, `report`
writes `RUN/report.html`); every other command writes, without -o, under `out/`, named after the command
(`out/simulate/`, `out/compare/`, `out/evolution.png`, `out/trajectories_<seed>.png`); commands whose output
is one text (show, encode, decode, export, import, transform) print it.
"""

from __future__ import annotations

import os
import sys
from pathlib import Path

import click

from .errors import GebtError
from .world import CRASH_MODEL_NAMES  # light, and loaded anyway: the options' defaults come from EvolveConfig


class _Stdout:
    """stdout that keeps a command running when its reader has gone (`gebt compare ... | head`): the rest of
    the output goes nowhere and the command still writes its files, instead of losing what it flew. The
    command still ends with status 1, click's for a closed stdout: what it printed was not read."""

    def __init__(self, stream):
        self._stream = stream
        self.broken = False

    def _gone(self):
        self.broken = True
        os.dup2(os.open(os.devnull, os.O_WRONLY), self._stream.fileno())

    def write(self, text):
        try:
            return self._stream.write(text)
        except BrokenPipeError:
            self._gone()
            return len(text)

    def flush(self):
        try:
            self._stream.flush()
        except BrokenPipeError:
            self._gone()

    def __getattr__(self, name):
        return getattr(self._stream, name)


def _interrupted(e: BaseException) -> bool:
    """Whether an exception came from Ctrl-C: numba's parallel kernels turn it into a chain of SystemErrors."""
    while e is not None:
        if isinstance(e, KeyboardInterrupt):
            return True
        e = e.__cause__ or e.__context__
    return False


class _Group(click.Group):
    def main(self, *args, **kwargs):
        # click's own usage errors (a missing option, a value out of range) also get one line; the usage and
        # the pointer to --help are for the --help text itself
        if not isinstance(sys.stdout, _Stdout) and hasattr(sys.stdout, "fileno"):
            try:
                sys.stdout.fileno()
                sys.stdout = _Stdout(sys.stdout)
            except (OSError, ValueError):  # no real file behind it (a test runner's capture)
                pass
        try:
            rv = super().main(*args, standalone_mode=False, **kwargs)
        except click.exceptions.NoArgsIsHelpError as e:
            click.echo(e.ctx.get_help() if e.ctx else str(e))
            sys.exit(2)
        except click.ClickException as e:
            command = f"{e.ctx.command_path}: " if getattr(e, "ctx", None) is not None else ""
            click.echo(f"error: {command}{e.format_message()}", err=True)
            sys.exit(e.exit_code)
        except click.exceptions.Abort:
            click.echo("aborted", err=True)
            sys.exit(130)
        if getattr(sys.stdout, "broken", False):
            sys.exit(1)
        sys.exit(rv if isinstance(rv, int) else 0)

    def invoke(self, ctx):
        try:
            return super().invoke(ctx)
        except GebtError as e:
            click.echo(f"error: {e}", err=True)
            sys.exit(2)
        except BrokenPipeError:
            raise  # click's main ends quietly when the reader of stdout has gone
        except (KeyboardInterrupt, SystemError) as e:
            if not _interrupted(e):  # numba's kernels turn Ctrl-C into SystemErrors: "aborted", as anywhere else
                raise
            click.echo("aborted", err=True)  # one line: click's own Abort prints an empty one first
            sys.exit(130)
        except OSError as e:  # an output path that cannot be written is bad input too, not a crash
            where = f"{e.filename}: " if e.filename else ""
            click.echo(f"error: {where}{e.strerror or e}", err=True)
            sys.exit(2)


@click.group(cls=_Group, context_settings={"help_option_names": ["-h", "--help"]})
@click.version_option(package_name="gebt")
def main():
    """Evolve behavior-tree controllers for small drones with grammatical evolution."""


FIGURE_SUFFIXES = (".png", ".svg", ".pdf")  # what every figure-writing command accepts


def _figure_output(output, also: tuple[str, ...] = (), what: str = "the figure") -> str:
    """`output` if its suffix is a figure format (or one of `also`), else a GebtError naming the choices."""
    allowed = FIGURE_SUFFIXES + also
    if Path(output).suffix.lower() not in allowed:
        raise GebtError(f"{output}: {what} is written as {', '.join(allowed[:-1])} or {allowed[-1]}")
    return output


class _TaskChoice(click.Choice):
    """The registered tasks, read when click needs them (gebt.tasks loads the numba kernel: not at start-up);
    with `maps`, every task with a map generator (also those the kernel cannot fly yet)."""

    def __init__(self, maps: bool = False):
        self.maps = maps
        super().__init__([])

    @property
    def choices(self):
        from .tasks import MAP_GENERATORS, TASKS

        return tuple(MAP_GENERATORS if self.maps else TASKS)

    @choices.setter
    def choices(self, _):
        pass


def _task_option(what: str = "fly in"):
    """--task for a command that can infer it: from the run folders (and map files) it is given, else
    wall-following (gebt.tasks.infer_task)."""
    return click.option("--task", type=_TaskChoice(), default=None,
                        help=f"The task to {what} [default: the one the run folders given record, else "
                             "wall-following].")


_sensors_option = click.option(
    "--sensors", "sensor_set", default=None,
    help="The sensor set the tree reads (wall-following, exploration, extended) [default: the one its run folder "
         "or its file's '# sensors:' line names, else the task's].")


def _sensor_set(sensor_set: str | None, task: str | None, trees=()):
    """The sensor set a tree command reads: the one the run folders or `.bt` files among `trees` record, else
    --sensors, else the task's (--task, or the run folders'); without a task, --sensors alone says which
    task's trees these are (else wall-following's). A --sensors of another task, or other than the trees
    record, is refused."""
    from .sensors import SENSOR_SETS
    from .tasks import resolve_task, run_sensors, run_task, task_of_sensor_set
    from .trees import file_sensors

    if sensor_set is not None and sensor_set not in SENSOR_SETS:
        raise GebtError(f"unknown sensor set '{sensor_set}' (known: {', '.join(SENSOR_SETS)})")
    if sensor_set is not None and task is None and all(run_task(t) is None for t in trees):
        task = task_of_sensor_set(sensor_set)
    t = resolve_task(task, trees)  # (a tree file's sensors line names its task too)
    recorded = [(tree, s) for tree in trees if (s := run_sensors(tree) if run_task(tree) is not None else
                                                 file_sensors(tree, t) if Path(tree).is_file() else None)]
    if sensor_set is not None:
        try:
            asked = t.sensor_set(sensor_set)
        except GebtError as e:
            raise GebtError(f"--sensors {sensor_set}: {e}") from None
        for tree, s in recorded:
            if s.name != sensor_set:
                raise GebtError(f"--sensors {sensor_set}: {tree} reads the {s.name} sensors")
        return recorded[0][1] if recorded else asked
    return recorded[0][1] if recorded else t.sensors


def _mapper(genome_bits: int, codon_bits: int, grammar: str | None, sensors):
    from .grammar import DEFAULT_GRAMMAR, Grammar, Mapper

    return Mapper(Grammar.load(grammar) if grammar else DEFAULT_GRAMMAR, sensors, genome_bits=genome_bits,
                  codon_bits=codon_bits)


genome_options = [
    click.option("--genome-bits", default=2000, show_default=True, help="Genotype length in bits."),
    click.option("--codon-bits", default=8, show_default=True, help="Bits per codon (1-16)."),
    click.option("--grammar", type=click.Path(dir_okay=False), help="A grammar file (default: Table I)."),
]


def with_options(options):
    def deco(f):
        for opt in reversed(options):
            f = opt(f)
        return f
    return deco


@main.command()
@click.argument("genotype", type=click.Path(dir_okay=False, allow_dash=True))
@with_options(genome_options)
@_task_option("decode for (its sensors: the grammar's sensor choices)")
@_sensors_option
def decode(genotype, genome_bits, codon_bits, grammar, task, sensor_set):
    """Print the tree a genotype file (0/1 characters; - reads standard input) decodes to, in .bt format. A
    file `gebt encode` wrote for the navigation task names its sensors, and decodes over them."""
    from .grammar import check_genotype_length, read_genotype_file
    from .trees import format_tree

    bits, named = read_genotype_file(genotype)  # its length is the mapper's to check, after the layout
    if named is not None and task is None and sensor_set is None:
        sensor_set = named
    sensors = _sensor_set(sensor_set, task)
    if named is not None and named != sensors.name:
        raise GebtError(f"{genotype}: a genotype of the {named} sensors, not the {sensors.name} ones asked for")
    mapper = _mapper(genome_bits, codon_bits, grammar, sensors)
    check_genotype_length("<stdin>" if str(genotype) == "-" else genotype, len(bits), mapper.genome_bits)
    decoded = mapper.decode(bits)
    click.echo(f"# codons used {decoded.codons_used}, wraps {decoded.wraps}, "
               f"completion forced: {'yes' if decoded.forced else 'no'}")
    click.echo(format_tree(decoded.tree, sensors), nl=False)


@main.command()
@click.argument("tree")
@click.option("--seed", default=0, show_default=True, help="Seed for redundant codons and the unused tail.")
@click.option("-o", "--output", type=click.Path(dir_okay=False), help="Write the genotype here.")
@with_options(genome_options)
@_task_option("encode for (its sensors: the grammar's sensor choices)")
@_sensors_option
def encode(tree, seed, output, genome_bits, codon_bits, grammar, task, sensor_set):
    """Write a genotype that decodes to TREE (a .bt file, a run folder or `baseline`)."""
    from .fileio import write_text
    from .grammar import format_genotype
    from .trees import load_tree

    sensors = _sensor_set(sensor_set, task, [tree])
    mapper = _mapper(genome_bits, codon_bits, grammar, sensors)
    text = format_genotype(mapper.encode(load_tree(tree, sensors), seed=seed))
    from .sensors import WALL_FOLLOWING

    if sensors.name != WALL_FOLLOWING.name:  # decode reads the sensor set back (wall-following files stay bare)
        text = f"# sensors {sensors.name}\n" + text
    if output:
        write_text(output, text)
        click.echo(f"wrote {output}", err=True)
    else:
        click.echo(text, nl=False)


@main.command()
@click.argument("tree")
@click.option("-o", "--output", type=click.Path(dir_okay=False), help="Draw the tree to a .png, .svg or .pdf file.")
@_task_option("read the tree in")
@_sensors_option
def show(tree, output, task, sensor_set):
    """Print TREE (a .bt file, a run folder or `baseline`) and optionally draw its diagram."""
    from .trees import format_tree, load_tree, size

    sensors = _sensor_set(sensor_set, task, [tree])
    node = load_tree(tree, sensors)
    click.echo(format_tree(node, sensors), nl=False)
    if output:
        from .fileio import save_figure
        from .plots import tree_figure

        _figure_output(output, what="the diagram")
        save_figure(tree_figure(node, sensors, title=f"{tree} ({size(node)} nodes)"), output, dpi=120)
        click.echo(f"wrote {output}", err=True)


# --- simulator commands (map, simulate, bench) -------------------------------------------------------------

def _sim_options(duration_default: float | None = 300.0):
    """The episode options every command that flies shares (None: the task's duration)."""
    duration_help = "Episode length in s" + (" (default: the task's: 300, navigation 600)." if duration_default is None
                                             else ".")
    return [
        click.option("--duration", default=duration_default, type=click.FloatRange(0, min_open=True),
                     show_default=duration_default is not None, help=duration_help),
        click.option("--sensor-noise", default=0.02, type=click.FloatRange(0), show_default=True,
                     help="Range-sensor noise sigma in m."),
        click.option("--noise-seed", default=0, type=click.IntRange(0), show_default=True,
                     help="Seed of the sensor noise."),
        *_model_options(),
    ]


START_HELP = ("Navigation start placement: wall (0.3-0.5 m from a wall of the south-west room, heading along it; "
              "the default) or open (SPEC 11's open floor, >= 0.5 m from every wall, any heading; what runs and "
              "maps that name none were made with). docs/navigation.md#start-placement")


def _start_option(what: str = ""):
    return click.option("--start", "start", type=click.Choice(["wall", "open"]), default=None,
                        help=START_HELP + what)


MODEL_HELP = {
    "crash": "Crash model: stop (the first touch or true range below the threshold ends the flight), block (a "
             "blocked move stops the drone for a tick, SPEC 2), hold (no motion while the smallest reading is at "
             "most the threshold, the Swarmulator fork's rule) or predict (no motion while the next second at the "
             "drone's velocity would meet an obstacle, upstream Swarmulator's rule).",
    "crash_threshold": "Crash threshold in m from the body centre (stop: a true range below it ends the flight; "
                       "hold: a reading at or below it holds the drone).",
    "sensor_period": "Seconds between ranger readings, held in between (0: every tick; 0.1: the Multi-ranger).",
}


def _model_options(from_run: bool = False):
    """The simulator-model options (docs/simulator.md); with `from_run` they default to the run's (None)."""
    from .evolution import EvolveConfig

    def option(flag, name, kind):
        default = None if from_run else getattr(EvolveConfig, name)
        return click.option(flag, name, type=kind, default=default, show_default=not from_run,
                            help=MODEL_HELP[name] + (" [default: the run's]" if from_run else ""))

    return [option("--crash", "crash", click.Choice(CRASH_MODEL_NAMES)),
            option("--crash-threshold", "crash_threshold", float),
            option("--sensor-period", "sensor_period", float)]


def _model(crash, crash_threshold, sensor_period) -> dict:
    return {"crash": crash, "crash_threshold": crash_threshold, "sensor_period": sensor_period}


PERTURB_HELP = ("Reality-gap perturbations: a preset (crazyflie, none), a TOML file or name=value / name=lo:hi "
                "pairs (docs/simulator.md#perturbations) [default: none].")


def _cluster_options(f):
    """--scheduler / --workers: where the episodes fly (gebt.distributed; default: in this process)."""
    f = click.option("--workers", type=click.IntRange(1),
                     help="Fly on a local Dask cluster of N worker processes, 1 thread each.")(f)
    return click.option("--scheduler", metavar="ADDRESS",
                        help="Fly on the running Dask cluster whose scheduler is at ADDRESS (tcp://host:8786).")(f)


@main.command("map")
@click.option("--task", default="wall-following", show_default=True, type=_TaskChoice(maps=True),
              help="The task whose generator makes the map (navigation: SPEC 11's nine rooms).")
@click.option("--seed", type=int, help="Seed of the random map (default 0).")
@click.option("--empty", is_flag=True, help="The empty 6 x 6 m room instead of a random one (wall-following).")
@click.option("-o", "--output", type=click.Path(dir_okay=False),
              help="Draw the map (.png, .svg, .pdf) or save it (.json); without it, describe it.")
@_start_option()
def map_command(task, seed, empty, output, start):
    """Draw, save or describe a map of a task (wall-following by default)."""
    from .tasks import get_task
    from .world import save_map

    t = get_task(task)
    if empty and seed is not None:
        raise GebtError("--seed and --empty exclude each other")
    if empty and t.empty_map is None:
        raise GebtError(f"--empty is the wall-following task's empty room, not a {task} map")
    if seed is not None and seed < 0:
        raise GebtError(f"--seed must be 0 or more, not {seed}")
    suffix = Path(output).suffix.lower() if output else None
    if output:
        _figure_output(output, also=(".json",), what="a map")
    if empty and start is not None:
        raise GebtError("--start places a generated map's start; the empty room has its own")
    m = t.empty_map() if empty else t.map(0 if seed is None else seed, start)
    if suffix == ".json":
        save_map(m, output)
    elif output:
        from .fileio import save_figure
        from .plots import map_figure

        save_figure(map_figure(m), output, dpi=120)
    else:
        click.echo("\n".join(t.describe_map(m)))
        return
    click.echo(f"wrote {output}", err=True)


def _empty_map(task):
    """--empty: the empty room of `task` (None: the default task's)."""
    from .tasks import get_task
    from .world import DEFAULT_TASK

    t = get_task(task or DEFAULT_TASK)
    if t.empty_map is None:
        raise GebtError(f"--empty is the wall-following task's empty room; the {t.name} task has none")
    return t.empty_map()


@main.command()
@click.argument("controller")
@click.option("--map-seed", type=int, help="Fly on the random room with this seed (default 0).")
@click.option("--map", "map_file", type=click.Path(dir_okay=False), help="Fly on this map file (.json).")
@click.option("--empty", is_flag=True, help="Fly in the empty room.")
@_task_option()
@with_options(_sim_options(None))
@click.option("--dt", type=float, default=0.05, show_default=True, help="Time step in s.")
@click.option("-o", "--output", type=click.Path(file_okay=False), default="out/simulate", show_default=True,
              help="Folder for trajectory.csv, metrics.json, trajectory.png (and .gif).")
@click.option("--gif", is_flag=True, help="Also write an animation, trajectory.gif.")
@click.option("--log-csv", type=click.Path(dir_okay=False), help="Also write the flight as a Crazyflie client "
              "log (CSV) of the gebt app, for `gebt flight`.")
@click.option("--trace", is_flag=True, help="Record the controller's state every tick: sgba's state, or a tree's "
              "action in force (and every node's result in trace.csv), as a column in trajectory.csv and the path "
              "coloured by it in trajectory.png.")
@click.option("--perturb", metavar="PRESET|FILE", help=PERTURB_HELP)
@_start_option(" A --map file keeps its own start.")
def simulate(controller, map_seed, map_file, empty, task, duration, dt, sensor_noise, noise_seed, crash,
             crash_threshold, sensor_period, output, gif, log_csv, trace, perturb, start):
    """Fly CONTROLLER (`baseline`, `sgba[:key=value,...]`, a .bt file or a run folder) for one episode and
    write its trajectory and metrics."""
    from .fileio import save_figure, write_json, write_text
    from .plots import save_trajectory_animation, trajectory_figure
    from .simulation import fly
    from .tasks import infer_start, resolve_task
    from .world import load_map

    if sum(x is not None and x is not False for x in (map_seed, map_file, empty or None)) > 1:
        raise GebtError("choose one of --map-seed, --map and --empty")
    if map_seed is not None and map_seed < 0:
        raise GebtError(f"--map-seed must be 0 or more, not {map_seed}")
    if noise_seed < 0:
        raise GebtError(f"--noise-seed must be 0 or more, not {noise_seed}")
    m = load_map(map_file) if map_file else _empty_map(task) if empty else (0 if map_seed is None else map_seed)
    task = resolve_task(task, [controller], [m])
    if log_csv and not task.flight_logs:
        raise GebtError(f"--log-csv writes the gebt app's wall-following log; not for the {task.name} task")
    if start is not None and not isinstance(m, int):
        raise GebtError("--start places the start of a generated map (--map-seed); a --map file or --empty room "
                        "has its own")
    episode = fly(controller, m, task=task, duration=duration, dt=dt, sensor_noise=sensor_noise, noise_seed=noise_seed,
                  trace=trace, perturb=perturb, start=infer_start(task, start, [controller]),
                  **_model(crash, crash_threshold, sensor_period))
    out = Path(output)
    write_text(out / "trajectory.csv", episode.to_csv())
    write_json(out / "metrics.json", {**episode.settings, "map_file": map_file, **episode.metrics})
    traced = next(iter(episode.labels), None)  # the traced column: sgba's `state`, a tree's `action`
    if episode.trace is not None:
        write_text(out / "trace.csv", episode.trace.to_csv(episode["t"]))
    save_figure(trajectory_figure(episode, by_state=traced), out / "trajectory.png", dpi=120)
    if gif:
        save_trajectory_animation(episode, out / "trajectory.gif")
    if log_csv:
        from .flight import flight_log_csv

        write_text(log_csv, flight_log_csv(episode))
        click.echo(f"wrote {log_csv}", err=True)
    mt = episode.metrics
    how = task.summary_line(mt)
    click.echo(f"{episode.controller} on {episode.map.generator}"
               f"{'' if episode.map.seed is None else f' seed {episode.map.seed}'}, {episode.settings['duration']:g} s: "
               f"fitness {mt['fitness']:.3f}, collisions {mt['collisions']}, {how}")
    click.echo(f"wrote {out}/trajectory.csv, metrics.json, trajectory.png{', trajectory.gif' if gif else ''}"
               f"{', trace.csv' if episode.trace is not None else ''}", err=True)


def _origin(text: str | None):
    import math

    if text is None:
        return None
    try:
        values = [float(v) for v in text.split(",")]
    except ValueError:
        values = []
    if len(values) != 3 or not all(map(math.isfinite, values)):
        raise GebtError(f"--origin is three numbers X,Y,PSI (m, m, rad), not {text!r}")
    return tuple(values)


@main.command()
@click.argument("log_file", metavar="LOG.csv", type=click.Path(dir_okay=False))
@click.option("--map", "map_file", type=click.Path(dir_okay=False), help="Draw the path over this map (.json).")
@click.option("--map-seed", type=int, help="Draw the path over the random room with this seed.")
@click.option("--origin", help="The take-off pose on the map, X,Y,PSI (m, m, rad) [default: the map's start].")
@click.option("--tree", help="Replay the logged ranges through this tree (.bt, run folder or `baseline`) and "
              "compare its commands with the logged ones.")
@click.option("--start", type=float, help="Use the log from this time on (s from its first row).")
@click.option("--end", type=float, help="Use the log up to this time (s from its first row).")
@click.option("-o", "--output", type=click.Path(file_okay=False), default="out/flight", show_default=True,
              help="Folder for flight.png, summary.json (and commands.csv with --tree).")
@click.option("--task", type=_TaskChoice(), default="wall-following", show_default=True,
              help="The task flown (only wall-following: the gebt app logs the four ranges, not the RSSI).")
def flight(log_file, map_file, map_seed, origin, tree, start, end, output, task):
    """Read a Crazyflie client flight log (CSV): the path over a map, the lap time, the closest approach, and
    where a tree's commands on the logged ranges differ from the logged ones (docs/crazyflie.md)."""
    from .fileio import save_figure, write_json, write_text
    from .flight import read_flight_log, replay_commands, summarize
    from .plots import flight_figure
    from .tasks import get_task
    from .world import load_map

    if not get_task(task).flight_logs:
        raise GebtError(f"flight logs are of wall-following flights; the gebt app does not log the {task} task's "
                        "RSSI and direction sensors")
    if map_file and map_seed is not None:
        raise GebtError("choose one of --map and --map-seed")
    if map_seed is not None and map_seed < 0:
        raise GebtError(f"--map-seed must be 0 or more, not {map_seed}")
    pose = _origin(origin)
    if pose is not None and not (map_file or map_seed is not None):
        raise GebtError("--origin places the path on a map: give --map or --map-seed too")
    m = load_map(map_file) if map_file else get_task(task).map(map_seed) if map_seed is not None else None
    if m is not None and m.task != task:
        raise GebtError(f"{map_file}: a {m.task} map; flight logs are of wall-following flights")
    controller = None
    if tree:
        from .controllers import BTController, resolve

        controller = resolve(tree)
        if not isinstance(controller, BTController):
            raise GebtError(f"--tree {tree}: not a behavior tree")
    log = read_flight_log(log_file)
    if start is not None or end is not None:
        log = log.window(start, end)
    rep = replay_commands(log, controller.tree) if controller else None
    summary = summarize(log, m, pose, rep)
    out = Path(output)
    save_figure(flight_figure(log, m, pose, rep), out / "flight.png", dpi=120)
    write_json(out / "summary.json", summary)
    if rep is not None:
        write_text(out / "commands.csv", rep.to_csv(log.t))
    lap = "none" if summary["lap_time"] is None else f"{summary['lap_time']:.1f} s"
    near = summary["nearest_reading"]
    period = "" if summary["period_ms"] is None else f" (period {summary['period_ms']:.0f} ms)"
    click.echo(f"{log_file}: {summary['rows']} rows, {summary['duration']:.1f} s{period}, "
               f"{summary['distance']:.1f} m flown, lap {lap}")
    if "closest_approach" in summary:
        c = summary["closest_approach"]
        click.echo(f"closest approach {c['distance']:.3f} m (centre to surface) at t = {c['t']:.1f} s, "
                   f"({c['x']:.2f}, {c['y']:.2f})")
    click.echo(f"nearest range reading {near['distance']:.3f} m ({near['ranger']})")
    if rep is not None:
        c = summary["commands"]
        click.echo(f"{tree}: its command equals the logged one on {c['rows_agreeing']} of {c['rows']} rows "
                   f"({c['share_agreeing']:.1%}); {c['disagreeing_spans']} spans differ")
    click.echo(f"wrote {out}/flight.png, summary.json{', commands.csv' if rep is not None else ''}", err=True)


@main.command()
@click.option("--trees", "n_trees", type=click.IntRange(1), default=100, show_default=True,
              help="Baseline-derived trees (decoded mutated baseline genotypes).")
@click.option("--maps", "n_maps", type=click.IntRange(1), default=100, show_default=True, help="Random maps.")
@click.option("--duration", type=click.FloatRange(0, min_open=True), help="Episode length in s [default: the "
              "task's: 300, navigation 600].")
@click.option("--task", default="wall-following", show_default=True, type=_TaskChoice(),
              help="The task flown (navigation: also wall-following's batch, for the cost ratio per agent-step).")
@click.option("--threads", type=int, help="Threads (default: all cores).")
@with_options(_model_options())
@click.option("--decode/--no-decode", default=True, show_default=True, help="Also time genotype decoding.")
@click.option("--evolve", "with_evolve", is_flag=True, help="Also run a whole thesis-size evolution of the task "
              "(wall-following about 10 s).")
@click.option("--workers", type=click.IntRange(2), help="Instead: the batch on Dask LocalClusters of 1 and of N "
              "workers (1 thread each), and the default evolution on N workers against in-process.")
@click.option("--objectives", default="fitness", show_default=True,
              help="The --evolve run's objectives (several: NSGA-II), to compare its cost outside the kernel.")
@click.option("--perturb", metavar="PRESET|FILE", help="Instead: the batch nominal and under this perturbation, "
              "alternating for 6 rounds (one thread unless --threads), and the ratio of their rates.")
@click.option("--sensors", "sensor_set", type=click.Choice(["exploration", "extended"]), default=None,
              help="Navigation: the sensor set its batch reads (mutants of that set's baseline); extended also "
                   "flies the exploration batch, for their cost ratio per agent-step [default: exploration].")
def bench(n_trees, n_maps, duration, task, threads, crash, crash_threshold, sensor_period, decode, with_evolve,
          workers, objectives, perturb, sensor_set):
    """Measure the kernel (agent-steps per second, a thesis-size batch), decoding and whole evolutions."""
    import os

    from .bench import decode_figures, evolve_figures, format_figures, kernel_figures

    from .tasks import get_task
    from .world import DEFAULT_TASK

    model = _model(crash, crash_threshold, sensor_period)
    t = get_task(task)
    if (workers or perturb) and task != DEFAULT_TASK:  # those benches fly the default task's batch
        raise GebtError(f"--{'workers' if workers else 'perturb'} measures the wall-following batch only; "
                        "leave out --task")
    if workers:
        from .bench import distributed_figures, format_distributed

        click.echo(format_distributed(distributed_figures(workers, n_trees, n_maps, duration or 300.0, **model)))
        return
    if perturb:
        from .bench import perturbation_figures

        f = perturbation_figures(perturb, n_trees, n_maps, duration or 300.0, threads=threads or 1, **model)
        click.echo(f"perturbation {f['perturb']}: {f['agent_steps']:,} agent-steps a batch, {f['rounds']} rounds "
                   f"alternating, {f['threads']} thread(s); million agent-steps per CPU-second, best / median:")
        click.echo(f"nominal    {f['nominal_best'] / 1e6:.3g} / {f['nominal_median'] / 1e6:.3g}")
        click.echo(f"perturbed  {f['perturbed_best'] / 1e6:.3g} / {f['perturbed_median'] / 1e6:.3g}")
        click.echo(f"perturbed / nominal  {f['ratio_best']:.3f} (best), {f['ratio_median']:.3f} (median)")
        return

    if sensor_set is not None and sensor_set not in [s.name for s in t.sensor_sets]:
        raise GebtError(f"--sensors chooses the navigation batch's sensor set, not the {task} task's; "
                        "give --task navigation")
    load = lambda: " ".join(f"{x:.2f}" for x in os.getloadavg())  # noqa: E731 -- others' jobs slow the wall time
    click.echo(f"load average (1, 5, 15 min) {load()}")
    # (label, task, sensor set) in one process, so that their ratios are fair: another task's batch beside the
    # default task's, another sensor set's beside its task's default set's
    batches = [(task, task, sensor_set)] + ([(DEFAULT_TASK, DEFAULT_TASK, None)] if task != DEFAULT_TASK else [])
    default_set = t.sensors.name
    if sensor_set is not None and sensor_set != default_set:
        batches.insert(1, (f"{task} ({default_set})", task, default_set))
    figures = {}
    for label, name, sensors in batches:
        f = figures[label] = kernel_figures(n_trees, n_maps, duration, threads=threads, task=name, sensors=sensors,
                                            **model)
        label = f"{name} ({sensors})" if sensors else name
        click.echo(f"{label} batch: {f['trees']} trees x {f['maps']} maps x {f['duration_s']:g} s = "
                   f"{f['agent_steps']:,} agent-steps{' flown (each flight to its crash)' if crash == 'stop' else ''}"
                   f" on {f['threads']} threads")
        click.echo(f"wall time               {f['batch_wall_s']:.2f} s")
        # three significant figures: a tiny or loaded batch still prints what it measured, not 0.00
        click.echo(f"agent-steps per second  {f['agent_steps_per_s'] / 1e6:.3g} million")
        click.echo(f"per CPU-second          {f['agent_steps_per_cpu_s'] / 1e6:.3g} million "
                   f"(CPU time {f['cpu_s']:.2f} s over all threads)")
        click.echo(f"  per-episode path      {f['per_episode_agent_steps_per_cpu_s'] / 1e6:.3g} million per CPU-second "
                   f"(every episode alone, on a tenth of the maps; lockstep: "
                   f"{f['agent_steps_per_cpu_s'] / f['per_episode_agent_steps_per_cpu_s']:.2f}x)")
        click.echo(f"compile / cache load    {f['compile_or_cache_load_s']:.2f} s (import {f['import_s']:.2f} s)")
        click.echo(f"peak resident memory    {f['peak_rss_mb']:.0f} MB")
        click.echo(f"mean fitness            {f['mean_fitness']:.2f} (episodes with a collision: "
                   f"{f['collision_share']:.0%}, with a crash: {f['crash_share']:.0%}; crash model {crash})")
    if DEFAULT_TASK in figures and task != DEFAULT_TASK:
        ratio = figures[DEFAULT_TASK]["agent_steps_per_cpu_s"] / figures[task]["agent_steps_per_cpu_s"]
        click.echo(f"{task} costs {ratio:.2f} x {DEFAULT_TASK}'s CPU time per agent-step")
    if f"{task} ({default_set})" in figures:
        ratio = figures[f"{task} ({default_set})"]["agent_steps_per_cpu_s"] / figures[task]["agent_steps_per_cpu_s"]
        click.echo(f"the {sensor_set} sensors cost {ratio:.2f} x the {default_set} sensors' CPU time per agent-step")
    if decode:
        click.echo(format_figures(decode_figures(n=1000)))
    if with_evolve:
        e = evolve_figures(threads=threads, objectives=objectives, task=task, **model)
        click.echo(f"evolve {task} {e['population']} x {e['generations']} x {e['duration_s']:g} s ({objectives}): "
                   f"wall {e['wall_s']:.2f} s, "
                   f"kernel calls {e['kernel_s']:.2f} s, outside them {e['wall_s'] - e['kernel_s']:.2f} s "
                   f"({e['outside_share_of_kernel']:.0%} of the kernel's time; generation loop "
                   f"{e['generation_loop_outside_kernel_s']:.2f} s, set-up and outputs {e['setup_and_outputs_s']:.2f} s)")
        click.echo(f"evolve peak resident memory {e['peak_rss_mb']:.0f} MB; max fitness {e['first_max']:.2f} -> "
                   f"{e['last_max']:.2f}")
        from .bench import command_figures

        c = command_figures(threads=threads, objectives=objectives, task=task, **model)
        click.echo(f"evolve as a command ({c['command']}, start-up and exit included): wall {c['wall_s']:.2f} s, "
                   f"kernel calls {c['kernel_s']:.2f} s: {c['ratio']:.2f} x the kernel's time")
    click.echo(f"load average (1, 5, 15 min) {load()}")


# --- evolution commands (evolve, plot-evolution) -----------------------------------------------------------

EVOLVE_HELP = {
    "task": "Task to evolve for (it sets the episode length unless --duration is given: navigation 600 s).",
    "population": "Individuals per generation.",
    "generations": "Generations, the initial one included.", "seed": "Run seed: every random draw follows it.",
    "init": "Initial population: 'baseline' (all decode to the baseline tree) or 'random' bits.",
    "duration": "Seconds each episode flies (navigation's default: 600).", "dt": "Control tick (s).",
    "sensor_noise": "Ranger noise sigma (m).",
    "genome_bits": "Genotype length in bits.", "codon_bits": "Bits per codon (1-16).",
    "max_wraps": "Times decoding may wrap the genome.", "max_nodes": "Tree size that forces completion.",
    "grammar": "Grammar file (default: Table I).", "maps_per_generation": "Training maps per generation (mean).",
    "elitism": "Best individuals copied unchanged into the next generation.",
    "crossover_prob": "Crossover probability of a consecutive pair.", "mutation_prob": "Mutation probability.",
    "bit_flip_prob": "Per-bit flip probability of a mutation.",
    "tournament_size": "Tournament size (0: 0.06 x population rounded, at least 2).",
    "hall_of_fame": "Trees kept in the hall of fame.",
    "select_final": "Final tree: 'last' (best of the last generation) or 'validate' (hall of fame re-flown on validation maps).",
    "validation_maps": "Maps for --select-final validate.",
    "reject_degenerate": "Undo variation that yields a tree without a condition.",
    "checkpoint_every": "Checkpoint every K generations.",
    "objectives": "Comma-separated metrics to optimise (fitness, collisions, coverage, lap_time, band_time, "
                  "distance); several: NSGA-II.",
    "collision_penalty": "Fitness subtracted per collision.",
    "final_rule": "Several objectives: the final tree from the front, 'knee' or a constraint like "
                  "'collisions<=0.5' (best first other objective among those meeting it).",
    "randomize": "Domain randomisation: every training episode draws its perturbations from these ranges, a preset "
                 "(crazyflie), a TOML file or name=lo:hi pairs (docs/simulator.md#perturbations); config.toml "
                 "records the ranges.",
    "start": START_HELP + " [default: the task's: wall on navigation]",
    "sensors": "Sensor set the trees read: navigation's exploration (the thesis's seven) or extended (+ rssi_level, "
               "returning); docs/navigation.md#the-rssi-sensors [default: the task's].",
    "rssi_rule": "Navigation: rssi_direction's rule, second-difference (the thesis's) or first-difference "
                 "[default: the sensor set's: exploration second-difference, extended first-difference].",
    "rssi_window": "Navigation: the first-difference rule's and rssi_level's window, whole seconds 1-8 "
                   "[default: the sensor set's: 1 s, extended 2 s].",
    **MODEL_HELP,
}


# the bounds a flag alone can be checked against, so the error names the flag (EvolveConfig.validate checks
# them again, and the bounds that depend on other settings, for config files and Python callers)
EVOLVE_TYPES = {
    "task": _TaskChoice(), "init": click.Choice(["baseline", "random"]),
    "select_final": click.Choice(["last", "validate"]),
    "population": click.IntRange(2), "generations": click.IntRange(1), "seed": click.IntRange(0, 2 ** 32 - 1),
    "duration": click.FloatRange(0, min_open=True), "dt": click.FloatRange(0, min_open=True),
    "sensor_noise": click.FloatRange(0), "genome_bits": click.IntRange(2), "codon_bits": click.IntRange(1, 16),
    "max_wraps": click.IntRange(0), "max_nodes": click.IntRange(1), "maps_per_generation": click.IntRange(1, 2048),
    "elitism": click.IntRange(0), "crossover_prob": click.FloatRange(0, 1), "mutation_prob": click.FloatRange(0, 1),
    "bit_flip_prob": click.FloatRange(0, 1), "tournament_size": click.IntRange(0),
    "hall_of_fame": click.IntRange(1), "validation_maps": click.IntRange(1, 2048),
    "checkpoint_every": click.IntRange(1),
    "crash": click.Choice(CRASH_MODEL_NAMES), "collision_penalty": click.FloatRange(0),
    "start": click.Choice(["wall", "open"]),
    "rssi_rule": click.Choice(["second-difference", "first-difference"]), "rssi_window": click.FloatRange(0),
}


def _evolve_options(f):
    import dataclasses

    from .evolution import EvolveConfig

    for fld in reversed(dataclasses.fields(EvolveConfig)):
        flag = "--" + fld.name.replace("_", "-")
        if isinstance(fld.default, bool):
            f = click.option(f"{flag}/--no-{flag[2:]}", fld.name, default=None,
                             help=f"{EVOLVE_HELP[fld.name]} [default: {'on' if fld.default else 'off'}]")(f)
        else:
            shown = f" [default: {fld.default}]" if fld.default != "" and "[default:" not in EVOLVE_HELP[fld.name] else ""
            f = click.option(flag, fld.name, type=EVOLVE_TYPES.get(fld.name, type(fld.default)), default=None,
                             help=f"{EVOLVE_HELP[fld.name]}{shown}")(f)
    return f


def _flag_error(e: GebtError, given: dict) -> GebtError:
    """A library error about a setting given as a flag, worded with the flag ("elitism must be ..." ->
    "--elitism must be ..."); the library names settings in words, as a config file or Python user knows them."""
    text = str(e)
    for name in given:
        words = {"codon_bits": "codon size"}.get(name, name.replace("_", " "))
        if text.startswith(words + " "):
            return GebtError("--" + name.replace("_", "-") + text[len(words):])
    return e


def _new_run_folder(base: Path) -> Path:
    """`base`, or `base-2`, `base-3`, ... when runs started in the same second."""
    out, k = base, 1
    while out.exists():
        k += 1
        out = base.with_name(f"{base.name}-{k}")
    return out


def _warn_if_baseline_rounded(cfg, out: Path) -> None:
    """--init baseline encodes the baseline on the codon grid (Mapper.quantize): on a coarse grid
    (--codon-bits 3) its numbers move and the population starts from another tree; say so, and where it is."""
    from .evolution import make_mapper
    from .trees import format_tree, load_tree

    mapper = make_mapper(cfg)
    base = load_tree("baseline", mapper.sensors)
    before, after = format_tree(base, mapper.sensors), format_tree(mapper.quantize(base), mapper.sensors)
    changes = [f"{a.strip()} -> {b.strip()}" for a, b in zip(before.splitlines(), after.splitlines()) if a != b]
    if changes:
        shown = "; ".join(changes[:3]) + ("; ..." if len(changes) > 3 else "")
        click.echo(f"warning: the {cfg.codon_bits}-bit codon grid rounds {len(changes)} of the baseline's nodes "
                   f"({shown}); generation 0 starts from the rounded tree, written to "
                   f"{out / 'generations' / 'gen_0000.bt'}", err=True)


@main.command()
@_evolve_options
@click.option("--config", "config_file", type=click.Path(dir_okay=False), help="Settings from a TOML file.")
@click.option("-o", "--output", type=click.Path(file_okay=False), help="Run folder [default: runs/<date-time>].")
@click.option("--resume", type=click.Path(file_okay=False), help="Continue the run in this folder.")
@click.option("--threads", type=click.IntRange(1), help="Kernel threads [default: all cores].")
@click.option("-q", "--quiet", is_flag=True, help="No progress bar.")
@_cluster_options
def evolve(config_file, output, resume, threads, quiet, scheduler, workers, **settings):
    """Evolve a behavior tree by grammatical evolution (defaults: the thesis's 100 x 100 run)."""
    import dataclasses
    import time

    from .evolution import EvolveConfig, FolderInUse, evolve as run_evolution, is_run_config, run_status

    given = {k: v for k, v in settings.items() if v is not None}
    start = time.perf_counter()
    if resume:
        if set(given) - {"generations"} or config_file or output:
            raise GebtError("--resume takes every setting from the run's config.toml; give only --generations "
                            "(to continue it), --threads or --quiet")
        out = Path(resume)
        finished, done, asked = run_status(out)
        if finished and given.get("generations", asked) == asked:
            run_evolution(out=out, resume=True, progress=False)  # loads it, tidies what a killed write left
            click.echo(f"{out}: the run is complete ({done} generations); nothing to do. To continue it: "
                       f"gebt evolve --resume {out} --generations N (N > {done})", err=True)
            return
        kwargs = {"resume": True, **given}
    else:
        # a run folder's own config.toml is read as the run recorded it (a missing crash model was block)
        cfg = (EvolveConfig.from_toml(config_file, recorded=is_run_config(config_file)) if config_file
               else EvolveConfig())
        if "task" in given and "duration" not in given:
            from .tasks import get_task

            if cfg.duration == get_task(cfg.task).duration:  # at its task's length: the new task's length
                given = {**given, "duration": get_task(given["task"]).duration}
        cfg = dataclasses.replace(cfg, **given)
        try:
            cfg.validate()
        except GebtError as e:
            raise _flag_error(e, given) from None
        out = Path(output) if output else _new_run_folder(Path("runs") / time.strftime("%Y%m%d-%H%M%S"))
        if cfg.init == "baseline":
            _warn_if_baseline_rounded(cfg, out)
        kwargs = {"config": cfg}
    from .distributed import dask_batch

    try:
        with dask_batch(scheduler, workers) as run_batch:
            run = run_evolution(out=out, threads=threads, progress=not quiet, run_batch=run_batch, **kwargs)
    except FolderInUse:
        raise GebtError(f"{out}: exists and is not empty; pick another -o, or continue it with --resume {out}")
    except KeyboardInterrupt:
        if (out / "config.toml").is_file():
            click.echo(f"interrupted: the last checkpoint is in {out}; continue with: gebt evolve --resume {out}",
                       err=True)
        else:  # before the run folder was made (a cluster takes seconds to start): there is nothing to resume
            click.echo("interrupted before the run began; nothing was written", err=True)
        sys.exit(130)
    click.echo(f"best fitness {run.best_fitness:.3f} ({run.selection['method']}); "
               f"generation max {run.logbook[0]['max']:.3f} -> {run.logbook[-1]['max']:.3f}; "
               f"{time.perf_counter() - start:.1f} s")
    click.echo(f"wrote {out}/ (best.bt, logbook.csv, fitness.png, best.png, generations/, hall_of_fame/"
               f"{', pareto/' if (out / 'pareto').is_dir() else ''})", err=True)


@main.command()
@click.argument("study_file", type=click.Path(dir_okay=False))
@click.option("-o", "--output", required=True, type=click.Path(file_okay=False), help="The study folder.")
@_cluster_options
@click.option("-q", "--quiet", is_flag=True, help="No progress display.")
def study(study_file, output, scheduler, workers, quiet):
    """Run a study: the grid of evolutions STUDY_FILE gives, then every final tree, the baseline and SGBA on
    held-out maps (study.csv, summary, figures). Running it again resumes it (docs/scale.md)."""
    from .study import study as run_study

    try:
        result = run_study(study_file, output, scheduler=scheduler, workers=workers, progress=not quiet)
    except KeyboardInterrupt:
        click.echo(f"interrupted: finished runs and checkpoints are in {output}/runs; run the same command "
                   "again to resume", err=True)
        sys.exit(130)
    counts = {s: list(result.statuses.values()).count(s) for s in ("new", "resumed", "continued", "finished earlier")}
    click.echo(f"{len(result.rows)} runs ({', '.join(f'{n} {s}' for s, n in counts.items())})")
    for row in result.summary:
        click.echo(f"  {row['setting']}: held-out fitness {row['heldout_mean']:.3f} "
                   f"[{row['heldout_ci_low']:.3f}, {row['heldout_ci_high']:.3f}] over {row['runs']} runs")
    click.echo(f"wrote {output}/ (study.csv, summary.csv, summary.json, comparison/, figures/, runs/)")


@main.command("plot-evolution")
@click.argument("runs", nargs=-1, required=True, type=click.Path(file_okay=False))
@click.option("-o", "--output", default="out/evolution.png", show_default=True, type=click.Path(dir_okay=False),
              help="Figure file (.png, .svg or .pdf).")
@_task_option("plot the runs of (runs of several tasks are refused: their fitness scales differ)")
def plot_evolution(runs, output, task):
    """Max fitness per generation of several runs, each with its best-fit line (thesis Fig. 3)."""
    from .evolution import read_logbook
    from .fileio import save_figure
    from .plots import evolution_figure
    from .tasks import resolve_task

    _figure_output(output)
    for r in runs:
        if not Path(r).is_dir():
            raise GebtError(f"{r}: no such run folder")
    task = resolve_task(task, runs)
    data = [(Path(r).name or r, read_logbook(Path(r) / "logbook.csv")) for r in runs]
    title = f"Evolution of the maximum fitness ({task.name})" if task.named_in_titles else None
    save_figure(evolution_figure(data, title), output, dpi=120)
    click.echo(f"wrote {output}", err=True)


# --- analysis commands (compare, trajectories, report) -----------------------------------------------------

@main.command()
@click.argument("controllers", nargs=-1, required=True)
@click.option("--maps", default=100, type=click.IntRange(1), show_default=True, help="Number of held-out maps.")
@click.option("--map-seed", default=0, type=click.IntRange(0), show_default=True,
              help="Seed of the first held-out map.")
@_task_option()
@with_options(_sim_options(None))
@click.option("--resamples", default=100_000, type=click.IntRange(1), show_default=True, help="Bootstrap resamples.")
@click.option("--threads", type=click.IntRange(1), help="Threads for the simulator (default: all).")
@click.option("-o", "--output", default="out/compare", show_default=True, type=click.Path(file_okay=False),
              help="Directory for results.csv, summary.json and the figures.")
@click.option("--reference", metavar="NAME", help="The controller the others are compared with, by its name in "
              "the table or as given (default: the first).")
@click.option("-q", "--quiet", is_flag=True, help="No progress bar (none is shown when stderr is not a terminal).")
@click.option("--perturb", metavar="PRESET|FILE", help=PERTURB_HELP)
@_start_option(" [default: the run folders' when they agree, else wall]")
@_cluster_options
def compare(controllers, maps, map_seed, task, duration, sensor_noise, noise_seed, crash, crash_threshold,
            sensor_period, resamples, threads, output, reference, quiet, perturb, start, scheduler, workers):
    """Fly CONTROLLERS (.bt files, evolve run folders, `baseline`, `sgba`) on the same held-out maps and
    compare each with the reference (the first, or --reference): table, bootstrap test, CI and figures
    (thesis Figs. 4, 5, 10)."""
    from rich.console import Console

    from .comparison import compare as run_compare
    from .comparison import summary_tables

    from .distributed import dask_batch

    from .evolution import _DeferredInterrupt

    try:
        with dask_batch(scheduler, workers) as run_batch:
            try:
                result = run_compare(list(controllers), maps=maps, map_seed=map_seed, task=task, duration=duration,
                                     sensor_noise=sensor_noise, noise_seed=noise_seed, n_resamples=resamples,
                                     threads=threads, reference=reference, progress=not quiet, run_batch=run_batch,
                                     perturb=perturb, start=start, **_model(crash, crash_threshold, sensor_period))
            except GebtError as e:
                raise _flag_error(e, {"reference": reference}) from None
    except (KeyboardInterrupt, SystemError) as e:
        if not _interrupted(e):
            raise
        click.echo(f"interrupted: nothing was written to {output}; run the command again to compare", err=True)
        sys.exit(130)
    # piped output (logs, files) gets a fixed width wide enough for the table; a terminal keeps its own
    console = Console() if sys.stdout.isatty() else Console(width=120)
    for table in summary_tables(result):
        console.print(table)
    # Ctrl-C waits for the files: a folder with some of them new and some from an earlier comparison would
    # pass for one comparison
    with _DeferredInterrupt() as interrupt:
        paths = result.write(output)
    if interrupt.requested:
        click.echo(f"interrupted once the {len(paths)} files were written to {output}/", err=True)
        sys.exit(130)
    click.echo(f"wrote {len(paths)} files to {output}/: " + ", ".join(p.name for p in paths), err=True)


@main.command()
@click.argument("controllers", nargs=-1, required=True)
@click.option("--maps", default=100, type=click.IntRange(1), show_default=True, help="Number of held-out maps.")
@click.option("--map-seed", default=0, type=click.IntRange(0), show_default=True,
              help="Seed of the first held-out map.")
@with_options(_sim_options(None))
@click.option("--perturb", "sweep_file", type=click.Path(dir_okay=False),
              help="A sweep file: [sweep] name = [sizes...] (each alone), [combined] a perturbation, "
                   "scales = [...] (docs/simulator.md#robustness-gebt-robustness).")
@click.option("--preset", help="Sweep this preset's perturbations, each alone and combined [default: crazyflie].")
@_task_option()
@click.option("--threads", type=click.IntRange(1), help="Threads for the simulator (default: all).")
@click.option("-o", "--output", default="out/robustness", show_default=True, type=click.Path(file_okay=False),
              help="Directory for results.csv, summary.json, fitness_kept.png and collisions.png.")
@click.option("-q", "--quiet", is_flag=True, help="No progress messages.")
@_start_option(" [default: the run folders' when they agree, else wall]")
@_cluster_options
def robustness(controllers, maps, map_seed, duration, sensor_noise, noise_seed, crash, crash_threshold,
               sensor_period, sweep_file, preset, task, threads, output, quiet, start, scheduler, workers):
    """Fly CONTROLLERS on held-out maps under a sweep of perturbations (each alone, and a preset combined) and
    report the fitness each keeps (perturbed / nominal) and its collisions."""
    from .distributed import dask_batch
    from .robustness import robustness as run_robustness

    def progress(done, total):  # on a terminal only: a log gets the table, not a line per perturbation
        if not quiet and sys.stderr.isatty():
            click.echo(f"\r{done}/{total} perturbations flown", err=True, nl=done == total)

    with dask_batch(scheduler, workers) as run_batch:
        result = run_robustness(list(controllers), maps=maps, map_seed=map_seed, perturb=sweep_file, preset=preset,
                                task=task, duration=duration, sensor_noise=sensor_noise, noise_seed=noise_seed,
                                threads=threads, run_batch=run_batch, progress=progress, start=start,
                                **_model(crash, crash_threshold, sensor_period))
    summary = result.summary["controllers"]
    width = max(10, *(len(n) for n in result.names))
    full = result.sweep.combined is not None
    click.echo(f"{'controller':<{width}}  {'nominal':>8}  {'collisions':>10}"
               + (f"  {'kept under ' + result.sweep.combined_name:>22}  {'collisions':>10}" if full else ""))
    for n in result.names:
        line = f"{n:<{width}}  {summary[n]['nominal_fitness']:8.2f}  {summary[n]['nominal_collisions']:10.2f}"
        if full:
            at = summary[n]["combined"][-1]  # the largest scale
            kept = "n/a" if at["fitness_kept"] is None else f"{at['fitness_kept']:.0%}"
            line += f"  {kept:>22}  {at['mean_collisions']:10.2f}"
        click.echo(line)
    paths = result.write(output)
    click.echo(f"wrote {len(paths)} files to {output}/: " + ", ".join(p.name for p in paths), err=True)


@main.command()
@click.argument("controllers", nargs=-1, required=True)
@click.option("--map-seed", required=True, type=click.IntRange(0), help="Seed of the held-out map to fly on.")
@_task_option()
@with_options(_sim_options(None))
@click.option("-o", "--output", type=click.Path(dir_okay=False),
              help="Figure file (.png, .svg or .pdf; default out/trajectories_<seed>.png).")
@_start_option(" [default: the run folders' when they agree, else wall]")
def trajectories(controllers, map_seed, task, duration, sensor_noise, noise_seed, crash, crash_threshold,
                 sensor_period, output, start):
    """Draw the map with each controller's path, start and collisions marked (thesis Figs. 7-9)."""
    from .comparison import trajectories as fly_all
    from .fileio import save_figure

    output = _figure_output(output or f"out/trajectories_{map_seed}.png")
    fig, episodes = fly_all(list(controllers), map_seed, task=task, duration=duration, sensor_noise=sensor_noise,
                            noise_seed=noise_seed, start=start, **_model(crash, crash_threshold, sensor_period))
    from .tasks import get_task

    for name, ep in episodes.items():
        m = ep.metrics
        how = get_task(ep.settings["task"]).summary_line(m, brief=True)
        click.echo(f"{name}: fitness {m['fitness']:.2f}, collisions {m['collisions']}, {how}")
    save_figure(fig, output, dpi=120)
    click.echo(f"wrote {output}", err=True)


@main.command()
@click.argument("controllers", nargs=-1, required=True)
@click.option("--map-seed", type=int, help="Fly on the random room with this seed (default 0).")
@click.option("--map", "map_file", type=click.Path(dir_okay=False), help="Fly on this map file (.json).")
@_task_option()
@with_options(_sim_options(None))
@click.option("-o", "--output", default="replay.html", show_default=True, type=click.Path(dir_okay=False),
              help="The HTML page to write.")
@_start_option(" A --map file keeps its own start.")
def replay(controllers, map_seed, map_file, task, duration, sensor_noise, noise_seed, crash, crash_threshold,
           sensor_period, output, start):
    """One offline HTML page replaying CONTROLLERS side by side on one map: time slider and play button,
    the readings and command at each tick, a tree's diagram with its active branch (docs/replay.md)."""
    from .replay import write_replay
    from .world import load_map

    if map_seed is not None and map_file:
        raise GebtError("choose one of --map-seed and --map")
    if map_seed is not None and map_seed < 0:
        raise GebtError(f"--map-seed must be 0 or more, not {map_seed}")
    m = load_map(map_file) if map_file else (0 if map_seed is None else map_seed)
    if start is not None and map_file:
        raise GebtError("--start places the start of a generated map (--map-seed); a --map file has its own")
    path = write_replay(list(controllers), output, m, task=task, duration=duration, sensor_noise=sensor_noise,
                        noise_seed=noise_seed, start=start, **_model(crash, crash_threshold, sensor_period))
    click.echo(f"wrote {path}", err=True)


@main.command()
@click.argument("run", type=click.Path(file_okay=False))
@click.option("--maps", default=100, type=click.IntRange(1), show_default=True,
              help="Held-out maps for the comparison.")
@click.option("--map-seed", default=0, type=click.IntRange(0), show_default=True,
              help="Seed of the first held-out map.")
@click.option("--duration", type=click.FloatRange(0, min_open=True),
              help="Episode length in seconds (default: the run's).")
@with_options(_model_options(from_run=True))
@click.option("--resamples", default=100_000, type=click.IntRange(1), show_default=True, help="Bootstrap resamples.")
@click.option("-o", "--output", type=click.Path(dir_okay=False), help="HTML file (default RUN/report.html).")
@click.option("--task", type=_TaskChoice(), default=None,
              help="The task the run must be of [default: the run's, from its config.toml].")
def report(run, maps, map_seed, duration, crash, crash_threshold, sensor_period, resamples, output, task):
    """One self-contained HTML report of an evolve run folder: config, fitness curve, best tree, and a
    held-out comparison of its best tree against `baseline` (and `sgba`)."""
    from .report import write_report
    from .tasks import infer_task

    if task is not None and Path(run).is_dir():
        infer_task(task, [run])
    path = write_report(run, output, maps=maps, map_seed=map_seed, duration=duration, n_resamples=resamples,
                        **_model(crash, crash_threshold, sensor_period))
    click.echo(f"wrote {path}", err=True)



# --- export commands (export, import, transform) -----------------------------------------------------------


def _export_tree_name(tree: str, name: str | None) -> str:
    from .export import identifier

    return name if name is not None else identifier(Path(tree).stem)


def _export_write_files(files: dict, folder: Path) -> None:
    """Write every file (all texts are made before the first write, so a refusal leaves nothing behind)."""
    from .fileio import write_text

    if folder.exists() and not folder.is_dir():
        raise GebtError(f"{folder}: exists and is not a directory")
    for filename, text in files.items():
        write_text(folder / filename, text)
        click.echo(f"wrote {folder / filename}", err=True)


@main.command("export")
@click.argument("tree")
@click.option("--to", "fmt", required=True, help="btcpp (BehaviorTree.CPP v4 / Groot2 XML), pytrees (a py_trees "
              "Python module), dot (Graphviz), or c (C99 + Crazyflie app).")
@click.option("-o", "--output", type=click.Path(), help="Write here (default: print). For c: a directory gets a "
              "complete Crazyflie app; a NAME.c path gets NAME.c and NAME.h only.")
@click.option("--name", help="Tree ID / graph / C file name (default: from TREE's file name).")
@_task_option("read the tree in (navigation: the exploration sensors)")
@_sensors_option
def export_(tree, fmt, output, name, task, sensor_set):
    """Export TREE (a .bt file, a run folder or `baseline`) to another tool's format (docs/export.md)."""
    from . import export as X
    from .fileio import write_text
    from .trees import load_tree

    if fmt not in X.FORMATS:
        raise GebtError(f"unknown export format '{fmt}' (known: {', '.join(X.FORMATS)})")
    sensors = _sensor_set(sensor_set, task, [tree])
    node = load_tree(tree, sensors)
    if fmt == "c":
        if not output:
            raise GebtError("the C export writes several files: give -o DIR (a Crazyflie app) or -o NAME.c")
        out = Path(output)
        if out.suffix == ".c":
            cname = out.stem
            if name is not None and name != cname:
                raise GebtError(f"--name {name} and -o {output} name the C files differently; give one")
            if X.identifier(cname) != cname:
                raise GebtError(f"{output}: the C file name must be an identifier (a letter, then letters, "
                                "digits or '_'), as it names the header too")
            header, source = X.to_c(node, sensors, cname)
            _export_write_files({f"{cname}.h": header, f"{cname}.c": source}, out.parent)
        else:
            _export_write_files(X.crazyflie_app(node, sensors, _export_tree_name(tree, name)), out)
        return
    tname = _export_tree_name(tree, name)
    if fmt == "btcpp":
        text = X.to_btcpp(node, sensors, tree_id=tname)
    elif fmt == "pytrees":
        text = X.to_pytrees(node, sensors, name=tname)
    else:
        text = X.to_dot(node, sensors, name=tname)
    if output:
        write_text(output, text)
        click.echo(f"wrote {output}", err=True)
    else:
        click.echo(text, nl=False)


@main.command("import")
@click.argument("xml_file", metavar="FILE.xml")
@click.option("-o", "--output", type=click.Path(dir_okay=False), help="Write the .bt file here (default: print).")
@_task_option("read the tree in (navigation: the exploration sensors)")
@_sensors_option
def import_(xml_file, output, task, sensor_set):
    """Read a BehaviorTree.CPP v4 XML file (as `gebt export --to btcpp` or the library writes it) into a .bt tree."""
    from .export import from_btcpp
    from .trees import format_tree, save_tree

    sensors = _sensor_set(sensor_set, task)
    from .fileio import read_text

    text = read_text(xml_file, "BehaviorTree.CPP XML file")
    node = from_btcpp(text, sensors, source=xml_file)
    if output:
        save_tree(node, output, sensors, header=f"imported from {xml_file}")
        click.echo(f"wrote {output}", err=True)
    else:
        click.echo(format_tree(node, sensors), nl=False)


@main.command("transform")
@click.argument("tree")
@click.option("--threshold-offset", type=float, default=0.0, show_default=True, metavar="M",
              help="Add M metres to every distance-sensor threshold (the real drone reacts late).")
@click.option("--min-threshold", type=float, default=None, metavar="M",
              help="Raise distance-sensor thresholds below M metres to M.")
@click.option("--yaw-scale", type=float, default=1.0, show_default=True, metavar="K",
              help="Multiply every action's yaw rate by K.")
@click.option("--corner-yaw-scale", type=float, default=1.0, show_default=True, metavar="K",
              help="Multiply the yaw rate of outer-corner actions (after a 'd_left > t', t >= 0, in "
                   "their sequence) by K; the thesis used 2.")
@click.option("--speed-scale", type=float, default=1.0, show_default=True, metavar="K",
              help="Multiply every action's speed by K.")
@click.option("-o", "--output", type=click.Path(dir_okay=False), help="Write the .bt file here (default: print).")
@_task_option("read the tree in (navigation: the exploration sensors)")
@_sensors_option
def transform_(tree, threshold_offset, min_threshold, yaw_scale, corner_yaw_scale, speed_scale, output, task,
               sensor_set):
    """Apply the reality-gap adjustments of thesis IV-A to TREE and print or write the result (docs/crazyflie.md)."""
    from .transform import transform
    from .trees import load_tree, save_tree, tree_file_text

    sensors = _sensor_set(sensor_set, task, [tree])
    node = transform(load_tree(tree, sensors), threshold_offset=threshold_offset, min_threshold=min_threshold,
                     yaw_scale=yaw_scale, speed_scale=speed_scale, corner_yaw_scale=corner_yaw_scale,
                     sensors=sensors)
    options = (f"threshold_offset={threshold_offset} min_threshold={min_threshold} yaw_scale={yaw_scale} "
               f"corner_yaw_scale={corner_yaw_scale} speed_scale={speed_scale}")
    header = f"{tree}, transformed for the reality gap: {options}"
    if output:
        save_tree(node, output, sensors, header=header)
        click.echo(f"wrote {output}", err=True)
    else:
        click.echo(tree_file_text(node, sensors, header), nl=False)


def run():
    """The `gebt` program: `main`, then an exit that skips the interpreter's teardown. After a run that
    teardown (garbage-collecting numba's and matplotlib's objects, freeing every module) took 0.3-0.5 s, a
    tenth of a warm `gebt evolve`, for memory the process hands back anyway. What of it can matter is done
    first: Python's exit handlers (logging, multiprocessing, temporary folders) and the streams' buffers; and
    while a thread that is not a daemon still runs, the exit is Python's own, which waits for it."""
    import gc

    # the modules just imported live until the exit: the collector need not walk them again in every full
    # collection of the command
    gc.freeze()
    try:
        main()
        code = 0
    except SystemExit as e:
        code = e.code
    import threading

    if any(t.is_alive() and not t.daemon for t in threading.enumerate() if t is not threading.main_thread()):
        sys.exit(code)
    if code is not None and not isinstance(code, int):  # sys.exit("message"), as Python prints it
        print(code, file=sys.stderr)
        code = 1
    import atexit

    atexit._run_exitfuncs()
    for stream in (sys.stdout, sys.stderr):
        try:
            stream.flush()
        except (OSError, ValueError):  # a closed pipe or stream: Python's own exit would lose the text too
            pass
    try:  # and what C libraries wrote through stdio, which the C library's own exit flushes
        import ctypes

        ctypes.CDLL(None).fflush(None)
    except (OSError, AttributeError, TypeError):  # no C library to load by that name (Windows)
        pass
    os._exit(code or 0)


if __name__ == "__main__":
    run()
