"""A flat plate like the thesis's test part of Sec. 4.4.6 (Fig. 3.7 (c)-(d), 16,641 vertices / 32,768 faces).

The thesis's mesh size is a 129 x 129 vertex grid; `lobed_plate` maps such a grid onto a plate z = 0
whose outline is
- a straight bottom edge of length `length` with two sharp corners (`corner_deg`, default 60 degrees),
- two straight sides leaning inwards from them,
- a top edge y = h(s), s in [0, 1] along it, h(s) = base + bulge sin(pi s) - lobe cos(2 pi lobes s): one
  convex arc (the bulge) with `lobes` convex lobes and the concave necks between them.
The inscribed-circle radius, the boundary distance on the medial axis, has a local maximum in each lobe
(three peaks by default) and the axis runs close to the contour into the two sharp corners.
"""

from __future__ import annotations

import math

import numpy as np

from ..errors import MeshError
from .mesh import Surface


def lobed_plate(n: int = 129, *, length: float = 240.0, base: float = 45.0, bulge: float = 15.0,
                lobe: float = 12.0, lobes: int = 3, corner_deg: float = 60.0) -> Surface:
    """The plate of the module docstring as an n x n vertex grid ((n - 1)^2 quads, two triangles each).

    length, base, bulge, lobe: mm; corner_deg: the angle of the two bottom corners. MeshError for
    sizes that fold the grid.
    """
    if n < 3 or not 0.0 < corner_deg < 90.0 or length <= 0 or lobes < 1:
        raise MeshError(f"lobed_plate needs n >= 3, 0 < corner_deg < 90, length > 0, lobes >= 1; got "
                            f"n={n}, corner_deg={corner_deg}, length={length}, lobes={lobes}")
    s = np.linspace(0.0, 1.0, n)
    height = base + bulge * np.sin(math.pi * s) - lobe * np.cos(2.0 * math.pi * lobes * s)  # (n,) top edge
    if height.min() <= 0:
        raise MeshError(f"lobed_plate: the top edge dips below the bottom (min height {height.min():.3g} mm)")
    lean = 1.0 / math.tan(math.radians(corner_deg))
    if (height[0] + height[-1]) * lean >= length:
        raise MeshError("lobed_plate: the sides lean so far that they cross")
    u, v = np.meshgrid(s, s, indexing="ij")  # u along the bottom, v upwards
    left = v * height[0] * lean
    right = length - v * height[-1] * lean
    x = left + u * (right - left)
    y = v * height[:, None]
    vertices = np.column_stack([x.ravel(), y.ravel(), np.zeros(n * n)])
    index = np.arange(n * n).reshape(n, n)
    a, b = index[:-1, :-1].ravel(), index[1:, :-1].ravel()
    c, d = index[1:, 1:].ravel(), index[:-1, 1:].ravel()
    # alternate the diagonal so the grid has no preferred direction
    flip = ((np.arange(n - 1)[:, None] + np.arange(n - 1)[None, :]) % 2 == 1).ravel()
    first = np.where(flip[:, None], np.column_stack([a, b, d]), np.column_stack([a, b, c]))
    second = np.where(flip[:, None], np.column_stack([b, c, d]), np.column_stack([a, c, d]))
    return Surface(vertices, np.concatenate([first, second]), name="lobed_plate")
