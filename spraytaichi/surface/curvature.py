"""Per-vertex curvature tensors (thesis Sec. 3.5.1).

The principal curvatures and directions come from libigl's `principal_curvature` (a quadric fitted to
the k-ring of each vertex, Panozzo et al. 2010), a well-kept implementation of the local surface
fitting the thesis names as one way to get the tensor on a mesh. This module fixes the conventions:

- Sign: curvature is positive where the surface bends away from the side its vertex normals point to
  (convex seen from the normal side, e.g. a sphere with outward normals has k = +1/R), negative where
  it is concave (the inside of a sphere with normals towards the centre has k = -1/R). A ball-end tool
  on the normal side fits into a concave region only if -k <= 1 / r_tool.
- libigl measures the sign against the normals of the face winding; where the project's vertex
  normals (Surface.vertex_normals, e.g. the exact normals of a parametric shape) point the other way
  the signs are flipped, so the convention above holds against Surface.vertex_normals.
- k1 >= k2; d1, d2 are unit, orthogonal to each other and to the vertex normal (the libigl directions
  projected onto the tangent plane of Surface.vertex_normals and re-orthogonalised).
- The tensor K_v = k1 d1 d1^T + k2 d2 d2^T (3x3, acting on the tangent plane, zero along the normal)
  gives the normal curvature t^T K_v t of a unit tangent t (Eq. 3.2).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..errors import MeshError
from . import operators


@dataclass
class CurvatureTensors:
    """Principal curvatures k1 >= k2 (n,) 1/mm, unit principal directions d1, d2 (n, 3), unit normals
    (n, 3) the sign refers to (see module docstring)."""

    k1: np.ndarray
    k2: np.ndarray
    d1: np.ndarray
    d2: np.ndarray
    normals: np.ndarray

    @property
    def tensor(self) -> np.ndarray:
        """K_v = k1 d1 d1^T + k2 d2 d2^T, (n, 3, 3)."""
        return (self.k1[:, None, None] * np.einsum("ni,nj->nij", self.d1, self.d1)
                + self.k2[:, None, None] * np.einsum("ni,nj->nij", self.d2, self.d2))

    def normal_curvature(self, directions: np.ndarray) -> np.ndarray:
        """Eq. 3.2: k1 cos^2 + k2 sin^2 of the angle to d1, for tangent directions (n, 3) (normalised
        after removing their normal part)."""
        t = directions - np.einsum("ni,ni->n", directions, self.normals)[:, None] * self.normals
        t = t / np.maximum(np.linalg.norm(t, axis=1, keepdims=True), 1e-300)
        cos = np.einsum("ni,ni->n", t, self.d1)
        sin = np.einsum("ni,ni->n", t, self.d2)
        return self.k1 * cos * cos + self.k2 * sin * sin


def curvature_tensors(surface, ring: int = 2) -> CurvatureTensors:
    """The curvature tensor of every vertex of a Surface (see module docstring).

    ring: the k-ring of each vertex the quadric is fitted to (libigl's `radius` with useKring, at
    least 2); larger rings smooth noise but flatten features narrower than about ring edge lengths
    (on the die part's 16 mm fillets at 2 mm edges: ring 2 gives 1/15.6 mm, ring 5 1/14.9 mm).
    """
    import igl

    if not (isinstance(ring, int) and ring >= 2):
        raise MeshError(f"curvature ring must be an integer >= 2, got {ring!r}")
    vertices, faces = surface.vertices, surface.faces
    d1, d2, k1, k2, bad = igl.principal_curvature(vertices, faces, ring, True)
    d1, d2, k1, k2 = (np.asarray(a, dtype=np.float64) for a in (d1, d2, k1, k2))
    if len(bad) or not (np.isfinite(k1).all() and np.isfinite(k2).all()):
        count = max(len(bad), int((~np.isfinite(k1 + k2)).sum()))
        raise MeshError(f"{surface.name}: the curvature fit failed at {count} vertices (too few neighbours; "
                        "a mesh with isolated faces or a very coarse part?)")
    normals = surface.vertex_normals
    # libigl's sign refers to the winding's normals; flip where the project's normals disagree.
    winding = operators.vertex_normals(vertices, faces)
    flip = np.einsum("ni,ni->n", winding, normals) < 0.0
    k1, k2 = np.where(flip, -k2, k1), np.where(flip, -k1, k2)
    d1, d2 = np.where(flip[:, None], d2, d1), np.where(flip[:, None], d1, d2)
    # Tangent frame against the project's normals: d1 projected, d2 = n x d1 (the same line as libigl's
    # d2 up to sign, since d1, d2 and the fit's normal are orthogonal).
    d1 = d1 - np.einsum("ni,ni->n", d1, normals)[:, None] * normals
    length = np.linalg.norm(d1, axis=1, keepdims=True)
    degenerate = length[:, 0] < 1e-9
    if degenerate.any():  # d1 along the normal cannot happen for a sane fit; take any tangent
        helper = np.where(np.abs(normals[:, :1]) < 0.9, [[1.0, 0.0, 0.0]], [[0.0, 1.0, 0.0]])
        d1 = np.where(degenerate[:, None], np.cross(normals, helper), d1)
        length = np.linalg.norm(d1, axis=1, keepdims=True)
    d1 = d1 / length
    d2 = np.cross(normals, d1)
    return CurvatureTensors(k1=k1, k2=k2, d1=d1, d2=d2, normals=normals)


__all__ = ["CurvatureTensors", "curvature_tensors"]
