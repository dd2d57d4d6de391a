"""Closed-loop interval correction of a cusp-adapted milling path (issue 12; the milling analogue of the
coating update of thesis Eq. 3.11).

Eq. 3.3 sets the interval from the curvature alone; where the path departs from it (the corners of the
isolines chamfered inside the faces a seam crosses, the distance field's per-face interval error on a
coarse mesh, gaps between centre and seam passes) the ridges the ball leaves exceed h_0. The loop:

1. plan the path with the Eq. 3.5 metric divided by s_v^2 at every vertex (s = 1 at first), so the
   local interval is s_v times Eq. 3.3's (`plan_milling_path(..., interval_scale=s)`);
2. measure the exact ridge heights (paths.milling.ridge_samples, exact=True) and map them to the
   vertices: the largest apex within one local interval of each vertex (paths.milling.local_maxima),
   so a vertex on either side of a ridge sees it;
3. the cusp grows with the square of the interval (omega^2 / 8 (kappa_t + k)), so the interval that
   leaves h_d is sqrt(h_d / h) times the one that left h: the factor f_v = sqrt(h_d / h_v) where h_v
   exceeds the design height h_d = DESIGN h_0, sqrt(h_0 / h_v) where it lies below `widen_below` h_0
   (widening there shortens the path), else 1,
   clipped to [1 - max_change, 1 + max_change] per iteration; above HOLE_ABOVE h_0 the ridge is a hole
   an interval change does not close (f = 1);
4. vertices less than two rim bands from the boundary (whose disc the statistic does not trust) take
   the nearest trusted vertex's f, and f is
   averaged over the vertices within one local interval (the isolines stay smooth: the interval
   cannot change faster than over one interval), s <- s f, and the path is planned again (not where
   f = 1 everywhere: nothing to correct);
5. after the updates, what is still above CLOSING_LIMIT h_0 is a hole no interval closes (the gap
   between a centre pass and the isolines, corners chamfered beside a seam pass on a coarse mesh): a
   short pass goes through every group of such samples (`closing_passes`), in up to CLOSING_ROUNDS
   measured rounds. The isolines themselves are not moved.

Planner layer: plain arrays and the Surface in, a MillingPlan and per-iteration records out.
"""

from __future__ import annotations

import dataclasses
import time

import numpy as np

from ..errors import PathError
from . import milling, milling_centres, milling_seams

# Decided from the exact statistic (issue 12, part 1, engineer M4): with two updates and the closing
# passes the die part, both saddles, the wavy panel and the untuned panel, bowl and door stay within
# [0.7, 1.1] h_0; with one the untuned panel fell to 0.57 h_0 (0.567..1.078).
DEFAULT_ITERATIONS = 2
# The design height: ridges above this many h_0 narrow the interval towards it. Eq. 3.3 leaves every
# regular ridge at 1.00-1.02 h_0 (and the per-face interval error of a coarse mesh at up to 1.05), within
# the bar: narrowing those too made the untuned panel's path longer than the isotropic one.
DESIGN = 1.05
# Ridges below this fraction of h_0 widen the interval towards h_0.
WIDEN_BELOW = 0.8
# The largest change of the interval at a vertex in one iteration (the factor is clipped to 1 +- this).
MAX_CHANGE = 0.15
# A ridge above this many h_0 is a hole (the gap between a centre pass and the isolines, a seam pass
# beside chamfered corners on a coarse mesh): a narrower interval moves the isolines but leaves it (the
# untuned panel's 1.67 h_0 and bowl's 1.58 h_0 stayed at 1.5-1.8 h_0 over three updates, 0.85 each, and
# the panel's path grew past the isotropic one); the closing passes close it instead.
HOLE_ABOVE = 1.3
# After the updates, a pass goes through every group of exact ridge samples above this many h_0, in up
# to CLOSING_ROUNDS rounds (each measured again: a pass can leave a peak where it meets two others).
CLOSING_LIMIT = 1.08
CLOSING_ROUNDS = 2


def interval_factors(ridge: np.ndarray, cusp_height_mm: float, design: float = DESIGN,
                     widen_below: float = WIDEN_BELOW, max_change: float = MAX_CHANGE,
                     hole_above: float = HOLE_ABOVE) -> np.ndarray:
    """The factor (n,) on the local interval from the measured ridge heights ridge (n,) mm (the largest
    within one interval of each vertex; -inf or NaN where nothing was measured, factor 1): sqrt(design
    h_0 / h) where h > design h_0, sqrt(h_0 / h) where h < widen_below h_0, else 1, clipped to
    [1 - max_change, 1 + max_change]; 1 where h exceeds hole_above h_0 (a hole, left to the closing
    passes)."""
    h0 = milling.check_positive("cusp_height_mm", cusp_height_mm)
    if not 0.0 < max_change < 1.0:
        raise PathError(f"max_change must lie in (0, 1), got {max_change}")
    ridge = np.asarray(ridge, dtype=np.float64)
    measured = np.isfinite(ridge) & (ridge > 0) & (ridge <= hole_above * h0)
    factor = np.ones(ridge.shape)
    high = measured & (ridge > design * h0)
    low = measured & (ridge < widen_below * h0)
    factor[high] = np.sqrt(design * h0 / ridge[high])
    factor[low] = np.sqrt(h0 / ridge[low])
    return np.clip(factor, 1.0 - max_change, 1.0 + max_change)


def fill_unmeasured(surface, factor: np.ndarray, measured: np.ndarray) -> np.ndarray:
    """factor (n,) with every vertex outside measured (n,) bool (the rim band, where no ridge sample lies
    within one interval) given the factor of the nearest measured vertex, so the band's isolines follow
    the interior's; factor itself where nothing was measured."""
    if not measured.any() or measured.all():
        return factor
    from scipy.spatial import cKDTree

    _, nearest = cKDTree(surface.vertices[measured]).query(surface.vertices[~measured])
    out = factor.copy()
    out[~measured] = factor[measured][nearest]
    return out


def local_means(surface, radius_mm: np.ndarray, values: np.ndarray, chunk: int = 4000) -> np.ndarray:
    """The mean (n,) of values (n,) over the vertices within radius_mm[v] (Euclidean) of each vertex v (the
    vertex itself included)."""
    radius_mm = np.broadcast_to(np.asarray(radius_mm, dtype=np.float64), (surface.n_vertices,))
    out = np.empty(surface.n_vertices)
    for rows, i, j in milling.near_pairs(surface.vertices, radius_mm, surface.vertices, chunk):
        count = np.bincount(i, minlength=rows.stop - rows.start) + 1.0
        total = np.bincount(i, weights=values[j], minlength=rows.stop - rows.start) + values[rows]
        out[rows] = total / count  # the pairs leave out the vertex itself (distance 0), so it is added here
    return out


def hot_clusters(points: np.ndarray, values: np.ndarray, limit_mm: float, link_mm: float) -> list[np.ndarray]:
    """The groups (index arrays into points (k, 3), values (k,)) of the samples above limit_mm, samples
    within link_mm of each other in one group, the highest group first."""
    from scipy.sparse import coo_matrix
    from scipy.sparse.csgraph import connected_components
    from scipy.spatial import cKDTree

    hot = np.flatnonzero(values > limit_mm)
    if len(hot) == 0:
        return []
    pairs = cKDTree(points[hot]).query_pairs(link_mm, output_type="ndarray")
    graph = coo_matrix((np.ones(len(pairs)), (pairs[:, 0], pairs[:, 1])), shape=(len(hot), len(hot)))
    _, label = connected_components(graph, directed=False)
    groups = [hot[label == k] for k in range(label.max() + 1)]
    return sorted(groups, key=lambda group: -float(values[group].max()))


def ridge_line(points: np.ndarray, values: np.ndarray, step_mm: float, min_length_mm: float) -> np.ndarray:
    """A polyline (k, 3) along a group of hot samples (points (m, 3), their material (m,)): the highest
    sample of every step_mm bin along the group's principal axis, in order, averaged with its neighbours
    (milling_centres.smooth_polyline); a group shorter than min_length_mm gets a straight pass of that
    length through its highest sample along the axis."""
    centre = points.mean(axis=0)
    if len(points) > 1:
        _, _, axes = np.linalg.svd(points - centre, full_matrices=False)
        axis = axes[0]
    else:
        axis = np.array([1.0, 0.0, 0.0])
    along = (points - centre) @ axis
    if along.max() - along.min() < min_length_mm:
        top = points[int(np.argmax(values))]
        return np.vstack([top - 0.5 * min_length_mm * axis, top + 0.5 * min_length_mm * axis])
    bins = np.floor((along - along.min()) / step_mm).astype(np.int64)
    line = []
    for b in np.unique(bins):
        rows = np.flatnonzero(bins == b)
        line.append(points[rows[int(np.argmax(values[rows]))]])
    return milling_centres.smooth_polyline(np.asarray(line))


def closing_passes(surface, plan: milling.MillingPlan, points: np.ndarray, values: np.ndarray, limit_mm: float,
                   read: np.ndarray, reach_mm: float) -> list[np.ndarray]:
    """Polylines (k_i, 3), not yet on the surface, through the groups of measured samples (points (k, 3),
    material (k,) mm, from `ridge_samples`) above limit_mm: the holes an interval change cannot close
    (the corners chamfered beside a seam pass, gaps between centre passes and isolines); samples within
    half the median path interval of each other form one group (`hot_clusters`, `ridge_line`). Only
    samples within reach_mm of a vertex in read (n,) bool count: the statistic's vertices (two rim bands
    inside) and its reach (one interval, capped at the band)."""
    from scipy.spatial import cKDTree

    if not read.any():
        return []
    gap, _ = cKDTree(surface.vertices[read]).query(points, distance_upper_bound=reach_mm)
    near = np.isfinite(gap)
    points, values = points[near], values[near]
    interval = float(np.median(plan.path.interval))
    groups = hot_clusters(points, values, limit_mm, 0.5 * interval)
    return [ridge_line(points[group], values[group], 0.5 * interval, 0.5 * interval) for group in groups]


def add_closing_passes(surface, plan: milling.MillingPlan, points: np.ndarray, values: np.ndarray,
                       limit_mm: float, read: np.ndarray, reach_mm: float) -> milling.MillingPlan:
    """The plan with its closing passes (`closing_passes`; read, reach_mm as there) appended in a short
    tour from the path's end (milling_seams.join_passes); the plan itself where no sample exceeds
    limit_mm."""
    polylines = closing_passes(surface, plan, points, values, limit_mm, read, reach_mm)
    if not polylines:
        return plan
    step_mm = milling_seams.STEP_FRACTION * float(np.median(plan.path.interval))
    path = milling_seams.join_passes(surface, plan.path, polylines, step_mm, plan.distances, plan.interval)
    return dataclasses.replace(plan, path=path, n_closing_passes=plan.n_closing_passes + len(polylines),
                               closing_length_mm=plan.closing_length_mm + path.impact_length - plan.path.impact_length)


def measure(surface, plan: milling.MillingPlan, tool_radius_mm: float, cusp_height_mm: float, sample_mm: float,
            cap_mm: float) -> tuple[dict, np.ndarray]:
    """The exact cusp statistic of a plan (paths.milling.cusp_report, exact) and the ridge heights (n,) mm
    mapped to every vertex: the largest sample within one local interval (capped at the rim band), -inf
    where no interior sample is that near."""
    cusp = milling.cusp_heights(surface, plan.path, tool_radius_mm, sample_mm, cap_mm, plan.curvature)
    samples = milling.ridge_samples(surface, plan, cusp, tool_radius_mm, cusp_height_mm, sample_mm, cap_mm,
                                    exact=True)
    report, _ = milling.cusp_report(surface, plan, cusp, tool_radius_mm, cusp_height_mm, sample_mm, cap_mm,
                                    samples=samples)
    band = milling.rim_band(plan.metric, plan.spacing, plan.curvature, tool_radius_mm, cusp_height_mm)
    ridge = milling.local_maxima(surface, np.minimum(plan.interval, band), samples[0], samples[1])
    return report, ridge, samples


def plan_with_feedback(surface, *, iterations: int = DEFAULT_ITERATIONS, design: float = DESIGN,
                       widen_below: float = WIDEN_BELOW,
                       max_change: float = MAX_CHANGE, closing_rounds: int = CLOSING_ROUNDS,
                       closing_limit: float = CLOSING_LIMIT,
                       cap_mm: float | None = None, initial_scale: np.ndarray | None = None, say=None,
                       **plan_options) -> tuple[milling.MillingPlan, list[dict], np.ndarray]:
    """A cusp-adapted plan (`milling.plan_milling_path(surface, **plan_options)`, metric cusp_adapted) after
    `iterations` closed-loop corrections of its interval (module docstring), then up to closing_rounds
    rounds of closing passes through what is still above closing_limit h_0 by the exact ridge heights
    (a round that finds nothing ends them).

    cap_mm: the material cap of the simulation (default min(r / 5, 10 h_0), as the milling task's).
    initial_scale (n,): the interval scale the first plan is made with (default 1: Eq. 3.5 itself). say:
    a callable that gets one progress line per measured plan. Returns the last plan (not measured after
    its closing passes), one record per measured plan (iteration, the exact ridge statistic over h_0,
    the path length, the factor's range, the closing passes it led to, plan_cpu_s: the CPU seconds of
    planning it, cpu_s: of measuring it and of the update or closing passes) and the
    interval scale (n,) the last plan was made with.
    """
    if int(iterations) != iterations or iterations < 0:
        raise PathError(f"iterations must be a whole number >= 0, got {iterations}")
    if plan_options.get("metric", "cusp_adapted") != "cusp_adapted":
        raise PathError("the cusp feedback corrects the cusp_adapted metric only, not metric "
                        f"{plan_options['metric']!r}")
    radius, h0 = plan_options["tool_radius_mm"], plan_options["cusp_height_mm"]
    sample_mm = plan_options.get("sample_mm", 0.5)
    cap = cap_mm if cap_mm is not None else min(0.2 * radius, 10.0 * h0)
    scale = np.ones(surface.n_vertices) if initial_scale is None else np.asarray(initial_scale, dtype=np.float64)
    started = time.process_time()
    plan = milling.plan_milling_path(surface, **plan_options, interval_scale=None if initial_scale is None else scale)
    records = []
    updates, rounds = int(iterations), int(closing_rounds)
    iteration = 0
    plan_seconds = time.process_time() - started
    while updates or rounds:
        started = time.process_time()
        report, ridge, samples = measure(surface, plan, radius, h0, sample_mm, cap)
        record = {"iteration": iteration, **{key: report[key] for key in (
                      "ridge_min_over_h0", "ridge_p5_over_h0", "ridge_p95_over_h0", "ridge_max_over_h0",
                      "ridge_fraction_in_0.7_1.1_h0")},
                  "path_length_mm": plan.path.impact_length, "n_seam_passes": plan.n_seam_passes,
                  "n_centre_passes": plan.n_centre_passes, "scale_min": float(scale.min()),
                  "scale_max": float(scale.max()), "plan_cpu_s": plan_seconds}
        line = (f"  cusp feedback {iteration}: maxima between segments {report['ridge_min_over_h0']:.3f}.."
                f"{report['ridge_max_over_h0']:.3f} h_0, {100 * report['ridge_fraction_in_0.7_1.1_h0']:.2f} % in "
                f"[0.7, 1.1], path {plan.path.impact_length:,.0f} mm")
        replanned = False
        band = milling.rim_band(plan.metric, plan.spacing, plan.curvature, radius, h0)
        deep = milling.interior_vertices(surface, 2.0 * band)  # the statistic's vertices
        if updates:
            updates -= 1
            # only vertices whose whole disc was sampled (as the statistic's): a disc cut by the rim band
            # misses ridges and would read low
            trusted = np.isfinite(ridge) & deep
            factor = fill_unmeasured(surface, interval_factors(ridge, h0, design, widen_below, max_change), trusted)
            factor = local_means(surface, np.minimum(plan.interval, band), factor)
            record.update(factor_min=float(factor.min()), factor_max=float(factor.max()))
            line += f"; interval factor {factor.min():.3f}..{factor.max():.3f}"
            if (factor != 1.0).any():
                scale = scale * factor
                record["cpu_s"] = time.process_time() - started
                started = time.process_time()
                plan = milling.plan_milling_path(surface, **plan_options, interval_scale=scale)
                replanned = True
            else:
                updates = 0  # nothing to correct: this measurement goes on to the closing passes
        if not replanned and rounds:
            rounds -= 1
            closed = add_closing_passes(surface, plan, samples[0], samples[1], closing_limit * h0, deep, band)
            record["n_closing_passes"] = closed.n_closing_passes - plan.n_closing_passes
            line += f"; {record['n_closing_passes']} closing passes"
            plan = closed
            if record["n_closing_passes"] == 0:
                rounds = 0
        if replanned:
            next_plan_seconds = time.process_time() - started
        else:
            record["cpu_s"] = time.process_time() - started
        records.append(record)
        if say is not None:
            say(line + f" (CPU: its plan {record['plan_cpu_s']:.1f} s, measurement and update {record['cpu_s']:.1f} s)")
        plan_seconds = next_plan_seconds if replanned else 0.0  # closing passes: joined within cpu_s
        iteration += 1
    return plan, records, scale


__all__ = ["plan_with_feedback", "interval_factors", "local_means", "measure", "hot_clusters", "ridge_line",
           "closing_passes", "add_closing_passes", "fill_unmeasured", "CLOSING_LIMIT", "CLOSING_ROUNDS", "HOLE_ABOVE",
           "DESIGN", "DEFAULT_ITERATIONS", "WIDEN_BELOW",
           "MAX_CHANGE"]
