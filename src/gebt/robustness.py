"""Robustness studies: controllers flown on the same held-out maps under a sweep of perturbations (gebt.sim.perturb):
each perturbation alone at a list of sizes, and a combined perturbation (a preset) scaled from nominal (0) to
full (1). Owns the sweep's definition (presets, files), the flights, the table (results.csv), the summary
(fitness kept = mean perturbed fitness / mean nominal fitness, collisions) and its figures.

    import gebt
    rob = gebt.robustness(["baseline", "sgba", "runs/seed1"], maps=50)     # the crazyflie preset's sweep
    rob.kept("baseline", "combined", 1.0)                                   # fitness kept under the preset
    rob.write("out/robustness")                                             # results.csv, summary.json, figures
"""

from __future__ import annotations

import csv
import io
import math
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from .sim import perturb as perturbations
from .errors import GebtError
from .world import DEFAULT_CRASH

COMBINED_SCALES = (0.0, 0.25, 0.5, 0.75, 1.0)
NOMINAL = "nominal"


@dataclass(frozen=True)
class Condition:
    """One perturbation flown: `parameter` (a perturbation's name, "combined", or "nominal") at `size` (the
    parameter's value, or the combined perturbation's scale)."""

    parameter: str
    size: float
    perturbation: perturbations.Perturbation


@dataclass
class Sweep:
    """Each perturbation alone at its sizes, and the combined perturbation at `scales`."""

    singles: dict  # name -> sizes
    combined: perturbations.Perturbation | None = None
    combined_name: str = "combined"
    scales: tuple = COMBINED_SCALES

    def conditions(self) -> list[Condition]:
        out = [Condition(NOMINAL, 0.0, perturbations.NOMINAL)]
        for name, sizes in self.singles.items():
            for size in sizes:
                alone = perturbations.Perturbation.of({name: size}, f"sweep of {name}")
                out.append(Condition(name, float(size), alone))
        if self.combined is not None:
            for s in self.scales:
                out.append(Condition("combined", float(s), self.combined.scaled(s)))
        return out

    def to_dict(self) -> dict:
        return {"singles": {k: list(v) for k, v in self.singles.items()},
                "combined": None if self.combined is None else {"name": self.combined_name,
                                                                "perturbation": self.combined.to_dict(),
                                                                "scales": list(self.scales)}}


def _sizes(name: str, values, where: str) -> tuple:
    if name not in perturbations.BY_NAME:
        raise GebtError(f"{where}: unknown perturbation '{name}' (known: {', '.join(perturbations.NAMES)})")
    if not isinstance(values, list) or not values:
        raise GebtError(f"{where}: '{name}' takes a list of sizes to fly, like [0, 2, 4]")
    for v in values:
        perturbations.Perturbation.of({name: v}, where)  # each size checked as a value
    return tuple(float(v) for v in values)


def _scales(values, where: str) -> tuple:
    if not isinstance(values, list) or not values or any(
            isinstance(v, bool) or not isinstance(v, (int, float)) or not 0 <= v <= 10 for v in values):
        raise GebtError(f"{where}: 'scales' is a list of numbers in [0, 10], not {values!r}")
    return tuple(float(v) for v in values)


def read_sweep(path) -> Sweep:
    """A sweep file: `[sweep]` name = [sizes...] (each alone), `[combined]` a perturbation (values or [lo, hi]
    ranges) and optionally `scales = [...]` at the top. Either table may be left out (not both)."""
    from .fileio import read_toml

    where = str(path)
    from .sim.perturb import PRESETS

    if str(path) in PRESETS and not Path(path).exists():
        raise GebtError(f"{path}: a preset, not a sweep file; give --preset {path} (or preset={path!r})")
    data = read_toml(path, "perturbation sweep file")
    unknown = sorted(set(data) - {"sweep", "combined", "scales"})
    if unknown:
        raise GebtError(f"{where}: '{unknown[0]}' is not part of a sweep file (it has [sweep], [combined] and "
                        f"scales; a perturbation's parameters go under [combined], sizes to sweep under "
                        f"[sweep])")
    singles = data.get("sweep", {})
    if not isinstance(singles, dict) or not isinstance(data.get("combined", {}), dict):
        raise GebtError(f"{where}: [sweep] and [combined] are tables")
    if not singles and "combined" not in data:
        raise GebtError(f"{where}: nothing to sweep: give a [sweep] table, a [combined] one, or both")
    combined = perturbations.Perturbation.of(data["combined"], f"{where} [combined]") if "combined" in data else None
    return Sweep({k: _sizes(k, v, f"{where} [sweep]") for k, v in singles.items()}, combined,
                 Path(where).stem, _scales(data["scales"], where) if "scales" in data else COMBINED_SCALES)


def preset_sweep(name: str) -> Sweep:
    """The preset's parameters each alone at gebt.sim.perturb.SWEEPS' sizes, and the preset combined."""
    if name not in perturbations.PRESETS or name == "none":
        known = ", ".join(k for k in perturbations.PRESETS if k != "none")
        raise GebtError(f"unknown preset {name!r} (presets: {known})")
    p = perturbations.resolve(name)
    return Sweep({k: perturbations.SWEEPS[k] for k in p.changed()}, p, name)


def resolve_sweep(perturb=None, preset=None) -> Sweep:
    """`perturb`: a sweep file (or a Sweep); else `preset`'s sweep (default: crazyflie)."""
    if perturb is not None and preset is not None:
        raise GebtError("give a sweep file (--perturb) or a preset (--preset), not both")
    if isinstance(perturb, Sweep):
        return perturb
    if perturb is not None:
        return read_sweep(perturb)
    return preset_sweep(preset or "crazyflie")


def _kept(mean: float, nominal: float) -> float | None:
    """Perturbed mean fitness / nominal mean fitness; None when the nominal mean is not positive."""
    return mean / nominal if nominal > 0 else None


@dataclass
class Robustness:
    """Per condition (Sweep.conditions order) and controller the per-map fitness and collisions, arrays
    shaped (n_conditions, n_controllers, n_maps); `summary` is JSON-ready."""

    names: list
    conditions: list
    map_seeds: list
    fitness: np.ndarray
    collisions: np.ndarray
    sweep: Sweep
    settings: dict = field(default_factory=dict)

    def __repr__(self) -> str:
        return (f"Robustness({len(self.names)} controllers x {len(self.conditions)} perturbations x "
                f"{len(self.map_seeds)} maps; fitness kept under {self.sweep.combined_name}: "
                + ", ".join(f"{n} {_fmt(self.kept(n, 'combined', 1.0))}" for n in self.names) + ")")

    def _index(self, parameter: str, size: float) -> int | None:
        for i, c in enumerate(self.conditions):
            if c.parameter == parameter and c.size == size:
                return i
        return None

    def kept(self, name: str, parameter: str, size: float) -> float | None:
        """Fitness kept by controller `name` under `parameter` at `size` (None: not flown, or nominal <= 0)."""
        i = self._index(parameter, size)
        if i is None:
            return None
        k = self.names.index(name)
        return _kept(float(self.fitness[i, k].mean()), float(self.fitness[0, k].mean()))

    @property
    def summary(self) -> dict:
        per = {}
        for k, name in enumerate(self.names):
            nominal = float(self.fitness[0, k].mean())
            entry = {"nominal_fitness": nominal, "nominal_collisions": float(self.collisions[0, k].mean())}
            groups: dict = {}
            for i, c in enumerate(self.conditions[1:], 1):
                mean = float(self.fitness[i, k].mean())
                groups.setdefault(c.parameter, []).append({
                    "size": c.size, "mean_fitness": mean, "fitness_kept": _kept(mean, nominal),
                    "mean_collisions": float(self.collisions[i, k].mean()),
                    "collision_share": float((self.collisions[i, k] > 0).mean())})
            entry.update(groups)
            per[name] = entry
        return {"settings": {**self.settings, "maps": len(self.map_seeds),
                             "map_seeds": [self.map_seeds[0], self.map_seeds[-1]],
                             "fitness_kept": "mean fitness under the perturbation / mean nominal fitness, "
                                             "over the same maps"},
                "sweep": self.sweep.to_dict(), "controllers": per}

    def rows(self) -> list[dict]:
        out = []
        for i, c in enumerate(self.conditions):
            for k, name in enumerate(self.names):
                for j, seed in enumerate(self.map_seeds):
                    out.append({"perturbation": c.parameter, "size": c.size, "controller": name, "map_seed": seed,
                                "fitness": float(self.fitness[i, k, j]),
                                "collisions": int(self.collisions[i, k, j])})
        return out

    def to_csv(self) -> str:
        buf = io.StringIO()
        fields = ["perturbation", "size", "controller", "map_seed", "fitness", "collisions"]
        w = csv.DictWriter(buf, fields, lineterminator="\n")
        w.writeheader()
        for row in self.rows():
            w.writerow({k: repr(v) if isinstance(v, float) else v for k, v in row.items()})
        return buf.getvalue()

    def figure_makers(self) -> dict:
        """File name -> a function making that figure: fitness kept and collisions against perturbation size."""
        from functools import partial

        from .views.plots import robustness_figure

        summary = self.summary
        return {"fitness_kept.png": partial(robustness_figure, summary, "fitness_kept"),
                "collisions.png": partial(robustness_figure, summary, "mean_collisions")}

    def figures(self) -> dict:
        """File name -> matplotlib figure, every one of `figure_makers`."""
        return {name: make() for name, make in self.figure_makers().items()}

    def write(self, directory, dpi: int = 110) -> list[Path]:
        """results.csv, summary.json, fitness_kept.png and collisions.png in `directory`, each atomically."""
        from .comparison import write_results

        return write_results(directory, self.to_csv(), self.summary, self.figure_makers(), dpi)


def _fmt(v) -> str:
    return "n/a" if v is None or (isinstance(v, float) and math.isnan(v)) else f"{v:.0%}"


def robustness(controllers, maps: int = 100, *, perturb=None, preset=None, map_seed: int = 0,
               task: str | None = None, duration: float | None = None, dt: float = 0.05,
               sensor_noise: float = 0.02, noise_seed: int = 0, crash: str = DEFAULT_CRASH, crash_threshold: float = 0.1,
               sensor_period: float = 0.0, threads: int | None = None, run_batch=None,
               progress=None, start: str | None = None) -> Robustness:
    """Fly `controllers` (as `gebt.compare` takes them) on held-out maps map_seed .. map_seed + maps - 1, nominal
    and under every condition of the sweep (`perturb`: a sweep file; else `preset`'s sweep, default crazyflie).
    Every controller on a map meets the same perturbation draw. `progress(done, total)` is called after each
    condition. `task` None: the one the run folders among the controllers record, else wall-following
    (gebt.tasks.infer_task); `start` None: as `compare` infers it. The other options are `simulate`'s."""
    from .comparison import _check_count, _count, _specs, _unique_names, check_size
    from .sim.simulation import simulate
    from .world import held_out_seeds

    sweep = resolve_sweep(perturb, preset)
    task, specs = _specs(controllers, task)
    from .tasks import infer_start

    start = infer_start(task, start, controllers if isinstance(controllers, (list, tuple)) else [controllers])
    names = _unique_names([s.name for s in specs])
    maps, map_seed = _check_count(maps, "the number of maps", 1), _check_count(map_seed, "the first map seed", 0)
    conditions = sweep.conditions()
    check_size(len(specs) * (len(conditions) + 1), maps,  # every condition's results are kept to the end
               f"{_count(len(specs), 'controller')} under {_count(len(conditions) + 1, 'condition')}")
    seeds = held_out_seeds(maps, map_seed)
    for c in conditions:  # every perturbation refused before anything flies
        c.perturbation.array(dt)
    shape = (len(conditions), len(specs), len(seeds))
    fitness, collisions = np.empty(shape), np.empty(shape, np.int64)
    done: dict = {}  # perturbation -> condition index already flown (a size at nominal is the nominal flight)
    res = None
    for i, c in enumerate(conditions):
        key = c.perturbation
        if key in done:
            fitness[i], collisions[i] = fitness[done[key]], collisions[done[key]]
        else:
            res = simulate([s.controller for s in specs], seeds, task=task, duration=duration, dt=dt,
                           sensor_noise=sensor_noise, noise_seed=noise_seed, crash=crash,
                           crash_threshold=crash_threshold, sensor_period=sensor_period, perturb=key,
                           threads=threads, run_batch=run_batch, start=start)
            fitness[i], collisions[i] = res.fitness, res.collisions
            done[key] = i
        if progress:
            progress(i + 1, len(conditions))
    settings = {"task": res.task, "duration": res.duration, "dt": res.dt, "sensor_noise": res.sensor_noise,
                "noise_seed": res.noise_seed, "crash": res.crash, "crash_threshold": res.crash_threshold,
                "sensor_period": res.sensor_period,
                "controllers": [{"name": n, "spec": s.spec, "source": s.source} for n, s in zip(names, specs)]}
    if task.start_choice:  # only then: a wall-following study's settings are as they were
        settings["start"] = start
    return Robustness(names, conditions, seeds, fitness, collisions, sweep, settings)
