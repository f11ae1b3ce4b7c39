"""gebt: grammatical evolution of behavior-tree controllers for small drones.

The data flows one way:
genotype -> grammar (mapping) -> tree -> compile -> flat arrays -> kernel -> fitness -> evolution -> genotypes,
and results -> analysis -> plots and reports.

The simulator's modules live in `gebt.sim`, the figures and pages in `gebt.views`; their old paths (`gebt.kernel`,
`gebt.plots`, ...) still import, with a DeprecationWarning naming the new one.
"""

import importlib
import importlib.abc
import importlib.util
import sys
import warnings

from .comparison import Comparison, compare
from .errors import GebtError
from .evolution import EvolveConfig, Run, evolve
from .grammar import DEFAULT_GRAMMAR, Grammar
from .mapping import Mapper
from .robustness import Robustness, robustness
from .sim.simulation import fly, simulate
from .study import study
from .trees import Action, Command, Condition, Selector, Sequence, format_tree, load_tree, parse_tree, save_tree, tick

__all__ = [
    "evolve", "EvolveConfig", "Run", "compare", "Comparison", "study", "robustness", "Robustness", "simulate", "fly",
    "GebtError", "Grammar", "Mapper", "DEFAULT_GRAMMAR",
    "Action", "Condition", "Selector", "Sequence", "Command", "tick",
    "load_tree", "parse_tree", "format_tree", "save_tree",
]
__version__ = "0.1.0"

# old module path -> its module since the simulator and the views became subpackages (issue 22)
MOVED_MODULES = {f"gebt.{name}": f"gebt.{package}.{name}" for package, names in (
    ("sim", ("compile", "distributed", "drone", "kernel", "layout", "numba_cache", "perturb", "reference",
             "simulation", "trace")),
    ("views", ("plots", "replay", "report"))) for name in names}


class _MovedModules(importlib.abc.MetaPathFinder, importlib.abc.Loader):
    """Imports a moved module by its old path: the module itself, under both names (one module, one state)."""

    def find_spec(self, fullname, path=None, target=None):
        return importlib.util.spec_from_loader(fullname, self) if fullname in MOVED_MODULES else None

    def create_module(self, spec):
        return None

    def exec_module(self, module):
        new = MOVED_MODULES[module.__name__]
        warnings.warn(f"{module.__name__} is now {new}", DeprecationWarning, stacklevel=2)
        sys.modules[module.__name__] = importlib.import_module(new)  # the import statement returns this


if not any(isinstance(f, _MovedModules) for f in sys.meta_path):
    sys.meta_path.append(_MovedModules())
