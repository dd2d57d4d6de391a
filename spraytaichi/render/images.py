"""Off-screen pictures of scalar fields on a triangle mesh: the public entry point `render_vertex_field`.

`render_vertex_field` colours a mesh per vertex with a matplotlib colour map (a diverging map centred at
zero for coating errors), optionally adds spheres at points (spray guns coloured by spray time) and
polylines (paths), frames everything with an automatic camera, renders the 3-D view with open3d's
OffscreenRenderer on a white background and composes the final PNG with matplotlib: the picture, a
title, a subtitle with the field's numbers and units, a colour bar for the field and, when points carry
other values, a second colour bar for them, and a scale bar in mm.

A field with one value gets a legend line ("spray time 0.002 s at every gun") instead of a colour bar;
a field of categories (e.g. workpiece / arm at pose i) gets one legend entry per category.

The parts live in their own modules: checks (input arrays), colours (ranges, colour maps, shading),
legend (subtitles, legend lines, scale-bar lengths), normals, camera, glyphs (spheres, outline),
open3d_picture (the 3-D picture), offscreen (the renderer's life cycle and its child-process probe) and
compose (the PNG). open3d is imported inside functions only, so importing this module is cheap.
"""

from __future__ import annotations

import numpy as np

from spraytaichi.errors import RenderError

from .camera import default_view_direction, fit_camera, pixels_per_mm
from .checks import check_field_mesh, check_image_size, check_points, check_polylines, check_view_direction
from .colours import extend_kind, field_range, shade_colors, values_to_colors
from .compose import ColourBar, Frame, ScaleBar, Swatch, compose_png, figure_layout
from .glyphs import boundary_edge_polylines, merged_spheres
from .legend import constant_legend, is_constant, round_length_mm, split_label, value_summary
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
    subtitle: str | None = None,
    cmap: str = "RdBu_r",
    symmetric: bool = True,
    vmin: float | None = None,
    vmax: float | None = None,
    categories: list[str] | None = None,
    points=None,
    point_values=None,
    point_cmap: str = "viridis",
    point_label: str | None = None,
    point_name: str = "point",
    shared_colorbar: bool = False,
    point_radius_mm: float | None = None,
    polylines=None,
    polyline_color=(0.1, 0.1, 0.1),
    polyline_label: str | None = None,
    view_direction=None,
    scale_center=None,
    width_px: int = 1200,
    height_px: int = 900,
) -> dict:
    """Render a per-vertex field on a mesh into a PNG with title, legend and a scale bar in mm.

    vertices (n, 3) float mm; faces (m, 3) int; vertex_values (n,) float.
    colorbar_label: "name [unit]" of the field; subtitle: None gives min, max and mean with the unit
    (nothing for a one-value field), "" no subtitle.
    Colour range: symmetric=True gives [-a, a] with a = max|value| (or a = the largest of |vmin|, |vmax|
    when either is given); symmetric=False gives [min, max] with vmin / vmax replacing either end.
    A field with one value (see legend.is_constant) gets the legend line "name value unit at every
    vertex" instead of a colour bar. categories: names of the values 0, 1, ..., k - 1 (vertex_values
    must be these integers): one legend entry per category instead of a colour bar.
    points (k, 3) float mm drawn as spheres of radius point_radius_mm (default 0.6 % of the bounding-box
    diagonal of mesh and points), coloured by point_values (k,) with point_cmap and a second colour bar
    labelled point_label ("name [unit]"; a legend line "... at every <point_name>" when the values are
    all one). shared_colorbar=True: the points show the field's quantity, on its colour map, range and
    single colour bar. Dark grey spheres and no second bar when point_values is None.
    polylines: list of (k_i, 3) float mm arrays drawn as lines of colour polyline_color (RGB in [0, 1]),
    with a legend entry polyline_label when given.
    view_direction (3,): direction from the scene towards the camera; default: the area-weighted mean
    face normal tilted by 35 degrees. scale_center (3,) mm: where the scale bar's scale holds (the
    camera is a perspective one); default: the centre of the mesh's bounding box.
    Returns {"path": str, "range": [lo, hi], "width_px": int, "height_px": int, "frame": the Frame
    drawn around the picture, "scale_bar_box": (left, top, width, height) px in the 3-D picture}.
    Raises RenderError for bad input arrays or when open3d cannot render.
    """
    vertices, faces, vertex_values = check_field_mesh(vertices, faces, vertex_values)
    points, point_values = check_points(points, point_values)
    polylines = check_polylines(polylines)
    width_px, height_px = check_image_size(width_px, height_px)
    shared = shared_colorbar and point_values is not None
    coloured_values = np.concatenate([vertex_values, point_values]) if shared else vertex_values
    lo, hi = field_range(coloured_values, symmetric, vmin, vmax)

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
        elif shared:
            point_colors = values_to_colors(point_values, cmap, lo, hi)
        else:
            point_range = field_range(point_values, False, None, None)
            point_colors = values_to_colors(point_values, point_cmap, *point_range)
        sphere_mesh = merged_spheres(points, point_radius_mm, point_colors, camera["light"])
    line_sets = [(boundary_edge_polylines(vertices, faces), BOUNDARY_COLOR, 1.5)]
    if polylines:
        line_sets.append((polylines, tuple(float(c) for c in polyline_color), 2.5))

    picture = render_picture((vertices, faces, mesh_colors), sphere_mesh, line_sets, camera, image_w, image_h)

    frame = Frame(title=title)
    if categories is not None:
        frame.swatches += category_swatches(vertex_values, categories, cmap, lo, hi)
    elif is_constant(coloured_values):
        frame.swatches.append(constant_swatch(colorbar_label, float(coloured_values[0]), point_name if shared
                                              else "vertex", cmap, lo, hi))  # fmt: skip
    else:
        frame.bars.append(ColourBar(cmap, lo, hi, colorbar_label, extend_kind(coloured_values, lo, hi)))
    if point_range is not None:
        label = point_label or "point value"
        if is_constant(point_values):
            frame.swatches.append(constant_swatch(label, float(point_values[0]), point_name, point_cmap, *point_range))
        else:
            frame.bars.append(ColourBar(point_cmap, point_range[0], point_range[1], label))
    if polylines and polyline_label:
        frame.swatches.append(Swatch(tuple(float(c) for c in polyline_color), polyline_label))
    if subtitle is None:
        no_summary = categories is not None or is_constant(vertex_values)
        subtitle = "" if no_summary else value_summary(vertex_values, split_label(colorbar_label)[1])
    frame.subtitle = subtitle
    if scale_center is None:
        scale_center = 0.5 * (vertices.min(axis=0) + vertices.max(axis=0))
    frame.scale_bar = scale_bar(camera, scale_center, image_w, image_h)

    drawn = compose_png(out_png, picture, layout, frame)
    return {"path": str(out_png), "range": [float(lo), float(hi)], "width_px": width_px, "height_px": height_px,
            "frame": frame, "scale_bar_box": drawn["scale_bar_box"]}


def scale_bar(camera, center, image_w, image_h):
    """The ScaleBar of a picture image_w x image_h px taken with camera (fit_camera's dict): a round
    length near a fifth of the picture's width, at the scale of the perspective camera at center (3,) mm."""
    per_mm = pixels_per_mm(camera, center, image_h)
    length_mm = round_length_mm(1.0 / per_mm, image_w)
    return ScaleBar(length_mm, float(length_mm * per_mm))


def constant_swatch(label, value, where, cmap, lo, hi):
    """The legend entry (Swatch) of a field with one value: its colour and "name value unit at every where"."""
    rgb = tuple(float(c) for c in values_to_colors(np.array([value]), cmap, lo, hi)[0])
    return Swatch(rgb, constant_legend(label, value, where))


def category_swatches(values, categories, cmap, lo, hi):
    """One legend entry (Swatch) per category name, coloured like the values 0, 1, ...; values (n,) must be
    these indices (RenderError otherwise)."""
    index = np.round(values)
    if not np.allclose(values, index) or index.min() < 0 or index.max() >= len(categories):
        raise RenderError(f"categories: vertex_values must be the integers 0..{len(categories) - 1}")
    colours = values_to_colors(np.arange(len(categories), dtype=float), cmap, lo, hi)
    return [Swatch(tuple(float(c) for c in rgb), name) for rgb, name in zip(colours, categories)]


def _stack_points(vertices, points, polylines):
    """All positions to frame, (n + k + sum k_i, 3): mesh vertices, then points, then polyline points."""
    parts = [vertices]
    if points is not None:
        parts.append(points)
    parts.extend(polylines)
    return np.vstack(parts)
