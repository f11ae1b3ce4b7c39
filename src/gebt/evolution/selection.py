"""The final selection: which tree a run ends with, and the front it is chosen from.

One objective: the last generation's best (`select_final="last"`, the thesis's), or the best of it and the
hall of fame re-flown on validation maps (`"validate"`). Several: the last population's distinct
non-dominated trees, judged on the last generation's map(s) or the validation maps, and the final rule
(gebt.objectives.choose) picks one; `write_front` writes them to pareto/.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from .. import trees
from ..fileio import write_text
from .algorithms import Engine
from .config import VALIDATION_GENERATION, EvolveConfig


def validation_seeds(cfg: EvolveConfig) -> list[int]:
    from ..world import training_seed

    return [training_seed(cfg.seed, VALIDATION_GENERATION, k) for k in range(cfg.validation_maps)]


def choose_one(engine: Engine, hof: list) -> tuple:
    """One objective: the last generation's best, or (validate) the best of it and the hall of fame on the
    validation maps."""
    cfg = engine.cfg
    best, best_fitness = engine.best_of_generation()
    selection = {"method": cfg.select_final}
    if cfg.select_final == "validate":
        candidates = [best] + [flat for flat, _ in hof]
        seeds = validation_seeds(cfg)
        scores = engine.means(candidates, seeds)["fitness"]  # one objective is always the fitness
        i = int(np.argmax(scores))
        best, best_fitness = candidates[i], float(scores[i])
        selection.update({"validation_map_seeds": seeds, "validation_scores": [float(s) for s in scores],
                          "chosen": "last generation's best" if i == 0 else f"hall of fame #{i}"})
    return best, best_fitness, selection


def choose_from_front(engine: Engine) -> tuple:
    """Several objectives: the last population's non-dominated trees (distinct), their metrics on the last
    generation's map(s) and, with validate, on the validation maps; the final rule picks one."""
    from ..objectives import choose

    cfg, names = engine.cfg, engine.objectives
    flats, seen = [], set()
    for ind in engine.front():
        _, d, key = engine.decoding(ind)
        if key not in seen:
            seen.add(key)
            flats.append(d.flat)
    w0 = engine.population[0].fitness.weights[0]
    train = engine.means(flats, engine.map_seeds(engine.generation))  # what they scored there (CRN: the same)
    order = np.argsort(-train[names[0]] * w0, kind="stable")  # best first objective first
    flats = [flats[i] for i in order]
    front = {"train": {n: train[n][order] for n in ("fitness", *names) if n in train}}
    selection = {"method": cfg.select_final, "objectives": list(names), "rule": cfg.final_rule}
    judged = front["train"]
    if cfg.select_final == "validate":
        seeds = validation_seeds(cfg)
        valid = engine.means(flats, seeds)
        front["validation"] = judged = {n: valid[n] for n in front["train"]}
        selection["validation_map_seeds"] = seeds
    i = choose(np.column_stack([judged[n] for n in names]), names, cfg.final_rule, cfg.task)
    front["flats"], front["chosen"] = flats, i
    selection["chosen"] = f"pareto/front_{i + 1:02d}.bt"
    selection["chosen_values"] = {n: float(judged[n][i]) for n in judged}
    return flats[i], float(judged["fitness"][i]), selection, front


def named_values(names, values) -> str:
    """A tree file header's values, each after its name, each a plain float's repr (the exact value; a numpy
    scalar's repr would read np.float64(...))."""
    return ", ".join(f"{n} {float(v)!r}" for n, v in zip(names, values))


def write_front(engine: Engine, out: Path, front: dict, selection: dict) -> None:
    """pareto/: the front's trees, pareto.csv (their metrics, training and validation), fronts.csv (every
    generation's front) and front.png."""
    from ..fileio import save_figure
    from ..views.plots import front_figure
    from .runs import csv_text

    names, folder = engine.objectives, out / "pareto"
    rows = []
    for i, flat in enumerate(front["flats"]):
        name = f"front_{i + 1:02d}.bt"
        training = "the last generation's training map" + "s" * (engine.cfg.maps_per_generation > 1)
        trees.save_tree(trees.from_flat(flat), folder / name, engine.mapper.sensors,
                        header=f"front #{i + 1} of {len(front['flats'])}: " + "; ".join(
                            f"{named_values(part, [part[n][i] for n in part])} on {where}" for part, where in
                            ((front["train"], training), (front.get("validation"), "the validation maps"))
                            if part is not None))
        row = {"file": name, "chosen": int(i == front["chosen"])}
        for part in ("train", "validation"):
            for n, v in front.get(part, {}).items():
                row[f"{part}_{n}"] = float(v[i])
        rows.append(row)
    write_text(folder / "pareto.csv", csv_text(list(rows[0]), rows))
    fields = ["generation", *names]
    write_text(folder / "fronts.csv", csv_text(fields, [dict(zip(fields, r)) for r in engine.fronts]))

    def values(part):
        return None if part not in front else np.column_stack([front[part][n] for n in names])

    cfg = engine.cfg
    per = "map" if cfg.maps_per_generation == 1 else f"{cfg.maps_per_generation} maps"
    save_figure(front_figure(engine.fronts, names, values("train"), front["chosen"], values("validation"),
                             train_maps=f"its generation's training {per}",
                             validation_maps=f"the {cfg.validation_maps} validation maps"),
                folder / "front.png", dpi=110)
