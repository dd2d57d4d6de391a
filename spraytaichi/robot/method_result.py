"""What every placement method shares: the batch objective it takes, the tracker that records its
evaluations, and the `MethodResult` it returns.

Every method takes a batch objective

    f(X) -> (fitness (k,), feasible (k,) bool, objectives (k, m))      X (k, 5)

(`evaluation_pool.PlacementEvaluator` is one; the tests use analytic functions), evaluates whole
batches at once wherever the method allows (so the evaluator can spread them over the cores), and
returns a `MethodResult`. Infeasible placements get a large finite fitness from the evaluator, so every
method simply treats them as bad points.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

BatchObjective = Callable[[np.ndarray], tuple]


@dataclass
class MethodResult:
    """Outcome of one placement method.

    best_x (5,) and best_fitness: the best feasible placement found (best_x is the best infeasible one,
    best_fitness its penalty, when nothing feasible was found); history (h, 2): (evaluations so far,
    best fitness so far) after each batch; X (N, 5), fitness (N,), feasible (N,), objectives (N, m):
    every evaluation in order; pareto_X / pareto_objectives: the Pareto set of a multi-objective run.
    """

    method: str
    time_s: float
    best_x: np.ndarray
    best_fitness: float
    n_evaluations: int
    n_feasible: int
    history: np.ndarray
    X: np.ndarray
    fitness: np.ndarray
    feasible: np.ndarray
    objectives: np.ndarray
    remarks: str = ""
    pareto_X: np.ndarray | None = None
    pareto_objectives: np.ndarray | None = None

    @property
    def found_feasible(self) -> bool:
        return self.n_feasible > 0

    def table_row(self) -> dict:
        """One row of the methods table."""
        return {"method": self.method, "time_s": round(self.time_s, 3), "fitness": self.best_fitness,
                "evaluations": self.n_evaluations, "feasible_samples": self.n_feasible, "remarks": self.remarks}


class EvaluationTracker:
    """Wraps a batch objective: records every evaluation, the best feasible point and the history.

    Calling it with placements X (k, 5) evaluates them and returns their fitness (k,); X, fitness,
    feasible and objectives hold one array per call ((k, 5), (k,), (k,) bool, (k, m)); `result` turns
    the record into a MethodResult."""

    def __init__(self, f: BatchObjective, budget: int | None = None):
        self.f = f
        self.budget = budget
        self.X, self.fitness, self.feasible, self.objectives = [], [], [], []
        self.history = []
        self.best_x, self.best_fitness, self.best_feasible = None, math.inf, False
        self.n = 0
        self.start = time.perf_counter()

    def remaining(self) -> int:
        """Evaluations left in the budget (inf without one)."""
        return math.inf if self.budget is None else self.budget - self.n

    def __call__(self, X: np.ndarray) -> np.ndarray:
        X = np.atleast_2d(np.asarray(X, float))
        fitness, feasible, objectives = self.f(X)
        fitness = np.asarray(fitness, float)
        feasible = np.asarray(feasible, bool)
        objectives = np.asarray(objectives, float).reshape(len(X), -1)
        self.X.append(X.copy())
        self.fitness.append(fitness)
        self.feasible.append(feasible)
        self.objectives.append(objectives)
        self.n += len(X)
        for x, value, ok in zip(X, fitness, feasible):
            # a feasible point always beats an infeasible one; otherwise the lower fitness wins
            if (ok and not self.best_feasible) or (ok == self.best_feasible and value < self.best_fitness):
                self.best_x, self.best_fitness, self.best_feasible = x.copy(), float(value), bool(ok)
        self.history.append((self.n, self.best_fitness))
        return fitness

    def result(self, method: str, remarks: str = "", **extra) -> MethodResult:
        """The MethodResult of everything evaluated so far; extra: further MethodResult fields."""
        X = np.concatenate(self.X) if self.X else np.zeros((0, 5))
        feasible = np.concatenate(self.feasible) if self.feasible else np.zeros(0, bool)
        return MethodResult(method=method, time_s=time.perf_counter() - self.start,
                            best_x=self.best_x if self.best_x is not None else np.full(X.shape[1] if X.size else 5, np.nan),
                            best_fitness=self.best_fitness, n_evaluations=self.n, n_feasible=int(feasible.sum()),
                            history=np.array(self.history, float).reshape(-1, 2), X=X,
                            fitness=np.concatenate(self.fitness) if self.fitness else np.zeros(0),
                            feasible=feasible,
                            objectives=np.concatenate(self.objectives) if self.objectives else np.zeros((0, 0)),
                            remarks=remarks, **extra)
