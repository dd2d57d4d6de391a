"""The final PNG of an off-screen picture, composed with matplotlib: picture, title, subtitle, colour
bar(s) or legend entries, and a scale bar.

The layout is fixed per output size, so the 3-D picture and therefore the renderer keep one size per
output size; legends and bars go into the frame around it. The scale bar is the one thing drawn over
the picture: in the corner with the fewest part pixels, on a white box.
What is drawn is described by a `Frame`, so tests can check the texts without reading pixels.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from spraytaichi.errors import RenderError

from .colours import colormap
from .legend import length_text


@dataclass
class ColourBar:
    """A vertical colour bar: cmap over [lo, hi] with label ("name [unit]") and matplotlib's extend."""

    cmap: str
    lo: float
    hi: float
    label: str
    extend: str = "neither"


@dataclass
class Swatch:
    """One legend entry: a square of colour rgb (3,) in [0, 1] and its text."""

    rgb: tuple
    text: str


@dataclass
class ScaleBar:
    """A horizontal bar length_mm long, length_px pixels in the picture (the scale at the part's centre)."""

    length_mm: float
    length_px: float

    @property
    def label(self):
        return length_text(self.length_mm)


@dataclass
class Frame:
    """Everything drawn around the 3-D picture: texts, at most two colour bars, legend swatches, scale bar."""

    title: str
    subtitle: str = ""
    bars: list = field(default_factory=list)
    swatches: list = field(default_factory=list)
    scale_bar: ScaleBar | None = None


def figure_layout(width_px, height_px):
    """Pixel boxes (left, bottom, width, height), origin bottom-left, of the parts of the final PNG.

    Colour bars and legend entries are stacked in one column at the right of the picture.
    Returns {"size_px", "image_size_px": (w, h) ints, "image_box", "field_bar_box", "field_bar_box_alone",
    "point_bar_box", "column_box": boxes, "title_y", "subtitle_y": heights in px}.
    """
    title_h = max(56, int(0.075 * height_px))
    column_w = max(150, int(0.15 * width_px))
    bar_w = max(18, int(0.022 * width_px))
    pad = max(8, int(0.01 * width_px))
    image_w = width_px - column_w - pad
    image_h = height_px - title_h - pad
    bar_left = image_w + pad + int(0.12 * column_w)
    usable_h = image_h - 2 * pad
    field_h_alone = int(0.8 * usable_h)
    field_h = int(0.5 * usable_h)
    point_h = int(0.3 * usable_h)
    top = pad + usable_h
    return {
        "size_px": (width_px, height_px),
        "image_size_px": (image_w, image_h),
        "image_box": (0, pad, image_w, image_h),
        "title_y": height_px - 0.36 * title_h,
        "subtitle_y": height_px - 0.78 * title_h,
        "field_bar_box_alone": (bar_left, top - int(0.05 * usable_h) - field_h_alone, bar_w, field_h_alone),
        "field_bar_box": (bar_left, top - int(0.03 * usable_h) - field_h, bar_w, field_h),
        "point_bar_box": (bar_left, pad + int(0.06 * usable_h), bar_w, point_h),
        "column_box": (image_w + pad, 2 * pad, column_w - pad, usable_h),
    }


def bar_boxes(layout, n_bars, n_swatches):
    """Pixel boxes of n_bars (0..2) colour bars, and the top (px) of the legend swatches below them.

    One bar alone takes the tall box; a bar with swatches or a second bar takes the upper one, and the
    second bar the lower one. Swatches start below the last bar, or at the top of the column.
    """
    if n_bars > 2:
        raise RenderError(f"at most two colour bars fit the frame, got {n_bars}")
    column_top = layout["column_box"][1] + layout["column_box"][3]
    if n_bars == 0:
        return [], column_top
    if n_bars == 1 and n_swatches == 0:
        return [layout["field_bar_box_alone"]], None
    boxes = [layout["field_bar_box"], layout["point_bar_box"]][:n_bars]
    return boxes, boxes[-1][1] - int(0.04 * layout["image_size_px"][1])


def compose_png(out_png, picture, layout, frame):
    """Write the final PNG: picture (h, w, 3) uint8 inside the frame (a Frame) laid out by figure_layout.

    Returns {"scale_bar_box": (left, bottom, width, height) px in the picture (origin top-left) or None}.
    Raises RenderError when the file cannot be written.
    """
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    width_px, height_px = layout["size_px"]
    dpi = 100.0
    figure = Figure(figsize=(width_px / dpi, height_px / dpi), dpi=dpi, facecolor="white")
    FigureCanvasAgg(figure)
    image_axes = figure.add_axes(_fraction_box(layout["image_box"], layout))
    image_axes.imshow(picture, interpolation="none", aspect="auto")
    image_axes.set_axis_off()
    font_scale = min(width_px / 1200.0, height_px / 900.0) ** 0.5
    title_text = figure.text(0.5, layout["title_y"] / height_px, frame.title, ha="center", va="center",
                             fontsize=17 * font_scale, fontweight="bold")  # fmt: skip
    _shrink_to_width(figure, title_text, 0.92 * width_px)
    if frame.subtitle:
        subtitle_text = figure.text(0.5, layout["subtitle_y"] / height_px, frame.subtitle, ha="center",
                                    va="center", fontsize=11 * font_scale, color="0.35")  # fmt: skip
        _shrink_to_width(figure, subtitle_text, 0.96 * width_px)
    boxes, swatch_top = bar_boxes(layout, len(frame.bars), len(frame.swatches))
    for box, bar in zip(boxes, frame.bars):
        _add_colorbar(figure, _fraction_box(box, layout), bar, font_scale)
    if frame.swatches:
        _add_swatches(figure, layout, swatch_top, frame.swatches, font_scale)
    scale_box = None
    if frame.scale_bar is not None:
        scale_box = _add_scale_bar(image_axes, picture, frame.scale_bar, font_scale)
    try:
        figure.savefig(out_png, dpi=dpi, facecolor="white")
    except OSError as error:
        raise RenderError(f"cannot write image {out_png}: {error}") from error
    return {"scale_bar_box": scale_box}


def _shrink_to_width(figure, text, max_width_px):
    """Reduce the font size of a matplotlib Text so it is at most max_width_px wide (long titles)."""
    width = text.get_window_extent(renderer=figure.canvas.get_renderer()).width
    if width > max_width_px:
        text.set_fontsize(text.get_fontsize() * max_width_px / width)


def _fraction_box(box_px, layout):
    """A pixel box (left, bottom, width, height) as figure fractions."""
    width_px, height_px = layout["size_px"]
    left, bottom, width, height = box_px
    return [left / width_px, bottom / height_px, width / width_px, height / height_px]


def _add_colorbar(figure, box, bar, font_scale):
    """A vertical colour bar (a ColourBar) in box (figure fractions)."""
    from matplotlib.cm import ScalarMappable
    from matplotlib.colors import Normalize

    axes = figure.add_axes(box)
    mappable = ScalarMappable(norm=Normalize(vmin=bar.lo, vmax=bar.hi), cmap=colormap(bar.cmap))
    drawn = figure.colorbar(mappable, cax=axes, extend=bar.extend)
    drawn.set_label(bar.label, fontsize=12 * font_scale)
    drawn.ax.tick_params(labelsize=10 * font_scale)
    drawn.ax.yaxis.get_offset_text().set_fontsize(9 * font_scale)


def _add_swatches(figure, layout, top_px, swatches, font_scale):
    """Legend entries (Swatch list) from top_px down the column: a square of colour, then its text,
    wrapped at the figure's right edge."""
    from matplotlib.patches import Rectangle

    width_px, height_px = layout["size_px"]
    left = layout["column_box"][0] + 4
    size = max(12, int(0.018 * width_px))
    step = 3.2 * size
    for index, swatch in enumerate(swatches):
        bottom = top_px - size - index * step
        figure.patches.append(Rectangle((left / width_px, bottom / height_px), size / width_px, size / height_px,
                                        transform=figure.transFigure, facecolor=swatch.rgb, edgecolor="0.3",
                                        linewidth=0.8))  # fmt: skip
        figure.text((left + 1.4 * size) / width_px, (bottom + size) / height_px, swatch.text, ha="left", va="top",
                    fontsize=9.5 * font_scale, wrap=True)  # fmt: skip


def _add_scale_bar(image_axes, picture, scale_bar, font_scale):
    """Draw scale_bar over the picture (h, w, 3) uint8 in the corner with the fewest non-white pixels.

    The bar is a black rectangle exactly length_px long (axes data units are picture pixels) with its
    label above it, both on a white box (pad px around them) that sits margin px from the corner.
    Returns the white box (left, top, width, height) in picture pixels, origin top-left.
    """
    from matplotlib.patches import Rectangle

    image_h, image_w = picture.shape[:2]
    thickness = max(4.0, 0.008 * image_h)
    label_h = 20.0 * font_scale
    pad, margin = 4.0, max(6.0, 0.015 * image_w)
    box_w, box_h = scale_bar.length_px + 2 * pad, thickness + label_h + 2 * pad
    left, top = scale_bar_corner(picture, box_w + 2 * margin, box_h + 2 * margin)
    left, top = left + margin, top + margin
    image_axes.add_patch(Rectangle((left, top), box_w, box_h, facecolor="white", edgecolor="none", alpha=0.85))
    bar_top = top + box_h - pad - thickness
    image_axes.add_patch(Rectangle((left + pad, bar_top), scale_bar.length_px, thickness, facecolor="black",
                                   edgecolor="none"))  # fmt: skip
    image_axes.text(left + pad + 0.5 * scale_bar.length_px, bar_top - 2.0, scale_bar.label,
                    ha="center", va="bottom", fontsize=11 * font_scale)  # fmt: skip
    image_axes.set_xlim(-0.5, image_w - 0.5)
    image_axes.set_ylim(image_h - 0.5, -0.5)
    return (float(left), float(top), float(box_w), float(box_h))


def scale_bar_corner(picture, box_w, box_h):
    """(left, top) px of a box_w x box_h box in the corner of picture (h, w, 3) uint8 with the fewest
    non-white pixels; ties go in the order bottom-left, bottom-right, top-left, top-right."""
    image_h, image_w = picture.shape[:2]
    w, h = int(np.ceil(box_w)), int(np.ceil(box_h))
    drawn = np.any(picture < 250, axis=-1)
    corners = [(0, image_h - h), (image_w - w, image_h - h), (0, 0), (image_w - w, 0)]
    counts = [int(drawn[max(top, 0) : top + h, max(left, 0) : left + w].sum()) for left, top in corners]
    left, top = corners[int(np.argmin(counts))]
    return float(left), float(top)
