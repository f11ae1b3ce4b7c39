"""Held-out comparison of controllers (thesis III-C to III-E): fly them on the same maps, tabulate, test, plot.

`compare` flies every controller on held-out maps `map_seed .. map_seed + maps - 1` in one `simulate` call,
so each map gives every controller the same start pose and sensor-noise stream. One controller (the first
unless `reference` names another) is the reference: every other one gets the mean difference (controller
minus reference), the thesis's bootstrap p and a bootstrap CI (gebt.analysis). `Comparison.write(dir)` writes
results.csv, summary.json and the figures.
"""

from __future__ import annotations

import csv
import io
import math
import re
import sys
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from . import analysis
from .errors import GebtError
from .progress import Progress
from .world import DEFAULT_CRASH

# results.csv columns after `controller` and `map_seed`: (csv name, BatchResult metric)
COLUMNS = (("fitness", "fitness"), ("collisions", "collisions"), ("band_seconds", "band_time"),
           ("distance", "distance"), ("coverage", "coverage"), ("lap_time", "lap_time"), ("crash_time", "crash_time"))

# the summary tables' columns (terminal and report) are the task's (`Task.summary_table_columns`): the shared
# ones (gebt.tasks.task.SHARED_SUMMARY_COLUMNS), then its own
# a task's own metrics (Task.metrics) follow COLUMNS in results.csv; in the summary each gets its mean over
# the maps where it is defined, and those whose NaN means "never" (Task.never_shares) also the share of maps
# where it happened
# names this module had before the tasks owned their summaries; read here they still work, with a warning
_MOVED = {"SUMMARY_COLUMNS": ("wall-following", lambda t: t.summary_table_columns()[0]),
          "SUMMARY_LEGEND": ("wall-following", lambda t: t.summary_table_columns()[1]),
          "NAVIGATION_SUMMARY_COLUMNS": ("navigation", lambda t: t.summary_table_columns()[0]),
          "NAVIGATION_SUMMARY_LEGEND": ("navigation", lambda t: t.summary_table_columns()[1]),
          "RETURN_COLUMNS": ("navigation", lambda t: t.summary_tables()[0][2]),
          "RETURN_LEGEND": ("navigation", lambda t: t.summary_tables()[0][1]),
          "NEVER_SHARES": ("navigation", lambda t: dict(t.never_shares))}


def __getattr__(name):
    if name in _MOVED:
        import warnings

        from .tasks import get_task

        task, read = _MOVED[name]
        warnings.warn(f"gebt.comparison.{name} is deprecated: the task's own, get_task({task!r})"
                      ".summary_table_columns(), .summary_tables(), .never_shares", DeprecationWarning, stacklevel=2)
        return read(get_task(task))
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


_MAPS_PER_CALL = 250  # maps flown per simulate call, so a long comparison can show its progress
# measured (tracemalloc, both tasks): a (controller, map) episode's metrics, per-map row and CSV line take
# under 1 kB at the end of a comparison; the bound is kept generous, so only hopeless sizes are refused
BYTES_PER_EPISODE = 2048


def check_size(episodes_per_map: int, maps: int, what: str) -> None:
    """Refuse a comparison (`what` it is) whose per-map table this machine cannot hold, before any flight."""
    from .errors import check_memory

    check_memory(episodes_per_map * maps * BYTES_PER_EPISODE, f"{what} on {maps:,} maps")


def _count(n: int, noun: str) -> str:
    return f"{n} {noun}" + ("" if n == 1 else "s")


def summary_cells(controller: dict, columns) -> list[str]:
    """The summary columns (a task's: `summary_columns`) of one controller's summary entry, formatted."""
    return [fmt.format(controller[key]) for key, fmt in columns]


def summary_columns(task) -> tuple[tuple, str]:
    """The summary tables' columns for `task` (a Task or its name) and their legend (`Task.summary_table_columns`:
    navigation has start found and rooms visited where wall-following has its coverage)."""
    from .tasks import get_task

    return get_task(task).summary_table_columns()


def result_columns(task) -> tuple:
    """results.csv's columns after `controller` and `map_seed` for `task`: COLUMNS, then the task's metrics."""
    from .tasks import get_task

    return COLUMNS + tuple((name, name) for name in get_task(task).metrics)


def _task_summary(m: dict, task) -> dict:
    """Per task metric, its mean over the maps where it is defined (None: none) and, for the task's
    `never_shares`, the share of maps where it is."""
    from .tasks import get_task

    task = get_task(task)
    out = {}
    for name in task.metrics:
        defined = ~np.isnan(m[name])
        if name in task.never_shares:
            out[task.never_shares[name]] = float(defined.mean())
        out[f"mean_{name}"] = float(m[name][defined].mean()) if defined.any() else None
    return out


@dataclass
class ControllerSpec:
    """A controller to compare: its display name, the spec the user gave, and what `simulate` flies."""

    name: str
    spec: str
    source: str  # the file or built-in it came from
    controller: object


def resolve_controller(spec, task="wall-following") -> ControllerSpec:
    """A `.bt` path, an evolve run directory (its best.bt), or a built-in name (`baseline`, `sgba`, ...)."""
    from .controllers import resolve

    text = str(spec)
    path = Path(text)
    controller = resolve(text, task)
    if path.is_dir():
        return ControllerSpec(controller.name, text, str(path / "best.bt"), controller)
    if path.is_file():
        return ControllerSpec(path.stem, text, text, controller)
    return ControllerSpec(getattr(controller, "name", text) or text, text, text, controller)


def _object_spec(obj, task) -> ControllerSpec:
    """A Controller, or a tree (Node / FlatTree) given from Python rather than by name."""
    from .controllers import resolve

    controller = resolve(obj, task)
    name = getattr(controller, "name", "") or "controller"
    return ControllerSpec(name, f"<{type(obj).__name__}>", "python object", controller)


def _unique_names(names: list[str]) -> list[str]:
    """Names that differ from each other, and so do their file labels (results and figures are keyed by them):
    a repeated name gets -2, -3, ... until it is free."""
    out: list[str] = []
    labels: set[str] = set()
    for n in names:
        candidate, k = n, 1
        while candidate in out or file_label(candidate) in labels:
            k += 1
            candidate = f"{n}-{k}"
        out.append(candidate)
        labels.add(file_label(candidate))
    return out


def file_label(name: str) -> str:
    """A controller name made safe for a file name."""
    return re.sub(r"[^A-Za-z0-9._-]+", "_", name).strip("._") or "controller"


@dataclass
class Comparison:
    """The per-map results (`metrics[name][column]`, arrays over `map_seeds`), the summary (JSON-ready) and
    the bootstrap null distributions per (reference, controller) pair."""

    names: list[str]
    specs: list[ControllerSpec]
    map_seeds: list[int]
    metrics: dict[str, dict[str, np.ndarray]]
    summary: dict
    nulls: dict[tuple[str, str], np.ndarray] = field(default_factory=dict, repr=False)
    reference_index: int = 0

    @property
    def reference(self) -> str:
        return self.names[self.reference_index]

    def __repr__(self) -> str:
        means = ", ".join(f"{n} {self.metrics[n]['fitness'].mean():.2f}" for n in self.names)
        return (f"Comparison({len(self.names)} controllers x {len(self.map_seeds)} maps "
                f"(seeds {self.map_seeds[0]}-{self.map_seeds[-1]}), reference {self.reference!r}; "
                f"mean fitness: {means})")

    @property
    def task(self) -> str:
        return self.summary["settings"]["task"]

    @property
    def columns(self) -> tuple:
        """results.csv's columns after controller and map_seed, as (csv name, metric) pairs."""
        return result_columns(self.task)

    @property
    def fitness(self) -> dict[str, np.ndarray]:
        return {n: self.metrics[n]["fitness"] for n in self.names}

    def rows(self) -> list[dict]:
        """The per-map table: a row per (controller, map); a missing lap time is None."""
        out = []
        for n in self.names:
            m = self.metrics[n]
            for j, seed in enumerate(self.map_seeds):
                row = {"controller": n, "map_seed": seed}
                for col, _ in self.columns:
                    v = m[col][j].item()
                    row[col] = None if isinstance(v, float) and math.isnan(v) else v
                out.append(row)
        return out

    def to_csv(self) -> str:
        """results.csv's text: a row per controller and map, a column per metric."""
        buf = io.StringIO()
        w = csv.writer(buf, lineterminator="\n")
        columns = self.columns
        w.writerow(["controller", "map_seed", *(c for c, _ in columns)])
        for row in self.rows():
            # repr gives the shortest exact form of a float, so the file round-trips and is reproducible
            w.writerow([row["controller"], row["map_seed"],
                        *("" if row[c] is None else repr(row[c]) for c, _ in columns)])
        return buf.getvalue()

    def pairs(self) -> list[dict]:
        """Each controller's test against the reference: mean fitness difference, its CI, the one-sided p."""
        return self.summary["comparisons"]

    def figure_makers(self) -> dict:
        """File name -> a function making that matplotlib figure: scatter, distribution, objective space (mean
        fitness against mean collisions, with bootstrap CIs), the task's own (`Task.comparison_figures`:
        navigation's found-radius curve), and a bootstrap figure per pair. Made one at a time, a study's 20
        bootstrap figures are never open at once."""
        from functools import partial

        from .views import plots

        makers = {"scatter.png": partial(plots.scatter, self.fitness, self.map_seeds),
                  "distribution.png": partial(plots.distribution, self.fitness),
                  "objectives.png": partial(plots.objective_space,
                                            {n: self.metrics[n]["fitness"] for n in self.names},
                                            {n: self.metrics[n]["collisions"] for n in self.names},
                                            n_resamples=min(self.summary["settings"]["n_resamples"], 10_000))}
        from .tasks import get_task

        # the task's own (navigation: the found-radius curve)
        makers.update(get_task(self.task).comparison_figures({n: self.metrics[n] for n in self.names}))
        for pair in self.pairs():
            ref, ctl = pair["reference"], pair["controller"]
            makers[f"bootstrap_{file_label(ctl)}_vs_{file_label(ref)}.png"] = partial(
                plots.bootstrap_figure, self.nulls[(ref, ctl)], pair["mean_difference"], pair["p_value"], ref, ctl)
        return makers

    def figures(self) -> dict[str, object]:
        """File name -> matplotlib figure, every one of `figure_makers`."""
        return {name: make() for name, make in self.figure_makers().items()}

    def write(self, directory, dpi: int = 110) -> list[Path]:
        """Write results.csv, summary.json and the figures into `directory` (each file atomically)."""
        return write_results(directory, self.to_csv(), self.summary, self.figure_makers(), dpi)


def write_results(directory, csv_text: str, summary: dict, figure_makers: dict, dpi: int = 110) -> list[Path]:
    """results.csv, summary.json and the figures of `figure_makers` (file name -> a function making it) in
    `directory`, each atomically (a comparison's or a robustness study's folder)."""
    from .fileio import save_figure, write_json, write_text

    out = Path(directory)
    if out.exists() and not out.is_dir():
        raise GebtError(f"{out}: exists and is not a directory")
    paths = [write_text(out / "results.csv", csv_text), write_json(out / "summary.json", summary)]
    for name, make in figure_makers.items():
        paths.append(save_figure(make(), out / name, dpi=dpi))  # save_figure closes it
    return paths


def _check_count(value, name: str, minimum: int) -> int:
    if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or value < minimum:
        raise GebtError(f"{name} must be an integer of at least {minimum}, not {value!r}")
    return int(value)


def compare(controllers, maps: int = 100, map_seed: int = 0, duration: float | None = None,
            sensor_noise: float = 0.02, noise_seed: int = 0, *, task=None,
            dt: float = 0.05, n_resamples: int = 100_000, bootstrap_seed: int = 0, level: float = 0.95,
            threads: int | None = None, crash: str = DEFAULT_CRASH, crash_threshold: float = 0.1,
            sensor_period: float = 0.0, reference=None, progress: bool = False, run_batch=None,
            perturb=None, start: str | None = None) -> Comparison:
    """Fly `controllers` (specs as `resolve_controller` takes them, or Controller objects) on the held-out
    maps map_seed .. map_seed + maps - 1 and compare each with the reference: the first controller, or the
    one `reference` names (its name in the results, or its spec as given). `progress` shows a progress bar
    on stderr (when stderr is a terminal). `task`: the task to fly, a Task or its name (None: the one the run
    folders among the controllers record, else wall-following; gebt.tasks.resolve_task); `duration` None: the
    task's.

    Returns a Comparison: `rows()` is the per-map table, `summary` the summary dict (per controller:
    mean, median, std, min, max fitness, mean collisions, collision share, mean coverage, crash share and mean
    crash time; navigation adds the start-found share and the mean of each of its metrics; per controller but
    the reference: mean difference against the reference, bootstrap p, CI). The crash model, sensor period and
    perturbation are `simulate`'s; `run_batch`: where the episodes fly, as `simulate`
    takes it (`gebt.sim.distributed.DaskBatch`: over a Dask cluster). `start`: the maps' start placement (None: the
    one the run folders among the controllers record when they agree, else the task's default;
    gebt.tasks.infer_start)."""
    from .sim.simulation import simulate
    from .tasks import infer_start
    from .world import held_out_seeds

    task, specs = _specs(controllers, task)
    start = infer_start(task, start, controllers if isinstance(controllers, (list, tuple)) else [controllers])
    _check_count(n_resamples, "the number of bootstrap resamples", 1)  # before the flying, not after
    if not 0 < level < 1:
        raise GebtError(f"the confidence level must be between 0 and 1, not {level}")
    maps = _check_count(maps, "the number of maps", 1)
    map_seed = _check_count(map_seed, "the first map seed", 0)
    check_size(len(specs), maps, f"a comparison of {_count(len(specs), 'controller')}")
    seeds = held_out_seeds(maps, map_seed)
    names = _unique_names([s.name for s in specs])
    for s, n in zip(specs, names):
        s.name = n
    ref_index = _reference_index(reference, specs)
    # a bar over the maps flown and the bootstrap tests on a terminal only: logs and pipes get none
    with Progress(progress and sys.stderr.isatty(), ("{task.description}", "bar", "count", "remaining"),
                  transient=True) as bar:
        flying, testing = bar.add("maps flown", maps), bar.add("bootstrap tests", len(specs) - 1)
        # the noise stream and start pose come from each map's seed only, so flying the maps in several
        # calls gives the same episodes as one call
        parts = []
        for lo in range(0, maps, _MAPS_PER_CALL):
            chunk = seeds[lo:lo + _MAPS_PER_CALL]
            parts.append(simulate([s.controller for s in specs], chunk, task=task, duration=duration, dt=dt,
                                  sensor_noise=sensor_noise, noise_seed=noise_seed, threads=threads, crash=crash,
                                  crash_threshold=crash_threshold, sensor_period=sensor_period,
                                  perturb=perturb, run_batch=run_batch, start=start))
            bar.advance(flying, len(chunk))
        res = parts[0]
        metrics = {n: {col: np.concatenate([getattr(r, attr)[i] for r in parts]) for col, attr in result_columns(task)}
                   for i, n in enumerate(names)}
        pairs, nulls = [], {}
        ref = names[ref_index]
        for n in names:
            if n == ref:
                continue
            a, b = metrics[ref]["fitness"], metrics[n]["fitness"]
            p, null = analysis.bootstrap_test(a, b, n_resamples, bootstrap_seed)
            lo, hi = analysis.bootstrap_ci(a, b, n_resamples, bootstrap_seed, level)
            nulls[(ref, n)] = null
            pairs.append({"reference": ref, "controller": n, "mean_difference": analysis.mean_difference(a, b),
                          "p_value": p, "ci_level": level, "ci_low": lo, "ci_high": hi})
            bar.advance(testing)

    per_controller = []
    for s in specs:
        m = metrics[s.name]
        per_controller.append({"name": s.name, "spec": s.spec, "source": s.source,
                               **analysis.summarize(m["fitness"], m["collisions"], m["coverage"]),
                               "mean_band_seconds": float(np.mean(m["band_seconds"])),
                               "mean_distance": float(np.mean(m["distance"])),
                               "lap_share": float(np.mean(~np.isnan(m["lap_time"]))),
                               **_crash_summary(m["crash_time"], res.duration), **_task_summary(m, task)})
    summary = {
        "settings": {"task": res.task, "maps": maps, "map_seeds": [seeds[0], seeds[-1]], "duration": res.duration,
                     "dt": res.dt, "sensor_noise": res.sensor_noise, "noise_seed": res.noise_seed,
                     "crash": res.crash, "crash_threshold": res.crash_threshold, "sensor_period": res.sensor_period,
                     "n_resamples": int(n_resamples), "bootstrap_seed": int(bootstrap_seed),
                     "reference": ref, "difference": f"controller minus reference ({ref})",
                     "p_value": "share of pooled-bootstrap mean differences >= the observed one (one-sided)"},
        "controllers": per_controller,
        "comparisons": pairs,
    }
    if res.perturb:  # only then: a nominal comparison's summary is as it was
        summary["settings"]["perturb"] = res.perturb
    if task.start_choice:  # only then: a wall-following summary is as it was
        summary["settings"]["start"] = start
    return Comparison(names, specs, seeds, metrics, summary, nulls, ref_index)


def _reference_index(reference, specs: list[ControllerSpec]) -> int:
    """The position of the controller `reference` names (by result name or by the spec given); None: 0."""
    if reference is None:
        return 0
    for key in ("name", "spec"):
        for i, s in enumerate(specs):
            if str(reference) == getattr(s, key):
                return i
    raise GebtError(f"reference {reference!r} is not one of the controllers compared "
                    f"({', '.join(s.name for s in specs)})")


def _crash_summary(crash_time: np.ndarray, duration: float) -> dict:
    """Share of maps with a crash (a touch or a true range below the threshold), the mean crash time over those
    maps (None: no crash) and the mean time flown before a crash over all maps (the duration when none)."""
    crashed = ~np.isnan(crash_time)
    return {"crash_share": float(crashed.mean()),
            "mean_crash_time": float(crash_time[crashed].mean()) if crashed.any() else None,
            "mean_time_before_crash": float(np.where(crashed, crash_time, duration).mean())}


def summary_tables(comparison: Comparison) -> list:
    """Rich tables of the summary: one row per controller, then one per controller against the reference."""
    from rich.table import Table

    s = comparison.summary
    st = s["settings"]
    from .tasks import get_task

    t = get_task(st["task"])
    columns, legend = t.summary_table_columns()
    task = f", task {t.name}" if t.named_in_titles else ""
    perturbed = f", perturbed ({', '.join(st['perturb'])})" if st.get("perturb") else ""
    per = Table(title=f"{st['maps']} held-out maps (seeds {st['map_seeds'][0]}-{st['map_seeds'][1]}), "
                      f"{st['duration']:g} s episodes, crash model {st['crash']}{task}{perturbed}", caption=legend)
    for col in ("controller", *(key for key, _ in columns)):
        per.add_column(col, justify="left" if col == "controller" else "right", overflow="fold")
    for c in s["controllers"]:
        per.add_row(c["name"], *summary_cells(c, columns))
    tables = [per]
    for title, caption, more in t.summary_tables():  # navigation: coming home
        extra = Table(title=title, caption=caption)
        for col in ("controller", *(header for _, header, _ in more)):
            extra.add_column(col, justify="left" if col == "controller" else "right", overflow="fold")
        for c in s["controllers"]:
            extra.add_row(c["name"], *("-" if c.get(key) is None else fmt.format(c[key]) for key, _, fmt in more))
        tables.append(extra)
    if not s["comparisons"]:
        return tables
    level = s["comparisons"][0]["ci_level"]
    pairs = Table(title=f"against {comparison.reference} (difference = controller minus reference; "
                        f"one-sided bootstrap p, {st['n_resamples']:,} resamples)")
    for col in ("controller", "difference", "p", f"{100 * level:g}% CI"):
        pairs.add_column(col, justify="left" if col == "controller" else "right", overflow="fold")
    for p in s["comparisons"]:
        pairs.add_row(p["controller"], f"{p['mean_difference']:+.3f}",
                      analysis.format_p(p["p_value"], st["n_resamples"]), f"[{p['ci_low']:+.3f}, {p['ci_high']:+.3f}]")
    return [*tables, pairs]


def _specs(controllers, task) -> tuple:
    """The Task (`task`, a Task or a name, or the one the run folders among the controllers record:
    gebt.tasks.resolve_task) and the controllers resolved in it."""
    from .tasks import resolve_task

    if isinstance(controllers, (str, Path)):
        controllers = [controllers]
    task = resolve_task(task, controllers)
    specs = [resolve_controller(c, task) if isinstance(c, (str, Path)) else _object_spec(c, task)
             for c in controllers]
    if not specs:
        raise GebtError("no controllers given")
    return task, specs


def trajectories(controllers, map_seed: int, *, duration: float | None = None, sensor_noise: float = 0.02,
                 noise_seed: int = 0, task=None, dt: float = 0.05, names=None,
                 crash: str = DEFAULT_CRASH, crash_threshold: float = 0.1, sensor_period: float = 0.0,
                 start: str | None = None):
    """Fly each controller on held-out map `map_seed` (same start and noise stream for all) and draw the
    map with every path in its own colour (thesis Figs. 7-9; navigation: the outbound and return halves, and
    where the start was found). `task`, `duration` and `start` as `compare` takes them. Returns (figure,
    {name: Episode})."""
    from .views import plots
    from .sim.simulation import fly
    from .tasks import infer_start

    from .world import held_out_seeds

    task, specs = _specs(controllers, task)
    start = infer_start(task, start, controllers if isinstance(controllers, (list, tuple)) else [controllers])
    (map_seed,) = held_out_seeds(1, _check_count(map_seed, "the map seed", 0))
    names = list(names) if names else _unique_names([s.name for s in specs])
    episodes = {n: fly(s.controller, map_seed, task=task, duration=duration, dt=dt, sensor_noise=sensor_noise,
                       noise_seed=noise_seed, crash=crash, crash_threshold=crash_threshold,
                       sensor_period=sensor_period, start=start) for n, s in zip(names, specs)}
    return plots.trajectories_figure(episodes), episodes
