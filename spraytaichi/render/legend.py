"""Words and numbers around the off-screen pictures: subtitles, one-value legends, the scale-bar length.

Labels follow the form "name [unit]" (e.g. "coating height [mm]"); `split_label` takes them apart so
that a subtitle or a legend can put the unit after each number.
"""

from __future__ import annotations

import re

import numpy as np

# spread / max|value| below which a field counts as one value (float round-off, not data)
CONSTANT_SPREAD = 1e-9
SCALE_BAR_FRACTION = 0.2
_LABEL = re.compile(r"^\s*(?P<name>.*?)\s*\[(?P<unit>[^\]]*)\]\s*$")


def split_label(label):
    """(name, unit) strs of a label "name [unit]"; a label without brackets is all name, unit ""."""
    match = _LABEL.match(label)
    if match is None:
        return label.strip(), ""
    return match["name"], match["unit"]


def format_number(x, scale):
    """Short text for a float: 4 significant digits; round-off below 1e-9 * scale shows as 0."""
    x = float(x)
    if abs(x) <= 1e-9 * scale:
        x = 0.0
    return f"{x:.4g}"


def with_unit(text, unit):
    """A number's text followed by its unit ("0.54 %", "12 mm"); the text alone for no unit."""
    return f"{text} {unit}" if unit else text


def is_constant(values):
    """True when values (n,) hold one value: max - min at most CONSTANT_SPREAD * max|value|."""
    values = np.asarray(values, dtype=np.float64)
    spread = float(np.max(values) - np.min(values))
    return spread <= CONSTANT_SPREAD * float(np.max(np.abs(values)))


def value_summary(values, unit):
    """Subtitle (str) of a field values (n,) in unit: its min, max and mean and the vertex count."""
    scale = float(np.max(np.abs(values)))
    parts = [f"{word} {with_unit(format_number(x, scale), unit)}"
             for word, x in (("min", np.min(values)), ("max", np.max(values)), ("mean", np.mean(values)))]
    return "   ".join(parts) + f"   ({len(values):,} vertices)"


def error_summary(errors, unit="%"):
    """Subtitle (str) of a coating-error field errors (n,) in unit: what the error is, the mean |error|
    (what the terminal and report.json call "mean"), the bias (mean signed error), min, max, count."""
    scale = float(np.max(np.abs(errors)))
    mean_abs = with_unit(format_number(np.mean(np.abs(errors)), scale), unit)
    bias = float(np.mean(errors))
    bias_text = with_unit(("+" if bias > 1e-9 * scale else "") + format_number(bias, scale), unit)
    low = with_unit(format_number(np.min(errors), scale), unit)
    high = with_unit(format_number(np.max(errors), scale), unit)
    return (f"error = (coating - target) / mean target:   mean |error| {mean_abs}   bias {bias_text}   "
            f"min {low}   max {high}   ({len(errors):,} vertices)")


def constant_legend(label, value, where):
    """One legend line (str) for a field with one value: "spray time 0.002 s at every gun".

    label "name [unit]"; value float; where: what carries the value ("gun", "vertex").
    """
    name, unit = split_label(label)
    return f"{name} {with_unit(format_number(value, abs(value)), unit)} at every {where}"


def round_length_mm(mm_per_px, width_px):
    """A round scale-bar length (float mm) of the 1-2-5 series (10, 20, 50, 100, 200 mm, ...) closest
    (on a log scale) to SCALE_BAR_FRACTION of width_px pixels at mm_per_px mm per pixel."""
    wanted = SCALE_BAR_FRACTION * width_px * mm_per_px
    decade = 10.0 ** np.floor(np.log10(wanted))
    candidates = np.array([1.0, 2.0, 5.0, 10.0]) * decade
    best = candidates[np.argmin(np.abs(np.log(candidates / wanted)))]
    return float(np.round(best, 12))


def length_text(length_mm):
    """Label of a scale bar of length_mm: "50 mm", "0.5 mm", "2 m" from 1000 mm on."""
    if length_mm >= 1000.0:
        return f"{length_mm / 1000.0:g} m"
    return f"{length_mm:g} mm"
