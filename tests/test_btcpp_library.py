"""The BehaviorTree.CPP export against the real library (BehaviorTree.CPP 4.10.0, built once by
tools/build_btcpp.sh into a cache outside the repository): it loads the export, ticks it exactly as gebt
does over long sensor streams with values on the thresholds, accepts its numbers in its own XSD, writes the
same TreeNodesModel, refuses what the exporter refuses, and writes files (`WriteTreeToXML`) that import back.

The C++ side is tests/btcpp/harness.cpp. The library's source is in third_party/; without cmake and g++ (outside
CI only) the tests skip, saying what to install; in CI (CI=true) a library that cannot be built fails them.
"""

from __future__ import annotations

import hashlib
import os
import subprocess
from pathlib import Path

import numpy as np
import pytest
from lxml import etree

from gebt import Action, GebtError, Selector, Sequence, load_tree
from gebt.evolution import evolve
from gebt.export import from_btcpp, to_btcpp
from gebt.export.btcpp import LIBRARY_BUILTIN_NODES, MAX_EXPORT_DEPTH
from gebt.sensors import EXTENDED, WALL_FOLLOWING
from gebt.trees import Condition, format_tree, size, walk
from helpers import largest_random_trees, require
from test_export import EXTENDED_TREES, NESTED, THESIS_LIKE, reference, value_range

ROOT = Path(__file__).resolve().parents[1]
BUILD_SCRIPT = ROOT / "tools" / "build_btcpp.sh"
HARNESS = ROOT / "tests" / "btcpp" / "harness.cpp"
N_TICKS = 10_000


@pytest.fixture(scope="session")
def btcpp_prefix() -> Path:
    """The library's install prefix, built from third_party/ by the same script .ci/run calls (a no-op once
    built). Its build tools are no pip package: without them the tests skip, saying what to install (under
    CI=true, which installs them, they fail)."""
    for tool in ("cmake", "make", "g++"):
        require(tool, install=f"install {tool} (apt-get install cmake make g++) to build BehaviorTree.CPP "
                              "for the tests that load gebt's XML in the real library")
    proc = subprocess.run(["bash", str(BUILD_SCRIPT), "--no-install"], capture_output=True, text=True)
    if proc.returncode != 0:
        pytest.fail(f"{BUILD_SCRIPT.name} could not build BehaviorTree.CPP: {proc.stderr.strip()[-3000:]}")
    return Path(proc.stdout.strip().splitlines()[-1])


@pytest.fixture(scope="session")
def harness(btcpp_prefix) -> Path:
    """The compiled harness, cached beside the library (keyed by its source, so an edit recompiles)."""
    source = HARNESS.read_bytes()
    exe = btcpp_prefix / "gebt-harness" / hashlib.sha256(source).hexdigest()[:16] / "harness"
    if not exe.exists():
        cxx = require("g++", "c++", install="install g++ (apt-get install g++) to build tests/btcpp/harness.cpp")
        exe.parent.mkdir(parents=True, exist_ok=True)
        tmp = exe.with_name(f"harness.{os.getpid()}.tmp")
        lib = btcpp_prefix / "lib"
        proc = subprocess.run([cxx, "-std=c++17", "-O1", "-o", str(tmp), str(HARNESS),
                               f"-I{btcpp_prefix / 'include'}", f"-L{lib}", "-lbehaviortree_cpp",
                               f"-Wl,-rpath,{lib}", "-pthread"], capture_output=True, text=True)
        if proc.returncode != 0:
            pytest.fail(f"tests/btcpp/harness.cpp does not compile: {proc.stderr[-3000:]}")
        os.replace(tmp, exe)  # atomic: a concurrent run never sees half a binary
    return exe


def call(harness, *args, stdin=None, check=True):
    proc = subprocess.run([str(harness), *map(str, args)], input=stdin, capture_output=True, text=True)
    if check:
        assert proc.returncode == 0, f"harness {args[0]}: {proc.stderr}"
    return proc


def evolved_trees():
    """Trees a real (short) evolution produced: each generation's best and the hall of fame, from the
    baseline and from random genotypes."""
    found = []
    for init in ("baseline", "random"):
        run = evolve(population=30, generations=8, duration=30.0, init=init, seed=11)
        for tree in [*run.generation_best, *(t for t, _ in run.hall_of_fame)]:
            if tree not in found:
                found.append(tree)
    return found


def chain(depth):
    """A tree whose action sits `depth` levels below the root."""
    tree = Sequence((Condition(0, ">", 0.5), Action(0.25, -0.5)))
    for _ in range(depth - 1):
        tree = Selector((tree,))
    return tree


@pytest.fixture(scope="module")
def trees():
    out = {"baseline": load_tree("baseline"), "thesis_like": THESIS_LIKE, "nested": NESTED,
           "deepest": chain(MAX_EXPORT_DEPTH)}
    out.update({f"random{i}": t for i, t in enumerate(largest_random_trees(16, 5, pool=300))})
    out.update({f"evolved{i}": t for i, t in enumerate(evolved_trees())})
    return out


def sensor_stream(tree, n, seed, sensors=WALL_FOLLOWING):
    """n sensor vectors (doubles): uniform over a bit beyond each sensor's range, and half the values exactly
    on a threshold of the tree or the next double either side of it."""
    rng = np.random.default_rng(seed)
    near = {i: [] for i in range(len(sensors))}
    for node, _ in walk(tree):
        if isinstance(node, Condition):
            t = node.threshold
            near[node.sensor] += [t, np.nextafter(t, np.inf), np.nextafter(t, -np.inf)]
    out = np.empty((n, len(sensors)))
    for i, sensor in enumerate(sensors.sensors):
        lo, hi = (0.0, 4.2) if not sensor.signed and sensor.hi == 2.55 else value_range(sensor)
        out[:, i] = rng.uniform(lo, hi, n)
        if near[i]:
            pick = rng.random(n) < 0.5
            out[pick, i] = np.array(near[i])[rng.integers(0, len(near[i]), pick.sum())]
    return out


def library_commands(harness, xml_path, ticks, sensors=WALL_FOLLOWING):
    stdin = " ".join(sensors.names) + "\n" + "\n".join(
        " ".join(repr(v) for v in row) for row in ticks.tolist()) + "\n"
    out = call(harness, "run", xml_path, stdin=stdin).stdout
    return [tuple(float(x) for x in line.split()) for line in out.splitlines()]


def test_library_ticks_every_export_exactly_as_gebt(harness, trees, tmp_path):
    assert sum(name.startswith("evolved") for name in trees) >= 5
    total = 0
    for name, tree in trees.items():
        xml = tmp_path / f"{name}.xml"
        xml.write_text(to_btcpp(tree, WALL_FOLLOWING, tree_id="GebtTree"))
        ticks = sensor_stream(tree, N_TICKS, seed=size(tree))
        got = library_commands(harness, xml, ticks)
        expected, held = reference(tree, ticks)
        want = [(c.speed, c.yaw) for c in expected]
        assert len(got) == N_TICKS, name
        bad = [i for i in range(N_TICKS) if got[i] != want[i]]
        assert not bad, f"{name}, tick {bad[0]}: BehaviorTree.CPP {got[bad[0]]}, gebt {want[bad[0]]}"
        if name in ("baseline", "thesis_like", "nested"):
            assert len(set(want)) >= 3  # the stream drives the tree through several branches
        if name in ("thesis_like", "nested"):
            assert 0 < held < N_TICKS  # and through ticks that hold the previous command
        total += N_TICKS
    print(f"BehaviorTree.CPP 4.10.0 agreed with gebt on {total} ticks over {len(trees)} trees")


def test_library_ticks_extended_set_exports_exactly_as_gebt(harness, tmp_path):
    """Trees over the navigation task's extended set: the export's ports name its nine sensors, and the
    library ticks them as gebt does."""
    for name, tree in EXTENDED_TREES.items():
        xml = tmp_path / f"{name}.xml"
        xml.write_text(to_btcpp(tree, EXTENDED, tree_id="GebtTree"))
        assert "rssi_level, returning" in xml.read_text()
        ticks = sensor_stream(tree, N_TICKS, seed=size(tree), sensors=EXTENDED)
        got = library_commands(harness, xml, ticks, EXTENDED)
        want = [(c.speed, c.yaw) for c in reference(tree, ticks)[0]]
        bad = [i for i in range(N_TICKS) if got[i] != want[i]]
        assert len(got) == N_TICKS and not bad, f"{name}, tick {bad[0]}: {got[bad[0]]} vs {want[bad[0]]}"
        assert from_btcpp(xml.read_text(), EXTENDED) == tree


def test_library_writes_files_that_import_back(harness, trees, tmp_path):
    for name, tree in trees.items():
        xml = tmp_path / f"{name}.xml"
        xml.write_text(to_btcpp(tree, WALL_FOLLOWING, tree_id="GebtTree"))
        for metadata in (0, 1):
            written = call(harness, "write", xml, metadata).stdout
            assert ("_uid=" in written and "_fullpath=" in written) == bool(metadata)
            back = from_btcpp(written, WALL_FOLLOWING, source=f"{name}-{metadata}.xml")
            # compared as .bt text (exact numbers): == on nodes recurses too deep for the deepest tree
            assert format_tree(back) == format_tree(tree), (name, metadata)


def test_export_validates_against_the_library_xsd(harness, trees):
    schema = etree.XMLSchema(etree.fromstring(call(harness, "xsd").stdout.encode()))
    parser = etree.XMLParser(huge_tree=True)  # libxml2 stops at 256 levels unless told otherwise
    tiny = Selector((Sequence((Condition(3, "<", -1e-05), Action(1e-07, 2.5e-16))), Action(0.1, 1e20)))
    for name, tree in {**trees, "tiny": tiny}.items():
        doc = etree.fromstring(to_btcpp(tree, WALL_FOLLOWING, tree_id="GebtTree").encode(), parser)
        assert schema.validate(doc), f"{name}: {schema.error_log.last_error}"
    text = to_btcpp(tiny, WALL_FOLLOWING)
    assert 'threshold="-0.00001"' in text and "e-" not in text.split("<TreeNodesModel>")[0]
    # the schema does check numbers: the exponent form gebt used to write is refused
    assert not schema.validate(etree.fromstring(text.replace('"-0.00001"', '"-1e-05"').encode()))


def test_tree_nodes_model_is_the_one_the_library_writes(harness):
    def models(text):
        root = etree.fromstring(text.encode())
        return {(m.tag, m.get("ID")): sorted((p.tag, p.get("name"), p.get("type")) for p in m)
                for m in root.find("TreeNodesModel")}

    ours = models(to_btcpp(load_tree("baseline")))
    assert ours == models(call(harness, "models").stdout)
    assert set(ours) == {("Condition", "CompareSensor"), ("Action", "SetCommand")}


def test_builtin_node_names_are_the_library_ones_and_refused_as_tree_ids(harness, tmp_path):
    builtins = set(call(harness, "builtins").stdout.split())
    assert builtins == LIBRARY_BUILTIN_NODES
    tree = load_tree("baseline")
    xml = tmp_path / "t.xml"
    xml.write_text(to_btcpp(tree, tree_id="Tree").replace('"Tree"', '"Sequence"'))
    refused = call(harness, "run", xml, check=False)
    assert refused.returncode == 1 and "registered Node" in refused.stderr
    with pytest.raises(GebtError, match="tree ID 'Sequence' is the name of a BehaviorTree.CPP node"):
        to_btcpp(tree, tree_id="Sequence")


def test_nesting_limit_is_the_library_one(harness, tmp_path):
    deepest = to_btcpp(chain(MAX_EXPORT_DEPTH), tree_id="Deep")
    xml = tmp_path / "deepest.xml"
    xml.write_text(deepest)
    assert call(harness, "run", xml, stdin="front\n0.75\n").stdout.split() == ["0.25", "-0.5"]
    # one level more, written by hand since the exporter refuses it: the library refuses it too
    body = deepest.split("\n")
    opened = body.index('  <BehaviorTree ID="Deep">')
    closed = body.index("  </BehaviorTree>")
    xml.write_text("\n".join([*body[:opened + 1], "<ReactiveFallback>", *body[opened + 1:closed],
                              "</ReactiveFallback>", *body[closed:]]))
    refused = call(harness, "run", xml, check=False)
    assert refused.returncode == 1 and "Maximum XML nesting depth exceeded" in refused.stderr
    with pytest.raises(GebtError, match=f"nested {MAX_EXPORT_DEPTH + 1} levels deep; BehaviorTree.CPP loads"):
        to_btcpp(chain(MAX_EXPORT_DEPTH + 1))
