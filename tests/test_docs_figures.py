"""The figures the README and docs quote are the code's: every marked span shows docs/figures.json's value,
and the cheap figure groups, recomputed here (a few seconds of flying), still give those values. When this
fails after a deliberate change, run `python tools/docs_figures.py` (add `--evolved` for the run figures)."""

import importlib.util
import json
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]


@pytest.fixture(scope="module")
def tool():
    spec = importlib.util.spec_from_file_location("docs_figures", ROOT / "tools" / "docs_figures.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


@pytest.fixture(scope="module")
def stored():
    return json.loads((ROOT / "docs" / "figures.json").read_text())


def test_every_marked_span_shows_its_figure(tool, stored):
    seen = set()
    for doc in tool.documents():
        for name, shown in tool.spans(doc.read_text()):
            assert name in stored, f"{doc.name}: unknown figure {name}"
            assert shown == stored[name], f"{doc.name}: {name} shows {shown!r}, figures.json has {stored[name]!r}"
            seen.add(name)
    # the figures the issue found stale are among them
    assert {"baseline.collisions", "sgba.table", "export.first_condition", "baseline.thesis_ratio"} <= seen


@pytest.mark.parametrize("group", ["baseline", "sgba", "export", "navigation"])
def test_the_cheap_figures_have_not_drifted(tool, stored, group):
    fresh = tool.GROUPS[group]()
    drifted = {k: (stored.get(k), v) for k, v in fresh.items() if stored.get(k) != v}
    assert not drifted, f"run python tools/docs_figures.py: {drifted}"


def test_rewrite_replaces_only_the_marked_values(tool):
    text = "mean <!-- fig:a -->1.0<!-- /fig --> and\n<!-- fig:b -->\nold\nlines\n<!-- /fig --> end"
    new = tool.rewrite(text, {"a": "2.5", "b": "\nnew\n"})
    assert new == "mean <!-- fig:a -->2.5<!-- /fig --> and\n<!-- fig:b -->\nnew\n<!-- /fig --> end"
    with pytest.raises(KeyError, match="unknown figure 'c'"):
        tool.rewrite("<!-- fig:c -->x<!-- /fig -->", {})
