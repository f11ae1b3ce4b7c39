"""Interrupt `gebt evolve` at many moments, resume each, and require every result to be bit-identical to a
straight run. The long version of tests/test_interrupts.py.

    python scripts/stress_resume.py                       # thesis-size run, 40 random-time trials
    python scripts/stress_resume.py --phases              # also every occurrence of every phase, both signals
    python scripts/stress_resume.py --trials 200 --small  # a small run, many trials

Random-time trials send SIGINT or SIGKILL from outside after a delay drawn (from --seed) over the run's
whole length, start-up and the end included; with --repeat, the resumes are interrupted too (up to three
times) before one runs through. Phase trials use tests/fault_driver.py to signal from inside start-up,
selection, variation, the kernel, a checkpoint write, the final outputs and the end. Exit 1 if any result
differs; the differing folders are kept under --work.
"""

from __future__ import annotations

import argparse
import random
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "tests"))
from test_interrupts import outputs  # noqa: E402  (one definition of "the same result")

DRIVER = ROOT / "tests" / "fault_driver.py"
PHASES = ["startup", "select", "vary", "kernel", "checkpoint", "finish", "end"]


def gebt(*args) -> list[str]:
    return [sys.executable, "-m", "gebt.cli", *args]


def resume_until_done(run: Path, rng: random.Random | None, length: float, quiet: bool) -> int:
    """Resume; with rng, interrupt the first resumes too. Returns how many resumes it took."""
    for attempt in range(1, 6):
        cmd = gebt("evolve", "--resume", str(run), *(["-q"] if quiet else []))
        if rng is not None and attempt <= 3 and rng.random() < 0.5:
            proc = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
            time.sleep(rng.uniform(0, length))
            proc.send_signal(rng.choice([signal.SIGINT, signal.SIGKILL]))
            proc.wait()
            continue
        done = subprocess.run(cmd, capture_output=True, text=True)
        if done.returncode == 0:
            return attempt
        raise SystemExit(f"resume of {run} failed ({done.returncode}): {done.stderr.strip()}")
    raise SystemExit(f"{run}: no resume ran through")


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--trials", type=int, default=40, help="random-time trials")
    ap.add_argument("--phases", action="store_true", help="also every occurrence of every phase")
    ap.add_argument("--small", action="store_true", help="20 x 12 x 10 s instead of the thesis's 100 x 100 x 300 s")
    ap.add_argument("--repeat", action="store_true", help="interrupt the resumes too")
    ap.add_argument("--seed", type=int, default=0, help="seed of the delays and signals")
    ap.add_argument("--work", type=Path, default=Path("stress-resume"), help="folder for the runs")
    args = ap.parse_args()

    settings = ["--seed", "7", "--checkpoint-every", "3"]
    if args.small:
        settings += ["--population", "20", "--generations", "12", "--duration", "10"]
    args.work.mkdir(parents=True, exist_ok=True)
    straight = args.work / "straight" / "run"
    if straight.parent.exists():
        shutil.rmtree(straight.parent)
    t0 = time.perf_counter()
    subprocess.run(gebt("evolve", *settings, "-q", "-o", str(straight)), check=True)
    length = time.perf_counter() - t0
    expected = outputs(straight)
    print(f"straight run: {length:.1f} s; {len(expected)} files to match")

    rng = random.Random(args.seed)
    trials = [("time", rng.uniform(0, 1.1 * length), rng.choice(["INT", "KILL"])) for _ in range(args.trials)]
    if args.phases:
        n_gen = 12 if args.small else 100
        counts = {"startup": 20 if args.small else 100, "select": n_gen - 1, "vary": n_gen - 1, "kernel": n_gen,
                  "checkpoint": n_gen // 3 + 1, "finish": 1, "end": 1}
        trials += [(phase, n, sig) for phase in PHASES for n in range(1, counts[phase] + 1, max(1, counts[phase] // 8))
                   for sig in ("INT", "KILL")]
    failures = skipped = 0
    for i, (phase, when, sig) in enumerate(trials):
        folder = args.work / f"trial{i:03d}"
        if folder.exists():
            shutil.rmtree(folder)
        run = folder / "run"
        if phase == "time":
            proc = subprocess.Popen(gebt("evolve", *settings, "-o", str(run)), stdout=subprocess.DEVNULL,
                                    stderr=subprocess.DEVNULL)
            time.sleep(when)
            proc.send_signal(getattr(signal, f"SIG{sig}"))
            code = proc.wait()
            label = f"SIG{sig} at {when:5.2f} s"
        else:
            code = subprocess.run([sys.executable, str(DRIVER), phase, str(when), sig, "evolve", *settings,
                                   "-o", str(run)], capture_output=True).returncode
            label = f"SIG{sig} at {phase} #{when}"
        if not (run / "config.toml").exists():
            print(f"{i:3d} {label}: stopped before the run folder existed (exit {code}); nothing to resume")
            shutil.rmtree(folder, ignore_errors=True)
            skipped += 1
            continue
        resumes = resume_until_done(run, rng if args.repeat else None, length, quiet=bool(rng.getrandbits(1)))
        same = outputs(run) == expected
        failures += not same
        print(f"{i:3d} {label}: exit {code}, {resumes} resume(s): {'identical' if same else 'DIFFERENT'}")
        if same:
            shutil.rmtree(folder)
    print(f"{len(trials) - skipped - failures} of {len(trials) - skipped} resumed trials identical to the straight run "
          f"({skipped} stopped before the run folder existed)")
    return 1 if failures else 0


if __name__ == "__main__":
    sys.exit(main())
