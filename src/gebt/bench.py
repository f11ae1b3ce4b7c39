"""Benchmarks that print figures (never timed tests): decoding, the simulator kernel, whole evolutions.

- `decode_figures` times `Mapper.decode` (bits -> codons -> numba derivation -> flat tree) one call at a time,
  after a warm-up, on random genotypes, baseline genotypes (an initial population) and mutated ones (offspring).
  Target: median <= 100 us for a 2,000-bit genotype (one 100 x 100 evolution decodes 10,000).
- `kernel_figures` flies a thesis-size batch (100 trees derived from the task's baseline x 100 random maps
  of the task x its episode length: wall-following 300 s, navigation 600 s) on all cores and reports
  agent-steps per second, the batch's wall time, peak resident memory and the time it took to compile or
  load the cached kernels. It also reports the CPU time the batch took, since on a machine
  shared with other jobs the wall time depends on how many cores were free, and the agent-steps per
  CPU-second of the per-episode path (every episode alone: no lockstep group, its own noise draws) beside it.
- `perturbation_figures` flies one batch nominal and under a perturbation (gebt.sim.perturb), alternating in one
  process, and reports both rates and their ratio (goal: the crazyflie preset within 25 % of nominal).
- `distributed_figures` flies one batch on a Dask LocalCluster of 1 worker x 1 thread and of N workers x 1
  thread (scaling efficiency = t1 / (N tN); goal >= 85 %), and a whole evolution in-process against one on
  the N-worker cluster (goal: at most 20 % slower).
`gebt bench` prints them; `python -m gebt.bench` prints the decode figures alone.
"""

from __future__ import annotations

import os
import resource
import sys
import time

import numpy as np


def baseline_mutants(n: int, seed: int = 0, flips: int = 4, task: str = "wall-following", sensors=None) -> list:
    """n trees decoded from `task`'s baseline genotypes over `sensors` (None: the task's default set) with
    `flips` random bit flips each (the thesis's mutation flips about 4 bits), like an early evolution
    population; the first is the baseline itself."""
    from .mapping import Mapper
    from .tasks import get_task
    from .trees import load_tree

    sensors = get_task(task).sensor_set(sensors)
    mapper = Mapper(sensors=sensors)
    baseline = load_tree("baseline", sensors)
    rng = np.random.default_rng(seed)
    out = [baseline]
    while len(out) < n:
        bits = mapper.encode(baseline, seed=len(out)).copy()
        bits[rng.choice(bits.size, flips, replace=False)] ^= 1
        out.append(mapper.decode(bits).tree)
    return out


def _peak_rss_mb() -> float:
    peak = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
    return peak / (1024 * 1024) if sys.platform == "darwin" else peak / 1024


def flown_steps(res) -> int:
    """The agent-steps a batch (a BatchResult) flew: every episode's ticks, under `stop` only up to the tick its
    crash ended it on, so that a rate is of steps flown under every crash model (the default, stop, would
    otherwise be credited with the ticks after each crash)."""
    n_ticks = int(round(res.duration / res.dt))
    if res.crash != "stop":
        return res.fitness.size * n_ticks
    ended = np.where(np.isnan(res.crash_time), n_ticks, np.round(res.crash_time / res.dt) + 1)
    return int(np.minimum(ended, n_ticks).sum())


def kernel_figures(n_trees: int = 100, n_maps: int = 100, duration: float | None = None, dt: float = 0.05,
                   threads: int | None = None, seed: int = 0, task: str = "wall-following", sensors=None,
                   **model) -> dict:
    """Fly n_trees mutants of `task`'s baseline over `sensors` (None: the task's default set) on its held-out
    maps 0..n_maps-1 for `duration` s (None: the task's) and measure. Returns a dict of figures. `model`:
    `simulate`'s crash model and sensor period options."""
    t0 = time.perf_counter()
    import numba

    from .sim.simulation import simulate
    from .tasks import get_task

    import_s = time.perf_counter() - t0
    task = get_task(task)
    duration = task.duration if duration is None else duration
    sensors = task.sensor_set(sensors)
    trees = baseline_mutants(n_trees, seed, task=task.name, sensors=sensors)
    t0 = time.perf_counter()
    maps = [task.make_map(s) for s in range(n_maps)]
    maps_s = time.perf_counter() - t0
    # the first call compiles the kernels or loads them from numba's cache
    t0 = time.perf_counter()
    simulate(trees[:1], maps[:1], task=task, duration=dt, dt=dt, threads=threads, sensors=sensors)
    warmup_s = time.perf_counter() - t0
    t0, c0 = time.perf_counter(), time.process_time()
    res = simulate(trees, maps, task=task, duration=duration, dt=dt, threads=threads, sensors=sensors, **model)
    batch_s, cpu_s = time.perf_counter() - t0, time.process_time() - c0
    steps = flown_steps(res)
    # the per-episode path (every episode a group of its own: no lockstep, its own noise draws): all the trees
    # on a tenth of the maps (at least one) right after, in the same process
    import functools

    from .sim.kernel import run_batch

    some = max(1, n_maps // 10)
    alone = functools.partial(run_batch, group_max=1)
    c0 = time.process_time()
    few = simulate(trees, maps[:some], task=task, duration=duration, dt=dt, threads=threads, run_batch=alone,
                   sensors=sensors, **model)
    per_episode_cpu_s = time.process_time() - c0
    return {
        "task": task.name, "trees": n_trees, "maps": n_maps, "duration_s": duration, "dt_s": dt,
        "threads": threads or numba.config.NUMBA_NUM_THREADS,
        "agent_steps": steps,
        "batch_wall_s": batch_s,
        "agent_steps_per_s": steps / batch_s,
        "cpu_s": cpu_s,  # CPU time of all threads: on a machine shared with other jobs, wall time suffers
        "agent_steps_per_cpu_s": steps / cpu_s,
        "per_episode_agent_steps_per_cpu_s": flown_steps(few) / per_episode_cpu_s,
        "compile_or_cache_load_s": warmup_s,
        "import_s": import_s,
        "map_generation_s": maps_s,
        "peak_rss_mb": _peak_rss_mb(),
        "mean_fitness": float(res.fitness.mean()),
        "collision_share": float((res.collisions > 0).mean()),
        "crash_share": float((~np.isnan(res.crash_time)).mean()),
    }


def perturbation_figures(perturb="crazyflie", n_trees: int = 30, n_maps: int = 30, duration: float = 300.0,
                         rounds: int = 6, threads: int | None = 1, seed: int = 0, **model) -> dict:
    """The cost of a perturbation: the same batch flown nominal and perturbed, alternating in one process for
    `rounds` rounds (so load changes hit both alike), agent-steps per CPU-second of each; best and median
    over the rounds, and perturbed / nominal of the bests."""
    from .sim.simulation import simulate
    from .tasks import get_task
    from .world import DEFAULT_TASK

    trees = baseline_mutants(n_trees, seed)
    maps = [get_task(DEFAULT_TASK).map(s) for s in range(n_maps)]
    steps = {}
    for p in (None, perturb):  # compile or load both variants before timing
        simulate(trees[:1], maps[:1], duration=1.0, threads=threads, perturb=p, **model)
    rates: dict = {"nominal": [], "perturbed": []}
    for _ in range(rounds):
        for name, p in (("nominal", None), ("perturbed", perturb)):
            c0 = time.process_time()
            res = simulate(trees, maps, duration=duration, threads=threads, perturb=p, **model)
            cpu = time.process_time() - c0
            steps[name] = flown_steps(res)
            rates[name].append(steps[name] / cpu)
    out = {"perturb": str(perturb), "agent_steps": steps["nominal"], "rounds": rounds, "threads": threads}
    for name, r in rates.items():
        out[f"{name}_best"], out[f"{name}_median"] = float(np.max(r)), float(np.median(r))
    out["ratio_best"] = out["perturbed_best"] / out["nominal_best"]
    out["ratio_median"] = out["perturbed_median"] / out["nominal_median"]
    return out


MUTATION_RATE = 0.002  # SPEC 8's per-bit flip probability
N_ENCODED = 100  # distinct baseline genotypes, reused round-robin (encoding is slow Python)


def _time_decodes(mapper, genotypes) -> np.ndarray:
    """Microseconds per decode, one call each."""
    out = np.empty(len(genotypes))
    clock = time.perf_counter_ns
    for i, bits in enumerate(genotypes):
        start = clock()
        mapper.decode(bits)
        out[i] = (clock() - start) / 1000.0
    return out


def _summary(us: np.ndarray) -> dict:
    return {"median_us": float(np.median(us)), "p90_us": float(np.percentile(us, 90))}


def decode_figures(n: int = 2000, genome_bits: int = 2000, codon_bits: int = 8, seed: int = 0) -> dict:
    """Median and 90th-percentile microseconds per decode for `n` genotypes of each kind."""
    from .mapping import Mapper
    from .trees import load_tree

    if n < 1:
        from .errors import GebtError

        raise GebtError(f"the benchmark needs at least one genotype, not {n}")
    mapper = Mapper(genome_bits=genome_bits, codon_bits=codon_bits)
    rng = np.random.default_rng(seed)
    baseline = load_tree("baseline")
    encoded = [mapper.encode(baseline, seed=seed + k) for k in range(min(n, N_ENCODED))]
    kinds = {
        "random": rng.integers(0, 2, (n, genome_bits), dtype=np.uint8),
        "baseline": np.array([encoded[i % len(encoded)] for i in range(n)]),
    }
    flips = rng.random((n, genome_bits)) < MUTATION_RATE
    kinds["baseline_mutated"] = kinds["baseline"] ^ flips.astype(np.uint8)
    for genotypes in kinds.values():  # warm-up: kernel compilation, caches, branch predictors
        _time_decodes(mapper, genotypes[: min(n, 200)])
    figures = {"n": n, "genome_bits": genome_bits, "codon_bits": codon_bits, "seed": seed}
    for name, genotypes in kinds.items():
        figures[name] = _summary(_time_decodes(mapper, genotypes))
    return figures


def format_figures(figures: dict) -> str:
    lines = [f"decode of {figures['genome_bits']}-bit genotypes, {figures['codon_bits']}-bit codons, "
             f"{figures['n']} each (seed {figures['seed']}), microseconds per decode:"]
    for name in ("random", "baseline", "baseline_mutated"):
        f = figures[name]
        lines.append(f"  {name:<17} median {f['median_us']:7.1f}   p90 {f['p90_us']:7.1f}")
    return "\n".join(lines)


if __name__ == "__main__":
    print(format_figures(decode_figures()))


def evolve_figures(seed: int = 1, threads: int | None = None, run_batch=None, **options) -> dict:
    """A whole `gebt evolve` with the thesis's defaults (100 x 100 x the task's episode length unless
    `options` say otherwise: `task=`, `duration=`, ...) in a temporary folder: wall time, time in the kernel
    calls, time outside them, peak memory. `run_batch`: where the episodes fly (as `evolve` takes it)."""
    import tempfile
    from pathlib import Path

    from .evolution import evolve
    from .tasks import get_task

    task = options.setdefault("task", "wall-following")
    options.setdefault("duration", get_task(task).duration)  # EvolveConfig's default is wall-following's 300 s
    evolve(seed=seed, generations=2, population=4, duration=1.0, threads=threads, task=task)  # compile / cache load
    with tempfile.TemporaryDirectory() as tmp:
        t0 = time.perf_counter()
        run = evolve(seed=seed, out=Path(tmp) / "run", threads=threads, run_batch=run_batch, **options)
        wall = time.perf_counter() - t0
        rows = (Path(tmp) / "run" / "timing.csv").read_text().splitlines()[1:]
    seconds = [tuple(float(x) for x in row.split(",")[1:]) for row in rows]
    loop = sum(s for s, _ in seconds)
    kernel = sum(k for _, k in seconds)
    return {
        "task": run.config.task, "population": run.config.population, "generations": run.config.generations,
        "duration_s": run.config.duration, "wall_s": wall, "kernel_s": kernel,
        "generation_loop_outside_kernel_s": loop - kernel, "setup_and_outputs_s": wall - loop,
        "outside_share_of_kernel": (wall - kernel) / kernel, "peak_rss_mb": _peak_rss_mb(),
        "first_max": run.logbook[0]["max"], "last_max": run.logbook[-1]["max"],
    }


def command_figures(seed: int = 1, threads: int | None = None, **options) -> dict:
    """`gebt evolve` as its user waits for it: a process of its own, from the interpreter's start through the
    imports, numba's cache load, the run and its outputs to the exit, which `evolve_figures` (in this process,
    after a warm-up) leaves out. The settings are `evolve_figures`'s, given as a config file, with -q; the
    kernel's time is what the run's timing.csv records. Run after `evolve_figures`, which fills numba's cache."""
    import subprocess
    import tempfile
    from pathlib import Path

    from .errors import GebtError
    from .evolution import EvolveConfig, task_duration

    cfg = EvolveConfig(**task_duration({"seed": seed, **options})).validate()
    # this gebt, not another one the child's path might find first
    source = str(Path(__file__).resolve().parents[1])
    env = {**os.environ, "PYTHONPATH": os.pathsep.join(p for p in (source, os.environ.get("PYTHONPATH")) if p)}
    with tempfile.TemporaryDirectory() as tmp:
        config, out = Path(tmp) / "config.toml", Path(tmp) / "run"
        config.write_text(cfg.to_toml(), encoding="utf-8")
        command = ["evolve", "--config", str(config), "-o", str(out), "-q"]
        command += ["--threads", str(threads)] if threads else []
        t0 = time.perf_counter()
        done = subprocess.run([sys.executable, "-m", "gebt.cli", *command], capture_output=True, text=True, env=env)
        wall = time.perf_counter() - t0
        if done.returncode != 0:
            last = (done.stderr.strip().splitlines() or ["(no message)"])[-1]
            raise GebtError(f"gebt {' '.join(command[:1])} as a command failed ({done.returncode}): {last}")
        rows = (out / "timing.csv").read_text(encoding="utf-8").splitlines()[1:]
    kernel = sum(float(row.split(",")[2]) for row in rows)
    return {"command": "gebt evolve --config FILE -o DIR -q", "wall_s": wall, "kernel_s": kernel,
            "ratio": wall / kernel}


def _warm_worker() -> None:
    """Compile or load the kernels in a worker process before it is timed."""
    from .sim.simulation import simulate

    simulate(["baseline"], [0], duration=0.05, threads=1)


def distributed_figures(workers: int = 2, n_trees: int = 100, n_maps: int = 100, duration: float = 300.0,
                        evolution: bool = True, seed: int = 0, **model) -> dict:
    """One batch (n_trees baseline mutants x n_maps held-out maps) on LocalClusters of 1 and of `workers`
    worker processes, 1 thread each, and (`evolution`) the thesis's default evolution in-process and on the
    `workers` cluster. Wall times; results checked equal."""
    from .sim.distributed import DaskBatch, cluster
    from .sim.simulation import simulate

    trees = baseline_mutants(n_trees, seed)
    out = {"load_before": os.getloadavg(), "workers": workers, "trees": n_trees, "maps": n_maps,
           "duration_s": duration}
    results = {}
    for n in (1, workers):
        with cluster(workers=n) as client:
            client.run(_warm_worker)
            batch = DaskBatch(client)
            cpu0 = client.run(time.process_time)
            t0 = time.perf_counter()
            res = simulate(trees, range(n_maps), duration=duration, run_batch=batch, **model)
            results[n] = res.fitness
            out["agent_steps"] = flown_steps(res)
            out[f"batch_{n}_workers_s"] = time.perf_counter() - t0
            # the workers' CPU seconds: on a shared machine, wall time also measures what others run
            out[f"batch_{n}_workers_cpu_s"] = sum(client.run(time.process_time).values()) - sum(cpu0.values())
            if evolution and n == workers:
                out["evolve_cluster"] = evolve_figures(run_batch=batch, **model)
    out["same_results"] = bool(np.array_equal(results[1], results[workers]))
    out["scaling_efficiency"] = out["batch_1_workers_s"] / (workers * out[f"batch_{workers}_workers_s"])
    if evolution:
        out["evolve_in_process"] = evolve_figures(**model)
        out["evolve_slowdown"] = out["evolve_cluster"]["wall_s"] / out["evolve_in_process"]["wall_s"] - 1
    out["load_after"] = os.getloadavg()  # the machine may be shared: wall times depend on it
    return out


def format_distributed(f: dict) -> str:
    n = f["workers"]
    lines = [f"batch: {f['trees']} trees x {f['maps']} maps x {f['duration_s']:g} s = {f['agent_steps']:,} "
             f"agent-steps on Dask LocalClusters (worker processes x 1 thread)",
             f"  1 worker               {f['batch_1_workers_s']:.2f} s (worker CPU {f['batch_1_workers_cpu_s']:.2f} s)",
             f"  {n} workers              {f[f'batch_{n}_workers_s']:.2f} s (worker CPU "
             f"{f[f'batch_{n}_workers_cpu_s']:.2f} s in all)",
             f"  scaling efficiency     {f['scaling_efficiency']:.0%} (1-worker time / ({n} x {n}-worker time); "
             f"results {'identical' if f['same_results'] else 'DIFFERENT'})"]
    if "evolve_slowdown" in f:
        here, there = f["evolve_in_process"], f["evolve_cluster"]
        lines += [f"evolve {here['population']} x {here['generations']} x {here['duration_s']:g} s:",
                  f"  in-process             {here['wall_s']:.2f} s (kernel calls {here['kernel_s']:.2f} s)",
                  f"  {n} workers              {there['wall_s']:.2f} s (batches {there['kernel_s']:.2f} s)",
                  f"  on the cluster         {f['evolve_slowdown']:+.0%} against in-process "
                  f"(same max fitness: {here['last_max'] == there['last_max']})"]
    load = lambda xs: " ".join(f"{x:.2f}" for x in xs)  # noqa: E731
    lines.append(f"load average (1, 5, 15 min) before {load(f['load_before'])}, after {load(f['load_after'])}")
    return "\n".join(lines)
