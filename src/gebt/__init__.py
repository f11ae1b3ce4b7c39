"""gebt: grammatical evolution of behavior-tree controllers for small drones.

The data flows one way:
genotype -> grammar (mapping) -> tree -> compile -> flat arrays -> kernel -> fitness -> evolution -> genotypes,
and results -> analysis -> plots and reports.
"""

from .comparison import Comparison, compare
from .errors import GebtError
from .evolution import EvolveConfig, Run, evolve
from .grammar import DEFAULT_GRAMMAR, Grammar, Mapper
from .robustness import Robustness, robustness
from .study import study
from .trees import Action, Command, Condition, Selector, Sequence, format_tree, load_tree, parse_tree, save_tree, tick

__all__ = [
    "evolve", "EvolveConfig", "Run", "compare", "Comparison", "study", "robustness", "Robustness",
    "GebtError", "Grammar", "Mapper", "DEFAULT_GRAMMAR",
    "Action", "Condition", "Selector", "Sequence", "Command", "tick",
    "load_tree", "parse_tree", "format_tree", "save_tree",
]
__version__ = "0.1.0"
