"""Dask clusters for the work that fans out over processes: placement evaluations, scene sweeps.

`open_client(scheduler, workers)` gives a `dask.distributed.Client`: connected to an existing
scheduler when an address is given, else to a new `LocalCluster` of `workers` worker processes with
one thread each. Every local worker is a fresh interpreter (multiprocessing method `spawn`), never a
forked child: a Taichi runtime inherited through fork hangs, so each worker starts its own, on the
CPU with one thread (WORKER_ENV). A script that evaluates in parallel must therefore guard its
top level with `if __name__ == "__main__":` (spawn imports the main module in every worker).

`gather_in_order(futures, progress)` waits for a list of futures and returns their results in order;
a `TaskProgress` counts the tasks and prints 'done/total' lines, `cluster_line` names the cluster and
its dashboard address.

This module is the one home of dask in the package (tests/test_layers.py).
"""

from __future__ import annotations

import contextlib
import importlib.util
import logging
import os
import time
from collections.abc import Callable, Iterator

from ..errors import DeviceError

# the environment of every local worker process: Taichi on the CPU with one thread, BLAS single-threaded
WORKER_ENV = {"SPRAYTAICHI_ARCH": "cpu", "SPRAYTAICHI_CPU_THREADS": "1", "OMP_NUM_THREADS": "1",
              "OPENBLAS_NUM_THREADS": "1", "MKL_NUM_THREADS": "1"}
# dask's own loggers print INFO lines (scheduler and worker start, addresses) unless raised to WARNING
DASK_LOGGERS = ("distributed", "dask", "tornado", "bokeh")
CONNECT_TIMEOUT_S = 20
PROGRESS_EVERY_S = 30.0
# dask settings for the clusters started here (the scheduler and nannies in this process, the spawned workers);
# an existing cluster keeps its own. Measured on the placement evaluation (docs/dask.md):
LOCAL_CONFIG = {
    "distributed.worker.multiprocessing-method": "spawn",
    # one 300-placement chunk, thread CPU time: dask's default MALLOC_TRIM_THRESHOLD_=65536 for its workers makes
    # numpy's temporaries go back to the system and costs about 40 %, its 10 ms statistical profiler about 10 %
    # more; both off: as fast as a plain process
    "distributed.nanny.pre-spawn-environ.MALLOC_TRIM_THRESHOLD_": None,
    "distributed.worker.profile.enabled": False,
    # the periodic callbacks of the event loops (a loop-health tick every 20 ms in the scheduler, each nanny and
    # each worker, memory checks every 100 ms, system monitors every 500 ms) took about 8 % of a core per wall
    # second on two workers, and each wake-up of a worker's loop takes the GIL from its compute thread; ticks
    # every 1 s, memory checks every 1 s, the system monitor every 5 s: about 2 %
    "distributed.admin.tick.interval": "1s",
    "distributed.worker.memory.monitor-interval": "1s",
    "distributed.admin.system-monitor.interval": "5s",
    # the active memory manager drops the replicas a broadcast scatter makes (every 2 s, whenever no queued task
    # waits for them), so that every batch fetched the shared placement problem again on all but one worker
    "distributed.scheduler.active-memory-manager.start": False,
    # one task per worker thread at a time, the next handed to whichever worker frees first (the default 1.1
    # sends each one-thread worker a second task ahead, which can leave another idle at the end of a batch)
    "distributed.scheduler.worker-saturation": 1.0,
}


def default_workers() -> int:
    """The local cluster size when none is given: one worker per core."""
    return max(1, os.cpu_count() or 1)


@contextlib.contextmanager
def quiet_dask_logs() -> Iterator[None]:
    """Dask's loggers at WARNING in this process while the block runs (their levels restored after)."""
    loggers = [logging.getLogger(name) for name in DASK_LOGGERS]
    levels = [logger.level for logger in loggers]
    for logger in loggers:
        if logger.getEffectiveLevel() < logging.WARNING:
            logger.setLevel(logging.WARNING)
    try:
        yield
    finally:
        for logger, level in zip(loggers, levels):
            logger.setLevel(level)


@contextlib.contextmanager
def open_client(scheduler: str | None = None, workers: int | None = None) -> Iterator:
    """A dask.distributed Client: on the scheduler at `scheduler` (e.g. 'tcp://10.0.0.5:8786'), else on
    a new LocalCluster of `workers` (default: one per core) spawned worker processes, one thread each.
    The local cluster is shut down when the block ends; an existing cluster is left running.
    Raises DeviceError when the scheduler cannot be reached."""
    import dask
    from distributed import Client, LocalCluster

    with quiet_dask_logs(), dask.config.set(LOCAL_CONFIG):
        if scheduler:
            try:
                client = Client(scheduler, timeout=CONNECT_TIMEOUT_S)
            except (OSError, TimeoutError) as error:
                raise DeviceError(f"cannot connect to the Dask scheduler at {scheduler!r} "
                                  f"within {CONNECT_TIMEOUT_S} s: {error}") from None
            try:
                client.wait_for_workers(1, timeout=CONNECT_TIMEOUT_S)
            except (OSError, TimeoutError):
                client.close()
                raise DeviceError(f"the Dask scheduler at {scheduler!r} has no workers (waited "
                                  f"{CONNECT_TIMEOUT_S} s)") from None
            try:
                yield client
            finally:
                client.close()
            return
        n = workers if workers is not None else default_workers()
        # ':0' lets the system choose a free dashboard port (other clusters may run on this machine)
        cluster = LocalCluster(n_workers=n, threads_per_worker=1, processes=True, env=dict(WORKER_ENV),
                               dashboard_address=":0", silence_logs=logging.WARNING)
        try:
            client = Client(cluster)
            try:
                yield client
            finally:
                client.close()
        finally:
            # a worker slow to exit (Taichi and pybullet teardown on a loaded machine) is killed after a few
            # seconds with a WARNING: its work is done and its state released, so that line is noise
            nanny = logging.getLogger("distributed.nanny")
            level = nanny.level
            nanny.setLevel(logging.ERROR)
            try:
                cluster.close()
            finally:
                nanny.setLevel(level)


def describe_client(client) -> dict:
    """What a report says about the cluster: scheduler address, workers, threads, dashboard (None when
    the scheduler serves none, e.g. without the bokeh package)."""
    info = client.scheduler_info()
    workers = info.get("workers", {})
    local = getattr(client, "cluster", None) is not None
    dashboard = client.dashboard_link if "dashboard" in info.get("services", {}) else None
    if dashboard and local and importlib.util.find_spec("bokeh") is None:
        dashboard += " (its pages need the bokeh package, not installed here)"
    return {"scheduler": client.scheduler.address, "local_cluster": local, "workers": len(workers),
            "threads": sum(int(w.get("nthreads", 1)) for w in workers.values()), "dashboard": dashboard}


def cluster_line(facts: dict) -> str:
    """One progress line naming the cluster and its dashboard."""
    kind = "a local cluster" if facts["local_cluster"] else "the cluster"
    dashboard = facts["dashboard"] or "none"
    return (f"dask: {kind} at {facts['scheduler']} with {facts['workers']} worker(s), {facts['threads']} thread(s); "
            f"dashboard {dashboard}")


class TaskProgress:
    """Counts submitted and finished cluster tasks and says '<label>: done/total tasks done' through `say`
    at most every `every_s` seconds (and when everything submitted so far is done, if the last line is
    that old). total grows as more batches are submitted."""

    def __init__(self, say: Callable[[str], None] | None = None, label: str = "dask", every_s: float = PROGRESS_EVERY_S):
        self.say, self.label, self.every_s = say, label, every_s
        self.total = self.done = 0
        self.last = time.perf_counter()

    def submitted(self, n: int) -> None:
        self.total += n

    def finished(self) -> None:
        self.done += 1
        now = time.perf_counter()
        if self.say is not None and now - self.last >= self.every_s:
            self.say(f"{self.label}: {self.done}/{self.total} tasks done")
            self.last = now


def gather_in_order(futures: list, progress: TaskProgress | None = None) -> list:
    """The results of futures, in their order, counting each finished one in `progress`. The first
    failed task's exception is raised here (the other futures are cancelled)."""
    from distributed import as_completed

    results: list = [None] * len(futures)
    index = {future.key: i for i, future in enumerate(futures)}
    if progress is not None:
        progress.submitted(len(futures))
    try:
        for future in as_completed(futures):
            results[index[future.key]] = future.result()  # raises the task's exception here
            if progress is not None:
                progress.finished()
    except BaseException:
        for future in futures:
            future.cancel()
        raise
    return results
