"""Batches of placement evaluations, in this process or in parallel on a Dask cluster (`PlacementEvaluator`).

With one worker and no scheduler the evaluations run in this process. Otherwise they run on a
`dask.distributed` cluster (`compute.cluster.open_client`): a new LocalCluster of spawned worker
processes, or an existing cluster given by its scheduler address. The problem is sent to every worker
once (scattered with broadcast); each worker builds its `PlacementWorker` (robot, pybullet world,
Taichi runtime) from it on its first task and keeps it for the evaluator's lifetime. Several evaluators
in a row (a placement task's gun roll angles) can share one cluster (`EvaluationCluster`), so that it
starts once. The evaluation of one placement is `placement_evaluation.PlacementWorker`.
"""

from __future__ import annotations

import contextlib
import math
import threading
import uuid

import numpy as np

from ..compute.cluster import TaskProgress, cluster_line, default_workers, describe_client, gather_in_order, open_client
from .placement_evaluation import Evaluation, PlacementProblem, PlacementWorker

# a batch is cut into chunks of at most CHUNK_PLACEMENTS placements, and into at least CHUNKS_PER_WORKER chunks per
# worker (fewer only when the batch has fewer placements), each one cluster task, handed out as workers become
# free: small chunks leave a worker less time idle at the end of a batch while another finishes its last one
# (a chunk of 128 costs per placement what one of 512 does, and a task adds a few ms)
CHUNKS_PER_WORKER = 4
CHUNK_PLACEMENTS = 128

# in a worker process: token of an evaluator -> its PlacementWorker (built on the first task)
_worker_state: dict[str, PlacementWorker] = {}
# a worker with several threads runs one evaluation at a time (one robot, one pybullet world, one Taichi runtime)
_worker_lock = threading.Lock()


def evaluate_chunk(token: str, problem: PlacementProblem, X: np.ndarray) -> list[Evaluation]:
    """A cluster task: the evaluations of placements X (k, 5) by this worker process's PlacementWorker
    for the evaluator `token` (built from the scattered problem on first use)."""
    with _worker_lock:
        worker = _worker_state.get(token)
        if worker is None:
            worker = _worker_state[token] = PlacementWorker(problem)
        return worker.evaluate(X)


def release_worker(token: str) -> bool:
    """Run on every worker when an evaluator closes: close and drop its PlacementWorker, if built."""
    with _worker_lock:
        worker = _worker_state.pop(token, None)
        if worker is not None:
            worker.close()
    return worker is not None


def built_workers() -> int:
    """Run on a worker: how many PlacementWorkers this worker process holds."""
    return len(_worker_state)


def chunk_count(n_placements: int, n_workers: int) -> int:
    """How many cluster tasks a batch of n_placements is cut into on n_workers workers."""
    return max(min(n_placements, CHUNKS_PER_WORKER * n_workers), math.ceil(n_placements / CHUNK_PLACEMENTS))


class EvaluationCluster:
    """A Dask client for placement evaluations that several `PlacementEvaluator`s can share, one after
    another: connected to the scheduler at `scheduler`, else a new LocalCluster of `workers` (default
    one per core) worker processes, started once and shut down by `close`. progress(text) hears the
    cluster's description and dashboard address once.

        with EvaluationCluster(workers=2, progress=print) as cluster:
            for problem in problems:
                with PlacementEvaluator(problem, cluster=cluster) as evaluator:
                    ...
    """

    def __init__(self, scheduler: str | None = None, workers: int | None = None, progress=None):
        self.scheduler = scheduler
        self._context = open_client(scheduler, workers)
        self.client = self._context.__enter__()
        try:
            self.facts = describe_client(self.client)
        except BaseException:
            self.close()
            raise
        if progress is not None:
            progress(cluster_line(self.facts))

    def __enter__(self) -> EvaluationCluster:
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    def close(self) -> None:
        """Shut a local cluster down (an existing one stays up)."""
        if self._context is not None:
            context, self._context, self.client = self._context, None, None
            context.__exit__(None, None, None)


def evaluation_cluster(workers: int | None = None, scheduler: str | None = None, progress=None):
    """A context giving the `EvaluationCluster` that PlacementEvaluators with these `workers` and `scheduler`
    would each start, or None where they evaluate in this process (one worker, no scheduler)."""
    if scheduler or max(1, workers if workers is not None else default_workers()) > 1:
        return EvaluationCluster(scheduler, workers, progress)
    return contextlib.nullcontext(None)


class PlacementEvaluator:
    """Evaluates batches of placements, in parallel on a Dask cluster (one worker, no scheduler: in this
    process).

        with PlacementEvaluator(problem, workers=2) as evaluator:
            results = evaluator.evaluate(X)          # X (k, 5) -> list of Evaluation
            fitness, feasible = evaluator(X)         # the plain arrays optimisers need

    workers: size of the local cluster (default one per core); scheduler: address of an existing Dask
    scheduler to use instead (its workers should run one thread each, with SPRAYTAICHI_ARCH=cpu and
    SPRAYTAICHI_CPU_THREADS=1); cluster: an `EvaluationCluster` to use instead of starting one (it stays
    up when this evaluator closes; workers and scheduler are then ignored). progress(text) gets the
    cluster's description and dashboard address once (from the cluster this evaluator starts) and
    'done/total' task lines every 30 s. Counts every evaluation in `n_evaluations`; a batch is cut into
    `chunk_count` tasks. A failure inside a worker is raised as one RuntimeError naming it, and the
    evaluator keeps working.
    """

    def __init__(self, problem: PlacementProblem, workers: int | None = None, robot=None,
                 scheduler: str | None = None, progress=None, cluster: EvaluationCluster | None = None):
        self.problem = problem
        self.workers = max(1, workers if workers is not None else default_workers())
        self.scheduler = scheduler
        self.n_evaluations = 0
        self.cluster: dict | None = None  # describe_client's facts while on a cluster
        self._robot = robot
        self._local: PlacementWorker | None = None
        self._client = None
        self._own_cluster: EvaluationCluster | None = None
        self._problem_future = None
        self._token = uuid.uuid4().hex
        self._progress = TaskProgress(progress, label="placement evaluations on dask")
        if cluster is not None or scheduler or self.workers > 1:
            try:
                self._start_cluster(cluster, progress)
            except BaseException:
                self.close()
                raise

    def _start_cluster(self, cluster: EvaluationCluster | None, progress) -> None:
        if cluster is None:
            cluster = self._own_cluster = EvaluationCluster(self.scheduler, self.workers, progress)
        self.scheduler = cluster.scheduler
        self._client = cluster.client
        self.cluster = dict(cluster.facts)
        self._problem_future = self._client.scatter(self.problem, broadcast=True, hash=False)

    def __enter__(self) -> PlacementEvaluator:
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    def close(self) -> None:
        """Release the workers' state and the shared problem, shut the cluster down if this evaluator started
        it; close this process's worker."""
        if self._client is not None:
            try:
                self._client.run(release_worker, self._token)
                if self._problem_future is not None:
                    self._problem_future.release()
            except Exception:  # noqa: BLE001 - a cluster that is already gone has nothing to release
                pass
            self._client = self._problem_future = None
        if self._own_cluster is not None:
            cluster, self._own_cluster = self._own_cluster, None
            cluster.close()
        if self._local is not None:
            self._local.close()

    @property
    def tasks(self) -> int:
        """Cluster tasks finished so far (0 in this process)."""
        return self._progress.done

    def evaluate(self, X: np.ndarray) -> list[Evaluation]:
        """Evaluations of placements X (k, 5), in order."""
        X = np.atleast_2d(np.asarray(X, float))
        self.n_evaluations += len(X)
        if self._client is None or len(X) == 1:
            return self.local_worker().evaluate(X)
        n_workers = max(1, self.cluster["workers"])
        chunks = np.array_split(X, chunk_count(len(X), n_workers))
        futures = [self._client.submit(evaluate_chunk, self._token, self._problem_future, chunk, pure=False)
                   for chunk in chunks]
        try:
            answers = gather_in_order(futures, self._progress)
        except Exception as error:  # a failure inside a worker: one error naming it
            raise RuntimeError(f"a placement worker process failed: {type(error).__name__}: {error}") from error
        return [evaluation for part in answers for evaluation in part]

    def __call__(self, X: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """The batch objective the methods take: (fitness (k,), feasible (k,) bool, objectives (k, 3)) of
        placements X (k, 5); objectives are the weighted terms lambda_l F_l, lambda_alpha F_alpha,
        lambda_c F_c of Eq. 5.34 (the placement's infeasible fitness each for an infeasible placement)."""
        results = self.evaluate(X)
        w = self.problem.weights
        objectives = np.array([[w.joint_limits * r.sub.joint_limits, w.acceleration * r.sub.acceleration,
                                w.condition * r.sub.condition] if r.feasible else [r.fitness] * 3 for r in results])
        return (np.array([r.fitness for r in results]), np.array([r.feasible for r in results]),
                objectives.reshape(len(results), 3))

    def local_worker(self) -> PlacementWorker:
        """The worker of this process (robot and world built on first use)."""
        if self._local is None:
            self._local = PlacementWorker(self.problem, self._robot)
        return self._local

    def evaluate_with_path(self, x: np.ndarray, all_poses: bool = True) -> Evaluation:
        """One placement evaluated in this process, keeping its joint path q; by default with the
        collision check at every tool pose (the exact confirmation of a final placement)."""
        return self.local_worker().evaluate(np.atleast_2d(x), keep_path=True, all_poses=all_poses)[0]

    def workers_built(self) -> dict[str, int]:
        """Worker address -> how many PlacementWorkers it holds (empty in this process)."""
        return {} if self._client is None else self._client.run(built_workers)

    def problem_copies(self) -> int:
        """How many workers hold the scattered problem (0 in this process)."""
        if self._client is None:
            return 0
        return len(self._client.who_has(self._problem_future).get(self._problem_future.key, ()))

    def describe(self) -> dict:
        """For the report: where the evaluations ran and how many cluster tasks they took."""
        if self.cluster is None:
            return {"backend": "in-process", "workers": 1}
        return {"backend": "dask", **self.cluster, "tasks": self.tasks}
