"""What is drawn around the off-screen pictures (issue 16, item 6): subtitles that say what they show,
with units; no colour bar for a field of one value; one colour bar for surface and guns of one
quantity; a categorical legend for the robot cell; a scale bar in mm whose length matches the camera.

Texts are checked through the seam that hands them to matplotlib: the `Frame` that
`render.compose.compose_png` draws (returned by `render_vertex_field`, recorded for runs).
"""

from __future__ import annotations

from types import SimpleNamespace

import numpy as np
import pytest
from matplotlib import image as mpimg
from scene_helpers import base_scene, write_scene
from test_render import plane_grid

import spraytaichi.render.images as images_module
from spraytaichi.render.compose import figure_layout
from spraytaichi.render.images import render_vertex_field
from spraytaichi.render.legend import (
    constant_legend,
    error_summary,
    format_number,
    is_constant,
    round_length_mm,
    split_label,
)


def colour_pixels(picture, box):
    """Number of coloured (not white, grey or black) pixels of picture (h, w, 3) in [0, 1] inside box
    (left, bottom, width, height) px of figure_layout (origin bottom-left)."""
    left, bottom, width, height = box
    top = picture.shape[0] - (bottom + height)
    part = np.round(255 * picture[top : top + height, left : left + width]).astype(int)
    return int(np.sum(part.max(axis=-1) - part.min(axis=-1) > 30))


@pytest.fixture
def record_frames(monkeypatch):
    """Frames handed to compose_png, in drawing order, as (png name, Frame) pairs."""
    frames = []
    draw = images_module.compose_png

    def recording(out_png, picture, layout, frame):
        frames.append((str(out_png).rsplit("/", 1)[-1], frame))
        return draw(out_png, picture, layout, frame)

    monkeypatch.setattr(images_module, "compose_png", recording)
    return frames


def test_labels_numbers_and_round_lengths():
    assert split_label("coating height [mm]") == ("coating height", "mm")
    assert split_label("part of the cell") == ("part of the cell", "")
    assert constant_legend("spray time [s]", 0.002, "gun") == "spray time 0.002 s at every gun"
    assert is_constant(np.full(5, 0.002)) and is_constant(0.002 * (1 + np.array([0.0, 1e-15]))) and is_constant(np.zeros(3))
    assert not is_constant(np.array([0.00197, 0.002005]))
    assert [round_length_mm(mm_per_px, 1000) for mm_per_px in (0.1, 0.14, 0.3, 0.6, 1.0)] == [20, 20, 50, 100, 200]


def test_error_subtitle_calls_the_mean_abs_error_mean_and_the_signed_one_bias():
    errors = np.array([-1.0, 3.0, 0.5, -0.5])
    text = error_summary(errors)
    assert "mean |error| 1.25 %" in text and "bias +0.5 %" in text
    assert "min -1 %" in text and "max 3 %" in text and "(4 vertices)" in text
    assert "mean 0.5" not in text  # the signed mean is never called "mean"


@pytest.fixture(scope="module")
def plane():
    return plane_grid(count=30, size_mm=100.0)


@pytest.fixture(scope="module")
def constant_field(plane, tmp_path_factory):
    """The plate with one height seen from above, and the same plate with a varying height."""
    vertices, faces = plane
    folder = tmp_path_factory.mktemp("frames")
    pictures = {}
    for name, values in (("constant", np.full(len(vertices), 7.0)), ("varying", 7.0 + vertices[:, 0] / 100.0)):
        info = render_vertex_field(vertices, faces, values, folder / f"{name}.png", title=name,
                                   colorbar_label="coating height [mm]", cmap="viridis", symmetric=False,
                                   view_direction=[0.0, 0.0, 1.0], width_px=1200, height_px=900)  # fmt: skip
        pictures[name] = (info, mpimg.imread(folder / f"{name}.png")[:, :, :3])
    return pictures


def test_constant_field_has_a_legend_line_and_no_colour_bar(constant_field):
    layout = figure_layout(1200, 900)
    info, picture = constant_field["constant"]
    assert info["frame"].bars == []
    assert [swatch.text for swatch in info["frame"].swatches] == ["coating height 7 mm at every vertex"]
    assert info["frame"].subtitle == ""  # min = max = mean says nothing the legend does not
    assert colour_pixels(picture, layout["field_bar_box_alone"]) == 0
    varying_info, varying = constant_field["varying"]
    assert len(varying_info["frame"].bars) == 1
    assert colour_pixels(varying, layout["field_bar_box_alone"]) > 0.9 * np.prod(layout["field_bar_box_alone"][2:])
    assert varying_info["frame"].subtitle.startswith("min 6.5 mm   max 7.5 mm   mean 7 mm")


def test_scale_bar_matches_the_projected_length_of_the_plate(constant_field):
    """Seen from above, the 100 mm plate is a square at one depth: the bar's pixels per mm are the plate's."""
    info, picture = constant_field["constant"]
    bar = info["frame"].scale_bar
    assert bar.length_mm in (10, 20, 50, 100, 200) and bar.label == f"{bar.length_mm:g} mm"
    image_w, image_h = figure_layout(1200, 900)["image_size_px"]
    assert 0.2 / 2.5**0.5 < bar.length_px / image_w < 0.2 * 2.5**0.5  # about a fifth of the picture
    top = 900 - figure_layout(1200, 900)["image_box"][1] - image_h  # the picture's top row in the PNG
    image = picture[top : top + image_h, :image_w]
    plate = np.round(255 * image).astype(int)
    plate = (plate.max(axis=-1) - plate.min(axis=-1)) > 30  # the teal plate, not the black bar
    middle_row = plate[image_h // 2]
    plate_px = np.ptp(np.nonzero(middle_row)[0]) + 1
    dark = np.all(image < 0.2, axis=-1)
    bar_px = max(longest_run(row) for row in dark)
    assert bar_px == pytest.approx(bar.length_px, abs=2.0)
    assert bar_px / plate_px == pytest.approx(bar.length_mm / 100.0, rel=0.03)


def longest_run(row):
    """Length of the longest run of True in a boolean row (w,)."""
    padded = np.concatenate([[0], row.astype(np.int8), [0]])
    edges = np.flatnonzero(np.diff(padded))
    return int(np.max(edges[1::2] - edges[::2])) if len(edges) else 0


def test_guns_with_one_spray_time_get_a_legend_line_not_a_second_bar(plane, tmp_path):
    vertices, faces = plane
    guns = np.array([[x, 0.0, 100.0] for x in (-30.0, 0.0, 30.0)])
    info = render_vertex_field(vertices, faces, vertices[:, 0] / 20.0, tmp_path / "guns.png", title="guns",
                               colorbar_label="coating error [%]", points=guns, point_values=np.full(3, 0.002),
                               point_label="spray time [s]", point_name="gun", width_px=640, height_px=480)  # fmt: skip
    frame = info["frame"]
    assert [bar.label for bar in frame.bars] == ["coating error [%]"]
    assert [swatch.text for swatch in frame.swatches] == ["spray time 0.002 s at every gun"]
    picture = mpimg.imread(tmp_path / "guns.png")[:, :, :3]
    assert colour_pixels(picture, figure_layout(640, 480)["point_bar_box"]) == 0


def cover_context(vertices, faces, images, width_px=640, height_px=480):
    """A stand-in TaskContext and CoverResult for tasks.cover.cover_images: three guns over the plate."""
    output = SimpleNamespace(images=images, width_px=width_px, height_px=height_px)
    context = SimpleNamespace(scene=SimpleNamespace(name="plate", output=output),
                              surface=SimpleNamespace(vertices=vertices, faces=faces))
    base = np.array([[-30.0, 0.0, 0.0], [0.0, 0.0, 0.0], [30.0, 0.0, 0.0]])
    result = SimpleNamespace(metrics={}, base=base, distance=np.array([180.0, 200.0, 220.0]),
                             time_density=np.array([1e-4, 2e-4, 3e-4]), beyond_boundary=np.zeros(3, dtype=bool),
                             position=base + [0.0, 0.0, 200.0])
    return context, result


def test_cover_distance_has_one_colour_bar_for_surface_and_guns(plane, tmp_path, record_frames):
    from spraytaichi.tasks.cover import cover_images

    vertices, faces = plane
    context, result = cover_context(vertices, faces, ["cover_distance"])
    (image,) = cover_images("01_cover", context, result)
    image.draw(tmp_path / "cover_distance.png")
    ((_, frame),) = record_frames
    assert [bar.label for bar in frame.bars] == ["gun distance [mm]"]
    assert frame.bars[0].lo == 180.0 and frame.bars[0].hi == 220.0
    layout = figure_layout(640, 480)
    picture = mpimg.imread(tmp_path / "cover_distance.png")[:, :, :3]
    alone = layout["field_bar_box_alone"]
    assert colour_pixels(picture, alone) > 0.9 * np.prod(alone[2:])
    below = (layout["column_box"][0], 0, layout["column_box"][2], alone[1] - 2)  # where a second bar would be
    assert colour_pixels(picture, below) == 0


def test_a_run_states_the_coating_error_with_units_as_the_terminal_does(tmp_path, taichi_cpu, record_frames):
    from spraytaichi.runner import run_scene

    scene = base_scene(output={"images": ["coating_error", "guns"], "width_px": 640, "height_px": 480})
    report = run_scene(write_scene(tmp_path, scene), tmp_path / "out", quiet=True)
    metrics = report["tasks"][0]["metrics"]
    frames = dict(record_frames)
    error_text = frames["coating_error.png"].subtitle
    scale = metrics["max_percent"]
    assert f"mean |error| {format_number(metrics['mean_percent'], scale)} %" in error_text
    assert f"bias {'+' if metrics['bias_percent'] > 0 else ''}{format_number(metrics['bias_percent'], scale)} %" in error_text
    assert [bar.label for bar in frames["coating_error.png"].bars] == ["coating error, relative to mean target [%]"]
    guns = frames["guns.png"]
    assert len(guns.bars) == 1  # the raster's guns all spray for the same time: a legend line, not a bar
    assert guns.swatches[0].text.startswith("spray time ") and guns.swatches[0].text.endswith(" s at every gun")
    for frame in frames.values():
        assert frame.scale_bar is not None and frame.scale_bar.label.endswith(" mm")
