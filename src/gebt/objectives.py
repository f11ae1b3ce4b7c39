"""Objectives: what an evolution optimises, by name, with a direction each, and how a front's final tree is
chosen.

An objective is a per-episode metric declared with a direction (`Metric`), averaged over the generation's
maps: one of the COMMON ones every task has (`fitness`: the task's fitness, less `collision_penalty` per
collision; `collisions`, `coverage`, `lap_time`, `band_time`, `distance`), or one of the run's task's own
metrics (`Task.metrics`, BatchResult.extra) that its module declares as a `Metric` with a direction
(navigation: `start_found_time`, `rooms_visited`, ...). A metric's `never` says what an episode where it never
happened (NaN) counts as: a lap never completed counts as the whole episode. One objective is the thesis's GE;
two or more make the run multi-objective (NSGA-II, gebt.evolution). A front's final tree is chosen by a rule:
`knee` (nearest the ideal point once every objective is scaled to 0..1 over the front) or a constraint such as
`collisions<=0.5` (the best in the first other objective among the trees that meet it; if none does, the one
that misses it least).
"""

from __future__ import annotations

import math
import re

import numpy as np

from .errors import GebtError

MORE, LESS = +1.0, -1.0  # a metric's direction: more is better, less is better (DEAP's fitness weights)
WHOLE_EPISODE = "duration"  # a `never` that counts as the episode's length (s): a time never reached


class Metric(str):
    """A per-episode metric: its name (a Metric is that string, so a task's `metrics` stay names), its
    `direction` (MORE or LESS: an objective an evolution can optimise; 0: a metric alone) and `never`, what an
    episode whose value is NaN ("never": a goal not reached) counts as when it is an objective: WHOLE_EPISODE (the
    episode's length, s), a number, or None (the metric is never NaN)."""

    def __new__(cls, name: str, direction: float = 0.0, never: float | str | None = None):
        if not isinstance(name, str) or not re.fullmatch(r"[a-z_][a-z0-9_]*", name):
            raise GebtError(f"a metric's name is lower-case letters, digits and '_', not {name!r}")
        if direction not in (0.0, MORE, LESS):
            raise GebtError(f"metric {name!r}: its direction is MORE (+1), LESS (-1) or 0, not {direction!r}")
        if never is not None and never != WHOLE_EPISODE and (
                isinstance(never, bool) or not isinstance(never, (int, float)) or not math.isfinite(never)):
            raise GebtError(f"metric {name!r}: `never` is {WHOLE_EPISODE!r}, a finite number or None, not {never!r}")
        self = super().__new__(cls, name)
        self.direction, self.never = float(direction), never
        return self

    def __getnewargs__(self):  # pickled (a task flown on a Dask worker) with its direction and never
        return str(self), self.direction, self.never


COMMON = (Metric("fitness", MORE), Metric("collisions", LESS), Metric("coverage", MORE),
          Metric("lap_time", LESS, never=WHOLE_EPISODE), Metric("band_time", MORE), Metric("distance", MORE))
DIRECTIONS = {str(m): m.direction for m in COMMON}  # the common objectives' directions (+1 more, -1 less is better)


def offered(task=None) -> dict[str, Metric]:
    """The objectives a run of `task` (a Task or its name; None: the common ones alone) can optimise: COMMON,
    then the task's metrics declared with a direction (`Task.objectives`)."""
    common = {str(m): m for m in COMMON}
    if task is None:
        return common
    if isinstance(task, str):
        from .tasks import get_task

        task = get_task(task)
    return {**common, **task.objectives}


def parse_objectives(spec: str, task=None) -> tuple[str, ...]:
    """'fitness,collisions' -> ('fitness', 'collisions'), each one of the objectives `task` offers (`offered`);
    unknown, repeated or no names refused, naming the objectives there are."""
    objectives = offered(task)
    where = "" if task is None else f" of the {getattr(task, 'name', task)} task"
    known = f"(objectives{where}: {', '.join(objectives)})"
    names = tuple(n.strip() for n in spec.split(","))
    if not spec.strip() or any(not n for n in names):
        raise GebtError(f"objectives: give metric names separated by commas, not {spec!r} {known}")
    for n in names:
        if n not in objectives:
            raise GebtError(f"unknown objective {n!r} {known}{_elsewhere(n, task)}")
    if len(set(names)) != len(names):
        raise GebtError(f"objectives: {spec!r} names an objective twice")
    return names


def _elsewhere(name: str, task) -> str:
    """Where else `name` is an objective (another registered task's own), as a hint; "" if nowhere."""
    if task is None:
        return ""
    from .tasks import TASKS

    owners = [t.name for t in TASKS.values() if name in t.objectives]
    return f"; {name} is an objective of the {' and '.join(owners)} task (--task)" if owners else ""


def weights(names, task=None) -> tuple[float, ...]:
    """DEAP fitness weights of objectives `names` (of `task`'s, `offered`): +1 maximise, -1 minimise."""
    objectives = offered(task)
    unknown = [n for n in names if n not in objectives]
    if unknown:
        parse_objectives(unknown[0], task)  # says which objectives there are
    return tuple(objectives[n].direction for n in names)


def episode_metrics(result, names, collision_penalty: float = 0.0, task=None) -> dict[str, np.ndarray]:
    """The (n_trees, n_maps) arrays an evolution reads from a BatchResult: `fitness` (penalised) always, and
    every objective in `names` (of `task`'s, default the result's): a task's own from `result.extra`, an
    episode where it never happened (NaN) counted as its `never` says."""
    objectives = offered(result.task if task is None else task)
    out = {"fitness": np.asarray(result.fitness, np.float64) - collision_penalty * result.collisions}
    for n in names:
        if n == "fitness":
            continue
        m = objectives[n]
        v = np.asarray(result.extra[n] if n in result.extra else getattr(result, n), np.float64)
        if m.never is not None:
            v = np.where(np.isnan(v), result.duration if m.never == WHOLE_EPISODE else float(m.never), v)
        elif np.isnan(v).any():
            raise GebtError(f"objective {n!r}: {int(np.isnan(v).sum())} episodes have no value (NaN) and the "
                            "metric says nothing of what that counts as (its `never`)")
        out[n] = v
    return out


_RULE = re.compile(r"^\s*([a-z_][a-z0-9_]*)\s*(<=|>=)\s*([-+0-9.eE]+)\s*$")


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


def choose(values: np.ndarray, names, rule: str, task=None) -> int:
    """Index of the chosen row of `values` (n_candidates, n_objectives: means of the objectives `names`, of
    `task`'s) by `rule`."""
    values = np.asarray(values, np.float64)
    w = np.array(weights(names, task))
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
