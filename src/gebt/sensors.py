"""The sensor sets a behavior tree can read: names (for the `.bt` format) and threshold ranges (for the grammar).

A tree stores a condition's sensor as an index into its task's sensor set; the set gives it a name and the
range the grammar maps threshold codons into (SPEC 3 and 11).
"""

from __future__ import annotations

from dataclasses import dataclass


@dataclass(frozen=True)
class Sensor:
    name: str
    lo: float
    hi: float
    signed: bool  # signed ranges are symmetric (-hi..hi) and codon n/2 maps to exactly zero


@dataclass(frozen=True)
class SensorSet:
    name: str
    sensors: tuple[Sensor, ...]

    @property
    def names(self) -> tuple[str, ...]:
        return tuple(s.name for s in self.sensors)

    def __len__(self) -> int:
        return len(self.sensors)

    def __getitem__(self, i: int) -> Sensor:
        return self.sensors[i]

    def index(self, name: str) -> int:
        return self.names.index(name)


def _distance(name: str) -> Sensor:
    return Sensor(name, 0.0, 2.55, False)


def _change(name: str) -> Sensor:
    return Sensor(name, -1.28, 1.28, True)


WALL_FOLLOWING = SensorSet(
    "wall-following", (_distance("front"), _distance("left"), _distance("right"), _change("d_left"))
)

EXPLORATION = SensorSet(
    "exploration",
    (
        _distance("front"),
        _distance("left"),
        _distance("right"),
        _change("d_left"),
        _change("d_right"),
        Sensor("rssi_direction", -1.0, 1.0, True),
        Sensor("wall_direction", -1.0, 1.0, True),
    ),
)

SENSOR_SETS = {s.name: s for s in (WALL_FOLLOWING, EXPLORATION)}

# The command an action writes: speed in m/s (unsigned) and yaw rate in rad/s (signed), SPEC 6.
SPEED_RANGE = (0.0, 0.5)
YAW_RANGE = (-2.0, 2.0)
