"""Graphviz DOT text of a tree, in the thesis's Fig. 1 layout: the root on the left, children to its right
in order (rankdir=LR), sequences as '→' and selectors as '?' boxes, conditions as ellipses and actions as
rounded boxes, in the colours of `gebt show`'s diagram. Render with `dot -Tsvg tree.dot -o tree.svg`."""

from __future__ import annotations

from .. import trees
from ..sensors import WALL_FOLLOWING, SensorSet
from .names import identifier

# (label, shape, style, fill colour) by node type; colours as in gebt.views.plots
_STYLE = {
    trees.Selector: ("?", "box", "filled", "#cfe2f3"),
    trees.Sequence: ("\u2192", "box", "filled", "#d9ead3"),
    trees.Condition: (None, "ellipse", "filled", "#fff2cc"),
    trees.Action: (None, "box", "rounded,filled", "#f4cccc"),
}


def _quote(text: str) -> str:
    return '"' + text.replace("\\", "\\\\").replace('"', '\\"').replace("\n", "\\n") + '"'


def _label(node, sensors: SensorSet) -> str:
    label = _STYLE[type(node)][0]
    if label is not None:
        return label
    if isinstance(node, trees.Condition):
        return f"{sensors[node.sensor].name} {node.op} {trees.format_number(node.threshold)}"
    return f"speed {trees.format_number(node.speed)}\nyaw {trees.format_number(node.yaw)}"


def to_dot(tree: trees.Node, sensors: SensorSet = WALL_FOLLOWING, name: str = "gebt_tree") -> str:
    """`tree` as a Graphviz DOT digraph called `name`, conditions naming `sensors`' sensors."""
    lines = [
        f"digraph {identifier(name)} {{",
        "    rankdir=LR;",
        "    ordering=out;",
        '    node [fontname="Helvetica", fontsize=11];',
        '    edge [arrowhead=none];',
    ]
    parents: list[int] = []  # pre-order index of the open composite at each depth
    for i, (node, depth) in enumerate(trees.walk(tree)):
        _, shape, style, fill = _STYLE[type(node)]
        lines.append(f"    n{i} [label={_quote(_label(node, sensors))}, shape={shape}, style={_quote(style)}, "
                     f"fillcolor={_quote(fill)}];")
        del parents[depth:]
        if parents:
            lines.append(f"    n{parents[-1]} -> n{i};")
        parents.append(i)
    lines.append("}")
    return "\n".join(lines) + "\n"
