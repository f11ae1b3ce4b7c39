"""Evolution: the thesis's grammatical evolution on DEAP (SPEC 8), and NSGA-II for several objectives, with
run folders you can resume. One module an idea, as DEAP splits its tools:

- `config`: `EvolveConfig`, every setting with its help and bounds (the CLI's evolve options), its checks,
  its TOML form and the digest a checkpoint matches;
- `operators`: individuals and their fitness classes, the operators on the run's own random stream
  (tournaments, one-point crossover, bit flips, varAnd, selTournamentDCD), the kernel's evaluation, the toolbox;
- `algorithms`: `ea_generational` (the thesis's GE, as DEAP's eaSimple) and `ea_nsga2` (mu + lambda), over
  `Engine`, a run's state between generations;
- `selection`: the final tree (last generation's best, validation, or a front's final rule) and pareto/;
- `runs`: `evolve`, the run folder and its files, checkpoints, resume, `Run` and `read_logbook`.

One generation of the thesis's GE: select (tournament, with replacement) -> vary (as DEAP's varAnd:
one-point crossover of consecutive pairs, flip-bit mutation) -> [optional: undo variation that made a
degenerate tree] -> [optional: elites] -> decode every genotype -> fly every distinct tree on this
generation's training map(s) in one kernel call -> fitness = mean over the maps -> statistics, hall of fame,
best tree of the generation.
"""

from .algorithms import LOGBOOK_FIELDS, Engine, Flown, GenerationRecord, ea_generational, ea_nsga2
from .config import (ADDED_SETTINGS, RECORDED_DEFAULTS, VALIDATION_GENERATION, EvolveConfig, make_mapper,
                     task_duration)
from .operators import (Evaluator, assign_crowding, clone, cx_one_point, degenerate, flat_key, individual_class,
                        kernel_evaluator, make_individual, make_toolbox, mut_flip_bits, pack_bits, sel_tournament,
                        sel_tournament_dcd, unpack_bits, var_and)
from .runs import (CHECKPOINT_FORMAT, CHECKPOINT_VERSION, LOGBOOK_INTS, TIMING_FIELDS, DeferredInterrupt, FolderInUse,
                   Run, checkpoint_data, csv_text, evolve, is_run_config, read_logbook, restore, run_status)
from .selection import choose_from_front, choose_one, validation_seeds

# the private names of the one-module evolution, for code written against it
_task_duration = task_duration
_csv_text = csv_text
_DeferredInterrupt = DeferredInterrupt
_individual = make_individual
_assign_crowding = assign_crowding

__all__ = [
    "ADDED_SETTINGS", "CHECKPOINT_FORMAT", "CHECKPOINT_VERSION", "LOGBOOK_FIELDS", "LOGBOOK_INTS",
    "RECORDED_DEFAULTS", "TIMING_FIELDS", "VALIDATION_GENERATION", "DeferredInterrupt", "Engine", "Evaluator",
    "EvolveConfig", "Flown", "FolderInUse", "GenerationRecord", "Run", "assign_crowding", "checkpoint_data",
    "choose_from_front", "choose_one", "clone", "csv_text", "cx_one_point", "degenerate", "ea_generational",
    "ea_nsga2", "evolve", "flat_key", "individual_class", "is_run_config", "kernel_evaluator", "make_individual",
    "make_mapper", "make_toolbox", "mut_flip_bits", "pack_bits", "read_logbook", "restore", "run_status",
    "sel_tournament", "sel_tournament_dcd", "task_duration", "unpack_bits", "validation_seeds", "var_and",
]
