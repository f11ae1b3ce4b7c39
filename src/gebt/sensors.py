"""The sensor sets a behavior tree can read: names (for the `.bt` format) and threshold ranges (for the grammar).

A tree stores a condition's sensor as an index into its sensor set; the set gives it a name and the range the
grammar maps threshold codons into (SPEC 3 and 11). A task may offer several sets (`Task.sensor_sets`); the
navigation task's are the thesis's seven (`exploration`) and `extended`, which adds a filtered RSSI level and
a returning flag. Its sets also say how `rssi_direction` is computed (`rssi_rule`, `rssi_window`;
docs/navigation.md#the-rssi-sensors): the kernel reads those from `gebt.tasks.navigation.sensing_row`. A set
of another rule or window keeps its name (a run records all three).
"""

from __future__ import annotations

from dataclasses import dataclass, replace


@dataclass(frozen=True)
class Sensor:
    name: str
    lo: float
    hi: float
    signed: bool  # signed ranges are symmetric (-hi..hi) and codon n/2 maps to exactly zero
    unit: str = "m"  # of its readings and thresholds ("" for directions and flags)

    @property
    def distance(self) -> bool:
        """A range reading (m, unsigned): what the reality-gap adjustments (gebt.transform) move."""
        return self.unit == "m" and not self.signed


@dataclass(frozen=True)
class SensorSet:
    name: str
    sensors: tuple[Sensor, ...]
    rssi_rule: str = ""  # navigation sets: rssi_direction's rule, "second-difference" or "first-difference"
    rssi_window: float = 0.0  # s: the span of each of the means the rule compares, and of rssi_level's mean

    def with_rssi(self, rule: str | None = None, window: float | None = None) -> "SensorSet":
        """This set with another RSSI rule or window (None: this set's)."""
        return replace(self, rssi_rule=self.rssi_rule if rule is None else rule,
                       rssi_window=self.rssi_window if window is None else float(window))

    def describe(self) -> str:
        """The set's name, with its RSSI rule and window when it has them."""
        if not self.rssi_rule:
            return self.name
        return f"{self.name} (rssi_direction: {self.rssi_rule}, {self.rssi_window:g} s)"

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

_THESIS_SEVEN = (
    _distance("front"),
    _distance("left"),
    _distance("right"),
    _change("d_left"),
    _change("d_right"),
    Sensor("rssi_direction", -1.0, 1.0, True, ""),
    Sensor("wall_direction", -1.0, 1.0, True, ""),
)

# the thesis's seven, its RSSI_direction the second difference of 1 s means (SPEC 11)
EXPLORATION = SensorSet("exploration", _THESIS_SEVEN, "second-difference", 1.0)

# issue 23: the seven (their indices kept, so a thesis tree reads the same here), rssi_direction the sign of
# the first difference of two 2 s means (the window tools/rssi_bearing.py measured best against the next
# second's change of distance), then the mean RSSI of the last 2 s in dBm (about 0.3 m to 30 m through walls)
# and 0 while exploring, 1 while returning
EXTENDED = SensorSet(
    "extended",
    (*_THESIS_SEVEN, Sensor("rssi_level", -80.0, -30.0, False, "dBm"), Sensor("returning", 0.0, 1.0, False, "")),
    "first-difference", 2.0,
)

SENSOR_SETS = {s.name: s for s in (WALL_FOLLOWING, EXPLORATION, EXTENDED)}

# The command an action writes: speed in m/s (unsigned) and yaw rate in rad/s (signed), SPEC 6.
SPEED_RANGE = (0.0, 0.5)
YAW_RANGE = (-2.0, 2.0)
