"""Domain-randomised evolution (`gebt evolve --randomize`): the ranges reach every training episode, config.toml
records them, resume is bit-identical, old runs keep their digest, bad ranges are refused in one line."""

import tomllib

import pytest
from click.testing import CliRunner

from gebt import EvolveConfig, evolve
from gebt.cli import main
from gebt.errors import GebtError
from gebt.sim.perturb import resolve

from test_interrupts import ARGS, interrupt_and_resume, straight_run

RANDOM = [*ARGS, "--randomize", "crazyflie"]


@pytest.fixture(scope="module")
def straight_random(tmp_path_factory):
    return straight_run(tmp_path_factory.mktemp("straight_random"), RANDOM)


@pytest.mark.parametrize("phase,n,sig", [("kernel", 5, "INT"), ("checkpoint", 2, "KILL")])
def test_an_interrupted_randomised_run_resumes_bit_identical(tmp_path, straight_random, phase, n, sig):
    interrupt_and_resume(tmp_path / "run", RANDOM, phase, n, sig, straight_random)


def test_config_records_the_ranges_and_the_episodes_fly_them(tmp_path):
    r = CliRunner().invoke(main, ["evolve", "--population", "6", "--generations", "3", "--duration", "8", "-q",
                                  "--randomize", "crazyflie", "-o", str(tmp_path / "r")])
    assert r.exit_code == 0, r.output
    text = tomllib.loads((tmp_path / "r" / "config.toml").read_text())["evolve"]["randomize"]
    assert "command_latency=2:5" in text and resolve(text) == resolve("crazyflie")
    # the same run from the recorded config (a file with a preset name gives the same ranges)
    cfg = EvolveConfig.from_toml(tmp_path / "r" / "config.toml")
    again = evolve(cfg)
    nominal = evolve(cfg, randomize="")
    assert [row["max"] for row in again.logbook] == pytest.approx(
        [float(line.split(",")[4]) for line in (tmp_path / "r" / "logbook.csv").read_text().splitlines()[1:]])
    assert [row["max"] for row in again.logbook] != [row["max"] for row in nominal.logbook]


def test_a_randomised_config_has_its_own_digest_and_a_nominal_one_keeps_the_old():
    plain = EvolveConfig(population=8)
    assert EvolveConfig(population=8, randomize="").validate().digest() == plain.digest()
    assert EvolveConfig(population=8, randomize="none").validate().digest() == plain.digest()
    assert EvolveConfig(population=8, randomize="crazyflie").validate().digest() != plain.digest()
    a = EvolveConfig(population=8, randomize="crazyflie").validate()
    b = EvolveConfig(population=8, randomize=a.randomize).validate()
    assert a.randomize == b.randomize and a.digest() == b.digest()


def test_bad_randomisation_is_refused_in_one_line(tmp_path):
    bad = tmp_path / "bad.toml"
    bad.write_text("ranger_dropout = [0.3, 0.1]\n")
    for spec, words in ((str(bad), "'ranger_dropout' range [0.3, 0.1] has lo > hi"),
                        ("crazyfly", "unknown perturbation 'crazyfly'"),
                        ("command_latency=0:30", "'command_latency' must be in [0, 20] ticks")):
        r = CliRunner().invoke(main, ["evolve", "--population", "4", "--generations", "2", "-q", "--randomize", spec,
                                      "-o", str(tmp_path / "run")])
        assert r.exit_code == 2 and r.output.startswith("error: --randomize is not valid") and words in r.output
        assert len(r.output.strip().splitlines()) == 1 and not (tmp_path / "run").exists()
    with pytest.raises(GebtError, match="randomize is not valid"):
        evolve(population=4, generations=2, randomize={"k_r": 100.0})


def test_a_randomised_navigation_run():
    opts = dict(task="navigation", population=4, generations=2, duration=10.0, init="random")
    randomised, nominal = evolve(randomize="crazyflie", **opts), evolve(**opts)
    assert [r["max"] for r in randomised.logbook] != [r["max"] for r in nominal.logbook]
    assert [r["max"] for r in evolve(randomize="crazyflie", **opts).logbook] == [r["max"] for r in randomised.logbook]
