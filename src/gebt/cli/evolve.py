"""The evolution commands and what reads their runs: evolve, study, plot-evolution, compare, robustness
and report."""

from __future__ import annotations

import sys
from pathlib import Path

import click

from ..errors import GebtError
from .base import (PERTURB_HELP, _LazyHelp, _TaskChoice, _cluster_options, _figure_output, _flag_error, _interrupted,
                   _model, _model_options, _setting_type, _sim_options, _start_option, _task_option, main,
                   with_options)


# --- evolution commands (evolve, plot-evolution) -----------------------------------------------------------

def _evolve_options(f):
    """One option a setting, in EvolveConfig's order, with the help, bounds and choices its field's metadata
    gives (the bounds a flag alone can be checked against, so the error names the flag; EvolveConfig.validate
    checks them again, and the bounds that depend on other settings, for config files and Python callers).
    Their default None leaves a setting to the config file, else EvolveConfig's default."""
    import dataclasses

    from ..evolution import EvolveConfig

    for fld in reversed(dataclasses.fields(EvolveConfig)):
        flag, text = "--" + fld.name.replace("_", "-"), fld.metadata["help"]
        if isinstance(fld.default, bool):
            f = click.option(f"{flag}/--no-{flag[2:]}", fld.name, default=None,
                             help=f"{text} [default: {'on' if fld.default else 'off'}]")(f)
        else:
            default = fld.metadata.get("default_help", fld.default)
            shown = f" [default: {default}]" if default != "" and "[default:" not in text else ""
            more = {"cls": _LazyHelp, "more": fld.metadata["more_help"]} if "more_help" in fld.metadata else {}
            f = click.option(flag, fld.name, type=_setting_type(fld), default=None, help=f"{text}{shown}", **more)(f)
    return f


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
    from ..evolution import make_mapper
    from ..trees import format_tree, load_tree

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

    from ..evolution import EvolveConfig, FolderInUse, evolve as run_evolution, is_run_config, run_status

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
            from ..tasks import get_task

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
    from ..sim.distributed import dask_batch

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
    from ..study import study as run_study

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
    from ..evolution import read_logbook
    from ..fileio import save_figure
    from ..views.plots import evolution_figure
    from ..tasks import resolve_task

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

    from ..comparison import compare as run_compare
    from ..comparison import summary_tables

    from ..sim.distributed import dask_batch

    from ..evolution import DeferredInterrupt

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
    with DeferredInterrupt() as interrupt:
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
    from ..sim.distributed import dask_batch
    from ..robustness import robustness as run_robustness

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
    from ..views.report import write_report
    from ..tasks import infer_task

    if task is not None and Path(run).is_dir():
        infer_task(task, [run])
    path = write_report(run, output, maps=maps, map_seed=map_seed, duration=duration, n_resamples=resamples,
                        **_model(crash, crash_threshold, sensor_period))
    click.echo(f"wrote {path}", err=True)
