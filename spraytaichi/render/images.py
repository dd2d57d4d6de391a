"""Off-screen pictures of scalar fields on a triangle mesh: the public entry point `render_vertex_field`.

`render_vertex_field` colours a mesh per vertex with a matplotlib colour map (a diverging map centred at
zero for coating errors), optionally adds spheres at points (spray guns coloured by spray time) and
polylines (paths), frames everything with an automatic camera, renders the 3-D view with open3d's
OffscreenRenderer on a white background and composes the final PNG with matplotlib: the picture, a
title, a colour bar for the field and, when points carry values, a second colour bar for them.

The parts live in their own modules: checks (input arrays), colours (ranges, colour maps, shading),
normals, camera, glyphs (spheres, outline), open3d_picture (the 3-D picture), offscreen (the
renderer's life cycle and its child-process probe) and compose (the PNG). open3d is imported inside
functions only, so importing this module is cheap.
"""

from __future__ import annotations

import numpy as np

from .camera import default_view_direction, fit_camera
from .checks import check_field_mesh, check_image_size, check_points, check_polylines, check_view_direction
from .colours import extend_kind, field_range, shade_colors, value_summary, values_to_colors
from .compose import compose_png, figure_layout
from .glyphs import boundary_edge_polylines, merged_spheres
from .normals import area_weighted_vertex_normals
from .open3d_picture import render_picture

POINT_RADIUS_FRACTION = 0.006
POINT_COLOR = (0.25, 0.25, 0.25)
BOUNDARY_COLOR = (0.35, 0.35, 0.35)


def render_vertex_field(
    vertices,
    faces,
    vertex_values,
    out_png,
    *,
    title: str,
    colorbar_label: str,
    cmap: str = "RdBu_r",
    symmetric: bool = True,
    vmin: float | None = None,
    vmax: float | None = None,
    points=None,
    point_values=None,
    point_cmap: str = "viridis",
    point_label: str | None = None,
    point_radius_mm: float | None = None,
    polylines=None,
    polyline_color=(0.1, 0.1, 0.1),
    view_direction=None,
    width_px: int = 1200,
    height_px: int = 900,
) -> dict:
    """Render a per-vertex field on a mesh into a PNG with title and colour bar(s).

    vertices (n, 3) float mm; faces (m, 3) int; vertex_values (n,) float.
    Colour range: symmetric=True gives [-a, a] with a = max|value| (or a = the largest of |vmin|, |vmax|
    when either is given); symmetric=False gives [min, max] with vmin / vmax replacing either end.
    points (k, 3) float mm drawn as spheres of radius point_radius_mm (default 0.6 % of the bounding-box
    diagonal of mesh and points), coloured by point_values (k,) with point_cmap and a second colour bar
    labelled point_label (dark grey spheres and no second bar when point_values is None).
    polylines: list of (k_i, 3) float mm arrays drawn as lines of colour polyline_color (RGB in [0, 1]).
    view_direction (3,): direction from the scene towards the camera; default: the area-weighted mean
    face normal tilted by 35 degrees.
    Returns {"path": str, "range": [lo, hi], "width_px": int, "height_px": int}.
    Raises RenderError for bad input arrays or when open3d cannot render.
    """
    vertices, faces, vertex_values = check_field_mesh(vertices, faces, vertex_values)
    points, point_values = check_points(points, point_values)
    polylines = check_polylines(polylines)
    width_px, height_px = check_image_size(width_px, height_px)
    lo, hi = field_range(vertex_values, symmetric, vmin, vmax)

    all_points = _stack_points(vertices, points, polylines)
    diagonal = float(np.linalg.norm(all_points.max(axis=0) - all_points.min(axis=0)))
    if point_radius_mm is None:
        point_radius_mm = POINT_RADIUS_FRACTION * max(diagonal, 1e-9)
    if view_direction is None:
        view_direction = default_view_direction(vertices, faces)
    else:
        view_direction = check_view_direction(view_direction)

    layout = figure_layout(width_px, height_px)
    image_w, image_h = layout["image_size_px"]
    radii = np.zeros(len(all_points))
    if points is not None:
        radii[len(vertices) : len(vertices) + len(points)] = point_radius_mm
    camera = fit_camera(all_points, radii, view_direction, image_w / image_h)

    mesh_colors = values_to_colors(vertex_values, cmap, lo, hi)
    mesh_colors = shade_colors(mesh_colors, area_weighted_vertex_normals(vertices, faces), camera["light"])
    point_range = None
    sphere_mesh = None
    if points is not None:
        if point_values is None:
            point_colors = np.tile(np.array(POINT_COLOR), (len(points), 1))
        else:
            point_range = field_range(point_values, False, None, None)
            point_colors = values_to_colors(point_values, point_cmap, *point_range)
        sphere_mesh = merged_spheres(points, point_radius_mm, point_colors, camera["light"])
    line_sets = [(boundary_edge_polylines(vertices, faces), BOUNDARY_COLOR, 1.5)]
    if polylines:
        line_sets.append((polylines, tuple(float(c) for c in polyline_color), 2.5))

    picture = render_picture((vertices, faces, mesh_colors), sphere_mesh, line_sets, camera, image_w, image_h)
    compose_png(
        out_png,
        picture,
        layout,
        title=title,
        subtitle=value_summary(vertex_values),
        field=(cmap, lo, hi, colorbar_label, extend_kind(vertex_values, lo, hi)),
        point_bar=None
        if point_range is None
        else (point_cmap, point_range[0], point_range[1], point_label or "point value", "neither"),
    )
    return {"path": str(out_png), "range": [float(lo), float(hi)], "width_px": width_px, "height_px": height_px}


def _stack_points(vertices, points, polylines):
    """All positions to frame, (n + k + sum k_i, 3): mesh vertices, then points, then polyline points."""
    parts = [vertices]
    if points is not None:
        parts.append(points)
    parts.extend(polylines)
    return np.vstack(parts)
