"""`python -m gebt.cli`: the `gebt` program."""

from . import run

run()
