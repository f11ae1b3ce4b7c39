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

A module a command family: `base` (the group, its errors and exit, the options several commands share),
`trees`, `fly`, `evolve` and `bench`. `gebt evolve`'s options are made from EvolveConfig's fields (their
help, bounds and choices), so a new setting is written once, in gebt.evolution.config.
"""

from .base import main, run
from . import bench, evolve, fly, trees  # noqa: F401,E402 -- each registers its commands on main

__all__ = ["main", "run"]
