"""Behavior trees (SPEC 5): tick semantics, the flat form, and the `.bt` text format."""

from __future__ import annotations

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from gebt import trees as T
from gebt.errors import GebtError
from gebt.sensors import EXPLORATION, WALL_FOLLOWING
from gebt.trees import Action, Command, Condition, Selector, Sequence, tick

SETTINGS = settings(max_examples=150, deadline=None, derandomize=True,
                    suppress_health_check=[HealthCheck.too_slow])

TRUE = Condition(0, ">", -1.0)  # front is never below 0
FALSE = Condition(0, "<", -1.0)


# --- tick ------------------------------------------------------------------------------------------------

def run(node, sensors=(1.0, 1.0, 1.0, 0.0), previous=Command()):
    command = [previous[0], previous[1]]
    return node.tick(sensors, command), Command(*command)


def test_sequence_fails_at_its_first_failing_child_and_runs_nothing_after_it():
    ok, command = run(Sequence((Action(0.1, 0.2), FALSE, Action(0.3, 0.4))))
    assert ok is False
    assert command == (0.1, 0.2)


def test_sequence_succeeds_when_every_child_succeeds():
    ok, command = run(Sequence((TRUE, Action(0.1, 0.2), TRUE, Action(0.3, 0.4))))
    assert ok is True
    assert command == (0.3, 0.4)  # the last executed action wins


def test_selector_succeeds_at_its_first_succeeding_child_and_runs_nothing_after_it():
    ok, command = run(Selector((FALSE, Action(0.1, 0.2), Action(0.3, 0.4))))
    assert ok is True
    assert command == (0.1, 0.2)


def test_selector_fails_when_every_child_fails():
    ok, command = run(Selector((FALSE, FALSE)), previous=Command(0.4, -0.5))
    assert ok is False
    assert command == (0.4, -0.5)


def test_empty_sequence_succeeds_and_empty_selector_fails():
    assert run(Sequence())[0] is True
    assert run(Selector())[0] is False
    # seen from a parent: the empty sequence stops the selector, the empty selector stops the sequence
    assert tick(Selector((Sequence(), Action(0.1, 0.1))), (1, 1, 1, 0)) == (0.0, 0.0)
    assert tick(Selector((Selector(), Action(0.1, 0.1))), (1, 1, 1, 0)) == (0.1, 0.1)
    assert tick(Sequence((Selector(), Action(0.1, 0.1))), (1, 1, 1, 0)) == (0.0, 0.0)
    assert tick(Sequence((Sequence(), Action(0.1, 0.1))), (1, 1, 1, 0)) == (0.1, 0.1)


@pytest.mark.parametrize("op, value, expected", [
    ("<", 0.49, True), ("<", 0.5, False), ("<", 0.51, False),
    (">", 0.51, True), (">", 0.5, False), (">", 0.49, False),
])
def test_conditions_compare_strictly(op, value, expected):
    assert Condition(1, op, 0.5).tick((9.0, value, 9.0, 9.0), [0, 0]) is expected
    # the condition reads its own sensor index, not another one
    assert Condition(1, op, 0.5).tick((value, 9.0, value, value), [0, 0]) is (op == ">")


def test_negative_thresholds_on_the_signed_sensor():
    assert Condition(3, "<", -0.02).tick((0, 0, 0, -0.03), [0, 0]) is True
    assert Condition(3, "<", -0.02).tick((0, 0, 0, -0.02), [0, 0]) is False


def test_previous_command_holds_when_no_action_runs():
    tree = Selector((Sequence((FALSE, Action(0.1, 0.2))),))
    assert tick(tree, (1, 1, 1, 0)) == Command(0.0, 0.0)  # the start command
    assert tick(tree, (1, 1, 1, 0), Command(0.3, -1.0)) == Command(0.3, -1.0)


def test_last_executed_action_wins_even_inside_a_failing_branch():
    # the first sequence writes its action, then fails; the selector moves on and the second branch also
    # fails before its action: the command is the one written in the failed branch (blackboard semantics)
    tree = Selector((
        Sequence((Action(0.1, 0.1), FALSE)),
        Sequence((FALSE, Action(0.2, 0.2))),
    ))
    assert tick(tree, (1, 1, 1, 0), Command(0.5, 0.5)) == (0.1, 0.1)
    # when the second branch runs its action, that one wins
    tree2 = Selector((Sequence((Action(0.1, 0.1), FALSE)), Sequence((TRUE, Action(0.2, 0.2)))))
    assert tick(tree2, (1, 1, 1, 0)) == (0.2, 0.2)


def test_tick_over_a_sequence_of_sensor_vectors_keeps_the_command_between_ticks():
    tree = Selector((
        Sequence((Condition(0, "<", 0.5), Action(0.0, -1.0))),
        Sequence((Condition(1, ">", 0.8), Action(0.3, 0.5))),
    ))
    command = Command()
    seen = []
    for sensors in [(1, 0.5, 1, 0), (0.4, 0.5, 1, 0), (1, 0.5, 1, 0), (1, 0.9, 1, 0), (1, 0.5, 1, 0)]:
        command = tick(tree, sensors, command)
        seen.append(command)
    assert seen == [(0, 0), (0.0, -1.0), (0.0, -1.0), (0.3, 0.5), (0.3, 0.5)]


def test_baseline_is_a_selector_over_ten_condition_action_sequences():
    tree = T.load_tree("baseline")
    assert isinstance(tree, Selector) and len(tree.children) == 10
    for child in tree.children:
        assert isinstance(child, Sequence)
        *conditions, action = child.children
        assert conditions and all(isinstance(c, Condition) for c in conditions)
        assert isinstance(action, Action)
    assert {c.sensor for seq in tree.children for c in seq.children[:-1]} == {0, 1, 2, 3}
    # wall on the left: a wall right in front turns right (negative yaw), open space flies straight
    assert tick(tree, (0.05, 0.4, 1.0, 0.0)).yaw < 0
    assert tick(tree, (3.0, 0.4, 3.0, 0.0)).speed > 0


# --- flat form -------------------------------------------------------------------------------------------

@st.composite
def trees(draw, sensors=WALL_FOLLOWING, max_depth=4):
    finite = st.floats(allow_nan=False, allow_infinity=False, width=64)
    leaf = st.one_of(
        st.builds(Condition, st.integers(0, len(sensors) - 1), st.sampled_from("<>"), finite),
        st.builds(Action, finite, finite),
    )

    def node(depth):
        if depth >= max_depth:
            return leaf
        kids = st.lists(st.deferred(lambda: node(depth + 1)), max_size=4).map(tuple)
        composite = st.one_of(st.builds(Sequence, kids), st.builds(Selector, kids))
        return st.one_of(leaf, composite)

    kids = st.lists(node(1), max_size=5).map(tuple)
    return draw(st.one_of(st.builds(Sequence, kids), st.builds(Selector, kids)))


@SETTINGS
@given(trees())
def test_flat_form_round_trips(tree):
    flat = T.to_flat(tree)
    assert T.from_flat(flat) == tree
    assert flat.depth.tolist() == [d for _, d in T.walk(tree)]
    assert flat.n_nodes == T.size(tree)


def test_from_flat_refuses_a_leaf_root():
    flat = T.to_flat(Sequence((Action(0.1, 0.0),)))
    bad = T.FlatTree(*(x[1:] for x in flat))
    with pytest.raises(GebtError, match="composite root"):
        T.from_flat(bad)


# --- the .bt format: write then read ---------------------------------------------------------------------

@SETTINGS
@given(trees())
def test_write_then_read_gives_the_same_tree(tree):
    text = T.format_tree(tree)
    back = T.parse_tree(text)
    assert back == tree
    assert T.format_tree(back) == text  # and the text is stable


@SETTINGS
@given(trees(sensors=EXPLORATION))
def test_write_then_read_with_another_sensor_set(tree):
    assert T.parse_tree(T.format_tree(tree, EXPLORATION), EXPLORATION) == tree


def test_numbers_are_written_exactly():
    tree = Sequence((Condition(3, "<", -0.1 - 0.2), Action(1 / 3, -2e-300)))
    assert T.parse_tree(T.format_tree(tree)) == tree


def test_save_then_load_keeps_the_tree_and_the_header_is_a_comment(tmp_path):
    tree = T.load_tree("baseline")
    path = T.save_tree(tree, tmp_path / "t.bt", header="made by a test\nsecond line")
    text = path.read_text()
    assert text.startswith("# made by a test\n# second line\n")
    assert T.load_tree(path) == tree


def test_spec_example_and_lenient_whitespace_parse():
    text = ("# a comment\n\nselector   \r\n    sequence  # trailing comment\n        front < 0.10\n"
            "        action speed=0.00 yaw=-1.00\n\n    sequence\n        front>0.60\n"
            "        action  speed = 0.30   yaw=0.00\n")
    assert T.parse_tree(text) == Selector((
        Sequence((Condition(0, "<", 0.1), Action(0.0, -1.0))),
        Sequence((Condition(0, ">", 0.6), Action(0.3, 0.0))),
    ))


# --- the .bt format: malformed input ---------------------------------------------------------------------

ACTION = "action speed=0.1 yaw=0.0"

MALFORMED = {
    "bad indentation": (f"selector\n  sequence\n        {ACTION}\n", 2, "indentation of 2 spaces is not a multiple of 4"),
    "too deep": (f"selector\n        {ACTION}\n", 2, "indented 1 levels deeper than its parent allows"),
    "unknown sensor": (f"selector\n    sequence\n        top < 0.1\n        {ACTION}\n", 3, "unknown sensor 'top'"),
    "unknown sensor, no number": ("sequence\n    back <\n", 2, "unknown sensor 'back'"),
    "leaf with children": (f"selector\n    front < 0.1\n        {ACTION}\n", 3, "a leaf cannot have children (line 2"),
    "action with children": (f"selector\n    {ACTION}\n        front < 0.1\n", 3, "a leaf cannot have children (line 2"),
    "missing threshold": (f"sequence\n    front <\n    {ACTION}\n", 2, "a condition is written '<sensor> < <number>'"),
    "missing operator": (f"sequence\n    front 0.1\n    {ACTION}\n", 2, "a condition is written"),
    "missing speed": ("sequence\n    action speed= yaw=0.0\n", 2, "an action is written 'action speed=<number> yaw=<number>'"),
    "missing yaw": ("sequence\n    action speed=0.1\n", 2, "an action is written"),
    "not a number": ("sequence\n    action speed=fast yaw=0.0\n", 2, "an action is written"),
    "infinite threshold": (f"sequence\n    front < 1e999\n    {ACTION}\n", 2, "finite"),
    "infinite speed": ("sequence\n    action speed=1e999 yaw=0\n", 2, "finite"),
    "second root": (f"sequence\n    {ACTION}\nselector\n", 3, "a second root"),
    "second root leaf": (f"sequence\n    {ACTION}\n{ACTION}\n", 3, "a second root"),
    "indented root": (f"    sequence\n        {ACTION}\n", 1, "the root must not be indented"),
    "leaf root": (f"{ACTION}\n", 1, "the root must be a sequence or a selector"),
    "tab indentation": (f"sequence\n\t{ACTION}\n", 2, "tabs are not allowed"),
    "tab after spaces": (f"sequence\n    \t{ACTION}\n", 2, "tabs are not allowed"),
    "text after composite": (f"sequence now\n    {ACTION}\n", 1, "unexpected text after 'sequence'"),
    "text after selector": (f"selector\n    selector 2\n        {ACTION}\n", 2, "unexpected text after 'selector'"),
    "text after action": ("sequence\n    action speed=0.1 yaw=0.0 now\n", 2, "an action is written"),
    "text after condition": (f"sequence\n    front < 0.1 m\n    {ACTION}\n", 2, "a condition is written"),
}


@pytest.mark.parametrize("case", sorted(MALFORMED))
def test_malformed_file_is_refused_with_file_line_and_reason(tmp_path, case):
    text, line, reason = MALFORMED[case]
    path = tmp_path / "bad.bt"
    path.write_text(text)
    with pytest.raises(GebtError) as err:
        T.load_tree(path)
    message = str(err.value)
    assert message.startswith(f"{path}:{line}: "), message
    assert reason in message
    assert "\n" not in message


@pytest.mark.parametrize("text", ["", "\n\n   \n", "# only a comment\n    # another\n"])
def test_empty_file_is_refused(tmp_path, text):
    path = tmp_path / "empty.bt"
    path.write_text(text)
    with pytest.raises(GebtError, match=rf"^{path}: the file holds no tree \(it is empty or only comments\)$"):
        T.load_tree(path)


def test_parse_tree_names_its_source():
    with pytest.raises(GebtError, match=r"^here.bt:2: unknown sensor 'up'"):
        T.parse_tree("sequence\n    up < 1\n", source="here.bt")


def test_missing_and_binary_files_are_refused(tmp_path):
    with pytest.raises(GebtError, match="no such tree file .*baseline"):
        T.load_tree(tmp_path / "nope.bt")
    binary = tmp_path / "bin.bt"
    binary.write_bytes(b"\xff\xfe\x00\x81")
    with pytest.raises(GebtError, match="not a text file"):
        T.load_tree(binary)


def test_format_refuses_a_sensor_the_set_does_not_have():
    with pytest.raises(GebtError, match="sensor 7"):
        T.format_tree(Sequence((Condition(7, "<", 0.1),)))
