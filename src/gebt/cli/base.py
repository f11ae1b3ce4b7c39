"""What every `gebt` command shares: the group (`main`, its one-line errors and exit codes), the program's
exit (`run`), stdout that outlives its reader, and the options several commands take (tasks, sensor sets,
episodes, the simulator model, start placement, perturbations, clusters, figures)."""

from __future__ import annotations

import os
import sys
from pathlib import Path

import click

from ..errors import GebtError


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


class _LazyChoice(click.Choice):
    """A choice among the names a registry gives (`names()`), read when click needs them: the tasks' registry
    and the export targets load the numba kernel, not wanted at start-up."""

    def __init__(self, names):
        self.names = names
        super().__init__([])

    @property
    def choices(self):
        return tuple(self.names())

    @choices.setter
    def choices(self, _):
        pass


class _LazyHelp(click.Option):
    """An option whose help ends with what a registry gives (`more()`), read when the help is shown: the
    objectives the registered tasks offer load the numba kernel, not wanted at start-up."""

    def __init__(self, *args, more, **kwargs):
        super().__init__(*args, **kwargs)
        self.more = more

    def get_help_record(self, ctx):
        written = self.help
        head, sep, default = written.partition(" [default:")
        self.help = head + self.more() + sep + default
        try:
            return super().get_help_record(ctx)
        finally:
            self.help = written


class _TaskChoice(_LazyChoice):
    """The registered tasks; with `maps`, every task with a map generator (also those the kernel cannot fly
    yet)."""

    def __init__(self, maps: bool = False):
        def names():
            from ..tasks import MAP_GENERATORS, TASKS

            return MAP_GENERATORS if maps else TASKS

        super().__init__(names)


def _setting(name: str):
    """EvolveConfig's field `name`: its default and its metadata (help, bounds, choices)."""
    import dataclasses

    from ..evolution import EvolveConfig

    return next(f for f in dataclasses.fields(EvolveConfig) if f.name == name)


def _setting_type(fld):
    """The click type of a setting: its choices, or its bounds, from its metadata; else its Python type."""
    meta = fld.metadata
    if "choices" in meta:
        return _LazyChoice(meta["choices"]) if callable(meta["choices"]) else click.Choice(meta["choices"])
    kind = type(fld.default)
    if "min" in meta or "max" in meta:
        bounds = click.IntRange if kind is int else click.FloatRange
        return bounds(meta.get("min"), meta.get("max"), min_open=meta.get("min_open", False))
    return kind


def _task_option(what: str = "fly in"):
    """--task for a command that can infer it: from the run folders (and map files) it is given, else
    wall-following (gebt.tasks.infer_task)."""
    return click.option("--task", type=_TaskChoice(), default=None,
                        help=f"The task to {what} [default: the one the run folders given record, else "
                             "wall-following].")


_sensors_option = click.option(
    "--sensors", "sensor_set", default=None, type=_setting_type(_setting("sensors")),
    help="The sensor set the tree reads [default: the one its run folder or its file's '# sensors:' line names, "
         "else the task's].")


def _sensor_set(sensor_set: str | None, task: str | None, trees=()):
    """The sensor set a tree command reads: the one the run folders or `.bt` files among `trees` record, else
    --sensors, else the task's (--task, or the run folders'); without a task, --sensors alone says which
    task's trees these are (else wall-following's). A --sensors of another task, or other than the trees
    record, is refused."""
    from ..sensors import SENSOR_SETS
    from ..tasks import resolve_task, run_sensors, run_task, task_of_sensor_set
    from ..trees import file_sensors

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


def with_options(options):
    def deco(f):
        for opt in reversed(options):
            f = opt(f)
        return f
    return deco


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


def _start_option(what: str = ""):
    start = _setting("start")
    return click.option("--start", "start", type=_setting_type(start), default=None,
                        help=start.metadata["help"] + what)


def _model_options(from_run: bool = False):
    """The simulator-model options (docs/simulator.md), as EvolveConfig's settings say them; with `from_run`
    they default to the run's (None)."""

    def option(name):
        fld = _setting(name)
        return click.option("--" + name.replace("_", "-"), name, type=_setting_type(fld),
                            default=None if from_run else fld.default, show_default=not from_run,
                            help=fld.metadata["help"] + (" [default: the run's]" if from_run else ""))

    return [option("crash"), option("crash_threshold"), option("sensor_period")]


def _model(crash, crash_threshold, sensor_period) -> dict:
    return {"crash": crash, "crash_threshold": crash_threshold, "sensor_period": sensor_period}


PERTURB_HELP = ("Reality-gap perturbations: a preset (crazyflie, none), a TOML file or name=value / name=lo:hi "
                "pairs (docs/simulator.md#perturbations) [default: none].")


def _cluster_options(f):
    """--scheduler / --workers: where the episodes fly (gebt.sim.distributed; default: in this process)."""
    f = click.option("--workers", type=click.IntRange(1),
                     help="Fly on a local Dask cluster of N worker processes, 1 thread each.")(f)
    return click.option("--scheduler", metavar="ADDRESS",
                        help="Fly on the running Dask cluster whose scheduler is at ADDRESS (tcp://host:8786).")(f)


def _flag_error(e: GebtError, given: dict) -> GebtError:
    """A library error about a setting given as a flag, worded with the flag ("elitism must be ..." ->
    "--elitism must be ..."); the library names settings in words (a setting's `words`, else its name's), as
    a config file or Python user knows them."""
    import dataclasses

    from ..evolution import EvolveConfig

    words_of = {f.name: f.metadata.get("words") for f in dataclasses.fields(EvolveConfig)}
    text = str(e)
    for name in given:
        words = words_of.get(name) or name.replace("_", " ")
        if text.startswith(words + " "):
            return GebtError("--" + name.replace("_", "-") + text[len(words):])
    return e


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
