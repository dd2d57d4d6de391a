"""Off-screen images: size, colours that match the field's sign, symmetric range, bad input."""

import numpy as np
import pytest
from matplotlib import image as mpimg

from conftest import grid_plane
from spraytaichi.errors import RenderError
from spraytaichi.render.images import render_vertex_field


@pytest.fixture(scope="module")
def plate():
    return grid_plane(size_mm=100.0, edge_mm=5.0)


def test_error_map_has_size_range_and_both_signs(plate, tmp_path):
    vertices, faces = plate
    values = vertices[:, 0] / 25.0  # -2 .. 2, negative on the left, positive on the right
    out = tmp_path / "field.png"
    info = render_vertex_field(vertices, faces, values, out, title="linear field", colorbar_label="value",
                               points=vertices[::40] + [0.0, 0.0, 30.0], point_values=np.arange(len(vertices[::40])),
                               point_label="index", width_px=640, height_px=480)
    picture = mpimg.imread(out)[:, :, :3]
    assert picture.shape[:2] == (480, 640)
    assert info["range"] == [-2.0, 2.0]
    red = (picture[:, :, 0] > 0.6) & (picture[:, :, 2] < 0.3)
    blue = (picture[:, :, 2] > 0.5) & (picture[:, :, 0] < 0.3)
    assert red.sum() > 500 and blue.sum() > 500
    # the mesh's left half (x < 0) is drawn blue and its right half red
    rows, cols = np.nonzero(red)
    rows_b, cols_b = np.nonzero(blue[:, : int(0.8 * 640)])
    assert np.median(cols_b) < np.median(cols[cols < int(0.8 * 640)])


def test_non_symmetric_range_and_bad_input(plate, tmp_path):
    vertices, faces = plate
    values = 1.0 + vertices[:, 1] / 100.0
    info = render_vertex_field(vertices, faces, values, tmp_path / "h.png", title="height", colorbar_label="mm",
                               cmap="viridis", symmetric=False, width_px=400, height_px=300)
    assert info["range"] == pytest.approx([0.5, 1.5])
    bad = values.copy()
    bad[[3, 7]] = np.nan
    with pytest.raises(RenderError, match="2 NaN"):
        render_vertex_field(vertices, faces, bad, tmp_path / "nan.png", title="x", colorbar_label="x")
    assert not (tmp_path / "nan.png").exists()
