"""Contour-parallel isoline optimisation (thesis Sec. 4.4): representation, objectives with known values,
the fast operators against isoline_quality's reference functions, and small optimisation runs."""

from __future__ import annotations

import numpy as np
import pytest
from test_medial_axis import ellipse_outline, polygon_plate

from spraytaichi.errors import GeodesicError
from spraytaichi.geodesic import MedialAxis, MedialAxisPruning, medial_axis, medial_axis_distance
from spraytaichi.paths import isoline_quality
from spraytaichi.paths.contour_optimisation import (
    ContourObjectives,
    ObjectiveWeights,
    combined_objective,
    contour_problem,
    control_nodes,
    optimise_contour,
    persistent_peaks,
)
from spraytaichi.progress import StageTimer
from spraytaichi.surface.lobed_plate import lobed_plate
from spraytaichi.surface.mesh import Surface
from spraytaichi.surface.panels import wavy_panel

EDGE = 2.0


@pytest.fixture(autouse=True)
def cpu(taichi_cpu):
    return taichi_cpu


@pytest.fixture(scope="module")
def rectangle():
    surface = polygon_plate(np.array([[-60.0, -30.0], [60.0, -30.0], [60.0, 30.0], [-60.0, 30.0]]), EDGE, 0.3, seed=1)
    axis = medial_axis(surface, pruning=MedialAxisPruning())  # the corner branches go: a segment at y = 0
    return surface, axis, contour_problem(surface, axis)


@pytest.fixture(scope="module")
def disc():
    surface = polygon_plate(ellipse_outline(50.0, 50.0, EDGE), EDGE, 0.3, seed=3)
    return surface, medial_axis(surface, pruning=MedialAxisPruning())


def test_distance_weights_reproduce_the_boundary_distance(rectangle):
    surface, axis, problem = rectangle
    # Eq. 4.2: the axis weighted by its own distance gives -d_S where the axis is complete (away from the
    # pruned corner branches)
    values, _ = medial_axis_distance(surface, axis)
    x, y = surface.vertices[:, 0], surface.vertices[:, 1]
    middle = np.abs(x) < 60.0 - 30.0 - 3 * EDGE  # served by the main segment, not by a corner branch
    # (0.064 h measured here, next to the axis; 0.05 h on test_medial_axis's lattice mesh)
    assert np.abs(-values - problem.boundary_distance)[middle].max() <= 0.08 * EDGE
    # Eq. 4.5 / 4.8 with w = d(m, s(m)): the contour-parallel function is d_S everywhere, up to the
    # node interpolation of the weights
    depth = problem.depth(problem.initial_weights)
    assert np.abs(depth - problem.boundary_distance).max() <= problem.nodes.deviation + 1e-9
    exact_y = 30.0 - np.abs(y)
    inner = middle & (problem.boundary_distance > 0)
    assert np.abs(depth - exact_y)[inner].max() <= 0.1 * EDGE
    # the exact evaluation of Eq. 4.4 agrees for weights that rise by less than 1 per mm
    assert np.abs(problem.depth(problem.initial_weights, exact=True) - depth).max() <= 1e-9


def test_depth_is_contour_parallel_for_any_weights(rectangle):
    surface, axis, problem = rectangle
    rng = np.random.default_rng(0)
    for _ in range(3):
        weights = problem.initial_weights + rng.normal(0.0, 3.0, problem.nodes.count)
        depth = problem.depth(weights)
        boundary = np.concatenate(surface.boundary_loops)
        assert np.abs(depth[boundary]).max() <= 1e-9  # the zero isoline is the contour S
        assert depth[problem.boundary_distance > 0].min() > 0


def test_control_nodes_follow_the_distance(rectangle):
    _, axis, _ = rectangle
    nodes = control_nodes(axis, tolerance=0.05)
    assert nodes.deviation <= 0.05
    interpolated = nodes.interpolate(axis.distance[nodes.point])
    assert np.abs(interpolated - axis.distance).max() <= 0.05 + 1e-12
    coarse = control_nodes(axis, tolerance=10.0)
    assert coarse.count == 2 and coarse.edges.tolist() == [[0, 1]]  # a segment: its two leaves
    assert coarse.lengths[0] == pytest.approx(axis.length, rel=1e-12)
    with pytest.raises(GeodesicError, match="tolerance"):
        control_nodes(axis, tolerance=0.0)


def test_disc_curvature_and_one_peak(disc):
    surface, axis = disc
    r = np.linalg.norm(surface.vertices[:, :2], axis=1)
    r0, r1 = 10.0, 50.0 - 2 * EDGE
    problem = contour_problem(surface, axis, region=(r > r0) & (r < r1))
    depth = problem.depth(problem.initial_weights)
    assert np.abs(depth - (50.0 - r)).max() <= 0.1 * EDGE
    # concentric circles: kbar_g = 1 / r, so f_kg over the annulus r0 < r < r1 is 2 ln(r1 / r0) / (r1^2 - r0^2)
    exact = 2.0 * np.log(r1 / r0) / (r1 ** 2 - r0 ** 2)
    assert problem.objectives(problem.initial_weights).kg == pytest.approx(exact, rel=0.03)
    assert persistent_peaks(surface.faces, depth, EDGE) == 1


def test_gradient_iso_and_top_objectives_on_known_weightings(rectangle):
    surface, axis, problem = rectangle
    w = problem.initial_weights  # the segment's two leaves, distance 30
    # depth = c d_S: |grad| = c, inside [1, 2] for c = 1.5, 0.5 below it everywhere (excess 0.25)
    assert problem.objectives(1.5 * w).grad <= 1e-3
    assert problem.objectives(0.5 * w).grad == pytest.approx(0.25, abs=0.015)
    # constant weights: no minimum (f_top 0); f_iso = sum over the leaves of (0 - w / d(m, s(m)))^2
    constant = np.full(problem.nodes.count, 30.0)
    objectives = problem.objectives(constant)
    assert objectives.top == 0.0
    leaves = problem.nodes.point[problem.nodes.degree == 1]
    assert objectives.iso == pytest.approx(((30.0 / axis.distance[leaves]) ** 2).sum(), rel=1e-12)
    assert combined_objective(objectives) == pytest.approx(
        100 * objectives.kg + 30 * objectives.top + 300 * objectives.grad + objectives.iso, rel=1e-12)


def test_fast_operators_match_the_reference_functions():
    surface = Surface(*wavy_panel(2500, seed=2))  # curved and irregular: the vertex normals and 3 x 3 solves matter
    axis = medial_axis(surface, pruning=MedialAxisPruning())
    problem = contour_problem(surface, axis)
    rng = np.random.default_rng(1)
    depth = problem.depth(problem.initial_weights + rng.normal(0.0, 2.0, problem.nodes.count))
    objectives = problem.objectives(problem.initial_weights, depth=depth)
    v, f = surface.vertices, surface.faces
    assert np.allclose(problem.curvature(depth), isoline_quality.vertex_isoline_curvature(v, f, depth), rtol=1e-9,
                       atol=1e-12)
    assert objectives.kg == pytest.approx(isoline_quality.contour_curvature_objective(v, f, depth, problem.region),
                                          rel=1e-9)
    assert objectives.grad == pytest.approx(isoline_quality.gradient_objective(v, f, depth, problem.gradient_region),
                                            rel=1e-9, abs=1e-15)


def test_batched_objectives_match_one_by_one(rectangle):
    _, _, problem = rectangle
    rng = np.random.default_rng(4)
    W = problem.initial_weights + rng.normal(0.0, 3.0, (21, problem.nodes.count))  # 21: two chunks of 16
    one_by_one = np.array([problem.objectives(w).as_array() for w in W])
    assert np.allclose(problem.objectives_batch(W), one_by_one, rtol=1e-12, atol=1e-15)
    assert np.allclose(problem.depth_batch(W).T, [problem.depth(w) for w in W], rtol=1e-14, atol=1e-12)
    with pytest.raises(GeodesicError, match="node weights"):
        problem.objectives_batch(W[:, 1:])


def test_bad_input_is_named(rectangle):
    _, _, problem = rectangle
    with pytest.raises(GeodesicError, match="node weights"):
        problem.depth(np.zeros(problem.nodes.count + 1))
    with pytest.raises(GeodesicError, match="start"):
        optimise_contour(problem, start="flat", max_evaluations=5)


def test_persistent_peaks_ignore_round_off_bumps():
    surface = lobed_plate(65, lobes=1)
    x = surface.vertices[:, 0]
    two = np.exp(-((x - 60.0) / 20.0) ** 2) + np.exp(-((x - 180.0) / 20.0) ** 2)  # two ridges across the plate
    bumpy = two + 1e-2 * np.random.default_rng(0).uniform(size=len(x))
    assert persistent_peaks(surface.faces, two, 0.05) == 2
    assert persistent_peaks(surface.faces, bumpy, 0.05) == 2
    assert persistent_peaks(surface.faces, two, 2.0) == 1  # only the global maximum is that high
    assert isoline_quality.count_peaks(surface.faces, bumpy) > 2


def test_optimisation_removes_a_peak_of_a_two_lobed_plate():
    surface = lobed_plate(65, lobes=2)
    h = surface.mean_edge_length
    axis = medial_axis(surface, pruning=MedialAxisPruning())
    problem = contour_problem(surface, axis)
    assert persistent_peaks(surface.faces, problem.depth(problem.initial_weights), h) == 2
    result = optimise_contour(problem, max_evaluations=400, seed=0)
    assert result.evaluations == 400
    assert result.fitness < 0.1 * result.start_fitness
    assert result.objectives.top < 0.01 * result.start_objectives.top
    assert persistent_peaks(surface.faces, problem.depth(result.weights), h) == 1
    assert isinstance(result.objectives, ContourObjectives)


@pytest.mark.slow
def test_thesis_size_plate_three_peaks_to_one():
    # the time of this run (the 60 s bar) is reported in the README, not asserted: the machine is shared
    surface = lobed_plate()  # 16,641 vertices, 32,768 faces, as the thesis's Sec. 4.4.6 mesh
    assert (surface.n_vertices, len(surface.faces)) == (16641, 32768)
    h = surface.mean_edge_length
    axis = medial_axis(surface, pruning=MedialAxisPruning())
    problem = contour_problem(surface, axis)
    assert persistent_peaks(surface.faces, problem.depth(problem.initial_weights), h) == 3
    timer = StageTimer("test", quiet=True)
    result = optimise_contour(problem, weights=ObjectiveWeights(), max_evaluations=2000, seed=0, timer=timer)
    assert result.evaluations == 2000
    assert persistent_peaks(surface.faces, problem.depth(result.weights), h) == 1
    assert result.fitness < 0.05 * result.start_fitness
    # the axis-graph evaluation agrees with the geodesic solve of Eq. 4.4 at the result
    assert np.abs(problem.depth(result.weights, exact=True) - problem.depth(result.weights)).max() <= 0.05 * h


@pytest.mark.slow
def test_pareto_set_is_non_dominated_and_improves_each_objective():
    from spraytaichi.paths.contour_optimisation import pareto_contour

    surface = lobed_plate(33, lobes=2)
    axis = medial_axis(surface, pruning=MedialAxisPruning())
    problem = contour_problem(surface, axis)
    result = pareto_contour(problem, population=8, max_evaluations=200, seed=0)
    assert result.evaluations <= 200 and len(result.weights) == len(result.objectives) >= 2
    F = result.objectives
    for i in range(len(F)):
        dominated = np.all(F <= F[i], axis=1) & np.any(F < F[i], axis=1)
        assert not dominated.any()
    # the population starts around the distance weighting: each objective's best is at least as good as it
    # was there or close to it, and f_top (the start has two peaks) improves
    assert F[:, 1].min() < result.start_objectives[1]
    for row in (result.extremal(k) for k in range(4)):
        assert np.allclose(problem.objectives(result.weights[row]).as_array(), F[row], rtol=1e-12)
    assert 0 <= result.balanced() < len(F)


def test_an_isolated_axis_point_takes_the_nearest_node_weight(rectangle):
    _, axis, _ = rectangle
    extra = MedialAxis(np.vstack([axis.points, [[0.0, 5.0, 0.0]]]), np.append(axis.face, axis.face[0]),
                       np.vstack([axis.barycentric, axis.barycentric[:1]]), axis.edges,
                       np.append(axis.distance, 25.0), np.vstack([axis.pieces, axis.pieces[:1]]),
                       np.append(axis.separation, axis.separation[0]), axis.edge_face, axis.source,
                       face_vertices=axis.face_vertices)
    nodes = control_nodes(extra, tolerance=10.0)
    weights = np.arange(1.0, nodes.count + 1.0)
    nearest = np.argmin(np.linalg.norm(extra.points[nodes.point] - [0.0, 5.0, 0.0], axis=1))
    assert nodes.interpolate(weights)[-1] == weights[nearest]


def test_fixed_nodes_keep_their_weight(rectangle):
    surface, axis, _ = rectangle
    problem = contour_problem(surface, axis, fixed=[0])
    result = optimise_contour(problem, start="constant", max_evaluations=60, seed=1)
    assert result.weights[0] == problem.initial_weights[0]
    assert result.start_weights[1] == problem.initial_weights.max()
    assert result.evaluations <= 60 and result.fitness <= result.start_fitness
    with pytest.raises(GeodesicError, match="fixed"):
        contour_problem(surface, axis, fixed=[5])
