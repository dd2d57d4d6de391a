"""Batches of placement evaluations, in parallel over worker processes (`PlacementEvaluator`).

Each worker is a fresh interpreter (`evaluation_worker`) holding its own robot, pybullet world and
single-threaded Taichi runtime; with one worker the evaluations run in this process. The evaluation of
one placement is `placement_evaluation.PlacementWorker`.
"""

from __future__ import annotations

import os
import pickle
import queue
import subprocess
import sys
from concurrent.futures import ThreadPoolExecutor

import numpy as np

from .placement_evaluation import Evaluation, PlacementProblem, PlacementWorker


class _WorkerProcess:
    """One `evaluation_worker` process: a fresh interpreter holding its own robot and Taichi runtime."""

    def __init__(self, problem: PlacementProblem):
        package_root = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
        env = dict(os.environ, SPRAYTAICHI_ARCH="cpu", SPRAYTAICHI_CPU_THREADS="1", OMP_NUM_THREADS="1",
                   OPENBLAS_NUM_THREADS="1")
        env["PYTHONPATH"] = os.pathsep.join(filter(None, [package_root, os.environ.get("PYTHONPATH")]))
        self.process = subprocess.Popen([sys.executable, "-m", "spraytaichi.robot.evaluation_worker"],
                                        stdin=subprocess.PIPE, stdout=subprocess.PIPE, env=env)
        self._send(problem)

    def _send(self, message) -> None:
        try:
            pickle.dump(message, self.process.stdin, protocol=pickle.HIGHEST_PROTOCOL)
            self.process.stdin.flush()
        except BrokenPipeError:
            self._died()

    def _died(self):
        code = self.process.wait()
        raise RuntimeError(f"a placement worker process ended unexpectedly (exit code {code}); its error output is above")

    def evaluate(self, X: np.ndarray) -> list[Evaluation]:
        self._send(X)
        try:
            status, answer = pickle.load(self.process.stdout)
        except EOFError:
            self._died()
        if status != "ok":
            raise RuntimeError(f"a placement worker process failed:\n{answer}")
        return answer

    def close(self) -> None:
        if self.process.poll() is None:
            try:
                self._send(None)
                self.process.stdin.close()
                self.process.wait(timeout=30)
            except (RuntimeError, OSError, subprocess.TimeoutExpired):
                self.process.kill()
                self.process.wait()
        for stream in (self.process.stdin, self.process.stdout):
            if not stream.closed:
                stream.close()


class PlacementEvaluator:
    """Evaluates batches of placements, in parallel over `workers` processes (1: in this process).

        with PlacementEvaluator(problem, workers=2) as evaluator:
            results = evaluator.evaluate(X)          # X (k, 5) -> list of Evaluation
            fitness, feasible = evaluator(X)         # the plain arrays optimisers need

    Counts every evaluation in `n_evaluations`. The worker processes are fresh interpreters
    (`evaluation_worker`, started in about a second), each with its own robot, pybullet world and
    single-threaded Taichi runtime; a batch is cut into 4 chunks per worker, handed out as workers
    become free.
    """

    def __init__(self, problem: PlacementProblem, workers: int | None = None, robot=None):
        self.problem = problem
        self.workers = max(1, workers if workers is not None else (os.cpu_count() or 1))
        self.n_evaluations = 0
        self._robot = robot
        self._local: PlacementWorker | None = None
        self._processes: list[_WorkerProcess] = []
        if self.workers > 1:
            try:
                for _ in range(self.workers):
                    self._processes.append(_WorkerProcess(problem))
            except BaseException:
                self.close()
                raise

    def __enter__(self) -> PlacementEvaluator:
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    def close(self) -> None:
        for process in self._processes:
            process.close()
        self._processes = []
        if self._local is not None:
            self._local.close()

    def evaluate(self, X: np.ndarray) -> list[Evaluation]:
        """Evaluations of placements X (k, 5), in order."""
        X = np.atleast_2d(np.asarray(X, float))
        self.n_evaluations += len(X)
        if not self._processes or len(X) == 1:
            return self.local_worker().evaluate(X)
        chunks = np.array_split(X, min(len(X), 4 * len(self._processes)))
        answers: list = [None] * len(chunks)
        pending = queue.SimpleQueue()
        for index in range(len(chunks)):
            pending.put(index)

        def serve(process: _WorkerProcess) -> None:
            while True:
                try:
                    index = pending.get_nowait()
                except queue.Empty:
                    return
                answers[index] = process.evaluate(chunks[index])

        with ThreadPoolExecutor(len(self._processes)) as threads:
            try:
                for done in [threads.submit(serve, process) for process in self._processes]:
                    done.result()  # re-raises a worker's failure here
            except BaseException as error:  # a failure or Ctrl-C: hand out no more chunks
                while not pending.empty():
                    pending.get_nowait()
                if isinstance(error, KeyboardInterrupt):  # and stop at once, not after the running chunks
                    for process in self._processes:
                        process.process.kill()
                raise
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
