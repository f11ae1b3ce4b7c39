"""The flying commands: map, simulate, flight (Crazyflie logs), trajectories and replay."""

from __future__ import annotations

from pathlib import Path

import click

from ..errors import GebtError
from .base import (PERTURB_HELP, _TaskChoice, _figure_output, _model, _sim_options, _start_option, _task_option, main,
                  with_options)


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
    from ..tasks import get_task
    from ..world import save_map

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
        from ..fileio import save_figure
        from ..views.plots import map_figure

        save_figure(map_figure(m), output, dpi=120)
    else:
        click.echo("\n".join(t.describe_map(m)))
        return
    click.echo(f"wrote {output}", err=True)


def _empty_map(task):
    """--empty: the empty room of `task` (None: the default task's)."""
    from ..tasks import get_task
    from ..world import DEFAULT_TASK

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
    from ..sim.simulation import fly
    from ..tasks import infer_start, resolve_task
    from ..world import load_map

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
    if log_csv:  # first: a log path it cannot write leaves no episode files behind
        from ..fileio import write_text
        from ..flight import flight_log_csv

        write_text(log_csv, flight_log_csv(episode))
        click.echo(f"wrote {log_csv}", err=True)
    written = episode.write(output, gif=gif, map_file=map_file)
    mt = episode.metrics
    how = task.summary_line(mt)
    click.echo(f"{episode.controller} on {episode.map.generator}"
               f"{'' if episode.map.seed is None else f' seed {episode.map.seed}'}, "
               f"{episode.settings['duration']:g} s: "
               f"fitness {mt['fitness']:.3f}, collisions {mt['collisions']}, {how}")
    click.echo(f"wrote {Path(output)}/{', '.join(written)}", err=True)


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
    from ..fileio import save_figure, write_json, write_text
    from ..flight import read_flight_log, replay_commands, summarize
    from ..views.plots import flight_figure
    from ..tasks import get_task
    from ..world import load_map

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
        from ..controllers import BTController, resolve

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
    from ..comparison import trajectories as fly_all
    from ..fileio import save_figure

    output = _figure_output(output or f"out/trajectories_{map_seed}.png")
    fig, episodes = fly_all(list(controllers), map_seed, task=task, duration=duration, sensor_noise=sensor_noise,
                            noise_seed=noise_seed, start=start, **_model(crash, crash_threshold, sensor_period))
    from ..tasks import get_task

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
    from ..views.replay import write_replay
    from ..world import load_map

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
