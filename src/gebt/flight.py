"""Crazyflie flight logs: read the CSV the Crazyflie client's logging writes, put the flown path on a map,
measure the lap time and the closest approach, and replay the logged ranges through a tree to show where its
commands and the logged ones differ; and write the same CSV from a simulated episode.

The format is the one cfclient's LogWriter writes for a log configuration: a header `Timestamp,<variable>,...`
(the variables in the configuration's order, named `group.name`), then one line a log packet: the firmware's
timestamp in ms as an integer, then each value as Python's str() of it (floats arrive as float32, ranges as
integer mm). docs/crazyflie.md says which variables to log.

Frames. The state estimate starts at (0, 0) heading 0 where the drone took off; on a map the path is turned
and moved so that the take-off is at an origin pose (the map's start by default), as a simulated flight
starts at the map's start.
"""

from __future__ import annotations

import csv
import io
import math
from dataclasses import dataclass

import numpy as np

from .sim import kernel
from .errors import GebtError

TIME = "Timestamp"
POSE = ("stateEstimate.x", "stateEstimate.y", "stateEstimate.yaw")  # m, m, degrees
RANGES = ("range.front", "range.left", "range.right")  # mm
BACK = "range.back"
COMMAND = ("gebt.speed", "gebt.yawRate")  # the app's log group: m/s, rad/s
REQUIRED = (TIME, *POSE, *RANGES)
RANGE_CAP = kernel.RANGE_MAX  # m: the app caps readings there as the simulator does; invalid ones (32767 mm) too


@dataclass
class FlightLog:
    """A parsed log: `t` in s from the first row, every column by its name as float64 (`values`), and the
    derived pose (estimator frame, yaw in rad) and ranges (m, capped at 4 m)."""

    source: str
    t: np.ndarray
    values: dict

    @property
    def n(self) -> int:
        return len(self.t)

    @property
    def x(self) -> np.ndarray:
        return self.values[POSE[0]]

    @property
    def y(self) -> np.ndarray:
        return self.values[POSE[1]]

    @property
    def yaw(self) -> np.ndarray:
        return np.radians(self.values[POSE[2]])

    def ranges(self) -> dict:
        names = RANGES + ((BACK,) if BACK in self.values else ())
        return {n.split(".")[1]: np.minimum(self.values[n] / 1000.0, RANGE_CAP) for n in names}

    def has_commands(self) -> bool:
        return all(c in self.values for c in COMMAND)

    def window(self, start: float | None = None, end: float | None = None) -> "FlightLog":
        """The rows with start <= t <= end (s from the first row), their time counted from the new first row."""
        lo = -math.inf if start is None else start
        hi = math.inf if end is None else end
        keep = (self.t >= lo) & (self.t <= hi)
        if not keep.any():
            raise GebtError(f"{self.source}: no log rows between {lo:g} s and {hi:g} s (the log spans 0 to "
                            f"{self.t[-1]:g} s)")
        t = self.t[keep]
        return FlightLog(self.source, t - t[0], {k: v[keep] for k, v in self.values.items()})

    def in_map_frame(self, origin) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(x, y, heading) with the take-off at `origin` = (x, y, psi)."""
        x0, y0, psi0 = (float(v) for v in origin)
        c, s = math.cos(psi0), math.sin(psi0)
        return x0 + c * self.x - s * self.y, y0 + s * self.x + c * self.y, self.yaw + psi0


def parse_flight_log(text: str, source: str = "<log>") -> FlightLog:
    """Read a cfclient CSV log; anything malformed raises GebtError naming the source, line and problem."""
    rows = list(csv.reader(io.StringIO(text)))
    while rows and not any(cell.strip() for cell in rows[-1]):
        rows.pop()
    if not rows:
        raise GebtError(f"{source}: the log is empty (no header line)")
    header = [h.strip() for h in rows[0]]
    missing = [c for c in REQUIRED if c not in header]
    if missing:
        raise GebtError(f"{source}: the log lacks the column{'s' if len(missing) > 1 else ''} "
                        f"{', '.join(missing)} (it has {', '.join(header)}; docs/crazyflie.md lists what to log)")
    dup = sorted({h for h in header if header.count(h) > 1})
    if dup:
        raise GebtError(f"{source}: line 1: column {dup[0]} appears twice")
    if len(rows) < 2:
        raise GebtError(f"{source}: the log has a header but no data rows")
    data = np.empty((len(rows) - 1, len(header)))
    for lineno, row in enumerate(rows[1:], 2):
        if len(row) != len(header):
            raise GebtError(f"{source}: line {lineno}: {len(row)} cells, the header has {len(header)}")
        for j, cell in enumerate(row):
            try:
                value = float(cell)
            except ValueError:
                raise GebtError(f"{source}: line {lineno}: {header[j]} is not a number: {cell.strip()!r}") from None
            if not math.isfinite(value):
                raise GebtError(f"{source}: line {lineno}: {header[j]} is not a finite number: {cell.strip()!r}")
            data[lineno - 2, j] = value
    stamp = data[:, header.index(TIME)]
    back = np.flatnonzero(np.diff(stamp) <= 0)
    if len(back):
        k = int(back[0]) + 1
        raise GebtError(f"{source}: line {k + 2}: the timestamp {stamp[k]:g} ms does not come after "
                        f"{stamp[k - 1]:g} ms (time must increase)")
    values = {h: data[:, j] for j, h in enumerate(header) if h != TIME}
    return FlightLog(source, (stamp - stamp[0]) / 1000.0, values)


def read_flight_log(path) -> FlightLog:
    """The Crazyflie client log (CSV) at `path`, checked (`parse_flight_log`)."""
    from .fileio import read_text

    return parse_flight_log(read_text(path, "flight log"), str(path))


def flight_log_csv(episode, t0_ms: int = 0) -> str:
    """A simulated episode as the CSV cfclient would log from the gebt app with the log configuration of
    docs/crazyflie.md (26 bytes, one log block): the estimator-frame pose (the start pose is its origin), the
    front, left and right ranges in integer mm, the command as float32, one row a tick."""
    from .sgba import wrap_heading

    x0, y0, psi0 = episode.map.start
    c, s = math.cos(psi0), math.sin(psi0)
    dx, dy = episode["x"] - x0, episode["y"] - y0
    f32 = lambda a: np.asarray(a, np.float32).astype(np.float64)  # noqa: E731 (what the radio carries)
    columns = {
        POSE[0]: f32(c * dx + s * dy), POSE[1]: f32(-s * dx + c * dy),
        POSE[2]: f32(np.degrees([wrap_heading(p - psi0) for p in episode["psi"].tolist()])),
        **{name: np.rint(1000.0 * episode[f"{name.split('.')[1]}_noisy"]) for name in RANGES},
        COMMAND[0]: f32(episode["cmd_u"]), COMMAND[1]: f32(episode["cmd_r"]),
    }
    stamps = t0_ms + np.rint(1000.0 * episode["t"]).astype(np.int64)
    lines = [",".join([TIME, *columns])]
    for k in range(len(stamps)):
        cells = [str(int(stamps[k]))]
        for name, col in columns.items():
            cells.append(str(int(col[k])) if name.startswith("range.") else str(float(col[k])))
        lines.append(",".join(cells))
    return "\n".join(lines) + "\n"


def lap_time(t, x, y) -> float | None:
    """The simulator's lap rule on a path: the first time back within 0.3 m of the first point after having
    been more than 1 m away (None: never)."""
    d2 = (x - x[0]) ** 2 + (y - y[0]) ** 2
    away = np.flatnonzero(d2 > kernel.LAP_AWAY ** 2)
    if not len(away):
        return None
    back = np.flatnonzero(d2[away[0]:] < kernel.LAP_RADIUS ** 2)
    return float(t[away[0] + back[0]]) if len(back) else None


def closest_approach(m, x, y) -> dict:
    """The path's nearest point to any wall or obstacle of map `m`: its distance (body centre to surface, m),
    index and position."""
    from .world import point_clearance

    d = np.array([point_clearance(m.segments, m.circles, a, b) for a, b in zip(x.tolist(), y.tolist())])
    k = int(np.argmin(d))
    return {"distance": float(d[k]), "index": k, "x": float(x[k]), "y": float(y[k])}


@dataclass
class CommandReplay:
    """The tree's commands on the logged ranges beside the logged ones; `agree[k]` when both speed and yaw
    rate are equal as float32 (the app's C floats)."""

    trace: object  # gebt.sim.trace.TreeTrace
    logged: np.ndarray  # (n, 2) speed, yaw rate
    agree: np.ndarray

    def spans(self, t) -> list[tuple[float, float]]:
        """The time spans (first, last row time) of consecutive disagreeing rows."""
        bad = np.flatnonzero(~self.agree)
        if not len(bad):
            return []
        cuts = np.flatnonzero(np.diff(bad) > 1)
        starts, ends = np.concatenate(([bad[0]], bad[cuts + 1])), np.concatenate((bad[cuts], [bad[-1]]))
        return [(float(t[a]), float(t[b])) for a, b in zip(starts, ends)]

    def to_csv(self, t) -> str:
        labels = self.trace.labels()
        names = [*labels, "initial command"]
        lines = ["t,logged_speed,logged_yaw_rate,tree_speed,tree_yaw_rate,agree,tree_action"]
        for k in range(len(t)):
            lines.append(",".join([repr(float(t[k])), repr(float(self.logged[k, 0])), repr(float(self.logged[k, 1])),
                                   repr(float(self.trace.command[k, 0])), repr(float(self.trace.command[k, 1])),
                                   "1" if self.agree[k] else "0", names[self.trace.writer[k]]]))
        return "\n".join(lines) + "\n"


def replay_commands(log: FlightLog, tree, task="wall-following") -> CommandReplay:
    """Tick `tree` once a log row on the logged ranges (d_left over the last 10 rows, as the app keeps it over
    its last 10 ticks: exact when the log period is the app's 50 ms tick), from the app's start command."""
    from .tasks import get_task
    from .sim.trace import sensor_rows, trace_tree

    if not log.has_commands():
        missing = [c for c in COMMAND if c not in log.values]
        raise GebtError(f"{log.source}: comparing with a tree needs the app's command log "
                        f"({', '.join(missing)} missing)")
    task = get_task(task)
    r = log.ranges()
    tr = trace_tree(tree, sensor_rows(task, r["front"], r["left"], r["right"]), task.sensors)
    logged = np.column_stack([log.values[c] for c in COMMAND])
    agree = (tr.command.astype(np.float32) == logged.astype(np.float32)).all(axis=1)
    return CommandReplay(tr, logged, agree)


def summarize(log: FlightLog, m=None, origin=None, replay: CommandReplay | None = None) -> dict:
    """The flight's figures as plain numbers (JSON-ready)."""
    r = log.ranges()
    nearest_reading = min((float(v.min()), k) for k, v in r.items())
    out = {"source": log.source, "rows": log.n, "duration": float(log.t[-1]),
           "period_ms": float(np.median(np.diff(log.t)) * 1000.0) if log.n > 1 else None,
           "distance": float(np.hypot(np.diff(log.x), np.diff(log.y)).sum()),
           "lap_time": lap_time(log.t, log.x, log.y),
           "nearest_reading": {"distance": nearest_reading[0], "ranger": nearest_reading[1]}}
    if m is not None:
        x, y, _ = log.in_map_frame(origin if origin is not None else m.start)
        near = closest_approach(m, x, y)
        near["t"] = float(log.t[near.pop("index")])
        out["closest_approach"] = near
        out["origin"] = [float(v) for v in (origin if origin is not None else m.start)]
    if replay is not None:
        spans = replay.spans(log.t)
        out["commands"] = {"rows_agreeing": int(replay.agree.sum()), "rows": log.n,
                           "share_agreeing": float(replay.agree.mean()), "disagreeing_spans": len(spans),
                           "first_spans": [[a, b] for a, b in spans[:10]]}
    return out
