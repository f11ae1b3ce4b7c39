"""The `gebt` command: a thin layer of click commands over the library API.

Every command turns a `GebtError` (bad input, impossible option) into a one-line `error: ...` on stderr and
exit code 2, with no traceback.
"""

from __future__ import annotations

import sys
from pathlib import Path

import click

from .errors import GebtError


class _Group(click.Group):
    def invoke(self, ctx):
        try:
            return super().invoke(ctx)
        except GebtError as e:
            click.echo(f"error: {e}", err=True)
            sys.exit(2)


@click.group(cls=_Group, context_settings={"help_option_names": ["-h", "--help"]})
@click.version_option(package_name="gebt")
def main():
    """Evolve behavior-tree controllers for small drones with grammatical evolution."""


def _mapper(genome_bits: int, codon_bits: int, grammar: str | None):
    from .grammar import DEFAULT_GRAMMAR, Grammar, Mapper

    return Mapper(Grammar.load(grammar) if grammar else DEFAULT_GRAMMAR, genome_bits=genome_bits,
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
@click.argument("genotype", type=click.Path(dir_okay=False))
@with_options(genome_options)
def decode(genotype, genome_bits, codon_bits, grammar):
    """Print the tree a genotype file (0/1 characters) decodes to, in .bt format."""
    from .grammar import read_genotype
    from .trees import format_tree

    mapper = _mapper(genome_bits, codon_bits, grammar)
    decoded = mapper.decode(read_genotype(genotype, genome_bits))
    click.echo(f"# codons used {decoded.codons_used}, wraps {decoded.wraps}, "
               f"completion forced: {'yes' if decoded.forced else 'no'}")
    click.echo(format_tree(decoded.tree), nl=False)


@main.command()
@click.argument("tree")
@click.option("--seed", default=0, show_default=True, help="Seed for redundant codons and the unused tail.")
@click.option("-o", "--output", type=click.Path(dir_okay=False), help="Write the genotype here.")
@with_options(genome_options)
def encode(tree, seed, output, genome_bits, codon_bits, grammar):
    """Write a genotype that decodes to TREE (a .bt file or `baseline`)."""
    from .fileio import write_text
    from .grammar import format_genotype
    from .trees import load_tree

    mapper = _mapper(genome_bits, codon_bits, grammar)
    text = format_genotype(mapper.encode(load_tree(tree), seed=seed))
    if output:
        write_text(output, text)
        click.echo(f"wrote {output}")
    else:
        click.echo(text, nl=False)


@main.command()
@click.argument("tree")
@click.option("-o", "--output", type=click.Path(dir_okay=False), help="Draw the tree to a .png or .svg file.")
def show(tree, output):
    """Print TREE (a .bt file or `baseline`) and optionally draw its diagram."""
    from .trees import format_tree, load_tree, size

    node = load_tree(tree)
    click.echo(format_tree(node), nl=False)
    if output:
        from .fileio import save_figure
        from .plots import tree_figure

        if Path(output).suffix.lower() not in (".png", ".svg"):
            raise GebtError(f"{output}: the diagram is written as .png or .svg")
        save_figure(tree_figure(node, title=f"{tree} ({size(node)} nodes)"), output, dpi=120)
        click.echo(f"wrote {output}", err=True)


# --- simulator commands (map, simulate, bench) -------------------------------------------------------------


@main.command("map")
@click.option("--seed", type=int, help="Seed of the random room (default 0).")
@click.option("--empty", is_flag=True, help="The empty 6 x 6 m room instead of a random one.")
@click.option("-o", "--output", type=click.Path(dir_okay=False),
              help="Draw the map (.png, .svg) or save it (.json); without it, describe it.")
def map_command(seed, empty, output):
    """Draw, save or describe a wall-following map."""
    from .world import empty_room, random_room, save_map

    if empty and seed is not None:
        raise GebtError("--seed and --empty exclude each other")
    if seed is not None and seed < 0:
        raise GebtError(f"--seed must be 0 or more, not {seed}")
    suffix = Path(output).suffix.lower() if output else None
    if output and suffix not in (".png", ".svg", ".json"):
        raise GebtError(f"{output}: a map is written as .json (data) or drawn as .png or .svg")
    m = empty_room() if empty else random_room(0 if seed is None else seed)
    if suffix == ".json":
        save_map(m, output)
    elif output:
        from .fileio import save_figure
        from .plots import map_figure

        save_figure(map_figure(m), output, dpi=120)
    else:
        x, y, psi = m.start
        click.echo(f"{m.generator}{'' if m.seed is None else f' seed {m.seed}'}: {m.width:g} x {m.height:g} m, "
                   f"{len(m.segments)} segments (4 room walls), {len(m.circles)} circles")
        click.echo(f"start x={x:.3f} y={y:.3f} psi={psi:.3f}")
        return
    click.echo(f"wrote {output}")


@main.command()
@click.argument("controller")
@click.option("--map-seed", type=int, help="Fly on the random room with this seed (default 0).")
@click.option("--map", "map_file", type=click.Path(dir_okay=False), help="Fly on this map file (.json).")
@click.option("--empty", is_flag=True, help="Fly in the empty room.")
@click.option("--duration", type=float, help="Episode length in s (default: the task's, 300).")
@click.option("--dt", type=float, default=0.05, show_default=True, help="Time step in s.")
@click.option("--sensor-noise", type=float, default=0.02, show_default=True, help="Ranger noise sigma in m.")
@click.option("--noise-seed", type=int, default=0, show_default=True, help="Seed of the sensor noise.")
@click.option("-o", "--output", type=click.Path(file_okay=False), default="out/simulate", show_default=True,
              help="Folder for trajectory.csv, metrics.json, trajectory.png (and .gif).")
@click.option("--gif", is_flag=True, help="Also write an animation, trajectory.gif.")
@click.option("--trace", is_flag=True, help="Record the controller's state every tick (sgba): a `state` column "
              "in trajectory.csv and the path coloured by state in trajectory.png.")
def simulate(controller, map_seed, map_file, empty, duration, dt, sensor_noise, noise_seed, output, gif, trace):
    """Fly CONTROLLER (`baseline`, `sgba[:key=value,...]` or a .bt file) for one episode and write its
    trajectory and metrics."""
    from .fileio import save_figure, write_json, write_text
    from .plots import save_trajectory_animation, trajectory_figure
    from .simulation import fly
    from .world import empty_room, load_map

    if sum(x is not None and x is not False for x in (map_seed, map_file, empty or None)) > 1:
        raise GebtError("choose one of --map-seed, --map and --empty")
    if map_seed is not None and map_seed < 0:
        raise GebtError(f"--map-seed must be 0 or more, not {map_seed}")
    if noise_seed < 0:
        raise GebtError(f"--noise-seed must be 0 or more, not {noise_seed}")
    m = load_map(map_file) if map_file else empty_room() if empty else (0 if map_seed is None else map_seed)
    episode = fly(controller, m, duration=duration, dt=dt, sensor_noise=sensor_noise, noise_seed=noise_seed,
                  trace=trace)
    out = Path(output)
    if out.exists() and not out.is_dir():
        raise GebtError(f"{out}: exists and is not a folder")
    write_text(out / "trajectory.csv", episode.to_csv())
    write_json(out / "metrics.json", {**episode.settings, "map_file": map_file, **episode.metrics})
    save_figure(trajectory_figure(episode, by_state="state" if trace else None), out / "trajectory.png", dpi=120)
    if gif:
        save_trajectory_animation(episode, out / "trajectory.gif")
    mt = episode.metrics
    lap = "none" if mt["lap_time"] is None else f"{mt['lap_time']:.1f} s"
    click.echo(f"{episode.controller} on {episode.map.generator}"
               f"{'' if episode.map.seed is None else f' seed {episode.map.seed}'}, {episode.settings['duration']:g} s: "
               f"fitness {mt['fitness']:.3f}, collisions {mt['collisions']}, band {mt['band_time']:.1f} s, "
               f"distance {mt['distance']:.1f} m, coverage {mt['coverage']:.1%}, lap {lap}")
    click.echo(f"wrote {out}/trajectory.csv, metrics.json, trajectory.png{', trajectory.gif' if gif else ''}")


@main.command()
@click.option("--trees", "n_trees", type=click.IntRange(1), default=100, show_default=True,
              help="Baseline-derived trees (decoded mutated baseline genotypes).")
@click.option("--maps", "n_maps", type=click.IntRange(1), default=100, show_default=True, help="Random maps.")
@click.option("--duration", type=float, default=300.0, show_default=True, help="Episode length in s.")
@click.option("--threads", type=int, help="Threads (default: all cores).")
def bench(n_trees, n_maps, duration, threads):
    """Measure the simulator kernel: agent-steps per second and the wall time of a thesis-size batch."""
    from .bench import kernel_figures

    f = kernel_figures(n_trees, n_maps, duration, threads=threads)
    click.echo(f"batch: {f['trees']} trees x {f['maps']} maps x {f['duration_s']:g} s = {f['agent_steps']:,} "
               f"agent-steps on {f['threads']} threads")
    click.echo(f"wall time               {f['batch_wall_s']:.2f} s")
    click.echo(f"agent-steps per second  {f['agent_steps_per_s'] / 1e6:.2f} million")
    click.echo(f"per CPU-second          {f['agent_steps_per_cpu_s'] / 1e6:.2f} million "
               f"(CPU time {f['cpu_s']:.2f} s over all threads)")
    click.echo(f"compile / cache load    {f['compile_or_cache_load_s']:.2f} s (import {f['import_s']:.2f} s)")
    click.echo(f"peak resident memory    {f['peak_rss_mb']:.0f} MB")
    click.echo(f"mean fitness            {f['mean_fitness']:.2f} (episodes with a collision: "
               f"{f['collision_share']:.0%})")


# --- evolution commands (evolve, plot-evolution) -----------------------------------------------------------


# --- analysis commands (compare, trajectories, report) -----------------------------------------------------


# --- export commands (export, import, transform) -----------------------------------------------------------


if __name__ == "__main__":
    main()
