"""Episodes flown in chunks on a Dask LocalCluster: the same results as in-process, whatever the worker count
or chunking; a SIGKILLed worker's chunk is flown again; bad cluster options are one-line errors."""

import os
import signal
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

distributed = pytest.importorskip("distributed")
import cloudpickle  # noqa: E402  (dask's serializer; comes with it)

import gebt  # noqa: E402
from gebt.bench import baseline_mutants  # noqa: E402
from gebt.sim.distributed import DaskBatch, cluster, fly_chunk  # noqa: E402
from gebt.errors import GebtError  # noqa: E402
from gebt.sim.simulation import METRICS, simulate  # noqa: E402

# the fault-injecting chunk functions below are defined here, not in gebt: ship them to workers by value
cloudpickle.register_pickle_by_value(sys.modules[__name__])


@pytest.fixture(scope="module")
def two_workers():
    with cluster(workers=2) as client:
        yield client


def same_batch(a, b):
    return all(np.array_equal(getattr(a, m), getattr(b, m), equal_nan=True) for m in METRICS) \
        and np.array_equal(a.final_pose, b.final_pose)


def test_chunked_batches_equal_in_process_for_any_chunking(two_workers):
    trees = baseline_mutants(9) + ["sgba"]
    kw = dict(duration=15.0, noise_seed=5)
    ref = simulate(trees, range(4), **kw)
    for chunks in (1, 3, 7):  # 2, 6 and 14 chunks of 36 trees' episodes, unequal sizes, any placement
        batch = DaskBatch(two_workers, chunks_per_worker=chunks)
        assert same_batch(simulate(trees, range(4), run_batch=batch, **kw), ref)
        assert batch.chunk_counts == [2 * chunks, min(4, 2 * chunks)]  # trees, then sgba's 4 episodes
    with cluster(workers=1) as one:
        assert same_batch(simulate(trees, range(4), run_batch=DaskBatch(one), **kw), ref)


def test_a_perturbed_batch_on_workers_equals_in_process(two_workers):
    trees = baseline_mutants(3) + ["sgba"]
    kw = dict(duration=10.0, perturb="crazyflie")
    ref = simulate(trees, range(3), **kw)
    assert not same_batch(ref, simulate(trees, range(3), duration=10.0))  # the perturbation reached the kernel
    assert same_batch(simulate(trees, range(3), run_batch=DaskBatch(two_workers), **kw), ref)


def test_evolution_on_workers_equals_in_process(two_workers, tmp_path):
    opts = dict(population=12, generations=5, duration=8.0, seed=4, checkpoint_every=2, select_final="validate",
                validation_maps=3)
    here = gebt.evolve(out=tmp_path / "here", **opts)
    there = gebt.evolve(out=tmp_path / "there", run_batch=DaskBatch(two_workers, chunks_per_worker=2), **opts)
    assert here.logbook == there.logbook and here.selection == there.selection
    assert (tmp_path / "here" / "best.bt").read_text() == (tmp_path / "there" / "best.bt").read_text()


def test_a_task_defined_outside_gebt_flies_on_workers_that_never_registered_it(two_workers):
    import test_third_task as goal
    from gebt import tasks
    from gebt.trees import parse_tree

    cloudpickle.register_pickle_by_value(goal)  # as a script's or a notebook's task would be: by value
    tasks.register_task(goal.GOAL_TASK)
    try:
        trees = [parse_tree(goal.HOMER, goal.GOAL_SENSORS), "sgba"]
        ref = simulate(trees, range(3), task="goal", duration=10.0)
        there = simulate(trees, range(3), task="goal", duration=10.0, run_batch=DaskBatch(two_workers))
        assert same_batch(there, ref) and np.array_equal(there.closest, ref.closest)
        assert (ref.closest[0] < ref.closest[1]).all()  # the goal task's own hooks flew, not another task's
    finally:
        tasks.unregister_task("goal")
        cloudpickle.unregister_pickle_by_value(goal)


def _first_attempt_dies(marker):
    """A chunk function whose first call anywhere kills its worker process (SIGKILL, no clean-up); the marker
    file, created atomically, holds the killed worker's pid."""

    def chunk(*args):
        try:
            fd = os.open(marker, os.O_CREAT | os.O_EXCL | os.O_WRONLY)
        except FileExistsError:
            return fly_chunk(*args)
        os.write(fd, str(os.getpid()).encode())
        os.close(fd)
        os.kill(os.getpid(), signal.SIGKILL)

    return chunk


def test_a_killed_worker_mid_evolution_changes_nothing(tmp_path):
    opts = dict(population=10, generations=4, duration=8.0, seed=2)
    expected = gebt.evolve(**opts)
    marker = tmp_path / "killed"
    with cluster(workers=2) as client:
        batch = DaskBatch(client, function=_first_attempt_dies(str(marker)))
        run = gebt.evolve(run_batch=batch, **opts)
    pid = int(marker.read_text())
    with pytest.raises(ProcessLookupError):  # the worker that took the first chunk really died
        os.kill(pid, 0)
    assert run.logbook == expected.logbook


def test_compare_on_workers_equals_in_process(two_workers):
    a = gebt.compare(["baseline", "sgba"], maps=6, duration=10.0, n_resamples=200)
    b = gebt.compare(["baseline", "sgba"], maps=6, duration=10.0, n_resamples=200, run_batch=DaskBatch(two_workers))
    assert a.to_csv() == b.to_csv() and a.summary == b.summary


def test_cluster_options_are_checked():
    with pytest.raises(GebtError, match="exclude each other"):
        with cluster(scheduler="tcp://127.0.0.1:1", workers=2):
            pass
    with pytest.raises(GebtError, match="at least 1"):
        with cluster(workers=0):
            pass
    with cluster() as client:
        assert client is None


def _gebt(*args, cwd, env=None):
    return subprocess.run([sys.executable, "-m", "gebt.cli", *args], cwd=cwd, capture_output=True, text=True,
                          timeout=120, env=env)


def test_an_unreachable_scheduler_is_a_one_line_error(tmp_path):
    # nothing listens on port 1: the connect timeout (5 s) ends it; the subprocess timeout only guards a hang
    r = _gebt("evolve", "--population", "4", "--generations", "2", "--duration", "1", "-o", "run", "-q",
              "--scheduler", "tcp://127.0.0.1:1", cwd=tmp_path)
    assert r.returncode == 2, r.stderr
    assert r.stderr.startswith("error: cannot reach the Dask scheduler at 'tcp://127.0.0.1:1'")
    assert len(r.stderr.strip().splitlines()) == 1 and "Traceback" not in r.stderr


def test_without_dask_gebt_runs_and_workers_say_how_to_install(tmp_path):
    # a Python where dask cannot be imported: gebt itself must not need it
    blocker = tmp_path / "site"
    blocker.mkdir()
    (blocker / "sitecustomize.py").write_text("import sys\nsys.modules['distributed'] = None\n"
                                              "sys.modules['dask'] = None\n")
    env = {**os.environ, "PYTHONPATH": os.pathsep.join([str(blocker), os.environ.get("PYTHONPATH", "")])}
    ok = _gebt("evolve", "--population", "4", "--generations", "2", "--duration", "1", "-o", "run", "-q",
               cwd=tmp_path, env=env)
    assert ok.returncode == 0, ok.stderr
    assert (tmp_path / "run" / "best.bt").is_file()
    r = _gebt("compare", "baseline", "--maps", "2", "--duration", "1", "--workers", "2", cwd=tmp_path, env=env)
    assert r.returncode == 2
    assert r.stderr.strip() == ('error: --workers and --scheduler need Dask: pip install "gebt[dask]" '
                                '(or: pip install "dask[distributed]")')
    assert not Path(tmp_path / "comparison").exists()


def test_the_distributed_benchmark_measures_both_clusters():
    from gebt.bench import distributed_figures, format_distributed

    f = distributed_figures(2, n_trees=3, n_maps=2, duration=2.0, evolution=False)
    assert f["same_results"] and f["batch_1_workers_s"] > 0 and f["batch_2_workers_s"] > 0
    text = format_distributed(f)
    assert "scaling efficiency" in text and "results identical" in text


def test_a_peer_that_accepts_and_never_speaks_dask_is_an_error_not_a_hang(monkeypatch):
    """A web server (or anything) on the port: Dask's handshake waits for ever; gebt gives up in time."""
    import socket
    import threading

    import gebt.sim.distributed as D

    monkeypatch.setattr(D, "CONNECT_TIMEOUT", 1)
    server = socket.socket()
    server.bind(("127.0.0.1", 0))
    server.listen(4)
    accepted = []
    threading.Thread(target=lambda: accepted.append(server.accept()), daemon=True).start()
    try:
        with pytest.raises(GebtError, match=r"cannot reach the Dask scheduler at 'tcp://127\.0\.0\.1:\d+'"):
            with D.cluster(scheduler=f"tcp://127.0.0.1:{server.getsockname()[1]}"):
                pass
    finally:
        server.close()
    assert accepted  # it was reached, and silent


def test_a_workers_dask_error_log_does_not_reach_the_commands_stderr(tmp_path):
    """Dask's worker processes log at ERROR, with a traceback, when a heartbeat meets the cluster's shutdown
    (seen under load after Ctrl-C): gebt's LocalCluster silences their logs below CRITICAL."""
    script = tmp_path / "shout.py"
    script.write_text("import logging\nfrom gebt.sim.distributed import cluster\n\n\ndef shout():\n"
                      "    logging.getLogger('distributed.worker').error('a worker ERROR log')\n    return 1\n\n\n"
                      "if __name__ == '__main__':\n    with cluster(workers=1) as client:\n"
                      "        print(sum(client.run(shout).values()))\n")
    r = subprocess.run([sys.executable, str(script)], capture_output=True, text=True, timeout=300)
    assert r.returncode == 0 and r.stdout.strip() == "1", r.stderr
    assert "a worker ERROR log" not in r.stderr, r.stderr
