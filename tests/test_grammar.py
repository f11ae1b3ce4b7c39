"""The grammar and the genotype <-> tree mapping (SPEC 6): grammar files, hand-worked decodings of every
rule, an independent reference decoder, and encode/decode round trips."""

from __future__ import annotations

import functools
from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, event, given, settings
from hypothesis import strategies as st

from gebt import trees as T
from gebt.errors import GebtError
from gebt.grammar import DEFAULT_GRAMMAR, TABLE_I, Grammar
from gebt.mapping import Mapper, param_value
from gebt.sensors import WALL_FOLLOWING
from gebt.trees import Action, Condition, Selector, Sequence

EXAMPLES = Path(__file__).resolve().parents[1] / "examples"
SETTINGS = settings(max_examples=200, deadline=None, derandomize=True,
                    suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large])


@functools.lru_cache(maxsize=None)
def mapper(genome_bits=2000, codon_bits=8, max_wraps=2, max_nodes=250):
    return Mapper(DEFAULT_GRAMMAR, genome_bits=genome_bits, codon_bits=codon_bits, max_wraps=max_wraps,
                  max_nodes=max_nodes)


def assert_same_tree(actual, expected, tol=1e-11):
    """Equal structure and sensors; parameters equal to `tol` (the mapping rounds to 12 decimals)."""
    a, e = list(T.walk(actual)), list(T.walk(expected))
    assert [(type(n), d) for n, d in a] == [(type(n), d) for n, d in e], (actual, expected)
    for (x, _), (y, _) in zip(a, e):
        if isinstance(x, Condition):
            assert (x.sensor, x.op) == (y.sensor, y.op), (x, y)
            assert x.threshold == pytest.approx(y.threshold, abs=tol), (x, y)
        elif isinstance(x, Action):
            assert (x.speed, x.yaw) == pytest.approx((y.speed, y.yaw), abs=tol), (x, y)


def decode(codons, **kw):
    m = mapper(genome_bits=8 * len(codons), **kw)
    return m.decode_codons(codons)


# --- grammar files ---------------------------------------------------------------------------------------

def test_example_file_spells_out_table_i():
    loaded = Grammar.load(EXAMPLES / "table1.grammar")
    assert loaded == DEFAULT_GRAMMAR
    assert loaded.start == "SS"
    assert loaded.rules["sequences"] == (("sequence", "execution"), ("SS", "SS"), ("sequence",))
    assert loaded.rules["action"] == (("speed&yaw",),)
    assert Grammar.parse(DEFAULT_GRAMMAR.to_text()) == DEFAULT_GRAMMAR
    assert Grammar.parse(TABLE_I) == DEFAULT_GRAMMAR


def test_table_i_forced_completion_choices():
    assert DEFAULT_GRAMMAR.shortest_choice() == {
        "SS": 0, "sequences": 2, "selectors": 2, "execution": 0, "conditions": 1, "condition": 0, "action": 0}


BAD_GRAMMARS = {
    "unknown terminal": ("SS -> sequences\nsequences -> sequence | equals\n", ":2: 'equals' is neither a terminal"),
    "empty choice": ("SS -> sequences\nsequences -> sequence | | selector\n", ":2: choice 2 of 'sequences' is empty"),
    "empty rule": ("SS ->\n", ":1: choice 1 of 'SS' is empty"),
    "non-terminal without rule": ("SS -> sequences\nsequences -> sequence action\n",
                                  ":2: 'action' is neither a terminal (sequence, selector, less, greater, speed&yaw) "
                                  "nor a non-terminal with a rule"),
    "cannot terminate": ("SS -> sequences\nsequences -> sequence SS\n",
                         ": the grammar cannot terminate: SS, sequences never derive only terminals"),
    "begins with a leaf": ("SS -> execution sequences | sequences\nsequences -> sequence\nexecution -> less\n",
                           ": derivations can begin with the leaf 'less'"),
    "forced completion loops": ("SS -> A | sequence\nA -> SS | selector\n",
                                ": forced completion cannot terminate: the shortest choices loop (A -> SS -> A)"),
    "second rule": ("SS -> sequence\nSS -> selector\n", ":2: a second rule for 'SS' (line 1)"),
    "terminal rule": ("sequence -> selector\n", ":1: 'sequence' is a terminal and cannot have a rule"),
    "no arrow": ("SS sequence\n", ":1: a rule is written 'name -> choice | choice'"),
    "two-symbol left side": ("SS TT -> sequence\n", ":1: the left side of a rule must be one symbol"),
    "no rules": ("# nothing here\n\n", ": the grammar has no rules"),
}


@pytest.mark.parametrize("case", sorted(BAD_GRAMMARS))
def test_bad_grammar_files_are_refused(tmp_path, case):
    text, expected = BAD_GRAMMARS[case]
    path = tmp_path / "bad.grammar"
    path.write_text(text)
    with pytest.raises(GebtError) as err:
        Grammar.load(path)
    assert str(err.value).startswith(f"{path}{expected}"), str(err.value)
    assert "\n" not in str(err.value)


def test_missing_and_binary_grammar_files_are_refused(tmp_path):
    with pytest.raises(GebtError, match="no such grammar file"):
        Grammar.load(tmp_path / "none.grammar")
    (tmp_path / "bin.grammar").write_bytes(b"\xff\xfe\x81")
    with pytest.raises(GebtError, match="not a text file"):
        Grammar.load(tmp_path / "bin.grammar")


def test_unreachable_rules_do_not_matter_and_comments_are_ignored():
    g = Grammar.parse("# a comment\nS -> selector execution   # trailing\nexecution -> conditions action\n"
                      "conditions -> less\naction -> speed&yaw\nunused -> unused\n")
    assert g.start == "S"


# --- hand-worked decodings, one per rule of SPEC 6 (8-bit codons unless said) -------------------------------
# Table I choice indices: SS 0 sequences 1 selectors; sequences/selectors 0 "X execution" 1 "SS SS" 2 "X";
# execution 0 conditions 1 "conditions action"; conditions 0 "condition conditions" 1 condition;
# condition 0 greater 1 less; action 0 speed&yaw (one choice). 8-bit values: distance thresholds c/100,
# d_left (c - 128)/100, speed 0.5 c/255, yaw 2 (c - 128)/128.

E1 = [0, 0, 1, 1, 1, 1, 30, 200, 51, 192, 0]
#     SS seqs exec conds cond | sensor thr | action | speed yaw jump


def test_one_choice_rule_reads_a_codon_and_a_condition_reads_sensor_and_threshold():
    d = decode(E1)
    # the one-choice 'action' rule consumed 200, so the speed comes from the next codon, 51
    assert_same_tree(d.tree, Sequence((Condition(1, "<", 0.3), Action(0.1, 1.0))))
    assert (d.codons_used, d.wraps, d.forced) == (11, 0, False)


@pytest.mark.parametrize("position, n_choices", [(0, 2), (1, 3), (2, 2), (3, 2), (4, 2), (7, 1)])
def test_choice_codons_are_taken_modulo_the_number_of_choices(position, n_choices):
    codons = list(E1)
    codons[position] += 5 * n_choices
    assert decode(codons).tree == decode(E1).tree


def test_condition_sensor_is_codon_mod_sensors_and_threshold_uses_that_sensors_range():
    codons = [0, 0, 1, 0, 0, 6, 255, 1, 3, 7, 98, 0, 255, 128, 9]
    # SS seqs exec | conds->condition conditions | greater: 6 % 4 = right, 255 -> 2.55 | conds->condition |
    # less: 7 % 4 = d_left (signed), 98 -> -0.30 | action | speed 0.5, yaw 0, jump 9 % 1 = 0
    d = decode(codons)
    assert_same_tree(d.tree, Sequence((Condition(2, ">", 2.55), Condition(3, "<", -0.3), Action(0.5, 0.0))))
    assert d.tree.children[2].yaw == 0.0 and d.tree.children[0].threshold == 2.55
    assert d.codons_used == 15


JUMP = [1, 1, 1, 2,  # SS->selectors, selectors->SS SS, SS->selectors, selectors->selector: root selector
        0, 1, 0, 0,  # SS->sequences, sequences->SS SS, SS->sequences, sequences->sequence execution
        1, 1, 1, 0, 10,  # execution->conditions action, conditions->condition, condition->less, front, 0.10
        0, 51, 64, 3,  # action, speed 0.1, yaw -1.0, jump 3 % 2 = 1: back to depth 1
        0, 0,  # SS->sequences, sequences->sequence execution
        1, 1, 0, 2, 50,  # execution->conditions action, conditions->condition, greater, right, 0.50
        0, 255, 0, 7]  # action, speed 0.5, yaw -2.0, jump 7 % 2 = 1


def test_action_reads_speed_yaw_and_a_jump_that_brings_the_next_node_closer_to_the_root():
    d = decode(JUMP)
    assert_same_tree(d.tree, Selector((
        Sequence((Condition(0, "<", 0.1), Action(0.1, -1.0))),
        Sequence((Condition(2, ">", 0.5), Action(0.5, -2.0))),
    )))
    assert (d.codons_used, d.wraps, d.forced) == (28, 0, False)


def test_a_jump_of_zero_keeps_the_next_node_at_the_actions_depth():
    codons = list(JUMP)
    codons[16] = 4  # 4 % 2 = 0: the second sequence becomes a child of the first
    assert_same_tree(decode(codons).tree, Selector((
        Sequence((Condition(0, "<", 0.1), Action(0.1, -1.0), Sequence((Condition(2, ">", 0.5), Action(0.5, -2.0))))),
    )))


def test_wrapping_reads_the_codons_again_from_the_first():
    codons = [0, 0, 1, 1, 1, 3, 128]
    # reads 0..6: SS seqs exec conds cond, d_left, threshold 0; then wraps: action reads codon 0, speed
    # codon 0 (0.0), yaw codon 1 (1 -> -1.984375), jump codon 1
    d = decode(codons)
    assert_same_tree(d.tree, Sequence((Condition(3, "<", 0.0), Action(0.0, -1.984375))))
    assert (d.codons_used, d.wraps, d.forced) == (11, 1, False)


def test_forced_completion_after_max_wraps_takes_shortest_choices_without_reading():
    # 193 % 2 = 1 (selectors), 7 % 3 = 1 (SS SS): the derivation only grows; with max_wraps = 1 the fifth
    # choice would be on a third pass, so the three pending SS complete as SS->sequences->sequence (the
    # first of the tied shortest choices, not 'sequence execution'); the appended action reads codons 0, 1
    # and stands at depth 1, the root's last child, though the last composite is deeper
    d = decode([193, 7], max_wraps=1)
    assert_same_tree(d.tree, Sequence((Sequence((Sequence(),)), Action(0.5 * 193 / 255, 2 * (7 - 128) / 128))))
    assert (d.codons_used, d.wraps, d.forced) == (6, 2, True)


def test_forced_terminals_still_read_their_parameter_codons_wrapping_on():
    # max_wraps = 0: 'execution' is forced (-> conditions -> condition -> greater) and greater reads codons
    # 0 and 1 (front, 0.0); the appended action reads them again (speed 0.0, yaw -2.0)
    d = decode([0, 0], max_wraps=0)
    assert_same_tree(d.tree, Sequence((Condition(0, ">", 0.0), Action(0.0, -2.0))))
    assert (d.codons_used, d.wraps, d.forced) == (6, 2, True)


def test_forced_completion_once_the_tree_has_max_nodes_nodes():
    d = decode([0, 0, 2, 50, 255, 192], max_nodes=1)
    # after the root no choice reads: execution -> conditions -> condition -> greater reads right, 0.50;
    # the appended action reads 0.5 and 1.0
    assert_same_tree(d.tree, Sequence((Condition(2, ">", 0.5), Action(0.5, 1.0))))
    assert (d.codons_used, d.wraps, d.forced) == (6, 0, True)


def test_a_forced_one_choice_rule_reads_no_codon():
    # E1 with max_nodes = 2: the 'action' choice comes with two nodes built, so it is forced and codon 200
    # becomes the speed, 51 the yaw and 192 the jump
    d = decode(E1, max_nodes=2)
    assert_same_tree(d.tree, Sequence((Condition(1, "<", 0.3), Action(0.5 * 200 / 255, 2 * (51 - 128) / 128))))
    assert (d.codons_used, d.forced) == (10, True)


def test_a_tree_without_action_gets_one_as_the_roots_last_child():
    d = decode([0, 2, 51, 192])  # SS->sequences->sequence; the action reads the next two codons
    assert_same_tree(d.tree, Sequence((Action(0.1, 1.0),)))
    assert (d.codons_used, d.wraps, d.forced) == (4, 0, False)
    d = decode([0, 2, 51])  # its yaw codon wraps to codon 0
    assert_same_tree(d.tree, Sequence((Action(0.1, -2.0),)))
    assert (d.codons_used, d.wraps) == (4, 1)


# --- value maps and codon sizes ------------------------------------------------------------------------------

@pytest.mark.parametrize("bits", range(1, 17))
def test_value_maps_for_every_codon_size(bits):
    m = mapper(genome_bits=bits, codon_bits=bits)
    n = 1 << bits
    half = n // 2
    assert m.yaws[half] == 0.0 and m.thresholds[3][half] == 0.0  # signed: c = n/2 is exactly zero
    assert m.yaws[0] == -2.0 and m.thresholds[3][0] == -1.28
    assert m.yaws[-1] == pytest.approx(2.0 * (half - 1) / half, abs=1e-11)
    assert m.speeds[0] == 0.0 and m.speeds[-1] == 0.5  # unsigned: lo .. hi in n - 1 steps
    for s in range(3):
        assert m.thresholds[s][0] == 0.0 and m.thresholds[s][-1] == 2.55
    c = np.arange(n)
    np.testing.assert_allclose(m.speeds, 0.5 * c / (n - 1), atol=1e-11, rtol=0)
    np.testing.assert_allclose(m.yaws, 2.0 * (c - half) / half, atol=1e-11, rtol=0)
    np.testing.assert_allclose(m.thresholds[1], 2.55 * c / (n - 1), atol=1e-11, rtol=0)
    np.testing.assert_allclose(m.thresholds[3], 1.28 * (c - half) / half, atol=1e-11, rtol=0)


def test_param_value_examples():
    assert param_value(0, 0.0, 0.5, False, 8) == 0.0
    assert param_value(51, 0.0, 0.5, False, 8) == 0.1
    assert param_value(10, 0.0, 2.55, False, 8) == 0.1
    assert param_value(128, -2.0, 2.0, True, 8) == 0.0
    assert param_value(96, -2.0, 2.0, True, 8) == -0.5
    assert param_value(1, -2.0, 2.0, True, 1) == 0.0 and param_value(0, -2.0, 2.0, True, 1) == -2.0
    assert param_value(2, 0.0, 0.5, False, 2) == pytest.approx(1 / 3)


def bits_of(codons, b, tail=""):
    return [int(ch) for ch in "".join(format(c, f"0{b}b") for c in codons) + tail]


@pytest.mark.parametrize("bits", range(1, 17))
def test_codons_are_msb_first_and_trailing_bits_fill_no_codon(bits):
    rng = np.random.default_rng(bits)
    values = rng.integers(0, 1 << bits, 7).tolist()
    tail = "1" * (bits - 1)
    m = mapper(genome_bits=7 * bits + len(tail), codon_bits=bits)
    genotype = bits_of(values, bits, tail)
    assert m.codons(genotype).tolist() == values
    other_tail = genotype[:7 * bits] + [0] * len(tail)
    assert _decoded_equal(m.decode(genotype), m.decode(other_tail))


def _decoded_equal(a, b):
    return all(np.array_equal(x, y) for x, y in zip(a.flat, b.flat)) and a[1:] == b[1:]


def test_one_bit_codons_decode_by_hand():
    codons = [0, 0, 1, 1, 1, 1, 1, 0, 1, 0, 0]
    # SS seqs exec conds cond(less) | sensor 1 = left, threshold 1 = 2.55 | action | speed 0.5, yaw 0 = -2.0, jump
    m = mapper(genome_bits=11, codon_bits=1)
    d = m.decode(bits_of(codons, 1))
    assert d.tree == Sequence((Condition(1, "<", 2.55), Action(0.5, -2.0)))


def test_three_bit_codons_are_read_msb_first():
    codons = [0, 0, 1, 1, 1, 4, 7, 0, 7, 4, 0]
    # '100' is 4 (front, 4 % 4 = 0) and yaw '100' is 4 = n/2 -> 0.0; read LSB-first they would be 1
    m = mapper(genome_bits=35, codon_bits=3)
    d = m.decode(bits_of(codons, 3, "11"))
    assert d.tree == Sequence((Condition(0, "<", 2.55), Action(0.5, 0.0)))


def test_sixteen_bit_codons_decode_by_hand():
    codons = [0, 0, 1, 1, 1, 3, 32768, 0, 65535, 32768, 0]
    m = mapper(genome_bits=11 * 16 + 5, codon_bits=16)
    d = m.decode(bits_of(codons, 16, "10110"))
    assert d.tree == Sequence((Condition(3, "<", 0.0), Action(0.5, 0.0)))
    assert d.codons_used == 11


def test_a_user_grammar_decodes_by_its_own_rules():
    g = Grammar.parse("start -> selector branches\nbranches -> branch | branch branches\n"
                      "branch -> sequence checks move\nchecks -> check | check checks\n"
                      "check -> less | greater\nmove -> speed&yaw\n")
    m = Mapper(g, genome_bits=88)
    d = m.decode_codons([0, 0, 0, 0, 1, 1, 60, 0, 102, 160, 1])
    assert_same_tree(d.tree, Selector((Sequence((Condition(1, ">", 0.6), Action(0.2, 0.5))),)))
    assert m.decode(m.encode(d.tree, seed=3)).tree == d.tree


def test_bad_genotypes_and_codon_lists_are_refused():
    m = mapper()
    with pytest.raises(GebtError, match="genotype has 1999 bits, expected 2000"):
        m.decode(np.zeros(1999, np.uint8))
    with pytest.raises(GebtError, match="non-empty"):
        m.decode_codons([])
    with pytest.raises(GebtError, match=r"0\.\.255"):
        m.decode_codons([0, 256])
    with pytest.raises(GebtError, match=r"0\.\.255"):
        m.decode_codons([-1])


@pytest.mark.parametrize("kw, message", [
    (dict(codon_bits=0), "codon size must be 1 to 16 bits, not 0"),
    (dict(codon_bits=17), "codon size must be 1 to 16 bits, not 17"),
    (dict(genome_bits=7, codon_bits=8), "shorter than one 8-bit codon"),
    (dict(max_wraps=-1), "max wraps"),
    (dict(max_nodes=0), "max nodes"),
])
def test_impossible_mapper_settings_are_refused(kw, message):
    with pytest.raises(GebtError, match=message):
        Mapper(**kw)


# --- an independent reference decoder, written from SPEC 6 alone ---------------------------------------------

def reference_decode(grammar, codons, bits, max_wraps, max_nodes, sensors=WALL_FOLLOWING):
    rules = grammar.rules
    n_levels, m = 1 << bits, len(codons)

    def value(c, lo, hi, signed):
        return hi * (c - n_levels / 2) / (n_levels / 2) if signed else lo + (hi - lo) * c / (n_levels - 1)

    def terminals(symbol, seen=()):  # fewest terminals a symbol derives
        if symbol not in rules:
            return 1
        if symbol in seen:
            return float("inf")
        return min(sum(terminals(s, seen + (symbol,)) for s in ch) for ch in rules[symbol])

    shortest = {}
    for nt, choices in rules.items():
        costs = [sum(terminals(s) for s in ch) for ch in choices]
        shortest[nt] = costs.index(min(costs))
    pos = 0

    def read():
        nonlocal pos
        pos += 1
        return codons[(pos - 1) % m]

    pending, nodes, depth, forced = [grammar.start], [], 0, False
    while pending:
        symbol = pending.pop(0)
        if symbol in rules:
            forced = forced or pos >= m * (max_wraps + 1) or len(nodes) >= max_nodes
            choice = shortest[symbol] if forced else read() % len(rules[symbol])
            pending[:0] = rules[symbol][choice]
        elif symbol in ("sequence", "selector"):
            nodes.append((symbol, depth, None))
            depth += 1
        elif symbol in ("less", "greater"):
            s = read() % len(sensors)
            nodes.append((symbol, depth, (s, value(read(), sensors[s].lo, sensors[s].hi, sensors[s].signed))))
        else:
            speed, yaw = value(read(), 0.0, 0.5, False), value(read(), -2.0, 2.0, True)
            nodes.append((symbol, depth, (speed, yaw)))
            depth -= read() % depth
    if not any(sym == "speed&yaw" for sym, _, _ in nodes):
        nodes.append(("speed&yaw", 1, (value(read(), 0.0, 0.5, False), value(read(), -2.0, 2.0, True))))
    # build: each node is a child of the latest composite one level up
    open_children = []
    root = None
    for sym, d, params in nodes:
        del open_children[d:]
        if sym in ("sequence", "selector"):
            kids = []
            if d == 0:
                root = (sym, kids)
            else:
                open_children[d - 1].append((sym, kids))
            open_children.append(kids)
        elif sym == "speed&yaw":
            open_children[d - 1].append(Action(*params))
        else:
            open_children[d - 1].append(Condition(params[0], "<" if sym == "less" else ">", params[1]))

    def freeze(node):
        if isinstance(node, tuple):
            sym, kids = node
            return (Sequence if sym == "sequence" else Selector)(tuple(freeze(k) for k in kids))
        return node

    return freeze(root), pos, (pos - 1) // m, forced


@st.composite
def genotypes(draw, max_codons=300):
    bits = draw(st.integers(1, 16))
    n_codons = draw(st.integers(1, max_codons))
    tail = draw(st.integers(0, bits - 1))
    # biased bit densities reach trees of every size, forced completion included
    density = draw(st.sampled_from([0.0, 0.02, 0.1, 0.2, 0.3, 0.4, 0.5, 0.5, 0.6, 0.7, 0.8, 0.9, 1.0]))
    seed = draw(st.integers(0, 2**32 - 1))
    genotype = (np.random.default_rng(seed).random(n_codons * bits + tail) < density).astype(np.uint8)
    max_wraps = draw(st.sampled_from([2, 2, 2, 0, 1, 3]))
    max_nodes = draw(st.sampled_from([250, 250, 250, 250, 1, 5, 40]))
    return mapper(genome_bits=genotype.size, codon_bits=bits, max_wraps=max_wraps, max_nodes=max_nodes), genotype


def check_valid(m, d):
    flat = d.flat
    kinds, depths = flat.kind.tolist(), flat.depth.tolist()
    assert kinds[0] in (T.SEQUENCE, T.SELECTOR) and depths[0] == 0
    assert T.ACTION in kinds
    for i in range(1, len(kinds)):
        assert 1 <= depths[i] <= depths[i - 1] + 1
        if depths[i] == depths[i - 1] + 1:
            assert kinds[i - 1] in (T.SEQUENCE, T.SELECTOR)  # only a composite has children
    tree = d.tree
    assert [dep for _, dep in T.walk(tree)] == depths  # every node one level below its parent
    for node, _ in T.walk(tree):
        if isinstance(node, Condition):
            assert node.threshold in m.thresholds[node.sensor]
        elif isinstance(node, Action):
            assert node.speed in m.speeds and node.yaw in m.yaws
    assert d.wraps == (d.codons_used - 1) // m.n_codons
    if not d.forced:
        assert d.codons_used <= m.n_codons * (m.max_wraps + 1) + 5
        assert len(kinds) <= m.max_nodes + 1


@SETTINGS
@given(genotypes())
def test_decoding_never_fails_and_yields_a_valid_tree_that_the_reference_agrees_with(case):
    m, genotype = case
    d = m.decode(genotype)
    check_valid(m, d)
    tree, used, wraps, forced = reference_decode(m.grammar, m.codons(genotype).tolist(), m.codon_bits,
                                                 m.max_wraps, m.max_nodes)
    assert_same_tree(d.tree, tree)
    assert (d.codons_used, d.wraps, d.forced) == (used, wraps, forced)
    event("forced" if d.forced else "wrapped" if d.wraps else "one pass")
    event(f"{m.codon_bits}-bit codons")


def encode_or_refusal(m, d, seed):
    """Round trip a decoded tree; a refusal must be the 'too large' one and justified."""
    try:
        genotype = m.encode(d.tree, seed=seed)
    except GebtError as e:
        message = str(e)
        assert d.forced or d.codons_used > m.n_codons, (message, d.codons_used, m.n_codons)
        if message.startswith("node ") and d.forced:
            # forced completion took a choice no codon of this size can select (e.g. choice 2 with 1-bit
            # codons); an unforced genotype for the tree cannot exist, and the refusal says why
            assert "(grammar choice): needs a codon value of" in message, message
            assert int(message.split("value of ")[1].split(",")[0]) >= 1 << m.codon_bits
            event("refused: forced choice beyond the codon")
            return None
        assert message.startswith("the tree is too large"), message
        if not d.forced:
            # the encoder's cheapest plan can need fewer codons than this derivation read (a root-level last
            # action encoded as the appended one saves its choice and jump codons), never more, and still
            # more than the genome holds
            needed = int(message.split("needs ")[1].split(" codons")[0])
            assert m.n_codons < needed <= d.codons_used, (message, d.codons_used)
        event("refused: too large" + (" (forced)" if d.forced else " (wrapped)"))
        return None
    assert genotype.dtype == np.uint8 and genotype.shape == (m.genome_bits,)
    again = m.decode(genotype)
    assert again.tree == d.tree
    assert all(np.array_equal(x, y) for x, y in zip(again.flat, d.flat))
    assert not again.forced and again.wraps == 0
    event(f"round trip, {'small' if d.flat.n_nodes < 10 else 'large'} tree")
    return genotype


@SETTINGS
@given(genotypes(), st.integers(0, 2**31))
def test_decode_of_encode_gives_every_decoded_tree_back(case, seed):
    m, genotype = case
    encode_or_refusal(m, m.decode(genotype), seed)


@settings(max_examples=60, deadline=None, derandomize=True)
@given(st.integers(0, 2**32 - 1), st.sampled_from([0.1, 0.5, 0.9]))
def test_round_trip_at_the_default_layout(seed, density):
    m = mapper()
    genotype = (np.random.default_rng(seed).random(2000) < density).astype(np.uint8)
    d = m.decode(genotype)
    if encode_or_refusal(m, d, seed) is None:
        assert d.forced or d.codons_used > m.n_codons


def test_encoding_is_redundant_and_seeded():
    m = mapper()
    d = m.decode_codons(JUMP)
    first = m.encode(d.tree, seed=1)
    assert np.array_equal(first, m.encode(d.tree, seed=1))
    others = {m.encode(d.tree, seed=s).tobytes() for s in range(20)}
    assert len(others) == 20
    assert all(m.decode(np.frombuffer(g, np.uint8)).tree == d.tree for g in others)


# --- the baseline --------------------------------------------------------------------------------------------

def test_baseline_round_trips_exactly_at_8_bits():
    baseline = T.load_tree("baseline")
    m = mapper()
    assert m.quantize(baseline) == baseline  # its numbers lie on the 8-bit grid
    for seed in range(5):
        d = m.decode(m.encode(baseline, seed=seed))
        assert d.tree == baseline and not d.forced and d.wraps == 0


@pytest.mark.parametrize("bits", range(2, 17))
def test_baseline_round_trips_at_every_codon_size(bits):
    baseline = T.load_tree("baseline")
    m = mapper(genome_bits=400 * bits + bits - 1, codon_bits=bits)
    assert m.decode(m.encode(baseline, seed=bits)).tree == m.quantize(baseline)


def test_baseline_cannot_be_written_with_one_bit_codons():
    # a composite directly followed by a composite needs 'sequences -> sequence', choice 2: value 2 > 1
    with pytest.raises(GebtError, match=r"^node \d+ \(grammar choice\): needs a codon value of 2, but 1-bit codons stop at 1$"):
        mapper(genome_bits=4000, codon_bits=1).encode(T.load_tree("baseline"))


# --- encode refusals name the node and the reason ----------------------------------------------------------

A = Action(0.1, 0.0)
C = Condition(0, "<", 0.1)


@pytest.mark.parametrize("tree, message", [
    (C, r"^node 1 \(front < 0\.1\): the root must be a sequence or a selector$"),
    (Sequence((C,)), r"^node 1 \(sequence\): the tree has no action"),
    (Sequence((Sequence((C, A)), Sequence((C,)), A)),
     r"^node 7 \(action speed=0\.1 yaw=0\.0, depth 1\) cannot follow node 6 \(front < 0\.1, depth 2\): "
     r"after a condition the next node is its sibling"),
    (Selector((Sequence((A,)), Sequence((C, A)))),
     r"^node 3 \(action speed=0\.1 yaw=0\.0\): the grammar cannot derive a 'speed&yaw' after the 2 node\(s\)"),
    (Sequence((C, A, C, A)), r"^node 4 \(front < 0\.1\): the grammar cannot derive a 'less'"),
    (Sequence((Condition(9, ">", 0.1), A)), r"^node 2 \(S9 > 0\.1\): no sensor 9 in wall-following$"),
    (Sequence((Sequence(()), Sequence((C, A)))),
     r"^node 3 \(sequence, depth 1\) cannot follow node 2 \(sequence, depth 1\): after a composite the next "
     r"node is its first child$"),
])
def test_underivable_trees_are_refused_with_the_node_and_reason(tree, message):
    with pytest.raises(GebtError, match=message):
        mapper().encode(tree)


def test_a_jump_larger_than_the_codon_can_express_is_refused():
    # the action at depth 5 jumps 4 levels, to depth 1
    tree = Sequence((Sequence((Sequence((Sequence((Sequence((C, A)),)),)),)), Sequence((C, A))))
    assert [d for _, d in T.walk(tree)][5:8] == [5, 5, 1]
    with pytest.raises(GebtError, match=r"^node 7 \(jump after action speed=0\.1 yaw=0\.0\): needs a codon "
                                        r"value of 4, but 2-bit codons stop at 3$"):
        mapper(genome_bits=2000, codon_bits=2).encode(tree)
    m = mapper(genome_bits=2000, codon_bits=3)  # 3-bit codons reach 7
    assert m.decode(m.encode(tree)).tree == m.quantize(tree)


def test_too_large_trees_are_refused():
    baseline = T.load_tree("baseline")
    with pytest.raises(GebtError, match=r"^the tree is too large for the genome: it needs \d+ codons, the genome "
                                        r"has 50 \(400 bits of 8\)$"):
        mapper(genome_bits=400).encode(baseline)
    with pytest.raises(GebtError, match="^the tree is too large: past 20 nodes the mapping forces completion$"):
        mapper(max_nodes=20).encode(baseline)


def test_an_appended_action_tree_encodes_in_the_fewest_codons():
    # decoded with its action appended it needs 9 codons; derived directly it would need 11
    tree = Sequence((Condition(0, "<", 0.1), Action(0.0, 0.0)))
    m = mapper(genome_bits=72)
    assert m.decode(m.encode(tree)).tree == tree
    with pytest.raises(GebtError, match="needs 9 codons"):
        mapper(genome_bits=64).encode(tree)


@st.composite
def grammar_shaped_trees(draw):
    """Trees near the grammar's language: composites holding conditions, an action, then sub-composites;
    sometimes a leaf out of place."""
    def node(depth):
        conds = draw(st.lists(st.builds(Condition, st.integers(0, 3), st.sampled_from("<>"),
                                        st.floats(-1.3, 2.6)), max_size=3))
        action = [Action(draw(st.floats(0, 0.5)), draw(st.floats(-2, 2)))] if draw(st.booleans()) else []
        subs = [node(depth + 1) for _ in range(draw(st.integers(0, 2 if depth < 3 else 0)))]
        kids = conds + action + subs
        if draw(st.integers(0, 9)) == 0 and kids:
            kids.insert(draw(st.integers(0, len(kids))), draw(st.sampled_from([A, C])))
        return draw(st.sampled_from([Sequence, Selector]))(tuple(kids))
    return node(0)


@SETTINGS
@given(grammar_shaped_trees(), st.sampled_from([3, 8, 12]))
def test_encode_never_lies(tree, bits):
    m = mapper(genome_bits=4000, codon_bits=bits)
    try:
        genotype = m.encode(tree, seed=7)
    except GebtError as e:
        assert str(e).startswith("node ") or str(e).startswith("the tree is too large"), str(e)
        event("refused")
        return
    event("encoded")
    assert m.decode(genotype).tree == m.quantize(tree)


def test_decode_benchmark_reports_its_figures():
    from gebt.bench import decode_figures, format_figures

    figures = decode_figures(n=30, genome_bits=800, codon_bits=4, seed=1)
    assert (figures["n"], figures["genome_bits"], figures["codon_bits"]) == (30, 800, 4)
    for kind in ("random", "baseline", "baseline_mutated"):
        assert 0 < figures[kind]["median_us"] <= figures[kind]["p90_us"]
    assert "baseline_mutated" in format_figures(figures)


def test_another_sensor_set_maps_sensor_codons_over_its_own_sensors():
    from gebt.sensors import EXPLORATION

    m = Mapper(sensors=EXPLORATION, genome_bits=88)
    # sensor codon 12 % 7 = 5: rssi_direction, signed in [-1, 1]: 192 -> 0.5
    d = m.decode_codons([0, 0, 1, 1, 1, 12, 192, 0, 51, 192, 0])
    assert_same_tree(d.tree, Sequence((Condition(5, "<", 0.5), Action(0.1, 1.0))))
    assert m.decode(m.encode(d.tree, seed=2)).tree == d.tree
    assert T.format_tree(d.tree, EXPLORATION).splitlines()[1].strip() == "rssi_direction < 0.5"


def test_most_decoded_trees_round_trip_and_large_ones_too():
    """The property tests accept a justified refusal; this one makes sure refusals stay the exception."""
    m = mapper()
    rng = np.random.default_rng(2024)
    round_trips = large = 0
    for i in range(300):
        density = (0.1, 0.3, 0.5, 0.7, 0.9)[i % 5]
        d = m.decode((rng.random(2000) < density).astype(np.uint8))
        try:
            genotype = m.encode(d.tree, seed=i)
        except GebtError:
            assert d.forced or d.codons_used > m.n_codons
            continue
        assert m.decode(genotype).tree == d.tree
        round_trips += 1
        large += d.flat.n_nodes >= 10
    assert round_trips >= 290 and large >= 40, (round_trips, large)  # measured: 300 and 52


def test_the_mappings_names_still_import_from_gebt_grammar():
    import gebt.grammar
    import gebt.mapping

    for name in ("Mapper", "Decoded", "param_value", "read_genotype", "format_genotype"):
        assert getattr(gebt.grammar, name) is getattr(gebt.mapping, name)
    with pytest.raises(AttributeError):
        gebt.grammar.no_such_name  # noqa: B018
