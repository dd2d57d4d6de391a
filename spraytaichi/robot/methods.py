"""Placement optimisation methods (thesis Sec. 5.5-5.7), all over the 5-D placement of `placement`.

Every method takes a batch objective

    f(X) -> (fitness (k,), feasible (k,) bool, objectives (k, m))      X (k, 5)

(`placement.PlacementEvaluator` is one; the tests use analytic functions), evaluates whole batches at
once wherever the method allows (so the evaluator can spread them over the cores), and returns a
`MethodResult`. Infeasible placements get a large finite fitness from the evaluator, so every method
simply treats them as bad points.

- regular sampling: positions (the reduced grid) x directions (HEALPix, N_side = 2: 48 equal-area
  directions; `healpix_directions` computes the pixel centres from the closed-form ring scheme);
- Latin hypercube over the translation (scipy.stats.qmc), the base axis uniform on the allowed cap;
- CMA-ES (cma), with per-coordinate initial deviations (50 mm and a tilt step);
- a (mu + lambda)-ES with intermediate recombination and self-adapted step sizes (written here);
- Nelder-Mead (scipy), initial simplex from steps along each coordinate;
- gradient descent with a central finite-difference gradient and a backtracking line search;
- gradient descent on a Box-Behnken quadratic response surface (design scaled to +-20 mm first, then
  to half the previous step), both written here;
- multi-objective CMA-ES (comocma's Sofomore over CMA-ES kernels), returning its Pareto set.
"""

from __future__ import annotations

import itertools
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


class _Tracker:
    """Wraps a batch objective: records every evaluation, the best feasible point and the history."""

    def __init__(self, f: BatchObjective, budget: int | None = None):
        self.f = f
        self.budget = budget
        self.X, self.fitness, self.feasible, self.objectives = [], [], [], []
        self.history = []
        self.best_x, self.best_fitness, self.best_feasible = None, math.inf, False
        self.n = 0
        self.start = time.perf_counter()

    def remaining(self) -> int:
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


def pareto_mask(F: np.ndarray) -> np.ndarray:
    """Non-dominated rows (k,) bool of objective values F (k, m) (minimisation): a row is dominated when
    another is no worse in every entry and better in one."""
    F = np.asarray(F, float)
    keep = np.ones(len(F), bool)
    order = np.argsort(F.sum(axis=1))
    for i in order:
        if not keep[i]:
            continue
        dominated = np.all(F[i] <= F, axis=1) & np.any(F[i] < F, axis=1)
        keep &= ~dominated
    return keep


# ---------------------------------------------------------------- sampling of directions and placements

def healpix_directions(nside: int = 2) -> np.ndarray:
    """Unit vectors (12 nside^2, 3) to the HEALPix pixel centres, RING order (Gorski et al. 2005).

    Ring i = 1 .. 4 nside - 1 from the north pole. Polar caps (i < nside, mirrored for i > 3 nside):
    z = 1 - i^2 / (3 nside^2), 4 i pixels at phi = pi / (2 i) (j - 1/2). Equatorial belt
    (nside <= i <= 3 nside): z = 4/3 - 2 i / (3 nside), 4 nside pixels at phi = pi / (2 nside) (j - s/2)
    with s = (i - nside + 1) mod 2. All pixels have the same area 4 pi / (12 nside^2).
    """
    if nside < 1:
        raise ValueError(f"HEALPix nside must be >= 1, got {nside}")
    zs, phis = [], []
    for i in range(1, 4 * nside):
        if i < nside or i > 3 * nside:
            k = i if i < nside else 4 * nside - i
            z = 1.0 - k * k / (3.0 * nside * nside)
            z = z if i < nside else -z
            phi = math.pi / (2 * k) * (np.arange(1, 4 * k + 1) - 0.5)
        else:
            z = 4.0 / 3.0 - 2.0 * i / (3.0 * nside)
            s = (i - nside + 1) % 2
            phi = math.pi / (2 * nside) * (np.arange(1, 4 * nside + 1) - 0.5 * s)
        zs.append(np.full(len(phi), z))
        phis.append(phi)
    z, phi = np.concatenate(zs), np.concatenate(phis)
    r = np.sqrt(np.clip(1.0 - z * z, 0.0, None))
    return np.column_stack([r * np.cos(phi), r * np.sin(phi), z])


def tilts_from_directions(directions: np.ndarray) -> np.ndarray:
    """(a, b) placement coordinates (d, 2) of unit base axes (d, 3) (see placement.tilt_from_axis)."""
    from .placement import tilt_from_axis

    return np.stack([tilt_from_axis(u) for u in np.asarray(directions, float)])


def uniform_cap_directions(n: int, max_tilt: float, rng: np.random.Generator) -> np.ndarray:
    """n unit vectors (n, 3) uniform on the cap of angle max_tilt around +z (uniform z, uniform azimuth)."""
    z = rng.uniform(math.cos(max_tilt), 1.0, n)
    phi = rng.uniform(0.0, 2.0 * math.pi, n)
    r = np.sqrt(np.clip(1.0 - z * z, 0.0, None))
    return np.column_stack([r * np.cos(phi), r * np.sin(phi), z])


def _in_batches(track: _Tracker, X: np.ndarray, batch: int, progress=None, every_s: float = 30.0) -> None:
    """Evaluate X (k, 5) in batches; progress(text), when given, hears about it every `every_s` seconds."""
    last = time.perf_counter()
    for start in range(0, len(X), batch):
        track(X[start:start + batch])
        if progress is not None and time.perf_counter() - last >= every_s and start + batch < len(X):
            last = time.perf_counter()
            feasible = int(sum(f.sum() for f in track.feasible))
            progress(f"    {track.n:,} of {len(X):,} candidates, {feasible:,} feasible, best fitness "
                     f"{track.best_fitness:.6g}, {last - track.start:.0f} s")


def regular_sampling(f: BatchObjective, positions: np.ndarray, directions: np.ndarray, *, batch: int = 4096,
                     remarks: str = "", progress=None) -> MethodResult:
    """Every position (p, 3) m with every base axis (d, 3): p * d placements (Sec. 5.5.2). progress(text)
    is told how far it is every 30 s."""
    tilts = tilts_from_directions(directions)
    X = np.concatenate([np.column_stack([positions, np.repeat(t[None], len(positions), axis=0)]) for t in tilts])
    track = _Tracker(f)
    _in_batches(track, X, batch, progress)
    return track.result("regular sampling", remarks or f"{len(positions)} positions x {len(directions)} directions")


def latin_hypercube(f: BatchObjective, lower: np.ndarray, upper: np.ndarray, n: int, *, max_tilt: float = math.pi / 2,
                    seed: int = 0, batch: int = 4096) -> MethodResult:
    """n Latin-hypercube samples of the translation box [lower, upper] (3,) m, each with a base axis drawn
    uniformly from the allowed cap (Sec. 5.5.3: LHS on the translation only)."""
    from scipy.stats import qmc

    rng = np.random.default_rng(seed)
    unit = qmc.LatinHypercube(d=3, seed=rng).random(n)
    positions = qmc.scale(unit, lower, upper)
    X = np.column_stack([positions, tilts_from_directions(uniform_cap_directions(n, max_tilt, rng))])
    track = _Tracker(f)
    _in_batches(track, X, batch)
    return track.result("LHS", f"{n} samples")


# ---------------------------------------------------------------- evolutionary methods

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
    track = _Tracker(f, max_evaluations)
    while not es.stop() and track.remaining() > 0:
        X = np.array(es.ask())
        es.tell(list(X), list(track(X)))
    return track.result("CMA-ES", remarks or f"popsize {es.popsize}, from the best start point")


def latin_hypercube_placements(lower: np.ndarray, upper: np.ndarray, n: int, max_tilt: float,
                               rng: np.random.Generator) -> np.ndarray:
    """n placements (n, 5) from a Latin hypercube over all five coordinates: the translation box
    [lower, upper] (3,) m, and the base axis by an equal-area chart of the allowed cap (the axis's z
    component uniform on [cos(max_tilt), 1], its azimuth uniform on [0, 2 pi)), so that every band of
    tilt and of azimuth gets its share of samples."""
    from scipy.stats import qmc

    unit = qmc.LatinHypercube(d=5, seed=rng).random(n)
    z = math.cos(max_tilt) + (1.0 - math.cos(max_tilt)) * unit[:, 3]
    phi = 2.0 * math.pi * unit[:, 4]
    r = np.sqrt(np.clip(1.0 - z * z, 0.0, None))
    axes = np.column_stack([r * np.cos(phi), r * np.sin(phi), z])
    return np.column_stack([qmc.scale(unit[:, :3], lower, upper), tilts_from_directions(axes)])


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
    track = _Tracker(f, max_evaluations)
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
    track = _Tracker(f)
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

    track = _Tracker(f)
    starts = np.atleast_2d(np.asarray(starts, float))
    stds = np.asarray(stds, float)
    track(starts)
    if reference_point is None:
        # the infeasible penalty: infeasible points dominate nothing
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


# ---------------------------------------------------------------- local descent

def nelder_mead(f: BatchObjective, x0: np.ndarray, steps: np.ndarray, *, max_evaluations: int = 1000,
                xatol: float = 1e-4, fatol: float = 1e-7) -> MethodResult:
    """Nelder-Mead (scipy) from the simplex x0, x0 + steps_i e_i (Sec. 5.7: 50 mm steps); one point at a time."""
    from scipy.optimize import minimize

    x0 = np.asarray(x0, float)
    track = _Tracker(f, max_evaluations)
    simplex = np.vstack([x0, x0 + np.diag(np.asarray(steps, float))])
    minimize(lambda x: float(track(x[None])[0]), x0, method="Nelder-Mead",
             options={"initial_simplex": simplex, "maxfev": max_evaluations, "xatol": xatol, "fatol": fatol})
    return track.result("Nelder-Mead", "initial simplex steps " + ", ".join(f"{s:g}" for s in steps))


def _line_search(track: _Tracker, x: np.ndarray, value: float, direction: np.ndarray, step: float, tries: int):
    """Best of x + step 2^-k direction, k = 0..tries-1 (one batch); (x, value, step) or None."""
    scales = step * 0.5 ** np.arange(tries)
    candidates = x + scales[:, None] * direction
    values = track(candidates)
    i = int(np.argmin(values))
    if values[i] < value:
        return candidates[i], float(values[i]), float(scales[i])
    return None


def gradient_descent_fd(f: BatchObjective, x0: np.ndarray, scale: np.ndarray, *, h: float = 0.1, step: float = 1.0,
                        max_iterations: int = 50, min_step: float = 1e-3, tries: int = 6) -> MethodResult:
    """Steepest descent in coordinates scaled by `scale` (5,), the gradient by central differences of
    width h (one batch of 2 n points), a backtracking line search of `tries` step lengths (one batch)
    starting at twice the last accepted step. Stops when no step of at least min_step improves."""
    scale = np.asarray(scale, float)
    n = len(scale)
    track = _Tracker(f)
    x = np.asarray(x0, float)
    value = float(track(x[None])[0])
    for _ in range(max_iterations):
        offsets = np.vstack([np.diag(h * scale), -np.diag(h * scale)])
        values = track(x + offsets)
        gradient = (values[:n] - values[n:]) / (2.0 * h)  # in scaled coordinates
        norm = np.linalg.norm(gradient)
        if not np.isfinite(norm) or norm == 0.0:
            break
        found = _line_search(track, x, value, -scale * gradient / norm, step, tries)
        if found is None:
            step *= 0.5 ** tries
            if step < min_step:
                break
            continue
        x, value, accepted = found
        step = max(2.0 * accepted, min_step)
    return track.result("gradient descent (finite differences)", f"central differences, h = {h:g} x scale")


def box_behnken_design(n: int) -> np.ndarray:
    """Box-Behnken design in n >= 3 factors: (+-1, +-1) on every pair of factors, the others 0, plus the
    centre point; (4 C(n, 2) + 1, n)."""
    points = [np.zeros(n)]
    for i, j in itertools.combinations(range(n), 2):
        for si, sj in itertools.product((-1.0, 1.0), repeat=2):
            p = np.zeros(n)
            p[i], p[j] = si, sj
            points.append(p)
    return np.array(points)


def quadratic_features(Z: np.ndarray) -> np.ndarray:
    """Features (k, 1 + n + n(n+1)/2) of a full quadratic model: 1, z_i, z_i z_j (i <= j)."""
    Z = np.atleast_2d(Z)
    n = Z.shape[1]
    pairs = [Z[:, i] * Z[:, j] for i in range(n) for j in range(i, n)]
    return np.column_stack([np.ones(len(Z)), Z] + pairs)


def quadratic_gradient_hessian(coefficients: np.ndarray, n: int) -> tuple[np.ndarray, np.ndarray]:
    """Gradient (n,) and Hessian (n, n) at z = 0 of the quadratic model with these coefficients."""
    g = coefficients[1:n + 1].copy()
    H = np.zeros((n, n))
    k = n + 1
    for i in range(n):
        for j in range(i, n):
            if i == j:
                H[i, i] = 2.0 * coefficients[k]
            else:
                H[i, j] = H[j, i] = coefficients[k]
            k += 1
    return g, H


def gradient_descent_response_surface(f: BatchObjective, x0: np.ndarray, width: np.ndarray, *,
                                      max_iterations: int = 40, min_width: float = 1e-3) -> MethodResult:
    """Descent on a Box-Behnken quadratic response surface (Sec. 5.7).

    At x the design (one batch) is placed with half-widths r * width (5,) (r = 1 first: 20 mm in the
    thesis); a full quadratic is fitted by least squares to its feasible points; the step goes along
    the model's negative gradient to the model's minimum on that line (at most 2 r), and the candidates
    step, step/2, step/4 are tried in one batch. Then r becomes half the accepted step length (Sec. 5.7),
    or is halved when nothing improved; stops below min_width.
    """
    width = np.asarray(width, float)
    n = len(width)
    design = box_behnken_design(n)
    track = _Tracker(f)
    x = np.asarray(x0, float)
    value = float(track(x[None])[0])
    r = 1.0
    for _ in range(max_iterations):
        points = x + r * design * width
        fitness = track(points)
        ok = track.feasible[-1]
        if ok.sum() < design.shape[0] // 2 + 1:
            r *= 0.5
            if r < min_width:
                break
            continue
        coefficients, *_ = np.linalg.lstsq(quadratic_features(design[ok]), fitness[ok], rcond=None)
        g, H = quadratic_gradient_hessian(coefficients, n)
        norm = np.linalg.norm(g)
        if norm == 0.0:
            break
        d = -g / norm
        curvature = d @ H @ d
        t = min(2.0, -(g @ d) / curvature) if curvature > 0 else 2.0
        t = max(t * r, 1e-12)
        found = _line_search(track, x, value, d * width, t, 3)
        if found is None:
            r *= 0.5
        else:
            x, value, accepted = found
            r = 0.5 * accepted
        if r < min_width:
            break
    return track.result("gradient descent (response surface)", "Box-Behnken design, +-1 x width first")
