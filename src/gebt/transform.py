"""Reality-gap adjustments of a tree before it flies a real drone (thesis section IV-A).

The thesis made these changes by hand after its first flights; `transform` makes them reproducible:

- `threshold_offset` (m): added to the threshold of every condition on a *distance* sensor (front, left,
  right, ...; both `<` and `>`). Reason: the real Crazyflie reacted late: "despite setting a sensor distance
  of 30cm, the Crazyflie would only react to this input at 15-20cm", so the thesis increased the sensor
  distances for more clearance from walls and obstacles. An offset o makes the tree act on a reading s as
  the original acts on s - o, i.e. as if every obstacle were o closer. Signed change sensors (d_left, ...)
  are differences of two readings, in which an offset cancels out, so they are left alone.
- `min_threshold` (m): every distance threshold below it is raised to it (after the offset). Reason: the
  same late reaction hurts most at the lowest distances ("increase the lower sensor distances"), where a
  late reaction means contact; this raises only those and keeps the larger ones.
- `corner_yaw_scale`: multiplies the yaw rate of every outer-corner action: an action whose parent
  sequence has, before it, a condition that a change sensor rose (`d_left > t` with t >= 0; likewise for
  d_right and the other signed sensors), which is how a tree sees the wall fall away. Reason: the late reaction
  "negatively impacted the Crazyflie's ability to detect outer corners through the difference in the left
  sensor distance. The solution to this was to double the yawing rate in these situations": use 2.
- `yaw_scale`: multiplies the yaw rate of every action (for a drone whose turns lag generally).
- `speed_scale`: multiplies the speed of every action. Reason: "at higher speeds the dynamics of the
  Crazyflie resulted in suboptimal reactions to sensor inputs"; a scale below 1 leaves more time to react.

Thresholds an option changes are clipped to their sensor's range (`gebt.sensors`), speeds to SPEED_RANGE
and yaw rates to YAW_RANGE; results are rounded to 12 decimals (as the codon grid is) so 0.1 + 0.05 reads
0.15. An option at its default changes nothing; the structure of the tree never changes.
"""

from __future__ import annotations

import math

from . import trees
from .errors import GebtError
from .sensors import SPEED_RANGE, WALL_FOLLOWING, YAW_RANGE, SensorSet


def _clip(value: float, lo: float, hi: float) -> float:
    return min(max(round(value, 12), lo), hi) + 0.0


def _check(name: str, value: float, scale: bool) -> None:
    if not math.isfinite(value):
        raise GebtError(f"{name} must be a finite number, not {value}")
    if scale and value < 0:
        raise GebtError(f"{name} must not be negative (it multiplies a magnitude), not {value}")


def transform(tree: trees.Node, threshold_offset: float = 0.0, min_threshold: float | None = None,
              yaw_scale: float = 1.0, speed_scale: float = 1.0, sensors: SensorSet = WALL_FOLLOWING, *,
              corner_yaw_scale: float = 1.0) -> trees.Node:
    """The tree with the reality-gap adjustments applied (see the module docstring for each option)."""
    _check("threshold offset", threshold_offset, False)
    if min_threshold is not None:
        _check("min threshold", min_threshold, False)
    for name, value in (("yaw scale", yaw_scale), ("speed scale", speed_scale),
                        ("corner yaw scale", corner_yaw_scale)):
        _check(name, value, True)
    touch_thresholds = threshold_offset != 0.0 or min_threshold is not None

    def condition(node: trees.Condition) -> trees.Condition:
        if not 0 <= node.sensor < len(sensors):
            raise GebtError(f"condition reads sensor {node.sensor}, but {sensors.name} has {len(sensors)}")
        sensor = sensors[node.sensor]
        if not sensor.distance or not touch_thresholds:
            return node
        value = node.threshold + threshold_offset
        if min_threshold is not None:
            value = max(value, min_threshold)
        return trees.Condition(node.sensor, node.op, _clip(value, sensor.lo, sensor.hi))

    def action(node: trees.Action, corner: bool) -> trees.Action:
        speed, yaw = node.speed, node.yaw
        if speed_scale != 1.0:
            speed = _clip(speed * speed_scale, *SPEED_RANGE)
        k = yaw_scale * (corner_yaw_scale if corner else 1.0)
        if k != 1.0:
            yaw = _clip(yaw * k, *YAW_RANGE)
        return trees.Action(speed, yaw)

    def visit(node: trees.Node) -> trees.Node:
        if isinstance(node, trees.Condition):
            return condition(node)
        if isinstance(node, trees.Action):
            return action(node, False)
        return type(node)(tuple(
            action(child, is_corner_action(node, i, sensors)) if isinstance(child, trees.Action) else visit(child)
            for i, child in enumerate(node.children)))

    return visit(tree)


def is_corner_action(parent: trees.Node, index: int, sensors: SensorSet = WALL_FOLLOWING) -> bool:
    """Whether child `index` of `parent` is an action that `corner_yaw_scale` scales."""
    return (isinstance(parent, trees.Sequence) and isinstance(parent.children[index], trees.Action)
            and any(is_corner_condition(c, sensors) for c in parent.children[:index]))


def is_corner_condition(node: trees.Node, sensors: SensorSet = WALL_FOLLOWING) -> bool:
    """A condition that a side distance jumped up, as it does at an outer corner: `d_left > t`, t >= 0
    (any signed change sensor)."""
    return (isinstance(node, trees.Condition) and 0 <= node.sensor < len(sensors) and sensors[node.sensor].signed
            and node.op == ">" and node.threshold >= 0)
