"""The final PNG of an off-screen picture, composed with matplotlib: picture, title, colour bar(s).

The layout is fixed per output size (with or without the point colour bar), so the 3-D picture and
therefore the renderer keep one size per output size.
"""

from __future__ import annotations

from spraytaichi.errors import RenderError

from .colours import colormap


def figure_layout(width_px, height_px):
    """Pixel boxes (left, bottom, width, height), origin bottom-left, of the parts of the final PNG.

    Colour bars are stacked in one column at the right of the picture.
    Returns {"size_px", "image_size_px": (w, h) ints, "image_box", "field_bar_box", "field_bar_box_alone",
    "point_bar_box": boxes, "title_y", "subtitle_y": heights in px}.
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
    }


def compose_png(out_png, picture, layout, *, title, subtitle, field, point_bar):
    """Write the final PNG: picture (h, w, 3) uint8 with title, subtitle and colour bar(s).

    layout: the dict of figure_layout; field = (cmap, lo, hi, label, extend); point_bar = the same tuple
    for the points, or None. Raises RenderError when the file cannot be written.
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
    title_text = figure.text(0.5, layout["title_y"] / height_px, title, ha="center", va="center",
                             fontsize=17 * font_scale, fontweight="bold")  # fmt: skip
    _shrink_to_width(figure, title_text, 0.92 * width_px)
    figure.text(0.5, layout["subtitle_y"] / height_px, subtitle, ha="center", va="center",
                fontsize=11 * font_scale, color="0.35")  # fmt: skip
    field_box = layout["field_bar_box"] if point_bar is not None else layout["field_bar_box_alone"]
    _add_colorbar(figure, _fraction_box(field_box, layout), *field, font_scale)
    if point_bar is not None:
        _add_colorbar(figure, _fraction_box(layout["point_bar_box"], layout), *point_bar, font_scale)
    try:
        figure.savefig(out_png, dpi=dpi, facecolor="white")
    except OSError as error:
        raise RenderError(f"cannot write image {out_png}: {error}") from error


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


def _add_colorbar(figure, box, cmap, lo, hi, label, extend, font_scale):
    """A vertical colour bar in box (figure fractions) for cmap over [lo, hi] with label."""
    from matplotlib.cm import ScalarMappable
    from matplotlib.colors import Normalize

    axes = figure.add_axes(box)
    mappable = ScalarMappable(norm=Normalize(vmin=lo, vmax=hi), cmap=colormap(cmap))
    bar = figure.colorbar(mappable, cax=axes, extend=extend)
    bar.set_label(label, fontsize=12 * font_scale)
    bar.ax.tick_params(labelsize=10 * font_scale)
    bar.ax.yaxis.get_offset_text().set_fontsize(9 * font_scale)
