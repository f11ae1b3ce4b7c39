"""Small things a new user meets: errors that point at the fix, one-line reprs, the task as a keyword."""

import pytest

import gebt
from gebt.errors import GebtError
from gebt.export import from_btcpp, to_btcpp
from gebt.sensors import EXPLORATION, WALL_FOLLOWING
from gebt.simulation import fly


def test_a_navigation_tree_read_as_wall_following_points_at_the_task():
    nav = gebt.load_tree("baseline", task="navigation")
    assert nav == gebt.load_tree("baseline", EXPLORATION) and nav != gebt.load_tree("baseline")
    xml = to_btcpp(nav, EXPLORATION)
    with pytest.raises(GebtError, match="unknown sensor 'wall_direction'.*--task navigation"):
        from_btcpp(xml, WALL_FOLLOWING)
    assert from_btcpp(xml, EXPLORATION) == nav


def test_robustness_tells_a_preset_from_a_sweep_file(tmp_path):
    from gebt.robustness import robustness

    with pytest.raises(GebtError, match="a preset, not a sweep file; give --preset crazyflie"):
        robustness(["baseline"], maps=1, duration=1.0, perturb="crazyflie")
    (tmp_path / "gap.toml").write_text("command_latency = 2\n")
    with pytest.raises(GebtError, match="go under \\[combined\\]"):
        robustness(["baseline"], maps=1, duration=1.0, perturb=tmp_path / "gap.toml")


def test_an_episode_prints_as_one_line():
    text = repr(fly("sgba", 3, task="navigation", duration=2.0))
    assert "\n" not in text and text.startswith("Episode('sgba' on nine-rooms seed 3, 40 ticks")
