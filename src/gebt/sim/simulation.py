"""The public simulator API: fly many controllers on many maps (`simulate`), or one episode with its
trajectory (`fly`).

    from gebt.sim.simulation import simulate, fly
    res = simulate([load_tree("baseline")], range(10))    # held-out maps 0..9
    res.fitness.mean(), res.collisions                     # arrays shaped (n_trees, n_maps)
    ep = fly("baseline", 3, duration=60); ep["x"], ep.metrics

Trees are Node or FlatTree objects, controllers (gebt.controllers) or controller specs (`baseline`, a `.bt`
path). Maps are `Map` objects or integer seeds of the task's generator. Every tree on a map sees the same
start pose and the same sensor noise (the stream is seeded from the map and `noise_seed` only), and the same
perturbations when `perturb` is given (gebt.sim.perturb: drawn per episode from a second stream of the map's).
"""

from __future__ import annotations

import math
import os
from dataclasses import dataclass, field
from pathlib import Path

import numba
import numpy as np

from . import kernel
from ..trees import FlatTree, Selector, Sequence
from .compile import compile_trees
from ..controllers import BTController, Controller, resolve
from .drone import MAX_DT
from ..errors import GebtError
from .perturb import Perturbation
from .perturb import resolve as resolve_perturbation
from ..sgba import NP_HALF_TIME
from ..tasks import Task, get_task
from ..world import CRASH_MODEL_NAMES, DEFAULT_CRASH, Map

MAX_TICKS = 10 ** 8  # an episode of more ticks (58 days at 20 Hz) is surely a typo
MAX_RECORDED_TICKS = 2 * 10 ** 6  # a recorded trajectory (`fly`) of 21 float columns stays under 350 MB

# the common per-episode metrics: the kernel's results record's, in its order (its final pose is no metric,
# its task outputs are the task's metrics)
METRICS = tuple(name for name in kernel.Results._fields if name not in ("final_pose", "task_out"))
NEVER_REACHED = ("lap_time", "crash_time")  # common metrics that are NaN when what they time never happened


def _nan_as_none(metrics: dict, names) -> dict:
    """`metrics` with each of `names` it holds that is NaN ("never") as None, as JSON and the tables read it."""
    for name in names:
        if name in metrics and math.isnan(metrics[name]):
            metrics[name] = None
    return metrics
CRASH_MODELS = dict(zip(CRASH_MODEL_NAMES,
                        (kernel.CRASH_BLOCK, kernel.CRASH_STOP, kernel.CRASH_HOLD, kernel.CRASH_PREDICT)))


@dataclass
class BatchResult:
    """Per-episode results, arrays shaped (n_trees, n_maps); final_pose is (n_trees, n_maps, 3)."""

    fitness: np.ndarray
    collisions: np.ndarray
    band_time: np.ndarray  # s in the 0.2-0.6 m band on the left
    distance: np.ndarray  # m flown
    coverage: np.ndarray  # share of the outline followed within the band (0..1)
    lap_time: np.ndarray  # s until first back within 0.3 m of the start after 1 m away (NaN: never)
    crash_time: np.ndarray  # s until the first touch or true range below the crash threshold (NaN: never)
    final_pose: np.ndarray
    names: list = field(default_factory=list)
    map_seeds: list = field(default_factory=list)
    task: str = "wall-following"
    duration: float = 300.0
    dt: float = 0.05
    sensor_noise: float = 0.02
    noise_seed: int = 0
    crash: str = DEFAULT_CRASH
    crash_threshold: float = kernel.CRASH_THRESHOLD
    sensor_period: float = 0.0
    perturb: dict = field(default_factory=dict)  # the perturbation flown (gebt.sim.perturb.Perturbation.to_dict)
    start: str = "open"  # the start placement of the maps given by seed (Task.starts; navigation: wall or open)
    extra: dict = field(default_factory=dict)  # the task's metrics (Task.metrics; navigation: start_found_time...)

    def __getattr__(self, name):
        # the task's metrics read like the common ones: res.start_found_time, res.rooms_visited
        extra = self.__dict__.get("extra", {})
        if name in extra:
            return extra[name]
        raise AttributeError(f"{type(self).__name__} has no attribute {name!r}")

    @property
    def names_of_metrics(self) -> tuple:
        """Every per-episode metric of this result: the common METRICS, then the task's."""
        return METRICS + tuple(self.extra)

    def __repr__(self) -> str:
        # a summary, not the arrays (a notebook prints the result of every simulate call)
        n_trees, n_maps = self.fitness.shape
        seeds = list(self.map_seeds)
        if seeds and None not in seeds and seeds == list(range(seeds[0], seeds[0] + len(seeds))):
            which = f" (seeds {seeds[0]}-{seeds[-1]})"
        else:
            which = "" if len(seeds) > 3 else f" ({', '.join('unseeded' if m is None else str(m) for m in seeds)})"
        means = ", ".join(f"{n} {f:.2f}" for n, f in zip(self.names, self.fitness.mean(axis=1)))
        return (f"BatchResult({n_trees} trees x {n_maps} maps{which}, {self.duration:g} s; arrays "
                f"({n_trees}, {n_maps}): {', '.join(METRICS)}; mean fitness: {means})")

    def metrics(self, i: int, j: int) -> dict:
        """The metrics of tree i on map j as plain numbers (JSON-ready; a missing lap or crash time is None)."""
        out = _nan_as_none({name: getattr(self, name)[i, j].item() for name in self.names_of_metrics},
                           (*NEVER_REACHED, *self.extra))  # a time never reached, a return never made
        out["final_pose"] = self.final_pose[i, j].tolist()
        return out


@dataclass
class Episode:
    """One flown episode: its metrics and the per-tick trajectory (columns `kernel.TRAJ_COLUMNS`)."""

    controller: str
    map: Map
    metrics: dict
    trajectory: np.ndarray
    columns: tuple = kernel.TRAJ_COLUMNS
    settings: dict = field(default_factory=dict)
    labels: dict = field(default_factory=dict)  # column -> names of its integer codes (the traced `state`)
    trace: object = None  # a tree's gebt.sim.trace.TreeTrace, when flown with trace=True

    def __repr__(self) -> str:
        # a summary, not the map and trajectory arrays
        seed = "" if self.map.seed is None else f" seed {self.map.seed}"
        return (f"Episode({self.controller!r} on {self.map.generator}{seed}, {len(self.trajectory)} ticks; "
                f"fitness {self.metrics['fitness']:.2f}, {self.metrics['collisions']} collisions; "
                f"columns: {', '.join(self.columns)})")

    def __getitem__(self, column: str) -> np.ndarray:
        try:
            return self.trajectory[:, self.columns.index(column)]
        except ValueError:
            raise KeyError(f"no trajectory column {column!r} (columns: {', '.join(self.columns)})") from None

    def collision_points(self) -> np.ndarray:
        """(x, y) of every tick where a collision began."""
        return self.trajectory[self["collision"] > 0][:, 1:3]

    def to_csv(self) -> str:
        """The trajectory as CSV text, a row a tick (a traced state by its name; collision as 0/1)."""
        lines = [",".join(self.columns)]
        flag = self.columns.index("collision")
        named = {self.columns.index(c): names for c, names in self.labels.items()}

        def cell(i, v):
            if i in named:
                return named[i][int(v)]
            return repr(float(v)) if i != flag else str(int(v))

        for row in self.trajectory:
            lines.append(",".join(cell(i, v) for i, v in enumerate(row)))
        return "\n".join(lines) + "\n"

    def write(self, folder, gif: bool = False, map_file=None) -> list[str]:
        """Write the episode's files into `folder` (what `gebt simulate` writes, as `Comparison.write` does a
        comparison's): trajectory.csv, metrics.json (its settings, `map_file` and metrics), trace.csv for a
        traced tree, trajectory.png (coloured by the traced state), and with `gif` trajectory.gif. Returns the
        names written, each file atomically."""
        from ..fileio import save_figure, write_json, write_text
        from ..views.plots import save_trajectory_animation, trajectory_figure

        out = Path(folder)
        write_text(out / "trajectory.csv", self.to_csv())
        write_json(out / "metrics.json", {**self.settings, "map_file": map_file, **self.metrics})
        names = ["trajectory.csv", "metrics.json"]
        if self.trace is not None:
            write_text(out / "trace.csv", self.trace.to_csv(self["t"]))
            names.append("trace.csv")
        traced = next(iter(self.labels), None)  # the traced column: sgba's `state`, a tree's `action`
        save_figure(trajectory_figure(self, by_state=traced), out / "trajectory.png", dpi=120)
        names.append("trajectory.png")
        if gif:
            save_trajectory_animation(self, out / "trajectory.gif")
            names.append("trajectory.gif")
        return names


# --- argument checking -----------------------------------------------------------------------------------


def check_settings(task, duration, dt, sensor_noise, noise_seed) -> tuple[Task, float, int, float, float, int]:
    """The episode settings, checked (GebtError naming the bad one); every caller that flies checks here."""
    task = get_task(task)
    duration = task.duration if duration is None else duration
    for name, value in (("duration", duration), ("dt", dt), ("sensor noise", sensor_noise)):
        if isinstance(value, bool) or not isinstance(value, (int, float, np.floating, np.integer)) \
                or not math.isfinite(value):
            raise GebtError(f"{name} must be a finite number, not {value!r}")
    if duration <= 0:
        raise GebtError(f"the duration must be positive, not {duration:g} s")
    if not 0 < dt <= MAX_DT:
        raise GebtError(f"the time step must be in (0, {MAX_DT}] s, not {dt:g} s")
    if sensor_noise < 0:
        raise GebtError(f"the sensor noise sigma must be 0 or more, not {sensor_noise:g} m")
    if isinstance(noise_seed, bool) or not isinstance(noise_seed, (int, np.integer)) or not 0 <= noise_seed < 2**64:
        raise GebtError(f"the noise seed must be an integer in 0..2**64-1, not {noise_seed!r}")
    n_ticks = int(round(duration / dt))
    if n_ticks < 1:
        raise GebtError(f"a duration of {duration:g} s is shorter than one {dt:g} s tick")
    if n_ticks > MAX_TICKS:
        raise GebtError(f"a duration of {duration:g} s is {n_ticks:.3g} ticks; an episode may have at most "
                        f"{MAX_TICKS:.0e}")
    return task, float(duration), n_ticks, float(dt), float(sensor_noise), int(noise_seed)


def check_model(crash, crash_threshold, sensor_period, dt, duration=None) -> tuple[int, float, int]:
    """The crash model and sensor period, checked (a period longer than the flight's `duration` would read
    the sensors once): (kernel crash code, threshold in m, period in ticks)."""
    if crash not in CRASH_MODELS:
        raise GebtError(f"the crash model must be one of {', '.join(CRASH_MODELS)}, not {crash!r}")
    for name, value in (("crash threshold", crash_threshold), ("sensor period", sensor_period)):
        if isinstance(value, bool) or not isinstance(value, (int, float, np.floating, np.integer)) \
                or not math.isfinite(value):
            raise GebtError(f"the {name} must be a finite number, not {value!r}")
    if not 0 <= crash_threshold < kernel.RANGE_MAX:
        raise GebtError(f"the crash threshold must be in [0, {kernel.RANGE_MAX:g}) m, not {crash_threshold:g} m")
    if sensor_period < 0:
        raise GebtError(f"the sensor period must be 0 (every tick) or more, not {sensor_period:g} s")
    if duration is not None and sensor_period > duration:
        raise GebtError(f"the sensor period must be at most the flight's duration ({duration:g} s), "
                        f"not {sensor_period:g} s")
    ticks = max(1, int(round(sensor_period / dt)))
    if sensor_period > 0 and abs(ticks * dt - sensor_period) > 1e-9 * max(1.0, sensor_period):
        raise GebtError(f"the sensor period must be a whole number of {dt:g} s ticks, not {sensor_period:g} s")
    return CRASH_MODELS[crash], float(crash_threshold), ticks


def check_perturb(perturb, dt: float) -> tuple[Perturbation, np.ndarray]:
    """The perturbation (a preset name, file, text, dict or Perturbation; None: none), checked, and its kernel
    array for this time step."""
    p = resolve_perturbation(perturb)
    return p, p.array(dt)


def resolve_maps(maps, task: Task, start: str | None = None) -> list[Map]:
    """Maps and seeds as Maps: a seed is the task's generator's map with the start placement `start` (None:
    the task's default; checked); a Map keeps its own start."""
    start = task.check_start(start)
    if isinstance(maps, (Map, int, np.integer)):
        maps = [maps]
    out = []
    for m in maps:
        if isinstance(m, Map):
            out.append(task.check_map(m))
        elif isinstance(m, (int, np.integer)) and not isinstance(m, bool):
            out.append(task.map(int(m), start))
        else:
            raise GebtError(f"a map is a Map or an integer seed, not {type(m).__name__}")
    if not out:
        raise GebtError("no maps to fly on")
    return out


def _controllers(trees, task: Task, sensors=None) -> list[Controller]:
    if isinstance(trees, (str, os.PathLike, Controller, Sequence, Selector, FlatTree)):
        trees = [trees]  # FlatTree is a tuple: test it before treating the argument as a list
    out = []
    for i, t in enumerate(trees):
        c = resolve(t, task, sensors)
        if c is not t and isinstance(c, BTController) and c.name == "tree":
            c.name = f"tree {i}"
        out.append(c)
    if not out:
        raise GebtError("no controllers to fly")
    return out


def _sensing(c: Controller, task: Task, sensors) -> tuple:
    """The kernel's sensing row a controller flies with: a tree's own sensor set's (`BTController.sensors`),
    else `sensors`, the call's."""
    return tuple(task.sensing_row(getattr(c, "sensors", None) or sensors).tolist())


def _kernel_inputs(controllers: list[Controller], task: Task, n_ticks: int, dt: float, sensors):
    """(kind, prog, params, sensing) for controllers of one kind and one sensor set (`_sensing`)."""
    kind = controllers[0].kind
    if kind not in kernel.CONTROLLER_KINDS:
        raise GebtError(f"controller {controllers[0].name!r} has kind {kind}, which the kernel does not know")
    bts = [c.tree for c in controllers] if kind == kernel.CTRL_BT else []
    widest = max((len(c.sensors or sensors) for c in controllers if kind == kernel.CTRL_BT), default=len(sensors))
    prog = compile_trees(bts, widest)
    rows = [np.asarray(c.params(), np.float64).ravel() for c in controllers]
    width = len(rows[0])
    if any(len(r) != width for r in rows):
        raise GebtError(f"controllers of kind {kind} have parameter rows of different lengths")
    params = np.ascontiguousarray(np.array(rows, np.float64).reshape(len(rows), width))
    if kind == kernel.CTRL_SGBA_NAV:  # SGBA turns inbound when the task does: at the episode's half time
        params[:, NP_HALF_TIME] = (n_ticks // 2) * dt
    return kind, prog, params, np.array(_sensing(controllers[0], task, sensors), np.float64)


def kernels_cached(task="wall-following", kind=kernel.CTRL_BT, perturb=None) -> bool:
    """Whether numba's on-disk cache holds the kernels a batch of `task` with controllers of `kind` (and
    `perturb`, as `simulate` takes it) needs for this source: the batch runner, `kernel._fly` for them, the
    tree compiler and the decoder; then the first call loads them instead of compiling them."""
    from .compile import _compile_kernel
    from ..mapping import _decode_kernel

    try:  # numba's cache index for the current source stamp; empty when the source changed
        return kernel.flyer_cached(get_task(task).kernel_id, kind, not resolve_perturbation(perturb).nominal) and all(
            len(f._cache._cache_file._load_index()) > 0 for f in (kernel._run_groups, _compile_kernel, _decode_kernel))
    except Exception:  # a numba without these internals: assume cached rather than warn wrongly
        return True


class Threads:
    """Caps numba's threads for a `with` block; the constructor refuses an impossible count."""

    def __init__(self, threads):
        if threads is not None and (isinstance(threads, bool) or not isinstance(threads, (int, np.integer))
                                    or not 1 <= threads <= numba.config.NUMBA_NUM_THREADS):
            raise GebtError(f"threads must be 1..{numba.config.NUMBA_NUM_THREADS}, not {threads!r}")
        self.threads = threads

    def __enter__(self):
        self.before = numba.get_num_threads()
        if self.threads is not None:
            numba.set_num_threads(int(self.threads))

    def __exit__(self, *exc):
        numba.set_num_threads(self.before)


# --- API -------------------------------------------------------------------------------------------------


def simulate(trees, maps, *, task="wall-following", duration=None, dt=0.05, sensor_noise=0.02, noise_seed=0,
             threads=None, crash=DEFAULT_CRASH, crash_threshold=kernel.CRASH_THRESHOLD, sensor_period=0.0,
             perturb=None, run_batch=None, start=None, sensors=None) -> BatchResult:
    """Fly every tree (Node, FlatTree, Controller or controller spec) on every map (Map or seed of the
    task's generator) for `duration` s (default: the task's, 300 s). Returns a BatchResult of
    (n_trees, n_maps) arrays. `threads` caps numba's threads for this call (default: all). `crash`: "stop" (the
    default: the first crash ends the flight), "block" (SPEC 2), "hold" or "predict", with `crash_threshold` m;
    `sensor_period`: s between sensor readings (0: every tick); `perturb`: the reality-gap perturbations (a
    preset name like "crazyflie", a TOML file, a dict or a gebt.sim.perturb.Perturbation; None: none);
    docs/simulator.md. `run_batch` flies the episodes: a function with `kernel.run_batch`'s arguments and
    results (default: that kernel, here; `gebt.sim.distributed.DaskBatch`
    spreads the episodes over a Dask cluster). `start`: the start placement of the maps given by seed (None:
    the task's default; the navigation task's `wall` or `open`, docs/navigation.md#start-placement).
    `sensors`: the sensor set trees given as trees read (a name or a gebt.sensors.SensorSet of the task's;
    None: the task's default); a run folder or `.bt` file that records its set flies with that one."""
    run_batch = run_batch or kernel.run_batch
    task, duration, n_ticks, dt, sigma, noise_seed = check_settings(task, duration, dt, sensor_noise, noise_seed)
    model = check_model(crash, crash_threshold, sensor_period, dt, duration)
    pert, pert_array = check_perturb(perturb, dt)
    sensors = task.sensor_set(sensors)
    controllers = _controllers(trees, task, sensors)
    start = task.check_start(start)
    maps = resolve_maps(maps, task, start)
    pack = kernel.pack_maps(maps, noise_seed)
    crash_code, crash_threshold, period = model
    n_c, n_m = len(controllers), len(maps)
    shape = (n_c, n_m)
    out = {name: np.empty(shape, np.int64 if name == "collisions" else np.float64) for name in METRICS}
    extra = {name: np.empty(shape) for name in task.metrics}
    pose = np.empty(shape + (3,))
    keys = [(c.kind, _sensing(c, task, sensors)) for c in controllers]
    with Threads(threads):
        for key in sorted(set(keys)):  # one kernel call per controller kind and sensing
            idx = np.array([i for i, k in enumerate(keys) if k == key], np.int64)
            kind, prog, params, sensing = _kernel_inputs([controllers[i] for i in idx], task, n_ticks, dt, sensors)
            # map by map, so a chunk of the batch (gebt.sim.distributed) holds whole maps: lockstep groups
            ep_map = np.repeat(np.arange(n_m, dtype=np.int64), len(idx))
            ep_ctrl = np.tile(np.arange(len(idx), dtype=np.int64), n_m)
            settings = kernel.Settings(n_ticks, dt, sigma, crash_code, crash_threshold, period, pert_array, sensing)
            res = run_batch(task.kernel_id, kind, prog, params, pack, ep_ctrl, ep_map, settings)
            for name in METRICS:
                out[name][idx] = getattr(res, name).reshape(n_m, len(idx)).T
            pose[idx] = res.final_pose.reshape(n_m, len(idx), 3).transpose(1, 0, 2)
            for col, name in enumerate(task.metrics):
                extra[name][idx] = res.task_out[:, col].reshape(n_m, len(idx)).T
    return BatchResult(**out, final_pose=pose, extra=extra, names=[c.name for c in controllers],
                       map_seeds=[m.seed for m in maps], task=task.name, duration=duration, dt=dt,
                       sensor_noise=sigma, noise_seed=noise_seed, crash=crash, crash_threshold=crash_threshold,
                       sensor_period=float(sensor_period), perturb=pert.to_dict(), start=start)


def fly(tree, map, *, task="wall-following", duration=None, dt=0.05, sensor_noise=0.02,
        noise_seed=0, trace=False, crash=DEFAULT_CRASH, crash_threshold=kernel.CRASH_THRESHOLD, sensor_period=0.0,
        perturb=None, start=None, sensors=None) -> Episode:
    """One episode of `tree` (as `simulate` accepts) on `map` (Map or seed), with its per-tick trajectory.
    `trace`: also record the controller's state every tick, as a `state` column (codes; names in
    `Episode.labels["state"]`) for controllers with states (`sgba`); for a tree, the action in force as an
    `action` column and the whole trace in `Episode.trace` (gebt.sim.trace). The crash model and sensor period
    and `perturb` are `simulate`'s; under `crash="stop"` the trajectory ends at the crash tick. With a
    perturbation the `*_noisy` columns are what the controller saw (latency and dropouts included) and `cmd_*`
    what it chose (the drone acts on it `command_latency` ticks later). `start`: the start placement of a map
    given by seed (None: the task's default); `sensors`: `simulate`'s."""
    task, duration, n_ticks, dt, sigma, noise_seed = check_settings(task, duration, dt, sensor_noise, noise_seed)
    model = check_model(crash, crash_threshold, sensor_period, dt, duration)
    pert, pert_array = check_perturb(perturb, dt)
    if n_ticks > MAX_RECORDED_TICKS:
        raise GebtError(f"a recorded episode may have at most {MAX_RECORDED_TICKS:,} ticks "
                        f"({MAX_RECORDED_TICKS * dt:g} s at dt {dt:g} s), not {n_ticks:,}")
    sensors = task.sensor_set(sensors)
    (controller,) = _controllers([tree], task, sensors)
    tree_trace = trace and isinstance(controller, BTController)
    if trace and not tree_trace and controller.state_names is None:
        raise GebtError(f"{controller.name}: has no states to trace (tracing is for state-machine controllers "
                        f"such as sgba)")
    (m,) = resolve_maps([map], task, start)
    pack = kernel.pack_maps([m], noise_seed)
    kind, prog, params, sensing = _kernel_inputs([controller], task, n_ticks, dt, sensors)
    traj = np.zeros((n_ticks, kernel.N_TRAJ + len(task.record) + (1 if trace and not tree_trace else 0)))
    res = kernel.run_recorded(task.kernel_id, kind, 0, prog, params, pack, kernel.Settings(n_ticks, dt, sigma, *model,
                                                                              pert_array, sensing), traj)
    crash_t = res.crash_time[0].item()
    if model[0] == kernel.CRASH_STOP and not math.isnan(crash_t):
        traj = traj[:int(round(crash_t / dt)) + 1]  # the flight ended at the crash tick
    # the common metrics and the final pose, in the results record's order
    metrics = {name: res.final_pose[0].tolist() if name == "final_pose" else getattr(res, name)[0].item()
               for name in kernel.Results._fields if name != "task_out"}
    metrics.update(zip(task.metrics, res.task_out[0].tolist()))
    _nan_as_none(metrics, (*NEVER_REACHED, *task.metrics))
    settings = {"task": task.name, "controller": controller.name, "map_seed": m.seed, "generator": m.generator,
                "duration": duration, "dt": dt, "sensor_noise": sigma, "noise_seed": noise_seed,
                "crash": crash, "crash_threshold": model[1], "sensor_period": float(sensor_period)}
    if m.start_placement is not None:  # a task with several placements: the map's (wall-following: unchanged)
        settings["start"] = m.start_placement
    if not pert.nominal:  # only then: a nominal episode's settings stay as they were
        settings["perturb"] = pert.to_dict()
    flown = getattr(controller, "sensors", None) or sensors
    if flown != task.sensors:  # only then: an episode of the default set keeps its settings
        settings.update(sensors=flown.name, rssi_rule=flown.rssi_rule, rssi_window=flown.rssi_window)
    if tree_trace:  # derived by re-ticking the tree over the recorded readings, checked against the commands
        from .trace import trace_episode

        episode = Episode(controller.name, m, metrics, traj, kernel.TRAJ_COLUMNS + task.record, settings)
        tr = trace_episode(episode, controller.tree, task, flown)
        codes, names = tr.action_codes()
        return Episode(controller.name, m, metrics, np.column_stack([traj, codes]),
                       kernel.TRAJ_COLUMNS + task.record + ("action",), settings, {"action": names}, tr)
    columns = kernel.TRAJ_COLUMNS + task.record + (("state",) if trace else ())
    labels = {"state": controller.state_names} if trace else {}
    return Episode(controller.name, m, metrics, traj, columns, settings, labels)
