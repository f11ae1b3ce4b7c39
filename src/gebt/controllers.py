"""Controllers by name: `baseline`, a `.bt` file, or a registered family such as `sgba[:k=v,...]` (SPEC 9).

A `Controller` is what the kernel flies: a name, a kernel controller kind (gebt.sim.kernel.CTRL_*), and a row
of float parameters for kinds that take them. `BTController` wraps a behavior tree (its parameters are the
tree itself, compiled by gebt.sim.compile). Other families register a factory with `register(name, factory)`;
`resolve("name:k=v,k2=v2")` calls `factory({"k": "v", "k2": "v2"}, task)`.
"""

from __future__ import annotations

from pathlib import Path
from typing import Callable

import numpy as np

from . import trees
from .errors import GebtError
from .sim.kernel import CTRL_BT, CTRL_SGBA, CTRL_SGBA_NAV
from .sgba import NAV_STATE_NAMES, SGBANavParams, SGBAParams, nav_label
from .sgba import STATE_NAMES as SGBA_STATE_NAMES


class Controller:
    """Base class: `name`, `kind` (kernel controller kind) and `params()` (one float row, fixed length per
    kind)."""

    name: str = "controller"
    kind: int = -1
    state_names: tuple | None = None  # names of the discrete states a kind records (a recorded trajectory's last column)

    def params(self) -> np.ndarray:
        return np.zeros(0)

    def __repr__(self) -> str:
        return f"{type(self).__name__}({self.name!r})"


class BTController(Controller):
    """A behavior tree; `sensors`: the sensor set it reads and flies with (a run folder's or a `.bt` file's;
    None: whatever set the call flies trees with)."""

    kind = CTRL_BT

    def __init__(self, tree, name: str = "tree", sensors=None):
        if not isinstance(tree, (trees.Sequence, trees.Selector, trees.FlatTree)):
            raise GebtError(f"a BT controller needs a tree, not {type(tree).__name__}")
        self.tree = tree
        self.name = name
        self.sensors = sensors


class SGBAController(Controller):
    """SGBA's wall-follower (gebt.sgba) with its parameters."""

    kind = CTRL_SGBA
    state_names = SGBA_STATE_NAMES

    def __init__(self, settings: SGBAParams | None = None):
        self.settings = settings or SGBAParams()
        self.name = self.settings.label()

    def params(self) -> np.ndarray:
        return self.settings.array()


class SGBANavController(Controller):
    """The full SGBA (gebt.sgba's navigator: outbound, wall-following with loop detection, RSSI gradient
    homing) for the navigation task; its half time is the episode's."""

    kind = CTRL_SGBA_NAV
    state_names = NAV_STATE_NAMES

    def __init__(self, settings: SGBANavParams | None = None):
        self.settings = settings or SGBANavParams()
        self.name = nav_label(self.settings)

    def params(self) -> np.ndarray:
        return self.settings.array()


def _sgba(options: dict, task) -> Controller:
    """`sgba` is what the task makes of it (`Task.sgba`): the wall-follower on the wall-following task, the full
    navigator on navigation."""
    return task.sgba(options)


Factory = Callable[[dict, object], Controller]  # (options, task) -> Controller
REGISTRY: dict[str, Factory] = {}


def register(name: str, factory: Factory) -> None:
    """Make `resolve(name)` and `resolve("name:k=v,...")` build controllers with `factory(options, task)`."""
    REGISTRY[name] = factory


def _options(text: str, spec: str) -> dict:
    out = {}
    for part in filter(None, (p.strip() for p in text.split(","))):
        key, sep, value = part.partition("=")
        if not sep or not key.strip() or not value.strip():
            raise GebtError(f"controller {spec!r}: options are written name:key=value,key=value")
        if key.strip() in out:
            raise GebtError(f"controller {spec!r}: option {key.strip()!r} given twice")
        out[key.strip()] = value.strip()
    return out


def resolve(spec, task="wall-following", sensors=None) -> Controller:
    """A controller from its spec: a Controller (returned as is), a tree (Node or FlatTree), `baseline` (over
    `sensors`; `baseline:sensors=extended` the built-in tree of another of the task's sets, with `rssi_rule` and
    `rssi_window` as options too), a registered family (`sgba`, `sgba:ref=0.4`), the path of a `.bt` file, or an
    evolve run folder. A run folder
    or a `.bt` file that records its sensor set reads and flies with that set; `baseline` and other files
    with `sensors` (a SensorSet of the task's; None: the task's default)."""
    from .tasks import get_task, run_sensors

    if isinstance(spec, Controller):
        return spec
    if isinstance(spec, (trees.Sequence, trees.Selector, trees.FlatTree)):
        return BTController(spec, name=getattr(spec, "name", "") or "tree")  # a loaded tree keeps its name
    if not isinstance(spec, (str, Path)):
        raise GebtError(f"cannot make a controller from {type(spec).__name__}")
    task = get_task(task)
    sensors = sensors or task.sensors
    text = str(spec)
    if not text.strip():
        raise GebtError("an empty controller name (give a .bt file, a run folder, baseline or sgba)")
    family, sep, rest = text.partition(":")
    if family in REGISTRY and (sep or not Path(text).is_file()):
        return REGISTRY[family](_options(rest, text), task)
    if family in trees.BUILTIN_TREES and (sep or not Path(text).is_file()):
        if sep:  # baseline:sensors=extended[,rssi_rule=...,rssi_window=...]: the built-in tree of that set
            options = _options(rest, text)
            unknown = set(options) - {"sensors", "rssi_rule", "rssi_window"}
            if unknown:
                raise GebtError(f"controller {text!r}: unknown option {sorted(unknown)[0]!r} (options: sensors, "
                                "rssi_rule, rssi_window)")
            try:
                window = options.get("rssi_window")
                sensors = task.sensor_set(options.get("sensors", sensors.name), options.get("rssi_rule"),
                                          None if window is None else float(window))
            except (GebtError, ValueError) as e:
                raise GebtError(f"controller {text!r}: {e}") from None
        return BTController(trees.load_tree(family, sensors), name=text, sensors=sensors)
    path = Path(text)
    if path.is_dir():  # an evolve run folder flies its best tree, under the folder's name
        from .tasks import resolve_task

        resolve_task(task, [path])  # a run of another task: its tree reads other sensors
        sensors = run_sensors(path) or sensors
        tree = trees.load_tree(path, sensors)
        return BTController(tree, name=tree.name, sensors=sensors)
    if not path.is_file():
        known = ", ".join([*trees.BUILTIN_TREES, *REGISTRY])
        raise GebtError(f"{text}: no such controller file or run folder (built-in controllers: {known})")
    sensors = trees.file_sensors(path, task) or sensors
    return BTController(trees.load_tree(path, sensors), name=path.stem, sensors=sensors)


register("sgba", _sgba)
