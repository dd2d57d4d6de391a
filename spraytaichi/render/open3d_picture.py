"""One 3-D picture with open3d: coloured meshes and line sets, unlit, supersampled and averaged down.

The geometry uses the unlit shader and the renderer has no post-processing, so a colour in the picture
is the colour given (shading is baked into the vertex colours by the caller). The picture is rendered
at SUPERSAMPLE times the asked size and averaged down SUPERSAMPLE x SUPERSAMPLE (anti-aliasing).
"""

from __future__ import annotations

import numpy as np

from .offscreen import get_renderer, import_open3d

SUPERSAMPLE = 2


def render_picture(mesh, sphere_mesh, line_sets, camera, image_w, image_h):
    """Render the scene into an (image_h, image_w, 3) uint8 array (supersampled and averaged down).

    mesh and sphere_mesh: (vertices (n, 3), faces (m, 3), colors (n, 3)) or None for sphere_mesh.
    line_sets: list of (list of (k_i, 3) polylines, RGB colour, width in final pixels).
    camera: the dict of camera.fit_camera.
    """
    rendering, o3d = import_open3d()
    render_w, render_h = SUPERSAMPLE * image_w, SUPERSAMPLE * image_h
    renderer = get_renderer(render_w, render_h)
    scene = renderer.scene
    scene.clear_geometry()
    try:
        scene.add_geometry("field", _triangle_mesh(o3d, *mesh), _unlit_material(rendering))
        if sphere_mesh is not None:
            scene.add_geometry("points", _triangle_mesh(o3d, *sphere_mesh), _unlit_material(rendering))
        for index, (lines, color, width) in enumerate(line_sets):
            if lines:
                line_material = _line_material(rendering, SUPERSAMPLE * width)
                scene.add_geometry(f"lines{index}", _line_set(o3d, lines, color), line_material)
        scene.camera.set_projection(
            camera["fov_deg"], render_w / render_h, camera["near"], camera["far"],
            rendering.Camera.FovType.Vertical,
        )  # fmt: skip
        scene.camera.look_at(camera["center"], camera["eye"], camera["up"])
        image = np.asarray(renderer.render_to_image())
    finally:
        scene.clear_geometry()
    return _downsample(image[:, :, :3], SUPERSAMPLE)


def _downsample(image, factor):
    """Average factor x factor pixel blocks of image (h, w, 3) uint8 -> (h / factor, w / factor, 3) uint8."""
    h, w = image.shape[0] // factor, image.shape[1] // factor
    blocks = image[: h * factor, : w * factor].reshape(h, factor, w, factor, 3).astype(np.float32)
    return np.round(blocks.mean(axis=(1, 3))).astype(np.uint8)


def _triangle_mesh(o3d, vertices, faces, colors):
    """open3d TriangleMesh with per-vertex colours from vertices (n, 3), faces (m, 3), colors (n, 3).

    Normals and all-zero texture coordinates are set as well. open3d's unlit material samples a
    (white) texture; a mesh without texture coordinates leaves the shader reading undefined ones, and
    Mesa's software Vulkan driver (llvmpipe) then spends seconds to many minutes per frame in its
    anisotropic texture filter, at random (seen with gdb/perf: a JIT texel-gather loop). With zero
    coordinates every frame takes the normal time.
    """
    mesh = o3d.geometry.TriangleMesh(
        o3d.utility.Vector3dVector(np.ascontiguousarray(vertices, dtype=np.float64)),
        o3d.utility.Vector3iVector(np.ascontiguousarray(faces, dtype=np.int32)),
    )
    mesh.vertex_colors = o3d.utility.Vector3dVector(
        np.ascontiguousarray(np.clip(colors, 0.0, 1.0), dtype=np.float64)
    )
    mesh.compute_vertex_normals()
    mesh.triangle_uvs = o3d.utility.Vector2dVector(np.zeros((3 * len(faces), 2)))
    return mesh


def _line_set(o3d, polylines, color):
    """open3d LineSet of all segments of polylines (list of (k_i, 3)) in one RGB colour."""
    starts, offset, segments = [], 0, []
    for line in polylines:
        starts.append(line)
        index = np.arange(offset, offset + len(line) - 1)
        segments.append(np.stack([index, index + 1], axis=1))
        offset += len(line)
    line_set = o3d.geometry.LineSet()
    line_set.points = o3d.utility.Vector3dVector(np.vstack(starts))
    segments = np.vstack(segments).astype(np.int32)
    line_set.lines = o3d.utility.Vector2iVector(segments)
    line_set.colors = o3d.utility.Vector3dVector(np.tile(np.asarray(color, dtype=np.float64), (len(segments), 1)))
    return line_set


def _unlit_material(rendering):
    """Material showing vertex colours as they are."""
    material = rendering.MaterialRecord()
    material.shader = "defaultUnlit"
    return material


def _line_material(rendering, width_px):
    """Material for lines width_px pixels wide."""
    material = rendering.MaterialRecord()
    material.shader = "unlitLine"
    material.line_width = float(width_px)
    return material
