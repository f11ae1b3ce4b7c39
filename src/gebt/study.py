"""Studies: a grid of evolutions (settings x seeds x tasks), then every final tree, with reference controllers,
on the same held-out maps; resumable, in this process or as Dask tasks.

A study file (TOML; every table but [grid] optional):

    [study]
    name = "maps per generation"
    [base]        # evolve settings every run shares (EvolveConfig names; default: the thesis's)
    generations = 50
    [grid]        # evolve settings to vary, each a list: every combination is a run
    seed = [1, 2, 3, 4]
    maps_per_generation = [1, 3]
    [heldout]     # the comparison at the end (gebt.comparison.compare's settings)
    references = ["baseline", "sgba"]
    maps = 100

A *setting* is a combination of the grid's values other than the seed; its runs differ only by seed. The
study folder holds `runs/<run>/` (ordinary evolve run folders), `comparison/<task>/` (`gebt compare`'s output
for references + runs), `study.csv` (a row per run), `summary.csv` and `summary.json` (by setting: mean and
bootstrap CI over seeds), `figures/`. Running it again skips finished runs and resumes interrupted ones from
their checkpoints; since a run resumed from a checkpoint ends bit-identical to an unbroken one and the
comparison is deterministic, the files come out identical to a study that ran straight through.
"""

from __future__ import annotations

import dataclasses
import itertools
import json
import threading
import time
from contextlib import nullcontext
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from .errors import GebtError
from .evolution import EvolveConfig
from .progress import Progress

# duration None: each task's own (wall-following 300 s, navigation 600 s); crash None: the runs' model when they
# share one, else the default (a study folder's summary.json keeps the model its comparison flew: `_heldout_crash`)
HELDOUT_DEFAULTS = {"references": ["baseline", "sgba"], "maps": 100, "map_seed": 0, "duration": None,
                    "sensor_noise": 0.02, "noise_seed": 0, "resamples": 100_000, "bootstrap_seed": 0,
                    "level": 0.95, "crash": None}
TABLES = ("study", "base", "grid", "heldout")
RUN_FIELDS = ["run", "setting", "task", "seed"]
METRIC_FIELDS = ["training_fitness", "last_generation_max", "heldout_mean", "heldout_ci_low", "heldout_ci_high",
                 "heldout_median", "heldout_std", "collisions", "collision_share", "coverage", "band_seconds",
                 "distance", "lap_share", "reference_difference", "reference_p"]
# then each task's own (`Task.study_fields`: navigation's found shares, rooms visited, closest return), when the
# study has runs of that task


def __getattr__(name):
    if name == "NAVIGATION_FIELDS":  # this module's before the tasks owned their study.csv columns
        import warnings

        from .tasks import get_task

        warnings.warn("gebt.study.NAVIGATION_FIELDS is deprecated: the task's own, "
                      "get_task('navigation').study_fields", DeprecationWarning, stacklevel=2)
        return [f for f, _ in get_task("navigation").study_fields]
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


SUMMARY_FIELDS = ["setting", "runs", "heldout_mean", "heldout_ci_low", "heldout_ci_high", "heldout_min",
                  "heldout_max", "training_fitness", "collisions", "coverage"]


@dataclass
class StudyRun:
    name: str  # its folder under runs/
    setting: str  # the setting's label: its grid values other than the seed
    values: dict  # its grid values
    config: EvolveConfig


@dataclass
class StudySpec:
    """A parsed, checked study file: the runs to make and the held-out comparison's settings."""

    name: str
    grid: dict  # key -> values, in the file's order
    runs: list[StudyRun]
    heldout: dict
    named: frozenset = frozenset()  # the evolve settings the file gives ([base] and [grid])

    @property
    def settings(self) -> list[str]:
        return list(dict.fromkeys(r.setting for r in self.runs))

    @classmethod
    def load(cls, path: str | Path) -> "StudySpec":
        from .fileio import read_toml

        path = Path(path)
        data = read_toml(path, "study file")
        spec = cls.from_mapping(data, str(path), default_name=path.stem)
        for r in spec.runs:  # a grammar file is named relative to the study file, as evolve's config is
            if r.config.grammar and not Path(r.config.grammar).is_absolute():
                r.config = dataclasses.replace(r.config, grammar=str(path.parent / r.config.grammar))
        return spec

    @classmethod
    def from_mapping(cls, data: dict, source: str = "study", default_name: str = "study") -> "StudySpec":
        for key, value in data.items():
            if key not in TABLES:
                raise GebtError(f"{source}: unknown table [{key}] (a study file has {', '.join(TABLES)})")
            if not isinstance(value, dict):
                raise GebtError(f"{source}: '{key}' must be a table ([{key}])")
        study = dict(data.get("study", {}))
        name = study.pop("name", default_name)
        if study:
            raise GebtError(f"{source}: [study]: unknown option '{next(iter(study))}' (only 'name')")
        if not isinstance(name, str) or not name:
            raise GebtError(f"{source}: [study] name must be a non-empty string")
        from .comparison import file_label

        base = dict(data.get("base", {}))
        EvolveConfig.from_mapping(base, f"{source}: [base]")  # unknown names and wrong types, named
        grid = _grid(data.get("grid", {}), base, source)
        heldout = _heldout(data.get("heldout", {}), source)
        runs, names = [], set()
        for combo in itertools.product(*grid.values()):
            values = dict(zip(grid, combo))
            cfg = EvolveConfig.from_mapping({**base, **values}, f"{source}: [grid]")
            label = ", ".join(f"{k}={v}" for k, v in values.items() if k != "seed") or "base"
            run = file_label("_".join(f"{k}-{v}" for k, v in values.items()))
            if run in names:
                raise GebtError(f"{source}: two grid combinations make the same run name {run!r}")
            names.add(run)
            try:
                cfg.validate()
            except GebtError as e:
                raise GebtError(f"{source}: run {run}: {e}") from None
            runs.append(StudyRun(run, label, values, cfg))
        _check_heldout(heldout, runs, source)
        named = frozenset(k.replace("-", "_") for k in base) | frozenset(grid)
        return cls(name, grid, runs, heldout, named)


def _check_heldout(heldout: dict, runs: list, source: str) -> None:
    """Every reference controller resolves on every task of the grid, and each task's comparison fits in
    memory: a spec one task does not know (SGBA's wall-follower options on navigation) fails now, not after
    hours of runs."""
    from .comparison import check_size, resolve_controller
    from .tasks import get_task

    references = heldout["references"]
    for name in dict.fromkeys(r.config.task for r in runs):
        task = get_task(name)
        n = len(references) + sum(r.config.task == name for r in runs)
        try:
            check_size(n, heldout["maps"], f"the {name} comparison of {n} controllers")
        except GebtError as e:
            raise GebtError(f"{source}: [heldout] maps: {e}") from None
        for ref in references:
            try:
                resolve_controller(ref, task)
            except GebtError as e:
                raise GebtError(f"{source}: [heldout] references: {ref!r} on the {name} runs: {e}") from None


def _grid(grid: dict, base: dict, source: str) -> dict:
    fields = {f.name for f in dataclasses.fields(EvolveConfig)}
    if not grid:
        raise GebtError(f"{source}: the grid is empty: give [grid] at least one evolve setting with a list of "
                        "values, e.g. seed = [1, 2, 3]")
    out = {}
    for key, values in grid.items():
        name = key.replace("-", "_")
        if name not in fields:
            raise GebtError(f"{source}: [grid]: unknown setting '{key}'")
        if name in {k.replace("-", "_") for k in base}:
            raise GebtError(f"{source}: '{key}' is in both [base] and [grid]; give it in one of them")
        if not isinstance(values, list):
            raise GebtError(f"{source}: [grid] '{key}' must be a list of values, not {values!r}")
        if not values:
            raise GebtError(f"{source}: [grid] '{key}' is an empty list: the grid would hold no run")
        if len(set(map(repr, values))) != len(values):
            raise GebtError(f"{source}: [grid] '{key}' lists a value twice")
        out[name] = values
    return out


def _heldout(table: dict, source: str) -> dict:
    from .sim.simulation import check_settings
    from .world import DEFAULT_TASK

    out = dict(HELDOUT_DEFAULTS)
    for key, value in table.items():
        name = key.replace("-", "_")
        if name not in out:
            raise GebtError(f"{source}: [heldout]: unknown option '{key}' (options: {', '.join(out)})")
        out[name] = value
    refs = out["references"]
    if not isinstance(refs, list) or not refs or not all(isinstance(r, str) and r for r in refs):
        raise GebtError(f"{source}: [heldout] references must be a non-empty list of controllers, "
                        f"e.g. [\"baseline\", \"sgba\"]")
    for name in ("maps", "resamples"):
        v = out[name]
        if isinstance(v, bool) or not isinstance(v, int) or v < 1:
            raise GebtError(f"{source}: [heldout] {name} must be a whole number of at least 1, not {v!r}")
    for name in ("map_seed", "bootstrap_seed"):
        v = out[name]
        if isinstance(v, bool) or not isinstance(v, int) or v < 0:
            raise GebtError(f"{source}: [heldout] {name} must be a whole number of 0 or more, not {v!r}")
    from .world import CRASH_MODEL_NAMES

    if out["crash"] is not None and out["crash"] not in CRASH_MODEL_NAMES:
        raise GebtError(f"{source}: [heldout] crash must be one of {', '.join(CRASH_MODEL_NAMES)}, "
                        f"not {out['crash']!r}")
    level = out["level"]
    if isinstance(level, bool) or not isinstance(level, (int, float)) or not 0 < level < 1:
        raise GebtError(f"{source}: [heldout] level must be between 0 and 1, not {level!r}")
    try:
        _, duration, _, _, out["sensor_noise"], out["noise_seed"] = check_settings(
            DEFAULT_TASK, out["duration"], 0.05, out["sensor_noise"], out["noise_seed"])
        out["duration"] = None if out["duration"] is None else duration
    except GebtError as e:
        raise GebtError(f"{source}: [heldout]: {e}") from None
    return out


# --- one run (what a worker does) ------------------------------------------------------------------------

# Runs in one process take turns: their kernel calls must not enter numba's threading layer (workqueue) from
# two threads at once (as fly_chunk's lock in gebt.sim.distributed).
_RUN_LOCK = threading.Lock()


def run_one(out: str, config: dict, threads: int | None = None) -> str:
    """Make the run `config` (EvolveConfig fields) in folder `out`, or finish or skip it: 'new', 'resumed'
    (from its last checkpoint), 'continued' (a finished run taken to the study's larger generation count) or
    'finished earlier'. Plain data in and out: it runs on Dask workers."""
    from .evolution import evolve, run_status

    path, cfg = Path(out), EvolveConfig(**config).validate()
    with _RUN_LOCK:
        if not (path / "config.toml").is_file():
            evolve(cfg, path, threads=threads, progress=False)
            return "new"
        if EvolveConfig.from_run(path).digest() != cfg.digest():  # generations aside
            raise GebtError(f"{path}: this run folder holds another configuration than the study gives it "
                            "(was the study file changed?); move the folder away or restore the study file")
        finished, _, asked = run_status(path)
        if finished and asked == cfg.generations:
            return "finished earlier"
        evolve(None, path, resume=True, generations=cfg.generations, threads=threads, progress=False)
        return "continued" if finished else "resumed"


# --- the study -------------------------------------------------------------------------------------------

@dataclass
class StudyResult:
    dir: Path
    spec: StudySpec
    statuses: dict  # run -> 'new' / 'resumed' / 'continued' / 'finished earlier'
    rows: list[dict]  # study.csv
    summary: list[dict]  # summary.csv

    def __repr__(self) -> str:
        counts = {}
        for status in self.statuses.values():
            counts[status] = counts.get(status, 0) + 1
        return (f"StudyResult({self.dir}: {len(self.rows)} runs ({', '.join(f'{n} {s}' for s, n in counts.items())}), "
                f"{len(self.summary)} settings in summary.csv)")


def study(spec, out, *, scheduler: str | None = None, workers: int | None = None, client=None,
          progress: bool = False, run_task=run_one) -> StudyResult:
    """Run the study `spec` (a study file, its parsed TOML as a dict, or a StudySpec) into folder `out`.

    Runs go to a Dask cluster (`scheduler` address, `workers` for a LocalCluster here, or a `client`), one
    task each, or run one after another in this process. The held-out comparison flies its episodes on the
    same cluster. `run_task(out, config, threads)` makes one run (default `run_one`; tests inject faults)."""
    if isinstance(spec, (str, Path)):
        spec = StudySpec.load(spec)
    elif isinstance(spec, dict):
        spec = StudySpec.from_mapping(spec)
    elif not isinstance(spec, StudySpec):
        raise GebtError(f"a study is a study file, a dict or a StudySpec, not {type(spec).__name__}")
    out = Path(out)
    _check_study_folder(out)
    if client is not None and (scheduler is not None or workers is not None):
        raise GebtError("give a client, or a scheduler / workers, not both")
    from .sim.distributed import DaskBatch, cluster

    spec = _keep_recorded_crash(spec, out)
    with cluster(scheduler, workers) if client is None else nullcontext(client) as c:
        statuses = _execute(spec, out, c, progress, run_task)
        return _analyse(spec, out, statuses, None if c is None else DaskBatch(c))


STUDY_ENTRIES = {"runs", "comparison", "figures", "study.csv", "summary.csv", "summary.json"}


def _check_study_folder(out: Path) -> None:
    """A study writes into a new folder or one of its own (to resume it), never beside other files: an
    evolve run folder, or any folder with files a study would not write, is refused before any work."""
    if out.exists() and not out.is_dir():
        raise GebtError(f"{out}: exists and is not a folder")
    if not out.is_dir():
        return
    if (out / "config.toml").is_file():
        raise GebtError(f"{out}: is an evolve run folder, not a study folder; choose another folder for the study")
    foreign = sorted(p.name for p in out.iterdir() if p.name not in STUDY_ENTRIES and not p.name.startswith("."))
    if foreign:
        raise GebtError(f"{out}: exists and is not a study folder (it holds {', '.join(foreign[:3])}"
                        f"{', ...' if len(foreign) > 3 else ''}); choose a new or empty folder, or the folder of "
                        "the study to resume")


def _keep_recorded_crash(spec: StudySpec, out: Path) -> StudySpec:
    """A study file that names no crash model continues a study folder under the model its runs were made with:
    the default was `block` before it became `stop`, and a study written then keeps its runs and results."""
    if "crash" in spec.named:
        return spec
    recorded = {EvolveConfig.from_run(p.parent).crash for r in spec.runs
                if (p := out / "runs" / r.name / "config.toml").is_file()}
    if len(recorded) != 1:  # a new study; or runs that disagree, which `run_one` refuses by name
        return spec
    (crash,) = recorded
    runs = [dataclasses.replace(r, config=dataclasses.replace(r.config, crash=crash)) for r in spec.runs]
    return dataclasses.replace(spec, runs=runs)


def _heldout_crash(spec: StudySpec, out: Path) -> str:
    """The crash model the held-out comparison flies: [heldout] crash; else the one a study folder's summary.json
    records (none: `block`, the only model comparisons flew before the option); else the runs' when they share
    one, as trees are best judged under the model they were evolved under; else the default."""
    from .world import DEFAULT_CRASH, RECORDED_CRASH

    if spec.heldout["crash"] is not None:
        return spec.heldout["crash"]
    try:
        held = json.loads((out / "summary.json").read_text(encoding="utf-8"))["heldout"]
        return held.get("crash", RECORDED_CRASH) if isinstance(held, dict) else RECORDED_CRASH
    except (OSError, ValueError, KeyError, TypeError):
        pass
    models = {r.config.crash for r in spec.runs}
    return models.pop() if len(models) == 1 else DEFAULT_CRASH


def _execute(spec: StudySpec, out: Path, client, progress: bool, run_task) -> dict:
    tasks = [(r.name, str(out / "runs" / r.name), dataclasses.asdict(r.config)) for r in spec.runs]
    statuses = {}
    # runs done / running / left and the elapsed time (stdout keeps the results, as evolve's)
    with Progress(progress, (f"study {spec.name}: runs", "count", "bar", "{task.fields[state]}", "elapsed")) as bar:
        runs = bar.add("study", len(tasks), state="")

        def show(done: int, running: int):
            left = len(tasks) - done - running
            bar.update(runs, completed=done, state=f"{done} done, {running} running, {left} left")

        if client is None:
            for name, path, cfg in tasks:
                show(len(statuses), 1)
                statuses[name] = run_task(path, cfg, None)
            show(len(statuses), 0)
            return statuses
        from .sim.distributed import dask_distributed, worker_threads

        d = dask_distributed()
        futures = {client.submit(run_task, path, cfg, 1, pure=False, key=f"gebt-run-{name}-{time.time_ns()}"): name
                   for name, path, cfg in tasks}
        pending = set(futures)
        try:
            while pending:
                try:
                    done, pending = d.wait(pending, timeout=0.5, return_when="FIRST_COMPLETED")
                except TimeoutError:
                    done = set()
                for f in done:
                    statuses[futures[f]] = f.result()  # a run's error (GebtError) surfaces here
                if progress:  # the scheduler hands workers more tasks than threads: at most a thread each runs
                    keys = {f.key for f in pending}
                    assigned = sum(k in keys for ks in client.processing().values() for k in ks)
                    show(len(statuses), min(assigned, worker_threads(client)))
        finally:
            client.cancel(list(pending))
    return {name: statuses[name] for name, _, _ in tasks}


def _analyse(spec: StudySpec, out: Path, statuses: dict, run_batch) -> StudyResult:
    import matplotlib.pyplot as plt

    from . import analysis
    from .comparison import compare, file_label
    from .evolution import Run, csv_text
    from .fileio import save_figure, write_json, write_text
    from .views.plots import evolution_figure, study_figure
    from .tasks import get_task

    h = {**spec.heldout, "crash": _heldout_crash(spec, out)}
    runs = {r.name: Run.load(out / "runs" / r.name) for r in spec.runs}
    rows, references = [], {}
    # each task resolved once here and passed down whole (compare, its controllers, its maps)
    tasks = {name: get_task(name) for name in dict.fromkeys(r.config.task for r in spec.runs)}
    durations = {task: t.duration if h["duration"] is None else h["duration"] for task, t in tasks.items()}
    for task, t in tasks.items():
        members = [r for r in spec.runs if r.config.task == task]
        cmp = compare(h["references"] + [str(out / "runs" / r.name) for r in members], maps=h["maps"],
                      map_seed=h["map_seed"], duration=durations[task], sensor_noise=h["sensor_noise"],
                      noise_seed=h["noise_seed"], task=t, crash=h["crash"], n_resamples=h["resamples"],
                      bootstrap_seed=h["bootstrap_seed"], level=h["level"], run_batch=run_batch)
        cmp.write(out / "comparison" / file_label(task))
        per = cmp.summary["controllers"]
        pairs = {p["controller"]: p for p in cmp.pairs()}
        n_ref = len(h["references"])
        references[task] = [{k: c[k] for k in ("name", "spec", "mean", "median", "std", "mean_collisions",
                                               "collision_share", "mean_coverage")} for c in per[:n_ref]]
        for k, r in enumerate(members):
            c, name = per[n_ref + k], cmp.names[n_ref + k]
            lo, hi = analysis.bootstrap_mean_ci(cmp.fitness[name], h["resamples"], h["bootstrap_seed"], h["level"])
            run = runs[r.name]
            rows.append({"run": r.name, "setting": r.setting, "task": task, "seed": r.config.seed,
                         **{key: v for key, v in r.values.items() if key not in ("task", "seed")},
                         "training_fitness": run.best_fitness, "last_generation_max": run.logbook[-1]["max"],
                         "heldout_mean": c["mean"], "heldout_ci_low": lo, "heldout_ci_high": hi,
                         "heldout_median": c["median"], "heldout_std": c["std"], "collisions": c["mean_collisions"],
                         "collision_share": c["collision_share"], "coverage": c["mean_coverage"],
                         "band_seconds": c["mean_band_seconds"], "distance": c["mean_distance"],
                         "lap_share": c["lap_share"], "reference_difference": pairs[name]["mean_difference"],
                         "reference_p": pairs[name]["p_value"],
                         **{field: c[key] for field, key in t.study_fields}})
    order = {r.name: i for i, r in enumerate(spec.runs)}
    rows.sort(key=lambda row: order[row["run"]])
    grid_fields = [k for k in spec.grid if k not in ("task", "seed")]
    task_fields = list(dict.fromkeys(field for t in tasks.values() for field, _ in t.study_fields))
    write_text(out / "study.csv", csv_text(RUN_FIELDS + grid_fields + METRIC_FIELDS + task_fields, rows))

    summary, figure_rows = [], []
    for setting in spec.settings:
        members = [row for row in rows if row["setting"] == setting]
        means = [row["heldout_mean"] for row in members]
        lo, hi = analysis.bootstrap_mean_ci(means, h["resamples"], h["bootstrap_seed"], h["level"])
        summary.append({"setting": setting, "runs": len(members), "heldout_mean": float(np.mean(means)),
                        "heldout_ci_low": lo, "heldout_ci_high": hi, "heldout_min": min(means),
                        "heldout_max": max(means),
                        "training_fitness": float(np.mean([row["training_fitness"] for row in members])),
                        "collisions": float(np.mean([row["collisions"] for row in members])),
                        "coverage": float(np.mean([row["coverage"] for row in members]))})
        figure_rows.append((members[0]["task"], (setting, means, summary[-1]["heldout_mean"], lo, hi)))
    write_text(out / "summary.csv", csv_text(SUMMARY_FIELDS, summary))
    write_json(out / "summary.json", {
        "study": spec.name, "runs": len(rows), "grid": spec.grid,
        # the duration flown: one number when the tasks share it, else by task
        "heldout": {**h, "duration": next(iter(durations.values())) if len(set(durations.values())) == 1
                    else durations},
        "references": references,
        "settings": summary,
        "ci": f"percentile bootstrap of the mean ({h['resamples']} resamples, seed {h['bootstrap_seed']}, "
              f"level {h['level']}): over maps in study.csv, over the runs (seeds) of a setting here"})
    by_task = {task: ([row for t, row in figure_rows if t == task], {c["name"]: c["mean"] for c in references[task]})
               for task in tasks}
    figures = {"heldout.png": study_figure(by_task, title=f"{spec.name}: held-out fitness by setting")}
    for setting in spec.settings:
        members = [r for r in spec.runs if r.setting == setting]
        figures[f"fitness_{file_label(setting)}.png"] = evolution_figure(
            [(f"seed {r.config.seed}", runs[r.name].logbook) for r in members], title=f"{spec.name}: {setting}")
    for name, fig in figures.items():
        save_figure(fig, out / "figures" / name, dpi=110)
        plt.close(fig)
    return StudyResult(out, spec, statuses, rows, summary)
