"""Progress on stderr for the long jobs (evolve, compare, study): one rich display, or nothing at all.

A `Progress` is a context manager over rich's progress display, built from column names so that a caller
imports no rich: "bar", "count" (done / total), "remaining" (time left), "elapsed", and any other text
(rich's format fields such as "{task.description}" or "{task.fields[stats]}"). Disabled, it draws nothing
and imports nothing; stdout is never touched (it keeps the results). Who decides when to show it: the caller
(evolve: a terminal or notebook by default, `show_progress`; compare: only on a terminal; study: when asked).
"""

from __future__ import annotations


def show_progress() -> bool:
    """The library's default: a progress display where someone watches (a terminal or a notebook on stderr)."""
    import random

    # rich draws from the global random stream when first imported (rich.style's id counter); a library call
    # leaves its caller's stream as it found it
    state = random.getstate()
    from rich.console import Console

    random.setstate(state)

    console = Console(stderr=True)
    return console.is_terminal or console.is_jupyter


class Progress:
    """Bars on stderr, one a task (`add`), with the `columns` named; nothing when not `enabled`.

    `transient`: the bars vanish at the end; `refresh_per_second`: how often rich redraws (each redraw costs
    the caller's Python thread a little)."""

    def __init__(self, enabled: bool, columns: tuple[str, ...], transient: bool = False,
                 refresh_per_second: float = 10):
        self.enabled, self.columns = enabled, columns
        self.transient, self.refresh_per_second = transient, refresh_per_second
        self.display = None

    def __enter__(self):
        if self.enabled:
            from rich.console import Console
            from rich.progress import BarColumn, MofNCompleteColumn, TextColumn, TimeElapsedColumn, TimeRemainingColumn
            from rich.progress import Progress as RichProgress

            named = {"bar": BarColumn, "count": MofNCompleteColumn, "remaining": TimeRemainingColumn,
                     "elapsed": TimeElapsedColumn}
            columns = [named[c]() if c in named else TextColumn(c) for c in self.columns]
            self.display = RichProgress(*columns, console=Console(stderr=True), transient=self.transient,
                                        refresh_per_second=self.refresh_per_second)
            self.display.__enter__()
        return self

    @property
    def shown(self) -> bool:
        return self.display is not None

    def add(self, description: str, total: int, completed: int = 0, **fields):
        """A new bar; its id (None when nothing is shown)."""
        if self.display is not None:
            return self.display.add_task(description, total=total, completed=completed, **fields)
        return None

    def advance(self, task, n: int = 1, **fields):
        if self.display is not None:
            self.display.update(task, advance=n, **fields)

    def update(self, task, **fields):
        if self.display is not None:
            self.display.update(task, **fields)

    def print(self, text: str):
        """A line of its own above the bars (a log that keeps only the bars' last state still has it)."""
        if self.display is not None:
            self.display.console.print(text)

    def __exit__(self, *exc):
        if self.display is not None:
            self.display.__exit__(*exc)
        return False
