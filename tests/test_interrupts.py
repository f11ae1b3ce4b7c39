"""An evolution interrupted anywhere (SIGINT or SIGKILL, at start-up, in selection, variation, the kernel,
a checkpoint write, the final outputs, the very end) and resumed ends bit-identical to a straight run.

The moments are exact (tests/fault_driver.py signals from inside the function that runs then), so nothing
here depends on timing. scripts/stress_resume.py is the long version: every occurrence of every phase, and
signals at random times from outside."""

import json
import subprocess
import sys
from pathlib import Path

import pytest

DRIVER = Path(__file__).with_name("fault_driver.py")
ARGS = ["evolve", "--seed", "7", "--population", "12", "--generations", "9", "--duration", "6",
        "--checkpoint-every", "3"]
# (phase, occurrence, signal): every phase once, both signals over the set
CASES = [("startup", 5, "KILL"), ("select", 4, "INT"), ("vary", 2, "KILL"), ("kernel", 5, "INT"),
         ("kernel", 4, "KILL"), ("checkpoint", 1, "KILL"), ("checkpoint", 2, "INT"), ("finish", 1, "INT"),
         ("end", 1, "KILL"),
         ("checkpoint", 4, "KILL")]  # the last write, after result.json: the run is finished, a temporary left


def outputs(run: Path) -> dict:
    """Every file a run leaves, but the ones that record wall time or the resume itself."""
    out = {}
    for p in sorted(run.rglob("*")):
        name = str(p.relative_to(run))
        if not p.is_file() or name in ("timing.csv", "checkpoint.prev.json"):
            continue
        if name == "checkpoint.json":
            data = json.loads(p.read_text())
            data.pop("timing")
            out[name] = data
        else:
            out[name] = p.read_bytes()
    return out


def straight_run(folder: Path, args: list) -> dict:
    """The outputs of an uninterrupted run."""
    run = folder / "run"
    done = subprocess.run([sys.executable, "-m", "gebt.cli", *args, "-q", "-o", str(run)], capture_output=True,
                          text=True)
    assert done.returncode == 0, done.stderr
    return outputs(run)


@pytest.fixture(scope="module")
def straight(tmp_path_factory):
    return straight_run(tmp_path_factory.mktemp("straight"), ARGS)


MULTI = [*ARGS, "--objectives", "fitness,collisions"]


@pytest.fixture(scope="module")
def straight_multi(tmp_path_factory):
    return straight_run(tmp_path_factory.mktemp("straight_multi"), MULTI)


@pytest.mark.parametrize("phase,n,sig", CASES)
def test_interrupted_anywhere_and_resumed_is_bit_identical(tmp_path, straight, phase, n, sig):
    interrupt_and_resume(tmp_path / "run", ARGS, phase, n, sig, straight)


@pytest.mark.parametrize("phase,n,sig", [("select", 3, "KILL"), ("kernel", 5, "INT")])
def test_an_interrupted_multi_objective_run_resumes_bit_identical(tmp_path, straight_multi, phase, n, sig):
    interrupt_and_resume(tmp_path / "run", MULTI, phase, n, sig, straight_multi)


def interrupt_and_resume(run: Path, args: list, phase: str, n: int, sig: str, straight: dict) -> None:
    hit = subprocess.run([sys.executable, str(DRIVER), phase, str(n), sig, *args, "-q", "-o", str(run)],
                         capture_output=True, text=True)
    expected = -9 if sig == "KILL" else 130
    assert hit.returncode == expected, (hit.returncode, hit.stderr)  # it really was interrupted
    if sig == "INT":
        assert "Traceback" not in hit.stderr and "interrupted" in hit.stderr, hit.stderr
        assert len(hit.stderr.strip().splitlines()) == 1, hit.stderr
    # resumed with the progress bar on (not -q): its import once shifted the random stream
    resumed = subprocess.run([sys.executable, "-m", "gebt.cli", "evolve", "--resume", str(run)],
                             capture_output=True, text=True)
    assert resumed.returncode == 0, resumed.stderr
    assert not list(run.rglob("*.tmp"))
    assert outputs(run) == straight


def test_a_complete_run_says_so_and_continues_for_more_generations(tmp_path, straight):
    from click.testing import CliRunner

    from gebt.cli import main

    short = [a if a != "9" else "5" for a in ARGS]
    run = tmp_path / "run"
    assert CliRunner().invoke(main, [*short, "-q", "-o", str(run)]).exit_code == 0
    again = CliRunner().invoke(main, ["evolve", "--resume", str(run), "-q"])
    assert again.exit_code == 0 and "the run is complete (5 generations); nothing to do" in again.output
    fewer = CliRunner().invoke(main, ["evolve", "--resume", str(run), "--generations", "3"])
    assert fewer.exit_code == 2 and "already has 5 generations" in fewer.output
    more = CliRunner().invoke(main, ["evolve", "--resume", str(run), "--generations", "9", "-q"])
    assert more.exit_code == 0, more.output
    assert outputs(run) == straight  # as the straight 9-generation run
