"""The `gebt` command: a thin layer of click commands over the library API.

Every command turns a `GebtError` (bad input, impossible option) or an `OSError` (a path that cannot be read
or written) into a one-line `error: ...` on stderr and exit code 2, with no traceback.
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
        except OSError as e:  # an output path that cannot be written is bad input too, not a crash
            where = f"{e.filename}: " if e.filename else ""
            click.echo(f"error: {where}{e.strerror or e}", err=True)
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


# --- evolution commands (evolve, plot-evolution) -----------------------------------------------------------


# --- analysis commands (compare, trajectories, report) -----------------------------------------------------


# --- export commands (export, import, transform) -----------------------------------------------------------


if __name__ == "__main__":
    main()
