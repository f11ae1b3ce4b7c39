"""The foundation commands: `gebt decode`, `gebt encode`, `gebt show` (click's CliRunner, in process)."""

from __future__ import annotations

import numpy as np
import pytest

from gebt import trees as T
from gebt.mapping import Mapper, format_genotype, read_genotype
from helpers import run

BASELINE_BT = T.format_tree(T.load_tree("baseline"))


def assert_refused(result, *fragments):
    """Exit 2, one `error:` line on stderr naming the problem, no traceback."""
    assert result.exit_code == 2, (result.exit_code, result.output)
    lines = result.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("error: "), result.stderr
    for fragment in fragments:
        assert fragment in lines[0], lines[0]
    assert "Traceback" not in result.output
    assert not isinstance(result.exception, Exception) or isinstance(result.exception, SystemExit)


def tree_of(output: str):
    return T.parse_tree(output)


# --- decode ---------------------------------------------------------------------------------------------

def test_decode_prints_the_tree_and_its_mapping_facts(tmp_path):
    genotype = Mapper().encode(T.load_tree("baseline"), seed=5)
    path = tmp_path / "g.txt"
    path.write_text(format_genotype(genotype))
    result = run("decode", path)
    assert result.exit_code == 0, result.output
    assert result.stdout.startswith("# codons used ")
    assert "completion forced: no" in result.stdout.splitlines()[0]
    assert tree_of(result.stdout) == T.load_tree("baseline")
    assert result.stdout.split("\n", 1)[1] == BASELINE_BT


def test_decode_ignores_whitespace(tmp_path):
    genotype = Mapper().encode(T.load_tree("baseline"), seed=6)
    text = "".join("1" if b else "0" for b in genotype.tolist())
    spaced = "  \n".join(text[i:i + 37] for i in range(0, len(text), 37)).replace("0", "0\t", 5) + "\n\n"
    path = tmp_path / "g.txt"
    path.write_text(spaced)
    result = run("decode", path)
    assert result.exit_code == 0, result.output
    assert tree_of(result.stdout) == T.load_tree("baseline")


@pytest.mark.parametrize("content, fragments", [
    ("01" * 999, ["genotype has 1998 bits, expected 2000"]),
    ("01" * 1001, ["genotype has 2002 bits, expected 2000"]),
    ("01" * 999 + "02", ["a genotype holds only 0 and 1, found '2'"]),
    ("01" * 999 + "0x", ["found 'x'"]),
    ("", ["the genotype file is empty"]),
])
def test_decode_refuses_bad_genotype_files(tmp_path, content, fragments):
    path = tmp_path / "g.txt"
    path.write_text(content)
    assert_refused(run("decode", path), str(path), *fragments)


def test_decode_refuses_a_missing_file(tmp_path):
    assert_refused(run("decode", tmp_path / "none.txt"), "no such genotype file")


def test_decode_with_other_layouts(tmp_path):
    rng = np.random.default_rng(3)
    bits = rng.integers(0, 2, 301)
    path = tmp_path / "g.txt"
    path.write_text("".join(map(str, bits.tolist())))
    result = run("decode", path, "--genome-bits", 301, "--codon-bits", 3)
    assert result.exit_code == 0, result.output
    expected = Mapper(genome_bits=301, codon_bits=3).decode(bits)
    assert tree_of(result.stdout) == expected.tree
    assert f"# codons used {expected.codons_used}, wraps {expected.wraps}," in result.stdout


def test_decode_with_a_grammar_file(tmp_path):
    grammar = tmp_path / "g.grammar"
    grammar.write_text("start -> selector branch\nbranch -> sequence less move\nmove -> speed&yaw\n")
    path = tmp_path / "g.txt"
    path.write_text("0" * 80)
    result = run("decode", path, "--genome-bits", 80, "--grammar", grammar)
    assert result.exit_code == 0, result.output
    assert tree_of(result.stdout) == T.Selector((T.Sequence((T.Condition(0, "<", 0.0), T.Action(0.0, -2.0))),))


# --- encode ---------------------------------------------------------------------------------------------

def test_encode_then_decode_gives_the_tree_back(tmp_path):
    out = tmp_path / "g.txt"
    result = run("encode", "baseline", "--seed", 11, "-o", out)
    assert result.exit_code == 0, result.output
    assert len(read_genotype(out, 2000)) == 2000
    decoded = run("decode", out)
    assert decoded.exit_code == 0
    assert tree_of(decoded.stdout) == T.load_tree("baseline")
    # the seed picks the redundant codons: another seed, another genotype, the same tree
    other = tmp_path / "h.txt"
    assert run("encode", "baseline", "--seed", 12, "-o", other).exit_code == 0
    assert out.read_text() != other.read_text()
    assert tree_of(run("decode", other).stdout) == T.load_tree("baseline")
    again = tmp_path / "again.txt"
    run("encode", "baseline", "--seed", 11, "-o", again)
    assert again.read_text() == out.read_text()


def test_encode_a_tree_file_to_stdout_with_another_layout(tmp_path):
    tree = T.Selector((T.Sequence((T.Condition(3, ">", 0.25), T.Action(0.25, 1.0))),
                       T.Sequence((T.Condition(0, "<", 0.5), T.Action(0.1, -0.5)))))
    bt = tmp_path / "t.bt"
    T.save_tree(tree, bt)
    result = run("encode", bt, "--codon-bits", 10, "--genome-bits", 1005)
    assert result.exit_code == 0, result.output
    bits = [int(c) for c in "".join(result.stdout.split())]
    assert len(bits) == 1005
    m = Mapper(genome_bits=1005, codon_bits=10)
    assert m.decode(bits).tree == m.quantize(tree)
    gfile = tmp_path / "g.txt"
    gfile.write_text(result.stdout)
    back = run("decode", gfile, "--codon-bits", 10, "--genome-bits", 1005)
    assert tree_of(back.stdout) == m.quantize(tree)


def test_encode_refuses_an_underivable_or_too_large_tree(tmp_path):
    bt = tmp_path / "leafy.bt"
    bt.write_text("selector\n    sequence\n        action speed=0.1 yaw=0.0\n")
    assert_refused(run("encode", bt), "node 3", "cannot derive")
    out = tmp_path / "g.txt"
    assert_refused(run("encode", "baseline", "--genome-bits", 200, "-o", out), "too large for the genome")
    assert not out.exists()


def test_encode_refuses_a_missing_tree_and_a_malformed_one(tmp_path):
    assert_refused(run("encode", tmp_path / "none.bt"), "no such tree file")
    bad = tmp_path / "bad.bt"
    bad.write_text("selector\n   sequence\n")
    assert_refused(run("encode", bad), f"{bad}:2:", "indentation")


# --- layout options -----------------------------------------------------------------------------------------

@pytest.mark.parametrize("args, fragment", [
    (["--codon-bits", 0], "codon size must be 1 to 16 bits, not 0"),
    (["--codon-bits", 17], "codon size must be 1 to 16 bits, not 17"),
    (["--genome-bits", 5, "--codon-bits", 8], "a genome of 5 bits is shorter than one 8-bit codon"),
    (["--genome-bits", 0], "shorter than one"),
])
@pytest.mark.parametrize("command", ["encode", "decode"])
def test_impossible_layouts_are_refused(tmp_path, command, args, fragment):
    target = "baseline"
    if command == "decode":
        target = tmp_path / "g.txt"
        target.write_text("0" * 2000)
    out = tmp_path / "out.txt"
    extra = ["-o", out] if command == "encode" else []
    assert_refused(run(command, target, *args, *extra), fragment)
    assert not out.exists()


def test_a_non_integer_option_is_a_usage_error():
    result = run("encode", "baseline", "--codon-bits", "eight")
    assert result.exit_code == 2 and "Traceback" not in result.output


# --- show -------------------------------------------------------------------------------------------------

@pytest.mark.parametrize("suffix, magic", [(".png", b"\x89PNG"), (".svg", b"<?xml")])
def test_show_prints_the_tree_and_draws_it(tmp_path, suffix, magic):
    out = tmp_path / f"tree{suffix}"
    result = run("show", "baseline", "-o", out)
    assert result.exit_code == 0, result.output
    assert result.stdout == BASELINE_BT
    data = out.read_bytes()
    assert len(data) > 1000 and data.startswith(magic)
    if suffix == ".svg":
        assert b"</svg>" in data
    assert [p.name for p in tmp_path.iterdir()] == [out.name]  # no temporary file left behind


def test_show_without_output_only_prints(tmp_path):
    bt = tmp_path / "t.bt"
    bt.write_text("sequence\n    left < 0.3\n    action speed=0.2 yaw=-0.5\n")
    result = run("show", bt)
    assert result.exit_code == 0
    assert result.stdout == T.format_tree(T.load_tree(bt))


def test_show_refuses_a_bad_suffix_and_a_missing_tree(tmp_path):
    out = tmp_path / "tree.jpg"
    assert_refused(run("show", "baseline", "-o", out), "tree.jpg", ".png, .svg or .pdf")
    assert not out.exists()
    assert_refused(run("show", "no-such-tree"), "no-such-tree: no such tree file (built-in trees: baseline)")
    assert_refused(run("show", tmp_path / "missing.bt", "-o", tmp_path / "x.png"), "no such tree file")
    assert not (tmp_path / "x.png").exists()


def test_an_unwritable_output_path_is_refused_without_traceback(tmp_path):
    blocker = tmp_path / "file"
    blocker.write_text("x")
    assert_refused(run("encode", "baseline", "-o", blocker / "g.txt"), str(blocker))
    assert_refused(run("show", "baseline", "-o", blocker / "t.png"), str(blocker))


def test_decode_reads_standard_input():
    from click.testing import CliRunner

    from gebt.cli import main

    genotype = CliRunner().invoke(main, ["encode", "baseline", "--seed", "4"]).output
    result = CliRunner().invoke(main, ["decode", "-"], input=genotype)
    assert result.exit_code == 0 and result.output.splitlines()[1] == "selector"
    result = CliRunner().invoke(main, ["decode", "-"], input="0101\n")
    assert result.exit_code == 2 and "<stdin>: genotype has 4 bits" in result.output


def test_the_diagram_shows_every_node_with_its_condition_or_action():
    from gebt.views.plots import plt, tree_figure

    baseline = T.load_tree("baseline")
    fig = tree_figure(baseline)
    texts = [t.get_text() for t in fig.axes[0].texts]
    plt.close(fig)
    assert len(texts) == T.size(baseline)
    assert "front < 0.15" in texts and "d_left > 0.2" in texts and "speed 0.3  yaw 0.5" in texts
    assert texts.count("\u2192  sequence") == 10 and texts.count("?  selector") == 1
