"""The navigation task from the command line: every command takes --task, reads it from the run folders and
map files it is given, refuses mixed tasks in one line; navigation figures, tables, traces and studies."""

import csv
import dataclasses
import json

import numpy as np
import pytest

import gebt
from gebt.sensors import EXPLORATION
from gebt.trees import load_tree
from helpers import refused, run

# a tree that reads the navigation-only sensors (d_right and both directions), so a wrong derivation of any
# of them changes what it flies
NAV_TREE = """selector
    sequence
        front < 0.4
        action speed=0.0 yaw=1.0
    sequence
        wall_direction > 0.0
        left > 0.7
        action speed=0.2 yaw=0.75
    sequence
        rssi_direction < 0.0
        action speed=0.3 yaw=-0.5
    sequence
        d_right > 0.05
        action speed=0.2 yaw=-0.75
    sequence
        front > 0.0
        action speed=0.3 yaw=0.0
"""
STILL = "selector\n    action speed=0.0 yaw=0.0\n"  # stays at the start: never leaves the start room, finds nothing


@pytest.fixture(scope="module")
def runs(tmp_path_factory):
    """A tiny navigation evolution (random bits, so the grammar's seven sensor choices show) made by the CLI,
    a wall-following one, a navigation tree file and a navigation map file."""
    base = tmp_path_factory.mktemp("nav")
    nav, wf = base / "nav", base / "wf"
    r = run("evolve", "--task", "navigation", "--population", 8, "--generations", 2, "--duration", 20,
            "--init", "random", "--seed", 3, "-o", nav, "-q")
    assert r.exit_code == 0, r.output
    gebt.evolve(population=4, generations=1, duration=5.0, out=wf, progress=False)
    (base / "nav.bt").write_text(NAV_TREE)
    (base / "still.bt").write_text(STILL)
    assert run("map", "--task", "navigation", "--seed", 3, "-o", base / "rooms.json").exit_code == 0
    return {"nav": nav, "wf": wf, "tree": base / "nav.bt", "still": base / "still.bt", "map": base / "rooms.json",
            "dir": base}


def test_evolve_navigation_records_its_task_and_evolves_over_the_seven_sensors(runs):
    nav = runs["nav"]
    assert 'task = "navigation"' in (nav / "config.toml").read_text()
    assert json.loads((nav / "result.json").read_text())["task"]["name"] == "navigation"
    load_tree(nav / "best.bt", EXPLORATION)  # written with the exploration sensor names
    texts = "".join(p.read_text() for p in (nav / "generations").glob("*.bt"))
    assert any(name in texts for name in ("d_right", "rssi_direction", "wall_direction"))
    # its training fitness is a navigation (nine-room, Eq. 2) fitness: the logbook's first max is re-flown
    from gebt.evolution import Run

    assert Run.load(nav).config.task == "navigation"


def test_simulate_reads_the_task_from_the_run_folder_and_writes_navigation_metrics(runs, tmp_path):
    out = tmp_path / "sim"
    r = run("simulate", runs["nav"], "--duration", 30, "-o", out)
    assert r.exit_code == 0, r.output
    assert "rooms" in r.output and "coverage" not in r.output
    metrics = json.loads((out / "metrics.json").read_text())
    assert metrics["task"] == "navigation" and metrics["generator"] == "nine-rooms"
    assert {"start_found_time", "rooms_visited", "furthest_distance", "x_max", "y_max", "time_at_start"} <= set(metrics)
    header = next(csv.reader((out / "trajectory.csv").open()))
    assert header[-5:] == ["rssi", "rssi_direction", "wall_direction", "rssi_level", "returning"]


def test_simulate_refuses_a_run_or_map_of_another_task_in_one_line(runs, tmp_path):
    out = tmp_path / "nothing"
    refused(run("simulate", runs["nav"], "--task", "wall-following", "--duration", 5, "-o", out),
            "navigation", "wall-following")
    refused(run("simulate", runs["wf"], "--task", "navigation", "--duration", 5, "-o", out), "wall-following")
    refused(run("simulate", "baseline", "--map", runs["map"], "--task", "wall-following", "-o", out), "navigation")
    refused(run("simulate", runs["nav"], "--empty", "-o", out), "mixed tasks")
    refused(run("simulate", runs["tree"], "--duration", 5, "-o", out), "unknown sensor",  # wall-following sensors
            "--task navigation")
    assert not out.exists()


def test_a_map_file_gives_the_task(runs, tmp_path):
    r = run("simulate", "sgba", "--map", runs["map"], "--duration", 10, "-o", tmp_path / "s")
    assert r.exit_code == 0, r.output
    assert json.loads((tmp_path / "s" / "metrics.json").read_text())["task"] == "navigation"


def test_trace_of_sgba_and_of_a_tree_on_navigation(runs, tmp_path):
    r = run("simulate", "sgba", "--task", "navigation", "--duration", 30, "--trace", "-o", tmp_path / "s")
    assert r.exit_code == 0, r.output
    rows = list(csv.DictReader((tmp_path / "s" / "trajectory.csv").open()))
    assert {row["state"] for row in rows} >= {"rotateToGoal"}
    # a tree: re-ticked over the derived sensor rows, its commands must equal the flown ones (else refused)
    r = run("simulate", runs["tree"], "--task", "navigation", "--duration", 120, "--trace", "--crash", "block",
            "-o", tmp_path / "t")
    assert r.exit_code == 0, r.output
    trace = list(csv.DictReader((tmp_path / "t" / "trace.csv").open()))
    assert len(trace) == 2400


def test_navigation_sensor_rows_need_the_recorded_directions():
    from gebt.sim.simulation import fly
    from gebt.sim.trace import episode_sensor_rows, sensor_rows, trace_tree

    tree = load_tree_text(NAV_TREE)
    ep = fly(tree, 1, task="navigation", duration=120, crash="block")  # on after its crashes, to the flip
    rows = episode_sensor_rows(ep, "navigation")
    assert rows.shape == (len(ep["t"]), 9)  # the extended set's nine: a tree of the seven reads the first seven
    assert np.array_equal(rows[:, 5], ep["rssi_direction"]) and np.array_equal(rows[:, 6], ep["wall_direction"])
    assert np.array_equal(rows[:, 7], ep["rssi_level"]) and np.array_equal(rows[:, 8], ep["returning"])
    right = ep["right_noisy"]
    assert rows[15, 4] == right[15] - right[5] and rows[3, 4] == right[3] - right[0]
    assert -1.0 in rows[:, 5]  # the direction flipped in this episode, so the tree's rssi branch was tested
    flown = np.column_stack([ep["cmd_u"], ep["cmd_r"]])
    assert np.array_equal(trace_tree(tree, rows, EXPLORATION).command, flown)
    ones = rows.copy()
    ones[:, 5] = 1.0  # a derivation that ignored the recorded direction would not give the flown commands
    assert not np.array_equal(trace_tree(tree, ones, EXPLORATION).command, flown)
    with pytest.raises(gebt.GebtError, match="rssi_direction"):
        sensor_rows("navigation", ep["front_noisy"], ep["left_noisy"], ep["right_noisy"])


def load_tree_text(text):
    from gebt.trees import parse_tree

    return parse_tree(text, EXPLORATION)


def test_compare_navigation_tables_and_refusals(runs, tmp_path):
    out = tmp_path / "cmp"
    r = run("compare", "sgba", runs["nav"], runs["still"], "--task", "navigation", "--maps", 2, "--duration",
            20, "--resamples", 200, "-o", out)
    assert r.exit_code == 0, r.output
    assert "start_found" in r.output and "rooms" in r.output and "mean_coverage" not in r.output
    rows = list(csv.DictReader((out / "results.csv").open()))
    assert list(rows[0])[-11:] == ["start_found_time", "rooms_visited", "furthest_distance", "x_max", "y_max",
                                   "time_at_start", "closest_return", "found_1m_time", "found_2_5m_time",
                                   "reentry_time", "return_time"]
    assert "distance" in rows[0]  # m flown, a common column
    still = [row for row in rows if row["controller"] == "still"]
    assert [row["start_found_time"] for row in still] == ["", ""]  # at the start, but never away: not found
    assert [row["closest_return"] for row in still] == ["", ""] == [row["return_time"] for row in still]
    assert "coming home" in r.output and "found 0.3 m" in r.output and "closest (m)" in r.output
    assert [float(row["rooms_visited"]) for row in still] == [1.0, 1.0]
    summary = json.loads((out / "summary.json").read_text())
    assert summary["settings"]["task"] == "navigation"
    by_name = {c["name"]: c for c in summary["controllers"]}
    assert by_name["still"]["start_found_share"] == 0.0 and by_name["still"]["mean_rooms_visited"] == 1.0
    assert by_name["still"]["mean_start_found_time"] is None and by_name["still"]["mean_furthest_distance"] == 0.0
    assert by_name["still"]["found_2_5m_share"] == 0.0 and by_name["still"]["mean_closest_return"] is None
    assert by_name["still"]["reentry_share"] == 0.0 and by_name["still"]["mean_distance"] == 0.0
    assert [p["controller"] for p in summary["comparisons"]] == ["nav", "still"]
    # the run folder alone gives the task
    r = run("compare", "baseline", runs["nav"], "--maps", 1, "--duration", 10, "--resamples", 100, "-o", out)
    assert r.exit_code == 0 and json.loads((out / "summary.json").read_text())["settings"]["task"] == "navigation"
    refused(run("compare", runs["wf"], runs["nav"], "--maps", 1, "-o", tmp_path / "x"), "mixed tasks",
            "wall-following", "navigation")
    refused(run("compare", "baseline", runs["nav"], "--task", "wall-following", "--maps", 1, "-o", tmp_path / "x"))
    assert not (tmp_path / "x").exists()


def test_the_summary_of_a_task_metric_is_its_mean_where_defined_and_the_share_where_it_happened():
    from gebt.comparison import _task_summary

    nan = float("nan")
    m = {"start_found_time": np.array([nan, 5.0, 7.0]), "rooms_visited": np.array([1.0, 3.0, 5.0]),
         "furthest_distance": np.zeros(3), "x_max": np.zeros(3), "y_max": np.zeros(3),
         "time_at_start": np.array([0.0, 1.0, 2.0]), "closest_return": np.array([nan, 0.2, 0.1]),
         "found_1m_time": np.array([nan, 4.0, 6.0]), "found_2_5m_time": np.array([3.0, 4.0, 5.0]),
         "reentry_time": np.array([nan, nan, nan]), "return_time": np.array([nan, 3.0, 4.0])}
    out = _task_summary(m, "navigation")
    assert out["start_found_share"] == pytest.approx(2 / 3) and out["mean_start_found_time"] == 6.0
    assert out["found_2_5m_share"] == 1.0 and out["mean_closest_return"] == pytest.approx(0.15)
    assert out["reentry_share"] == 0.0 and out["mean_reentry_time"] is None and out["return_share"] == pytest.approx(2 / 3)
    assert out["mean_rooms_visited"] == 3.0 and out["mean_time_at_start"] == 1.0
    assert _task_summary({}, "wall-following") == {}


def test_wall_following_results_keep_their_columns(tmp_path):
    r = run("compare", "baseline", "sgba", "--maps", 1, "--duration", 5, "--resamples", 100, "-o", tmp_path)
    assert r.exit_code == 0, r.output
    assert (tmp_path / "results.csv").read_text().splitlines()[0] == (
        "controller,map_seed,fitness,collisions,band_seconds,distance,coverage,lap_time,crash_time")
    assert "start_found" not in (tmp_path / "summary.json").read_text() and "mean_coverage" in r.output


def _episodes(names_trees, seed=1, duration=40.0):
    from gebt.sim.simulation import fly

    return {name: fly(tree, seed, task="navigation", duration=duration) for name, tree in names_trees}


def test_a_navigation_trajectory_figure_draws_the_halves_the_doorways_and_where_the_start_was_found():
    from matplotlib.colors import to_rgba

    from gebt.views import plots

    eps = _episodes([("still", load_tree_text(STILL)), ("sgba", "sgba")])
    still, sgba = eps["still"], eps["sgba"]
    half = plots.return_row(still)
    assert half == 400
    fig = plots.trajectory_figure(sgba)
    ax = fig.axes[0]
    assert len(fig.axes) == 1  # no time colour bar: the colours are the halves
    lines = {line.get_gid(): line for line in ax.lines if line.get_gid()}
    assert to_rgba(lines["outbound"].get_color()) == to_rgba(plots.OUTBOUND_COLOUR)
    assert to_rgba(lines["return"].get_color()) == to_rgba(plots.RETURN_COLOUR)
    assert np.array_equal(lines["outbound"].get_xdata(), sgba["x"][:half + 1])
    assert np.array_equal(lines["return"].get_xdata(), sgba["x"][half:])
    doorways = [line for line in ax.lines if line.get_linestyle() == ":"]
    assert len(doorways) == len(sgba.map.rooms.doorways)
    assert ("found" in lines) == (sgba.metrics["start_found_time"] is not None)
    assert "found" not in {line.get_gid() for line in plots.trajectory_figure(still).axes[0].lines}
    # found at 30 s (the metric set by hand: no short flight here leaves the start room and comes back): the
    # marker sits where the drone was at that tick
    found = dataclasses.replace(sgba, metrics={**sgba.metrics, "start_found_time": 30.0})
    lines = {line.get_gid(): line for line in plots.trajectory_figure(found).axes[0].lines if line.get_gid()}
    assert lines["found"].get_data() == ([sgba["x"][600]], [sgba["y"][600]])
    # several controllers: each in its colour outbound, a darker shade dashed on the return
    fig = plots.trajectories_figure(eps)
    colours = plots.controller_colors(list(eps))
    outbound = [line for line in fig.axes[0].lines if line.get_gid() == "outbound"]
    back = [line for line in fig.axes[0].lines if line.get_gid() == "return"]
    assert [to_rgba(line.get_color()) for line in outbound] == [to_rgba(colours[n]) for n in eps]
    assert all(line.get_linestyle() == "--" for line in back)
    assert all(sum(to_rgba(b.get_color())[:3]) < sum(to_rgba(o.get_color())[:3]) for o, b in zip(outbound, back))
    assert sum(line.get_gid() == "found" for line in fig.axes[0].lines) == sum(
        ep.metrics["start_found_time"] is not None for ep in eps.values())
    fig = plots.trajectories_figure({**eps, "found": found})
    (marker,) = [line for line in fig.axes[0].lines if line.get_gid() == "found"]
    assert to_rgba(marker.get_markeredgecolor()) == to_rgba(plots.controller_colors([*eps, "found"])["found"])


def test_a_wall_following_trajectory_figure_has_no_halves():
    from gebt.views import plots
    from gebt.sim.simulation import fly

    fig = plots.trajectory_figure(fly("baseline", 1, duration=5))
    assert len(fig.axes) == 2 and not any(line.get_gid() for line in fig.axes[0].lines)


def test_trajectories_command(runs, tmp_path):
    out = tmp_path / "t.png"
    r = run("trajectories", "sgba", runs["nav"], "--map-seed", 2, "--duration", 20, "-o", out)
    assert r.exit_code == 0, r.output
    assert "rooms" in r.output and out.read_bytes()[:4] == b"\x89PNG"
    refused(run("trajectories", runs["wf"], runs["nav"], "--map-seed", 2, "-o", tmp_path / "u.png"), "mixed")


def test_encode_decode_export_show_read_navigation_trees(runs, tmp_path):
    genotype = tmp_path / "g.txt"
    r = run("encode", runs["tree"], "--task", "navigation", "-o", genotype)
    assert r.exit_code == 0, r.output
    r = run("decode", genotype, "--task", "navigation")
    assert r.exit_code == 0 and r.output.split("\n", 1)[1] == NAV_TREE
    assert run("decode", genotype, "--sensors", "exploration").output == r.output
    assert genotype.read_text().startswith("# sensors exploration\n")  # the file names its sensors,
    assert run("decode", genotype).output == r.output  # so decode needs no flag
    refused(run("decode", genotype, "--task", "wall-following"), "exploration", "wall-following")
    bare = tmp_path / "bare.txt"  # without the line, the bits decode over the wall-following sensors
    bare.write_text(genotype.read_text().split("\n", 1)[1])
    assert run("decode", bare).output != r.output  # the sensor codon chooses among 4, not 7
    refused(run("encode", runs["tree"]), "unknown sensor")
    refused(run("decode", genotype, "--task", "navigation", "--sensors", "wall-following"), "exploration")
    # a run folder gives its task: no flag needed
    r = run("encode", runs["nav"])
    assert r.exit_code == 0, r.output
    xml = run("export", runs["tree"], "--to", "btcpp", "--task", "navigation")
    assert xml.exit_code == 0 and "rssi_direction" in xml.output
    assert run("export", runs["tree"], "--to", "btcpp", "--sensors", "exploration").output == xml.output
    assert run("export", runs["nav"], "--to", "dot").exit_code == 0
    refused(run("export", runs["nav"], "--to", "dot", "--task", "wall-following"), "navigation")
    refused(run("export", runs["nav"], "--to", "dot", "--sensors", "wall-following"), "exploration")
    assert run("show", runs["nav"]).output == (runs["nav"] / "best.bt").read_text().split("\n", 1)[1]


def test_plot_evolution_report_replay_and_flight(runs, tmp_path):
    r = run("plot-evolution", runs["nav"], "-o", tmp_path / "e.png")
    assert r.exit_code == 0 and (tmp_path / "e.png").read_bytes()[:4] == b"\x89PNG"
    refused(run("plot-evolution", runs["nav"], runs["wf"], "-o", tmp_path / "f.png"), "mixed tasks")
    refused(run("plot-evolution", runs["nav"], "--task", "wall-following", "-o", tmp_path / "f.png"))
    refused(run("report", runs["nav"], "--task", "wall-following", "-o", tmp_path / "r.html"), "navigation")
    r = run("report", runs["nav"], "--maps", 1, "--duration", 10, "--resamples", 100, "-o", tmp_path / "r.html")
    assert r.exit_code == 0, r.output
    page = (tmp_path / "r.html").read_text()
    assert "start_found_share" in page and "mean_rooms_visited" in page and "rssi_direction" in page
    r = run("replay", "baseline", runs["tree"], "--map", runs["map"], "--duration", 10, "-o", tmp_path / "p.html")
    assert r.exit_code == 0, r.output
    data = (tmp_path / "p.html").read_text()
    assert '"wall_direction":' in data and "rooms" in data
    refused(run("flight", tmp_path / "log.csv", "--task", "navigation"), "navigation")
    refused(run("flight", tmp_path / "log.csv", "--tree", runs["nav"]), "navigation")
    refused(run("simulate", "baseline", "--task", "navigation", "--log-csv", tmp_path / "l.csv", "-o",
                tmp_path / "z"), "navigation")


def test_a_navigation_study(tmp_path):
    spec = {"study": {"name": "nav"}, "base": {"population": 4, "generations": 2, "duration": 10.0,
                                               "task": "navigation"},
            "grid": {"seed": [1, 2]}, "heldout": {"maps": 2, "resamples": 200, "duration": 20.0}}
    result = gebt.study(spec, tmp_path / "s")
    assert [row["task"] for row in result.rows] == ["navigation", "navigation"]
    header = (tmp_path / "s" / "study.csv").read_text().splitlines()[0].split(",")
    assert header[-6:] == ["start_found_share", "rooms_visited", "found_1m_share", "found_2_5m_share",
                           "return_share", "closest_return"]
    results = (tmp_path / "s" / "comparison" / "navigation" / "results.csv").read_text()
    assert results.splitlines()[0].endswith("time_at_start,closest_return,found_1m_time,found_2_5m_time,reentry_time,return_time")
    from gebt.study import StudySpec

    assert StudySpec.from_mapping({"grid": {"seed": [1]}}).heldout["duration"] is None  # each task's own


def test_a_navigation_evolution_flies_the_tasks_600_s_unless_told(tmp_path):
    from gebt.evolution import EvolveConfig

    assert EvolveConfig.from_mapping({"task": "navigation"}, "x").duration == 600.0
    assert EvolveConfig.from_mapping({"task": "navigation", "duration": 20.0}, "x").duration == 20.0
    assert EvolveConfig.from_mapping({}, "x").duration == 300.0
    r = run("evolve", "--task", "navigation", "--population", 2, "--generations", 1, "-o", tmp_path / "a", "-q")
    assert r.exit_code == 0, r.output
    assert "duration = 600.0" in (tmp_path / "a" / "config.toml").read_text()
    (tmp_path / "c.toml").write_text("[evolve]\nduration = 15.0\n")
    r = run("evolve", "--config", tmp_path / "c.toml", "--task", "navigation", "--population", 2, "--generations",
            1, "-o", tmp_path / "b", "-q")
    assert r.exit_code == 0 and "duration = 15.0" in (tmp_path / "b" / "config.toml").read_text()


def test_robustness_reads_the_task_from_the_run_folder(runs, tmp_path):
    (tmp_path / "sweep.toml").write_text("[sweep]\nranger_bias = [0.05]\n")
    r = run("robustness", runs["nav"], "sgba", "--maps", 1, "--duration", 10, "--perturb", tmp_path / "sweep.toml",
            "-o", tmp_path / "rob")
    assert r.exit_code == 0, r.output
    assert json.loads((tmp_path / "rob" / "summary.json").read_text())["settings"]["task"] == "navigation"
    refused(run("robustness", runs["nav"], runs["wf"], "--maps", 1, "-o", tmp_path / "x"), "mixed tasks")


def test_the_found_radius_curve_reads_the_found_shares_at_its_radii():
    from gebt.comparison import compare

    import matplotlib.pyplot as plt

    cmp = compare(["baseline", "sgba"], maps=8, task="navigation", duration=120.0, crash="block")
    figures = cmp.figures()
    for name, other in figures.items():  # pyplot keeps every figure open until it is closed
        if name != "found_radius.png":
            plt.close(other)
    fig = figures["found_radius.png"]
    per = {c["name"]: c for c in cmp.summary["controllers"]}
    for line in fig.axes[0].lines[:2]:
        r, share = line.get_data()
        c = per[line.get_label()]
        for radius, key in ((1.0, "found_1m_share"), (2.5, "found_2_5m_share")):
            at = int(np.flatnonzero(np.isclose(r, radius))[0])
            assert r[at] == radius and share[at] == pytest.approx(100.0 * c[key]), (line.get_label(), radius)
    assert share[-1] <= 100.0 and np.all(np.diff(share) >= 0)
    plt.close(fig)
