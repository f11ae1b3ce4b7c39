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
