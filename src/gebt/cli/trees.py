"""The tree commands: decode, encode, show, and export, import, transform (other tools' formats and the
reality-gap adjustments)."""

from __future__ import annotations

from pathlib import Path

import click

from ..errors import GebtError
from .base import (_LazyChoice, _figure_output, _sensor_set, _sensors_option, _setting, _task_option, main,
                   with_options)


def _mapper(genome_bits: int, codon_bits: int, grammar: str | None, sensors):
    from ..grammar import DEFAULT_GRAMMAR, Grammar
    from ..mapping import Mapper

    return Mapper(Grammar.load(grammar) if grammar else DEFAULT_GRAMMAR, sensors, genome_bits=genome_bits,
                  codon_bits=codon_bits)


def _genome_option(name: str):
    """A genome-layout option as EvolveConfig's setting says it (its default and help)."""
    fld = _setting(name)
    return click.option("--" + name.replace("_", "-"), default=fld.default, show_default=True,
                        help=fld.metadata["help"])


genome_options = [
    _genome_option("genome_bits"),
    _genome_option("codon_bits"),
    click.option("--grammar", type=click.Path(dir_okay=False), help="A grammar file (default: Table I)."),
]


@main.command()
@click.argument("genotype", type=click.Path(dir_okay=False, allow_dash=True))
@with_options(genome_options)
@_task_option("decode for (its sensors: the grammar's sensor choices)")
@_sensors_option
def decode(genotype, genome_bits, codon_bits, grammar, task, sensor_set):
    """Print the tree a genotype file (0/1 characters; - reads standard input) decodes to, in .bt format. A
    file `gebt encode` wrote for the navigation task names its sensors, and decodes over them."""
    from ..mapping import check_genotype_length, read_genotype_file
    from ..trees import format_tree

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
    from ..fileio import write_text
    from ..mapping import format_genotype
    from ..trees import load_tree

    sensors = _sensor_set(sensor_set, task, [tree])
    mapper = _mapper(genome_bits, codon_bits, grammar, sensors)
    text = format_genotype(mapper.encode(load_tree(tree, sensors), seed=seed))
    from ..sensors import WALL_FOLLOWING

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
    from ..trees import format_tree, load_tree, size

    sensors = _sensor_set(sensor_set, task, [tree])
    node = load_tree(tree, sensors)
    click.echo(format_tree(node, sensors), nl=False)
    if output:
        from ..fileio import save_figure
        from ..views.plots import tree_figure

        _figure_output(output, what="the diagram")
        save_figure(tree_figure(node, sensors, title=f"{tree} ({size(node)} nodes)"), output, dpi=120)
        click.echo(f"wrote {output}", err=True)


# --- export commands (export, import, transform) -----------------------------------------------------------


def _export_tree_name(tree: str, name: str | None) -> str:
    from ..export import identifier

    return name if name is not None else identifier(Path(tree).stem)


def _export_write_files(files: dict, folder: Path) -> None:
    """Write every file (all texts are made before the first write, so a refusal leaves nothing behind)."""
    from ..fileio import write_text

    if folder.exists() and not folder.is_dir():
        raise GebtError(f"{folder}: exists and is not a directory")
    for filename, text in files.items():
        write_text(folder / filename, text)
        click.echo(f"wrote {folder / filename}", err=True)


def _export_targets():
    from ..export import FORMATS  # one module a target (gebt.export)

    return FORMATS


@main.command("export")
@click.argument("tree")
@click.option("--to", "fmt", required=True, type=_LazyChoice(_export_targets),
              help="btcpp (BehaviorTree.CPP v4 / Groot2 XML), pytrees (a py_trees Python module), dot (Graphviz), "
                   "or c (C99 + Crazyflie app).")
@click.option("-o", "--output", type=click.Path(), help="Write here (default: print). For c: a directory gets a "
              "complete Crazyflie app; a NAME.c path gets NAME.c and NAME.h only.")
@click.option("--name", help="Tree ID / graph / C file name (default: from TREE's file name).")
@_task_option("read the tree in (navigation: the exploration sensors)")
@_sensors_option
def export_(tree, fmt, output, name, task, sensor_set):
    """Export TREE (a .bt file, a run folder or `baseline`) to another tool's format (docs/export.md)."""
    from .. import export
    from ..fileio import write_text
    from ..trees import load_tree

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
            if export.identifier(cname) != cname:
                raise GebtError(f"{output}: the C file name must be an identifier (a letter, then letters, "
                                "digits or '_'), as it names the header too")
            header, source = export.to_c(node, sensors, cname)
            _export_write_files({f"{cname}.h": header, f"{cname}.c": source}, out.parent)
        else:
            _export_write_files(export.crazyflie_app(node, sensors, _export_tree_name(tree, name)), out)
        return
    tname = _export_tree_name(tree, name)
    if fmt == "btcpp":
        text = export.to_btcpp(node, sensors, tree_id=tname)
    elif fmt == "pytrees":
        text = export.to_pytrees(node, sensors, name=tname)
    else:
        text = export.to_dot(node, sensors, name=tname)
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
    from ..export import from_btcpp
    from ..trees import format_tree, save_tree

    sensors = _sensor_set(sensor_set, task)
    from ..fileio import read_text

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
    from ..transform import transform
    from ..trees import load_tree, save_tree, tree_file_text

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
