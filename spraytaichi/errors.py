"""Exceptions raised for bad input.

Every error a user can cause (a broken mesh, a wrong scene file, a bad gun table) is one of these, so
the command line can print one clear line and exit non-zero instead of a traceback.
"""


class SprayTaichiError(Exception):
    """Base class of all errors that report bad input or an impossible request."""


class MeshError(SprayTaichiError):
    """The workpiece mesh cannot be used (empty, NaN coordinates, degenerate faces, non-manifold...)."""


class SceneError(SprayTaichiError):
    """The scene file is wrong: unknown key, wrong type, value out of range, missing file."""


class GunTableError(SprayTaichiError):
    """A gun table (CSV of gun positions, directions and times) is malformed."""


class DeviceError(SprayTaichiError):
    """The requested compute device (Taichi arch) is not available."""


class OutputError(SprayTaichiError):
    """The output folder cannot be written (e.g. the path is an existing file)."""


class RenderError(SprayTaichiError):
    """An off-screen image could not be rendered (no usable graphics driver, bad input arrays)."""


class GeodesicError(SprayTaichiError):
    """A distance or isoline request is wrong: sources off the mesh, a metric that is not positive definite,
    iso-values outside the function's range."""


class PathError(SprayTaichiError):
    """A tool path cannot be built as asked (unknown seed side, no isolines, a spacing larger than the part)."""


class RobotError(SprayTaichiError):
    """The robot model or its input is unusable: a pose that is not a rigid transform, a badly shaped joint
    array, a URDF or tool file that does not exist, a malformed joint path or program request."""


class ThicknessTableError(SprayTaichiError):
    """A measured thickness table (CSV, per vertex or x, y, z, thickness points) is malformed."""
