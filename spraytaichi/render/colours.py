"""Colours of the off-screen pictures: field ranges, colour maps, Lambert shading.

Shading is baked into the vertex colours (the renderer draws them unlit): a lit colour is at most
1 - AMBIENT_SHADE = 40 % darker than the colour of the bar.
"""

from __future__ import annotations

import numpy as np

from spraytaichi.errors import RenderError

AMBIENT_SHADE = 0.6


def field_range(values, symmetric, vmin, vmax):
    """Colour range (lo, hi) floats with lo < hi for values (n,).

    symmetric=True: [-a, a] with a = max|value|, or a = the largest of |vmin|, |vmax| when either is
    given (a = 1 for an all-zero field). symmetric=False: [min, max] with vmin / vmax replacing either
    end; a one-value range is widened by 1 % of the value (at least 1e-12) on both sides.
    """
    if symmetric:
        given = [abs(float(v)) for v in (vmin, vmax) if v is not None]
        a = max(given) if given else float(np.max(np.abs(values)))
        if a <= 0.0:
            a = 1.0
        return -a, a
    lo = float(np.min(values)) if vmin is None else float(vmin)
    hi = float(np.max(values)) if vmax is None else float(vmax)
    if hi < lo:
        raise RenderError(f"colour range is empty: vmin {lo} > vmax {hi}")
    if hi == lo:
        pad = max(abs(lo) * 0.01, 1e-12)
        lo, hi = lo - pad, hi + pad
    return lo, hi


def colormap(name):
    """The matplotlib colour map called name, or RenderError."""
    import matplotlib

    try:
        return matplotlib.colormaps[name]
    except KeyError:
        raise RenderError(f"unknown matplotlib colour map {name!r}") from None


def values_to_colors(values, cmap, lo, hi):
    """RGB colours (n, 3) in [0, 1] for values (n,) mapped linearly from [lo, hi] onto cmap (clipped)."""
    scaled = np.clip((np.asarray(values, dtype=np.float64) - lo) / (hi - lo), 0.0, 1.0)
    return colormap(cmap)(scaled)[:, :3]


def shade_colors(colors, normals, light):
    """Colours (n, 3) darkened by two-sided Lambert shading: factor AMBIENT_SHADE..1 from |normal . light|.

    normals (n, 3) unit (zero rows stay unshaded), light (3,) unit direction towards the light.
    """
    facing = np.abs(normals @ light)
    facing[np.linalg.norm(normals, axis=1) < 0.5] = 1.0
    factor = AMBIENT_SHADE + (1.0 - AMBIENT_SHADE) * facing
    return colors * factor[:, None]


def sphere_shade(unit_vertices, light):
    """One-sided Lambert factors (q,) in AMBIENT_SHADE..1 of unit-sphere vertices (q, 3) lit from light (3,)."""
    return AMBIENT_SHADE + (1.0 - AMBIENT_SHADE) * np.clip(unit_vertices @ light, 0.0, 1.0)


def extend_kind(values, lo, hi):
    """matplotlib colour-bar 'extend' keyword (str) for values (n,): which ends fall outside [lo, hi]."""
    below, above = bool(np.min(values) < lo), bool(np.max(values) > hi)
    return {(False, False): "neither", (True, False): "min", (False, True): "max", (True, True): "both"}[
        (below, above)
    ]
