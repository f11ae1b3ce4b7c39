"""Small things a new user meets: errors that point at the fix, one-line reprs, the task as a keyword."""

import pytest

import gebt
from gebt.errors import GebtError
from gebt.export import from_btcpp, to_btcpp
from gebt.sensors import EXPLORATION, WALL_FOLLOWING
from gebt.sim.simulation import fly


def test_a_navigation_tree_read_as_wall_following_points_at_the_task():
    assert gebt.load_tree("baseline", task="navigation") == gebt.load_tree("baseline", EXPLORATION) != \
        gebt.load_tree("baseline")
    # the navigation baseline reads only the four sensors both tasks share; a tree that reads wall_direction
    nav = gebt.parse_tree("selector\n    sequence\n        wall_direction > 0.0\n"
                          "        action speed=0.3 yaw=0.5\n", EXPLORATION)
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


@pytest.mark.parametrize("text, problem", [("", "is empty"), ('population = 4\n', "has no [evolve] table"),
                                           ('[evolve]\ntask = "navigation"\n', "lacks population, generations, seed")])
def test_a_damaged_run_config_is_named_by_every_command(tmp_path, text, problem):
    """A run folder whose config.toml was emptied or cut is refused as damaged, not read as the defaults (which
    would call its checkpoint foreign, or fly its navigation tree in wall-following)."""
    from click.testing import CliRunner

    from gebt.cli import main
    from gebt.evolution import EvolveConfig

    run = tmp_path / "run"
    gebt.evolve(EvolveConfig(task="navigation", population=4, generations=2, duration=2.0), run)
    (run / "config.toml").write_text(text)
    before = {p: p.read_bytes() for p in run.rglob("*") if p.is_file()}
    for args in (["evolve", "--resume", run], ["simulate", run, "-o", tmp_path / "sim"],
                 ["compare", run, "--maps", 2, "-o", tmp_path / "cmp"], ["report", run], ["show", run]):
        r = CliRunner().invoke(main, [str(a) for a in args])
        assert r.exit_code == 2 and r.stderr.count("\n") == 1, (args, r.output)
        assert f"config.toml: {problem}" in r.stderr and "the run folder is damaged" in r.stderr, r.stderr
    assert {p: p.read_bytes() for p in run.rglob("*") if p.is_file()} == before
    assert not (tmp_path / "sim").exists() and not (tmp_path / "cmp").exists()
