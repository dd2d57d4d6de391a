"""Sampling designs over the 5-D placement, and the two sampling methods (thesis Sec. 5.5.2-5.5.3).

- HEALPix directions (N_side = 2: 48 equal-area directions; `healpix_directions` computes the pixel
  centres from the closed-form ring scheme) and uniform directions on a cap;
- Latin hypercubes: over the translation with the base axis uniform on the allowed cap
  (`latin_hypercube`), and over all five coordinates (`latin_hypercube_placements`);
- the Box-Behnken design of the response-surface descent;
- regular sampling: positions (the reduced grid) x directions.
"""

from __future__ import annotations

import itertools
import math
import time

import numpy as np

from .method_result import BatchObjective, EvaluationTracker, MethodResult
from .placement_chart import tilts_from_directions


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


def uniform_cap_directions(n: int, max_tilt: float, rng: np.random.Generator) -> np.ndarray:
    """n unit vectors (n, 3) uniform on the cap of angle max_tilt around +z (uniform z, uniform azimuth)."""
    z = rng.uniform(math.cos(max_tilt), 1.0, n)
    phi = rng.uniform(0.0, 2.0 * math.pi, n)
    r = np.sqrt(np.clip(1.0 - z * z, 0.0, None))
    return np.column_stack([r * np.cos(phi), r * np.sin(phi), z])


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


def _in_batches(track: EvaluationTracker, X: np.ndarray, batch: int, progress=None, every_s: float = 30.0) -> None:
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
    track = EvaluationTracker(f)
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
    track = EvaluationTracker(f)
    _in_batches(track, X, batch)
    return track.result("LHS", f"{n} samples")
