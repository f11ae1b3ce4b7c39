"""Distributed evaluation on Dask.distributed: the connection to a cluster (`cluster`), and `DaskBatch`, which
flies a kernel batch as chunks of episodes spread over the cluster's workers.

    from gebt.sim.distributed import cluster, DaskBatch
    with cluster(workers=2) as client:                  # or cluster(scheduler="tcp://host:8786")
        run = gebt.evolve(seed=1, run_batch=DaskBatch(client))

A batch is a list of episodes (controller i, map j) over one map pack and one compiled program. `DaskBatch`
cuts the episode list into contiguous chunks, sends each chunk with the batch's arrays (compiled trees,
packed maps: small flat numpy arrays) to a worker, where `fly_chunk`, a plain function over arrays, runs the
same numba kernel, and concatenates the chunks' results in order. Every episode draws its sensor noise from
its own stream, seeded from its map and the noise seed only, so an episode's result does not depend on which
chunk it is in or which worker flies it: results are bit-identical to an in-process run for any worker count.
A chunk whose worker dies is re-run elsewhere by Dask (its scheduler's allowed-failures).

Dask is an optional dependency (`pip install "gebt[dask]"`): this module imports it only when a cluster is
asked for, and says how to install it when it is missing.
"""

from __future__ import annotations

import logging
import signal
import threading
from contextlib import ExitStack, contextmanager, nullcontext

import numpy as np

from ..errors import GebtError

SHUTDOWN_TIMEOUT = 5  # s: each step of the cluster's shutdown after Ctrl-C, at most
WORKER_GRACE = 0.5  # s: a worker's time to stop after Ctrl-C (Dask waits 80 % of it), then it is killed
CONNECT_TIMEOUT = 5  # s: an unreachable scheduler is an error after this long, not a hang
CHUNKS_PER_WORKER = 1  # chunks per worker thread and batch: one round trip per generation (measured: docs/scale.md)


def dask_distributed():
    """The `distributed` module, or a one-line GebtError saying how to install it."""
    try:
        import distributed
    except ImportError:
        raise GebtError("--workers and --scheduler need Dask: pip install \"gebt[dask]\" "
                        "(or: pip install \"dask[distributed]\")") from None
    return distributed


@contextmanager
def cluster(scheduler: str | None = None, workers: int | None = None):
    """A Dask Client: of the running cluster at `scheduler`, or of a LocalCluster of `workers` worker
    processes with one thread each (closed on exit); None (work stays in this process) when neither is given."""
    if scheduler is not None and workers is not None:
        raise GebtError("--scheduler and --workers exclude each other (--workers starts a cluster here)")
    if scheduler is None and workers is None:
        yield None
        return
    if workers is not None and (isinstance(workers, bool) or not isinstance(workers, (int, np.integer))
                                or workers < 1):
        raise GebtError(f"--workers must be a whole number of at least 1, not {workers!r}")
    d = dask_distributed()
    with _dask_muted_from_ctrl_c():
        if workers is not None:
            local = client = None
            interrupted = False
            try:
                with _workers_spawned_deaf_to_sigint():
                    # the worker processes' Dask logs silenced up to CRITICAL, not ERROR: a worker whose
                    # heartbeat meets the shutdown logs an ERROR with a traceback on the command's stderr
                    # (seen under load after a Ctrl-C; dask/distributed's "noisy shutdown"), while whatever
                    # goes wrong in a chunk reaches this process as that task's exception anyway
                    local = d.LocalCluster(n_workers=int(workers), threads_per_worker=1, processes=True,
                                           dashboard_address=":0", silence_logs=logging.CRITICAL)
                    client = d.Client(local)
                yield client
            except BaseException as e:
                interrupted = _from_ctrl_c(e)
                raise
            finally:
                _close(client, local, interrupted)
            return
        client, interrupted = _connect(d, scheduler), False
        try:
            yield client
        except BaseException as e:
            interrupted = _from_ctrl_c(e)
            raise
        finally:
            _close(client, None, interrupted)  # the cluster itself is not ours: it keeps running


def _from_ctrl_c(e: BaseException | None) -> bool:
    """Whether an exception came from Ctrl-C (numba's parallel kernels turn it into a chain of SystemErrors)."""
    while e is not None:
        if isinstance(e, KeyboardInterrupt):
            return True
        e = e.__cause__ or e.__context__
    return False


@contextmanager
def _dask_muted_from_ctrl_c():
    """From a Ctrl-C on, Dask's logs are muted until the cluster is closed: the KeyboardInterrupt breaks off
    waits whose clean-up Dask's own thread logs as errors, with tracebacks, before the shutdown begins."""
    previous = signal.getsignal(signal.SIGINT) if threading.current_thread() is threading.main_thread() else None
    if not callable(previous):  # ignored, or not Python's to call: nothing to add to
        yield
        return
    with ExitStack() as stack:
        muted = []

        def handler(signum, frame):
            if not muted:
                muted.append(stack.enter_context(_muted_dask_logs()))
            previous(signum, frame)

        signal.signal(signal.SIGINT, handler)
        try:
            yield
        finally:
            signal.signal(signal.SIGINT, previous)


@contextmanager
def _workers_spawned_deaf_to_sigint():
    """Worker processes started inside never see SIGINT, so that Ctrl-C, which a terminal sends to the whole
    process group, reaches only this process, which shuts the cluster down. A worker that took the signal
    itself would die mid-task with a KeyboardInterrupt traceback, and the scheduler would wait for its
    replacement while this process waits for the result (the hang of issue 24).

    A signal mask is inherited by threads and through fork and exec (the way multiprocessing's resource
    tracker protects itself), so SIGINT is blocked here in the main thread: the threads Dask starts meanwhile
    inherit the block, and so do the worker processes they spawn, for good (a worker the nanny restarts
    too). A Ctrl-C in these seconds is held and handed on once the cluster is up."""
    if threading.current_thread() is not threading.main_thread() or not hasattr(signal, "pthread_sigmask"):
        yield
        return
    from multiprocessing import resource_tracker

    resource_tracker.ensure_running()  # started later from a Dask thread, it would lift that thread's block
    with _sigint_held():  # a thread started before can still take the signal: its handler runs here
        mask = signal.pthread_sigmask(signal.SIG_BLOCK, {signal.SIGINT})
        try:
            yield
        finally:
            signal.pthread_sigmask(signal.SIG_SETMASK, mask)  # what came meanwhile lands in _sigint_held


@contextmanager
def _sigint_held(hand_on: bool = True):
    """Ctrl-C inside is held, and handed to the SIGINT handler from before once the block is done (or, not
    `hand_on`, dropped)."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    caught = []
    previous = signal.signal(signal.SIGINT, lambda *_: caught.append(True))
    try:
        yield
    finally:
        signal.signal(signal.SIGINT, signal.default_int_handler if previous is None else previous)
        if caught and hand_on:
            signal.raise_signal(signal.SIGINT)


def _close(client, local, interrupted: bool) -> None:
    """Close the client and the local cluster (if any), with Ctrl-C held: a Ctrl-C that broke off the
    shutdown would leave worker processes behind. After Ctrl-C, promptly and silently: the workers get
    WORKER_GRACE to stop before they are killed (a study's runs are mid-evolution: they resume from their
    checkpoints), and Dask's logs of the tasks and connections this drops (errors, with tracebacks) are
    muted, as is anything that goes wrong in a shutdown the interrupt has made, and another Ctrl-C."""
    bounded = {"timeout": SHUTDOWN_TIMEOUT} if interrupted else {}
    with _sigint_held(hand_on=not interrupted), _muted_dask_logs() if interrupted else nullcontext():
        try:
            if client is not None:
                client.close(**bounded)
            if local is not None:
                if interrupted:
                    local.sync(_stop_workers, local, callback_timeout=SHUTDOWN_TIMEOUT)
                local.close(**bounded)
        except Exception:
            if not interrupted:
                raise


async def _stop_workers(local) -> None:
    import asyncio

    await asyncio.gather(*(nanny.close(timeout=WORKER_GRACE) for nanny in list(local.workers.values())),
                         return_exceptions=True)


@contextmanager
def _muted_dask_logs():
    """Dask's logs (of the distributed, tornado and asyncio loggers, some with levels of their own: so all
    logging, for the moment), and asyncio's of the tasks an interrupt left unfinished ("Task exception was
    never retrieved", logged when such a task is collected: collected here, while muted)."""
    import gc

    before = logging.root.manager.disable
    logging.disable(logging.CRITICAL)
    try:
        yield
    finally:
        gc.collect()
        logging.disable(before)


def _connect(d, scheduler: str):
    """A Client of the scheduler at `scheduler`, or a one-line GebtError within CONNECT_TIMEOUT (+ 5 s).
    Dask's own timeout does not cover a peer that accepts the connection and never speaks Dask (a web
    server on the port hangs the handshake; some answers even crash it), so the connection is made in a
    daemon thread the caller waits for a bounded time."""
    result = {}

    def connect():
        try:
            result["client"] = d.Client(scheduler, timeout=CONNECT_TIMEOUT)
        except BaseException as e:  # anything a non-Dask peer makes the handshake raise is "not reachable"
            result["error"] = e

    thread = threading.Thread(target=connect, daemon=True, name="gebt-dask-connect")
    thread.start()
    thread.join(CONNECT_TIMEOUT + 5)
    if thread.is_alive():
        raise GebtError(f"cannot reach the Dask scheduler at {scheduler!r}: no Dask answer within "
                        f"{CONNECT_TIMEOUT + 5} s (is it a Dask scheduler's address?)")
    if "error" in result:
        e = result["error"]
        raise GebtError(f"cannot reach the Dask scheduler at {scheduler!r} within {CONNECT_TIMEOUT} s "
                        f"({type(e).__name__}: {str(e).splitlines()[0] if str(e) else ''})")
    return result["client"]


def worker_threads(client) -> int:
    """Worker threads of the cluster now (at least 1: a cluster that is still starting has none yet)."""
    return max(1, sum(client.nthreads().values()))


# One kernel call at a time per worker process: numba's default threading layer (workqueue) must not be
# entered from two threads at once, and a multi-threaded worker runs that many tasks concurrently.
_KERNEL_LOCK = threading.Lock()


def portable_task(task: int):
    """What a worker needs to fly the kernel's task `task`: its id when gebt registers the task itself (every
    worker has it), else the registered Task, pickled to the worker, which registers it (`fly_chunk`): a task
    defined in a script, a notebook or a test flies on a cluster too."""
    from ..tasks import task_of_kernel_id

    t = task_of_kernel_id(task)
    return task if type(t).__module__.startswith("gebt.") else t


def _registered(task) -> int:
    """The kernel id of `portable_task`'s value, its Task registered here first when it is not (the caller holds
    _KERNEL_LOCK: two chunks may bring the same task at once)."""
    from ..tasks import TASKS, Task, register_task

    if not isinstance(task, Task):
        return task
    if task.name not in TASKS:
        register_task(task)
    return task.kernel_id


def fly_chunk(task, kind, prog, params, pack, ep_ctrl, ep_map, settings):
    """The worker side: `kernel.run_batch` on one chunk of episodes (arrays in, arrays out), on as many numba
    threads as the worker has task threads. `task`: a kernel task id, or a Task (`portable_task`)."""
    import numba

    from . import kernel

    try:
        from distributed import get_worker

        threads = min(get_worker().state.nthreads, numba.config.NUMBA_NUM_THREADS)
    except (ImportError, ValueError, AttributeError):  # called outside a worker
        threads = numba.get_num_threads()
    with _KERNEL_LOCK:
        task = _registered(task)
        before = numba.get_num_threads()
        numba.set_num_threads(threads)
        try:
            return kernel.run_batch(task, kind, prog, params, pack, ep_ctrl, ep_map, settings)
        finally:
            numba.set_num_threads(before)


class DaskBatch:
    """A drop-in for `kernel.run_batch` (as `simulate(run_batch=...)`, `evolve(run_batch=...)` and
    `compare(run_batch=...)` take it) that flies the episodes in chunks on a Dask cluster.

    `chunks_per_worker` chunks per worker thread (more balance uneven episodes, each costs a task's
    overhead); `function` is what a worker runs on a chunk (default `fly_chunk`; tests put faults there)."""

    def __init__(self, client, chunks_per_worker: int = CHUNKS_PER_WORKER, function=fly_chunk):
        if isinstance(chunks_per_worker, bool) or not isinstance(chunks_per_worker, int) or chunks_per_worker < 1:
            raise GebtError(f"chunks per worker must be a whole number of at least 1, not {chunks_per_worker!r}")
        self.client, self.chunks_per_worker, self.function = client, chunks_per_worker, function
        self.chunk_counts = []  # chunks of every batch flown (for benchmarks and tests)

    def __call__(self, task, kind, prog, params, pack, ep_ctrl, ep_map, settings):
        n = len(ep_ctrl)
        n_chunks = max(1, min(n, worker_threads(self.client) * self.chunks_per_worker))
        bounds = np.linspace(0, n, n_chunks + 1).round().astype(np.int64)
        shared = (portable_task(task), kind, prog, params, pack)
        futures = [self.client.submit(self.function, *shared, ep_ctrl[a:b], ep_map[a:b], settings, pure=False)
                   for a, b in zip(bounds[:-1], bounds[1:])]
        parts = self.client.gather(futures)
        self.chunk_counts.append(n_chunks)
        return type(parts[0])(*(np.concatenate([p[i] for p in parts]) for i in range(len(parts[0]))))


@contextmanager
def dask_batch(scheduler: str | None = None, workers: int | None = None):
    """A `DaskBatch` on the cluster `cluster(scheduler, workers)` gives, or None (fly in this process)."""
    with cluster(scheduler, workers) as client:
        yield None if client is None else DaskBatch(client)
