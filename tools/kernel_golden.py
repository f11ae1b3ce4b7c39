"""A kernel change's bit-for-bit check: fly a fixed matrix of batches and recorded flights, save every result
array to an NPZ file, and later compare another kernel's against it.

Both tasks; baseline mutants, decoded random trees and SGBA; every crash model (each named, as the default
changed from block to stop), sensor periods, noise on and off, another noise seed, the crazyflie perturbation,
dt 0.04; 1 and 2 threads; batch shapes 1 x 6, 18 x 1, 18 x 5, 4 x 3, 8 x 3 (full length) and 70 x 2; recorded
flights of the baseline and SGBA. About 1,100 arrays (and those of settings added since, reported as new by a
comparison with a file saved before them).

    PYTHONPATH=/path/to/old/src python tools/kernel_golden.py save /tmp/golden.npz   # the kernel before
    python tools/kernel_golden.py compare /tmp/golden.npz                             # this one: 0 differ?

(Run each side from its own source tree, `git archive OLD src | tar -x -C /tmp/old`.) docs/simulator.md
("Lockstep") used it for issue 16: every change compared equal on all arrays.
"""

from __future__ import annotations

import argparse
import sys

import numpy as np

from gebt.bench import baseline_mutants
from gebt.mapping import Mapper
from gebt.sim.simulation import fly, simulate
from gebt.tasks import get_task

FIELDS = ("fitness", "collisions", "band_time", "distance", "coverage", "lap_time", "crash_time", "final_pose")
# The crash model named in each: files saved before the default became `stop` flew `block` where none was
# named, and must compare equal.
SETTINGS = [{"crash": "block", **s} for s in (
    {}, {"crash": "stop"}, {"crash": "hold", "crash_threshold": 0.2}, {"sensor_period": 0.15},
    {"sensor_noise": 0.0}, {"noise_seed": 7, "crash": "stop", "sensor_period": 0.1},
    {"perturb": "crazyflie"}, {"perturb": "crazyflie", "crash": "stop", "sensor_period": 0.1}, {"dt": 0.04})]
# Added after the first files were saved: reported as new by a comparison with an older file.
NEW_SETTINGS = [{"crash": "predict"}, {"crash": "predict", "perturb": "crazyflie", "sensor_period": 0.1}]


def _random_trees(task: str, n: int, seed: int) -> list:
    mapper = Mapper(sensors=get_task(task).sensors)
    rng = np.random.default_rng(seed)
    return [mapper.decode(rng.integers(0, 2, mapper.genome_bits).astype(np.uint8)).tree for _ in range(n)]


def fly_all() -> dict:
    """Every result array of the matrix, by name."""
    out = {}

    def put(name, res):
        for field in FIELDS:
            out[f"{name}/{field}"] = getattr(res, field)
        for field, values in res.extra.items():
            out[f"{name}/x/{field}"] = values

    for task in ("wall-following", "navigation"):
        mutants = baseline_mutants(12, seed=3, task=task)
        trees = mutants + _random_trees(task, 6, 5)
        duration = 40.0 if task == "wall-following" else 80.0
        for i, options in enumerate(SETTINGS + NEW_SETTINGS):
            for threads in (1, 2):
                put(f"{task}/c{i}/t{threads}/n", simulate(trees, range(5), task=task, duration=duration,
                                                          threads=threads, **options))
            put(f"{task}/c{i}/one", simulate(trees[:1], range(6), task=task, duration=duration, **options))
            put(f"{task}/c{i}/col", simulate(trees, [2], task=task, duration=duration, **options))
            put(f"{task}/c{i}/sgba", simulate(["sgba"] + trees[:3], range(3), task=task, duration=duration,
                                              **options))
        put(f"{task}/long", simulate(mutants[:8], range(3), task=task, crash="block"))
        put(f"{task}/big", simulate(baseline_mutants(70, seed=9, task=task), range(2), task=task, duration=duration,
                                    crash="block"))
        for i, options in enumerate(SETTINGS[:8] + NEW_SETTINGS):
            i = i if i < 8 else i + len(SETTINGS) - 8  # a new setting's flights are named by its place above
            for name in ("baseline", "sgba"):
                ep = fly(name, 1, task=task, duration=duration, **options)
                out[f"{task}/fly{i}/{name}"] = ep.trajectory
                out[f"{task}/fly{i}/{name}/m"] = np.array(
                    [np.nan if v is None else v for k, v in ep.metrics.items() if k != "final_pose"], float)
    return out


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("action", choices=["save", "compare"])
    parser.add_argument("file")
    args = parser.parse_args(argv)
    arrays = fly_all()
    if args.action == "save":
        np.savez(args.file, **arrays)
        print(f"{len(arrays)} arrays saved to {args.file}")
        return 0
    ref = np.load(args.file)
    differ = [k for k in ref.files if k in arrays and not np.array_equal(ref[k], arrays[k], equal_nan=True)]
    missing = sorted(set(ref.files) - set(arrays))
    new = set(arrays) - set(ref.files)  # what this matrix flies beyond the saved one's
    print(f"{len(ref.files)} arrays: {len(differ)} differ, {len(missing)} missing"
          + (f" ({len(new)} new, not in the file)" if new else ""))
    for name in (differ + missing)[:20]:
        print("  ", name)
    return 1 if differ or missing else 0


if __name__ == "__main__":
    sys.exit(main())
