"""Benchmarks that print figures (never timed tests): the simulator kernel's speed, memory and start-up.

`kernel_figures` flies a thesis-size batch (100 baseline-derived trees x 100 random maps x 300 s) on all
cores and reports agent-steps per second, the batch's wall time, peak resident memory and the time it took
to compile or load the cached kernels. It also reports the CPU time the batch took, since on a machine
shared with other jobs the wall time depends on how many cores were free.
"""

from __future__ import annotations

import resource
import sys
import time

import numpy as np


def baseline_mutants(n: int, seed: int = 0, flips: int = 4) -> list:
    """n trees decoded from baseline genotypes with `flips` random bit flips each (the thesis's mutation
    flips about 4 bits), like an early evolution population; the first is the baseline itself."""
    from .grammar import Mapper
    from .trees import load_tree

    mapper = Mapper()
    baseline = load_tree("baseline")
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


def kernel_figures(n_trees: int = 100, n_maps: int = 100, duration: float = 300.0, dt: float = 0.05,
                   threads: int | None = None, seed: int = 0) -> dict:
    """Fly n_trees baseline mutants on held-out maps 0..n_maps-1 and measure. Returns a dict of figures."""
    t0 = time.perf_counter()
    import numba

    from .simulation import simulate

    import_s = time.perf_counter() - t0
    trees = baseline_mutants(n_trees, seed)
    from .world import random_room

    t0 = time.perf_counter()
    maps = [random_room(s) for s in range(n_maps)]
    maps_s = time.perf_counter() - t0
    # the first call compiles the kernels or loads them from numba's cache
    t0 = time.perf_counter()
    simulate(trees[:1], maps[:1], duration=dt, dt=dt, threads=threads)
    warmup_s = time.perf_counter() - t0
    t0, c0 = time.perf_counter(), time.process_time()
    res = simulate(trees, maps, duration=duration, dt=dt, threads=threads)
    batch_s, cpu_s = time.perf_counter() - t0, time.process_time() - c0
    steps = n_trees * n_maps * int(round(duration / dt))
    return {
        "trees": n_trees, "maps": n_maps, "duration_s": duration, "dt_s": dt,
        "threads": threads or numba.config.NUMBA_NUM_THREADS,
        "agent_steps": steps,
        "batch_wall_s": batch_s,
        "agent_steps_per_s": steps / batch_s,
        "cpu_s": cpu_s,  # CPU time of all threads: on a machine shared with other jobs, wall time suffers
        "agent_steps_per_cpu_s": steps / cpu_s,
        "compile_or_cache_load_s": warmup_s,
        "import_s": import_s,
        "map_generation_s": maps_s,
        "peak_rss_mb": _peak_rss_mb(),
        "mean_fitness": float(res.fitness.mean()),
        "collision_share": float((res.collisions > 0).mean()),
    }
