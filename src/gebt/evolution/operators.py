"""The operators of SPEC 8, DEAP-style: individuals and their fitness classes, selection, crossover, mutation,
variation, the evaluation by the kernel, and the toolbox that binds them under DEAP's names.

The operators are DEAP's (selTournament, cxOnePoint, mutFlipBit's distribution, varAnd, selTournamentDCD),
rewritten here to draw from the run's private stream `rng` (a random.Random): DEAP's draw from the global
`random`, which anything else in the process (a Dask client's thread, an import) may draw from meanwhile and
so shift the run. They make the same calls in the same order as DEAP's, so a run is bit-identical to one on
DEAP's operators with the global `random` seeded alike (every run before these, and their checkpoints). DEAP
keeps the rest: NSGA-II's non-dominated sort and crowding, the hall of fame, the fitness and individual classes.
"""

from __future__ import annotations

import math
import random
from operator import attrgetter
from typing import Callable

import numpy as np
from deap import base, creator, tools

from .. import trees
from .config import EvolveConfig

# --- DEAP set-up -----------------------------------------------------------------------------------------

def clone(ind):
    """A copy of an individual and its fitness (and its cached decoding)."""
    out = type(ind)(ind)
    out.fitness.values = ind.fitness.values
    out.decoded = getattr(ind, "decoded", None)
    return out


if not hasattr(creator, "GebtFitness"):
    creator.create("GebtFitness", base.Fitness, weights=(1.0,))
    # A genotype is a bytearray of 0/1 values: DEAP's operators slice and index it like a list, while copies,
    # comparisons and the bytes the decoder reads cost a memcpy instead of a walk over 2,000 Python ints.
    # HallOfFame deep-copies what it keeps: make that the clone too.
    creator.create("GebtIndividual", bytearray, fitness=creator.GebtFitness,
                   __deepcopy__=lambda self, memo: clone(self))


# --- the operators, on the run's own stream `rng` (a random.Random) --------------------------------------

def sel_tournament(individuals: list, k: int, tournsize: int, rng: random.Random) -> list:
    """`k` winners of tournaments among `tournsize` individuals drawn with replacement (DEAP's selTournament)."""
    fitness = attrgetter("fitness")
    return [max([rng.choice(individuals) for _ in range(tournsize)], key=fitness) for _ in range(k)]


def sel_tournament_dcd(individuals: list, k: int, rng: random.Random) -> list:
    """NSGA-II's mating selection (DEAP's selTournamentDCD): binary tournaments by dominance, then crowding
    distance, then a coin, over two shuffles of the population."""
    if k > len(individuals):
        raise ValueError("selTournamentDCD: k must be less than or equal to individuals length")
    if k == len(individuals) and k % 4 != 0:
        raise ValueError("selTournamentDCD: k must be divisible by four if k == len(individuals)")

    def tourn(a, b):
        if a.fitness.dominates(b.fitness):
            return a
        if b.fitness.dominates(a.fitness):
            return b
        if a.fitness.crowding_dist < b.fitness.crowding_dist:
            return b
        if a.fitness.crowding_dist > b.fitness.crowding_dist:
            return a
        return a if rng.random() <= 0.5 else b

    first = rng.sample(individuals, len(individuals))
    second = rng.sample(individuals, len(individuals))
    chosen = []
    for i in range(0, k, 4):
        chosen += [tourn(first[i], first[i + 1]), tourn(first[i + 2], first[i + 3]),
                   tourn(second[i], second[i + 1]), tourn(second[i + 2], second[i + 3])]
    return chosen


def cx_one_point(ind1, ind2, rng: random.Random):
    """Swap the tails after a cut uniform in 1..L-1 (DEAP's cxOnePoint), in place."""
    cut = rng.randint(1, min(len(ind1), len(ind2)) - 1)
    ind1[cut:], ind2[cut:] = ind2[cut:], ind1[cut:]
    return ind1, ind2


def var_and(population: list, toolbox: base.Toolbox, cxpb: float, mutpb: float, rng: random.Random) -> list:
    """Copies of `population`, consecutive pairs crossed with probability `cxpb`, then each mutated with
    probability `mutpb` (DEAP's varAnd); a varied child's fitness is cleared."""
    offspring = [toolbox.clone(ind) for ind in population]
    for i in range(1, len(offspring), 2):
        if rng.random() < cxpb:
            offspring[i - 1], offspring[i] = toolbox.mate(offspring[i - 1], offspring[i])
            del offspring[i - 1].fitness.values, offspring[i].fitness.values
    for i in range(len(offspring)):
        if rng.random() < mutpb:
            offspring[i], = toolbox.mutate(offspring[i])
            del offspring[i].fitness.values
    return offspring


def mut_flip_bits(individual, indpb: float, rng: random.Random):
    """Flip each bit independently with probability `indpb`: the distribution of DEAP's `mutFlipBit`, drawn
    as geometric gaps between flipped bits (about 5 draws for 2,000 bits at 0.002, not 2,000). DEAP's
    version was a third of a thesis run's time outside the kernel."""
    n = len(individual)
    if indpb >= 1.0:
        individual[:] = [1 - b for b in individual]
        return (individual,)
    if indpb <= 0.0:
        return (individual,)
    log_keep = math.log1p(-indpb)
    i = -1
    while True:
        i += 1 + int(math.log(1.0 - rng.random()) / log_keep)
        if i >= n:
            return (individual,)
        individual[i] = 1 - individual[i]


def make_toolbox(cfg: EvolveConfig, rng: random.Random, evaluate: Evaluator | None = None) -> base.Toolbox:
    """The operators of SPEC 8 on the stream `rng`, registered under DEAP's usual names: `clone`, `mate`,
    `mutate`, `select` (tournaments), `elite` (the best, unchanged) and `evaluate` (trees x maps ->
    metrics; default: the kernel's, `kernel_evaluator`)."""
    tb = base.Toolbox()
    tb.register("evaluate", evaluate or kernel_evaluator(cfg))
    tb.register("elite", tools.selBest)
    tb.register("clone", clone)
    tb.register("mate", cx_one_point, rng=rng)
    tb.register("mutate", mut_flip_bits, indpb=cfg.bit_flip_prob, rng=rng)
    tb.register("select", sel_tournament, tournsize=cfg.tournament, rng=rng)
    return tb


def individual_class(objective_weights: tuple = (1.0,)):
    """DEAP's individual class for these fitness weights (+1 maximise, -1 minimise), made once."""
    if objective_weights == (1.0,):
        return creator.GebtIndividual
    suffix = "".join("Max" if w > 0 else "Min" for w in objective_weights)
    if not hasattr(creator, f"GebtIndividual{suffix}"):
        creator.create(f"GebtFitness{suffix}", base.Fitness, weights=objective_weights)
        creator.create(f"GebtIndividual{suffix}", bytearray, fitness=getattr(creator, f"GebtFitness{suffix}"),
                       __deepcopy__=lambda self, memo: clone(self))
    return getattr(creator, f"GebtIndividual{suffix}")


def make_individual(bits, cls=None):
    """An individual of class `cls` (default: one objective) holding `bits`."""
    return (cls or creator.GebtIndividual)(np.asarray(bits, dtype=np.uint8).tobytes())


def pack_bits(bits) -> str:
    return np.packbits(np.asarray(bits, dtype=np.uint8)).tobytes().hex()


def unpack_bits(text: str, n: int) -> list:
    return np.unpackbits(np.frombuffer(bytes.fromhex(text), dtype=np.uint8))[:n].tolist()


def flat_key(flat: trees.FlatTree) -> bytes:
    return b"".join(np.ascontiguousarray(x).tobytes() for x in flat)


def degenerate(flat: trees.FlatTree) -> bool:
    """A tree that cannot react to anything: no condition (thesis V-B's 'very poor BT structures')."""
    return not np.any((flat.kind == trees.LESS) | (flat.kind == trees.GREATER))


# (flat trees, map seeds) -> {metric: (n_trees, n_maps)} with "fitness" and every objective; a bare
# (n_trees, n_maps) array is the fitness alone
Evaluator = Callable[[list, list], "dict[str, np.ndarray] | np.ndarray"]


def kernel_evaluator(cfg: EvolveConfig, threads: int | None = None, run_batch=None) -> Evaluator:
    """Fly trees on maps with the batched kernel: the evaluation every generation uses (`run_batch`: where
    the kernel's episodes fly, as `simulate` takes it)."""
    from ..objectives import episode_metrics, parse_objectives
    from ..sim.simulation import simulate

    names = parse_objectives(cfg.objectives, cfg.task)

    def evaluate(flats, map_seeds):
        result = simulate(flats, list(map_seeds), task=cfg.task, duration=cfg.duration, dt=cfg.dt,
                          sensor_noise=cfg.sensor_noise, noise_seed=cfg.seed, threads=threads, crash=cfg.crash,
                          crash_threshold=cfg.crash_threshold, sensor_period=cfg.sensor_period,
                          perturb=cfg.randomize, run_batch=run_batch, start=cfg.placement(),
                          sensors=cfg.sensor_set())
        return episode_metrics(result, names, cfg.collision_penalty)

    return evaluate


def assign_crowding(population: list) -> None:
    """Crowding distances within each non-dominated front (DEAP's), which selTournamentDCD reads."""
    for front in tools.sortLogNondominated(population, len(population)):
        tools.emo.assignCrowdingDist(front)
