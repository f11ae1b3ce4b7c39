"""`gebt evolve` and `gebt plot-evolution` end to end, on the real kernel with short episodes."""


import pytest
from click.testing import CliRunner

from gebt.cli import main

SMALL = ["--population", "6", "--generations", "3", "--duration", "5", "--checkpoint-every", "2", "-q"]


def run(*args):
    return CliRunner().invoke(main, list(args), catch_exceptions=False)


def test_evolve_writes_a_run_and_is_the_same_on_one_or_two_threads(tmp_path):
    one = run("evolve", *SMALL, "--seed", "7", "--threads", "1", "-o", str(tmp_path / "one"))
    assert one.exit_code == 0, one.output
    two = run("evolve", *SMALL, "--seed", "7", "--threads", "2", "-o", str(tmp_path / "two"))
    assert two.exit_code == 0, two.output
    for name in ("logbook.csv", "best.bt", "config.toml", "result.json"):
        assert (tmp_path / "one" / name).read_bytes() == (tmp_path / "two" / name).read_bytes(), name
    for name in ("fitness.png", "best.png", "timing.csv", "checkpoint.json"):
        assert (tmp_path / "one" / name).stat().st_size > 0
    assert "best fitness" in one.output
    fig = tmp_path / "fig3.png"
    plotted = run("plot-evolution", str(tmp_path / "one"), str(tmp_path / "two"), "-o", str(fig))
    assert plotted.exit_code == 0 and fig.stat().st_size > 0


def test_config_file_and_command_line_combine(tmp_path):
    cfg = tmp_path / "c.toml"
    cfg.write_text("population = 4\ngenerations = 2\nduration = 3.0\nseed = 5\n")
    result = run("evolve", "--config", str(cfg), "--generations", "3", "-q", "-o", str(tmp_path / "r"))
    assert result.exit_code == 0, result.output
    written = (tmp_path / "r" / "config.toml").read_text()
    assert "population = 4" in written and "generations = 3" in written and "seed = 5" in written
    again = run("evolve", "--config", str(tmp_path / "r" / "config.toml"), "-q", "-o", str(tmp_path / "r2"))
    assert again.exit_code == 0
    assert (tmp_path / "r" / "logbook.csv").read_bytes() == (tmp_path / "r2" / "logbook.csv").read_bytes()


@pytest.mark.parametrize("args, message", [
    (["--population", "1"], "'--population': 1 is not in the range x>=2"),
    (["--crossover-prob", "1.5"], "'--crossover-prob': 1.5 is not in the range 0<=x<=1"),
    (["--genome-bits", "4"], "shorter than one 8-bit codon"),
    (["--task", "juggling"], "'--task': 'juggling' is not one of 'wall-following', 'navigation'"),
    (["--checkpoint-every", "0"], "'--checkpoint-every': 0 is not in the range x>=1"),
    (["--elitism", "500"], "--elitism must be 0 to population - 1 (99), not 500"),
    (["--tournament-size", "101"], "--tournament-size must be 1 to population (100), not 101"),
    (["--config", "missing.toml"], "no such config file"),
])
def test_impossible_options_exit_2_with_one_line_naming_the_flag(tmp_path, args, message):
    result = CliRunner().invoke(main, ["evolve", *args, "-q", "-o", str(tmp_path / "r")])
    assert result.exit_code == 2
    assert result.stderr.count("\n") == 1 and result.stderr.startswith("error: ")
    assert message in result.output and "Traceback" not in result.output
    assert not (tmp_path / "r").exists()


def test_max_nodes_error_names_only_max_nodes_and_a_config_file_error_names_the_setting(tmp_path):
    result = CliRunner().invoke(main, ["evolve", "--max-nodes", "0", "-q", "-o", str(tmp_path / "r")])
    assert result.exit_code == 2 and "'--max-nodes'" in result.stderr and "wraps" not in result.stderr
    (tmp_path / "c.toml").write_text("[evolve]\ncheckpoint_every = 0\n")
    result = CliRunner().invoke(main, ["evolve", "--config", str(tmp_path / "c.toml"), "-q", "-o", str(tmp_path / "r")])
    assert result.exit_code == 2 and "checkpoint every must be at least 1" in result.stderr


def test_help_lists_the_choices():
    text = CliRunner().invoke(main, ["evolve", "--help"]).output
    for choices in ("[wall-following|navigation]", "[baseline|random]", "[last|validate]"):
        assert choices in text


def test_every_setting_is_an_evolve_option_made_from_its_fields_metadata():
    import dataclasses

    from gebt.evolution import EvolveConfig

    command = main.get_command(None, "evolve")
    options = {p.name: p for p in command.params}
    for fld in dataclasses.fields(EvolveConfig):
        option = options[fld.name]  # one field, one option, nothing else to edit
        assert option.help.startswith(fld.metadata["help"]), fld.name
        low = fld.metadata.get("min")
        if low is not None and not isinstance(fld.default, bool):  # its bound reaches the flag alone
            flag = "--" + fld.name.replace("_", "-")
            below = low if fld.metadata.get("min_open") else low - 1
            result = CliRunner().invoke(main, ["evolve", flag, str(below), "-q", "-o", "/nonexistent/r"])
            assert result.exit_code == 2 and f"'{flag}'" in result.stderr, (flag, result.output)
    names = [f.name for f in dataclasses.fields(EvolveConfig)]
    assert [p.name for p in command.params][:len(names)] == names  # --help in the config's order


def test_a_coarse_codon_grid_warns_that_the_baseline_is_rounded(tmp_path):
    args = ["evolve", "--population", "4", "--generations", "1", "--duration", "2", "-q"]
    coarse = CliRunner().invoke(main, [*args, "--codon-bits", "3", "-o", str(tmp_path / "c")])
    assert coarse.exit_code == 0, coarse.output
    (warning,) = [line for line in coarse.stderr.splitlines() if line.startswith("warning:")]
    assert "3-bit codon grid rounds 19 of the baseline's nodes (front < 0.15 -> front < 0.0;" in warning
    start = tmp_path / "c" / "generations" / "gen_0000.bt"
    assert str(start) in warning
    assert "front < 0.0" in start.read_text()  # the tree generation 0 really flew
    fine = CliRunner().invoke(main, [*args, "-o", str(tmp_path / "f")])
    assert fine.exit_code == 0 and "warning" not in fine.stderr


def test_resume_takes_no_other_settings_and_refuses_foreign_folders(tmp_path):
    (tmp_path / "junk").mkdir()
    (tmp_path / "junk" / "x.txt").write_text("x")
    result = CliRunner().invoke(main, ["evolve", "--resume", str(tmp_path / "junk")])
    assert result.exit_code == 2 and "not a gebt run folder" in result.output
    result = CliRunner().invoke(main, ["evolve", "--resume", str(tmp_path / "junk"), "--population", "5"])
    assert result.exit_code == 2 and "--resume takes every setting" in result.output
    result = CliRunner().invoke(main, ["evolve", *SMALL, "-o", str(tmp_path / "junk")])
    assert result.exit_code == 2 and "not empty" in result.output


def test_settings_the_simulator_refuses_leave_no_folder_behind(tmp_path):
    for args, message in ((["--dt", "0.2"], "time step"), (["--duration", "0.01"], "shorter than one"),
                          (["--threads", "99"], "threads must be"), (["--genome-bits", "16"], "baseline")):
        result = CliRunner().invoke(main, ["evolve", *args, "-q", "-o", str(tmp_path / "r")])
        assert result.exit_code == 2 and message in result.output, (args, result.output)
        assert not (tmp_path / "r").exists()


def test_simulate_flies_a_run_folder(tmp_path):
    assert run("evolve", *SMALL, "-o", str(tmp_path / "run")).exit_code == 0
    result = run("simulate", str(tmp_path / "run"), "--duration", "2", "-o", str(tmp_path / "sim"))
    assert result.exit_code == 0 and (tmp_path / "sim" / "metrics.json").is_file()


def test_plot_evolution_refuses_bad_suffix_and_foreign_logbooks(tmp_path):
    (tmp_path / "junk").mkdir()
    (tmp_path / "junk" / "logbook.csv").write_text("a,b\n1,2\n")
    result = CliRunner().invoke(main, ["plot-evolution", str(tmp_path / "junk"), "-o", str(tmp_path / "f.png")])
    assert result.exit_code == 2 and "not a gebt logbook" in result.output
    result = CliRunner().invoke(main, ["plot-evolution", str(tmp_path / "junk"), "-o", str(tmp_path / "f.txt")])
    assert result.exit_code == 2 and ".png, .svg or .pdf" in result.output


def test_library_run_gives_back_the_callers_random_state():
    import random

    import gebt

    random.seed(123)
    expected = random.random()
    random.seed(123)
    gebt.evolve(population=4, generations=2, duration=1.0, seed=3)
    assert random.random() == expected


def test_resume_of_a_run_stopped_before_its_first_checkpoint_starts_it_again(tmp_path):
    out = tmp_path / "r"
    assert run("evolve", *SMALL, "-o", str(out)).exit_code == 0
    reference = (out / "logbook.csv").read_bytes()
    for name in ("checkpoint.json", "logbook.csv", "best.bt", "result.json"):
        (out / name).unlink()
    assert run("evolve", "--resume", str(out), "-q").exit_code == 0
    assert (out / "logbook.csv").read_bytes() == reference


def test_progress_bar_shows_unless_quiet(tmp_path):
    args = ["evolve", "--population", "4", "--generations", "3", "--duration", "2"]
    loud = run(*args, "-o", str(tmp_path / "loud"))
    assert loud.exit_code == 0 and "generation 3/3" in loud.output and "best" in loud.output
    quiet = run(*args, "-q", "-o", str(tmp_path / "quiet"))
    assert quiet.exit_code == 0 and "3/3" not in quiet.output


def test_first_run_says_it_compiles_and_how_long_it_took(tmp_path, monkeypatch):
    import gebt.sim.simulation

    monkeypatch.setattr(gebt.sim.simulation, "kernels_cached", lambda *args, **kwargs: False)
    r = run("evolve", "--population", "4", "--generations", "2", "--duration", "2", "-o", str(tmp_path / "r"))
    assert r.exit_code == 0
    assert "compiling the simulator (first run only" in r.output
    assert "compiled the simulator in" in r.output and "cache for later runs" in r.output


def test_kernels_cached_tells_an_empty_numba_cache_from_a_warm_one(tmp_path):
    import os
    import subprocess
    import sys

    from gebt.sim.simulation import kernels_cached, simulate

    simulate(["baseline"], [0], duration=0.1)
    assert kernels_cached()
    probe = "from gebt.sim.simulation import kernels_cached; print(kernels_cached())"
    cold = subprocess.run([sys.executable, "-c", probe], capture_output=True, text=True,
                          env={**os.environ, "NUMBA_CACHE_DIR": str(tmp_path / "empty")})
    assert cold.stdout.strip() == "False", cold.stderr


def test_resume_of_a_missing_folder_says_no_such_run_folder(tmp_path):
    r = CliRunner().invoke(main, ["evolve", "--resume", str(tmp_path / "nope")])
    assert r.exit_code == 2 and r.output.strip() == f"error: {tmp_path / 'nope'}: no such run folder"


def test_tree_commands_take_a_run_folder_as_its_best_tree(tmp_path):
    from gebt import trees as T

    run = tmp_path / "myrun"
    assert CliRunner().invoke(main, ["evolve", *SMALL, "-o", str(run)]).exit_code == 0
    best = T.load_tree(run / "best.bt")
    assert T.load_tree(run) == best and T.load_tree(run).name == "myrun"
    shown = CliRunner().invoke(main, ["show", str(run)])
    assert shown.exit_code == 0 and T.format_tree(best) in shown.stdout
    for args in (["encode", str(run)], ["export", str(run), "--to", "dot"], ["transform", str(run)]):
        r = CliRunner().invoke(main, args)
        assert r.exit_code == 0 and r.stdout.strip(), (args, r.output)
    (tmp_path / "empty").mkdir()
    r = CliRunner().invoke(main, ["show", str(tmp_path / "empty")])
    assert r.exit_code == 2 and "must be an evolve run folder with a best.bt" in r.output


def test_sensors_is_a_choice_of_the_tasks_sets_and_another_tasks_set_names_its_task(tmp_path):
    r = run("evolve", "--sensors", "nope", "-q", "-o", str(tmp_path / "a"))
    assert r.exit_code == 2 and "'wall-following', 'exploration', 'extended'" in r.output
    r = run("evolve", "--sensors", "extended", "-q", "-o", str(tmp_path / "b"))
    assert r.exit_code == 2 and r.output.strip().endswith("extended is a sensor set of the navigation task (--task)")
    assert not (tmp_path / "a").exists() and not (tmp_path / "b").exists()
