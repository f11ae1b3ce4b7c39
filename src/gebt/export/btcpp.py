"""BehaviorTree.CPP v4 XML (what the library loads and Groot2 opens and edits) and its import back into a gebt
tree. Checked against BehaviorTree.CPP 4.10.0 itself (tests/test_btcpp_library.py).

Mapping, both ways:
- Sequence -> `<ReactiveSequence>`, Selector -> `<ReactiveFallback>`: BehaviorTree.CPP's composites that
  re-tick every child from the first each tick, as ours do (they have no memory).
- An empty Sequence -> `<AlwaysSuccess/>` and an empty Selector -> `<AlwaysFailure/>`, since BehaviorTree.CPP
  refuses control nodes without children; both tick exactly as the empty composite does.
- Condition -> `<CompareSensor sensor="front" comparison="&lt;" threshold="0.1"/>`, Action ->
  `<SetCommand speed="0.3" yaw_rate="0.0"/>`: the compact form, as the library's XML check (since 4.7) looks
  the children of a ReactiveSequence up by element name and its XSD describes only that form. Numbers are
  plain decimals (the XSD's xs:decimal has no exponent) that read back as the same double. The `name`
  attribute is a readable label for Groot2 and is ignored on import.
- `<TreeNodesModel>` declares both leaf models and their input ports as the library's
  `writeTreeNodesModelXML` does, so Groot2 can open and edit the file.
- Trees nested deeper than the library loads are refused (its parser stops at 256 levels below
  `<BehaviorTree>`), as are tree IDs that name one of its nodes.

Import also accepts what means the same for leaves that never return RUNNING: plain `<Sequence>` and
`<Fallback>`, and leaves in the explicit form (`<Condition ID="CompareSensor" .../>`, gebt's earlier
export). Attributes the library itself ignores when it builds a tree (metadata such as `_uid` and
`_fullpath`, which `WriteTreeToXML` adds) are ignored. Everything else (decorators, parallels, subtrees,
pre/post-condition scripts, blackboard references in ports, ...) is refused with the line, the element and
the reason.
"""

from __future__ import annotations

import math
from decimal import Decimal
from xml.parsers import expat
from xml.sax.saxutils import quoteattr

from ..trees import MAX_DEPTH, Action, Composite, Condition, Node, Selector, Sequence, size, unknown_sensor, walk
from ..errors import GebtError
from ..sensors import WALL_FOLLOWING, SensorSet
from .names import check_identifier

CONDITION_ID = "CompareSensor"
ACTION_ID = "SetCommand"
CONDITION_PORTS = ("sensor", "comparison", "threshold")
ACTION_PORTS = ("speed", "yaw_rate")
INDENT = "  "

_SEQUENCES = ("ReactiveSequence", "Sequence")
_FALLBACKS = ("ReactiveFallback", "Fallback")

# BehaviorTree.CPP 4.10 refuses XML nested more than 256 levels below <BehaviorTree> (kMaxNestingDepth in
# its xml_parsing.cpp); <BehaviorTree> is level 0 and gebt's root level 1, so gebt depth 255 is the deepest.
LIBRARY_NESTING_LIMIT = 256
MAX_EXPORT_DEPTH = LIBRARY_NESTING_LIMIT - 1
# The node IDs BehaviorTree.CPP 4.10 registers itself (BehaviorTreeFactory::builtinNodes()): a <BehaviorTree>
# may not take one as its ID, and neither may it take a leaf model's.
LIBRARY_BUILTIN_NODES = frozenset({
    "AlwaysFailure", "AlwaysSuccess", "AsyncFallback", "AsyncSequence", "Delay", "Fallback", "ForceFailure",
    "ForceSuccess", "IfThenElse", "Inverter", "KeepRunningUntilFailure", "LoopBool", "LoopDouble", "LoopInt",
    "LoopString", "Parallel", "ParallelAll", "Precondition", "ReactiveFallback", "ReactiveSequence", "Repeat",
    "RetryUntilSuccessful", "RunOnce", "Script", "ScriptCondition", "Sequence", "SequenceWithMemory",
    "SetBlackboard", "SkipUnlessUpdated", "Sleep", "SubTree", "Switch2", "Switch3", "Switch4", "Switch5",
    "Switch6", "Timeout", "TryCatch", "UnsetBlackboard", "WaitValueUpdate", "WasEntryUpdated", "WhileDoElse",
})
# Attributes the library gives a meaning though they are no port names (IsReservedAttribute): the pre- and
# post-condition scripts and SubTree's remapping switch. Any other attribute not starting with a letter is
# one it ignores (metadata: `_uid`, `_fullpath`, ...), and so does the import.
_LIBRARY_SCRIPTS = frozenset({"_skipIf", "_successIf", "_failureIf", "_while", "_onSuccess", "_onFailure",
                              "_onHalted", "_post", "_autoremap"})


def decimal_number(x: float) -> str:
    """The shortest digits that read back as exactly `x`, in plain decimal notation (`1e-05` -> `0.00001`):
    an xs:decimal, as the library's XSD types double ports."""
    if x == 0:
        return "0.0"
    text = format(Decimal(repr(float(x))), "f")
    return text if "." in text else text + ".0"


def _attrs(pairs) -> str:
    return "".join(f" {key}={quoteattr(value)}" for key, value in pairs)


def _leaf_label(node, sensors: SensorSet) -> str:
    if isinstance(node, Condition):
        return f"{sensors[node.sensor].name} {node.op} {decimal_number(node.threshold)}"
    return f"speed {decimal_number(node.speed)}, yaw {decimal_number(node.yaw)}"


def _model(sensors: SensorSet) -> list[str]:
    names = ", ".join(sensors.names)
    ports = {
        CONDITION_ID: [
            ("sensor", "std::string", f"the sensor to compare ({sensors.name}: {names})"),
            ("comparison", "std::string", "'<' or '>', strict; succeeds when it holds"),
            ("threshold", "double", "the value the sensor is compared with (m for distances)"),
        ],
        ACTION_ID: [
            ("speed", "double", "forward speed to command, m/s"),
            ("yaw_rate", "double", "yaw rate to command, rad/s, positive turns left"),
        ],
    }
    lines = [INDENT + "<TreeNodesModel>"]
    for kind, model in (("Condition", CONDITION_ID), ("Action", ACTION_ID)):
        lines.append(f"{INDENT * 2}<{kind} ID=\"{model}\">")
        for port, type_, doc in ports[model]:
            lines.append(f"{INDENT * 3}<input_port{_attrs([('name', port), ('type', type_)])}>"
                         f"{_escape_text(doc)}</input_port>")
        lines.append(f"{INDENT * 2}</{kind}>")
    lines.append(INDENT + "</TreeNodesModel>")
    return lines


def _escape_text(text: str) -> str:
    return text.replace("&", "&amp;").replace("<", "&lt;").replace(">", "&gt;")


def to_btcpp(tree: Node, sensors: SensorSet = WALL_FOLLOWING, tree_id: str = "GebtTree") -> str:
    """The tree as a BehaviorTree.CPP v4 XML document with one `<BehaviorTree ID=tree_id>`."""
    check_identifier(tree_id, "tree ID")
    if tree_id in LIBRARY_BUILTIN_NODES or tree_id in (CONDITION_ID, ACTION_ID):
        raise GebtError(f"tree ID '{tree_id}' is the name of a BehaviorTree.CPP node, which the library "
                        f"refuses as a tree ID; choose another (--name)")
    depth = max(d for _, d in walk(tree))
    if depth > MAX_EXPORT_DEPTH:
        raise GebtError(f"the tree is nested {depth} levels deep; BehaviorTree.CPP loads trees nested at most "
                        f"{MAX_EXPORT_DEPTH} levels (it refuses XML deeper than {LIBRARY_NESTING_LIMIT} "
                        f"levels below <BehaviorTree>)")
    body = []
    # iterative pre-order with explicit closing tags, so arbitrarily deep trees need no recursion
    stack: list[tuple[int, str]] = []  # (depth, closing tag) of open composites
    for node, depth in walk(tree):
        while stack and stack[-1][0] >= depth:
            d, tag = stack.pop()
            body.append(f"{INDENT * (d + 2)}</{tag}>")
        pad = INDENT * (depth + 2)
        if isinstance(node, Composite):
            if not node.children:
                body.append(pad + ("<AlwaysSuccess/>" if isinstance(node, Sequence) else "<AlwaysFailure/>"))
                continue
            tag = "ReactiveSequence" if isinstance(node, Sequence) else "ReactiveFallback"
            body.append(f"{pad}<{tag}>")
            stack.append((depth, tag))
        elif isinstance(node, Condition):
            if not 0 <= node.sensor < len(sensors):
                raise GebtError(f"condition reads sensor {node.sensor}, but {sensors.name} has {len(sensors)}")
            body.append(f"{pad}<{CONDITION_ID}" + _attrs([
                ("name", _leaf_label(node, sensors)), ("sensor", sensors[node.sensor].name),
                ("comparison", node.op), ("threshold", decimal_number(node.threshold))]) + "/>")
        else:
            body.append(f"{pad}<{ACTION_ID}" + _attrs([
                ("name", _leaf_label(node, sensors)),
                ("speed", decimal_number(node.speed)), ("yaw_rate", decimal_number(node.yaw))]) + "/>")
    while stack:
        d, tag = stack.pop()
        body.append(f"{INDENT * (d + 2)}</{tag}>")
    lines = [
        '<?xml version="1.0" encoding="UTF-8"?>',
        f"<!-- gebt behavior tree ({size(tree)} nodes, {sensors.name} sensors); "
        "ReactiveSequence/ReactiveFallback are gebt's memoryless sequence/selector -->",
        f'<root BTCPP_format="4" main_tree_to_execute="{tree_id}">',
        f'{INDENT}<BehaviorTree ID="{tree_id}">',
        *body,
        f"{INDENT}</BehaviorTree>",
        *_model(sensors),
        "</root>",
    ]
    return "\n".join(lines) + "\n"


# --- import ------------------------------------------------------------------------------------------------

class _Element:
    __slots__ = ("tag", "attrib", "children", "line")

    def __init__(self, tag, attrib, line):
        self.tag, self.attrib, self.children, self.line = tag, attrib, [], line


def _parse_xml(text: str, source: str) -> _Element:
    """A minimal element tree that keeps each element's line number, for error messages."""
    parser = expat.ParserCreate()
    stack: list[_Element] = []
    roots: list[_Element] = []

    def start(tag, attrib):
        element = _Element(tag, attrib, parser.CurrentLineNumber)
        (stack[-1].children if stack else roots).append(element)
        stack.append(element)

    def end(tag):
        stack.pop()

    def doctype(*args):
        raise GebtError(f"{source}:{parser.CurrentLineNumber}: a DOCTYPE is not allowed in a tree file")

    parser.StartElementHandler, parser.EndElementHandler = start, end
    parser.StartDoctypeDeclHandler = doctype
    try:
        parser.Parse(text, True)
    except expat.ExpatError as e:
        raise GebtError(f"{source}:{e.lineno}: not well-formed XML ({expat.ErrorString(e.code)}, "
                        f"column {e.offset + 1})") from None
    return roots[0]


def from_btcpp(text: str, sensors: SensorSet = WALL_FOLLOWING, source: str = "<xml>") -> Node:
    """The gebt tree a BehaviorTree.CPP v4 file describes; GebtError names the line, element and reason for
    anything that has no exact gebt equivalent."""
    root = _parse_xml(text, source)

    def fail(element: _Element, reason: str):
        raise GebtError(f"{source}:{element.line}: <{element.tag}>: {reason}")

    if root.tag != "root":
        fail(root, "the document element must be <root>")
    if root.attrib.get("BTCPP_format") != "4":
        fail(root, f"BTCPP_format must be \"4\" (BehaviorTree.CPP v4), not "
                   f"{root.attrib.get('BTCPP_format', 'missing')!r}")
    trees = []
    for child in root.children:
        if child.tag == "BehaviorTree":
            trees.append(child)
        elif child.tag != "TreeNodesModel":
            fail(child, "only <BehaviorTree> and <TreeNodesModel> may stand in <root> (includes and "
                        "other tree files are not followed)")
    if not trees:
        fail(root, "the file holds no <BehaviorTree>")
    main_id = root.attrib.get("main_tree_to_execute")
    if main_id is None:
        if len(trees) > 1:
            fail(root, f"{len(trees)} <BehaviorTree> elements and no main_tree_to_execute to choose one")
        tree_el = trees[0]
    else:
        chosen = [t for t in trees if t.attrib.get("ID") == main_id]
        if not chosen:
            fail(root, f"main_tree_to_execute names '{main_id}', but no <BehaviorTree> has that ID")
        tree_el = chosen[0]
    if len(tree_el.children) != 1:
        fail(tree_el, f"a <BehaviorTree> must hold exactly one root node, not {len(tree_el.children)}")
    top = tree_el.children[0]
    if _kind(top) is None:
        fail(top, _unmappable_reason(top))
    if _kind(top) not in ("sequence", "selector"):
        fail(top, "the root of a gebt tree must be a sequence or selector (ReactiveSequence, "
                  "ReactiveFallback, AlwaysSuccess or AlwaysFailure)")

    # iterative post-order build: no recursion limit on deep trees
    built: dict[int, Node] = {}
    work = [(top, False, 0)]
    while work:
        element, expanded, depth = work.pop()
        if depth > MAX_DEPTH:
            fail(element, f"nested {depth} levels deep; gebt reads trees up to {MAX_DEPTH} levels")
        kind = _kind(element)
        if kind is None:
            fail(element, _unmappable_reason(element))
        if kind in ("sequence", "selector") and not expanded:
            if element.tag in ("AlwaysSuccess", "AlwaysFailure"):
                _check_ports(element, (), fail)
                if element.children:
                    fail(element, "a leaf node cannot have children")
                built[id(element)] = Sequence() if kind == "sequence" else Selector()
                continue
            _check_ports(element, (), fail)
            if not element.children:
                fail(element, "a control node needs at least one child (write an empty sequence as "
                              "<AlwaysSuccess/> and an empty selector as <AlwaysFailure/>)")
            work.append((element, True, depth))
            work.extend((child, False, depth + 1) for child in reversed(element.children))
        elif kind in ("sequence", "selector"):
            children = tuple(built.pop(id(child)) for child in element.children)
            built[id(element)] = Sequence(children) if kind == "sequence" else Selector(children)
        else:
            if element.children:
                fail(element, "a leaf node cannot have children")
            built[id(element)] = _leaf(element, kind, sensors, fail)
    return built[id(top)]


def _kind(element: _Element) -> str | None:
    tag, model = element.tag, element.attrib.get("ID")
    if tag in _SEQUENCES or tag == "AlwaysSuccess":
        return "sequence"
    if tag in _FALLBACKS or tag == "AlwaysFailure":
        return "selector"
    if (tag == "Condition" and model == CONDITION_ID) or tag == CONDITION_ID:
        return "condition"
    if (tag == "Action" and model == ACTION_ID) or tag == ACTION_ID:
        return "action"
    return None


def _unmappable_reason(element: _Element) -> str:
    tag, model = element.tag, element.attrib.get("ID")
    if tag in ("Condition", "Action"):
        expected = CONDITION_ID if tag == "Condition" else ACTION_ID
        if model is None:
            return f"the attribute ID is missing (gebt's {tag.lower()} is ID=\"{expected}\")"
        return f"model '{model}' has no gebt equivalent (gebt's {tag.lower()} is ID=\"{expected}\")"
    if tag in ("SubTree", "Decorator", "Control"):
        return f"{tag} nodes have no gebt equivalent"
    return (f"node type '{tag}' has no gebt equivalent (gebt maps ReactiveSequence, ReactiveFallback, "
            f"Sequence, Fallback, AlwaysSuccess, AlwaysFailure, {CONDITION_ID} and {ACTION_ID})")


def _check_ports(element: _Element, ports, fail) -> dict:
    """The element's port values; unknown attributes and missing ports are refused. Beside them may stand
    `name`, the `ID` of an explicit leaf, and what the library ignores too (metadata like `_uid`)."""
    allowed = set(ports) | {"name"} | ({"ID"} if element.tag in ("Condition", "Action") else set())
    for key in element.attrib:
        if key not in allowed and (key[:1].isalpha() or key in _LIBRARY_SCRIPTS):
            what = f"ports {', '.join(ports)}" if ports else "no ports"
            fail(element, f"attribute '{key}' has no gebt meaning (this node takes {what})")
    values = {}
    for port in ports:
        if port not in element.attrib:
            fail(element, f"the port '{port}' is missing")
        value = element.attrib[port].strip()
        if value.startswith("{") and value.endswith("}"):
            fail(element, f"port '{port}' refers to the blackboard entry {value}; gebt needs a literal value")
        values[port] = value
    return values


def _number(element: _Element, port: str, text: str, fail) -> float:
    """A port's number: finite, as in the .bt format."""
    try:
        value = float(text)
    except ValueError:
        fail(element, f"port '{port}' must be a number, not {text!r}")
    if not math.isfinite(value):
        fail(element, f"port '{port}' must be a finite number, not {text!r}")
    return value + 0.0


def _leaf(element: _Element, kind: str, sensors: SensorSet, fail) -> Node:
    if kind == "condition":
        values = _check_ports(element, CONDITION_PORTS, fail)
        if values["sensor"] not in sensors.names:
            fail(element, unknown_sensor(values['sensor'], sensors))
        if values["comparison"] not in ("<", ">"):
            fail(element, f"comparison must be '<' or '>', not {values['comparison']!r}")
        return Condition(sensors.index(values["sensor"]), values["comparison"],
                           _number(element, "threshold", values["threshold"], fail))
    values = _check_ports(element, ACTION_PORTS, fail)
    return Action(_number(element, "speed", values["speed"], fail),
                    _number(element, "yaw_rate", values["yaw_rate"], fail))

