"""The `Task` record every task module fills in."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Callable

from ..sensors import SensorSet
from ..world import Map


@dataclass(frozen=True)
class Task:
    name: str
    sensors: SensorSet
    duration: float  # s, the default episode length
    make_map: Callable[[int], Map]  # seed -> map
    kernel_id: int
    description: str = ""
    metrics: tuple = ()  # the names of the kernel's per-episode task outputs (BatchResult.extra)
    record: tuple = ()  # the extra columns of a recorded trajectory
    # the start placements a task's maps can have, the default first (with several, `make_map(seed, start=...)`
    # takes one), and the one its map files and run folders that name none were made with
    starts: tuple = ("open",)
    recorded_start: str = "open"

    def map(self, seed: int, start: str | None = None) -> Map:
        """The map of this task's generator for `seed`, its start placed as `start` says (None: the default)."""
        start = self.check_start(start)
        return self.make_map(seed, start=start) if len(self.starts) > 1 else self.make_map(seed)

    def check_start(self, start: str | None) -> str:
        """`start` (None: the default placement) checked against this task's placements."""
        if start is None:
            return self.starts[0]
        if start not in self.starts:
            from ..errors import GebtError

            if len(self.starts) == 1:
                raise GebtError(f"the {self.name} task has one start placement, {self.starts[0]}; not {start!r}")
            raise GebtError(f"the start placement must be one of {', '.join(self.starts)}, not {start!r}")
        return start
