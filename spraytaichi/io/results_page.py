"""The results page of a run: `index.html` in the result folder (static, no server, no network).

One page with the scene file, the run's facts (version, machine, mesh, wall time), and per task its
metrics as a table, its images and links to every other file it wrote (CSV tables, the RAPID module).
Everything the page names is a relative link into the same folder, so the folder can be copied or
zipped and still opens in any browser. The CSS is inline; there is no script.
"""

from __future__ import annotations

import html
import math
from pathlib import Path

PAGE_NAME = "index.html"
IMAGE_SUFFIXES = (".png", ".jpg", ".jpeg", ".svg")

STYLE = """
body { font-family: sans-serif; margin: 2em auto; max-width: 1100px; color: #222; }
h1 { font-size: 1.6em; } h2 { font-size: 1.25em; border-bottom: 1px solid #ccc; padding-bottom: .2em; }
table { border-collapse: collapse; margin: .5em 0 1em; }
td, th { border: 1px solid #ddd; padding: .2em .6em; text-align: left; font-size: .92em; }
td.number { text-align: right; font-variant-numeric: tabular-nums; }
figure { display: inline-block; margin: .5em; vertical-align: top; }
figure img { max-width: 520px; border: 1px solid #ddd; }
figcaption { font-size: .85em; color: #555; }
pre { background: #f6f6f6; padding: .8em; overflow-x: auto; font-size: .85em; }
"""


def flatten(values: dict, prefix: str = "") -> list[tuple[str, object]]:
    """Nested dicts as (dotted key, value) rows in their order; lists of numbers stay one value."""
    rows = []
    for key, value in values.items():
        name = f"{prefix}{key}"
        if isinstance(value, dict):
            rows += flatten(value, f"{name}.")
        else:
            rows.append((name, value))
    return rows


def format_value(value) -> tuple[str, bool]:
    """A value as page text, and whether it is a number (right-aligned)."""
    if isinstance(value, bool) or value is None:
        return str(value), False
    if isinstance(value, int):
        return f"{value:,}", True
    if isinstance(value, float):
        return (f"{value:.6g}" if math.isfinite(value) else str(value)), True
    if isinstance(value, list | tuple):
        text = ", ".join(format_value(item)[0] for item in value)
        return f"[{text}]", False
    return str(value), False


def table_html(rows: list[tuple[str, object]]) -> str:
    """A two-column table (name, value)."""
    cells = []
    for name, value in rows:
        text, number = format_value(value)
        cells.append(f'<tr><th>{html.escape(name)}</th><td{" class=number" if number else ""}>'
                     f"{html.escape(text)}</td></tr>")
    return "<table>\n" + "\n".join(cells) + "\n</table>"


def records_html(records: list[dict]) -> str:
    """A table with one row per record (a list of dicts, e.g. the placement methods), columns in the
    order the keys first appear."""
    columns = list(dict.fromkeys(key for record in records for key in record))
    head = "".join(f"<th>{html.escape(str(c))}</th>" for c in columns)
    rows = []
    for record in records:
        cells = []
        for column in columns:
            text, number = format_value(record.get(column, ""))
            cells.append(f'<td{" class=number" if number else ""}>{html.escape(text)}</td>')
        rows.append("<tr>" + "".join(cells) + "</tr>")
    return f"<table>\n<tr>{head}</tr>\n" + "\n".join(rows) + "\n</table>"


def task_section(number: int, task: dict) -> str:
    """One task: its facts and metrics as tables, its images, its other report entries, links to its files."""
    kind = task.get("kind", "task")
    parts = [f'<h2 id="task-{number}">Task {number}: {html.escape(str(kind))}</h2>']
    entries = {key: value for key, value in task.items() if key not in ("kind", "files")}
    scalars = [(key, value) for key, value in entries.items() if not isinstance(value, dict | list)]
    if scalars:
        parts.append(table_html(scalars))
    metrics = entries.pop("metrics", None)
    if isinstance(metrics, dict) and metrics:
        parts.append(f"<h3>metrics</h3>\n{table_html(flatten(metrics))}")
    files = [str(name) for name in task.get("files", [])]
    images = [name for name in files if name.lower().endswith(IMAGE_SUFFIXES)]
    others = [name for name in files if name not in images]
    for name in images:
        link = html.escape(name, quote=True)
        parts.append(f'<figure><a href="{link}"><img src="{link}" alt="{link}"></a>'
                     f"<figcaption>{html.escape(name)}</figcaption></figure>")
    # the other entries, in the report's order
    for key in entries:
        value = entries[key]
        if isinstance(value, dict) and value:
            parts.append(f"<h3>{html.escape(key)}</h3>\n{table_html(flatten(value))}")
        elif isinstance(value, list) and value and all(isinstance(item, dict) for item in value):
            parts.append(f"<h3>{html.escape(key)}</h3>\n{records_html(value)}")
        elif isinstance(value, list) and value:
            parts.append(f"<h3>{html.escape(key)}</h3>\n{table_html([(str(i + 1), v) for i, v in enumerate(value)])}")
    if others:
        links = "".join(f'<li><a href="{html.escape(name, quote=True)}">{html.escape(name)}</a></li>' for name in others)
        parts.append(f"<h3>files</h3>\n<ul>{links}</ul>")
    return "\n".join(parts)


def results_page_html(report: dict, scene_text: str) -> str:
    """The page for a run's report (report.json's content) and the text of its scene file."""
    scene = report.get("scene", {})
    name = html.escape(str(scene.get("name", "scene")))
    mesh = report.get("mesh", {})
    facts = [("scene file", report.get("scene_file")), ("started (UTC)", report.get("started_utc")),
             ("wall time s", report.get("wall_time_s")), ("spraytaichi", report.get("spraytaichi_version")),
             ("compute device", report.get("arch")), ("seed", report.get("seed")),
             ("mesh", f"{mesh.get('name')}: {mesh.get('vertices', 0):,} vertices, {mesh.get('faces', 0):,} faces, "
                      f"area {mesh.get('area_mm2', 0):,.0f} mm^2"),
             ("python", report.get("machine", {}).get("python")), ("platform", report.get("machine", {}).get("platform"))]
    tasks = report.get("tasks", [])
    contents = "".join(f'<li><a href="#task-{i}">Task {i}: {html.escape(str(t.get("kind")))}</a></li>'
                       for i, t in enumerate(tasks, start=1))
    warnings = "".join(f"<li>{html.escape(str(w))}</li>" for w in report.get("scene_warnings", []))
    body = [f"<h1>spraytaichi results: {name}</h1>", table_html(facts),
            f"<ul>{contents}</ul>",
            '<p>The whole report: <a href="report.json">report.json</a>; every file of this folder: '
            '<a href="manifest.json">manifest.json</a>.</p>']
    if warnings:
        body.append(f"<h2>Scene warnings</h2><ul>{warnings}</ul>")
    body += [task_section(i, task) for i, task in enumerate(tasks, start=1)]
    body.append(f"<h2>Scene file</h2>\n<pre>{html.escape(scene_text)}</pre>")
    return ("<!DOCTYPE html>\n<html lang=\"en\">\n<head>\n<meta charset=\"utf-8\">\n"
            f"<title>spraytaichi: {name}</title>\n<style>{STYLE}</style>\n</head>\n<body>\n"
            + "\n".join(body) + "\n</body>\n</html>\n")


def write_results_page(path: Path, report: dict, scene_text: str) -> None:
    """Write index.html (see results_page_html)."""
    Path(path).write_text(results_page_html(report, scene_text), encoding="utf-8")
