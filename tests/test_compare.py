"""Held-out comparisons, trajectories and run reports (gebt.comparison, gebt.views.report, their CLI commands)."""

import base64
import csv
import json
import re
import warnings

import numpy as np
import pytest

import gebt
from gebt.errors import GebtError
from helpers import run

SPIN = "selector\n    sequence\n        front > -1.0\n        action speed=0.0 yaw=2.0\n"
PNG = b"\x89PNG\r\n\x1a\n"
FAST = dict(maps=6, duration=15.0, n_resamples=20_000)


@pytest.fixture
def spin(tmp_path):
    path = tmp_path / "spin.bt"
    path.write_text(SPIN)
    return path


def _fake_run(directory, best_text=SPIN, logbook=None):
    """A run folder as `gebt evolve` writes it: config.toml, logbook.csv, best.bt."""
    directory.mkdir()
    (directory / "config.toml").write_text(
        '[evolve]\ntask = "wall-following"\npopulation = 10\ngenerations = 3\nseed = 4\nduration = 15.0\n'
        'dt = 0.05\nsensor_noise = 0.02\n')
    header = "generation,map_seed,min,mean,max,std,best_size,mean_size,distinct_genotypes,distinct_trees,mean_codons"
    rows = logbook or ["0,4294967301,-3.5,-1.25,0.5,1.0,21,21.0,10,1,120.0",
                       "1,4294967302,-2.0,-0.5,1.25,0.8,21,20.5,10,2,118.5",
                       "2,4294967303,-1.0,0.25,2.0,0.7,19,20.1,10,3,117.0"]
    (directory / "logbook.csv").write_text(header + "\n" + "\n".join(rows) + "\n")
    (directory / "best.bt").write_text(best_text)
    return directory


def test_clearly_better_controller_wins_with_small_p(spin):
    # the reference (first) spins in place; the baseline follows walls: controller minus reference > 0
    c = gebt.compare([spin, "baseline"], **FAST)
    (pair,) = c.summary["comparisons"]
    assert (pair["reference"], pair["controller"]) == ("spin", "baseline")
    assert pair["mean_difference"] > 1.0
    assert pair["p_value"] < 0.01
    assert pair["ci_low"] > 0.0
    fit = c.fitness
    assert pair["mean_difference"] == pytest.approx(fit["baseline"].mean() - fit["spin"].mean())
    # the other way round: a negative difference and a p near one
    (rev,) = gebt.compare(["baseline", spin], **FAST).summary["comparisons"]
    assert rev["mean_difference"] == pytest.approx(-pair["mean_difference"])
    assert rev["p_value"] > 0.99


def test_summary_and_rows_match_the_simulator(spin):
    from gebt.sim.simulation import simulate

    c = gebt.compare(["baseline", spin], maps=4, map_seed=10, duration=12.0, n_resamples=2000)
    res = simulate(["baseline", str(spin)], range(10, 14), duration=12.0)
    np.testing.assert_array_equal(c.metrics["baseline"]["fitness"], res.fitness[0])
    np.testing.assert_array_equal(c.metrics["spin"]["collisions"], res.collisions[1])
    rows = c.rows()
    assert len(rows) == 8 and [r["map_seed"] for r in rows[:4]] == [10, 11, 12, 13]
    s = c.summary["controllers"][0]
    assert s["name"] == "baseline" and s["maps"] == 4
    assert s["mean"] == pytest.approx(res.fitness[0].mean())
    assert s["collision_share"] == pytest.approx(np.mean(res.collisions[0] > 0))
    assert s["mean_coverage"] == pytest.approx(res.coverage[0].mean())
    assert c.summary["settings"]["map_seeds"] == [10, 13]


def test_results_do_not_depend_on_threads_and_trees_can_be_passed_directly(spin):
    from gebt.trees import load_tree

    one = gebt.compare(["baseline", spin], maps=3, duration=10.0, n_resamples=500, threads=1)
    all_ = gebt.compare([load_tree("baseline"), load_tree(spin)], maps=3, duration=10.0, n_resamples=500)
    assert all_.names == ["baseline", "spin"]  # a loaded tree keeps the name it was loaded by
    np.testing.assert_array_equal(one.metrics["baseline"]["fitness"], all_.metrics["baseline"]["fitness"])
    np.testing.assert_array_equal(one.metrics["spin"]["distance"], all_.metrics["spin"]["distance"])
    assert one.summary["comparisons"][0]["p_value"] == all_.summary["comparisons"][0]["p_value"]


def test_run_directory_spec_and_duplicate_names(tmp_path, spin):
    rundir = _fake_run(tmp_path / "run7")
    c = gebt.compare(["baseline", rundir, spin, "baseline"], maps=2, duration=5.0, n_resamples=500)
    assert c.names == ["baseline", "run7", "spin", "baseline-2"]
    # the run folder flies its best.bt: the same numbers as the .bt file itself
    np.testing.assert_array_equal(c.metrics["run7"]["fitness"], c.metrics["spin"]["fitness"])
    empty = tmp_path / "empty"
    empty.mkdir()
    with pytest.raises(GebtError, match="best.bt"):
        gebt.compare(["baseline", empty], maps=2, duration=5.0)
    with pytest.raises(GebtError, match="maps"):
        gebt.compare(["baseline"], maps=0)


def test_cli_compare_is_reproducible_and_writes_everything(tmp_path, spin):
    outs = [tmp_path / "a", tmp_path / "b"]
    for out in outs:
        r = run("compare", spin, "baseline", "--maps", 5, "--duration", 12, "--resamples", 5000, "-o", out)
        assert r.exit_code == 0, r.output
    assert "baseline" in r.output and "spin" in r.output and "95% CI" in r.output
    a, b = ((o / "results.csv").read_text() for o in outs)
    assert a == b
    assert (outs[0] / "summary.json").read_text() == (outs[1] / "summary.json").read_text()
    rows = list(csv.DictReader(a.splitlines()))
    assert len(rows) == 10
    assert list(rows[0]) == ["controller", "map_seed", "fitness", "collisions", "band_seconds", "distance",
                             "coverage", "lap_time", "crash_time"]
    assert all(r["lap_time"] == "" or float(r["lap_time"]) > 0 for r in rows)
    summary = json.loads((outs[0] / "summary.json").read_text())
    assert [c["name"] for c in summary["controllers"]] == ["spin", "baseline"]
    assert summary["comparisons"][0]["p_value"] < 0.01
    for name in ("scatter.png", "distribution.png", "objectives.png", "bootstrap_baseline_vs_spin.png"):
        data = (outs[0] / name).read_bytes()
        assert data[:8] == PNG and len(data) > 5000


@pytest.mark.parametrize("command", [["compare", "baseline", "sgba"], ["robustness", "baseline"]])
def test_more_maps_than_memory_can_hold_are_refused_before_any_flight(tmp_path, command):
    out = tmp_path / "out"
    r = run(*command, "--maps", 100_000_000, "-o", out)
    assert r.exit_code == 2 and r.stderr.count("\n") == 1, r.output
    assert "100,000,000 maps needs about" in r.stderr and "GiB of memory; this machine has" in r.stderr
    assert not out.exists()
    r = run(*command, "--maps", 1_000, "--duration", 0.05, "-o", out)  # what the machine holds still flies
    assert r.exit_code == 0, r.output


def test_cli_bad_controller_is_a_one_line_error(tmp_path):
    out = tmp_path / "out"
    for spec in ("no-such-controller", tmp_path):  # tmp_path: a directory without best.bt
        r = run("compare", "baseline", spec, "--maps", 2, "--duration", 5, "-o", out)
        assert r.exit_code == 2
        assert r.output.startswith("error: ") and r.output.count("\n") == 1, r.output
        assert "Traceback" not in r.output
    bad = tmp_path / "bad.bt"
    bad.write_text("selector\n    sequence\n        elbow < 3\n")
    r = run("compare", bad, "--maps", 2, "--duration", 5, "-o", out)
    assert r.exit_code == 2 and "bad.bt" in r.output and r.output.count("\n") == 1
    assert not out.exists()


def test_cli_trajectories(tmp_path, spin):
    out = tmp_path / "t.png"
    r = run("trajectories", "baseline", spin, "--map-seed", 3, "--duration", 15, "-o", out)
    assert r.exit_code == 0, r.output
    assert "baseline: fitness" in r.output and "spin: fitness" in r.output
    data = out.read_bytes()
    assert data[:8] == PNG and len(data) > 10000
    r = run("trajectories", "baseline", "--map-seed", 3, "-o", tmp_path / "t.jpg")
    assert r.exit_code == 2 and "error:" in r.output


def test_trajectories_api_flies_the_same_episode_as_compare(spin):
    from gebt.comparison import trajectories

    fig, episodes = trajectories(["baseline", spin], 5, duration=10.0)
    c = gebt.compare(["baseline", spin], maps=1, map_seed=5, duration=10.0, n_resamples=100)
    assert list(episodes) == ["baseline", "spin"]
    for name, ep in episodes.items():
        assert ep.metrics["fitness"] == pytest.approx(c.metrics[name]["fitness"][0], abs=1e-9)
        assert ep.metrics["collisions"] == c.metrics[name]["collisions"][0]


def _images(html):
    return [base64.b64decode(m) for m in re.findall(r'src="data:image/png;base64,([A-Za-z0-9+/=]+)"', html)]


def test_cli_report_is_self_contained(tmp_path):
    rundir = _fake_run(tmp_path / "myrun")
    r = run("report", rundir, "--maps", 4, "--resamples", 2000)
    assert r.exit_code == 0, r.output
    html = (rundir / "report.html").read_text()
    assert "population = 10" in html  # the config
    assert "front &gt; -1.0" in html  # the best tree as text
    assert "baseline" in html and "myrun" in html
    assert "http://" not in html and "https://" not in html and "<link" not in html
    images = _images(html)
    assert "sgba" in html
    # fitness curve, tree diagram, scatter, distribution, objective space, a bootstrap figure per pair (2),
    # trajectories on three maps
    assert len(images) == 10 and all(img[:8] == PNG and len(img) > 3000 for img in images)
    for seed in (0, 1, 2):
        assert f"trajectories on held-out map {seed}<" in html
    assert "15 s episodes" in html  # the run's own duration by default
    assert "No result.json" in html


def test_report_shows_the_validation_scores_of_a_validate_run(tmp_path):
    from gebt.evolution import evolve
    from gebt.views.report import build_report

    r = evolve(population=6, generations=2, duration=5.0, hall_of_fame=3, select_final="validate",
               validation_maps=2, init="random", out=tmp_path / "v", progress=False)
    html = build_report(tmp_path / "v", maps=2, duration=5.0, n_resamples=100)
    assert "re-flown on 2 validation maps" in html
    scores = r.selection["validation_scores"]
    assert len(scores) == 4 == 1 + len(r.hall_of_fame)  # the last generation's best and the hall of fame
    for score in scores:
        assert f"<td>{score:.2f}</td>" in html
    assert "<td>chosen: best.bt</td>" in html and "hall of fame #3" in html
    last = evolve(population=6, generations=2, duration=5.0, out=tmp_path / "l", progress=False)
    assert last.selection["method"] == "last"
    assert "select_final = &quot;last&quot;" in build_report(tmp_path / "l", maps=2, duration=5.0, n_resamples=100)


def test_report_embeds_fitness_png_when_present(tmp_path):
    from gebt.views.plots import plt
    from gebt.views.report import build_report

    rundir = _fake_run(tmp_path / "r")
    fig, ax = plt.subplots(figsize=(2, 2))
    ax.plot([0, 1], [0, 1])
    fig.savefig(rundir / "fitness.png")
    html = build_report(rundir, maps=2, duration=5.0, n_resamples=200)
    assert (rundir / "fitness.png").read_bytes() in _images(html)


def test_report_refuses_broken_run_folders(tmp_path):
    rundir = _fake_run(tmp_path / "r", logbook=["0,1,-1,oops,2,1,3,3,1,1,1"])
    r = run("report", rundir, "--maps", 2)
    assert r.exit_code == 2 and "logbook.csv: line 2: mean is not a number" in r.output
    assert not (rundir / "report.html").exists()
    (rundir / "logbook.csv").write_text("generation,min\n0,1\n")
    r = run("report", rundir, "--maps", 2)
    assert r.exit_code == 2 and "lacks the column(s) map_seed, mean, max" in r.output
    (rundir / "config.toml").unlink()
    r = run("report", rundir)
    assert r.exit_code == 2 and "no config.toml" in r.output
    r = run("report", tmp_path / "nothing")
    assert r.exit_code == 2 and r.output.startswith("error: ")


def test_controllers_with_the_same_name_stay_apart(tmp_path):
    from gebt.comparison import _unique_names, file_label

    names = _unique_names(["baseline", "baseline", "baseline-2", "a b", "a_b"])
    assert len(set(names)) == 5 and len({file_label(n) for n in names}) == 5
    (tmp_path / "baseline-2.bt").write_text(gebt.trees.builtin_path("baseline").read_text())
    out = tmp_path / "cmp"
    r = run("compare", "baseline", "baseline", str(tmp_path / "baseline-2.bt"), "--maps", 2, "--duration", 5,
            "--resamples", 1000, "-o", out)
    assert r.exit_code == 0, r.output
    rows = (out / "results.csv").read_text().splitlines()[1:]
    assert len({row.split(",")[0] for row in rows}) == 3 and len(rows) == 6
    assert len(list(out.glob("bootstrap_*.png"))) == 2


def test_reference_option_chunked_flying_and_short_reprs(spin, monkeypatch):
    import gebt.comparison as C

    whole = gebt.compare(["baseline", spin, "sgba"], maps=5, duration=10.0, n_resamples=500, reference="sgba")
    assert whole.reference == "sgba" and whole.summary["settings"]["reference"] == "sgba"
    assert [(p["reference"], p["controller"]) for p in whole.pairs()] == [("sgba", "baseline"), ("sgba", "spin")]
    assert whole.names == ["baseline", "spin", "sgba"]  # the order (and colours) stay as given
    by_spec = gebt.compare(["baseline", spin], maps=2, duration=5.0, n_resamples=100, reference=str(spin))
    assert by_spec.reference == "spin"
    with pytest.raises(GebtError, match="reference 'nope' is not one of the controllers compared"):
        gebt.compare(["baseline", spin], maps=2, duration=5.0, reference="nope")
    # flying the maps in several simulate calls gives the same episodes as one call
    monkeypatch.setattr(C, "_MAPS_PER_CALL", 2)
    chunked = gebt.compare(["baseline", spin, "sgba"], maps=5, duration=10.0, n_resamples=500, reference="sgba")
    for n in whole.names:
        for col, _ in C.COLUMNS:
            np.testing.assert_array_equal(whole.metrics[n][col], chunked.metrics[n][col])
    assert whole.summary == chunked.summary
    text = repr(whole)
    assert text.startswith("Comparison(3 controllers x 5 maps (seeds 0-4), reference 'sgba'") and len(text) < 200


def test_cli_reference_column_names_and_p_format(tmp_path, spin):
    r = run("compare", spin, "baseline", "--maps", 3, "--duration", 5, "--resamples", 1000,
            "--reference", "baseline", "-o", tmp_path / "c")
    assert r.exit_code == 0, r.output
    for col in ("mean_collisions", "collision_share", "mean_coverage"):
        assert col in r.stdout
    assert "maps hit" not in r.stdout and "share of maps with at least one collision" in " ".join(r.stdout.split())
    summary = json.loads((tmp_path / "c" / "summary.json").read_text())
    (pair,) = summary["comparisons"]
    assert pair["reference"] == "baseline" and pair["controller"] == "spin"
    from gebt.analysis import format_p

    assert format_p(pair["p_value"], 1000) in r.stdout
    r = run("compare", spin, "baseline", "--maps", 2, "--reference", "nope", "-o", tmp_path / "d")
    assert r.exit_code == 2 and r.stderr.startswith("error: --reference 'nope' is not one of the controllers")
    assert not (tmp_path / "d").exists()


def test_the_report_of_a_randomized_run_compares_nominal_and_under_its_perturbations(tmp_path):
    from gebt.views.report import build_report

    rundir = _fake_run(tmp_path / "rand")
    with (rundir / "config.toml").open("a") as f:
        f.write('randomize = "command_latency=3:6, yaw_gain=0.5:0.7"\n')
    html = build_report(rundir, maps=3, duration=10.0, n_resamples=200)
    nominal_at = html.index("<h2>Held-out comparison</h2>")
    perturbed_at = html.index("<h2>Held-out comparison under the run's perturbations</h2>")
    assert nominal_at < perturbed_at < html.index("<h2>Trajectories (nominal)</h2>")
    nominal, perturbed = html[nominal_at:perturbed_at], html[perturbed_at:html.index("<h2>Trajectories")]
    assert "this comparison is <b>nominal</b>" in nominal and "nominal: no perturbation" in nominal
    assert "perturbed: each episode draws command_latency" in perturbed and "yaw_gain" in perturbed
    assert "randomize = command_latency=3:6" in perturbed  # the ranges, as config.toml records them
    # the report flies the run's recorded crash model: a config.toml that names none is a run made under block
    means = gebt.compare(["baseline", "sgba", rundir], maps=3, duration=10.0, n_resamples=200, crash="block",
                         perturb="command_latency=3:6, yaw_gain=0.5:0.7").summary["controllers"]
    for c in means:  # the perturbed table is the perturbed comparison's
        assert f"<td>{c['mean']:.2f}</td>" in perturbed
    assert len(_images(perturbed)) == len(_images(nominal)) >= 4  # its own figures
    # a nominal run's report says nothing of perturbations
    plain = build_report(_fake_run(tmp_path / "plain"), maps=2, duration=5.0, n_resamples=100)
    assert "under the run's perturbations" not in plain and "Trajectories (nominal)" not in plain


def test_a_comparison_of_many_controllers_writes_its_figures_one_at_a_time(tmp_path, monkeypatch):
    """A study's comparison has a bootstrap figure per run; they are made and closed one by one, so matplotlib
    never holds more than one open (it warns past 20, and each costs memory)."""
    import matplotlib
    import matplotlib.pyplot as plt

    c = gebt.compare(["baseline"] * 5, maps=2, duration=5.0, n_resamples=200)
    plt.close("all")
    monkeypatch.setitem(matplotlib.rcParams, "figure.max_open_warning", 1)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        paths = c.write(tmp_path / "cmp")
    assert sum(p.name.startswith("bootstrap_") for p in paths) == 4 and not plt.get_fignums()
