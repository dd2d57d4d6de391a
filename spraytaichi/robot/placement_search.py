"""The search for a workpiece placement (thesis Sec. 5.5-5.7): the methods in the thesis's order, and the
confirmation of the best candidate by collision checks at every tool pose.

Plain data in and out: a PlacementEvaluator, the reduced search space, the spray directions; the scene
task `placement` (spraytaichi.tasks.placement) wires it and writes the results.
"""

from __future__ import annotations

import math

import numpy as np


def feasible_starts(results: dict, keys: tuple, k: int) -> np.ndarray | None:
    """The k best feasible placements (k, 5) of the first of `keys` that found any."""
    for key in keys:
        result = results.get(key)
        if result is not None and result.n_feasible:
            order = np.argsort(np.where(result.feasible, result.fitness, np.inf))[: min(k, result.n_feasible)]
            return result.X[order]
    return None


def run_methods(spec, evaluator, reduction, directions: np.ndarray, seed: int, say) -> dict:
    """Run spec.methods in the thesis's order; returns {method key: MethodResult}."""
    from .designs import latin_hypercube, regular_sampling
    from .evolution_strategies import cma_es, cma_es_restarts, mo_cma_es, mu_plus_lambda_es
    from .local_descent import gradient_descent_fd, gradient_descent_response_surface, nelder_mead

    budgets = spec.budgets
    steps = np.r_[np.full(3, spec.start_step_mm * 1e-3), np.full(2, math.radians(spec.start_step_deg))]
    positions = reduction.positions()
    grid_lo, grid_hi = positions.min(axis=0), positions.max(axis=0)
    max_tilt = math.radians(spec.max_tilt_deg)
    results = {}
    wanted = list(spec.methods)
    # starts for the other methods come from the sampling methods; sample with LHS if neither is asked for
    own_design = budgets.cma_design_samples > 0  # CMA-ES then picks its starts from its own design
    needs_start = any(name not in ("regular_sampling", "lhs") and not (name == "cma_es" and own_design)
                      for name in wanted)
    order = ["regular_sampling", "lhs"] + [name for name in wanted if name not in ("regular_sampling", "lhs")]
    for name in order:
        if name not in wanted and not (name == "lhs" and needs_start and "regular_sampling" not in wanted):
            continue
        say(f"  method {name} ...")
        if name == "regular_sampling":
            result = regular_sampling(evaluator, positions, directions, progress=say)
        elif name == "lhs":
            result = latin_hypercube(evaluator, grid_lo, grid_hi, budgets.lhs_samples, max_tilt=max_tilt, seed=seed)
        elif name == "cma_es" and own_design:
            result = cma_es_restarts(evaluator, grid_lo, grid_hi, steps, design_samples=budgets.cma_design_samples,
                                     starts=budgets.cma_starts, first_round=budgets.cma_first_round,
                                     max_evaluations=budgets.cma_max_evaluations, max_tilt=max_tilt, seed=seed,
                                     project=evaluator.problem.project)
        else:
            starts = feasible_starts(results, ("lhs", "regular_sampling") if name == "cma_es" else
                                    ("regular_sampling", "lhs"), budgets.es_mu)
            if name == "mo_cma_es_lhs":
                starts = feasible_starts(results, ("lhs",), budgets.mo_kernels)
            elif name == "mo_cma_es_rs":
                starts = feasible_starts(results, ("regular_sampling",), budgets.mo_kernels)
            if starts is None:
                say(f"  method {name}: skipped, no feasible start point")
                continue
            x0 = starts[0]
            if name == "cma_es":
                result = cma_es(evaluator, x0, steps, max_evaluations=budgets.cma_max_evaluations, seed=seed)
            elif name == "mu_plus_lambda":
                result = mu_plus_lambda_es(evaluator, starts, steps, mu=budgets.es_mu, lam=budgets.es_lambda,
                                           generations=budgets.es_generations, seed=seed)
            elif name == "nelder_mead":
                result = nelder_mead(evaluator, x0, steps, max_evaluations=budgets.nelder_mead_max_evaluations)
            elif name == "gradient_fd":
                result = gradient_descent_fd(evaluator, x0, steps, max_iterations=budgets.gradient_max_iterations)
            elif name == "gradient_rs":
                width = np.r_[np.full(3, 0.020), np.full(2, math.radians(spec.start_step_deg) * 0.4)]
                result = gradient_descent_response_surface(evaluator, x0, width,
                                                           max_iterations=budgets.gradient_max_iterations)
            else:  # mo_cma_es_rs / mo_cma_es_lhs
                result = mo_cma_es(evaluator, starts, steps, iterations=budgets.mo_iterations, seed=seed,
                                   label="MO-CMA-ES " + ("rs" if name.endswith("rs") else "lhs"))
        results[name] = result
        say(f"  method {name}: fitness {result.best_fitness:.6g}, {result.n_evaluations} evaluations, "
            f"{result.n_feasible} feasible, {result.time_s:.1f} s")
    return results


def confirm_best(evaluator, results: dict, max_tries: int = 100):
    """The best placement over all methods that passes the collision check at every tool pose.

    Candidates are every method's feasible evaluations, best fitness first (distinct placements);
    returns (Evaluation with q, method key, tries) or (None, None, tries) when none passes."""
    candidates = []
    for key, result in results.items():
        if result.n_feasible:
            ok = np.flatnonzero(result.feasible)
            best = ok[np.argsort(result.fitness[ok])[:max_tries]]  # per method
            candidates += [(float(result.fitness[i]), key, result.X[i]) for i in best]
    candidates.sort(key=lambda item: item[0])
    seen, tries = [], 0
    for _, key, x in candidates:
        if any(np.allclose(x, other) for other in seen):
            continue
        seen.append(x)
        tries += 1
        evaluation = evaluator.evaluate_with_path(x, all_poses=True)
        if evaluation.feasible:
            return evaluation, key, tries
        if tries >= max_tries:
            break
    return None, None, tries


def closest_infeasible(results: dict, evaluator) -> dict:
    """The infeasible candidate with the lowest penalty over all methods, with what it violates."""
    best = None
    for key, result in results.items():
        if len(result.fitness) and (best is None or result.fitness.min() < best[0]):
            i = int(np.argmin(result.fitness))
            best = (float(result.fitness[i]), key, result.X[i])
    if best is None:
        return {"x": None, "reason": "no placement was evaluated"}
    evaluation = evaluator.evaluate_with_path(best[2], all_poses=True)
    from .placement_chart import workpiece_pose

    violated = evaluator.problem.violated(best[2])
    return {"method": best[1], "x": evaluation.x_used.tolist(), "workpiece_pose": workpiece_pose(evaluation.x_used).tolist(),
            "reachable_share_of_checked_poses": evaluation.reach_fraction, "violated": evaluation.reason,
            "placement_constraints_projected": violated}
