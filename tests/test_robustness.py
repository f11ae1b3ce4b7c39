"""`gebt robustness` and gebt.robustness: the sweep's conditions, fitness kept against the simulator's own
figures, the files, the CLI, and refusals in one line."""

import json

import numpy as np
import pytest
from click.testing import CliRunner

import gebt
from gebt.cli import main
from gebt.errors import GebtError
from gebt.robustness import preset_sweep, read_sweep
from gebt.sim.simulation import simulate

SWEEP = """scales = [0.5, 1.0]
[sweep]
command_latency = [0, 3]
ranger_dropout = [0.1]
[combined]
command_latency = [1, 3]
yaw_gain = 0.6
"""


@pytest.fixture(scope="module")
def sweep_file(tmp_path_factory):
    f = tmp_path_factory.mktemp("sweep") / "gap.toml"
    f.write_text(SWEEP)
    return f


@pytest.fixture(scope="module")
def result(sweep_file):
    return gebt.robustness(["baseline", "sgba"], maps=3, perturb=sweep_file, duration=20.0)


def test_the_sweep_flies_each_condition_as_simulate_does(result):
    labels = [(c.parameter, c.size) for c in result.conditions]
    assert labels == [("nominal", 0.0), ("command_latency", 0.0), ("command_latency", 3.0),
                      ("ranger_dropout", 0.1), ("combined", 0.5), ("combined", 1.0)]
    nominal = simulate(["baseline", "sgba"], range(3), duration=20.0)
    np.testing.assert_array_equal(result.fitness[0], nominal.fitness)
    np.testing.assert_array_equal(result.fitness[1], nominal.fitness)  # latency 0 is the nominal flight
    full = simulate(["baseline", "sgba"], range(3), duration=20.0,
                    perturb={"command_latency": [1, 3], "yaw_gain": 0.6})
    np.testing.assert_array_equal(result.fitness[5], full.fitness)
    np.testing.assert_array_equal(result.collisions[5], full.collisions)
    half = simulate(["baseline"], range(3), duration=20.0, perturb={"command_latency": [1, 2], "yaw_gain": 0.8})
    np.testing.assert_allclose(result.fitness[4, :1], half.fitness)  # halfway: latency 0.5..1.5 -> 1..2
    kept = full.fitness[0].mean() / nominal.fitness[0].mean()
    assert result.kept("baseline", "combined", 1.0) == pytest.approx(kept)
    summary = result.summary["controllers"]["baseline"]
    assert summary["combined"][-1]["fitness_kept"] == pytest.approx(kept)
    assert summary["command_latency"][0]["fitness_kept"] == 1.0
    assert summary["ranger_dropout"][0]["mean_collisions"] == result.collisions[3, 0].mean()


def test_the_files(result, tmp_path):
    paths = result.write(tmp_path / "r")
    assert sorted(p.name for p in paths) == ["collisions.png", "fitness_kept.png", "results.csv", "summary.json"]
    rows = (tmp_path / "r" / "results.csv").read_text().splitlines()
    assert rows[0] == "perturbation,size,controller,map_seed,fitness,collisions"
    assert len(rows) == 1 + 6 * 2 * 3
    summary = json.loads((tmp_path / "r" / "summary.json").read_text())
    assert summary["sweep"]["combined"]["perturbation"] == {"command_latency": [1, 3], "yaw_gain": 0.6}
    assert summary["settings"]["maps"] == 3
    assert repr(result).startswith("Robustness(2 controllers x 6 perturbations x 3 maps; fitness kept under gap")


def test_the_preset_sweep_covers_every_parameter_it_perturbs():
    sweep = preset_sweep("crazyflie")
    assert set(sweep.singles) == set(gebt.sim.perturb.resolve("crazyflie").changed())
    assert sweep.combined == gebt.sim.perturb.resolve("crazyflie")


def test_the_cli_writes_the_study_and_prints_the_table(sweep_file, tmp_path):
    r = CliRunner().invoke(main, ["robustness", "baseline", "sgba", "--maps", "2", "--duration", "10",
                                  "--perturb", str(sweep_file), "-o", str(tmp_path / "out")])
    assert r.exit_code == 0, r.output
    assert "kept under gap" in r.output and "baseline" in r.output
    assert (tmp_path / "out" / "fitness_kept.png").stat().st_size > 1000


def test_the_navigation_task(sweep_file, tmp_path):
    r = CliRunner().invoke(main, ["robustness", "sgba", "--task", "navigation", "--maps", "2", "--duration", "20",
                                  "--perturb", str(sweep_file), "-o", str(tmp_path / "nav")])
    assert r.exit_code == 0, r.output
    summary = json.loads((tmp_path / "nav" / "summary.json").read_text())
    assert summary["settings"]["task"] == "navigation"
    nominal = simulate(["sgba"], range(2), task="navigation", duration=20.0)
    assert summary["controllers"]["sgba"]["nominal_fitness"] == nominal.fitness.mean()
    late = simulate(["sgba"], range(2), task="navigation", duration=20.0, perturb={"command_latency": 3})
    assert summary["controllers"]["sgba"]["command_latency"][1]["mean_fitness"] == late.fitness.mean()


@pytest.mark.parametrize("text, words", [
    ("[sweep]\nyaw_gian = [1.0]\n", "unknown perturbation 'yaw_gian'"),
    ("[sweep]\nyaw_gain = 1.0\n", "'yaw_gain' takes a list of sizes"),
    ("[sweep]\nranger_dropout = [0.1, 2.0]\n", "'ranger_dropout' must be in [0, 1]"),
    ("[combined]\nk_v = [3.0, 1.0]\n", "'k_v' range [3, 1] has lo > hi"),
    ("[sweep]\nk_r = [40.0]\n", "'k_r' of 40/s with a 0.05 s tick overshoots"),
    ("scales = [0.5]\n", "nothing to sweep"),
    ("[sweeps]\n", "'sweeps' is not part of a sweep file"),
])
def test_bad_sweeps_are_refused_in_one_line(tmp_path, text, words):
    f = tmp_path / "bad.toml"
    f.write_text(text)
    r = CliRunner().invoke(main, ["robustness", "baseline", "--maps", "1", "--duration", "1", "--perturb", str(f),
                                  "-o", str(tmp_path / "out")])
    assert r.exit_code == 2 and words in r.output and len(r.output.strip().splitlines()) == 1, r.output
    assert r.output.startswith("error:") and not (tmp_path / "out").exists()


def test_a_file_and_a_preset_together_or_an_unknown_preset_are_refused(sweep_file):
    with pytest.raises(GebtError, match="not both"):
        gebt.robustness(["baseline"], maps=1, perturb=sweep_file, preset="crazyflie")
    with pytest.raises(GebtError, match="unknown preset 'crazyfly'"):
        gebt.robustness(["baseline"], maps=1, preset="crazyfly")
    assert read_sweep(sweep_file).scales == (0.5, 1.0)


def test_every_panel_names_its_parameter_and_unit(result):
    from figure_checks import assert_readable

    from gebt.views.plots import PERTURBATION_TITLES, perturbation_axis_label, plt

    for name, fig in result.figures().items():
        assert_readable(fig, name)
        panels = [ax for ax in fig.axes if ax.axison]
        assert [(ax.get_title(), ax.get_xlabel()) for ax in panels] == [
            ("command latency", "command_latency (ticks)"),
            ("ranger dropout", "ranger_dropout (probability per reading)"),
            ("gap: all at once", "scale (0 nominal, 1 the gap ranges)")]
        plt.close(fig)
    # every parameter a sweep may name has a title and a unit on its axis, "k v" none
    for p in gebt.sim.perturb.PARAMS:
        assert PERTURBATION_TITLES[p.name] and "_" not in PERTURBATION_TITLES[p.name]
        assert perturbation_axis_label(p.name).startswith(f"{p.name} (") and "()" not in perturbation_axis_label(p.name)
    assert perturbation_axis_label("k_v") == "k_v (1/s)" and PERTURBATION_TITLES["k_v"] == "speed response constant"
