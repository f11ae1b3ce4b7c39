"""What a sensor set is: names (for the `.bt` format) and threshold ranges (for the grammar); and the sets
every registered task reads, by name (`SENSOR_SETS`).

A tree stores a condition's sensor as an index into its sensor set; the set gives it a name and the range the
grammar maps threshold codons into (SPEC 3 and 11). Each task module defines its sets (`Task.sensor_sets`):
wall-following's four in gebt.tasks.wall_following; navigation's, the thesis's seven (`exploration`) and
`extended`, which adds a filtered RSSI level and a returning flag, in gebt.tasks.navigation. Registering a task
(gebt.tasks.register_task) makes its sets known by name, so a task defined outside gebt brings its own. A
navigation set also says how `rssi_direction` is computed (`rssi_rule`, `rssi_window`;
docs/navigation.md#the-rssi-sensors): the kernel reads those from `gebt.tasks.navigation.sensing_row`. A set
of another rule or window keeps its name (a run records all three). `WALL_FOLLOWING`, `EXPLORATION` and
`EXTENDED` are still read from here (their old import path).
"""

from __future__ import annotations

from dataclasses import dataclass, replace

from .errors import GebtError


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


def range_sensor(name: str) -> Sensor:
    """A ranger's distance reading, thresholds in [0, 2.55] m (SPEC 3)."""
    return Sensor(name, 0.0, 2.55, False)


def change_sensor(name: str) -> Sensor:
    """A reading's change over ten ticks (as d_left), thresholds in [-1.28, 1.28] m (SPEC 3)."""
    return Sensor(name, -1.28, 1.28, True)


# every registered task's sensor sets by name, in registration order (gebt.tasks.register_task fills it);
# served as SENSOR_SETS once gebt.tasks has registered the built-in tasks
_SENSOR_SETS: dict[str, SensorSet] = {}
_OWNERS: dict[str, list[str]] = {}  # set name -> the registered tasks that read it


def add_sensor_sets(task: str, sets) -> None:
    """Make the sensor sets of the task named `task` known by name (`# sensors:` lines, --sensors, run
    folders); GebtError, nothing added, when a set's name is another set's (other sensors). A set of another
    RSSI rule or window keeps its name: the first registered is kept."""
    for s in sets:
        known = _SENSOR_SETS.get(s.name)
        if known is not None and known.sensors != s.sensors:
            raise GebtError(f"task {task!r}: a sensor set named {s.name!r} is already "
                            f"{', '.join(_OWNERS[s.name])}'s, with other sensors")
    for s in sets:
        _SENSOR_SETS.setdefault(s.name, s)
        if task not in _OWNERS.setdefault(s.name, []):
            _OWNERS[s.name].append(task)


def remove_sensor_sets(task: str) -> None:
    """Forget the sets only the task named `task` read (gebt.tasks.unregister_task)."""
    for name in list(_OWNERS):
        if task in _OWNERS[name]:
            _OWNERS[name].remove(task)
        if not _OWNERS[name]:
            del _OWNERS[name], _SENSOR_SETS[name]


# the built-in tasks' sets, which moved to their task modules (gebt.tasks.wall_following, .navigation)
_MOVED = {"WALL_FOLLOWING": "wall_following", "EXPLORATION": "navigation", "EXTENDED": "navigation"}


def __getattr__(name):
    # imported on use: the task modules import this one
    if name == "SENSOR_SETS":
        from . import tasks  # noqa: F401  (registering the built-in tasks fills it)

        return _SENSOR_SETS
    if name in _MOVED:
        import importlib

        return getattr(importlib.import_module(f".tasks.{_MOVED[name]}", __package__), name)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


# The command an action writes: speed in m/s (unsigned) and yaw rate in rad/s (signed), SPEC 6.
SPEED_RANGE = (0.0, 0.5)
YAW_RANGE = (-2.0, 2.0)

__all__ = ["EXPLORATION", "EXTENDED", "SENSOR_SETS", "SPEED_RANGE", "Sensor", "SensorSet", "WALL_FOLLOWING",
           "YAW_RANGE", "add_sensor_sets", "change_sensor", "range_sensor", "remove_sensor_sets"]
