"""The `Task` interface: everything gebt asks of a task, so that no code outside gebt.tasks asks for a task's name.

A task module fills in the data fields (its sensors, duration, map generator, kernel id, metrics, start
placements and sensor sets) and implements the abstract methods (`describe_map`, `outcome`, `summary_line`:
how its maps and an episode's outcome read); the other methods have defaults, which say nothing more, and a
task overrides those it has more to say in (navigation: its map checks, the coming-home table, the halves of
an episode, its rooms and beacon drawn). Every method is plain
Python: the kernel hooks (njit) live beside it in the task module, as its `hooks` (a gebt.sim.layout.TaskHooks),
which gebt.sim.kernel compiles into the task's copy of its tick loop. Their pure-Python twin, written apart from
them, is the task's `reference` (a `TaskReference`, which gebt.sim.reference's episode flies, so the tests can
compare kernel and reference tick by tick); `sensor_rows` derives the sensor vectors a recorded episode's
controller read (gebt.sim.trace re-ticks a tree over them).
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from dataclasses import dataclass
from typing import Callable

import numpy as np

from ..errors import GebtError
from ..objectives import COMMON
from ..sensors import SensorSet
from ..world import Map

# the summary tables' columns every task shares (terminal, report and summary.json keys), before the task's own
SHARED_SUMMARY_COLUMNS = (("mean", "{:.2f}"), ("median", "{:.2f}"), ("std", "{:.2f}"), ("min", "{:.2f}"),
                          ("max", "{:.2f}"), ("mean_collisions", "{:.2f}"), ("collision_share", "{:.0%}"),
                          ("crash_share", "{:.0%}"))
SHARED_SUMMARY_LEGEND = ("mean_collisions: collisions per episode; collision_share: share of maps with at least one "
                         "collision; crash_share: share of maps with a crash under the crash model (docs/crash.md)")


class TaskReference(ABC):
    """The pure-Python twin of a task's kernel hooks over one episode (made by `Task.reference(m, sensors, dt,
    n_ticks)`), written apart from them: gebt.sim.reference's episode calls it each tick k, in the kernel's order:

    1. `fitness(total, k, weight, front, left, right, x, y, v_tot, theta)` -> the fitness after tick k: `total`
       plus its increment (x `weight`, dt / 0.05) and any unweighted bonus, on the true ranges (m, capped at
       4 m), the pose (x, y) at the tick's start, the speed there v_tot (dm/s) and the angle turned one way
       theta (rad; SPEC 7);
    2. `sense(k, front, left, right, x, y, psi, yaw_step, noise)` -> (the sensor vector the tree reads, the
       task's recorded columns `Task.record` of the tick), from the readings the controller sees, the pose, the
       heading step of the last move (rad, 0 on the first tick) and the map's noise stream (`noise.normal()`:
       the task's draws of the tick, after the rangers'); a beacon task sets `rssi`, the tick's raw sample
       (SGBA's navigator reads it, as the kernel's reads gebt.sim.layout.SENS_RSSI);

    and once after the last tick `finish()` -> (the fitness's end term, the task's metrics `Task.metrics` as a
    dict, None for "never").
    """

    rssi = None  # a beacon task's raw RSSI sample of the tick (dBm), after `sense`

    @abstractmethod
    def fitness(self, total: float, k: int, weight: float, front: float, left: float, right: float, x: float,
                y: float, v_tot: float, theta: float) -> float:
        """The fitness after tick k (1. above)."""

    @abstractmethod
    def sense(self, k: int, front: float, left: float, right: float, x: float, y: float, psi: float,
              yaw_step: float, noise) -> tuple[tuple, tuple]:
        """(sensor vector, recorded columns) of tick k (2. above)."""

    def finish(self) -> tuple[float, dict]:
        """(end term, metrics): none by default."""
        return 0.0, {}


@dataclass(frozen=True)
class Task(ABC):
    """What a controller is asked to do: one instance per task module, registered with
    `gebt.tasks.register_task`.

    Data (fields, read by the simulator, the kernel and the commands):

    * `name`: the task's name (`--task`, config.toml's `task`, a map file's `task`)
    * `sensors`: its default sensor set (gebt.sensors); `sensor_sets` every set its trees can read, the
      default first, and `sensing(set)` the kernel's settings row for one (None: the sets have no settings);
      `rssi_rules` (a class attribute) the rules its sets' rssi_direction can follow, the default first
    * `duration`: the default episode length (s)
    * `make_map(seed[, start])`: its map generator, a pure function of the seed (and the start placement when
      `starts` holds several: the default first; `recorded_start` the one map files and run folders that
      name none were made with)
    * `kernel_id`: the kernel's task id (its compiled copies of the tick loop are named by it) and `hooks`:
      its kernel hooks, a gebt.sim.layout.TaskHooks (a task that flies another's shares its id and hooks)
    * `description`: one line, the fitness included
    * `metrics`: the names of the kernel's per-episode task outputs (its `final` hook's, BatchResult.extra,
      results.csv's columns after the shared ones), each a gebt.objectives.Metric with its direction and
      `never` where an evolution may optimise it (`objectives`: they join the common ones); `record` the
      extra columns of a recorded trajectory

    Presentation (class attributes a task module sets):

    * `summary_columns`, `summary_legend`: its own columns of the compare, study and report summary tables
      (after SHARED_SUMMARY_COLUMNS: (summary.json key, format)) and their legend; `fitness_name` the fitness's
      name in the legend
    * `never_shares`: metric -> summary key, for metrics whose NaN means "never": the summary gets the share
      of maps where it happened beside the metric's mean
    * `study_fields`: study.csv's extra columns for a run of this task, as (column, summary.json key)
    * `baselines`: sensor-set name -> the file in gebt/data of the built-in tree `baseline` over that set
    * `empty_map`: a map without obstacles (`gebt map --empty`), or None when the task has none
    * `flight_logs`: whether the gebt Crazyflie app logs every sensor the task's trees read (`gebt flight`)
    * `named_in_titles`: whether figures and tables name the task (the thesis's first task's are as they were
      before tasks existed)

    Methods: the sensor set and start placement checks and `map` are shared; `check_map`, `describe_map`,
    `outcome`, `summary_line`, `return_row`, `found_time`, `summary_table_columns`, `summary_tables`,
    `comparison_figures`, `draw_arena`, `svg_arena`, `replay_key`, `replay_data`, `sgba` and `baseline_file`
    each state their contract below. None flies anything: they read maps, metrics and episodes.
    """

    name: str
    sensors: SensorSet
    duration: float  # s, the default episode length
    make_map: Callable[[int], Map]  # seed -> map
    kernel_id: int
    description: str = ""
    metrics: tuple = ()  # the names of the kernel's per-episode task outputs (BatchResult.extra): str or Metric
    record: tuple = ()  # the extra columns of a recorded trajectory
    # the start placements a task's maps can have, the default first (with several, `make_map(seed, start=...)`
    # takes one), and the one its map files and run folders that name none were made with
    starts: tuple = ("open",)
    recorded_start: str = "open"
    # the sensor sets its trees can read, the default (`sensors`) first, and the kernel's settings row for one
    # (it checks the set's settings; None: the task's sensors have no settings, the row is empty)
    sensor_sets: tuple = ()  # empty: `sensors` alone
    sensing: Callable[[SensorSet], np.ndarray] | None = None
    hooks: object = None  # its part of the kernel, a gebt.sim.layout.TaskHooks (gebt.sim.kernel flies it)

    rssi_rules = ()  # the rules its sensor sets' rssi_direction can follow (navigation's), the default first
    summary_columns = ()
    summary_legend = ""
    fitness_name = ""
    never_shares = {}
    study_fields = ()
    baselines = {}
    empty_map = None  # () -> Map
    flight_logs = False
    named_in_titles = True

    def __post_init__(self):
        if not self.sensor_sets:
            object.__setattr__(self, "sensor_sets", (self.sensors,))
        clash = [m for m in self.metrics if m in COMMON]
        if clash or len(set(self.metrics)) != len(self.metrics):
            raise GebtError(f"task {self.name!r}: its metrics {', '.join(self.metrics)} name "
                            f"{f'a common objective, {clash[0]}' if clash else 'one twice'}")

    @property
    def objectives(self) -> dict:
        """Its metrics an evolution can optimise beside the common ones (gebt.objectives.offered): those
        declared as a gebt.objectives.Metric with a direction, by name."""
        return {str(m): m for m in self.metrics if getattr(m, "direction", 0.0)}

    def __repr__(self) -> str:
        return f"{type(self).__name__}({self.name!r})"

    # --- sensors ------------------------------------------------------------------------------------------

    def sensor_set(self, sensors: SensorSet | str | None = None, rssi_rule: str | None = None,
                   rssi_window: float | None = None) -> SensorSet:
        """One of this task's sensor sets, by name or as a SensorSet (None: the default), with its RSSI rule and
        window replaced when given, checked (GebtError naming the problem)."""
        sets = self.sensor_sets
        name = sensors.name if isinstance(sensors, SensorSet) else sensors
        found = next((s for s in sets if s.name == name), None) if name is not None else sets[0]
        if found is None:
            from . import task_of_sensor_set

            owner = task_of_sensor_set(name)
            where = f"; {name} is a sensor set of the {owner} task (--task)" if owner else ""
            raise GebtError(f"the {self.name} task's sensor sets are {', '.join(s.name for s in sets)}, not "
                            f"{name!r}{where}")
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

    def sensor_rows(self, front, left, right, recorded: dict) -> np.ndarray:
        """The sensor vectors (n_ticks, sensors) the controller read, derived as the kernel's `sensors` hook
        derives them from per-tick readings (m) the controller saw, and `recorded`: the task's recorded columns
        (`Task.record`) of the episode, by name, those at hand (a flight log has none). GebtError when they
        cannot be derived; by default they never can."""
        raise GebtError(f"task {self.name}: no sensor derivation for traces")

    def reference(self, m: Map, sensors: SensorSet, dt: float, n_ticks: int) -> TaskReference:
        """The pure-Python twin of this task's kernel hooks for one episode of `n_ticks` ticks of `dt` s on `m`,
        its trees reading `sensors` (one of its sets); GebtError when the task has none (the default)."""
        raise GebtError(f"the {self.name} task has no pure-Python reference (Task.reference)")

    # --- maps ---------------------------------------------------------------------------------------------

    def map(self, seed: int, start: str | None = None) -> Map:
        """The map of this task's generator for `seed`, its start placed as `start` says (None: the default)."""
        start = self.check_start(start)
        return self.make_map(seed, start=start) if self.start_choice else self.make_map(seed)

    @property
    def start_choice(self) -> bool:
        """Whether its maps' start placement is a choice (`starts` holds several): only then do its maps, run
        folders and summaries record one."""
        return len(self.starts) > 1

    def check_start(self, start: str | None) -> str:
        """`start` (None: the default placement) checked against this task's placements."""
        if start is None:
            return self.starts[0]
        if start not in self.starts:
            if len(self.starts) == 1:
                raise GebtError(f"the {self.name} task has one start placement, {self.starts[0]}; not {start!r}")
            raise GebtError(f"the start placement must be one of {', '.join(self.starts)}, not {start!r}")
        return start

    def check_map(self, m: Map) -> Map:
        """`m` when this task can fly it: a map of this task (GebtError naming the problem otherwise). A task
        whose metrics read more than the walls (navigation: the room grid) checks that too."""
        if m.task != self.name:
            raise GebtError(f"a {m.task} map ({m.generator}{'' if m.seed is None else f' seed {m.seed}'}) "
                            f"cannot be flown in the {self.name} task")
        return m

    @abstractmethod
    def describe_map(self, m: Map) -> list[str]:
        """Lines describing one of this task's maps (`gebt map` without --output)."""

    # --- episodes -----------------------------------------------------------------------------------------

    @abstractmethod
    def outcome(self, metrics: dict) -> str:
        """An episode's task metrics (`fly`'s Episode.metrics) in a few words, for figure titles and the replay
        (wall-following: its coverage; navigation: whether and when the start was found)."""

    @abstractmethod
    def summary_line(self, metrics: dict, brief: bool = False) -> str:
        """The task's part of the one-line report of an episode (`gebt simulate`; `brief`: `gebt trajectories`,
        one line per controller), after its fitness and collisions."""

    def return_row(self, settings: dict) -> int | None:
        """The first trajectory row of an episode's second half, for a task whose episodes have two (navigation:
        exploring, then returning); None for one without (the default)."""
        return None

    def found_time(self, metrics: dict) -> float | None:
        """The time (s) an episode reached its goal (navigation: found the start), None when it did not or the
        task has no such goal (the default)."""
        return None

    goal_text = "reached its goal"  # what an episode did at `found_time`, after the controller's name

    # --- summaries ----------------------------------------------------------------------------------------

    def summary_table_columns(self) -> tuple[tuple, str]:
        """The summary tables' columns (SHARED_SUMMARY_COLUMNS, then the task's own) and their legend."""
        fitness = f" ({self.fitness_name})" if self.fitness_name else ""
        legend = f"mean .. max: fitness over the maps{fitness}; {SHARED_SUMMARY_LEGEND}"
        return SHARED_SUMMARY_COLUMNS + tuple(self.summary_columns), \
            legend + (f"; {self.summary_legend}" if self.summary_legend else "")

    def summary_tables(self) -> tuple:
        """More summary tables a comparison of this task shows after the first: (title, legend, columns),
        columns as (summary.json key, header, format; a key whose value is None shows as "-"). None by default."""
        return ()

    def comparison_figures(self, metrics: dict) -> dict:
        """More figures of a comparison from its per-map metrics (`Comparison.metrics`: controller -> column ->
        array), as file name -> a function making that matplotlib figure (`Comparison.figure_makers`: made
        one at a time). None by default."""
        return {}

    # --- drawing ------------------------------------------------------------------------------------------

    def draw_arena(self, ax, m: Map) -> None:
        """Draw what this task shows on its maps beyond the walls, the obstacles and the start pose (which
        gebt.views.plots.draw_map draws), on matplotlib axes `ax`: nothing by default."""

    def svg_arena(self, m: Map, px: Callable, scale: float) -> tuple[list[str], list[str]]:
        """The replay page's SVG of the same (gebt.views.replay): (elements under the walls, elements over the
        obstacles and under the start); `px(x, y)` maps metres to the SVG's units, `scale` is its px per m."""
        return [], []

    def replay_key(self) -> str:
        """What the replay page's key says of `svg_arena`'s marks ("" by default), starting with "; "."""
        return ""

    def replay_data(self, episode, m: Map) -> list[dict]:
        """Per-tick readings the replay page shows for this task beside the shared ones: a dict each, `field`
        (a row of `replay_rows`), `values` (one number a tick), `digits` and `unit` (shown as
        `values[k].toFixed(digits) + unit`); none by default."""
        return []

    # the replay readout's rows for this task, (field, label): `replay_data`'s fields, and "phase" (the
    # `phases` name of the tick's half, for a task with `return_row`) and "found" (`found_time`) where it
    # shows them
    replay_rows = ()
    phases = ()  # the names of an episode's halves, for a task with `return_row`

    # --- controllers --------------------------------------------------------------------------------------

    def sgba(self, options: dict):
        """The controller `sgba[:k=v,...]` is on this task (gebt.controllers): SGBA's wall-follower by default."""
        from ..controllers import SGBAController
        from ..sgba import sgba_params

        return SGBAController(sgba_params(options))

    def baseline_file(self, sensors: SensorSet) -> str | None:
        """The data file of the built-in tree `baseline` over `sensors` (one of this task's sets), or None."""
        return self.baselines.get(sensors.name)
