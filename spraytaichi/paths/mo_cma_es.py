"""MO-CMA-ES: the (mu + mu) multi-objective CMA-ES of Igel, Hansen and Roth (2007), with the success rule
of Voss, Hansen and Igel (2010), vectorised over the population (minimisation).

Each individual is an elitist (1+1)-CMA-ES: a point x, a step size sigma, a smoothed success rate
p_succ, an evolution path p_c and a covariance matrix C. A generation:
1. every parent k makes one offspring x'_k = x_k + sigma_k A_k z (z ~ N(0, I), A_k A_k^T = C_k), and
   the offspring are evaluated in one batch call;
2. parents and offspring (2 mu) are ranked by non-dominated sorting, and the last front that fits only
   in part is cut by the second-level criterion: greedy removal of the least hypervolume contributor
   (s-MO-CMA-ES; exact in two objectives, a seeded Monte Carlo estimate in more), or of the most
   crowded point (c-MO-CMA-ES, crowding distance recomputed after each removal);
3. success of offspring k = it was selected (Voss et al. 2010); parent k and offspring k update
   p_succ and sigma with it, and the offspring adapts its C along its step (x'_k - x_k) / sigma_k.

Constants of Igel et al. (2007), Table 1, for one offspring per individual in dimension n: damping
d = 1 + n / 2, target success rate p_target = 1 / (5 + sqrt(1/2)), success-rate learning rate
c_p = p_target / (2 + p_target), path learning rate c_c = 2 / (n + 2), covariance learning rate
c_cov = 2 / (n^2 + 6), and threshold p_thresh = 0.44 above which the path is not fed (the step size
then grows anyway).

Public: `mo_cma_es`, `MOCMAResult`; the selection pieces `select`, `non_dominated_ranks`,
`dominance_matrix`, `no_worse_matrix`, `crowding_distance`, `hypervolume_2d`, `contributions_2d`,
`drop_least_contributors_2d`, `drop_least_contributors_sampled`, `drop_most_crowded`; `NonDominatedArchive`
(every non-dominated evaluation); `cholesky` (batched, with an eigenvalue floor for round-off).
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass

import numpy as np

from ..errors import PathError

SELECTIONS = ("hypervolume", "crowding")


def dominance_matrix(F: np.ndarray) -> np.ndarray:
    """(k, k) bool: [i, j] true when row i of F (k, m) dominates row j (no worse everywhere, better once)."""
    below = no_worse_matrix(F, F)
    return below & ~below.T


def no_worse_matrix(F: np.ndarray, G: np.ndarray) -> np.ndarray:
    """(k, l) bool for rows F (k, m) and G (l, m): [i, j] true when F_i <= G_j in every entry (one
    comparison per objective: faster than reducing a short last axis). F_i dominates G_j when this
    holds and G_j <= F_i does not."""
    below = np.ones((len(F), len(G)), dtype=bool)
    for j in range(F.shape[1]):
        below &= F[:, None, j] <= G[None, :, j]
    return below


def non_dominated_ranks(F: np.ndarray) -> np.ndarray:
    """(k,) int: the non-dominated sorting rank of each row of F (k, m): 0 for the first front, 1 for the
    front of what remains, ..."""
    F = np.asarray(F, dtype=np.float64)
    dominates = dominance_matrix(F)
    dominators = dominates.sum(axis=0)
    ranks = np.full(len(F), -1, dtype=np.int64)
    rank = 0
    while (ranks < 0).any():
        front = np.flatnonzero((dominators == 0) & (ranks < 0))
        ranks[front] = rank
        dominators -= dominates[front].sum(axis=0)
        rank += 1
    return ranks


def crowding_distance(F: np.ndarray) -> np.ndarray:
    """(k,) crowding distance of the rows of F (k, m) (Deb et al. 2002): per objective the gap between
    the two neighbours in sorted order over the objective's range, summed; the ends of each objective
    get inf."""
    F = np.asarray(F, dtype=np.float64)
    k = len(F)
    distance = np.zeros(k)
    if k <= 2:
        return np.full(k, np.inf)
    for column in F.T:
        order = np.argsort(column, kind="stable")
        span = column[order[-1]] - column[order[0]]
        distance[order[[0, -1]]] = np.inf
        if span > 0:
            distance[order[1:-1]] += (column[order[2:]] - column[order[:-2]]) / span
    return distance


def hypervolume_2d(F: np.ndarray, reference: np.ndarray) -> float:
    """Area dominated by the rows of F (k, 2) and bounded by the reference point (2,)."""
    F = np.asarray(F, dtype=np.float64)
    F = F[np.all(F < reference, axis=1)]
    if len(F) == 0:
        return 0.0
    F = F[np.lexsort((F[:, 1], F[:, 0]))]
    low = np.minimum.accumulate(F[:, 1])
    keep = np.concatenate([[True], low[1:] < low[:-1]])
    F = F[keep]
    widths = np.diff(np.append(F[:, 0], reference[0]))
    return float((widths * (reference[1] - F[:, 1])).sum())


def contributions_2d(F: np.ndarray, reference: np.ndarray) -> np.ndarray:
    """(k,) exact hypervolume contributions of mutually non-dominated rows of F (k, 2)."""
    order = np.lexsort((F[:, 1], F[:, 0]))
    x, y = F[order, 0], F[order, 1]
    right = np.append(x[1:], reference[0])
    up = np.concatenate([[reference[1]], y[:-1]])
    contribution = np.zeros(len(F))
    contribution[order] = np.maximum(right - x, 0.0) * np.maximum(up - y, 0.0)
    return contribution


def drop_least_contributors_2d(F: np.ndarray, reference: np.ndarray, drop: int) -> np.ndarray:
    """Indices (k - drop,) of F's rows (k, 2) kept after removing the least exact contributor drop times."""
    alive = np.arange(len(F))
    for _ in range(drop):
        contribution = contributions_2d(F[alive], reference)
        alive = np.delete(alive, int(np.argmin(contribution)))
    return alive


def drop_least_contributors_sampled(F: np.ndarray, reference: np.ndarray, drop: int, rng: np.random.Generator,
                                    samples: int) -> np.ndarray:
    """Indices kept after removing the least hypervolume contributor of F's rows (k, m) drop times, the
    contributions (the volume a row alone dominates, below the reference (m,)) estimated by Monte Carlo:
    `samples` points, half uniform in the box from the rows' minimum to the reference and half in the
    tighter box up to the rows' maximum (where the small contributions are), each weighted by the inverse
    of that mixture's density, so the estimate stays unbiased. Samples are drawn once; after a removal the
    counts are updated exactly. Ties (e.g. rows beyond the reference, which dominate no sample) go to the
    smaller crowding distance."""
    k, m = F.shape
    low = F.min(axis=0)
    if not np.all(low < reference):
        return drop_most_crowded(F, drop)
    high = np.minimum(F.max(axis=0), reference)
    wide, tight = samples - samples // 2, samples // 2
    points = np.vstack([low + (reference - low) * rng.random((wide, m)), low + (high - low) * rng.random((tight, m))])
    inside = np.all(points <= high, axis=1)
    density = wide / np.prod(reference - low) + inside * (tight / max(float(np.prod(high - low)), 1e-300))
    weight = 1.0 / density
    covered = no_worse_matrix(F, points)  # (k, s): row i dominates sample s
    used = covered.any(axis=0)
    covered, weight = covered[:, used], weight[used]
    count = covered.sum(axis=0)
    alone = covered[:, count == 1] @ weight[count == 1]
    crowding = crowding_distance(F)
    alive = np.ones(k, dtype=bool)
    for _ in range(drop):
        candidates = np.flatnonzero(alive)
        worst = candidates[np.lexsort((crowding[candidates], alone[candidates]))[0]]
        alive[worst] = False
        columns = np.flatnonzero(covered[worst])
        covered[worst, columns] = False
        count[columns] -= 1
        now_alone = columns[count[columns] == 1]
        if len(now_alone):
            alone += np.bincount(np.argmax(covered[:, now_alone], axis=0), weights=weight[now_alone], minlength=k)
    return np.flatnonzero(alive)


def drop_most_crowded(F: np.ndarray, drop: int) -> np.ndarray:
    """Indices kept after removing the row of smallest crowding distance drop times (recomputed each time)."""
    alive = np.arange(len(F))
    for _ in range(drop):
        alive = np.delete(alive, int(np.argmin(crowding_distance(F[alive]))))
    return alive


def select(F: np.ndarray, mu: int, *, selection: str = "hypervolume", reference: np.ndarray | None = None,
           rng: np.random.Generator | None = None, samples: int = 20_000) -> np.ndarray:
    """Indices (mu,) of the rows of F (k, m) that survive: whole non-dominated fronts while they fit, then
    the last front cut by `selection` ("hypervolume": least contributor removal with reference (m,);
    "crowding": most crowded removal)."""
    if selection not in SELECTIONS:
        raise PathError(f"selection must be one of {SELECTIONS}, got {selection!r}")
    ranks = non_dominated_ranks(F)
    chosen = []
    for rank in range(int(ranks.max()) + 1):
        front = np.flatnonzero(ranks == rank)
        room = mu - len(chosen)
        if len(front) <= room:
            chosen.extend(front.tolist())
            if len(front) == room:
                break
            continue
        drop = len(front) - room
        if selection == "crowding":
            kept = drop_most_crowded(F[front], drop)
        elif F.shape[1] == 2:
            kept = drop_least_contributors_2d(F[front], reference, drop)
        else:
            kept = drop_least_contributors_sampled(F[front], reference, drop, rng or np.random.default_rng(0),
                                                   samples)
        chosen.extend(front[kept].tolist())
        break
    return np.asarray(chosen, dtype=np.int64)


class NonDominatedArchive:
    """Every non-dominated point seen so far: X (a, n) and F (a, m), updated batch by batch."""

    def __init__(self, dimension: int, objectives: int):
        self.X = np.zeros((0, dimension))
        self.F = np.zeros((0, objectives))

    def add(self, X: np.ndarray, F: np.ndarray) -> None:
        """Add a batch X (b, n), F (b, m): its own non-dominated points that no archived point dominates
        (or equals), and drop the archived points they dominate."""
        X, F = np.asarray(X, dtype=np.float64), np.asarray(F, dtype=np.float64)
        own = non_dominated_ranks(F) == 0
        X, F = X[own], F[own]
        if len(self.F):
            old_no_worse = no_worse_matrix(self.F, F)  # (a, b)
            new_no_worse = no_worse_matrix(F, self.F)  # (b, a)
            covered = old_no_worse.any(axis=0)  # equal or dominated by an archived point
            beaten = (new_no_worse & ~old_no_worse.T)[~covered].any(axis=0)
            X, F = X[~covered], F[~covered]
            self.X, self.F = self.X[~beaten], self.F[~beaten]
        self.X = np.vstack([self.X, X])
        self.F = np.vstack([self.F, F])


@dataclass
class MOCMAResult:
    """X (mu, n) and F (mu, m): the final population; sigma (mu,) its step sizes; archive_X (a, n),
    archive_F (a, m): every non-dominated evaluation; evaluations; generations; seconds (all) and
    selection_seconds (sorting, selection and the archive, without the evaluations); history (g, 3):
    evaluations, first-front size and median sigma after each generation."""

    X: np.ndarray
    F: np.ndarray
    sigma: np.ndarray
    archive_X: np.ndarray
    archive_F: np.ndarray
    evaluations: int
    generations: int
    seconds: float
    selection_seconds: float
    history: np.ndarray


def mo_cma_es(evaluate, starts: np.ndarray, sigma: float, *, max_evaluations: int, selection: str = "hypervolume",
              reference: np.ndarray | None = None, seed: int = 0, samples: int = 20_000,
              progress=None) -> MOCMAResult:
    """Minimise the objectives of evaluate (a callable: X (b, n) -> F (b, m)) by the (mu + mu) MO-CMA-ES
    (module docstring) from the population starts (mu, n), every individual with step size sigma and
    C = I, until max_evaluations (the starts count; a generation that would pass it is not run).

    reference (m,): the hypervolume's reference point, default 1.1 times the starts' worst objectives
    (plus 1e-9); seed: the sampling; samples: Monte Carlo points of the hypervolume contributions (3 or
    more objectives); progress: called as progress(evaluations, result-so-far archive size) after each
    generation."""
    starts = np.atleast_2d(np.asarray(starts, dtype=np.float64))
    mu, n = starts.shape
    if mu < 2:
        raise PathError(f"MO-CMA-ES needs a population of at least 2, got {mu}")
    if not (math.isfinite(sigma) and sigma > 0):
        raise PathError(f"sigma must be a number > 0, got {sigma!r}")
    if max_evaluations < mu:
        raise PathError(f"max_evaluations ({max_evaluations}) must be at least the population ({mu})")
    if selection not in SELECTIONS:
        raise PathError(f"selection must be one of {SELECTIONS}, got {selection!r}")
    begin = time.perf_counter()
    rng = np.random.default_rng(seed)
    p_target = 1.0 / (5.0 + math.sqrt(0.5))
    damping = 1.0 + n / 2.0
    c_p = p_target / (2.0 + p_target)
    c_c = 2.0 / (n + 2.0)
    c_cov = 2.0 / (n * n + 6.0)
    p_thresh = 0.44

    X = starts.copy()
    F = np.asarray(evaluate(X), dtype=np.float64)
    if F.ndim != 2 or len(F) != mu:
        raise PathError(f"evaluate must return one row of objectives per point, got shape {F.shape}")
    reference = 1.1 * F.max(axis=0) + 1e-9 if reference is None else np.asarray(reference, dtype=np.float64)
    steps = np.full(mu, float(sigma))
    success = np.full(mu, p_target)
    path = np.zeros((mu, n))
    C = np.repeat(np.eye(n)[None], mu, axis=0)
    A = C.copy()  # Cholesky factors
    archive = NonDominatedArchive(n, F.shape[1])
    selection_time = time.perf_counter()
    archive.add(X, F)
    selection_time = time.perf_counter() - selection_time
    evaluations, generations, history = mu, 0, []

    def step_size(rate, sigmas, succeeded):
        rate = (1.0 - c_p) * rate + c_p * succeeded
        return rate, sigmas * np.exp((rate - p_target) / (damping * (1.0 - p_target)))

    while evaluations + mu <= max_evaluations:
        z = rng.standard_normal((mu, n))
        y = np.einsum("kab,kb->ka", A, z)  # (mu, n) steps in units of sigma
        children = X + steps[:, None] * y
        child_F = np.asarray(evaluate(children), dtype=np.float64)
        evaluations += mu
        tick = time.perf_counter()
        pool_X = np.vstack([X, children])
        pool_F = np.vstack([F, child_F])
        keep = select(pool_F, mu, selection=selection, reference=reference, rng=rng, samples=samples)
        chosen = np.zeros(2 * mu, dtype=bool)
        chosen[keep] = True
        succeeded = chosen[mu:].astype(np.float64)
        # parent k and its offspring (a copy of the parent's state) update their step size with the same
        # success (Igel et al. 2007, Voss et al. 2010); then the offspring adapts C along its step y
        child_rate, child_steps = step_size(success, steps, succeeded)
        feed = child_rate < p_thresh
        child_path = np.where(feed[:, None], (1.0 - c_c) * path + math.sqrt(c_c * (2.0 - c_c)) * y,
                              (1.0 - c_c) * path)
        outer = np.einsum("ka,kb->kab", child_path, child_path)
        child_C = np.where(feed[:, None, None], (1.0 - c_cov) * C + c_cov * outer,
                           (1.0 - c_cov) * C + c_cov * (outer + c_c * (2.0 - c_c) * C))
        pool_rate = np.concatenate([child_rate, child_rate])
        pool_steps = np.concatenate([child_steps, child_steps])
        pool_path = np.vstack([path, child_path])
        pool_C = np.concatenate([C, child_C])
        pool_A = np.concatenate([A, np.zeros_like(child_C)])
        new_children = keep[keep >= mu]
        if len(new_children):
            pool_A[new_children] = cholesky(pool_C[new_children])
        X, F = pool_X[keep], pool_F[keep]
        steps, success, path, C, A = pool_steps[keep], pool_rate[keep], pool_path[keep], pool_C[keep], pool_A[keep]
        archive.add(children, child_F)
        generations += 1
        selection_time += time.perf_counter() - tick
        history.append((evaluations, int((non_dominated_ranks(F) == 0).sum()), float(np.median(steps))))
        if progress is not None:
            progress(evaluations, len(archive.F))
    return MOCMAResult(X, F, steps, archive.X, archive.F, evaluations, generations, time.perf_counter() - begin,
                       selection_time, np.asarray(history, dtype=np.float64).reshape(-1, 3))


def cholesky(C: np.ndarray) -> np.ndarray:
    """Lower Cholesky factors (k, n, n) of symmetric matrices C (k, n, n), symmetrised first; a matrix that
    round-off made indefinite gets its eigenvalues clipped at a tiny positive floor."""
    C = 0.5 * (C + np.swapaxes(C, 1, 2))
    try:
        return np.linalg.cholesky(C)
    except np.linalg.LinAlgError:
        values, vectors = np.linalg.eigh(C)
        values = np.maximum(values, 1e-12 * np.maximum(values.max(axis=1, keepdims=True), 1e-300))
        return np.linalg.cholesky(np.einsum("kab,kb,kcb->kac", vectors, values, vectors))
