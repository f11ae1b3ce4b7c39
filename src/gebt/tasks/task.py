"""The `Task` record every task module fills in."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Callable

import numpy as np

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
    # the sensor sets its trees can read, the default (`sensors`) first, and the kernel's settings row for one
    # (it checks the set's settings; None: the task's sensors have no settings, the row is empty)
    sensor_sets: tuple = ()  # empty: `sensors` alone
    sensing: Callable[[SensorSet], np.ndarray] | None = None
    hooks: object = None  # its part of the kernel, a gebt.layout.TaskHooks (gebt.kernel flies it)

    def __post_init__(self):
        if not self.sensor_sets:
            object.__setattr__(self, "sensor_sets", (self.sensors,))

    def sensor_set(self, sensors: SensorSet | str | None = None, rssi_rule: str | None = None,
                   rssi_window: float | None = None) -> SensorSet:
        """One of this task's sensor sets, by name or as a SensorSet (None: the default), with its RSSI rule and
        window replaced when given, checked (GebtError naming the problem)."""
        from ..errors import GebtError

        sets = self.sensor_sets
        name = sensors.name if isinstance(sensors, SensorSet) else sensors
        found = next((s for s in sets if s.name == name), None) if name is not None else sets[0]
        if found is None:
            raise GebtError(f"the {self.name} task's sensor sets are {', '.join(s.name for s in sets)}, not {name!r}")
        if isinstance(sensors, SensorSet):
            if sensors.sensors != found.sensors:
                raise GebtError(f"the sensor set {name!r} is not the {self.name} task's")
            found = sensors
        if (rssi_rule is not None or rssi_window is not None) and self.sensing is None:
            raise GebtError(f"the {self.name} task's sensors have no RSSI rule or window")
        out = found.with_rssi(rssi_rule, rssi_window) if self.sensing is not None else found
        self.sensing_row(out)
        return out

    def sensing_row(self, sensors: SensorSet) -> np.ndarray:
        """The kernel's sensing settings for `sensors` (checked), empty for a task without them."""
        return np.zeros(0) if self.sensing is None else self.sensing(sensors)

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
