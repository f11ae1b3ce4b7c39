"""Objectives: what an evolution optimises, by name, with a direction each, and how a front's final tree is
chosen.

An objective is one of the task's per-episode metrics (gebt.sim.simulation.METRICS), averaged over the
generation's maps: `fitness` (the task's fitness, less `collision_penalty` per collision), `collisions`,
`coverage`, `lap_time` (a flight that never completes a lap counts as the whole episode), `band_time`,
`distance`. One objective is the thesis's GE; two or more make the run multi-objective (NSGA-II,
gebt.evolution). A front's final tree is chosen by a rule: `knee` (nearest the ideal point once every
objective is scaled to 0..1 over the front) or a constraint such as `collisions<=0.5` (the best in the first
other objective among the trees that meet it; if none does, the one that misses it least).
"""

from __future__ import annotations

import math
import re

import numpy as np

from .errors import GebtError

DIRECTIONS = {  # +1: more is better; -1: less is better
    "fitness": +1.0, "collisions": -1.0, "coverage": +1.0, "lap_time": -1.0, "band_time": +1.0, "distance": +1.0,
}


def parse_objectives(spec: str) -> tuple[str, ...]:
    """'fitness,collisions' -> ('fitness', 'collisions'); unknown, repeated or no names refused."""
    names = tuple(n.strip() for n in spec.split(","))
    if not spec.strip() or any(not n for n in names):
        raise GebtError(f"objectives: give metric names separated by commas, not {spec!r} "
                        f"(objectives: {', '.join(DIRECTIONS)})")
    for n in names:
        if n not in DIRECTIONS:
            raise GebtError(f"unknown objective {n!r} (objectives: {', '.join(DIRECTIONS)})")
    if len(set(names)) != len(names):
        raise GebtError(f"objectives: {spec!r} names an objective twice")
    return names


def weights(names) -> tuple[float, ...]:
    """DEAP fitness weights: +1 maximise, -1 minimise."""
    return tuple(DIRECTIONS[n] for n in names)


def episode_metrics(result, names, collision_penalty: float = 0.0) -> dict[str, np.ndarray]:
    """The (n_trees, n_maps) arrays an evolution reads from a BatchResult: `fitness` (penalised) always, and
    every objective in `names`."""
    out = {"fitness": np.asarray(result.fitness, np.float64) - collision_penalty * result.collisions}
    for n in names:
        if n == "lap_time":
            out[n] = np.where(np.isnan(result.lap_time), result.duration, result.lap_time)
        elif n != "fitness":
            out[n] = np.asarray(getattr(result, n), np.float64)
    return out


_RULE = re.compile(r"^\s*([a-z_]+)\s*(<=|>=)\s*([-+0-9.eE]+)\s*$")


def parse_rule(rule: str, names) -> tuple:
    """'knee' or ('OBJ', '<=' or '>=', value); refused with the reason when it names no objective of the run."""
    if rule == "knee":
        return ("knee",)
    m = _RULE.match(rule)
    if not m:
        raise GebtError(f"final rule must be 'knee' or a constraint like 'collisions<=0.5', not {rule!r}")
    name, op, value = m[1], m[2], m[3]
    if name not in names:
        raise GebtError(f"final rule {rule!r}: {name!r} is not one of the run's objectives ({', '.join(names)})")
    if len(names) < 2:
        raise GebtError(f"final rule {rule!r} needs a second objective to choose by")
    try:
        limit = float(value)
    except ValueError:
        raise GebtError(f"final rule {rule!r}: {value!r} is not a number") from None
    if not math.isfinite(limit):
        raise GebtError(f"final rule {rule!r}: the limit must be a finite number")
    return (name, op, limit)


def choose(values: np.ndarray, names, rule: str) -> int:
    """Index of the chosen row of `values` (n_candidates, n_objectives: objective means) by `rule`."""
    values = np.asarray(values, np.float64)
    w = np.array(weights(names))
    parsed = parse_rule(rule, names)
    if parsed[0] == "knee":
        good = values * w  # larger is better in every column
        lo, hi = good.min(axis=0), good.max(axis=0)
        span = np.where(hi > lo, hi - lo, 1.0)
        gap = np.sqrt((((hi - good) / span) ** 2).sum(axis=1))  # distance to the ideal point
        return int(np.lexsort((-good[:, 0], gap))[0])  # ties: the best first objective
    name, op, limit = parsed
    col = list(names).index(name)
    by = next(i for i in range(len(names)) if i != col)
    miss = values[:, col] - limit if op == "<=" else limit - values[:, col]
    ok = np.flatnonzero(miss <= 0)
    if ok.size == 0:
        return int(np.argmin(miss))
    return int(ok[np.argmax(values[ok, by] * w[by])])
