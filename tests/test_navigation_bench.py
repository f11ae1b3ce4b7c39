"""`gebt bench --task navigation` (issue 12 item 10): the navigation batch beside wall-following's in one
process, with the cost ratio per agent-step, and a whole navigation evolution. What was measured is
checked, never a speed (no test may depend on machine load)."""

import re

import numpy as np

from gebt.bench import baseline_mutants, evolve_figures, kernel_figures
from gebt.sensors import EXPLORATION
from gebt.trees import load_tree, walk
from helpers import run


def test_navigation_mutants_come_from_the_navigation_baseline():
    trees = baseline_mutants(5, task="navigation")
    assert trees[0] == load_tree("baseline", EXPLORATION)
    assert any(t != trees[0] for t in trees[1:])
    assert max(n.sensor for t in trees for n, _ in walk(t) if hasattr(n, "sensor")) < len(EXPLORATION)


def test_kernel_figures_fly_the_task_for_its_duration():
    f = kernel_figures(2, 2, task="navigation", crash="block")
    assert f["task"] == "navigation" and f["duration_s"] == 600.0 and f["agent_steps"] == 2 * 2 * 12000
    assert f["agent_steps_per_cpu_s"] > 0
    # under the default, stop, the steps a crash cut short are not flown, so they are not counted
    from gebt.bench import flown_steps
    from gebt.sim.simulation import simulate

    res = simulate(baseline_mutants(2, task="navigation"), range(4), task="navigation")
    crashed = ~np.isnan(res.crash_time)
    assert crashed.any()  # one of the 8 flights crashes today (the baseline's follower rarely does)
    ticks = np.where(crashed, np.round(res.crash_time / 0.05) + 1, 12000)
    assert flown_steps(res) == ticks.sum() < 2 * 4 * 12000
    assert kernel_figures(2, 4, task="navigation")["agent_steps"] == flown_steps(res)


def test_bench_navigation_prints_both_batches_and_their_ratio():
    r = run("bench", "--task", "navigation", "--trees", 2, "--maps", 2, "--duration", 2, "--no-decode")
    assert r.exit_code == 0, r.output
    assert "navigation batch: 2 trees x 2 maps x 2 s = 160 agent-steps" in r.output
    assert "wall-following batch: 2 trees x 2 maps x 2 s = 160 agent-steps" in r.output
    ratio = float(re.search(r"navigation costs ([\d.]+) x wall-following's CPU time per agent-step", r.output)[1])
    assert ratio > 0
    assert r.output.count("load average") == 2


def test_bench_workers_and_perturb_are_wall_following_only():
    r = run("bench", "--task", "navigation", "--workers", 2)
    assert r.exit_code == 2 and "error: --workers measures the wall-following batch only" in r.output
    r = run("bench", "--task", "navigation", "--perturb", "crazyflie")
    assert r.exit_code == 2 and "error: --perturb measures the wall-following batch only" in r.output


def test_evolve_figures_run_the_task():
    e = evolve_figures(task="navigation", population=4, generations=2, duration=2.0)
    assert e["task"] == "navigation" and e["duration_s"] == 2.0 and e["generations"] == 2
    assert e["wall_s"] >= e["kernel_s"] > 0


def test_bench_extended_flies_the_extended_set_beside_the_seven_and_prints_their_ratio():
    f = kernel_figures(2, 2, duration=2.0, task="navigation", sensors="extended")
    assert f["agent_steps"] == 2 * 2 * 40  # its trees read rssi_level or returning: refused under the seven
    r = run("bench", "--task", "navigation", "--sensors", "extended", "--trees", 2, "--maps", 2, "--duration", 2,
            "--no-decode")
    assert r.exit_code == 0, r.output
    ratio = re.search(r"the extended sensors cost ([\d.]+) x the exploration sensors' CPU time", r.output)
    assert ratio and float(ratio[1]) > 0
