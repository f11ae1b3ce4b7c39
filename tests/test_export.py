"""Export (issue 7): the C export against the reference tick, BehaviorTree.CPP XML round trips and refusals,
the py_trees module, DOT, the reality-gap transform, and the CLI commands."""

from __future__ import annotations

import math
import re
import shutil
import subprocess
import sys
import xml.etree.ElementTree as ET

import numpy as np
import pytest
from click.testing import CliRunner
from hypothesis import given
from hypothesis import strategies as st

from gebt import Action, Command, Condition, GebtError, Selector, Sequence, load_tree, tick
from gebt.cli import main
from gebt.export import from_btcpp, to_btcpp, to_c, to_dot, to_pytrees
from gebt.export.btcpp import MAX_EXPORT_DEPTH, decimal_number
from gebt.export.c import crazyflie_app, float_bound
from gebt.export.names import BTCPP_RESERVED
from gebt.mapping import Mapper
from gebt.sensors import EXTENDED, SPEED_RANGE, WALL_FOLLOWING, YAW_RANGE
from gebt.transform import transform
from gebt.trees import format_tree, parse_tree, size, walk
from helpers import largest_random_trees, require
from test_navigation_kernel import HOMER

CC = shutil.which("cc") or shutil.which("gcc")


@pytest.fixture
def c_compiler():
    require("cc", "gcc", install="install a C compiler (apt-get install gcc) to compile the C exports")


@pytest.fixture
def binutils():
    require("nm", install="install binutils (apt-get install binutils) to inspect the C export's object")
    require("objdump", install="install binutils (apt-get install binutils) to inspect the C export's object")
CFLAGS = ["-std=c99", "-Wall", "-Wextra", "-Werror", "-pedantic"]
N_TICKS = 10_000

# A hand-made tree with what decoded trees rarely hold: nesting, empty composites, both comparisons on
# every sensor, a selector inside a sequence and actions that are not last.
NESTED = parse_tree("""\
sequence
    selector
        sequence
            front < 0.35
            selector
                d_left > 0.05
                left > 1.2
            action speed=0.1 yaw=1.5
        sequence
        action speed=0.45 yaw=-0.5
    selector
        right < 0.3
        sequence
            left < 0.8
            d_left < -0.1
            action speed=0.2 yaw=-1.75
        selector
    action speed=0.05 yaw=0.25
    front > 2.0
""")


THESIS_LIKE = parse_tree("""
selector
    sequence
        front < 0.1
        action speed=0.0 yaw=-1.0
    sequence
        left < 0.2
        action speed=0.1 yaw=-0.75
    sequence
        right < 0.2
        action speed=0.1 yaw=0.75
    sequence
        d_left > 0.3
        action speed=0.2 yaw=1.25
    sequence
        left < 0.5
        d_left < -0.02
        action speed=0.3 yaw=-0.125
    sequence
        left > 0.6
        action speed=0.2 yaw=0.5
    sequence
        front > 0.6
        action speed=0.3 yaw=0.0
""")


TREES = {"baseline": load_tree("baseline"), "thesis_like": THESIS_LIKE, "nested": NESTED,
         **{f"random{i}": t for i, t in enumerate(largest_random_trees(8, 7, pool=60))}}
# trees over the navigation task's extended set (issue 23): decoded ones and the kernel tests' homer; an export
# writes the set's nine sensors
EXTENDED_TREES = {f"extended{i}": Mapper(sensors=EXTENDED).decode(
    np.random.default_rng(40 + i).integers(0, 2, 2000)).tree for i in range(3)}
EXTENDED_TREES["homer"] = HOMER


def value_range(sensor) -> tuple[float, float]:
    """Where a stream's values of `sensor` lie: a bit beyond its readings."""
    if sensor.signed:
        return -1.5, 1.5
    return {"rssi_level": (-85.0, -25.0), "returning": (-0.25, 1.25)}.get(sensor.name, (0.0, 4.0))


def sensor_ticks(tree, n, seed, sensors=WALL_FOLLOWING):
    """n float32 sensor vectors: half the values uniform over (a bit beyond) each sensor's range, half on
    or beside a threshold of the tree (the float bounds and their float neighbours)."""
    rng = np.random.default_rng(seed)
    near = {i: [] for i in range(len(sensors))}
    for node, _ in walk(tree):
        if isinstance(node, Condition):
            for op in "<>":
                b = float_bound(node.threshold, op)
                near[node.sensor] += [b, np.nextafter(b, np.float32(np.inf)), np.nextafter(b, np.float32(-np.inf))]
    out = np.empty((n, len(sensors)), np.float32)
    for i, sensor in enumerate(sensors.sensors):
        lo, hi = value_range(sensor)
        out[:, i] = rng.uniform(lo, hi, n).astype(np.float32)
        if near[i]:
            pick = rng.random(n) < 0.5
            out[pick, i] = np.array(near[i], np.float32)[rng.integers(0, len(near[i]), pick.sum())]
    return out


def reference(tree, ticks):
    """Commands after each tick (the command persists), and how many ticks ran no action."""
    command, held, commands = Command(), 0, []
    for row in ticks.tolist():  # float32 values, exactly as doubles
        fresh = tick(tree, row, Command(math.nan, math.nan))
        if math.isnan(fresh.speed):
            held += 1
        else:
            command = fresh
        commands.append(command)
    return commands, held


HARNESS = r"""
#include <stdio.h>
#include "tree.h"
int main(void)
{
    float s[BT_N_SENSORS], speed, yaw_rate;
    int i;
    for (;;) {
        for (i = 0; i < BT_N_SENSORS; i++) {
            if (scanf("%f", &s[i]) != 1) {
                return 0;
            }
        }
        bt_tick(s, &speed, &yaw_rate);
        printf("%.9g %.9g\n", speed, yaw_rate);
    }
}
"""


def build_c(tree, folder, sensors=WALL_FOLLOWING):
    header, source = to_c(tree, sensors, "tree")
    (folder / "tree.h").write_text(header)
    (folder / "tree.c").write_text(source)
    (folder / "main.c").write_text(HARNESS)
    exe = folder / "harness"
    subprocess.run([CC, *CFLAGS, "-o", str(exe), str(folder / "tree.c"), str(folder / "main.c")],
                   check=True, capture_output=True, text=True)
    return exe


@pytest.mark.usefixtures("c_compiler")
@pytest.mark.parametrize("name", list(TREES) + list(EXTENDED_TREES))
def test_c_export_compiles_and_ticks_exactly_like_python(name, tmp_path):
    tree, sensors = (TREES[name], WALL_FOLLOWING) if name in TREES else (EXTENDED_TREES[name], EXTENDED)
    exe = build_c(tree, tmp_path, sensors)
    ticks = sensor_ticks(tree, N_TICKS, seed=size(tree), sensors=sensors)
    stdin = "\n".join(" ".join(float(v).hex() for v in row) for row in ticks.tolist()) + "\n"
    result = subprocess.run([str(exe)], input=stdin, capture_output=True, text=True, check=True)
    # %.9g names every float32 uniquely: read it back as the float32 it is
    got = [tuple(float(np.float32(x)) for x in line.split()) for line in result.stdout.splitlines()]
    expected, held = reference(tree, ticks)
    assert len(got) == N_TICKS
    want = [(float(np.float32(c.speed)), float(np.float32(c.yaw))) for c in expected]
    mismatches = [i for i in range(N_TICKS) if got[i] != want[i]]
    assert not mismatches, f"tick {mismatches[0]}: C {got[mismatches[0]]}, Python {want[mismatches[0]]}"
    if name in ("thesis_like", "nested"):  # trees with inputs no action answers
        assert 0 < held < N_TICKS  # the held command was exercised


def test_float_bounds_decide_every_float_as_the_double_threshold():
    for t in (0.1, 0.3, -0.02, 0.6, 1.28, 0.5, 1e-45, 1e300, -1e300):
        for op in "<>":
            b = float_bound(t, op)
            with np.errstate(over="ignore"):
                xs = [b, np.nextafter(b, np.float32(np.inf)), np.nextafter(b, np.float32(-np.inf)), np.float32(t)]
            for x in xs:
                if math.isfinite(x):
                    assert (x < b) == (float(x) < t) if op == "<" else (x > b) == (float(x) > t)


def test_c_source_has_no_heap_recursion_or_other_state():
    header, source = to_c(NESTED, WALL_FOLLOWING, "nested_tree")
    assert "void bt_tick(const float sensors[], float *speed, float *yaw_rate);" in header
    assert not re.search(r"\b(malloc|calloc|free|realloc)\b", source)
    assert source.count("bt_tick(") == 1  # defined once, never called from inside
    # file-scope declarations (column 0, ending in ';'): only the held command
    declarations = re.findall(r"^[A-Za-z][^\n]*;$", source, re.M)
    assert declarations == ["static float held_speed = 0.0f;", "static float held_yaw_rate = 0.0f;"]
    # and no variables inside bt_tick either: its body is gotos, comparisons and assignments
    body = source.split("void bt_tick(", 1)[1]
    assert not re.search(r"^\s+(static|float|int|double|unsigned|char)\b", body, re.M)
    with pytest.raises(GebtError, match="identifier"):
        to_c(NESTED, WALL_FOLLOWING, "2bad-name")


# Declarations of the firmware API the app uses, as the Crazyflie firmware has them, to check that the
# template compiles cleanly (the firmware itself is not on this machine), and FIRMWARE_HOST below to run it.
FIRMWARE_STUBS = {
    "FreeRTOS.h": "#include <stdint.h>\ntypedef uint32_t TickType_t;\n#define M2T(X) ((TickType_t)(X))\n",
    "task.h": "void vTaskDelay(TickType_t t);\n",
    "app.h": "void appMain(void);\n",
    "commander.h": "#include <stdbool.h>\n#include <stdint.h>\n"
                   "typedef enum { modeDisable = 0, modeAbs, modeVelocity } stab_mode_t;\n"
                   "typedef struct { struct { stab_mode_t x, y, z, roll, pitch, yaw, quat; } mode;\n"
                   "  struct { float x, y, z; } position, velocity;\n"
                   "  struct { float roll, pitch, yaw; } attitudeRate;\n"
                   "  bool velocity_body; float thrust; } setpoint_t;\n"
                   "void commanderSetSetpoint(setpoint_t *sp, int priority);\nvoid commanderRelaxPriority(void);\n",
    "log.h": "#include <stdint.h>\ntypedef uint16_t logVarId_t;\n"
             "logVarId_t logGetVarId(const char *group, const char *name);\nuint32_t logGetUint(logVarId_t id);\n"
             "float logGetFloat(logVarId_t id);\n"
             "#define LOG_FLOAT 7\n#define LOG_GROUP_START(g) static const int log_##g##_start = 0;\n"
             "#define LOG_ADD(t, n, a) static const void *log_##n = (a);\n#define LOG_GROUP_STOP(g)\n",
    "param.h": "#include <stdint.h>\ntypedef uint16_t paramVarId_t;\n"
               "paramVarId_t paramGetVarId(const char *group, const char *name);\n"
               "unsigned int paramGetUint(paramVarId_t id);\n#define PARAM_UINT8 8\n"
               "#define PARAM_GROUP_START(g) static const int param_##g##_start = 0;\n"
               "#define PARAM_ADD(t, n, a) void *const host_param_##n = (a);\n#define PARAM_GROUP_STOP(g)\n",
    "debug.h": "#include <stdio.h>\n#define DEBUG_PRINT(...) printf(__VA_ARGS__)\n",
}


# The firmware as the app sees it, on the host: each vTaskDelay reads the world for the next tick from
# stdin ("fly multiranger flow front back left right up z": fly -1 leaves gebt.fly as it is; ranges in mm,
# the height estimate in m); every setpoint is printed ("tick setpoint mode.x mode.z mode.yaw vx yaw_deg
# z body", floats in %a), and so are the console messages.
FIRMWARE_HOST = r"""
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include "FreeRTOS.h"
#include "task.h"
#include "app.h"
#include "commander.h"
#include "log.h"
#include "param.h"

extern void *const host_param_fly;
static const char *rangeNames[] = {"front", "back", "left", "right", "up"};
static unsigned long ranges[5];
static unsigned int decks[2];
static float height;
static long tick = -1;

void vTaskDelay(TickType_t t)
{
    int fly;
    (void)t;
    if (scanf("%d %u %u %lu %lu %lu %lu %lu %f", &fly, &decks[0], &decks[1], &ranges[0], &ranges[1],
              &ranges[2], &ranges[3], &ranges[4], &height) != 9) {
        exit(0);
    }
    if (fly >= 0) {
        *(uint8_t *)host_param_fly = (uint8_t)fly;
    }
    tick++;
}

logVarId_t logGetVarId(const char *group, const char *name)
{
    logVarId_t i;
    for (i = 0; i < 5; i++) {
        if (!strcmp(group, "range") && !strcmp(name, rangeNames[i])) {
            return i;
        }
    }
    if (!strcmp(group, "stateEstimate") && !strcmp(name, "z")) {
        return 5;
    }
    printf("unknown log variable %s.%s\n", group, name);
    exit(3);
}

uint32_t logGetUint(logVarId_t id) { return id < 5 ? (uint32_t)ranges[id] : 0; }
float logGetFloat(logVarId_t id) { return id == 5 ? height : 0.0f; }

paramVarId_t paramGetVarId(const char *group, const char *name)
{
    if (!strcmp(group, "deck") && !strcmp(name, "bcMultiranger")) {
        return 0;
    }
    if (!strcmp(group, "deck") && !strcmp(name, "bcFlow2")) {
        return 1;
    }
    printf("unknown parameter %s.%s\n", group, name);
    exit(3);
}

unsigned int paramGetUint(paramVarId_t id) { return decks[id]; }

void commanderSetSetpoint(setpoint_t *sp, int priority)
{
    (void)priority;
    printf("%ld setpoint %d %d %d %a %a %a %d\n", tick, (int)sp->mode.x, (int)sp->mode.z, (int)sp->mode.yaw,
           sp->velocity.x, sp->attitudeRate.yaw, sp->position.z, (int)sp->velocity_body);
}

void commanderRelaxPriority(void) { printf("%ld relax\n", tick); }

int main(void)
{
    appMain();
    return 0;
}
"""


def build_app(tree, name, folder, firmware=None, config=None, host=""):
    """The app folder as gebt writes it and the firmware (stubs and host model) in folders of their own, on
    the include path after the app folder, as in the firmware's out-of-tree build (`firmware`: stubs to
    replace or add; `config`: headers in a folder apart from the stubs, as the firmware's config and port
    headers are apart from FreeRTOS.h; `host`: more host code); compiled and linked into one program."""
    files = crazyflie_app(tree, WALL_FOLLOWING, name)
    (folder / "app").mkdir()
    (folder / "firmware" / "config").mkdir(parents=True)
    for filename, text in files.items():
        (folder / "app" / filename).write_text(text)
    for filename, text in {**FIRMWARE_STUBS, **(firmware or {}), "host.c": FIRMWARE_HOST + host}.items():
        (folder / "firmware" / filename).write_text(text)
    for filename, text in (config or {}).items():
        (folder / "firmware" / "config" / filename).write_text(text)
    exe = folder / "app.exe"
    sources = sorted(str(folder / "app" / f) for f in files if f.endswith(".c"))
    # -Wno-unused: the stubs' LOG/PARAM registrations are dummies
    subprocess.run([CC, *CFLAGS, "-Wno-unused", "-I", str(folder / "app"), "-I", str(folder / "firmware"),
                    "-I", str(folder / "firmware" / "config"), "-o", str(exe), *sources,
                    str(folder / "firmware" / "host.c")], check=True, capture_output=True, text=True)
    return files, exe


def fly_app(exe, world):
    """Run the app over `world` (rows of fly, multiranger, flow, front, back, left, right, up mm, z m; row 0
    is the start-up delay): {tick: (mode.x, mode.z, mode.yaw, vx, yaw deg/s, z, body)}, relax ticks, messages."""
    stdin = "\n".join(" ".join(str(v) for v in row) for row in world) + "\n"
    out = subprocess.run([str(exe)], input=stdin, capture_output=True, text=True, check=True).stdout
    setpoints, relaxed, messages = {}, [], []
    for line in out.splitlines():
        parts = line.split()
        if len(parts) == 9 and parts[1] == "setpoint":
            setpoints[int(parts[0])] = (*map(int, parts[2:5]), *map(float.fromhex, parts[5:8]), int(parts[8]))
        elif len(parts) == 2 and parts[1] == "relax":
            relaxed.append(int(parts[0]))
        else:
            messages.append(line)
    return setpoints, relaxed, messages


def app_sensors(world):
    """What the app computes from the world rows, in float32 as it does: front, left, right in m (capped at
    4 m) and d_left = left(t) - left(t - 10 ticks), the oldest reading standing in until 10 exist."""
    def m(mm):
        v = np.float32(mm) / np.float32(1000.0)
        return np.float32(4.0) if v > np.float32(4.0) else v

    lefts, rows = [], []
    for row in world[1:]:
        front, left, right = m(row[3]), m(row[5]), m(row[6])
        oldest = lefts[-10] if len(lefts) >= 10 else (lefts[0] if lefts else left)
        lefts.append(left)
        rows.append([front, left, right, np.float32(left - oldest)])
    return np.array(rows, np.float32)


def world_rows(rng, n, tree, fly=-1, decks=(1, 1), z=0.4):
    """n ticks of ranges in mm: uniform, invalid (32767) or exactly on a threshold of the tree."""
    on = [round(node.threshold * 1000) for node, _ in walk(tree)
          if isinstance(node, Condition) and node.sensor < 3 and node.threshold > 0]
    rows = []
    for _ in range(n):
        mm = [int(rng.choice(on)) if rng.random() < 0.4 else (32767 if rng.random() < 0.05
              else int(rng.integers(0, 4500))) for _ in range(4)]
        up = 32767 if rng.random() < 0.05 else int(rng.integers(250, 4000))  # no hand above
        rows.append([fly, *decks, mm[0], mm[1], mm[2], mm[3], up, z])
    return rows


@pytest.mark.usefixtures("c_compiler")
def test_crazyflie_app_flies_the_tree_once_at_height(tmp_path):
    tree = load_tree("baseline")
    files, exe = build_app(tree, "baseline", tmp_path)
    assert set(files) == {"gebt_tree.h", "gebt_tree.c", "gebt_app.c", "Makefile", "Kbuild", "app-config"}
    assert "tools/make/oot.mk" in files["Makefile"] and "gebt_tree.o" in files["Kbuild"]
    rng = np.random.default_rng(3)
    idle, climb, below, flight = 5, 40, 15, 3000
    world = ([[0, 1, 1, 1000, 1000, 1000, 1000, 1000, 0.0]] * (1 + idle)  # start-up delay, then idle
             + [[1, 1, 1, 1000, 1000, 1000, 1000, 1000, 0.0]]  # gebt.fly = 1
             + [[-1, 1, 1, 1000, 1000, 1000, 1000, 1000, 0.25]] * (climb + below)  # climbed, but 0.15 m low
             + world_rows(rng, flight, tree, z=0.35)  # within 0.1 m of 0.4 m: the tree flies
             + [[0, 1, 1, 1000, 1000, 1000, 1000, 1000, 0.4]] * 45)  # gebt.fly = 0: land
    setpoints, relaxed, messages = fly_app(exe, world)
    assert not messages
    takeoff = idle + 1  # the tick gebt.fly became 1
    assert min(setpoints) == takeoff + 1
    for t in range(takeoff + 1, takeoff + climb + below + 2):  # climbing and holding: no tree command yet
        mode_x, mode_z, mode_yaw, vx, yaw, z, body = setpoints[t]
        assert (vx, yaw, body) == (0.0, 0.0, 1)
        assert z == pytest.approx(0.4 * min(t - takeoff, climb) / climb, abs=1e-6)
    start = takeoff + climb + below + 1  # the first tick at height: the tree flies from the next one
    # on tick t the app reads world row t, i.e. sensors[t - 1]; the tree flies until the row before landing
    sensors = app_sensors(world)
    expected, _ = reference(tree, sensors[start:start + flight - 1])
    for k, command in enumerate(expected):
        mode_x, mode_z, mode_yaw, vx, yaw, z, body = setpoints[start + 1 + k]
        assert (vx, yaw, z) == (float(np.float32(command.speed)),
                                float(np.float32(np.float32(command.yaw) * np.float32(57.29577951))),
                                float(np.float32(0.4))), f"flight tick {k}"
    assert len({setpoints[start + 1 + k][3:5] for k in range(flight - 1)}) >= 5  # several branches flew
    assert any(32767 in row[3:7] for row in world[start + 1:start + flight])  # invalid readings, read as 4 m
    landing = start + flight  # gebt.fly = 0 read on this tick
    assert [setpoints[t][5] for t in range(landing, landing + 3)] == pytest.approx([0.39, 0.38, 0.37], abs=1e-6)
    assert relaxed == [landing + 39] and setpoints[landing + 39][:3] == (0, 0, 0)  # motors off


@pytest.mark.usefixtures("c_compiler")
def test_crazyflie_app_needs_both_decks_and_the_flight_height(tmp_path):
    _, exe = build_app(load_tree("baseline"), "baseline", tmp_path)
    calm = [1000, 1000, 1000, 1000, 1000]
    # no Flow deck: it says so at start-up and never takes off
    setpoints, _, messages = fly_app(exe, [[0, 1, 0, *calm, 0.0]] + [[1, 1, 0, *calm, 0.4]] * 60)
    assert messages == ["no Flow deck v2 found: gebt will not fly"] and not setpoints
    setpoints, _, messages = fly_app(exe, [[0, 0, 1, *calm, 0.0]] + [[1, 0, 1, *calm, 0.4]] * 60)
    assert messages == ["no Multi-ranger deck found: gebt will not fly"] and not setpoints
    # the height estimate never gets within 0.1 m: it lands 5 s after the climb, the tree never flew
    setpoints, relaxed, messages = fly_app(exe, [[0, 1, 1, *calm, 0.0]] + [[1, 1, 1, *calm, 0.29]] * 200)
    assert messages == ["flight height not reached: landing"]
    assert all(vx == 0.0 and yaw == 0.0 for _, _, _, vx, yaw, _, _ in setpoints.values())
    assert relaxed == [1 + 140 + 40]
    # gebt.fly = 0 during the climb: it descends from where the climb got to
    setpoints, relaxed, _ = fly_app(exe, [[0, 1, 1, *calm, 0.0]] + [[1, 1, 1, *calm, 0.0]] * 10
                                    + [[0, 1, 1, *calm, 0.1]] * 20)
    assert setpoints[10][5] == pytest.approx(0.09, abs=1e-6) and setpoints[11][5] == pytest.approx(0.08, abs=1e-6)
    assert relaxed == [10 + 9]
    # the Flow deck lost in flight: it lands
    setpoints, relaxed, _ = fly_app(exe, [[0, 1, 1, *calm, 0.0]] + [[1, 1, 1, *calm, 0.4]] * 60
                                    + [[-1, 1, 0, *calm, 0.4]] * 45)
    assert relaxed == [61 + 39]


# Firmware, FreeRTOS and C library headers that a tree's file of the same name would stand in for (the
# out-of-tree build puts the app folder first on the include path), or whose include guard NAME_H a tree
# header NAME.h would take: the names issue 24 found breaking the real firmware's build.
FIRMWARE_HEADERS = ["FreeRTOSConfig", "portmacro", "console", "eprintf", "crtp", "imu_types", "lighthouse_types",
                    "list", "portable", "projdefs", "mpu_wrappers", "deprecated_definitions"]
LIBC_HEADERS = ["stdarg", "stddef", "stdint", "stdbool", "string", "math"]


@pytest.mark.usefixtures("c_compiler")
@pytest.mark.parametrize("name", FIRMWARE_HEADERS + LIBC_HEADERS + ["commander", "debug", "crazyflie_app", "app",
                                                                 "gebt_app", "task", "Commander"])
def test_any_tree_name_builds_as_an_app_whose_files_no_header_can_collide_with(name, tmp_path):
    """The app's C files are gebt_app.c and gebt_tree.c/.h whatever the tree is called (the name is in their
    comments), built here against firmware headers of every clashing name, each guarded by NAME_H and
    included from FreeRTOS.h as the real firmware's are."""
    config = {f"{h}.h": f"#ifndef {h.upper()}_H\n#define {h.upper()}_H\nextern int firmware_{h.lower()};\n#endif\n"
              for h in FIRMWARE_HEADERS}
    reads = "".join(f"#include \"{h}.h\"\n" for h in FIRMWARE_HEADERS) + (
        "static inline int firmware_headers_read(void) { return "
        + " + ".join(f"firmware_{h.lower()}" for h in FIRMWARE_HEADERS) + "; }\n")
    host = "".join(f"int firmware_{h.lower()} = 0;\n" for h in FIRMWARE_HEADERS)
    files, exe = build_app(load_tree("baseline"), name, tmp_path, firmware={"FreeRTOS.h": FIRMWARE_STUBS["FreeRTOS.h"] + reads},
                           config=config, host=host)
    assert {f for f in files if f.endswith((".c", ".h"))} == {"gebt_app.c", "gebt_tree.c", "gebt_tree.h"}
    quoted = {h for text in files.values() for h in re.findall(r'#include "(\w+)\.h"', text)}
    assert {h for h in quoted if h.startswith("gebt_")} == {"gebt_tree"}
    assert "#ifndef GEBT_TREE_H" in files["gebt_tree.h"] and f"tree ({name})" in files["gebt_tree.h"]
    assert f"behavior tree {name} (gebt_tree.c)" in files["gebt_app.c"]
    calm = [1000, 1000, 1000, 1000, 1000]
    setpoints, _, _ = fly_app(exe, [[0, 1, 1, *calm, 0.0]] + [[1, 1, 1, *calm, 0.4]] * 60)
    assert setpoints  # it took off: the app built from these files runs
    bt = tmp_path / f"{name}.bt"
    bt.write_text(format_tree(load_tree("baseline")))
    result = CliRunner().invoke(main, ["export", str(bt), "--to", "c", "-o", str(tmp_path / "cli")])
    assert result.exit_code == 0 and (tmp_path / "cli" / "gebt_tree.h").is_file(), result.output


def test_a_plain_c_export_may_not_shadow_the_header_it_includes():
    with pytest.raises(GebtError, match="C file name 'math'"):
        to_c(load_tree("baseline"), WALL_FOLLOWING, "math")


@pytest.mark.usefixtures("c_compiler")
def test_a_command_beyond_float_range_compiles_as_infinity_with_its_header(tmp_path):
    tree = Selector((Sequence((Condition(0, "<", 1e39), Action(0.1, 1e39))), Action(-1e39, 0.0)))
    header, source = to_c(tree, WALL_FOLLOWING, "tree")
    assert "held_yaw_rate = INFINITY;" in source and "held_speed = -INFINITY;" in source
    assert "#include <math.h>" in source
    exe = build_c(tree, tmp_path)
    stdin = "1.0 0.0 0.0 0.0\n"
    out = subprocess.run([str(exe)], input=stdin, capture_output=True, text=True, check=True).stdout.split()
    assert (np.float32(out[0]), float(out[1])) == (np.float32(0.1), math.inf)  # %.9g names a float32


def test_crazyflie_app_refuses_sensors_it_cannot_read():
    from gebt.sensors import EXPLORATION

    with pytest.raises(GebtError, match="rssi_direction"):
        crazyflie_app(Selector((Condition(5, ">", 0.0),)), EXPLORATION, "x")


# --- BehaviorTree.CPP XML ------------------------------------------------------------------------------

NAME = re.compile(r"^[A-Za-z][A-Za-z0-9_]*$")


@pytest.mark.parametrize("name", list(TREES))
def test_btcpp_xml_is_valid_declares_its_ids_and_round_trips(name, tmp_path):
    tree = TREES[name]
    text = to_btcpp(tree, WALL_FOLLOWING, tree_id="Tree_1")
    root = ET.fromstring(text)  # well-formed
    assert root.tag == "root" and root.get("BTCPP_format") == "4" and root.get("main_tree_to_execute") == "Tree_1"
    (bt,) = root.findall("BehaviorTree")
    assert bt.get("ID") == "Tree_1" and len(bt) == 1
    models = {m.get("ID"): {p.get("name") for p in m.findall("input_port")} for m in root.find("TreeNodesModel")}
    builtin = {"ReactiveSequence", "ReactiveFallback", "AlwaysSuccess", "AlwaysFailure"}
    for el in bt.iter():
        if el is bt:
            continue
        assert NAME.match(el.tag)
        if el.tag in models:  # leaves in the compact form: the model is the element name
            assert set(el.attrib) - {"name"} == models[el.tag]
        else:
            assert el.tag in builtin and set(el.attrib) <= {"name"}
        assert (len(el) > 0) == (el.tag in ("ReactiveSequence", "ReactiveFallback"))
        assert "e" not in "".join(el.attrib.get(k, "") for k in ("threshold", "speed", "yaw_rate"))
    for model, ports in models.items():
        assert NAME.match(model) and model != "Root"
        for port in ports:
            assert NAME.match(port) and port not in BTCPP_RESERVED
    assert from_btcpp(text) == tree
    # and through the CLI
    xml = tmp_path / "t.xml"
    xml.write_text(text)
    result = CliRunner().invoke(main, ["import", str(xml), "-o", str(tmp_path / "back.bt")])
    assert result.exit_code == 0, result.output
    assert load_tree(tmp_path / "back.bt") == tree


def test_btcpp_escapes_comparisons_and_keeps_numbers_exact():
    tree = Selector((Sequence((Condition(0, "<", 0.1 + 0.2), Condition(3, ">", -1e-7))), Action(1 / 3, -2 / 3)))
    text = to_btcpp(tree)
    assert 'comparison="&lt;"' in text and 'comparison="&gt;"' in text
    assert from_btcpp(text) == tree


def test_infinite_thresholds_are_refused_in_bt_and_xml():
    with pytest.raises(GebtError, match="finite"):
        parse_tree("selector\n    front < 1e400\n    action speed=0.1 yaw=0.0\n")
    xml = to_btcpp(parse_tree("selector\n    front < 0.5\n    action speed=0.1 yaw=0.0\n"))
    with pytest.raises(GebtError, match="finite"):
        from_btcpp(xml.replace('threshold="0.5"', 'threshold="inf"'))


def test_btcpp_import_accepts_equivalent_spellings():
    text = """<root BTCPP_format="4"><BehaviorTree ID="T"><Fallback name="top">
        <Sequence><CompareSensor sensor="left" comparison="&gt;" threshold=" 0.6 "/>
                  <SetCommand speed="0.2" yaw_rate="0.5"/></Sequence>
        <AlwaysSuccess/></Fallback></BehaviorTree></root>"""
    assert from_btcpp(text) == Selector((Sequence((Condition(1, ">", 0.6), Action(0.2, 0.5))), Sequence()))


XS_DECIMAL = re.compile(r"^[+-]?([0-9]+(\.[0-9]*)?|\.[0-9]+)$")


@given(st.floats(allow_nan=False, allow_infinity=False))
def test_numbers_are_exact_plain_decimals(x):
    text = decimal_number(x)
    assert XS_DECIMAL.match(text), text  # what the library's XSD (xs:decimal) accepts: no exponent
    assert float(text) == x


def test_btcpp_import_ignores_library_metadata_and_refuses_scripts():
    # the shape BehaviorTree.CPP's WriteTreeToXML(tree, add_metadata=true) writes (tests/test_btcpp_library.py
    # checks the real output)
    text = """<root BTCPP_format="4"><BehaviorTree ID="T" _fullpath="">
        <ReactiveFallback name="ReactiveFallback" _uid="1">
          <CompareSensor name="front" _uid="2" comparison="&lt;" sensor="front" threshold="0.00001"/>
          <SetCommand name="go" _uid="3" _description="x" speed="0.2" yaw_rate="-0.5"/>
        </ReactiveFallback></BehaviorTree><TreeNodesModel/></root>"""
    assert from_btcpp(text) == Selector((Condition(0, "<", 1e-05), Action(0.2, -0.5)))
    for script in ("_while", "_onSuccess", "_autoremap"):
        with pytest.raises(GebtError, match=f"attribute '{script}' has no gebt meaning"):
            from_btcpp(text.replace('_uid="3"', f'{script}="true"'))


def _deep(depth):
    tree = Sequence((Action(0.1, 0.0),))
    for _ in range(depth - 1):
        tree = Selector((tree,))
    return tree


def test_btcpp_export_refuses_what_the_library_does_not_load(tmp_path):
    to_btcpp(_deep(MAX_EXPORT_DEPTH))
    deep = tmp_path / "deep.bt"
    deep.write_text(format_tree(_deep(MAX_EXPORT_DEPTH + 1)))
    out = tmp_path / "deep.xml"
    result = CliRunner().invoke(main, ["export", str(deep), "--to", "btcpp", "-o", str(out)])
    assert result.exit_code == 2 and not out.exists()
    assert result.output.strip().splitlines() == [
        f"error: the tree is nested {MAX_EXPORT_DEPTH + 1} levels deep; BehaviorTree.CPP loads trees nested at "
        f"most {MAX_EXPORT_DEPTH} levels (it refuses XML deeper than 256 levels below <BehaviorTree>)"]
    for name in ("ReactiveSequence", "Parallel", "CompareSensor"):
        with pytest.raises(GebtError, match=f"tree ID '{name}' is the name of a BehaviorTree.CPP node"):
            to_btcpp(THESIS_LIKE, tree_id=name)


def _doc(body, root_attrs='BTCPP_format="4"'):
    return f'<?xml version="1.0"?>\n<root {root_attrs}>\n<BehaviorTree ID="T">\n{body}\n</BehaviorTree>\n</root>\n'


LEAF = '<Action ID="SetCommand" speed="0.1" yaw_rate="0.0"/>'
REFUSED = [
    ("<root BTCPP_format='4'><BehaviorTree>", "not well-formed"),
    (_doc(f"<ReactiveSequence>{LEAF}</ReactiveSequence>", 'BTCPP_format="3"'), r"<root>: BTCPP_format must be"),
    ('<tree BTCPP_format="4"/>', r"<tree>: the document element must be <root>"),
    (_doc(f"<Parallel>{LEAF}</Parallel>"), r":4: <Parallel>: node type 'Parallel' has no gebt equivalent"),
    (_doc(f"<ReactiveSequence><Inverter>{LEAF}</Inverter></ReactiveSequence>"), r"<Inverter>: node type"),
    (_doc('<ReactiveSequence><SubTree ID="X"/></ReactiveSequence>'), r"<SubTree>: SubTree nodes have no"),
    (_doc(f"<ReactiveSequence><Condition ID='IsBatteryOk'/>{LEAF}</ReactiveSequence>"),
     r"<Condition>: model 'IsBatteryOk' has no gebt equivalent"),
    (_doc("<ReactiveSequence><Condition ID='CompareSensor' sensor='up' comparison='&lt;' threshold='1'/>"
          "</ReactiveSequence>"), r"<Condition>: unknown sensor 'up'"),
    (_doc("<ReactiveSequence><Condition ID='CompareSensor' sensor='front' comparison='&lt;=' threshold='1'/>"
          "</ReactiveSequence>"), r"<Condition>: comparison must be '<' or '>'"),
    (_doc("<ReactiveSequence><Condition ID='CompareSensor' sensor='front' comparison='&lt;' threshold='near'/>"
          "</ReactiveSequence>"), r"<Condition>: port 'threshold' must be a number"),
    (_doc("<ReactiveSequence><Condition ID='CompareSensor' sensor='front' comparison='&lt;' threshold='nan'/>"
          "</ReactiveSequence>"), r"<Condition>: port 'threshold' must be a finite number"),
    (_doc("<ReactiveSequence><Action ID='SetCommand' speed='inf' yaw_rate='0'/></ReactiveSequence>"),
     r"<Action>: port 'speed' must be a finite number"),
    (_doc("<ReactiveSequence><Condition ID='CompareSensor' sensor='front' comparison='&lt;' threshold='{t}'/>"
          "</ReactiveSequence>"), r"<Condition>: port 'threshold' refers to the blackboard"),
    (_doc("<ReactiveSequence><Action ID='SetCommand' speed='0.1'/></ReactiveSequence>"),
     r"<Action>: the port 'yaw_rate' is missing"),
    (_doc("<ReactiveSequence><Action ID='SetCommand' speed='0.1' yaw_rate='0' _skipIf='x'/></ReactiveSequence>"),
     r"<Action>: attribute '_skipIf' has no gebt meaning"),
    (_doc(f"<ReactiveSequence><Action ID='SetCommand' speed='0.1' yaw_rate='0'>{LEAF}</Action>"
          "</ReactiveSequence>"), r"<Action>: a leaf node cannot have children"),
    (_doc("<ReactiveSequence></ReactiveSequence>"), r"<ReactiveSequence>: a control node needs at least one child"),
    (_doc(LEAF), r"<SetCommand>|<Action>: the root of a gebt tree must be a sequence or selector"),
    (_doc(f"<ReactiveSequence>{LEAF}</ReactiveSequence><AlwaysSuccess/>"),
     r"<BehaviorTree>: a <BehaviorTree> must hold exactly one root node, not 2"),
    ('<root BTCPP_format="4"><BehaviorTree ID="A"><AlwaysSuccess/></BehaviorTree>'
     '<BehaviorTree ID="B"><AlwaysSuccess/></BehaviorTree></root>', r"<root>: 2 <BehaviorTree> elements"),
    ('<root BTCPP_format="4" main_tree_to_execute="C"><BehaviorTree ID="A"><AlwaysSuccess/></BehaviorTree></root>',
     r"<root>: main_tree_to_execute names 'C'"),
    ('<root BTCPP_format="4"><include path="other.xml"/></root>', r"<include>: only <BehaviorTree>"),
    ('<!DOCTYPE root [<!ENTITY a "x">]><root BTCPP_format="4"/>', r"DOCTYPE is not allowed"),
]


@pytest.mark.parametrize("text, reason", REFUSED)
def test_btcpp_import_refuses_what_it_cannot_map(text, reason):
    with pytest.raises(GebtError, match=reason) as info:
        from_btcpp(text, source="in.xml")
    assert str(info.value).startswith("in.xml:")


def test_cli_import_refusal_is_one_error_line(tmp_path):
    bad = tmp_path / "bad.xml"
    bad.write_text(_doc(f"<Parallel>{LEAF}</Parallel>"))
    result = CliRunner().invoke(main, ["import", str(bad), "-o", str(tmp_path / "out.bt")])
    assert result.exit_code == 2
    assert result.output.strip().splitlines() == [
        f"error: {bad}:4: <Parallel>: node type 'Parallel' has no gebt equivalent (gebt maps ReactiveSequence, "
        "ReactiveFallback, Sequence, Fallback, AlwaysSuccess, AlwaysFailure, CompareSensor and SetCommand)"]
    assert not (tmp_path / "out.bt").exists()


# --- py_trees --------------------------------------------------------------------------------------------

PYTREES_TREES = ["baseline", "nested", "random0"]


def test_pytrees_module_runs_as_a_script(tmp_path):
    module = tmp_path / "baseline_tree.py"
    module.write_text(to_pytrees(TREES["baseline"], WALL_FOLLOWING, name="baseline_tree"))
    out = subprocess.run([sys.executable, str(module), "front=0.3", "left=0.5", "right=1.0", "d_left=0.0"],
                         capture_output=True, text=True, check=True).stdout
    want = tick(TREES["baseline"], [0.3, 0.5, 1.0, 0.0])
    assert out == f"speed={want.speed!r} yaw_rate={want.yaw!r}\n"
    bad = subprocess.run([sys.executable, str(module), "front=0.3"], capture_output=True, text=True)
    assert bad.returncode == 2 and "missing left, right, d_left" in bad.stderr


@pytest.mark.parametrize("name", PYTREES_TREES + ["extended0", "homer"])
def test_pytrees_module_agrees_with_our_tick_over_a_sequence(name, tmp_path):
    tree, sensors = (TREES[name], WALL_FOLLOWING) if name in TREES else (EXTENDED_TREES[name], EXTENDED)
    module = tmp_path / "tree_module.py"
    module.write_text(to_pytrees(tree, sensors, name=name))
    ticks = sensor_ticks(tree, 1500, seed=3, sensors=sensors)
    stdin = "\n".join(" ".join(f"{s}={float(v)!r}" for s, v in zip(sensors.names, row))
                      for row in ticks.tolist()) + "\n"
    out = subprocess.run([sys.executable, str(module), "-"], input=stdin, capture_output=True, text=True,
                         check=True).stdout.splitlines()
    expected, _ = reference(tree, ticks)
    assert out == [f"speed={c.speed!r} yaw_rate={c.yaw!r}" for c in expected]


# --- DOT -------------------------------------------------------------------------------------------------

def test_dot_is_left_to_right_with_one_edge_per_child():
    text = to_dot(NESTED, WALL_FOLLOWING, name="nested")
    assert text.startswith("digraph nested {") and "rankdir=LR;" in text and text.rstrip().endswith("}")
    nodes = re.findall(r"^    (n\d+) \[label=\"([^\"]*)\"", text, re.M)
    edges = re.findall(r"^    (n\d+) -> (n\d+);", text, re.M)
    assert len(nodes) == size(NESTED) and len(edges) == size(NESTED) - 1
    labels = dict(nodes)
    assert labels["n0"] == "\u2192" and labels["n1"] == "?" and labels["n3"] == "front < 0.35"
    assert ("n2", "n3") in edges and ("n0", "n1") in edges
    # children appear in order after their parent, and every edge starts at a composite
    assert all(int(a[1:]) < int(b[1:]) for a, b in edges)
    assert {a for a, _ in edges} <= {n for n, label in nodes if label in ("\u2192", "?")}


# --- transform -------------------------------------------------------------------------------------------

def _pairs(a, b):
    pa, pb = list(walk(a)), list(walk(b))
    assert [(type(n), d) for n, d in pa] == [(type(n), d) for n, d in pb]  # structure unchanged
    return [(x, y) for (x, _), (y, _) in zip(pa, pb)]


@pytest.mark.parametrize("name", ["baseline", "nested", "random0", "random1"])
def test_transform_does_exactly_what_its_options_say(name):
    tree = TREES[name]
    assert transform(tree) == tree
    out = transform(tree, threshold_offset=0.15, min_threshold=0.4, yaw_scale=1.5, speed_scale=0.5,
                    corner_yaw_scale=2.0)
    corner = set()  # ids of actions after a "change sensor rose" condition in their sequence
    for node, _ in walk(tree):
        if isinstance(node, Sequence):
            rose = False
            for child in node.children:
                if isinstance(child, Action) and rose:
                    corner.add(id(child))
                rose |= (isinstance(child, Condition) and WALL_FOLLOWING[child.sensor].signed
                         and child.op == ">" and child.threshold >= 0)
    for before, after in _pairs(tree, out):
        if isinstance(before, Condition):
            sensor = WALL_FOLLOWING[before.sensor]
            assert after.sensor == before.sensor and after.op == before.op
            if sensor.signed:
                assert after.threshold == before.threshold
            else:
                want = min(max(round(max(before.threshold + 0.15, 0.4), 12), sensor.lo), sensor.hi)
                assert after.threshold == want
        elif isinstance(before, Action):
            assert after.speed == min(max(round(before.speed * 0.5, 12), SPEED_RANGE[0]), SPEED_RANGE[1])
            k = 1.5 * (2.0 if id(before) in corner else 1.0)
            assert after.yaw == min(max(round(before.yaw * k, 12), YAW_RANGE[0]), YAW_RANGE[1])


def test_transform_on_a_baseline_like_tree_as_the_thesis_did():
    base = THESIS_LIKE
    out = transform(base, threshold_offset=0.1, corner_yaw_scale=2.0)
    text = format_tree(out)
    assert "front < 0.2" in text and "front > 0.7" in text and "left > 0.7" in text
    assert "d_left > 0.3" in text and "d_left < -0.02" in text  # change sensors keep their thresholds
    # only the outer-corner action (after d_left > 0.3) turns faster: 1.25 * 2 clipped to the yaw range 2.0
    changed = [(b, a) for b, a in _pairs(base, out) if isinstance(b, Action) and b != a]
    assert changed == [(Action(0.2, 1.25), Action(0.2, 2.0))]
    # min threshold raises only the low distance thresholds
    raised = transform(base, min_threshold=0.25)
    lows = [(b.threshold, a.threshold) for b, a in _pairs(base, raised) if isinstance(b, Condition) and b != a]
    assert lows == [(0.1, 0.25), (0.2, 0.25), (0.2, 0.25)]
    # clipping to the sensor range
    assert {a.threshold for b, a in _pairs(base, transform(base, threshold_offset=5.0))
            if isinstance(b, Condition) and not WALL_FOLLOWING[b.sensor].signed} == {2.55}


@pytest.mark.parametrize("kwargs, message", [
    ({"speed_scale": -1.0}, "speed scale must not be negative"),
    ({"yaw_scale": -0.5}, "yaw scale must not be negative"),
    ({"corner_yaw_scale": -2.0}, "corner yaw scale must not be negative"),
    ({"threshold_offset": math.nan}, "threshold offset must be a finite number"),
    ({"min_threshold": math.inf}, "min threshold must be a finite number"),
])
def test_transform_refuses_impossible_options(kwargs, message):
    with pytest.raises(GebtError, match=message):
        transform(TREES["baseline"], **kwargs)


# --- CLI -------------------------------------------------------------------------------------------------

def test_cli_export_formats_and_errors(tmp_path):
    run = CliRunner().invoke
    for fmt, check in (("btcpp", "<root BTCPP_format"), ("pytrees", "import py_trees"), ("dot", "rankdir=LR")):
        result = run(main, ["export", "baseline", "--to", fmt, "-o", str(tmp_path / f"b.{fmt}")])
        assert result.exit_code == 0, result.output
        assert check in (tmp_path / f"b.{fmt}").read_text()
    assert 'main_tree_to_execute="baseline"' in (tmp_path / "b.btcpp").read_text()
    result = run(main, ["export", "baseline", "--to", "c", "-o", str(tmp_path / "app")])
    assert result.exit_code == 0, result.output
    assert sorted(p.name for p in (tmp_path / "app").iterdir()) == [
        "Kbuild", "Makefile", "app-config", "gebt_app.c", "gebt_tree.c", "gebt_tree.h"]
    result = run(main, ["export", "baseline", "--to", "c", "-o", str(tmp_path / "src" / "wall_bt.c")])
    assert result.exit_code == 0, result.output
    assert sorted(p.name for p in (tmp_path / "src").iterdir()) == ["wall_bt.c", "wall_bt.h"]
    for args, message in (
        (["export", "baseline", "--to", "json"], "'--to': 'json' is not one of 'btcpp', 'pytrees', 'dot', 'c'"),
        (["export", "baseline", "--to", "c"], "error: the C export writes several files"),
        (["export", "baseline", "--to", "c", "-o", str(tmp_path / "my-tree.c")], "must be an identifier"),
        (["export", "nowhere.bt", "--to", "dot"], "error: nowhere.bt: no such tree file"),
        (["transform", "baseline", "--yaw-scale", "-1", "-o", str(tmp_path / "t.bt")], "yaw scale must not"),
        (["import", str(tmp_path / "missing.xml")], "missing.xml: no such BehaviorTree.CPP XML file"),
    ):
        result = run(main, args)
        assert result.exit_code == 2 and message in result.output, (args, result.output)
        assert "Traceback" not in result.output
    assert not (tmp_path / "t.bt").exists() and not (tmp_path / "my-tree.c").exists()


def test_export_targets_are_the_export_registrys():
    from gebt.export import FORMATS

    assert f"--to [{'|'.join(FORMATS)}]" in CliRunner().invoke(main, ["export", "--help"]).output


def test_cli_transform_writes_a_tree_that_loads(tmp_path):
    out = tmp_path / "real.bt"
    result = CliRunner().invoke(main, ["transform", "baseline", "--threshold-offset", "0.1", "--corner-yaw-scale",
                                       "2", "--speed-scale", "0.8", "-o", str(out)])
    assert result.exit_code == 0, result.output
    assert load_tree(out) == transform(load_tree("baseline"), threshold_offset=0.1, corner_yaw_scale=2.0,
                                       speed_scale=0.8)


def test_pytrees_module_builds_a_real_py_trees_tree(tmp_path, monkeypatch):
    import importlib

    import py_trees

    tree = TREES["nested"]
    (tmp_path / "nested_tree.py").write_text(to_pytrees(tree, WALL_FOLLOWING, name="nested_tree"))
    monkeypatch.syspath_prepend(str(tmp_path))
    module = importlib.import_module("nested_tree")
    root = module.create_root()
    nodes = list(root.iterate())
    assert isinstance(root, py_trees.composites.Composite) and len(nodes) == size(tree)
    composites = [n for n in nodes if isinstance(n, py_trees.composites.Composite)]
    assert composites and all(not n.memory for n in composites)  # memoryless, as gebt ticks


@pytest.mark.usefixtures("c_compiler", "binutils")
@pytest.mark.parametrize("name", ["baseline", "nested"])
def test_c_object_holds_only_the_tick_and_the_held_command(name, tmp_path):
    """Checked on the compiled object, not the source text: its only data are the two held floats, its only
    functions bt_tick and bt_reset, and they call nothing (no heap, no recursion, no library)."""
    header, source = to_c(TREES[name], WALL_FOLLOWING, "tree")
    (tmp_path / "tree.h").write_text(header)
    (tmp_path / "tree.c").write_text(source)
    obj = tmp_path / "tree.o"
    subprocess.run([CC, *CFLAGS, "-O0", "-c", str(tmp_path / "tree.c"), "-o", str(obj)], check=True)
    symbols = subprocess.run(["nm", "--defined-only", str(obj)], capture_output=True, text=True,
                             check=True).stdout.split()
    names = {symbols[i + 2]: symbols[i + 1] for i in range(0, len(symbols), 3)}
    assert set(names) == {"bt_tick", "bt_reset", "held_speed", "held_yaw_rate"}
    assert names["held_speed"] in "bBdD" and names["bt_tick"] == "T"
    assembly = subprocess.run(["objdump", "-d", str(obj)], capture_output=True, text=True, check=True).stdout
    assert "call" not in assembly
    undefined = subprocess.run(["nm", "--undefined-only", str(obj)], capture_output=True, text=True,
                               check=True).stdout.split()
    assert undefined == []
