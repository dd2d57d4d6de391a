"""The MO-CMA-ES of paths.mo_cma_es on problems whose Pareto sets are known in closed form, and its
selection pieces against brute force."""

from __future__ import annotations

import itertools

import numpy as np
import pytest

from spraytaichi.errors import PathError
from spraytaichi.paths.mo_cma_es import (
    NonDominatedArchive,
    contributions_2d,
    crowding_distance,
    drop_least_contributors_2d,
    drop_least_contributors_sampled,
    hypervolume_2d,
    mo_cma_es,
    non_dominated_ranks,
    select,
)
from spraytaichi.robot.pareto import pareto_mask


def box_union_volume(F: np.ndarray, reference: np.ndarray) -> float:
    """Hypervolume of the rows of F (k, m) by inclusion-exclusion over all subsets (small k only)."""
    total = 0.0
    for size in range(1, len(F) + 1):
        for subset in itertools.combinations(range(len(F)), size):
            corner = F[list(subset)].max(axis=0)
            total += (-1) ** (size + 1) * np.prod(np.maximum(reference - corner, 0.0))
    return total


def dtlz2(X: np.ndarray, m: int) -> np.ndarray:
    """DTLZ2 (Deb et al. 2002) with m objectives on [0, 1]^n, points outside the box clipped into it and
    penalised by their squared distance in every objective: the Pareto front is the unit sphere's
    positive orthant, sum f_i^2 = 1, reached where x_m .. x_n = 0.5."""
    inside = np.clip(X, 0.0, 1.0)
    g = ((inside[:, m - 1:] - 0.5) ** 2).sum(axis=1)
    angle = inside[:, :m - 1] * np.pi / 2
    F = np.repeat((1.0 + g)[:, None], m, axis=1)
    for i in range(m):
        F[:, i] *= np.prod(np.cos(angle[:, :m - 1 - i]), axis=1)
        if i > 0:
            F[:, i] *= np.sin(angle[:, m - 1 - i])
    return F + ((X - inside) ** 2).sum(axis=1)[:, None]


def test_ranks_crowding_and_hypervolume_by_hand():
    F = np.array([[1.0, 4.0], [2.0, 2.0], [4.0, 1.0], [3.0, 3.0], [4.0, 4.0], [2.0, 2.0]])
    assert non_dominated_ranks(F).tolist() == [0, 0, 0, 1, 2, 0]
    front = F[:3]
    assert crowding_distance(front).tolist() == [np.inf, 2.0, np.inf]  # (4 - 1) / 3 + (4 - 1) / 3
    reference = np.array([5.0, 5.0])
    # staircase: 4 x 1 + 3 x 2 + 1 x 1 = 11 (2 columns of width 1, 2 and 1)
    assert hypervolume_2d(F, reference) == pytest.approx(1 * 1 + 2 * 3 + 1 * 4)
    assert hypervolume_2d(F, reference) == pytest.approx(box_union_volume(front, reference))
    exact = [box_union_volume(front, reference) - box_union_volume(np.delete(front, i, axis=0), reference)
             for i in range(3)]
    assert np.allclose(contributions_2d(front, reference), exact)


def test_sampled_contributions_drop_the_same_points_as_the_exact_ones():
    # a 2-D front with well separated contributions: the sampled greedy removal agrees with the exact one
    t = np.array([0.0, 0.05, 0.3, 0.34, 0.6, 0.9, 0.93, 1.0])
    F = np.column_stack([t, (1.0 - np.sqrt(t)) ** 2])
    reference = np.array([1.2, 1.2])
    exact = drop_least_contributors_2d(F, reference, 3)
    sampled = drop_least_contributors_sampled(F, reference, 3, np.random.default_rng(0), 200_000)
    assert sampled.tolist() == exact.tolist()
    # and in 3-D: a point just beside another (a 0.01 slab its own) goes first
    G = np.array([[0.0, 0.5, 0.5], [0.5, 0.0, 0.5], [0.5, 0.5, 0.0], [0.3, 0.3, 0.3], [0.29, 0.32, 0.32]])
    kept = drop_least_contributors_sampled(G, np.ones(3), 1, np.random.default_rng(1), 100_000)
    contributions = [box_union_volume(G, np.ones(3)) - box_union_volume(np.delete(G, i, axis=0), np.ones(3))
                     for i in range(5)]
    assert int(np.argmin(contributions)) == 4 and sorted(contributions)[1] > 3 * contributions[4]
    assert set(range(5)) - set(kept.tolist()) == {4}


def test_archive_keeps_exactly_the_non_dominated_points():
    rng = np.random.default_rng(2)
    archive = NonDominatedArchive(2, 3)
    X, F = rng.normal(size=(600, 2)), rng.random((600, 3))
    for start in range(0, 600, 50):
        archive.add(X[start:start + 50], F[start:start + 50])
    expected = pareto_mask(F)
    assert sorted(map(tuple, archive.F)) == sorted(map(tuple, F[expected]))


def test_select_fills_whole_fronts_first():
    F = np.array([[1.0, 3.0], [2.8, 2.8], [3.0, 1.0], [3.5, 3.5], [3.9, 3.9], [3.95, 3.95]])
    assert sorted(select(F, 4, reference=np.array([4.0, 4.0])).tolist()) == [0, 1, 2, 3]
    # reference (4, 4): the ends contribute 1.8 x 1, the middle 0.2 x 0.2: the middle goes
    assert sorted(select(F, 2, reference=np.array([4.0, 4.0])).tolist()) == [0, 2]
    assert sorted(select(F, 2, selection="crowding").tolist()) == [0, 2]  # the ends: infinite crowding
    with pytest.raises(PathError, match="selection"):
        select(F, 2, selection="random")


@pytest.mark.parametrize("selection", ["hypervolume", "crowding"])
def test_convex_quadratic_pair_reaches_the_segment(selection):
    # f1 = |x - a|^2, f2 = |x - b|^2: the Pareto set is the segment [a, b], the front
    # sqrt(f1) + sqrt(f2) = |a - b| = 2 from (0, 4) to (4, 0)
    a, b = np.zeros(5), np.array([2.0, 0.0, 0.0, 0.0, 0.0])

    def f(X):
        return np.column_stack([((X - a) ** 2).sum(axis=1), ((X - b) ** 2).sum(axis=1)])

    starts = np.random.default_rng(0).normal(1.0, 1.0, (20, 5))
    result = mo_cma_es(f, starts, 0.5, max_evaluations=4000, selection=selection, reference=np.array([5.0, 5.0]))
    assert result.evaluations == 4000 and result.generations == 199
    gap = np.sqrt(result.F).sum(axis=1) - 2.0
    assert gap.min() >= -1e-12  # nothing beats the front
    assert np.median(gap) < 0.05
    assert result.F[:, 0].min() < 0.02 and result.F[:, 1].min() < 0.02  # both ends reached
    if selection == "hypervolume":
        assert gap.max() < 0.03
        # at least as much area as 20 points evenly spaced along the segment
        t = np.linspace(0.0, 2.0, 20)
        even = np.column_stack([t ** 2, (2.0 - t) ** 2])
        assert hypervolume_2d(result.F, np.array([5.0, 5.0])) >= 0.998 * hypervolume_2d(even, np.array([5.0, 5.0]))
    # the archive holds every non-dominated evaluation, at least the final front's members
    assert len(result.archive_F) >= (non_dominated_ranks(result.F) == 0).sum()


def test_dtlz2_three_objectives_reaches_the_sphere():
    starts = np.random.default_rng(0).random((24, 7))
    result = mo_cma_es(lambda X: dtlz2(X, 3), starts, 0.2, max_evaluations=3000, reference=np.full(3, 2.0), seed=0,
                       samples=20_000)
    radius = np.linalg.norm(result.F, axis=1)
    assert radius.min() >= 1.0 - 1e-12
    assert np.median(radius) < 1.03 and np.quantile(radius, 0.9) < 1.05
    assert (result.F.max(axis=0) > 0.9).all()  # spread over the whole octant, not one corner
    assert (result.F.min(axis=0) < 0.05).all()


@pytest.mark.slow
def test_dtlz2_four_objectives_reaches_the_sphere():
    starts = np.random.default_rng(0).random((40, 8))
    result = mo_cma_es(lambda X: dtlz2(X, 4), starts, 0.2, max_evaluations=8000, reference=np.full(4, 2.0), seed=0)
    radius = np.linalg.norm(result.F, axis=1)
    assert radius.min() >= 1.0 - 1e-12
    assert np.median(radius) < 1.03 and np.quantile(radius, 0.9) < 1.05
    assert (result.F.max(axis=0) > 0.9).all() and (result.F.min(axis=0) < 0.05).all()


def test_bad_input_is_named():
    f = lambda X: np.column_stack([X[:, 0], -X[:, 0]])  # noqa: E731
    with pytest.raises(PathError, match="population of at least 2"):
        mo_cma_es(f, np.zeros((1, 2)), 1.0, max_evaluations=10)
    with pytest.raises(PathError, match="max_evaluations"):
        mo_cma_es(f, np.zeros((4, 2)), 1.0, max_evaluations=3)
    with pytest.raises(PathError, match="sigma"):
        mo_cma_es(f, np.zeros((4, 2)), 0.0, max_evaluations=10)
