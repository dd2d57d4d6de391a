"""Spray weights for the parts of a path beside the part, chosen by the coverage the part already gets.

The boundary band of a spray path is coated by three things at once: the isolines themselves, their
overruns past the rim and the edge passes beside the part (`patterns.open_side_passes`). Where the
isolines meet the rim at a shallow angle, or where the passes of two arms of a V meet, these overlap and
the rim gets up to twice its coating; where passes are cut short it gets too little. The thesis leaves
this band out of its evaluation and says the data there are "extrapolated from the relevant region"
(Sec. 3.6.3); a real part needs the band coated too.

`blend_weights` treats the off-surface points of the path (overruns and edge passes) as pieces of about
piece_mm of path each and chooses one spray weight per piece, w in [0, WEIGHT_MAX], so that the coating
of the whole path - the fixed on-surface part plus w times each piece's own coating, from one deposition
of the path's guns - is nearest the target in the area-weighted least-squares sense (a bounded, slightly
damped linear least-squares problem). A weight scales the spray per unit length: the gun runs at
speed / w over the piece, so a speed range [low, high] the path must keep to (its speed limits, or a
range around its own speeds on the part) bounds each piece's weight to [max(WEIGHT_DROP, v_max / high),
min(WEIGHT_MAX, v_min / low)] over its own speeds v (`speed_weight_bounds`), or 0: switched off (the gun
is off there: `apply_blend` removes their points and splits the segment). Pieces whose unbounded
solution falls below their lower bound are switched off or raised to it, whichever the objective
prefers, and the rest are solved again within their bounds (`solve_weights`).

`separate_pieces` first puts a copy of a point between every two consecutive points of one segment that
belong to different pieces (or to a piece and the part), so that every move of non-zero length lies in
one piece or on the part: the linear model is then exact (a piece's guns all spray w times as long).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp

from ..errors import PathError
from .patterns import SurfacePath

WEIGHT_MAX = 2.0  # at most twice the spray per unit length (half the speed) beside the part
WEIGHT_DROP = 0.15  # a piece asked for less than this is switched off
REGULARISATION = 1e-2  # the pull of each weight towards 1 (see solve_weights)


@dataclass
class BlendResult:
    """piece (k,) int64: each path point's piece (-1 for points on the surface); weight (p,): each piece's
    spray weight (0 for pieces switched off); predicted (n,) mm: the coating the linear model expects."""

    piece: np.ndarray
    weight: np.ndarray
    predicted: np.ndarray

    @property
    def n_pieces(self) -> int:
        return len(self.weight)

    @property
    def n_off(self) -> int:
        return int((self.weight == 0).sum())


def off_part_pieces(path: SurfacePath, piece_mm: float) -> np.ndarray:
    """(k,) int64: runs of consecutive off-surface points of one segment cut into pieces of about
    piece_mm of arc length, numbered 0, 1, ...; -1 for points on the surface."""
    if not (np.isfinite(piece_mm) and piece_mm > 0):
        raise PathError(f"the blend piece length must be a positive number of mm, got {piece_mm}")
    off = ~np.asarray(path.on_surface, dtype=bool)
    step = np.r_[0.0, np.linalg.norm(np.diff(path.points, axis=0), axis=1)]
    new_run = off & ~np.r_[False, off[:-1] & (path.segment[1:] == path.segment[:-1])]
    piece = np.full(len(path), -1, dtype=np.int64)
    number, travelled = -1, 0.0
    for row in np.flatnonzero(off):
        travelled += step[row]
        if new_run[row] or travelled >= piece_mm:
            number, travelled = number + 1, 0.0
        piece[row] = number
    return piece


def separate_pieces(path: SurfacePath, piece: np.ndarray) -> tuple[SurfacePath, np.ndarray]:
    """The path with a copy of a point inserted in every move of a segment whose ends belong to
    different pieces (piece (k,), -1 on the part), and the pieces (k',) of the new rows.

    The copy is of the move's start, given to the end's piece (or, where the move ends on the part, of the
    end, given to the start's piece), and is off the surface: the move of non-zero length is then the
    piece's alone, and the zero-length move beside it sprays nothing.
    """
    same_segment = path.segment[1:] == path.segment[:-1]
    starts = np.flatnonzero(same_segment & (piece[1:] != piece[:-1]))  # moves starts -> starts + 1
    copy_of = np.where(piece[starts + 1] >= 0, starts, starts + 1)
    copy_piece = np.where(piece[starts + 1] >= 0, piece[starts + 1], piece[starts])
    # row order: every original row, and after row `start` its copy
    rows = np.concatenate([np.arange(len(path)), copy_of])
    key = np.concatenate([np.arange(len(path)) * 2.0, starts * 2.0 + 1.0])
    order = np.argsort(key, kind="stable")
    result = path.take(rows[order])
    result.on_surface = np.concatenate([path.on_surface, np.zeros(len(starts), dtype=bool)])[order]
    return result, np.concatenate([piece, copy_piece])[order]


def gun_pieces(piece: np.ndarray, gun_row: np.ndarray) -> np.ndarray:
    """(g,) the piece each simulated gun sprays for (-1: the part's own path), from the pieces (k,) of a
    path made by separate_pieces and each gun's move start row gun_row (g,) (spray_path.gun_samples): a
    move of non-zero length there has one piece at both ends (a zero-length join sprays for no time)."""
    start, end = piece[gun_row], piece[gun_row + 1]
    return np.where(start >= 0, start, end)


def speed_weight_bounds(piece: np.ndarray, speed: np.ndarray, low_mm_s, high_mm_s) -> tuple[np.ndarray, np.ndarray]:
    """Per piece the weights (lower (p,), upper (p,)) that keep the gun inside [low_mm_s, high_mm_s] over it.

    piece (k,): each point's piece (-1 on the part); speed (k,) mm/s: the path's own gun speed at each
    point (at weight 1); low_mm_s, high_mm_s: the range, one number each or one per point (k,) (a robot's
    limit along the path). A weight w runs the gun at speed / w, so a piece may take w in
    [max(WEIGHT_DROP, max speed / high), min(WEIGHT_MAX, min speed / low)] over its points, or 0 (the gun
    off). Where the range asks for a slower gun than WEIGHT_MAX allows (a robot that must slow down
    there), the upper bound yields to the lower: the piece runs as fast as the range lets it, or is off.
    A piece whose interval is still empty (its own speeds span more than the range) can only be off.
    """
    low = np.broadcast_to(np.asarray(low_mm_s, dtype=np.float64), speed.shape)
    high = np.broadcast_to(np.asarray(high_mm_s, dtype=np.float64), speed.shape)
    if not (np.isfinite(low).all() and (low > 0).all() and (high >= low).all() and not np.isnan(high).any()):
        raise PathError(f"the blend's speed range must be [low, high] mm/s with 0 < low <= high, got "
                        f"[{low.min()}, {high.min()}] at the lowest")
    count = int(piece.max()) + 1 if len(piece) else 0
    rows = np.flatnonzero(piece >= 0)
    lower = np.full(count, WEIGHT_DROP)
    slowest = np.full(count, np.inf)  # the largest weight the range's low end allows
    np.maximum.at(lower, piece[rows], speed[rows] / high[rows])
    np.minimum.at(slowest, piece[rows], speed[rows] / low[rows])
    upper = np.maximum(np.minimum(WEIGHT_MAX, slowest), np.minimum(lower, slowest))
    return lower, upper


def on_part_speed_range(path: SurfacePath, speed: np.ndarray) -> tuple[float, float]:
    """(min, max) mm/s of the gun speeds speed (k,) at the points of path on the part that spray: where
    the path has no speed limits of its own, the blend's speeds beside the part stay within a factor
    of these (the robot runs them on the part, so it can run them beside it)."""
    impact = path.impact_move
    sprays = np.r_[impact, False] | np.r_[False, impact]
    on = np.asarray(path.on_surface, dtype=bool) & sprays
    if not on.any():
        raise PathError("the path sprays no point on the part; the rim blend has no speed range to keep to")
    return float(speed[on].min()), float(speed[on].max())


def blend_weights(piece: np.ndarray, pair_sample: np.ndarray, pair_piece: np.ndarray, pair_height: np.ndarray,
                  fixed: np.ndarray, target: np.ndarray, areas: np.ndarray, lower: np.ndarray | None = None,
                  upper: np.ndarray | None = None) -> BlendResult:
    """The spray weights of the pieces piece (k,) of a path made by separate_pieces (module docstring).

    pair_sample, pair_piece (P,): the (vertex, piece) of each depositing pair of a gun beside the part;
    pair_height (P,) mm: what the pair deposits at weight 1 (flow * flux * time); fixed (n,) mm: the
    coating of the guns on the part; target (n,) mm and areas (n,) mm^2 at the vertices; lower, upper
    (p,): each piece's weights when on (speed_weight_bounds; default [WEIGHT_DROP, WEIGHT_MAX]).
    """
    n = len(target)
    count = int(piece.max()) + 1
    if count == 0:
        return BlendResult(piece, np.zeros(0), np.asarray(fixed, dtype=np.float64).copy())
    matrix = sp.csr_matrix((pair_height, (pair_sample, pair_piece)), shape=(n, count))  # duplicates are summed
    weight = solve_weights(matrix, fixed, target, areas, lower, upper)
    return BlendResult(piece, weight, fixed + matrix @ weight)


def solve_weights(matrix: sp.csr_matrix, fixed: np.ndarray, target: np.ndarray, areas: np.ndarray,
                  lower: np.ndarray | None = None, upper: np.ndarray | None = None) -> np.ndarray:
    """min sum_v areas_v (fixed_v + (matrix w)_v - target_v)^2 + lambda |w - 1|^2 over w (p,) with each
    w_j either 0 (switched off) or in [lower_j, upper_j] (default [WEIGHT_DROP, WEIGHT_MAX]); lambda =
    REGULARISATION times the mean squared column norm of the pieces that deposit (neighbouring passes
    beside the part are nearly parallel, so the problem alone is ill-conditioned; the term keeps a piece
    at its full spray unless the coating asks otherwise).

    First the box [0, upper]; each piece that comes out below its lower bound is then switched off or
    raised to the bound, whichever lowers the objective more (one piece after another, smallest first,
    each with the others as they stand), and the pieces left on are solved again in [lower, upper]. Only
    the vertices some piece reaches enter the problem."""
    count = matrix.shape[1]
    lower = np.full(count, WEIGHT_DROP) if lower is None else np.maximum(np.asarray(lower, dtype=np.float64), 0.0)
    upper = np.full(count, WEIGHT_MAX) if upper is None else np.asarray(upper, dtype=np.float64)
    reached = np.flatnonzero(np.asarray(abs(matrix).sum(axis=1)).ravel() > 0)
    scale = np.sqrt(areas[reached])
    a = sp.csr_matrix(matrix[reached].multiply(scale[:, None]))
    b = (target[reached] - fixed[reached]) * scale
    gram, rhs = (a.T @ a).toarray(), a.T @ b  # the normal equations A^T A w = A^T b
    weight = np.zeros(count)
    # a piece that deposits nothing, or whose bounds leave no weight, keeps weight 0
    columns = np.flatnonzero((np.diag(gram) > 0) & (upper >= lower) & (upper > 0))
    if len(columns) == 0:
        return weight
    damping = REGULARISATION * np.mean(np.diag(gram)[columns])
    # |A w - b|^2 + damping |w - 1|^2 = w^T (A^T A + damping I) w - 2 (A^T b + damping 1)^T w + const
    system = gram[np.ix_(columns, columns)] + damping * np.eye(len(columns))
    linear = rhs[columns] + damping
    solution = box_quadratic_minimum(system, linear, np.zeros(len(columns)), upper[columns])
    keep = round_low_weights(system, linear, solution, lower[columns]) > 0
    if keep.any():
        inner = np.ix_(keep, keep)
        # the pieces switched off contribute system[keep, off] @ 0: nothing
        weight[columns[keep]] = box_quadratic_minimum(system[inner], linear[keep], lower[columns][keep],
                                                      upper[columns][keep])
    return weight


def round_low_weights(system: np.ndarray, linear: np.ndarray, weight: np.ndarray, lower: np.ndarray) -> np.ndarray:
    """weight (p,) with each entry below its lower bound lower (p,) set to 0 or to that bound, whichever
    gives the smaller 1/2 w^T system w - linear^T w with the other entries as they stand (entries in
    increasing order, each decision kept for the next)."""
    weight = weight.copy()
    gradient = system @ weight - linear
    for j in np.flatnonzero(weight < lower)[np.argsort(weight[weight < lower], kind="stable")]:
        change = np.array([-weight[j], lower[j] - weight[j]])  # to 0, to the bound
        gain = change * gradient[j] + 0.5 * system[j, j] * change ** 2
        step = change[int(np.argmin(gain))]
        weight[j] += step
        gradient += system[:, j] * step
    return weight


def box_quadratic_minimum(matrix: np.ndarray, rhs: np.ndarray, lower: np.ndarray, upper: np.ndarray,
                          tolerance: float = 1e-7, max_steps: int = 20000) -> np.ndarray:
    """argmin 1/2 w^T M w - rhs^T w over w in [lower, upper] (p,) for a positive definite M (p, p):
    accelerated projected gradient (FISTA with restarts), from w = 1 clipped to the box, until no weight
    moves by more than tolerance (relative to the largest upper bound) in a step. A few hundred
    matrix-vector products for the blend's problems, where a dense least-squares solver spends seconds
    in threaded BLAS calls on a loaded machine."""
    lipschitz = float(np.abs(matrix).sum(axis=1).max())  # >= the largest eigenvalue (Gershgorin)
    limit = tolerance * max(float(np.max(upper)), 1e-12)
    weight = np.clip(np.ones(len(rhs)), lower, upper)
    previous, momentum = weight.copy(), 1.0
    look = weight.copy()
    for _ in range(max_steps):
        step = np.clip(look - (matrix @ look - rhs) / lipschitz, lower, upper)
        if np.abs(step - weight).max() <= limit:
            return step
        previous, weight = weight, step
        following = 0.5 * (1.0 + np.sqrt(1.0 + 4.0 * momentum ** 2))
        look = weight + (momentum - 1.0) / following * (weight - previous)
        momentum = following
        if np.dot(weight - previous, matrix @ weight - rhs) > 0:  # the objective went up: restart the momentum
            look, momentum = weight.copy(), 1.0
    return weight


def apply_blend(path: SurfacePath, blend: BlendResult) -> SurfacePath:
    """The path with each off-surface point's spray weight multiplied by its piece's weight; points of
    pieces switched off are removed, and a segment is split where points were removed from it (the gun
    is off over the gap)."""
    weight = np.ones(len(path))
    off = blend.piece >= 0
    weight[off] = blend.weight[blend.piece[off]]
    keep = weight > 0
    # a new segment starts where the segment changes or a removed point comes just before
    starts = np.r_[True, (path.segment[1:] != path.segment[:-1]) | ~keep[:-1]]
    result = path.take(np.flatnonzero(keep))
    result.segment = (np.cumsum(starts) - 1)[keep]
    result.spray_weight = path.spray_weight[keep] * weight[keep]
    return result


__all__ = ["BlendResult", "REGULARISATION", "WEIGHT_DROP", "WEIGHT_MAX", "apply_blend", "blend_weights",
           "box_quadratic_minimum", "gun_pieces", "off_part_pieces", "on_part_speed_range", "round_low_weights",
           "separate_pieces", "solve_weights", "speed_weight_bounds"]
