"""C99 export for microcontrollers, and the Crazyflie app-layer template that flies it.

`to_c` compiles a tree to straight-line C: the nodes in pre-order, each a few statements, and a `goto` to
where the tick goes on when the node succeeds or fails (always forward). So `bt_tick` has no recursion, no
heap, no loop and no stack of nodes; its only static state is the held command (SPEC 5: when no action
runs, the previous command holds).

Comparisons are exact: gebt compares the sensor value with a double threshold, the C code compares a float
sensor with a float constant. For `<` the constant is the smallest float >= the threshold, for `>` the
largest float <= it; then, for every float input, `sensor < constant` holds exactly when
`(double)sensor < threshold` does (and likewise for `>`). The double is kept in a comment beside it. The
command values are the floats nearest to the tree's doubles.

`crazyflie_app` adds the files of an out-of-tree app for the Crazyflie firmware (docs/crazyflie.md). Its C
files have fixed names that start with `gebt_`: the firmware's out-of-tree build puts the app folder first
on the include path, so an app file named after any firmware, FreeRTOS or C library header (or with the
same include guard) would stand in for it, and no list of such names stays complete.
"""

from __future__ import annotations

import math

import numpy as np

from .. import __version__
from .. import trees
from ..errors import GebtError
from ..sensors import WALL_FOLLOWING, SensorSet
from .names import check_identifier

APP_FILE = "gebt_app.c"  # the app task
APP_TREE = "gebt_tree"  # the tree's files in the app, gebt_tree.c and gebt_tree.h
_TREE_HEADERS = ("math",)  # the C library headers the tree's source may include


# --- float constants ---------------------------------------------------------------------------------------

def float_bound(threshold: float, op: str) -> np.float32:
    """The float32 constant c with (x < c) == (x < threshold) for every float32 x (op '<': the smallest
    float >= threshold), or (x > c) == (x > threshold) (op '>': the largest float <= threshold)."""
    with np.errstate(over="ignore"):
        c = np.float32(threshold)
    if op == "<" and float(c) < threshold:
        c = np.nextafter(c, np.float32(np.inf))
    elif op == ">" and float(c) > threshold:
        c = np.nextafter(c, np.float32(-np.inf))
    return c


def c_float(value) -> str:
    """A C float literal that reads as exactly this float32 (`INFINITY` for infinities)."""
    f = np.float32(value)
    if math.isinf(f):
        return "INFINITY" if f > 0 else "-INFINITY"
    text = str(f)  # numpy prints the shortest text that reads back as the same float32
    if "e" not in text and "." not in text:
        text += ".0"
    return text + "f"


def nearest_float(value: float) -> np.float32:
    with np.errstate(over="ignore"):
        return np.float32(value)


# --- bt_tick -----------------------------------------------------------------------------------------------

def sensor_macro(name: str) -> str:
    return "BT_SENSOR_" + name.upper()


def _describe(node, sensors: SensorSet) -> str:
    if isinstance(node, trees.Sequence):
        return "sequence" + ("" if node.children else " (empty: succeeds)")
    if isinstance(node, trees.Selector):
        return "selector" + ("" if node.children else " (empty: fails)")
    if isinstance(node, trees.Condition):
        return f"{sensors[node.sensor].name} {node.op} {trees.format_number(node.threshold)}"
    return f"action speed={trees.format_number(node.speed)} yaw={trees.format_number(node.yaw)}"


def _tick_body(tree: trees.Node, sensors: SensorSet) -> tuple[list[str], bool]:
    """The statements of bt_tick and whether they need <math.h> (for INFINITY, in a threshold or a command
    value beyond float range)."""
    nodes = [node for node, _ in trees.walk(tree)]
    depths = [depth for _, depth in trees.walk(tree)]
    n = len(nodes)
    # end[i]: index just past node i's subtree, i.e. the code that textually follows it
    end = [n] * n
    open_: list[int] = []
    for i, depth in enumerate(depths):
        while open_ and depths[open_[-1]] >= depth:
            end[open_.pop()] = i
        open_.append(i)
    # where the tick continues when node i succeeds / fails; index n is the epilogue ("done")
    on_success, on_failure = [n] * n, [n] * n
    for i, node in enumerate(nodes):
        if not isinstance(node, trees.Composite) or not node.children:
            continue
        children, j = [], i + 1
        while j < end[i]:
            children.append(j)
            j = end[j]
        for k, c in enumerate(children):
            last = k == len(children) - 1
            if isinstance(node, trees.Sequence):
                on_success[c] = on_success[i] if last else end[c]
                on_failure[c] = on_failure[i]
            else:
                on_success[c] = on_success[i]
                on_failure[c] = on_failure[i] if last else end[c]

    label = lambda j: "done" if j == n else f"n{j}"  # noqa: E731
    referenced: set[str] = set()

    def goto(j: int) -> str:
        referenced.add(label(j))
        return f"goto {label(j)};"

    lines: list[str] = []
    needs_math = False
    for i, node in enumerate(nodes):
        if label(i) in referenced:
            lines.append(f"{label(i)}:")
        lines.append(f"    /* [{i}] {'  ' * depths[i]}{_describe(node, sensors)} */")
        succ, fail, nxt = on_success[i], on_failure[i], i + 1
        if isinstance(node, trees.Composite):
            if not node.children:
                target = succ if isinstance(node, trees.Sequence) else fail
                if target != nxt:
                    lines.append("    " + goto(target))
        elif isinstance(node, trees.Condition):
            bound = float_bound(node.threshold, node.op)
            literal = c_float(bound)
            needs_math |= literal.endswith("INFINITY")
            test = f"sensors[{sensor_macro(sensors[node.sensor].name)}] {node.op} {literal}"
            if succ == fail:
                if succ != nxt:
                    lines.append("    " + goto(succ))
            elif succ == nxt:
                lines.append(f"    if (!({test})) {goto(fail)}")
            elif fail == nxt:
                lines.append(f"    if ({test}) {goto(succ)}")
            else:
                lines.append(f"    if ({test}) {goto(succ)} else {goto(fail)}")
        else:
            speed, yaw = c_float(nearest_float(node.speed)), c_float(nearest_float(node.yaw))
            needs_math |= speed.endswith("INFINITY") or yaw.endswith("INFINITY")
            lines.append(f"    held_speed = {speed};")
            lines.append(f"    held_yaw_rate = {yaw};")
            if succ != nxt:
                lines.append("    " + goto(succ))
    if "done" in referenced:
        lines.append("done:")
    return lines, needs_math


def to_c(tree: trees.Node, sensors: SensorSet = WALL_FOLLOWING, name: str = "gebt_tree",
         tree_name: str = "") -> tuple[str, str]:
    """(header, source) of a C99 translation unit `name.c` with `name.h`, defining
    `void bt_tick(const float sensors[], float *speed, float *yaw_rate)` and `void bt_reset(void)`;
    `tree_name`, when given, is named in their first comment."""
    check_identifier(name, "C file name")
    if name.lower() in _TREE_HEADERS:  # its NAME.h would stand in for <NAME.h> once the folder is on -I
        raise GebtError(f"C file name '{name}': its {name}.h would shadow the header <{name}.h> the tree "
                        "includes; choose another name (--name)")
    for node, _ in trees.walk(tree):
        if isinstance(node, trees.Condition) and not 0 <= node.sensor < len(sensors):
            raise GebtError(f"condition reads sensor {node.sensor}, but {sensors.name} has {len(sensors)}")
    guard = name.upper() + "_H"
    of = f" ({tree_name})" if tree_name else ""
    width = max(len(sensor_macro(s)) for s in sensors.names)
    macros = [f"#define {sensor_macro(s).ljust(width)} {i}" for i, s in enumerate(sensors.names)]
    header = "\n".join([
        f"/* {name}.h: a gebt behavior tree{of} as C99 (generated by gebt {__version__}; do not edit). */",
        f"#ifndef {guard}",
        f"#define {guard}",
        "",
        f"/* Indices into the sensor vector ({sensors.name} sensors; distances in m). */",
        *macros,
        f"#define {'BT_N_SENSORS'.ljust(width)} {len(sensors)}",
        "",
        "/* One tick: reads sensors[0 .. BT_N_SENSORS-1] and writes the command, forward speed in m/s and",
        " * yaw rate in rad/s (positive turns left). The command persists across ticks: when no action",
        " * runs, the previous one is written again. Not reentrant (the held command is static). */",
        "void bt_tick(const float sensors[], float *speed, float *yaw_rate);",
        "",
        "/* Set the held command back to its start value (speed 0, yaw rate 0). */",
        "void bt_reset(void);",
        "",
        f"#endif /* {guard} */",
        "",
    ])
    body, needs_math = _tick_body(tree, sensors)
    has_conditions = any(isinstance(node, trees.Condition) for node, _ in trees.walk(tree))
    source = "\n".join([
        f"/* {name}.c: a gebt behavior tree{of} ({trees.size(tree)} nodes) as C99 (generated by gebt {__version__};",
        " * do not edit: edit the .bt file and export again).",
        " *",
        " * The nodes stand in pre-order, indented by depth in the comments; each jumps forward to where the",
        " * tick continues when it succeeds or fails. Sequences and selectors have no memory (every tick starts",
        " * at the root). A threshold is the float that decides every float sensor value exactly as gebt's",
        " * double threshold (in the comment) does: for '<' the smallest float >= it, for '>' the largest",
        " * float <= it.",
        " */",
        *(["#include <math.h>"] if needs_math else []),
        f'#include "{name}.h"',
        "",
        "/* The held command: what the last action wrote; it stays when a tick runs no action. */",
        "static float held_speed = 0.0f;",
        "static float held_yaw_rate = 0.0f;",
        "",
        "void bt_reset(void)",
        "{",
        "    held_speed = 0.0f;",
        "    held_yaw_rate = 0.0f;",
        "}",
        "",
        "void bt_tick(const float sensors[], float *speed, float *yaw_rate)",
        "{",
        *([] if has_conditions else ["    (void)sensors;"]),
        *body,
        "    *speed = held_speed;",
        "    *yaw_rate = held_yaw_rate;",
        "}",
        "",
    ])
    return header, source


# --- the Crazyflie app -------------------------------------------------------------------------------------

# How the app computes each sensor the trees may read, from the Multi-ranger deck.
_RANGES = ("front", "back", "left", "right", "up")
_CHANGES = {"d_left": "left", "d_right": "right"}


def crazyflie_app(tree: trees.Node, sensors: SensorSet = WALL_FOLLOWING, name: str = "tree",
                  height: float = 0.4) -> dict[str, str]:
    """The files of an out-of-tree Crazyflie app (file name -> text): the tree (`gebt_tree.c`, `gebt_tree.h`),
    the app task (`gebt_app.c`), `Makefile`, `Kbuild` and `app-config`. `name` (the tree's, e.g. its .bt
    file's) is named in the files' comments; the file names are fixed, so no tree name can clash with a
    firmware header."""
    check_identifier(name, "tree name")
    unknown = [s for s in sensors.names if s not in _RANGES and s not in _CHANGES]
    if unknown:
        raise GebtError(f"the Crazyflie app reads the Multi-ranger only; it cannot provide sensor(s) "
                        f"{', '.join(unknown)} of the {sensors.name} set")
    if not (math.isfinite(height) and 0.2 <= height <= 1.5):
        raise GebtError(f"flight height must be 0.2 to 1.5 m, not {height}")
    header, source = to_c(tree, sensors, APP_TREE, tree_name=name)
    return {
        f"{APP_TREE}.h": header,
        f"{APP_TREE}.c": source,
        APP_FILE: _app_source(sensors, name, height),
        "Makefile": _MAKEFILE,
        "Kbuild": f"obj-y += {APP_FILE[:-2]}.o\nobj-y += {APP_TREE}.o\n",
        "app-config": "CONFIG_APP_ENABLE=y\nCONFIG_APP_PRIORITY=1\nCONFIG_APP_STACKSIZE=400\n",
    }


_MAKEFILE = """\
# Out-of-tree Crazyflie app that flies a gebt behavior tree (see gebt's docs/crazyflie.md).
#   make CRAZYFLIE_BASE=/path/to/crazyflie-firmware      build the firmware with this app
#   make CRAZYFLIE_BASE=/path/to/crazyflie-firmware cload flash it over the Crazyradio
CRAZYFLIE_BASE ?= ../crazyflie-firmware
OOT_CONFIG := $(PWD)/app-config
include $(CRAZYFLIE_BASE)/tools/make/oot.mk
"""


def _app_source(sensors: SensorSet, name: str, height: float) -> str:
    # the ranges the tree reads, those its change sensors derive from, and "up" for the landing check
    needed = {"up"} | set(sensors.names) | {_CHANGES[s] for s in sensors.names if s in _CHANGES}
    ranges = [r for r in _RANGES if r in needed]
    read = [f"        {r}M = rangeM(logGetUint({r}Id));" for r in ranges]
    ids = [f'    const logVarId_t {r}Id = logGetVarId("range", "{r}");' for r in ranges]
    histories = [f"    history_t {_CHANGES[s]}History = {{{{0}}, 0, 0}};" for s in sensors.names if s in _CHANGES]
    fill = []
    for s in sensors.names:
        value = f"historyChange(&{_CHANGES[s]}History, {_CHANGES[s]}M)" if s in _CHANGES else f"{s}M"
        fill.append(f"        sensors[{sensor_macro(s)}] = {value};")
    return _APP_TEMPLATE.format(
        name=name, version=__version__, height=c_float(height), sensor_names=", ".join(sensors.names),
        declare=", ".join(f"{r}M = GEBT_RANGE_MAX_M" for r in ranges), ids="\n".join(ids),
        histories="\n".join(histories), read="\n".join(read), fill="\n".join(fill))


_APP_TEMPLATE = """\
/* gebt_app.c: a Crazyflie app-layer task that flies the gebt behavior tree {name} (gebt_tree.c)
 * (generated by gebt {version}; see gebt's docs/crazyflie.md before flying).
 *
 * Every 50 ms (20 Hz, the control rate the tree was evolved at) it reads the Multi-ranger deck
 * (mm -> m, capped at 4 m as in gebt's simulator: an invalid reading, which the firmware reports as
 * 32767 mm, reads 4 m, "nothing there"), keeps the change of the left range over the last 10 ticks
 * (d_left), ticks the tree on ({sensor_names})
 * and sends the command as a body-frame velocity setpoint: forward speed, no sideways speed, yaw rate,
 * at a fixed height. The Multi-ranger measures every 100 ms (10 Hz), so each reading is seen by two ticks.
 *
 * Set the parameter gebt.fly to 1 to take off (2 s climb; the tree starts once the height estimate is
 * within 0.1 m of the flight height, or it lands after 5 s more) and to 0 to land. It also lands when
 * something comes within 0.2 m above the drone (a hand over the up ranger) or a deck goes missing.
 * Needs the Multi-ranger deck and the Flow deck v2 (velocity and height); it flies with both only.
 */
#include <stdbool.h>
#include <stdint.h>
#include <string.h>

#include "FreeRTOS.h"
#include "task.h"

#include "app.h"
#include "commander.h"
#include "log.h"
#include "param.h"

#define DEBUG_MODULE "GEBT"
#include "debug.h"

#include "gebt_tree.h"

#define GEBT_PERIOD_MS 50         /* 20 Hz control ticks */
#define GEBT_HISTORY 10           /* d_left: the change over 10 measurements */
#define GEBT_RANGE_MAX_M 4.0f     /* "nothing within 4 m" reads 4.0, as in the simulator */
#define GEBT_HEIGHT_M {height}        /* flight height */
#define GEBT_RAMP_TICKS 40        /* 2 s to climb to, or descend from, the flight height */
#define GEBT_HEIGHT_TOLERANCE_M 0.1f  /* the tree starts with the height estimate this close to the target */
#define GEBT_TAKEOFF_WAIT_TICKS 100   /* 5 s after the climb to get there, else land */
#define GEBT_UP_STOP_M 0.2f       /* land when something is this close above */
#define GEBT_PRIORITY 3           /* above setpoints from the radio */
#define GEBT_RAD_TO_DEG 57.29577951f

static uint8_t gebtFly = 0;
static float gebtSpeed = 0.0f;
static float gebtYawRate = 0.0f;

PARAM_GROUP_START(gebt)
PARAM_ADD(PARAM_UINT8, fly, &gebtFly)
PARAM_GROUP_STOP(gebt)

LOG_GROUP_START(gebt)
LOG_ADD(LOG_FLOAT, speed, &gebtSpeed)
LOG_ADD(LOG_FLOAT, yawRate, &gebtYawRate)
LOG_GROUP_STOP(gebt)

typedef struct {{
    float value[GEBT_HISTORY];
    int next;
    int count;
}} history_t;

/* value(t) - value(t - GEBT_HISTORY); until that many readings exist, the oldest one stands in. */
static float historyChange(history_t *h, float value)
{{
    float oldest = value;
    if (h->count == GEBT_HISTORY) {{
        oldest = h->value[h->next];
    }} else if (h->count > 0) {{
        oldest = h->value[0];
    }}
    h->value[h->next] = value;
    h->next = (h->next + 1) % GEBT_HISTORY;
    if (h->count < GEBT_HISTORY) {{
        h->count++;
    }}
    return value - oldest;
}}

/* mm -> m, capped: beyond 4 m, and invalid readings (32767 mm), read 4 m, "nothing there" */
static float rangeM(uint32_t mm)
{{
    float m = (float)mm / 1000.0f;
    return m > GEBT_RANGE_MAX_M ? GEBT_RANGE_MAX_M : m;
}}

/* Both decks the app needs: the Multi-ranger (the tree's sensors) and the Flow deck v2 (velocity, height). */
static bool decksPresent(paramVarId_t multirangerId, paramVarId_t flowId)
{{
    return paramGetUint(multirangerId) && paramGetUint(flowId);
}}

/* Body-frame velocity setpoint at an absolute height; the firmware takes the yaw rate in deg/s. */
static void velocitySetpoint(setpoint_t *sp, float speed, float yawRate, float height)
{{
    memset(sp, 0, sizeof(*sp));
    sp->mode.x = modeVelocity;
    sp->mode.y = modeVelocity;
    sp->velocity.x = speed;
    sp->velocity.y = 0.0f;
    sp->velocity_body = true;
    sp->mode.z = modeAbs;
    sp->position.z = height;
    sp->mode.yaw = modeVelocity;
    sp->attitudeRate.yaw = yawRate * GEBT_RAD_TO_DEG;
}}

typedef enum {{ GEBT_IDLE, GEBT_TAKEOFF, GEBT_FLYING, GEBT_LANDING }} gebt_state_t;

void appMain(void)
{{
{ids}
    const logVarId_t heightId = logGetVarId("stateEstimate", "z");
    const paramVarId_t multirangerId = paramGetVarId("deck", "bcMultiranger");
    const paramVarId_t flowId = paramGetVarId("deck", "bcFlow2");
    float {declare};
    float heightM;
{histories}
    float sensors[BT_N_SENSORS];
    gebt_state_t state = GEBT_IDLE;
    int ramp = 0;
    setpoint_t setpoint;

    vTaskDelay(M2T(2000));
    if (!paramGetUint(multirangerId)) {{
        DEBUG_PRINT("no Multi-ranger deck found: gebt will not fly\\n");
    }}
    if (!paramGetUint(flowId)) {{
        DEBUG_PRINT("no Flow deck v2 found: gebt will not fly\\n");
    }}
    for (;;) {{
        /* vTaskDelay, not vTaskDelayUntil (not built into every firmware); the loop body takes microseconds */
        vTaskDelay(M2T(GEBT_PERIOD_MS));
{read}
        heightM = logGetFloat(heightId);
        /* the sensors are read and d_left kept every tick, flying or not, so d_left is valid at take-off */
{fill}
        if (state != GEBT_IDLE && (!gebtFly || upM < GEBT_UP_STOP_M || !decksPresent(multirangerId, flowId))) {{
            if (state != GEBT_LANDING) {{
                /* descend from the height set last (a take-off may not have finished its climb) */
                if (state != GEBT_TAKEOFF || ramp > GEBT_RAMP_TICKS) {{
                    ramp = GEBT_RAMP_TICKS;
                }}
                state = GEBT_LANDING;
                gebtFly = 0;
            }}
        }}
        switch (state) {{
        case GEBT_IDLE:
            if (gebtFly && decksPresent(multirangerId, flowId)) {{
                bt_reset();
                state = GEBT_TAKEOFF;
                ramp = 0;
            }}
            break;
        case GEBT_TAKEOFF:
            /* climb for 2 s, then hold the flight height until the estimate is there (as the firmware's
             * wall-following demo does); only then does the tree fly */
            ramp++;
            velocitySetpoint(&setpoint, 0.0f, 0.0f,
                             ramp < GEBT_RAMP_TICKS ? GEBT_HEIGHT_M * (float)ramp / GEBT_RAMP_TICKS : GEBT_HEIGHT_M);
            commanderSetSetpoint(&setpoint, GEBT_PRIORITY);
            if (ramp >= GEBT_RAMP_TICKS && heightM > GEBT_HEIGHT_M - GEBT_HEIGHT_TOLERANCE_M
                && heightM < GEBT_HEIGHT_M + GEBT_HEIGHT_TOLERANCE_M) {{
                state = GEBT_FLYING;
            }} else if (ramp >= GEBT_RAMP_TICKS + GEBT_TAKEOFF_WAIT_TICKS) {{
                DEBUG_PRINT("flight height not reached: landing\\n");
                state = GEBT_LANDING;
                ramp = GEBT_RAMP_TICKS;
                gebtFly = 0;
            }}
            break;
        case GEBT_FLYING:
            bt_tick(sensors, &gebtSpeed, &gebtYawRate);
            velocitySetpoint(&setpoint, gebtSpeed, gebtYawRate, GEBT_HEIGHT_M);
            commanderSetSetpoint(&setpoint, GEBT_PRIORITY);
            break;
        case GEBT_LANDING:
            ramp--;
            velocitySetpoint(&setpoint, 0.0f, 0.0f, GEBT_HEIGHT_M * (float)ramp / GEBT_RAMP_TICKS);
            commanderSetSetpoint(&setpoint, GEBT_PRIORITY);
            if (ramp <= 0) {{
                memset(&setpoint, 0, sizeof(setpoint)); /* all modes disabled: motors stop */
                commanderSetSetpoint(&setpoint, GEBT_PRIORITY);
                commanderRelaxPriority();
                gebtSpeed = 0.0f;
                gebtYawRate = 0.0f;
                state = GEBT_IDLE;
            }}
            break;
        }}
    }}
}}
"""
