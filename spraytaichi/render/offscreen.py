"""The process's open3d OffscreenRenderer: import, child-process probe, start, reuse and release.

- One renderer per process, created lazily and reused (callers clear its scene between pictures); it
  is re-created only when a picture of another size is asked for and released at interpreter exit.
- Creating a renderer without a usable Vulkan driver aborts the whole process inside open3d, so the
  first start checks in a child process that a renderer can be created; failure raises RenderError.
- open3d/Filament print start-up logs on the native standard output; they are sent to /dev/null.

open3d is imported inside functions only, so importing this module is cheap.
"""

from __future__ import annotations

import atexit
import gc
import os
import re
import subprocess
import sys
import time

from spraytaichi.errors import RenderError

SYSTEM_PACKAGES = "libusb-1.0-0 libvulkan1 mesa-vulkan-drivers"

_RENDERER_STATE = {"renderer": None, "size": None, "probed": False, "seconds_to_start": None}

_PROBE_SCRIPT = """
import numpy as np
import open3d as o3d
rendering = o3d.visualization.rendering
renderer = rendering.OffscreenRenderer(32, 32)
mesh = o3d.geometry.TriangleMesh()
mesh.vertices = o3d.utility.Vector3dVector(np.array([[0.0, 0, 0], [1, 0, 0], [0, 1, 0]]))
mesh.triangles = o3d.utility.Vector3iVector(np.array([[0, 1, 2]]))
mesh.vertex_colors = o3d.utility.Vector3dVector(np.full((3, 3), 0.5))
mesh.compute_vertex_normals()
mesh.triangle_uvs = o3d.utility.Vector2dVector(np.zeros((3, 2)))
material = rendering.MaterialRecord()
material.shader = "defaultUnlit"
renderer.scene.add_geometry("probe", mesh, material)
renderer.scene.view.set_post_processing(False)
renderer.setup_camera(60.0, [0.3, 0.3, 0.0], [0.3, 0.3, 2.0], [0.0, 1.0, 0.0])
image = np.asarray(renderer.render_to_image())
renderer.scene.clear_geometry()
del renderer
print("RENDER_PROBE_OK", image.shape)
"""


def import_open3d():
    """(open3d.visualization.rendering, open3d) modules, or RenderError naming the system packages needed."""
    try:
        import open3d as o3d
        from open3d.visualization import rendering
    except (ImportError, OSError) as error:
        raise RenderError(
            f"cannot import open3d for off-screen rendering ({error}); install the Python package "
            f"open3d and the system packages {SYSTEM_PACKAGES} (e.g. apt-get install {SYSTEM_PACKAGES})"
        ) from error
    return rendering, o3d


def renderer_start_seconds() -> float | None:
    """Seconds the first renderer of this process took to start (child-process check included), or None."""
    return _RENDERER_STATE["seconds_to_start"]


def get_renderer(width_px, height_px):
    """The process's OffscreenRenderer at width_px x height_px (ints), created (or re-created) when needed.

    A new renderer has a white background and no post-processing (tone mapping off). Raises RenderError
    when open3d cannot create one.
    """
    state = _RENDERER_STATE
    if state["renderer"] is not None and state["size"] == (width_px, height_px):
        return state["renderer"]
    rendering, o3d = import_open3d()
    started = time.perf_counter()
    if not state["probed"]:
        _probe_renderer_in_child()
        state["probed"] = True
    _release_renderer()
    o3d.utility.set_verbosity_level(o3d.utility.VerbosityLevel.Error)
    try:
        with _native_output_silenced():
            renderer = rendering.OffscreenRenderer(width_px, height_px)
    except Exception as error:  # open3d raises RuntimeError and others for a missing driver
        raise RenderError(
            f"open3d could not create an off-screen renderer ({error}); it needs a Vulkan loader and "
            f"driver: install the system packages {SYSTEM_PACKAGES}"
        ) from error
    renderer.scene.set_background([1.0, 1.0, 1.0, 1.0])
    renderer.scene.view.set_post_processing(False)
    state["renderer"], state["size"] = renderer, (width_px, height_px)
    if state["seconds_to_start"] is None:
        state["seconds_to_start"] = time.perf_counter() - started
    return renderer


def _probe_renderer_in_child():
    """Create and use a tiny renderer in a child process; RenderError with its output if that fails.

    Needed because open3d aborts the whole process (no Python exception) when Vulkan is unusable.
    """
    try:
        child = subprocess.run(
            [sys.executable, "-c", _PROBE_SCRIPT], capture_output=True, text=True, timeout=300
        )
    except (OSError, subprocess.TimeoutExpired) as error:
        raise RenderError(f"off-screen renderer check did not finish ({error}); check {SYSTEM_PACKAGES}") from error
    if child.returncode != 0 or "RENDER_PROBE_OK" not in child.stdout:
        status = f"killed by signal {-child.returncode}" if child.returncode < 0 else f"exit status {child.returncode}"
        raise RenderError(
            f"open3d cannot create an off-screen renderer (check process {status}: "
            f"{_failure_lines(child.stdout + chr(10) + child.stderr)}); it needs libusb and a Vulkan loader "
            f"and driver: install the system packages {SYSTEM_PACKAGES} (apt-get install {SYSTEM_PACKAGES})"
        )


def _failure_lines(output, limit=3):
    """The lines of a child's output (str) that tell why it failed, ANSI colours removed, joined by ' | '."""
    lines = [re.sub(r"\x1b\[[0-9;]*m", "", line).strip() for line in output.splitlines()]
    lines = [line for line in lines if line and "GLFW" not in line]
    keywords = ("error", "fail", "unable", "reason", "cannot", "abort", "terminate")
    telling = [line for line in lines if any(word in line.lower() for word in keywords)]
    chosen = (telling or lines)[-limit:]
    return " | ".join(chosen) if chosen else "no output"


class _native_output_silenced:
    """Context manager that sends file descriptors 1 and 2 to /dev/null (open3d/Filament start-up logs)."""

    def __enter__(self):
        sys.stdout.flush()
        sys.stderr.flush()
        try:
            self._saved = [os.dup(1), os.dup(2)]
        except OSError:  # no standard file descriptors (daemon): nothing to silence
            self._saved = None
            return self
        self._sink = os.open(os.devnull, os.O_WRONLY)
        os.dup2(self._sink, 1)
        os.dup2(self._sink, 2)
        return self

    def __exit__(self, *exc_info):
        if self._saved is None:
            return False
        sys.stdout.flush()
        sys.stderr.flush()
        os.dup2(self._saved[0], 1)
        os.dup2(self._saved[1], 2)
        for fd in [*self._saved, self._sink]:
            os.close(fd)
        return False


def _release_renderer():
    """Drop the process's renderer (clearing its scene first) so open3d frees it before shutdown."""
    renderer = _RENDERER_STATE["renderer"]
    if renderer is None:
        return
    _RENDERER_STATE["renderer"], _RENDERER_STATE["size"] = None, None
    try:
        renderer.scene.clear_geometry()
    finally:
        del renderer
        gc.collect()


def release_renderer() -> None:
    """Release the renderer now, in the calling thread: a cluster worker renders in one of its threads,
    and Filament aborts the process if the renderer is released from another thread at exit."""
    _release_renderer()


atexit.register(_release_renderer)
