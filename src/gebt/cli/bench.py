"""The bench command: kernel, decoding and evolution speed figures."""

from __future__ import annotations


import click

from ..errors import GebtError
from .base import _TaskChoice, _model, _model_options, _setting, _setting_type, main, with_options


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
@click.option("--sensors", "sensor_set", type=_setting_type(_setting("sensors")), default=None,
              help="The sensor set the task's batch reads (mutants of that set's baseline); another than the task's "
                   "default also flies the default set's batch, for their cost ratio per agent-step [default: the "
                   "task's].")
def bench(n_trees, n_maps, duration, task, threads, crash, crash_threshold, sensor_period, decode, with_evolve,
          workers, objectives, perturb, sensor_set):
    """Measure the kernel (agent-steps per second, a thesis-size batch), decoding and whole evolutions."""
    import os

    from ..bench import decode_figures, evolve_figures, format_figures, kernel_figures

    from ..tasks import get_task
    from ..world import DEFAULT_TASK

    model = _model(crash, crash_threshold, sensor_period)
    t = get_task(task)
    if (workers or perturb) and task != DEFAULT_TASK:  # those benches fly the default task's batch
        raise GebtError(f"--{'workers' if workers else 'perturb'} measures the wall-following batch only; "
                        "leave out --task")
    if workers:
        from ..bench import distributed_figures, format_distributed

        click.echo(format_distributed(distributed_figures(workers, n_trees, n_maps, duration or 300.0, **model)))
        return
    if perturb:
        from ..bench import perturbation_figures

        f = perturbation_figures(perturb, n_trees, n_maps, duration or 300.0, threads=threads or 1, **model)
        click.echo(f"perturbation {f['perturb']}: {f['agent_steps']:,} agent-steps a batch, {f['rounds']} rounds "
                   f"alternating, {f['threads']} thread(s); million agent-steps per CPU-second, best / median:")
        click.echo(f"nominal    {f['nominal_best'] / 1e6:.3g} / {f['nominal_median'] / 1e6:.3g}")
        click.echo(f"perturbed  {f['perturbed_best'] / 1e6:.3g} / {f['perturbed_median'] / 1e6:.3g}")
        click.echo(f"perturbed / nominal  {f['ratio_best']:.3f} (best), {f['ratio_median']:.3f} (median)")
        return

    if sensor_set is not None and sensor_set not in [s.name for s in t.sensor_sets]:
        raise GebtError(f"--sensors {sensor_set} is not a sensor set of the {task} task (its sets: "
                        f"{', '.join(s.name for s in t.sensor_sets)})")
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
                   f"{e['generation_loop_outside_kernel_s']:.2f} s, "
                   f"set-up and outputs {e['setup_and_outputs_s']:.2f} s)")
        click.echo(f"evolve peak resident memory {e['peak_rss_mb']:.0f} MB; max fitness {e['first_max']:.2f} -> "
                   f"{e['last_max']:.2f}")
        from ..bench import command_figures

        c = command_figures(threads=threads, objectives=objectives, task=task, **model)
        click.echo(f"evolve as a command ({c['command']}, start-up and exit included): wall {c['wall_s']:.2f} s, "
                   f"kernel calls {c['kernel_s']:.2f} s: {c['ratio']:.2f} x the kernel's time")
    click.echo(f"load average (1, 5, 15 min) {load()}")
