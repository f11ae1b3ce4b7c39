"""Crazyflie flight logs (gebt.flight, `gebt flight`, `gebt simulate --log-csv`): a simulated flight written in
the cfclient CSV format reads back to the same path, lap time and closest approach; the logged ranges replay
through a tree to the commands a plain re-tick of the parsed file gives; malformed logs are refused in one line."""

import csv
import json
import math

import numpy as np
import pytest

from gebt import trees as T
from gebt.errors import GebtError
from gebt.flight import (COMMAND, RANGES, TIME, flight_log_csv, lap_time, parse_flight_log, replay_commands,
                         summarize)
from gebt.sim.simulation import fly
from gebt.transform import transform
from gebt.world import empty_room, point_clearance, random_room, save_map
from helpers import run

HEADER = "Timestamp,stateEstimate.x,stateEstimate.y,stateEstimate.yaw,range.front,range.left,range.right"
NEAR_WALL = (0.5, 3.0, -math.pi / 2)


@pytest.fixture(scope="module")
def flown():
    ep = fly("baseline", 3, duration=60.0, noise_seed=2)
    return ep, flight_log_csv(ep, t0_ms=123456)


def test_the_log_has_the_cfclient_layout(flown):
    _, text = flown
    rows = list(csv.reader(text.splitlines()))
    assert rows[0][0] == "Timestamp" and set(RANGES) | set(COMMAND) <= set(rows[0])
    assert rows[1][0] == "123456" and rows[2][0] == "123506"  # integer ms, the firmware's clock
    assert all(cell.isdigit() for cell in rows[5][rows[0].index("range.front"):rows[0].index("range.right") + 1])
    assert rows[1][1:4] == ["0.0", "0.0", "0.0"]  # the estimator starts at the take-off pose


def test_a_simulated_log_reads_back_to_the_flight(flown):
    ep, text = flown
    log = parse_flight_log(text)
    assert np.allclose(log.t, ep["t"], atol=1e-9, rtol=0)
    x, y, psi = log.in_map_frame(ep.map.start)
    assert np.abs(x - ep["x"]).max() < 1e-5 and np.abs(y - ep["y"]).max() < 1e-5
    assert np.abs(np.angle(np.exp(1j * (psi - ep["psi"])))).max() < 1e-5
    r = log.ranges()
    assert np.abs(r["front"] - ep["front_noisy"]).max() <= 0.0005 + 1e-12
    s = summarize(log, ep.map)
    clearance = [point_clearance(ep.map.segments, ep.map.circles, a, b) for a, b in zip(ep["x"], ep["y"])]
    assert s["closest_approach"]["distance"] == pytest.approx(min(clearance), abs=1e-5)
    assert s["closest_approach"]["t"] == pytest.approx(ep["t"][int(np.argmin(clearance))])
    # the log has the pose at each tick's start, so it lacks the last tick's move
    assert s["distance"] == pytest.approx(np.hypot(np.diff(ep["x"]), np.diff(ep["y"])).sum(), rel=1e-5)


def test_the_lap_time_follows_the_simulators_rule():
    ep = fly("baseline", empty_room(start=NEAR_WALL), duration=60.0, noise_seed=4)
    assert ep.metrics["lap_time"] is not None
    log = parse_flight_log(flight_log_csv(ep))
    assert summarize(log)["lap_time"] == pytest.approx(ep.metrics["lap_time"])
    assert lap_time(np.arange(3.0), np.zeros(3), np.zeros(3)) is None


def test_replay_equals_a_plain_re_tick_of_the_parsed_file(flown):
    ep, text = flown
    rows = list(csv.DictReader(text.splitlines()))
    tree = T.load_tree("baseline")
    lefts, command, expected = [], T.Command(), []
    for k, row in enumerate(rows):
        f, l, r = (min(float(row[n]) / 1000.0, 4.0) for n in RANGES)
        lefts.append(l)
        command = T.tick(tree, (f, l, r, l - lefts[max(0, k - 10)]), command)
        expected.append(command)
    rep = replay_commands(parse_flight_log(text), tree)
    assert rep.trace.command.tolist() == [list(c) for c in expected]
    logged = [(np.float32(row["gebt.speed"]), np.float32(row["gebt.yawRate"])) for row in rows]
    assert rep.agree.tolist() == [(np.float32(c.speed), np.float32(c.yaw)) == g for c, g in zip(expected, logged)]
    # the same tree agrees but where mm rounding moved a reading across a threshold; another tree differs
    assert rep.agree.mean() > 0.98
    other = replay_commands(parse_flight_log(text), transform(tree, threshold_offset=0.1))
    assert other.agree.mean() < rep.agree.mean() and len(other.spans(ep["t"])) > len(rep.spans(ep["t"]))


def test_invalid_readings_become_nothing_there():
    log = parse_flight_log(f"{HEADER}\n10,0,0,0,32767,500,8191\n60,0.1,0,0,200,32767,0\n")
    assert log.ranges()["front"].tolist() == [4.0, 0.2] and log.ranges()["right"].tolist() == [4.0, 0.0]
    assert log.t.tolist() == [0.0, 0.05]


@pytest.mark.parametrize("text, reason", [
    ("", "the log is empty"),
    ("\n\n", "the log is empty"),
    (HEADER + "\n", "a header but no data rows"),
    ("Timestamp,stateEstimate.x,range.front\n0,0,100\n", "lacks the columns stateEstimate.y, stateEstimate.yaw, "
                                                          "range.left, range.right"),
    (HEADER + "\n0,0,0,0,100,100\n", "line 2: 6 cells, the header has 7"),
    (HEADER + "\n0,0,0,0,100,100,100\n50,0,zero,0,100,100,100\n", "line 3: stateEstimate.y is not a number: 'zero'"),
    (HEADER + "\n0,0,0,0,100,nan,100\n", "line 2: range.left is not a finite number"),
    (HEADER + "\n0,0,0,0,1,1,1\n50,0,0,0,1,1,1\n50,0,0,0,1,1,1\n", "line 4: the timestamp 50 ms does not come after "
                                                                   "50 ms"),
    (HEADER + "\n100,0,0,0,1,1,1\n50,0,0,0,1,1,1\n", "line 3: the timestamp 50 ms does not come after 100 ms"),
    (HEADER + ",range.left\n0,0,0,0,1,1,1,1\n", "column range.left appears twice"),
])
def test_malformed_logs_are_refused(text, reason):
    with pytest.raises(GebtError, match="^<log>: ") as e:
        parse_flight_log(text)
    assert reason in str(e.value) and "\n" not in str(e.value)


def test_cli_simulate_log_then_flight(tmp_path):
    m = empty_room(start=NEAR_WALL)
    save_map(m, tmp_path / "room.json")
    log = tmp_path / "flight.csv"
    r = run("simulate", "baseline", "--map", tmp_path / "room.json", "--duration", 40, "-o", tmp_path / "sim",
            "--log-csv", log)
    assert r.exit_code == 0, r.output
    out = tmp_path / "fl"
    r = run("flight", log, "--map", tmp_path / "room.json", "--tree", "baseline", "-o", out)
    assert r.exit_code == 0, r.output
    assert "800 rows, 40.0 s (period 50 ms)" in r.output and "closest approach" in r.output
    assert "baseline: its command equals the logged one on" in r.output
    summary = json.loads((out / "summary.json").read_text())
    metrics = json.loads((tmp_path / "sim" / "metrics.json").read_text())
    assert summary["lap_time"] == pytest.approx(metrics["lap_time"])
    assert summary["origin"] == pytest.approx(list(m.start))
    assert (out / "flight.png").read_bytes()[:4] == b"\x89PNG"
    rows = list(csv.DictReader((out / "commands.csv").open()))
    assert len(rows) == 800 and {"logged_speed", "tree_speed", "agree", "tree_action"} <= set(rows[0])
    # a window of the log, and a path with no map
    r = run("flight", log, "--start", 10, "--end", 20, "-o", tmp_path / "w")
    assert r.exit_code == 0, r.output
    assert "201 rows, 10.0 s" in r.output and "closest approach" not in r.output


def test_cli_flight_refuses_bad_input_without_writing(tmp_path):
    log = tmp_path / "log.csv"
    log.write_text(f"{HEADER}\n0,0,0,0,100,100,100\n50,0,0,0,100,100,100\n")
    bad = tmp_path / "bad.csv"
    bad.write_text(f"{HEADER}\n0,0,0,0,100,100\n")
    out = tmp_path / "out"
    for args, reason in [((bad,), "line 2: 6 cells"),
                         ((tmp_path / "none.csv",), "no such flight log"),
                         ((log, "--tree", "baseline"), "needs the app's command log (gebt.speed, gebt.yawRate "
                                                       "missing)"),
                         ((log, "--tree", "sgba"), "not a behavior tree"),
                         ((log, "--origin", "1,2"), "three numbers X,Y,PSI"),
                         ((log, "--origin", "1,2,3"), "give --map or --map-seed too"),
                         ((log, "--map-seed", 1, "--map", bad), "choose one of --map and --map-seed"),
                         ((log, "--start", 5), "no log rows between 5 s and inf s")]:
        r = run("flight", *args, "-o", out)
        assert r.exit_code == 2 and r.output.startswith("error: ") and reason in r.output, r.output
        assert len(r.output.strip().splitlines()) == 1
        assert not out.exists()


def test_cli_flight_reads_a_one_row_log(tmp_path):
    log = tmp_path / "one.csv"
    log.write_text(f"{HEADER}\n5,0,0,0,100,200,300\n")
    r = run("flight", log, "-o", tmp_path / "o")
    assert r.exit_code == 0, r.output
    assert "1 rows, 0.0 s, 0.0 m flown, lap none" in r.output and "nearest range reading 0.100 m (front)" in r.output
    assert json.loads((tmp_path / "o" / "summary.json").read_text())["period_ms"] is None


def test_the_flight_figure_counts_the_differing_rows_and_keeps_its_legend_off_the_map(flown):
    from figure_checks import assert_readable

    from gebt.views.plots import flight_figure, plt

    ep, text = flown
    log = parse_flight_log(text)
    rep = replay_commands(log, T.load_tree("baseline"))
    n = int((~rep.agree).sum())
    assert 0 < n < 0.01 * len(log.t)  # a few rows: the case a whole percent rounds to 0%
    fig = flight_figure(log, random_room(3), None, rep)
    ax = fig.axes[0]
    labels = [t.get_text() for t in ax.get_legend().get_texts()]
    assert f"tree differs ({n} of {len(log.t):,} rows, {100 * n / len(log.t):.1f}%)" in labels
    assert_readable(fig, "flight.png")
    renderer = fig.canvas.get_renderer()
    for a in [a for a in fig.axes if a.get_legend() is not None]:  # the map's and the commands'
        box, area = a.get_legend().get_window_extent(renderer), a.get_window_extent(renderer)
        assert box.y1 <= area.y0 + 1 or box.y0 >= area.y1 - 1  # under or over the axes, not on the data
    plt.close(fig)
