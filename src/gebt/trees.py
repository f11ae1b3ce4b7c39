"""Behavior trees: the four node types, the reference tick, and the `.bt` text format (SPEC 5).

Tick contract (memoryless, ticked from the root every control tick):
- `Sequence` fails at its first failing child, else succeeds (an empty one succeeds);
- `Selector` succeeds at its first succeeding child, else fails (an empty one fails);
- `Condition` succeeds when `sensors[sensor] <op> threshold` holds (strict comparison);
- `Action` writes (speed, yaw) to the command and succeeds.
The command after a tick is the one the last executed action wrote; when no action ran the previous command
holds (Swarmulator's blackboard semantics). `tick` is the pure-Python reference the kernels are tested against.

A tree also has a flat form, `FlatTree`: its nodes in pre-order with their depths. That is what the grammar
emits and what the simulator compiles, so evolution never builds node objects it does not need.
"""

from __future__ import annotations

import math
import os
import re
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Iterator, NamedTuple, Sequence as Seq, Union

import numpy as np

from .errors import GebtError
from .sensors import SENSOR_SETS, WALL_FOLLOWING, SensorSet


class Command(NamedTuple):
    """What a tick leaves on the blackboard: forward speed (m/s) and yaw rate (rad/s)."""

    speed: float = 0.0
    yaw: float = 0.0


@dataclass(frozen=True, slots=True)
class Condition:
    """A leaf that succeeds when `sensors[sensor] <op> threshold` holds (strict comparison), else fails."""

    sensor: int
    op: str  # "<" or ">"
    threshold: float

    def tick(self, sensors, command: list) -> bool:
        """Success (True) when the comparison holds; the command is left alone."""
        value = sensors[self.sensor]
        return value < self.threshold if self.op == "<" else value > self.threshold


@dataclass(frozen=True, slots=True)
class Action:
    """A leaf that writes its (speed, yaw) to the command and succeeds."""

    speed: float
    yaw: float

    def tick(self, sensors, command: list) -> bool:
        """Write (speed, yaw) into `command` ([speed, yaw], changed in place); always succeeds."""
        command[0] = self.speed
        command[1] = self.yaw
        return True


@dataclass(frozen=True, slots=True)
class Sequence:
    """A composite that fails at its first failing child and ticks nothing after it, else succeeds (an empty
    one succeeds)."""

    children: tuple = ()
    # what a root was loaded as (`baseline`, a file's stem), for results and legends; not part of the tree:
    # equality, hashing and every format ignore it
    name: str = field(default="", compare=False, repr=False)

    def tick(self, sensors, command: list) -> bool:
        for child in self.children:
            if not child.tick(sensors, command):
                return False
        return True


@dataclass(frozen=True, slots=True)
class Selector:
    """A composite that succeeds at its first succeeding child and ticks nothing after it, else fails (an
    empty one fails)."""

    children: tuple = ()
    name: str = field(default="", compare=False, repr=False)  # as Sequence.name

    def tick(self, sensors, command: list) -> bool:
        for child in self.children:
            if child.tick(sensors, command):
                return True
        return False


Node = Union[Sequence, Selector, Condition, Action]
Composite = (Sequence, Selector)


def tick(tree: Node, sensors: Seq[float], previous: Command = Command()) -> Command:
    """One reference tick: the command after ticking `tree` from its root on this sensor vector."""
    command = [previous[0], previous[1]]
    tree.tick(sensors, command)
    return Command(command[0], command[1])


def walk(tree: Node, depth: int = 0) -> Iterator[tuple[Node, int]]:
    """Every node with its depth, in pre-order (iteratively: deep trees need no recursion)."""
    stack = [(tree, depth)]
    while stack:
        node, d = stack.pop()
        yield node, d
        if isinstance(node, Composite):
            stack.extend((child, d + 1) for child in reversed(node.children))


def size(tree: Node) -> int:
    """The number of nodes of `tree`."""
    return sum(1 for _ in walk(tree))


def count(tree: Node, kind) -> int:
    """The number of nodes of `tree` that are instances of `kind` (a class or a tuple of classes)."""
    return sum(1 for node, _ in walk(tree) if isinstance(node, kind))


# --- flat form -------------------------------------------------------------------------------------------

SEQUENCE, SELECTOR, LESS, GREATER, ACTION = 0, 1, 2, 3, 4


class FlatTree(NamedTuple):
    """Nodes in pre-order: kind (SEQUENCE..ACTION), depth, sensor, and two parameters:
    a = threshold (conditions) or speed (actions), b = yaw rate (actions)."""

    kind: np.ndarray
    depth: np.ndarray
    sensor: np.ndarray
    a: np.ndarray
    b: np.ndarray

    @property
    def n_nodes(self) -> int:  # (len() stays the tuple's field count, which NamedTuple's own methods rely on)
        return len(self.kind)


def to_flat(tree: Node) -> FlatTree:
    """`tree`'s flat pre-order form (`from_flat` is its inverse)."""
    rows = []
    for node, depth in walk(tree):
        if isinstance(node, Sequence):
            rows.append((SEQUENCE, depth, -1, 0.0, 0.0))
        elif isinstance(node, Selector):
            rows.append((SELECTOR, depth, -1, 0.0, 0.0))
        elif isinstance(node, Condition):
            rows.append((LESS if node.op == "<" else GREATER, depth, node.sensor, node.threshold, 0.0))
        else:
            rows.append((ACTION, depth, -1, node.speed, node.yaw))
    kind, depth, sensor, a, b = zip(*rows)
    return FlatTree(
        np.array(kind, np.int8), np.array(depth, np.int32), np.array(sensor, np.int32),
        np.array(a, np.float64), np.array(b, np.float64),
    )


def from_flat(flat: FlatTree) -> Node:
    """Rebuild node objects from the pre-order form (a node at depth d is a child of the latest composite at
    depth d - 1)."""
    kinds, depths = flat.kind.tolist(), flat.depth.tolist()
    sensors, avals, bvals = flat.sensor.tolist(), flat.a.tolist(), flat.b.tolist()
    if not kinds or kinds[0] not in (SEQUENCE, SELECTOR) or depths[0] != 0:
        raise GebtError("a flat tree must start with a composite root at depth 0")
    # children lists of the open composites, by depth; closed into tuples bottom-up at the end
    stack: list[tuple[int, list]] = []  # (kind, children)
    root = None

    def close(entry):
        kind, children = entry
        return (Sequence if kind == SEQUENCE else Selector)(tuple(children))

    for kind, depth, sensor, a, b in zip(kinds, depths, sensors, avals, bvals):
        while len(stack) > depth:
            node = close(stack.pop())
            if stack:
                stack[-1][1].append(node)
            else:
                root = node
        if depth != len(stack) or (depth == 0 and root is not None):
            raise GebtError(f"flat tree: node depth {depth} does not follow its parent")
        if kind in (SEQUENCE, SELECTOR):
            stack.append((kind, []))
        elif kind == ACTION:
            stack[-1][1].append(Action(a, b))
        else:
            stack[-1][1].append(Condition(sensor, "<" if kind == LESS else ">", a))
    while stack:
        node = close(stack.pop())
        if stack:
            stack[-1][1].append(node)
        else:
            root = node
    return root


# --- the .bt text format ---------------------------------------------------------------------------------

INDENT = 4
MAX_DEPTH = 500  # levels a tree file may nest; node objects compare and tick recursively, one frame a level


def format_number(x: float) -> str:
    """Shortest text that reads back as exactly the same float (so writing then reading is lossless)."""
    if x == 0:
        return "0.0"
    return repr(float(x))


def describe(node: Node, sensors: SensorSet = WALL_FOLLOWING) -> str:
    """A node as its `.bt` line (without indentation); a sensor the set lacks reads S<index>."""
    if isinstance(node, Sequence):
        return "sequence"
    if isinstance(node, Selector):
        return "selector"
    if isinstance(node, Condition):
        name = sensors[node.sensor].name if 0 <= node.sensor < len(sensors) else f"S{node.sensor}"
        return f"{name} {node.op} {format_number(node.threshold)}"
    return f"action speed={format_number(node.speed)} yaw={format_number(node.yaw)}"


def format_tree(tree: Node, sensors: SensorSet = WALL_FOLLOWING) -> str:
    """`tree` in the `.bt` text format, conditions naming `sensors`' sensors (GebtError for a sensor index the
    set lacks); `parse_tree` reads it back."""
    lines = []
    for node, depth in walk(tree):
        if isinstance(node, Condition) and not 0 <= node.sensor < len(sensors):
            raise GebtError(f"condition reads sensor {node.sensor}, but {sensors.name} has {len(sensors)}")
        lines.append(" " * (INDENT * depth) + describe(node, sensors))
    return "\n".join(lines) + "\n"


_NUMBER = r"[-+]?(?:\d+\.?\d*|\.\d+)(?:[eE][-+]?\d+)?"
_CONDITION = re.compile(rf"^(\S+)\s*([<>])\s*({_NUMBER})$")
_ACTION = re.compile(rf"^action\s+speed\s*=\s*({_NUMBER})\s+yaw\s*=\s*({_NUMBER})$")


def unknown_sensor(name: str, sensors: SensorSet) -> str:
    """The error for a sensor outside `sensors`, pointing at the task whose sensors have it."""
    text = f"unknown sensor '{name}' (the {sensors.name} sensors are {', '.join(sensors.names)})"
    from .tasks import TASKS

    # a task whose default sensors read it (navigation's: a navigation tree read as a wall-following one)
    other = [t.name for t in TASKS.values() if sensors not in t.sensor_sets and name in t.sensors.names]
    if other:
        text += f"; a {other[0]} tree? (--task {other[0]}, or task=\"{other[0]}\")"
    return text


def parse_tree(text: str, sensors: SensorSet = WALL_FOLLOWING, source: str = "<text>") -> Node:
    """Read a `.bt` text. Anything malformed raises GebtError naming the source, line and reason."""

    def fail(lineno: int, reason: str):
        raise GebtError(f"{source}:{lineno}: {reason}")

    entries = []  # (lineno, depth, node-or-kind)
    for lineno, raw in enumerate(text.splitlines(), 1):
        line = raw.split("#", 1)[0].rstrip()
        if not line.strip():
            continue
        stripped = line.lstrip(" ")
        if stripped.startswith("\t") or "\t" in line[: len(line) - len(stripped) + 1]:
            fail(lineno, "tabs are not allowed for indentation; use 4 spaces a level")
        indent = len(line) - len(stripped)
        if indent % INDENT:
            fail(lineno, f"indentation of {indent} spaces is not a multiple of {INDENT}")
        depth = indent // INDENT
        word = stripped.split()[0]
        if stripped in ("sequence", "selector"):
            entries.append((lineno, depth, stripped))
        elif word in ("sequence", "selector"):
            fail(lineno, f"unexpected text after '{word}'")
        elif word.startswith("action"):
            m = _ACTION.match(stripped)
            if not m:
                fail(lineno, "an action is written 'action speed=<number> yaw=<number>'")
            speed, yaw = float(m.group(1)), float(m.group(2))
            if not (math.isfinite(speed) and math.isfinite(yaw)):
                fail(lineno, "action speed and yaw must be finite numbers")
            entries.append((lineno, depth, Action(speed, yaw)))
        else:
            m = _CONDITION.match(stripped)
            if not m:
                name = re.split(r"[\s<>]", stripped, maxsplit=1)[0]
                if name and name not in sensors.names:
                    fail(lineno, unknown_sensor(name, sensors))
                fail(lineno, "a condition is written '<sensor> < <number>' or '<sensor> > <number>'")
            name, op, value = m.group(1), m.group(2), float(m.group(3))
            if not math.isfinite(value):
                fail(lineno, "a condition threshold must be a finite number")
            if name not in sensors.names:
                fail(lineno, unknown_sensor(name, sensors))
            entries.append((lineno, depth, Condition(sensors.index(name), op, value)))

    if not entries:
        raise GebtError(f"{source}: the file holds no tree (it is empty or only comments)")

    stack: list[tuple[str, list]] = []
    for i, (lineno, depth, item) in enumerate(entries):
        if i == 0:
            if depth != 0:
                fail(lineno, "the root must not be indented")
            if not isinstance(item, str):
                fail(lineno, "the root must be a sequence or a selector")
        elif depth == 0:
            fail(lineno, "a second root: only one node may stand at indentation 0")
        elif depth > MAX_DEPTH:
            fail(lineno, f"nested {depth} levels deep; gebt reads trees up to {MAX_DEPTH} levels")
        elif depth > len(stack):
            prev_line, _, prev = entries[i - 1]
            if not isinstance(prev, str) and depth == entries[i - 1][1] + 1:
                fail(lineno, f"a leaf cannot have children (line {prev_line} is a condition or action)")
            fail(lineno, f"indented {depth - len(stack)} levels deeper than its parent allows")
        while len(stack) > depth:
            kind, children = stack.pop()
            stack[-1][1].append((Sequence if kind == "sequence" else Selector)(tuple(children)))
        if isinstance(item, str):
            stack.append((item, []))
        else:
            stack[-1][1].append(item)
    while len(stack) > 1:
        kind, children = stack.pop()
        stack[-1][1].append((Sequence if kind == "sequence" else Selector)(tuple(children)))
    kind, children = stack[0]
    root = (Sequence if kind == "sequence" else Selector)(tuple(children))
    return root


# built-in trees by name, one file per sensor set, which the task owning the set names (`Task.baselines`):
# `baseline` is the wall-following tree (thesis Fig. 1) over the wall-following sensors, the navigation tree
# (thesis III-F) over the exploration ones, and the navigation tree that also reads returning and rssi_level
# over the extended ones (issue 23)
BUILTIN_TREES = ("baseline",)


def builtin_path(name: str, sensors: SensorSet = WALL_FOLLOWING) -> Path:
    """The file of built-in tree `name` over `sensors` (the file the task owning the set names)."""
    from .tasks import TASKS

    file = next((f for t in TASKS.values() if (f := t.baseline_file(sensors)) is not None), None)
    if file is None:
        have = [s for t in TASKS.values() for s in t.baselines]
        raise GebtError(f"the built-in tree {name!r} has no version over the {sensors.name} sensors "
                        f"(it has: {', '.join(have)})")
    return Path(__file__).with_name("data") / file


def load_tree(spec: str | os.PathLike, sensors: SensorSet = WALL_FOLLOWING, task=None) -> Node:
    """A tree from a `.bt` path, an evolve run folder (its best.bt) or a built-in name (`baseline`: the file
    for `sensors`, so the navigation task's baseline is its own tree); its root is named after it (`name`: the
    built-in name, the file's stem or the run folder's name), so results and figures can say which tree they
    are about. `task` (a task name) reads it over that task's sensors instead of `sensors`:
    `load_tree("baseline", task="navigation")` is the navigation baseline."""
    if task is not None:
        from .tasks import get_task

        sensors = get_task(task).sensors
    from .fileio import read_text

    spec = str(spec)
    builtin = spec in BUILTIN_TREES
    path = builtin_path(spec, sensors) if builtin else Path(spec)
    name = spec if builtin else path.stem
    if not builtin and path.is_dir():
        if not (path / "best.bt").is_file():
            raise GebtError(f"{spec}: a directory must be an evolve run folder with a best.bt (none found)")
        path, name = path / "best.bt", path.resolve().name or "run"
    text = read_text(path, f"tree file (built-in trees: {', '.join(BUILTIN_TREES)})", shown=spec)
    tree = parse_tree(text, sensors, source=spec if builtin else str(path))
    if isinstance(tree, (Sequence, Selector)):
        tree = replace(tree, name=name)
    return tree


_SENSORS_LINE = re.compile(r"^#\s*sensors:\s*(.*)$")


def sensors_line(sensors: SensorSet) -> str:
    """The `# sensors:` line of a tree file over `sensors`, or "" for the thesis's sets (a file without the
    line reads its task's default set, as every tree file did before the line existed)."""
    from .tasks import TASKS

    if any(sensors == t.sensors for t in TASKS.values()):
        return ""
    extra = f", rssi_rule={sensors.rssi_rule}, rssi_window={sensors.rssi_window:g}" if sensors.rssi_rule else ""
    return f"# sensors: {sensors.name}{extra}\n"


def file_sensors(path: str | os.PathLike, task=None) -> SensorSet | None:
    """The sensor set a tree file's `# sensors:` line names (of `task`'s sets, checked; None: of the task that
    has a set of that name), None without one."""
    from .fileio import read_text
    from .tasks import TASKS, task_of_sensor_set

    for lineno, line in enumerate(read_text(path, "tree file").splitlines(), 1):
        m = _SENSORS_LINE.match(line.strip())
        if not m:
            continue
        name, *options = [p.strip() for p in m.group(1).split(",")]
        settings = {}
        for option in options:
            key, sep, value = option.partition("=")
            if not sep or key.strip() not in ("rssi_rule", "rssi_window"):
                raise GebtError(f"{path}:{lineno}: a sensors line is '# sensors: NAME[, rssi_rule=RULE]"
                                f"[, rssi_window=SECONDS]', not {line.strip()!r}")
            settings[key.strip()] = value.strip()
        window = settings.get("rssi_window")
        try:
            window = None if window is None else float(window)
        except ValueError:
            raise GebtError(f"{path}:{lineno}: rssi_window must be a number of seconds, not {window!r}") from None
        if task is None:
            owner = task_of_sensor_set(name)
            if owner is None:
                raise GebtError(f"{path}:{lineno}: unknown sensor set {name!r} (known: {', '.join(SENSOR_SETS)})")
            task = TASKS[owner]
        try:
            return task.sensor_set(name, settings.get("rssi_rule"), window)
        except GebtError as e:
            raise GebtError(f"{path}:{lineno}: {e}") from None
    return None


def tree_file_text(tree: Node, sensors: SensorSet = WALL_FOLLOWING, header: str = "") -> str:
    """The text of a .bt file: `header` as # comment lines, the set's `sensors_line`, then the tree."""
    return "".join(f"# {line}\n" for line in header.splitlines()) + sensors_line(sensors) + format_tree(tree, sensors)


def save_tree(tree: Node, path: str | os.PathLike, sensors: SensorSet = WALL_FOLLOWING, header: str = "") -> Path:
    """Write `tree` as a `.bt` file (`tree_file_text`), atomically; `load_tree` reads it back."""
    from .fileio import write_text

    return write_text(path, tree_file_text(tree, sensors, header))
