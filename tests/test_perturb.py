"""The perturbation model (gebt.sim.perturb, docs/simulator.md#perturbations): kernel against the reference under
perturbations, each perturbation's effect on scripted flights, nominal = today bit for bit, common random
numbers, bad ranges refused in one line."""

import functools
import math

import numpy as np
import pytest
from click.testing import CliRunner

from gebt import load_tree, parse_tree
from gebt.cli import main
from gebt.errors import GebtError
from gebt.sim.perturb import NAMES, PRESETS, Perturbation, from_text, resolve
from gebt.sim import simulation
from gebt.world import empty_room, random_room

from test_simulator import agree_with_reference as agree
from test_simulator import mutants

BASELINE = load_tree("baseline")
AHEAD = parse_tree("selector\n    action speed=0.3 yaw=0.0\n")
TURN = parse_tree("selector\n    action speed=0.0 yaw=1.0\n")
CENTRE = empty_room(start=(3.0, 3.0, 0.0))  # 3 m to every wall: front/left/right/back read 2.93..3 m
# written against block, the physics the perturbations act on; the default, stop, would end flights at a crash
fly = functools.partial(simulation.fly, crash="block")
simulate = functools.partial(simulation.simulate, crash="block")


# --- kernel against the reference ------------------------------------------------------------------------


CASES = [
    (BASELINE, 0, "crazyflie", {}),
    (BASELINE, 3, {"command_latency": 4, "sensing_latency": [0, 6]}, {"sensor_period": 0.1}),
    (BASELINE, 7, {"ranger_dropout": 0.2, "ranger_bias": -0.03, "ranger_scale_error": 0.1}, {}),
    (BASELINE, 2, {"position_drift": 0.05, "k_v": [1.0, 4.0], "k_r": 5.0}, {"crash": "hold"}),
    (BASELINE, 4, {"yaw_gain": [0.5, 2.0], "speed_gain": 1.3}, {"crash": "stop"}),
    ("sgba", 5, "crazyflie", {"sensor_noise": 0.0}),
]


@pytest.mark.parametrize("case", range(len(CASES)))
def test_kernel_matches_the_reference_under_perturbations(case):
    controller, seed, perturb, options = CASES[case]
    agree(controller, random_room(seed), duration=20.0, perturb=perturb, **options)


@pytest.mark.parametrize("controller, perturb", [
    ("wall follower", "crazyflie"),
    ("sgba", {"command_latency": 3, "sensing_latency": [1, 4], "position_drift": 0.02, "ranger_dropout": 0.1}),
])
def test_the_navigation_task_flies_perturbed_as_its_reference_does(controller, perturb):
    from test_navigation_kernel import WALL_FOLLOWER
    from test_navigation_kernel import agree as agree_navigation

    from gebt.tasks import make_map

    ep, _ = agree_navigation(WALL_FOLLOWER if controller == "wall follower" else controller,
                             make_map("navigation", 104), 40.0, perturb=perturb)
    assert ep.settings["perturb"]


def test_mutants_agree_with_the_reference_under_the_preset():
    for t in mutants(3, seed=5):
        agree(t, random_room(11), duration=15.0, perturb="crazyflie")


# --- nominal is today's simulator --------------------------------------------------------------------------


def test_a_nominal_perturbation_flies_exactly_as_none():
    trees = mutants(4, seed=1) + [BASELINE]
    plain = simulate(trees, range(3), duration=30.0)
    for spec in ({}, "none", Perturbation.of({"k_v": 2.0, "yaw_gain": 1.0}), ""):
        again = simulate(trees, range(3), duration=30.0, perturb=spec)
        for name in ("fitness", "collisions", "distance", "coverage", "final_pose"):
            np.testing.assert_array_equal(getattr(again, name), getattr(plain, name))
        assert again.perturb == {}
    ep = fly(BASELINE, 2, duration=30.0, perturb="none")
    np.testing.assert_array_equal(ep.trajectory, fly(BASELINE, 2, duration=30.0).trajectory)
    assert "perturb" not in ep.settings


def test_nominal_figures_from_before_the_model_still_come_out():
    """Figures main flew before the perturbation model existed (commit ba4471c), to the last digit."""
    res = simulate([BASELINE, "sgba"], range(3), duration=60.0)  # block: then the only model
    assert res.fitness.tolist() == (
        [[6.2512355590333, 5.889819156408266, 6.480345244112598],
         [4.804516483279428, 5.444255078817281, 1.417231048372904]])


def test_the_sensor_noise_stream_is_untouched_by_the_perturbation_draws():
    """Dropout coins and drift steps come from the second stream: with ranges that make the draws but (almost)
    never act, the noisy readings are today's."""
    tiny = {"ranger_dropout": [0.0, 1e-300], "position_drift": [0.0, 1e-300]}
    a = fly(AHEAD, 1, duration=10.0)
    b = fly(AHEAD, 1, duration=10.0, perturb=tiny)
    np.testing.assert_allclose(b["front_noisy"], a["front_noisy"], atol=1e-12)
    np.testing.assert_allclose(b["x"], a["x"], atol=1e-9)


# --- each perturbation's effect on scripted flights -----------------------------------------------------------


def test_bias_shifts_every_reading_by_exactly_b_and_scale_multiplies():
    a = fly(AHEAD, CENTRE, duration=2.0, sensor_noise=0.0)
    b = fly(AHEAD, CENTRE, duration=2.0, sensor_noise=0.0, perturb={"ranger_bias": 0.05})
    for col in ("front", "left", "right", "back"):
        np.testing.assert_array_equal(b[col], a[col])  # the true ranges, and so the path, are the same
        np.testing.assert_allclose(b[col + "_noisy"] - a[col + "_noisy"], 0.05, atol=1e-12)
    s = fly(AHEAD, CENTRE, duration=2.0, sensor_noise=0.0, perturb={"ranger_scale_error": -0.1})
    np.testing.assert_allclose(s["left_noisy"], 0.9 * a["left"], atol=1e-12)


def test_dropout_one_reads_max_range_and_a_share_p_drops_out():
    ep = fly(AHEAD, CENTRE, duration=2.0, perturb={"ranger_dropout": 1.0})
    for col in ("front_noisy", "left_noisy", "right_noisy", "back_noisy"):
        assert (ep[col] == 4.0).all()
    ep = fly(TURN, CENTRE, duration=60.0, perturb={"ranger_dropout": 0.25})
    share = (ep["left_noisy"] == 4.0).mean()
    assert 0.2 < share < 0.3


def test_command_latency_delays_the_command_by_exactly_n_ticks():
    a = fly(TURN, CENTRE, duration=3.0, sensor_noise=0.0)
    for n in (1, 5):
        b = fly(TURN, CENTRE, duration=3.0, sensor_noise=0.0, perturb={"command_latency": n})
        assert (b["r"][:n + 1] == 0.0).all() and b["r"][n + 1] > 0.0
        np.testing.assert_array_equal(b["r"][n:], a["r"][:len(a["r"]) - n])  # the same response, n ticks later
        np.testing.assert_array_equal(b["cmd_r"], a["cmd_r"])  # what the tree chose did not change


def test_sensing_latency_shows_the_controller_readings_n_ticks_old():
    a = fly(AHEAD, CENTRE, duration=3.0)  # flying at a wall: the front reading falls tick by tick
    b = fly(AHEAD, CENTRE, duration=3.0, perturb={"sensing_latency": 3})
    np.testing.assert_array_equal(b["front"], a["front"])
    np.testing.assert_array_equal(b["front_noisy"][3:], a["front_noisy"][:-3])
    assert (b["front_noisy"][:3] == a["front_noisy"][0]).all()  # before 3 ticks: the first reading


def test_yaw_gain_two_doubles_the_yaw_step_and_speed_gain_the_speed_step():
    a = fly(TURN, CENTRE, duration=1.0, sensor_noise=0.0)
    b = fly(TURN, CENTRE, duration=1.0, sensor_noise=0.0, perturb={"yaw_gain": 2.0})
    assert b["r"][1] == pytest.approx(2 * a["r"][1], abs=1e-15)  # the first step: k_r x gain x r_c x dt
    c = fly(AHEAD, CENTRE, duration=1.0, sensor_noise=0.0, perturb={"speed_gain": 0.5})
    d = fly(AHEAD, CENTRE, duration=1.0, sensor_noise=0.0)
    np.testing.assert_allclose(c["u"], 0.5 * d["u"], atol=1e-15)


def test_response_constants_set_the_first_step():
    for kv, kr in ((1.0, 5.0), (4.0, 20.0)):
        ahead = fly(AHEAD, CENTRE, duration=0.5, sensor_noise=0.0, perturb={"k_v": kv})
        turn = fly(TURN, CENTRE, duration=0.5, sensor_noise=0.0, perturb={"k_r": kr})
        assert ahead["u"][1] == pytest.approx(kv * 0.3 * 0.05, abs=1e-15)
        assert turn["r"][1] == pytest.approx(kr * 1.0 * 0.05, abs=1e-15)


def test_drift_moves_a_hovering_drone_as_a_random_walk():
    hover = parse_tree("selector\n    action speed=0.0 yaw=0.0\n")
    still = fly(hover, CENTRE, duration=20.0)
    assert (still["x"] == 3.0).all()
    ep = fly(hover, CENTRE, duration=20.0, perturb={"position_drift": 0.05})
    steps = np.hypot(np.diff(ep["x"]), np.diff(ep["y"]))
    # per tick and axis N(0, 0.05^2 dt): a step's mean length is sigma sqrt(pi / 2) in 2-D
    assert np.mean(steps) == pytest.approx(0.05 * math.sqrt(0.05) * math.sqrt(math.pi / 2), rel=0.1)


# --- per-episode draws, common random numbers --------------------------------------------------------------


def test_every_controller_on_a_map_meets_the_same_perturbation():
    """Fixed per map: a drawn latency makes the same readings-seen for two trees that fly alike until then."""
    spec = {"sensing_latency": [0, 8], "ranger_bias": [-0.05, 0.05]}
    a = fly(AHEAD, 4, duration=1.0, perturb=spec, sensor_noise=0.0)
    b = fly(parse_tree("selector\n    action speed=0.3 yaw=0.0\n    action speed=0.1 yaw=0.0\n"), 4,
            duration=1.0, perturb=spec, sensor_noise=0.0)
    np.testing.assert_array_equal(a["front_noisy"], b["front_noisy"])
    # the draw differs between maps and between noise seeds
    bias = [fly(AHEAD, m, duration=0.05, perturb={"ranger_bias": [-0.05, 0.05]}, sensor_noise=0.0, noise_seed=n)
            for m, n in ((1, 0), (2, 0), (1, 1))]
    drawn = [e["front_noisy"][0] - e["front"][0] for e in bias]
    assert drawn[0] != drawn[1] and drawn[0] != drawn[2]


def test_drawn_values_spread_over_the_range():
    res = [fly(AHEAD, m, duration=0.05, sensor_noise=0.0, perturb={"ranger_bias": [-0.05, 0.05]})
           for m in range(40)]
    biases = np.array([e["front_noisy"][0] - e["front"][0] for e in res])
    assert biases.min() >= -0.05 - 1e-12 and biases.max() <= 0.05 + 1e-12
    assert biases.std() > 0.02  # uniform on 0.1 m: sd 0.029
    lat = Perturbation.of({"command_latency": [2, 3]})
    seen = set()
    for m in range(20):
        ep = fly(TURN, m, duration=0.5, sensor_noise=0.0, perturb=lat)
        seen.add(int(np.argmax(ep["r"] > 0)) - 1)
    assert seen == {2, 3}


# --- forms and refusals ------------------------------------------------------------------------------------


def test_the_kernel_reads_the_parameters_in_their_order():
    from gebt.sim import kernel as K
    from gebt.sim.perturb import LATENCY_MAX, PARAMS

    assert len(PARAMS) == K.N_PERTURB and LATENCY_MAX == K.LATENCY_MAX
    for name, index in (("command_latency", K.P_CMD_LATENCY), ("sensing_latency", K.P_SENSE_LATENCY),
                        ("ranger_bias", K.P_BIAS), ("ranger_scale_error", K.P_SCALE),
                        ("ranger_dropout", K.P_DROPOUT), ("yaw_gain", K.P_YAW_GAIN),
                        ("speed_gain", K.P_SPEED_GAIN), ("k_v", K.P_KV), ("k_r", K.P_KR),
                        ("position_drift", K.P_DRIFT)):
        assert NAMES[index] == name
    assert [p.nominal for p in PARAMS][K.P_KV:K.P_KR + 1] == [K.K_V, K.K_R]
    assert [p.integer for p in PARAMS] == [True, True] + [False] * 8  # the kernel floors indices <= 1


def test_text_form_round_trips_and_presets_are_valid():
    p = resolve("crazyflie")
    assert from_text(p.to_text()) == p and set(p.changed()) == set(NAMES)
    assert resolve("none").nominal and resolve(None).nominal and str(resolve("")) == "none"
    for name in PRESETS:
        resolve(name).array(0.05)
    assert resolve("crazyflie").scaled(0.0).nominal and resolve("crazyflie").scaled(1.0) == p
    assert resolve("crazyflie").scaled(0.5)["command_latency"] == (1.0, 3.0)  # 2.5 rounds up


def test_a_perturbation_file(tmp_path):
    f = tmp_path / "p.toml"
    f.write_text("[perturb]\ncommand_latency = 3\nranger_bias = [-0.01, 0.02]\n")
    p = resolve(f)
    assert p["command_latency"] == (3.0, 3.0) and p["ranger_bias"] == (-0.01, 0.02)
    f.write_text("command_latency = [1, 2]\n")
    assert resolve(str(f))["command_latency"] == (1.0, 2.0)


@pytest.mark.parametrize("spec, words", [
    ({"ranger_bais": 0.1}, "unknown perturbation 'ranger_bais'"),
    ({"ranger_dropout": [0.5, 0.1]}, "'ranger_dropout' range [0.5, 0.1] has lo > hi"),
    ({"ranger_dropout": 1.5}, "'ranger_dropout' must be in [0, 1]"),
    ({"command_latency": 25}, "'command_latency' must be in [0, 20] ticks"),
    ({"command_latency": 2.5}, "'command_latency' is a whole number of ticks"),
    ({"yaw_gain": [1, 2, 3]}, "'yaw_gain' is a value or a [lo, hi] range"),
    ({"k_r": "fast"}, "'k_r' must be a finite number"),
    ({"k_r": 30.0}, "'k_r' of 30/s with a 0.05 s tick overshoots"),
    ("crazyfly", "unknown perturbation 'crazyfly'"),
    ("yaw_gain=2:x", "'yaw_gain' must be a number or lo:hi"),
])
def test_bad_perturbations_are_refused_naming_the_key(spec, words):
    with pytest.raises(GebtError) as e:
        simulate([AHEAD], [CENTRE], duration=1.0, perturb=spec)
    assert words in str(e.value) and "\n" not in str(e.value)


def test_the_cli_refuses_a_bad_range_in_one_line(tmp_path):
    f = tmp_path / "bad.toml"
    f.write_text("[perturb]\nranger_dropout = [0.5, 0.1]\n")
    for args in (["simulate", "baseline", "--duration", "1", "--perturb", str(f), "-o", str(tmp_path / "s")],
                 ["compare", "baseline", "--maps", "1", "--duration", "1", "--perturb", "k_v=0:2",
                  "-o", str(tmp_path / "c")]):
        r = CliRunner().invoke(main, args)
        assert r.exit_code == 2, r.output
        lines = [line for line in r.output.splitlines() if line.strip()]
        assert len(lines) == 1 and lines[0].startswith("error:") and "Traceback" not in r.output
    assert not (tmp_path / "s").exists() and not (tmp_path / "c").exists()


def test_a_traced_perturbed_flight_re_ticks_to_the_commands_it_chose():
    """The trace re-ticks the tree over the recorded readings (what the controller saw, latency included) and
    checks the commands: it must hold under perturbations too."""
    ep = fly(BASELINE, 2, duration=30.0, trace=True, perturb="crazyflie")
    assert ep.trace is not None and "action" in ep.columns


def test_perturbed_episodes_in_a_group_meet_what_they_would_alone():
    """A lockstep group draws its map's noise and perturbation streams once for all its lanes. A batch equals
    each tree flown alone (drawing its own)."""
    trees = mutants(3, seed=2)
    together = simulate(trees, range(2), duration=20.0, perturb="crazyflie")
    for i, t in enumerate(trees):
        alone = simulate([t], range(2), duration=20.0, perturb="crazyflie")
        np.testing.assert_array_equal(together.fitness[i], alone.fitness[0])
        np.testing.assert_array_equal(together.final_pose[i], alone.final_pose[0])
