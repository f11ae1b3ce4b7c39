"""Run the `gebt` command with a signal sent to itself at a chosen moment of an evolution.

    python tests/fault_driver.py PHASE N SIGNAL [gebt arguments...]

PHASE names the moment, N (1-based) which occurrence of it, SIGNAL is INT, KILL or PGINT: SIGINT to the
whole process group, as a terminal's Ctrl-C (the driver must lead its group: start it in a session of its
own). Each phase wraps one function the run calls and signals from inside it, so the moment is exact and
needs no timing:

  startup     encoding the initial population (`Mapper.encode`)
  select      tournament selection (`gebt.evolution.operators.sel_tournament`; `sel_tournament_dcd` with several
              objectives)
  vary        variation (`gebt.evolution.algorithms.var_and`)
  kernel      a generation's kernel call (`gebt.sim.kernel.run_batch`): the signal comes from a thread the
              moment the kernel starts, so it lands while native code runs
  checkpoint  writing checkpoint.json: after its temporary file is written, before the rename
  finish      writing the final outputs (`best.bt`)
  end         after the final outputs, before the last checkpoint

and, with --workers (a local Dask cluster):

  spawn       a worker process just started (`multiprocessing`'s `Process.start`, in Dask's thread)
  gather      waiting for the workers' results (`distributed.Client.gather`): evolve's and compare's
              episodes, a study's held-out comparison; the signal comes from a thread as the wait begins
  wait        a study waiting for its runs on the workers (`distributed.wait`), from a thread likewise
  close       closing the cluster (`distributed.LocalCluster.close`)

Used by tests/test_interrupts.py and scripts/stress_resume.py. A phase that never reaches occurrence N lets
the run finish normally (exit 0), which those callers treat as "not interrupted".
"""

from __future__ import annotations

import os
import signal
import sys
import threading


def _signal(name: str) -> None:
    if name == "PGINT":
        os.killpg(os.getpgid(0), signal.SIGINT)
    else:
        os.kill(os.getpid(), getattr(signal, f"SIG{name}"))


def _wrap(owner, attr: str, n: int, sig: str, *, when=lambda *a, **k: True, after: bool = False,
          thread: bool = False) -> None:
    real = getattr(owner, attr)
    count = [0]

    def wrapper(*args, **kwargs):
        hit = False
        if when(*args, **kwargs):
            count[0] += 1
            hit = count[0] == n
        if hit and not after:
            if thread:
                threading.Thread(target=_signal, args=(sig,)).start()
            else:
                _signal(sig)
        result = real(*args, **kwargs)
        if hit and after:
            _signal(sig)
        return result

    setattr(owner, attr, wrapper)


def install(phase: str, n: int, sig: str) -> None:
    import gebt.evolution
    import gebt.mapping
    import gebt.sim.kernel
    import gebt.trees

    if phase == "startup":
        _wrap(gebt.mapping.Mapper, "encode", n, sig)
    elif phase == "select":
        _wrap(gebt.evolution.operators, "sel_tournament", n, sig)  # the toolbox's `select`
        _wrap(gebt.evolution.algorithms, "sel_tournament_dcd", n, sig)  # several objectives mate by this instead
    elif phase == "vary":
        _wrap(gebt.evolution.algorithms, "var_and", n, sig)
    elif phase == "kernel":
        _wrap(gebt.sim.kernel, "run_batch", n, sig, thread=True)
    elif phase == "checkpoint":
        _wrap(os, "replace", n, sig, when=lambda src, dst, *a, **k: str(dst).endswith("checkpoint.json"))
    elif phase == "finish":
        _wrap(gebt.trees, "save_tree", n, sig, when=lambda tree, path, *a, **k: str(path).endswith("best.bt"))
    elif phase == "end":
        _wrap(gebt.evolution.runs, "_finish", n, sig, after=True)
    elif phase == "spawn":
        import multiprocessing.process

        _wrap(multiprocessing.process.BaseProcess, "start", n, sig, after=True)
    elif phase in ("gather", "wait", "close"):
        import distributed

        owner, attr = {"gather": (distributed.Client, "gather"), "wait": (distributed, "wait"),
                       "close": (distributed.LocalCluster, "close")}[phase]
        _wrap(owner, attr, n, sig, thread=phase != "close")
    else:
        raise SystemExit(f"unknown phase {phase!r}")


if __name__ == "__main__":
    # the driver stands for a command typed at a terminal: a test suite started in the background of a
    # non-interactive shell (`pytest &`) hands its children SIGINT ignored, and Python then keeps it ignored
    signal.signal(signal.SIGINT, signal.default_int_handler)
    phase, n, sig, *args = sys.argv[1:]
    if sig == "PGINT" and os.getpgid(0) != os.getpid():
        raise SystemExit("PGINT signals the whole process group: start the driver in a session of its own")
    install(phase, int(n), sig)
    from gebt.cli import main

    sys.argv = ["gebt", *args]
    main()
