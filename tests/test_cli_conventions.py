"""Conventions every command keeps: data on stdout and messages on stderr, quiet end on a closed pipe, one
missing-file message form, one set of figure formats, text commands print without -o."""

import os
import subprocess
import sys

import pytest

from helpers import run


def test_wrote_messages_go_to_stderr_for_every_command(tmp_path):
    runs = {
        "encode": run("encode", "baseline", "-o", tmp_path / "g.txt"),
        "map": run("map", "--seed", 1, "-o", tmp_path / "m.png"),
        "simulate": run("simulate", "baseline", "--duration", 2, "-o", tmp_path / "sim"),
        "show": run("show", "baseline", "-o", tmp_path / "t.svg"),
        "export": run("export", "baseline", "--to", "dot", "-o", tmp_path / "t.dot"),
        "transform": run("transform", "baseline", "--yaw-scale", 2, "-o", tmp_path / "t.bt"),
        "trajectories": run("trajectories", "baseline", "--map-seed", 1, "--duration", 2, "-o", tmp_path / "tr.png"),
        "compare": run("compare", "baseline", "sgba", "--maps", 2, "--duration", 2, "--resamples", 10,
                       "-o", tmp_path / "cmp"),
    }
    for name, r in runs.items():
        assert r.exit_code == 0, (name, r.output)
        assert "wrote" in r.stderr and "wrote" not in r.stdout, name
    # the data stay on stdout
    assert "fitness" in runs["simulate"].stdout and "fitness" in runs["trajectories"].stdout
    assert "held-out maps" in runs["compare"].stdout


def test_a_closed_pipe_ends_the_command_quietly(tmp_path):
    # stdout is a pipe whose reader has already gone, so the first write fails (as `| head -1` makes a later
    # one fail); the command must neither print "error: Broken pipe" nor a traceback
    read_end, write_end = os.pipe()
    os.close(read_end)
    env = {**os.environ, "PYTHONPATH": os.pathsep.join(sys.path)}
    try:
        p = subprocess.run([sys.executable, "-m", "gebt.cli", "show", "baseline"], stdout=write_end,
                           stderr=subprocess.PIPE, env=env, timeout=120)
    finally:
        os.close(write_end)
    assert p.stderr.decode() == ""
    assert p.returncode == 1  # click's status for a closed stdout; not 2, the bad-input status


@pytest.mark.parametrize("args, message", [
    (["show", "none.bt"], "none.bt: no such tree file"),
    (["decode", "none.txt"], "none.txt: no such genotype file"),
    (["import", "none.xml"], "none.xml: no such BehaviorTree.CPP XML file"),
    (["plot-evolution", "none"], "none: no such run folder"),
    (["report", "none"], "none: no such run folder"),
    (["simulate", "none.bt"], "none.bt: no such controller file or run folder"),
    (["compare", "baseline", "none.bt"], "none.bt: no such controller file or run folder"),
    (["simulate", "baseline", "--map", "none.json"], "none.json: no such map file"),
    (["evolve", "--config", "none.toml"], "none.toml: no such config file"),
])
def test_one_missing_file_message_form(tmp_path, monkeypatch, args, message):
    monkeypatch.chdir(tmp_path)
    r = run(*args)
    assert r.exit_code == 2
    assert r.stderr.startswith(f"error: {message}") and r.stderr.count("\n") == 1


def test_every_figure_command_takes_png_svg_and_pdf(tmp_path):
    from gebt.evolution import evolve

    evolve(population=4, generations=2, duration=2.0, out=tmp_path / "run", progress=False)
    for suffix in ("png", "svg", "pdf"):
        for args in (["show", "baseline"], ["map", "--seed", 2],
                     ["trajectories", "baseline", "--map-seed", 1, "--duration", 1],
                     ["plot-evolution", tmp_path / "run"]):
            out = tmp_path / f"{args[0]}.{suffix}"
            r = run(*args, "-o", out)
            assert r.exit_code == 0, r.output
            assert out.stat().st_size > 0
        r = run(*args[:2], "-o", tmp_path / "x.jpg")
        assert r.exit_code == 2 and ".png, .svg or .pdf" in r.stderr


def test_transform_prints_without_o():
    r = run("transform", "baseline", "--threshold-offset", 0.05)
    assert r.exit_code == 0
    assert r.stdout.startswith("# baseline, transformed for the reality gap: threshold_offset=0.05")
    assert "front < 0.2\n" in r.stdout and r.stderr == ""
