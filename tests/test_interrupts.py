"""An evolution interrupted anywhere (SIGINT or SIGKILL, at start-up, in selection, variation, the kernel,
a checkpoint write, the final outputs, the very end) and resumed ends bit-identical to a straight run.

The moments are exact (tests/fault_driver.py signals from inside the function that runs then), so nothing
here depends on timing. scripts/stress_resume.py is the long version: every occurrence of every phase, and
signals at random times from outside."""

import importlib.util
import json
import os
import signal
import subprocess
import sys
import time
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


# --- Ctrl-C on a local Dask cluster (--workers 2) --------------------------------------------------------
# A terminal's Ctrl-C goes to the whole process group: the command and its cluster's worker processes. The
# command runs in a session of its own, so the driver's PGINT reaches it and its workers, not pytest.

HANG = 180  # s: only a hang takes this long (a run here takes some 15 s, the shutdown after Ctrl-C 1-2 s)
cluster_only = pytest.mark.skipif(importlib.util.find_spec("distributed") is None, reason="needs Dask")


def in_own_group(args: list) -> tuple[int, str]:
    """(exit code, stderr) of the driver run in a session of its own; no process of its group outlives it."""
    p = subprocess.Popen([sys.executable, str(DRIVER), *args], stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                         text=True, start_new_session=True)
    try:
        _, err = p.communicate(timeout=HANG)
    except subprocess.TimeoutExpired:
        os.killpg(p.pid, signal.SIGKILL)
        p.communicate()
        pytest.fail(f"{args[:3]}: no exit {HANG} s after the signal")
    deadline = time.monotonic() + 30  # the workers are joined before the command exits; this only bounds a leak
    while (left := group_members(p.pid)) and time.monotonic() < deadline:
        time.sleep(0.2)
    assert not left, f"still running after the command exited: {left}"
    return p.returncode, err


def group_members(pgid: int) -> list[str]:
    """The live processes of a process group (zombies are dead: a container's init may never reap them)."""
    out = []
    for stat in Path("/proc").glob("[0-9]*/stat"):
        try:
            fields = stat.read_text().rsplit(")", 1)[1].split()
            if int(fields[2]) == pgid and fields[0] != "Z":
                out.append((stat.parent / "cmdline").read_text().replace("\0", " ")[:100])
        except (OSError, IndexError, ValueError):
            pass  # it exited while being read
    return out


def assert_one_line(err: str, *words: str) -> None:
    lines = err.strip().splitlines()
    assert len(lines) == 1 and "Traceback" not in err and all(w in lines[0] for w in words), err


@cluster_only
@pytest.mark.parametrize("phase,n", [("spawn", 1), ("gather", 3), ("checkpoint", 2), ("close", 1)])
def test_ctrl_c_on_a_cluster_stops_evolve_cleanly_and_it_resumes_bit_identical(tmp_path, straight, phase, n):
    run = tmp_path / "run"
    code, err = in_own_group([phase, str(n), "PGINT", *ARGS, "--workers", "2", "-q", "-o", str(run)])
    assert code == 130, (code, err)
    if phase == "spawn":  # before the run folder was made
        assert_one_line(err, "interrupted before the run began; nothing was written")
        assert not run.exists()
        return
    assert_one_line(err, "interrupted", f"gebt evolve --resume {run}")
    resumed = subprocess.run([sys.executable, "-m", "gebt.cli", "evolve", "--resume", str(run), "-q"],
                             capture_output=True, text=True)
    assert resumed.returncode == 0, resumed.stderr
    assert not list(run.rglob("*.tmp"))
    assert outputs(run) == straight


STUDY = {"study": {"name": "tiny"}, "base": {"population": 8, "generations": 6, "duration": 6.0, "checkpoint_every": 2},
         "grid": {"seed": [1, 2, 3]}, "heldout": {"maps": 3, "duration": 8.0, "resamples": 200}}


def study_files(folder: Path) -> dict:
    """Every file of a study folder but those that record wall time or a resume, its own path cut out."""
    out = {}
    for p in sorted(folder.rglob("*")):
        name = str(p.relative_to(folder))
        if p.is_file() and p.name not in ("timing.csv", "checkpoint.prev.json", "checkpoint.json"):
            out[name] = p.read_bytes().replace(str(folder).encode(), b"<study>")
    return out


@pytest.fixture(scope="module")
def study_file(tmp_path_factory):
    import tomli_w

    path = tmp_path_factory.mktemp("spec") / "tiny.toml"
    path.write_text(tomli_w.dumps(STUDY))
    return path


@pytest.fixture(scope="module")
def straight_study(tmp_path_factory, study_file):
    out = tmp_path_factory.mktemp("straight_study") / "study"
    done = subprocess.run([sys.executable, "-m", "gebt.cli", "study", str(study_file), "-q", "-o", str(out)],
                          capture_output=True, text=True)
    assert done.returncode == 0, done.stderr
    return study_files(out)


@cluster_only
@pytest.mark.parametrize("phase,n", [("wait", 1), ("gather", 1)])  # runs in flight; the held-out comparison
def test_ctrl_c_on_a_cluster_stops_a_study_cleanly_and_it_resumes_bit_identical(tmp_path, study_file,
                                                                                straight_study, phase, n):
    out = tmp_path / "study"
    code, err = in_own_group([phase, str(n), "PGINT", "study", str(study_file), "--workers", "2", "-q",
                              "-o", str(out)])
    assert code == 130, (code, err)
    assert_one_line(err, "interrupted", "run the same command again to resume")
    again = subprocess.run([sys.executable, "-m", "gebt.cli", "study", str(study_file), "-q", "-o", str(out)],
                           capture_output=True, text=True)
    assert again.returncode == 0, again.stderr
    assert not list(out.rglob("*.tmp"))
    assert study_files(out) == straight_study


@cluster_only
def test_ctrl_c_on_a_cluster_stops_compare_cleanly_and_writes_nothing(tmp_path):
    out = tmp_path / "cmp"
    code, err = in_own_group(["gather", "2", "PGINT", "compare", "baseline", "sgba", "--maps", "6", "--duration",
                              "20", "--resamples", "200", "--workers", "2", "-o", str(out)])
    assert code == 130, (code, err)
    assert_one_line(err, f"interrupted: nothing was written to {out}")
    assert not out.exists()
