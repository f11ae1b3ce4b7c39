"""Behavior-tree traces: the traced tick agrees with the reference tick and a recursive status recorder, a
traced flight's re-ticked commands equal the kernel's every tick, and `gebt simulate TREE --trace` writes it."""

import csv

import matplotlib.pyplot as plt
import numpy as np
import pytest
from click.testing import CliRunner

from gebt import trees as T
from gebt.cli import main
from gebt.errors import GebtError
from gebt.views.plots import trajectory_figure
from gebt.sim.simulation import fly
from gebt.sim.trace import FAILURE, IDLE, INITIAL, SUCCESS, sensor_rows, trace_episode, trace_tree
from test_compile import ODD  # a tree with empty composites
from helpers import random_trees


def recorded_tick(tree, sensors, command):
    """The tick contract written recursively, noting each ticked node's result and the last action."""
    index = {id(node): i for i, (node, _) in enumerate(T.walk(tree))}
    status = [IDLE] * len(index)
    last = [None]

    def tick(node):
        if isinstance(node, T.Sequence):
            ok = all(tick(c) for c in node.children)
        elif isinstance(node, T.Selector):
            ok = any(tick(c) for c in node.children)
        else:
            ok = node.tick(sensors, command)
            if isinstance(node, T.Action):
                last[0] = index[id(node)]
        status[index[id(node)]] = SUCCESS if ok else FAILURE
        return ok

    tick(tree)
    return status, last[0]


def sensor_stream(tree, n, rng):
    """Random readings, a third of them exactly on one of the tree's thresholds."""
    thresholds = [node.threshold for node, _ in T.walk(tree) if isinstance(node, T.Condition)] or [0.0]
    rows = rng.uniform(-1.3, 2.6, (n, 4))
    on = rng.random((n, 4)) < 0.33
    rows[on] = rng.choice(thresholds, on.sum())
    return rows


def test_traced_tick_matches_the_reference_tick_and_statuses():
    rng = np.random.default_rng(5)
    for tree in random_trees(40, 2) + [T.load_tree("baseline"), ODD, T.Selector(), T.Sequence()]:
        rows = sensor_stream(tree, 60, rng)
        tr = trace_tree(tree, rows)
        command, writer = [0.0, 0.0], -1
        for k, row in enumerate(rows):
            status, last = recorded_tick(tree, row.tolist(), command)
            writer = writer if last is None else last
            assert tr.status[k].tolist() == status
            assert tuple(tr.command[k]) == tuple(command)
            previous = T.Command(*tr.command[k - 1]) if k else T.Command()
            assert T.tick(tree, row, previous) == tuple(command)
            assert tr.writer[k] == writer


def test_the_writer_and_its_codes_name_the_action_in_force():
    tree = T.parse_tree("selector\n    sequence\n        front < 0.5\n        action speed=0.1 yaw=1.0\n"
                        "    left > 2.0\n")
    tr = trace_tree(tree, [[1.0, 0, 0, 0], [0.2, 0, 0, 0], [1.0, 0, 0, 0], [1.0, 3.0, 0, 0]])
    assert tr.writer.tolist() == [-1, 3, 3, 3]  # the command holds after the action stops running
    codes, names = tr.action_codes()
    assert names == ("n3 action speed=0.1 yaw=1.0", INITIAL) and codes.tolist() == [1, 0, 0, 0]
    assert tr.status[3].tolist() == [SUCCESS, FAILURE, FAILURE, IDLE, SUCCESS]
    with pytest.raises(GebtError, match="beyond the 1 columns"):
        trace_tree(tree, [[1.0]])


def test_sensor_rows_derive_d_left_as_the_kernel_does():
    left = np.arange(15, dtype=float) ** 2
    rows = sensor_rows("wall-following", left * 0, left, left * 0)
    assert rows[:, 3].tolist() == [left[k] - left[max(0, k - 10)] for k in range(15)]


@pytest.mark.parametrize("sigma", [0.0, 0.02, 0.1])
def test_a_traced_flight_re_ticks_to_the_recorded_commands_every_tick(sigma):
    for i, tree in enumerate(random_trees(6, 7) + [T.load_tree("baseline"), ODD]):
        ep = fly(tree, i, duration=30.0, sensor_noise=sigma, noise_seed=i, trace=True)
        assert np.array_equal(ep.trace.command, np.column_stack([ep["cmd_u"], ep["cmd_r"]]))
        codes, names = ep.trace.action_codes()
        assert np.array_equal(ep["action"], codes) and ep.labels["action"] == names
        # the same flight untraced is the same flight
        plain = fly(tree, i, duration=30.0, sensor_noise=sigma, noise_seed=i)
        assert np.array_equal(plain.trajectory, ep.trajectory[:, :-1])


def test_the_check_catches_a_trace_of_another_tree():
    ep = fly("baseline", 2, duration=20.0)
    other = T.parse_tree("selector\n    action speed=0.2 yaw=0.0\n")
    with pytest.raises(GebtError, match="re-ticking the tree"):
        trace_episode(ep, other)


def test_cli_simulate_tree_trace(tmp_path):
    out = tmp_path / "o"
    r = CliRunner().invoke(main, ["simulate", "baseline", "--map-seed", "1", "--duration", "20", "--trace",
                                  "--crash", "block", "-o", str(out)])  # flies on after its crash: 400 rows
    assert r.exit_code == 0, r.output
    assert "trace.csv" in r.output
    rows = list(csv.reader((out / "trace.csv").open()))
    ep = fly("baseline", 1, duration=20.0, trace=True, crash="block")
    assert rows[0][:4] == ["t", "speed", "yaw", "action"] and rows[0][4:] == ep.trace.labels()
    assert len(rows) == 1 + 400
    letters = {"": IDLE, "S": SUCCESS, "F": FAILURE}
    assert [[letters[c] for c in row[4:]] for row in rows[1:]] == ep.trace.status.tolist()
    traj = list(csv.DictReader((out / "trajectory.csv").open()))
    assert [row["action"] for row in traj] == [ep.labels["action"][c] for c in ep["action"].astype(int)]
    fig = trajectory_figure(ep, by_state="action")
    legend = {t.get_text().split(" (")[0] for t in fig.axes[0].get_legend().get_texts()}
    plt.close(fig)
    assert {row["action"] for row in traj} <= legend


@pytest.fixture(scope="module")
def evolved_trees(tmp_path_factory):
    """Per task the best tree of a small evolved run: mutated from the baseline, it has many actions in use."""
    root = tmp_path_factory.mktemp("evolved")
    out = {}
    for task, duration in (("wall-following", 60), ("navigation", 120)):
        r = CliRunner().invoke(main, ["evolve", "--task", task, "--population", "30", "--generations", "15",
                                      "--duration", str(duration), "-o", str(root / task)])
        assert r.exit_code == 0, r.output
        out[task] = root / task
    return out


@pytest.mark.parametrize("task", ["wall-following", "navigation"])
def test_the_trace_figure_of_an_evolved_tree_keeps_its_key_and_map_whole(evolved_trees, task, tmp_path):
    from figure_checks import checked_figures, renderer_of

    with checked_figures() as checked:  # every warning an error: "Tight layout not applied" among them
        for traced in (["--trace"], []):
            r = CliRunner().invoke(main, ["simulate", str(evolved_trees[task]), "--task", task, "--map-seed", "3",
                                          *traced, "-o", str(tmp_path / str(bool(traced)))])
            assert r.exception is None or isinstance(r.exception, SystemExit), r.exception
    fig = checked.figures[tmp_path / "True" / "trajectory.png"]
    ax = fig.axes[0]
    legend = ax.get_legend()
    actions = [t.get_text() for t in legend.get_texts() if t.get_text().startswith("n")]
    assert len(actions) >= 4  # a tree of many actions, the case that spilled
    renderer = renderer_of(fig)
    key, area = legend.get_window_extent(renderer), ax.get_window_extent(renderer)
    assert 0 <= key.x0 and key.x1 <= fig.bbox.width and key.y1 <= area.y0  # under the map, inside the figure
    # the map keeps the figure's width (the figure grows with the key instead of the map shrinking)
    assert area.width >= 0.75 * fig.bbox.width
