"""Camera of the off-screen pictures: default view direction, camera axes, perspective framing.

The world is z-up; a view direction points from the scene towards the camera.
"""

from __future__ import annotations

import numpy as np

from .normals import scaled_face_normals

TILT_DEG = 35.0
FRAME_MARGIN = 0.06


def default_view_direction(vertices, faces):
    """Unit (3,) direction towards the camera: the area-weighted mean face normal tilted by TILT_DEG.

    vertices (n, 3), faces (m, 3). The tilt turns the normal towards world +z, so a wall is seen from a
    little above. A normal within 20 degrees of +z or -z (a part lying flat) is tilted towards -y (+y
    for -z) instead, so the camera looks from the front and the x axis runs left to right. A closed
    mesh (mean normal ~0) is seen from (1, -1, 1) tilted the same way.
    """
    scaled = scaled_face_normals(vertices, faces)
    mean_normal = scaled.sum(axis=0)
    if np.linalg.norm(mean_normal) <= 1e-3 * max(np.linalg.norm(scaled, axis=1).sum(), 1e-300):
        mean_normal = np.array([1.0, -1.0, 1.0])
    normal = mean_normal / np.linalg.norm(mean_normal)
    axis = np.cross(normal, np.array([0.0, 0.0, 1.0]))
    if np.linalg.norm(axis) < np.sin(np.radians(20.0)):
        axis = np.array([1.0, 0.0, 0.0])
    axis /= np.linalg.norm(axis)
    return _rotate(normal, axis, np.radians(TILT_DEG))


def _rotate(vector, axis, angle):
    """vector (3,) rotated about unit axis (3,) by angle radians (Rodrigues)."""
    return (
        vector * np.cos(angle)
        + np.cross(axis, vector) * np.sin(angle)
        + axis * np.dot(axis, vector) * (1.0 - np.cos(angle))
    )


def camera_axes(view_direction):
    """(forward, right, up) unit (3,) vectors of a camera looking along -view_direction (3,), z-up world."""
    forward = -view_direction / np.linalg.norm(view_direction)
    world_up = np.array([0.0, 0.0, 1.0])
    if abs(np.dot(forward, world_up)) > 0.999:
        world_up = np.array([0.0, 1.0, 0.0])
    right = np.cross(forward, world_up)
    right /= np.linalg.norm(right)
    up = np.cross(right, forward)
    return forward, right, up


def fit_camera(positions, radii, view_direction, aspect):
    """Perspective camera that frames positions (p, 3) with radii (p,) seen from view_direction (3,).

    The camera looks at the bounding-box centre from 3 bounding radii away, is shifted sideways so the
    projected geometry is centred, and gets the vertical field of view that fits everything with a
    FRAME_MARGIN margin into an image of width / height = aspect.
    Returns {"center", "eye", "up", "light": (3,) arrays, "fov_deg", "near", "far": floats}.
    """
    forward, right, up = camera_axes(view_direction)
    center = 0.5 * (positions.min(axis=0) + positions.max(axis=0))
    radius = float(np.max(np.linalg.norm(positions - center, axis=1) + radii))
    radius = max(radius, 1e-6)
    distance = 3.0 * radius
    eye = center - distance * forward
    for _ in range(2):
        x_tan, y_tan = _projected_tangents(positions, radii, eye, forward, right, up)
        shift_x = 0.5 * (x_tan.max() + x_tan.min()) * distance
        shift_y = 0.5 * (y_tan.max() + y_tan.min()) * distance
        center = center + shift_x * right + shift_y * up
        eye = center - distance * forward
    x_tan, y_tan = _projected_tangents(positions, radii, eye, forward, right, up)
    half_tan = max(np.abs(y_tan).max(), np.abs(x_tan).max() / aspect) * (1.0 + 2.0 * FRAME_MARGIN)
    light = -forward + 0.5 * up - 0.35 * right
    return {
        "center": center,
        "eye": eye,
        "up": up,
        "light": light / np.linalg.norm(light),
        "fov_deg": float(np.degrees(2.0 * np.arctan(half_tan))),
        "near": 0.5 * radius,
        "far": distance + 2.0 * radius,
    }


def _projected_tangents(positions, radii, eye, forward, right, up):
    """Signed tangents x/depth and y/depth (p,) of positions (p, 3), widened outwards by radii (p,)."""
    relative = positions - eye
    depth = relative @ forward
    x, y = relative @ right, relative @ up
    x_tan = (x + np.sign(x) * radii) / depth
    y_tan = (y + np.sign(y) * radii) / depth
    return x_tan, y_tan


def pixels_per_mm(camera, point, image_h):
    """Pixels (float) that 1 mm spans, across the view, at point (3,) mm in a picture image_h pixels high.

    camera: the dict of fit_camera. The camera is a perspective one, so the scale holds only at the
    depth of point (nearer parts look larger); the scale bar uses the part's bounding-box centre.
    """
    forward = camera["center"] - camera["eye"]
    forward = forward / np.linalg.norm(forward)
    depth = float((np.asarray(point, dtype=np.float64) - camera["eye"]) @ forward)
    focal_px = 0.5 * image_h / np.tan(np.radians(0.5 * camera["fov_deg"]))
    return focal_px / depth
