"""Export of behavior trees to the tools their users fly and inspect them with (issue 7).

One module a target: `btcpp` (BehaviorTree.CPP v4 XML for Groot2, and its import back), `pytrees` (a
py_trees Python module), `dot` (Graphviz, thesis Fig. 1 layout) and `c` (C99 for the Crazyflie app layer,
with the app template). `names` holds the identifier rules they share. Every exporter is a pure function from
a tree and its sensor set to text; writing files is the caller's job (see `gebt.cli`).
"""

from .btcpp import from_btcpp, to_btcpp
from .c import crazyflie_app, to_c
from .dot import to_dot
from .names import identifier
from .pytrees import to_pytrees

FORMATS = ("btcpp", "pytrees", "dot", "c")

__all__ = ["FORMATS", "to_btcpp", "from_btcpp", "to_pytrees", "to_dot", "to_c", "crazyflie_app", "identifier"]
