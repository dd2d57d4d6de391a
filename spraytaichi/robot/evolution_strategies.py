"""Evolutionary placement methods (thesis Sec. 5.5-5.7): CMA-ES, CMA-ES restarted from distinct design
points by successive halving, a (mu + lambda)-ES, and multi-objective CMA-ES.

- CMA-ES (cma), with per-coordinate initial deviations (50 mm and a tilt step);
- a (mu + lambda)-ES with intermediate recombination and self-adapted step sizes (written here);
- multi-objective CMA-ES (comocma's Sofomore over CMA-ES kernels), returning its Pareto set.
All take a batch objective (see `method_result`) and return a MethodResult.
"""

from __future__ import annotations

import math
from collections.abc import Callable

import numpy as np

from .designs import latin_hypercube_placements
from .method_result import BatchObjective, EvaluationTracker, MethodResult
from .pareto import pareto_mask


def cma_es(f: BatchObjective, x0: np.ndarray, stds: np.ndarray, *, max_evaluations: int = 2000, popsize: int | None = None,
           seed: int = 0, tolfun: float = 1e-6, remarks: str = "") -> MethodResult:
    """CMA-ES (cma) from x0 (5,) with initial per-coordinate deviations stds (5,); populations are
    evaluated as one batch."""
    import cma

    options = {"CMA_stds": list(np.asarray(stds, float)), "seed": seed + 1, "maxfevals": max_evaluations,
               "verbose": -9, "tolfun": tolfun, "tolflatfitness": 10}
    if popsize:
        options["popsize"] = popsize
    es = cma.CMAEvolutionStrategy(list(np.asarray(x0, float)), 1.0, options)
    track = EvaluationTracker(f, max_evaluations)
    while not es.stop() and track.remaining() > 0:
        X = np.array(es.ask())
        es.tell(list(X), list(track(X)))
    return track.result("CMA-ES", remarks or f"popsize {es.popsize}, from the best start point")


def distinct_starts(X: np.ndarray, fitness: np.ndarray, feasible: np.ndarray, k: int, scale: np.ndarray,
                    separation: float) -> np.ndarray:
    """Up to k start points (j, 5): the feasible rows of X (N, 5) in order of fitness, each kept only when it
    lies at least `separation` from every point kept before, distances measured in units of scale (5,)
    (so starts fall in different parts of the placement space rather than in one basin)."""
    order = [i for i in np.argsort(np.where(feasible, fitness, np.inf), kind="stable") if feasible[i]]
    kept = []
    for i in order:
        if all(np.linalg.norm((X[i] - X[j]) / scale) >= separation for j in kept):
            kept.append(i)
            if len(kept) == k:
                break
    return X[kept]


def cma_es_restarts(f: BatchObjective, lower: np.ndarray, upper: np.ndarray, stds: np.ndarray, *, design_samples: int = 4000,
                    starts: int = 10, separation: float = 30.0, first_round: int = 160, max_evaluations: int = 9000,
                    popsize: int | None = None, max_tilt: float = math.pi / 2, seed: int = 0, tolfun: float = 1e-6,
                    project: Callable | None = None) -> MethodResult:
    """CMA-ES (cma) from several distinct good points of a cheap initial design, by successive halving.

    The design is `design_samples` placements of a five-dimensional Latin hypercube
    (`latin_hypercube_placements`: translation box [lower, upper] (3,) m, base axis on the allowed
    cap). Its best feasible points that lie at
    least `separation` steps apart (`distinct_starts`, in units of stds) each start a CMA-ES run with
    initial deviations stds (5,). Round 1 gives every run `first_round` evaluations; after each round
    the better half of the runs (by their best fitness) goes on with twice the evaluations per run,
    until one is left, which runs until cma stops it or max_evaluations is spent. A run cma stops early
    drops out. So the search spends little on starts in poor basins and converges the best one.
    project: the map f applies to a placement before evaluating it (e.g. onto the placement
    constraints), if any; starts are then the projected design points and distances are measured
    between those.
    Every evaluation, the design's included, is counted, and the time covers the design too (the
    design is cut to half of max_evaluations if larger)."""
    import cma

    rng = np.random.default_rng(seed)
    track = EvaluationTracker(f, max_evaluations)
    design_samples = max(1, min(design_samples, max_evaluations // 2))  # the design leaves half the budget
    track(latin_hypercube_placements(lower, upper, design_samples, max_tilt, rng))
    # distances and starts in terms of the placements actually evaluated (f may project onto constraints)
    design = track.X[0] if project is None else np.array([project(x) for x in track.X[0]])
    x_starts = distinct_starts(design, track.fitness[0], track.feasible[0], starts, np.asarray(stds, float), separation)
    if len(x_starts) == 0:
        return track.result("CMA-ES", f"{design_samples} LHS design points, none feasible: no start")
    runs = []
    for run, x0 in enumerate(x_starts):
        options = {"CMA_stds": list(np.asarray(stds, float)), "seed": seed + 1 + run, "verbose": -9,
                   "tolfun": tolfun, "tolflatfitness": 10}
        if popsize:
            options["popsize"] = popsize
        runs.append([cma.CMAEvolutionStrategy(list(x0), 1.0, options), math.inf])
    share, rounds = first_round, 0
    while runs and track.remaining() > 0:
        rounds += 1
        last = len(runs) == 1
        spent = [0] * len(runs)
        while True:
            # one generation of every run still inside its share, evaluated as one batch (so the
            # evaluator's workers get a full load rather than one small population at a time)
            active = [i for i, (es, _) in enumerate(runs) if not es.stop() and (last or spent[i] < share)]
            asked = [(i, np.array(runs[i][0].ask())) for i in active]
            asked = [(i, X) for i, X in asked if track.remaining() >= len(X)]
            if not asked:
                break
            values = track(np.concatenate([X for _, X in asked]))
            start = 0
            for i, X in asked:
                part = values[start:start + len(X)]
                start += len(X)
                runs[i][0].tell(list(X), list(part))
                runs[i][1] = min(runs[i][1], float(part.min()))
                spent[i] += len(X)
        if last:
            break
        runs = [entry for entry in runs if not entry[0].stop()]
        runs.sort(key=lambda entry: entry[1])
        runs = runs[: max(1, len(runs) // 2)]
        share *= 2
    return track.result("CMA-ES", f"{design_samples} LHS design points, {len(x_starts)} distinct starts, "
                                  f"successive halving ({rounds} rounds)")


def mu_plus_lambda_es(f: BatchObjective, population: np.ndarray, stds: np.ndarray, *, mu: int = 25, lam: int = 50,
                      generations: int = 50, rho: int = 2, seed: int = 0) -> MethodResult:
    """(mu + lambda)-ES: each child is the mean of rho random parents (intermediate recombination) plus a
    normal mutation stds * s * N(0, I), with s the parents' geometric-mean step factor times a log-normal
    self-adaptation exp(tau N(0, 1)), tau = 1 / sqrt(2 n). The best mu of parents and children survive.

    population (k, 5): start points (the best mu are kept; fewer are padded by mutating them)."""
    rng = np.random.default_rng(seed)
    stds = np.asarray(stds, float)
    n = len(stds)
    tau = 1.0 / math.sqrt(2.0 * n)
    track = EvaluationTracker(f)
    parents = np.atleast_2d(np.asarray(population, float))
    fitness = track(parents)
    order = np.argsort(fitness)[:mu]
    parents, fitness = parents[order], fitness[order]
    steps = np.ones(len(parents))
    for _ in range(generations):
        pick = rng.integers(0, len(parents), size=(lam, rho))
        child_steps = np.exp(np.log(steps[pick]).mean(axis=1) + tau * rng.standard_normal(lam))
        children = parents[pick].mean(axis=1) + child_steps[:, None] * stds * rng.standard_normal((lam, n))
        child_fitness = track(children)
        pool_x = np.concatenate([parents, children])
        pool_f = np.concatenate([fitness, child_fitness])
        pool_s = np.concatenate([steps, child_steps])
        keep = np.argsort(pool_f, kind="stable")[:mu]
        parents, fitness, steps = pool_x[keep], pool_f[keep], pool_s[keep]
    return track.result(f"({mu}+{lam})-ES", f"{generations} generations")


def mo_cma_es(f: BatchObjective, starts: np.ndarray, stds: np.ndarray, *, iterations: int = 50, seed: int = 0,
              reference_point: np.ndarray | None = None, label: str = "MO-CMA-ES") -> MethodResult:
    """Multi-objective CMA-ES (comocma.Sofomore, one CMA-ES kernel per start point (k, 5)) on the
    objectives of f; returns the Pareto set (the non-dominated feasible evaluations), and as best
    fitness the lowest fitness in it (the sub-objectives combined with the single-objective weights,
    as in Tables 5.1/5.2).

    For 3 and 4 objectives the kernels' uncrowded hypervolume improvement comes from moarchiving's
    archives (comocma's own dependency, same authors) instead of comocma's `NonDominatedList`, which
    computes every hypervolume in exact fractions: on the placement's 3 objectives that took two
    thirds of the run. Both give the same improvement for non-dominated points; for dominated ones
    both use the distance to the empirical front, computed differently."""
    import comocma
    from moarchiving import MOArchive3obj, MOArchive4obj

    track = EvaluationTracker(f)
    starts = np.atleast_2d(np.asarray(starts, float))
    stds = np.asarray(stds, float)
    track(starts)
    if reference_point is None:
        # infeasible points (objectives = their fitness, above problem.infeasible_floor >= 1e3) lie beyond
        # it and dominate nothing
        reference_point = np.full(track.objectives[-1].shape[1], 1e3)
    kernels = comocma.get_cmas([list(x) for x in starts], 1.0,
                               {"CMA_stds": list(stds), "verbose": -9, "seed": seed + 1})
    moes = comocma.Sofomore(kernels, reference_point=list(reference_point), opts={"verb_disp": 0})
    moes.NDA = {3: MOArchive3obj, 4: MOArchive4obj}.get(len(reference_point))  # None: comocma's default
    lookup = {}
    for _ in range(iterations):
        X = np.array(moes.ask("all"))
        n_before = track.n
        track(X)
        objectives = track.objectives[-1]
        for x, value in zip(X, track.fitness[-1]):
            lookup[x.tobytes()] = value
        moes.tell(list(X), [list(row) for row in objectives])
        if moes.stop() and track.n > n_before:
            break
    # the kernels' final means are not evaluated yet, so the Pareto set is taken from the evaluations
    all_F = np.concatenate(track.objectives)
    all_X = np.concatenate(track.X)
    keep = pareto_mask(all_F) & np.concatenate(track.feasible)
    pareto_X, pareto_F = all_X[keep], all_F[keep]
    result = track.result(label, f"{len(starts)} kernels, {iterations} iterations", pareto_X=pareto_X,
                          pareto_objectives=pareto_F)
    values = [lookup.get(np.asarray(x, float).tobytes(), math.inf) for x in pareto_X]
    if values and min(values) < math.inf:
        i = int(np.argmin(values))
        result.best_x, result.best_fitness = pareto_X[i].copy(), float(values[i])
    return result
