"""Off-screen images and line plots: size, colours that match the field's sign, ranges, bad input.

The renderer is created once per process (about 1-10 s); the rendered image is module-scoped, so the
open3d start is paid once. Two tests run a child Python to check a missing Vulkan driver and a clean
interpreter exit after rendering.
"""

import os
import subprocess
import sys
import textwrap
from pathlib import Path
from types import SimpleNamespace

import matplotlib
import numpy as np
import pytest
from matplotlib import image as mpimg

from spraytaichi.errors import RenderError
from spraytaichi.render.images import render_vertex_field
from spraytaichi.render.plots import plot_xy
from spraytaichi.render.robot_images import render_robot_cell
from spraytaichi.render.robot_plots import plot_objective_projections

REPO = Path(__file__).resolve().parents[1]


def plane_grid(count=20, size_mm=100.0):
    """A flat count x count vertex grid in z = 0 centred at the origin: vertices (n, 3), faces (m, 3)."""
    xs = np.linspace(-size_mm / 2, size_mm / 2, count)
    x, y = np.meshgrid(xs, xs, indexing="ij")
    vertices = np.column_stack([x.ravel(), y.ravel(), np.zeros(x.size)])
    index = np.arange(count * count).reshape(count, count)
    a, b = index[:-1, :-1].ravel(), index[1:, :-1].ravel()
    c, d = index[1:, 1:].ravel(), index[:-1, 1:].ravel()
    faces = np.concatenate([np.column_stack([a, b, c]), np.column_stack([a, c, d])])
    return vertices, faces


def strong_red(picture):
    """Mask (h, w) of clearly red pixels of an RGB picture (h, w, 3) in [0, 1]."""
    r, g, b = picture[:, :, 0], picture[:, :, 1], picture[:, :, 2]
    return (r > 0.5) & (r > g + 0.3) & (r > b + 0.3)


TAB_BLUE = np.array([0x1F, 0x77, 0xB4]) / 255.0
TAB_ORANGE = np.array([0xFF, 0x7F, 0x0E]) / 255.0
VIRIDIS = matplotlib.colormaps["viridis"](np.array([0.0, 1.0]))[:, :3]
VIRIDIS_MIDDLE = np.array(matplotlib.colormaps["viridis"](0.5)[:3])
VIRIDIS_ENDS_AND_MIDDLE = np.array([VIRIDIS[0], VIRIDIS_MIDDLE, VIRIDIS[-1]])


def near_color(picture, rgb, tolerance=0.08):
    """Mask (h, w) of pixels of picture (h, w, 3) in [0, 1] within tolerance of rgb (3,) on every channel."""
    return np.all(np.abs(picture - rgb) < tolerance, axis=-1)


def shade_factor(colour, rgb):
    """Least-squares factor f with colour (..., 3) ~ f * rgb (3,): how much a shaded colour is darkened."""
    return colour @ rgb / (rgb @ rgb)


def shaded_like(picture, rgb, tolerance=0.03):
    """Mask (h, w) of pixels that are rgb (3,) darkened by a Lambert factor 0.6..1 (the renderer's shading)."""
    factor = shade_factor(picture, rgb)
    residual = np.linalg.norm(picture - factor[..., None] * rgb, axis=-1)
    return (residual < tolerance) & (factor > 0.58) & (factor < 1.02)


def lowest_pixel_slope(mask):
    """Slope (rows per column) of a line fitted to the lowest pixel of mask (h, w) in each column, and the
    columns (sorted) that have one. The lowest pixel skips legend entries, which lie above the curves."""
    columns = np.nonzero(mask.any(axis=0))[0]
    lowest = np.array([np.nonzero(mask[:, column])[0].max() for column in columns])
    return np.polyfit(columns, lowest, 1)[0], columns


def strong_blue(picture):
    """Mask (h, w) of clearly blue pixels of an RGB picture (h, w, 3) in [0, 1]."""
    r, _, b = picture[:, :, 0], picture[:, :, 1], picture[:, :, 2]
    return (b > 0.45) & (b > r + 0.3)


@pytest.fixture(scope="module")
def plane():
    return plane_grid()


@pytest.fixture(scope="module")
def linear_field_image(plane, tmp_path_factory):
    """A symmetric error-like field -2.5 .. 3 (x / 20 + y / 200) with six points, rendered once."""
    vertices, faces = plane
    values = vertices[:, 0] / 20.0 + vertices[:, 1] / 200.0 + 0.25
    points = np.array([[x, y, 40.0] for x in (-30.0, 0.0, 30.0) for y in (-30.0, 30.0)])
    out = tmp_path_factory.mktemp("render") / "linear.png"
    info = render_vertex_field(
        vertices, faces, values, out, title="linear field", colorbar_label="error [%]",
        points=points, point_values=np.arange(6.0), point_label="spray time [s]",
        width_px=640, height_px=480,
    )  # fmt: skip
    return info, values, mpimg.imread(out)[:, :, :3]


def test_image_has_requested_size(linear_field_image):
    info, _, picture = linear_field_image
    assert Path(info["path"]).is_file()
    assert picture.shape[:2] == (480, 640)
    assert (info["width_px"], info["height_px"]) == (640, 480)


def test_symmetric_range_is_max_abs_value(linear_field_image):
    info, values, _ = linear_field_image
    a = float(np.max(np.abs(values)))
    assert info["range"] == pytest.approx([-a, a])
    assert info["range"][0] == -info["range"][1]


def test_both_signs_show_red_and_blue_on_their_sides(linear_field_image):
    _, _, picture = linear_field_image
    mesh_part = picture[:, : int(0.8 * picture.shape[1])]  # left of the colour bars
    red, blue = strong_red(mesh_part), strong_blue(mesh_part)
    assert red.sum() > 2000 and blue.sum() > 2000
    # x < 0 (negative values) lies left in the default front view, x > 0 (positive) right
    assert np.median(np.nonzero(blue)[1]) < np.median(np.nonzero(red)[1])


def test_non_symmetric_and_given_ranges(plane, tmp_path):
    vertices, faces = plane
    values = 1.0 + vertices[:, 1] / 100.0
    info = render_vertex_field(vertices, faces, values, tmp_path / "h.png", title="height", colorbar_label="mm",
                               cmap="viridis", symmetric=False, width_px=640, height_px=480)  # fmt: skip
    assert info["range"] == pytest.approx([0.5, 1.5])
    info = render_vertex_field(vertices, faces, values, tmp_path / "h2.png", title="height", colorbar_label="mm",
                               cmap="viridis", symmetric=False, vmin=0.0, vmax=2.0,
                               polylines=[vertices[:20] + [0.0, 0.0, 1.0]], width_px=640, height_px=480)  # fmt: skip
    assert info["range"] == [0.0, 2.0]
    assert mpimg.imread(tmp_path / "h2.png").shape[:2] == (480, 640)


def test_nan_field_raises_and_writes_nothing(plane, tmp_path):
    vertices, faces = plane
    values = vertices[:, 0].copy()
    values[[3, 7, 11]] = np.nan
    with pytest.raises(RenderError, match="3 NaN"):
        render_vertex_field(vertices, faces, values, tmp_path / "nan.png", title="x", colorbar_label="x")
    assert not (tmp_path / "nan.png").exists()


def test_bad_shapes_raise(plane, tmp_path):
    vertices, faces = plane
    out = tmp_path / "bad.png"
    with pytest.raises(RenderError, match="vertex_values"):
        render_vertex_field(vertices, faces, vertices[:-1, 0], out, title="x", colorbar_label="x")
    with pytest.raises(RenderError, match="faces"):
        render_vertex_field(vertices, faces[:, :2], vertices[:, 0], out, title="x", colorbar_label="x")
    with pytest.raises(RenderError, match="point_values"):
        render_vertex_field(vertices, faces, vertices[:, 0], out, title="x", colorbar_label="x",
                            points=vertices[:4], point_values=np.ones(3))  # fmt: skip


def test_missing_open3d_names_system_packages(plane, tmp_path, monkeypatch):
    vertices, faces = plane
    monkeypatch.setitem(sys.modules, "open3d", None)  # makes `import open3d` fail
    with pytest.raises(RenderError, match="libusb-1.0-0 libvulkan1 mesa-vulkan-drivers"):
        render_vertex_field(vertices, faces, vertices[:, 0], tmp_path / "x.png", title="x", colorbar_label="x")


def run_child(code, extra_env=None, timeout=120):
    """Run code in a fresh Python with the repository on sys.path; returns the CompletedProcess."""
    env = dict(os.environ, PYTHONPATH=str(REPO), **(extra_env or {}))
    return subprocess.run([sys.executable, "-c", textwrap.dedent(code)], capture_output=True, text=True,
                          env=env, timeout=timeout)  # fmt: skip


CHILD_RENDER = """
    import sys, numpy as np
    import spraytaichi.render.images
    print("open3d imported by module import:", "open3d" in sys.modules)
    from spraytaichi.errors import RenderError
    from spraytaichi.render.images import render_vertex_field
    vertices = np.array([[0.0, 0, 0], [10, 0, 0], [10, 10, 0], [0, 10, 0]])
    faces = np.array([[0, 1, 2], [0, 2, 3]])
    try:
        render_vertex_field(vertices, faces, vertices[:, 0] - 5, "{out}",
                            title="t", colorbar_label="c", width_px=400, height_px=300)
        print("RENDERED")
    except RenderError as error:
        print("RENDER_ERROR", error)
"""


def test_missing_vulkan_driver_raises_render_error(tmp_path):
    child = run_child(CHILD_RENDER.format(out=tmp_path / "x.png"), {"VK_ICD_FILENAMES": str(tmp_path / "none.json")})
    assert child.returncode == 0, child.stderr[-2000:]
    assert "RENDER_ERROR" in child.stdout and "mesa-vulkan-drivers" in child.stdout, child.stdout


def test_module_import_is_cheap_and_process_exits_cleanly(tmp_path):
    child = run_child(CHILD_RENDER.format(out=tmp_path / "ok.png"), timeout=180)
    assert child.returncode == 0, child.stderr[-2000:]
    assert "open3d imported by module import: False" in child.stdout
    assert "RENDERED" in child.stdout, child.stdout
    assert mpimg.imread(tmp_path / "ok.png").shape[:2] == (300, 400)


def test_plot_xy_has_its_size_and_draws_the_data(tmp_path):
    """Two geometric series on a log axis: straight lines going down, slopes in the ratio log 3 / log 2."""
    iterations = np.arange(1, 8)
    out = plot_xy(tmp_path / "curve.png", {"rmse %": (iterations, 2.0 ** -iterations), "max %": (iterations, 3.0 ** -iterations)},
                  title="convergence", xlabel="iteration", ylabel="error [%]", logy=True)  # fmt: skip
    picture = mpimg.imread(out)[:, :, :3]
    assert picture.shape == (540, 840, 3)  # 7 x 4.5 inch at 120 dpi
    first, second = near_color(picture, TAB_BLUE), near_color(picture, TAB_ORANGE)
    slope_first, columns_first = lowest_pixel_slope(first)
    slope_second, columns_second = lowest_pixel_slope(second)
    assert slope_first > 0 and slope_second > 0  # image rows grow downwards: both curves fall
    assert slope_second / slope_first == pytest.approx(np.log(3.0) / np.log(2.0), rel=0.02)
    np.testing.assert_array_equal(columns_first[[0, -1]], columns_second[[0, -1]])  # the same x range
    right_end = columns_first[-1]
    assert np.nonzero(second[:, right_end])[0].max() > np.nonzero(first[:, right_end])[0].max() + 100
    with pytest.raises(RenderError):
        plot_xy(tmp_path / "bad.png", {"a": ([1, 2, 3], [1, 2])}, title="t", xlabel="x", ylabel="y")


def test_constant_field_is_one_colour(plane, tmp_path):
    """A flat plate with one value: the middle of the colour map, one shade, over the whole plate."""
    vertices, faces = plane
    info = render_vertex_field(vertices, faces, np.full(len(vertices), 7.0), tmp_path / "c.png", title="constant",
                               colorbar_label="mm", cmap="viridis", symmetric=False, width_px=640, height_px=480)  # fmt: skip
    assert info["range"] == pytest.approx([6.93, 7.07])
    picture = mpimg.imread(tmp_path / "c.png")[:, :, :3]
    mesh_part = np.round(255 * picture[:, : int(0.8 * picture.shape[1])]).astype(int).reshape(-1, 3)
    coloured = mesh_part[mesh_part.max(axis=1) - mesh_part.min(axis=1) > 30]  # not white, grey or black
    colours, counts = np.unique(coloured, axis=0, return_counts=True)
    dominant = colours[np.argmax(counts)]
    assert counts.max() > 50000 and counts.max() > 0.98 * len(coloured)  # edge pixels blend with the outline
    factor = shade_factor(dominant / 255.0, VIRIDIS_MIDDLE)
    assert 0.6 <= factor <= 1.0
    np.testing.assert_allclose(dominant / 255.0, factor * VIRIDIS_MIDDLE, atol=1.5 / 255)


def test_robot_cell_draws_the_given_meshes(plane, tmp_path):
    """A workpiece and two 'arm' cubes: the workpiece in the low end of viridis, the poses in order."""
    plate_vertices, plate_faces = plane
    cube_vertices = 100.0 * np.array([[x, y, z] for x in (0, 1) for y in (0, 1) for z in (0, 1)], dtype=float)
    cube_faces = np.array([[0, 1, 3], [0, 3, 2], [4, 6, 7], [4, 7, 5], [0, 4, 5], [0, 5, 1],
                           [2, 3, 7], [2, 7, 6], [0, 2, 6], [0, 6, 4], [1, 5, 7], [1, 7, 3]])  # fmt: skip
    left_cube = (cube_vertices + [-400.0, 0.0, 0.0], cube_faces)
    right_cube = (cube_vertices + [300.0, 0.0, 0.0], cube_faces)
    pose = np.eye(4)
    pose[:3, 3] = [0.0, 0.3, 0.0]  # m: the plate behind the cubes
    info = render_robot_cell([left_cube, right_cube], pose, 3.0 * plate_vertices, plate_faces, tmp_path / "cell.png",
                             title="cell", width_px=640, height_px=480)  # fmt: skip
    assert info["range"] == [0.0, 2.0]
    frame = info["frame"]  # a legend of the categories, no colour bar and no "mean" of pose indices
    assert [swatch.text for swatch in frame.swatches] == ["workpiece", "arm at pose 1", "arm at pose 2"]
    assert frame.bars == [] and frame.subtitle == ""
    np.testing.assert_allclose([swatch.rgb for swatch in frame.swatches], VIRIDIS_ENDS_AND_MIDDLE, atol=1e-6)
    picture = mpimg.imread(tmp_path / "cell.png")[:, : int(0.8 * 640), :3]
    workpiece = shaded_like(picture, VIRIDIS[0])
    first, second = shaded_like(picture, VIRIDIS_MIDDLE), shaded_like(picture, VIRIDIS[-1])
    assert workpiece.sum() > 2000 and first.sum() > 1000 and second.sum() > 1000
    # pose 1 at -x left of pose 2 at +x in the cell's view from (0.6, -1, 0.5)
    assert np.median(np.nonzero(first)[1]) < np.median(np.nonzero(second)[1])


def feasible_samples(n=200, seed=0):
    """A stand-in for a sampling method's result: n feasible samples of three objectives in [0.1, 1.1)."""
    objectives = 0.1 + np.random.default_rng(seed).random((n, 3))
    return SimpleNamespace(method="lhs", objectives=objectives, feasible=np.ones(n, dtype=bool), n_feasible=n)


def test_objective_projections_draw_the_given_front(tmp_path):
    """The blue 'Pareto front' is the mask the caller gives: high first objectives plot right of low ones."""
    sampling = feasible_samples()
    first_objective = sampling.objectives[:, 0]
    blue_columns = []
    for name, mask in (("high", first_objective > 0.9), ("low", first_objective < 0.3)):
        out = plot_objective_projections(sampling, tmp_path / f"{name}.png", title=name, sampling_front=mask)
        picture = mpimg.imread(out)[:, :, :3]
        assert picture.shape == (506, 1650, 3)  # 15 x 4.6 inch at 110 dpi
        first_axes = picture[:, : picture.shape[1] // 3]
        blue_columns.append(np.median(np.nonzero(near_color(first_axes, TAB_BLUE))[1]))
    assert blue_columns[0] > blue_columns[1] + 150
    with pytest.raises(RenderError, match="sampling_front"):
        plot_objective_projections(sampling, tmp_path / "none.png", title="t")
    with pytest.raises(RenderError, match="shape"):
        plot_objective_projections(sampling, tmp_path / "short.png", title="t", sampling_front=np.ones(5, dtype=bool))
