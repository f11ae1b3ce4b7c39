"""The `sgba` controller in the simulator: kernel vs Python reference, the empty room, mirroring, the CLI."""

import csv
import functools
import json
import math

import numpy as np
import pytest

from gebt.controllers import SGBAController, resolve
from gebt.errors import GebtError
from gebt.sim.kernel import CTRL_SGBA
from gebt.sim import reference, simulation
from gebt.sgba import FORWARD_ALONG_WALL, STATE_NAMES, SGBAParams, SGBAReference, parse_sgba_spec
from gebt.world import empty_room, random_room
from helpers import run

# SGBA's flights as SPEC 2 flies them (block: on after a contact); the default, stop, ends one at its crash
fly = functools.partial(simulation.fly, crash="block")
simulate = functools.partial(simulation.simulate, crash="block")
reference_episode = functools.partial(reference.reference_episode, crash="block")

NEAR_WEST_WALL = (0.5, 3.0, math.pi)   # 0.5 m from the west wall, facing it
NEAR_EAST_WALL = (5.5, 3.0, 0.0)       # its mirror image about x = 3


# --- kernel vs reference ---------------------------------------------------------------------------------

CASES = [
    ("sgba:start=turnToFindWall", random_room(22), 0.02),
    ("sgba:start=turnToFindWall", random_room(27), 0.02),
    ("sgba", random_room(1), 0.02),
    ("sgba:start=forward,direction=1", random_room(2), 0.02),
    ("sgba:ref=0.3,speed=0.4,start=forward", random_room(5), 0.05),
    ("sgba", empty_room(start=NEAR_WEST_WALL), 0.02),
    ("sgba:direction=1,rate=0.7", empty_room(start=NEAR_EAST_WALL), 0.0),
]


@pytest.mark.parametrize("case", range(len(CASES)))
def test_kernel_flies_sgba_like_the_python_reference(case):
    spec, m, sigma = CASES[case]
    ref, rows = reference_episode(SGBAReference(parse_sgba_spec(spec)), m, duration=20.0, sensor_noise=sigma,
                                  noise_seed=3)
    ep = fly(spec, m, duration=20.0, sensor_noise=sigma, noise_seed=3, trace=True)
    rows = np.array(rows)
    assert ep.trajectory.shape == rows.shape
    # commands (cmd_u, cmd_v, cmd_r) and states, tick for tick
    np.testing.assert_array_equal(ep["state"], rows[:, -1])
    np.testing.assert_allclose(ep.trajectory, rows, rtol=0, atol=1e-9)
    assert ep.metrics["collisions"] == ref["collisions"]
    assert ep.metrics["fitness"] == pytest.approx(ref["fitness"], abs=1e-9)
    assert len(set(ep["state"].tolist())) >= 3  # the episode exercises the state machine
    # the batched kernel flies the same episode
    batch = simulate([spec], [m], duration=20.0, sensor_noise=sigma, noise_seed=3)
    assert batch.fitness[0, 0] == ep.metrics["fitness"]
    np.testing.assert_array_equal(batch.final_pose[0, 0], ep.metrics["final_pose"])


def test_sgba_commands_the_lateral_speed():
    ep = fly("sgba", empty_room(start=NEAR_WEST_WALL), duration=30.0)
    assert np.any(ep["cmd_v"] != 0.0) and np.any(ep["v"] != 0.0)


# --- resolving -------------------------------------------------------------------------------------------

def test_resolve_sgba_specs():
    c = resolve("sgba")
    assert isinstance(c, SGBAController) and c.kind == CTRL_SGBA and c.name == "sgba"
    assert c.settings == SGBAParams()
    c = resolve("sgba:ref=0.3,direction=1")
    assert c.settings == SGBAParams(ref=0.3, direction=1) and c.name == "sgba:ref=0.3,direction=1"
    np.testing.assert_array_equal(c.params(), SGBAParams(ref=0.3, direction=1).array())
    for spec, reason in [("sgba:reff=0.3", "unknown parameter 'reff'"), ("sgba:direction=0", "direction"),
                         ("sgba:ref=x", "ref must be a number"), ("sgba:ref=0.3,ref=0.2", "given twice")]:
        with pytest.raises(GebtError, match=reason):
            resolve(spec)


def test_simulate_mixes_trees_and_sgba():
    r = simulate(["baseline", "sgba", "sgba:start=turnToFindWall"], range(3), duration=10.0)
    assert r.names == ["baseline", "sgba", "sgba:start=turnToFindWall"]
    alone = simulate(["sgba"], range(3), duration=10.0)
    np.testing.assert_array_equal(r.fitness[1], alone.fitness[0])
    base = simulate(["baseline"], range(3), duration=10.0)
    np.testing.assert_array_equal(r.fitness[0], base.fitness[0])


# --- behaviour in the empty room -------------------------------------------------------------------------

def laps(ep):
    """Signed laps round the room's centre (positive: counter-clockwise)."""
    angle = np.unwrap(np.arctan2(ep["y"] - 3.0, ep["x"] - 3.0))
    return (angle[-1] - angle[0]) / (2 * math.pi)


def share_at_ref(ep, side):
    """Share of the ticks from the first forwardAlongWall on with the true `side` range in 0.4 +- 0.1 m."""
    state = ep["state"].astype(int)
    assert np.any(state == FORWARD_ALONG_WALL)
    first = int(np.argmax(state == FORWARD_ALONG_WALL))
    return float(np.mean(np.abs(ep[side][first:] - 0.4) <= 0.1))


@pytest.mark.parametrize("spec, start, side, turn", [
    ("sgba", NEAR_WEST_WALL, "left", -1),
    ("sgba:direction=1", NEAR_EAST_WALL, "right", 1),
    ("sgba", (3.0, 3.0, 0.0), "left", -1),
])
def test_goes_round_the_empty_room_at_ref_from_the_wall(spec, start, side, turn):
    # wall on the left: round the room clockwise; on the right: counter-clockwise
    ep = fly(spec, empty_room(start=start), duration=90.0, noise_seed=4, trace=True)
    assert ep.metrics["collisions"] == 0
    assert share_at_ref(ep, side) >= 0.7  # "most of the time"; about 0.85 is typical
    assert turn * laps(ep) >= 1.0
    other = "right" if side == "left" else "left"
    assert np.median(ep[other]) > 1.0  # the wall it follows is on `side`, not on the other one


def test_direction_plus_one_mirrors_minus_one_in_the_empty_room():
    # Without noise the two episodes are mirror images about x = 3 (to rounding), state for state.
    a = fly("sgba", empty_room(start=NEAR_WEST_WALL), duration=90.0, sensor_noise=0.0, trace=True)
    b = fly("sgba:direction=1", empty_room(start=NEAR_EAST_WALL), duration=90.0, sensor_noise=0.0, trace=True)
    np.testing.assert_array_equal(a["state"], b["state"])
    np.testing.assert_allclose(b["x"], 6.0 - a["x"], atol=1e-9)
    np.testing.assert_allclose(b["y"], a["y"], atol=1e-9)
    np.testing.assert_allclose(np.cos(b["psi"]), -np.cos(a["psi"]), atol=1e-9)
    np.testing.assert_allclose(np.sin(b["psi"]), np.sin(a["psi"]), atol=1e-9)
    np.testing.assert_allclose(b["cmd_v"], -a["cmd_v"], atol=1e-12)
    np.testing.assert_allclose(b["cmd_r"], -a["cmd_r"], atol=1e-12)
    np.testing.assert_allclose(b["left"], a["right"], atol=1e-9)
    assert len(set(a["state"].tolist())) >= 4


def test_without_a_wall_in_reach_it_keeps_turning_to_find_one():
    # The follower alone, started in turnToFindWall in the middle of the room, never sees a wall within
    # ref/cos(0.78) + 0.2 m: it turns on the spot (what SGBA's outer FORWARD state is there to prevent).
    ep = fly("sgba:start=turnToFindWall", empty_room(), duration=20.0, trace=True)
    assert set(ep["state"].tolist()) == {2.0} and ep.metrics["distance"] == 0.0


# --- the CLI ---------------------------------------------------------------------------------------------

def test_cli_simulate_sgba_trace(tmp_path):
    out = tmp_path / "run"
    r = run("simulate", "sgba", "--map-seed", 1, "--duration", 30, "--trace", "-o", out)
    assert r.exit_code == 0, r.output
    rows = list(csv.reader((out / "trajectory.csv").open()))
    assert rows[0][-1] == "state" and len(rows) == 1 + 600
    states = [row[-1] for row in rows[1:]]
    assert set(states) <= set(STATE_NAMES) and states[0] == "forward" and len(set(states)) >= 3
    ep = fly("sgba", 1, duration=30.0, trace=True)
    assert states == [STATE_NAMES[int(s)] for s in ep["state"]]
    assert json.loads((out / "metrics.json").read_text())["controller"] == "sgba"
    assert (out / "trajectory.png").read_bytes()[:4] == b"\x89PNG"
    from gebt.views.plots import plt, trajectory_figure

    fig = trajectory_figure(ep, by_state="state")  # the figure the command saved: coloured by state
    labels = {t.get_text().split(" (")[0] for t in fig.axes[0].get_legend().get_texts()}
    plt.close(fig)
    assert set(states) <= labels
    # without --trace the CSV keeps the simulator's columns
    r = run("simulate", "sgba", "--duration", 2, "-o", tmp_path / "plain")
    assert r.exit_code == 0, r.output
    assert "state" not in (tmp_path / "plain" / "trajectory.csv").read_text().splitlines()[0]


def test_cli_simulate_refuses_bad_sgba_input(tmp_path):
    for args, reason in [(["sgba:ref=0"], "ref must be a positive number"),
                         (["sgba:wall=left"], "unknown parameter 'wall'"),
                         (["sgba:direction=2"], "direction must be -1")]:
        r = run("simulate", *args, "--duration", 1, "-o", tmp_path / "out")
        assert r.exit_code == 2 and r.output.startswith("error: ") and reason in r.output, r.output
        assert not (tmp_path / "out").exists()
