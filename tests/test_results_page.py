"""The results page index.html: every link and image it names exists in the result folder, it uses no
network resource, and it shows the metrics of the report."""

from __future__ import annotations

import json
from html.parser import HTMLParser
from pathlib import Path

from scene_helpers import base_scene, run_cli, write_scene

from spraytaichi.io.results_page import results_page_html


class LinkCollector(HTMLParser):
    """Every href and src of a page, and its text."""

    def __init__(self):
        super().__init__()
        self.targets, self.text = [], []

    def handle_starttag(self, tag, attrs):
        for name, value in attrs:
            if name in ("href", "src"):
                self.targets.append((tag, value))

    def handle_data(self, data):
        self.text.append(data)


def page_links(folder: Path) -> LinkCollector:
    collector = LinkCollector()
    collector.feed((folder / "index.html").read_text(encoding="utf-8"))
    return collector


def test_results_page_links_exist_and_show_the_metrics(tmp_path):
    scene = base_scene(tasks=[{"simulate": {"raster": {"standoff_mm": 100, "pitch_mm": 20, "speed_mm_s": 750}}},
                              {"spray_path": {"pattern": "direction_parallel", "spacing_mm": 20,
                                              "method": "constant", "standoff_mm": 100}}],
                       output={"images": ["coating_error", "path"]})
    out = tmp_path / "result"
    assert run_cli(["run", write_scene(tmp_path, scene), "--out", out, "--quiet"]) == 0
    page = page_links(out)
    report = json.loads((out / "report.json").read_text())
    local = [(tag, target) for tag, target in page.targets if not target.startswith("#")]
    assert not [t for _, t in local if "://" in t or t.startswith("//")]  # nothing from the network
    missing = [target for _, target in local if not (out / target).is_file()]
    assert not missing, missing
    images = {target for tag, target in local if tag == "img"}
    written = {name for task in report["tasks"] for name in task["files"]}
    assert images == {name for name in written if name.endswith(".png")} and len(images) >= 2
    linked = {target for _, target in local}
    assert written <= linked and {"report.json", "manifest.json"} <= linked
    text = "".join(page.text)
    rmse = report["tasks"][1]["metrics"]["rmse_percent"]
    assert "rmse_percent" in text and f"{rmse:.6g}" in text
    assert "index.html" in json.loads((out / "manifest.json").read_text())["files"]


def test_results_page_escapes_and_tables_records():
    report = {"scene": {"name": "a <b> & c"}, "tasks": [{"kind": "placement", "files": ["x/methods.csv"],
                                                         "methods": [{"method": "lhs", "fitness": 1.5},
                                                                     {"method": "cma_es", "fitness": 1.25}],
                                                         "metrics": {"fitness": 1.25}}]}
    html_text = results_page_html(report, "name: <script>")
    assert "<script>" not in html_text and "&lt;script&gt;" in html_text and "a &lt;b&gt; &amp; c" in html_text
    assert "<th>method</th><th>fitness</th>" in html_text and "<td>cma_es</td><td class=number>1.25</td>" in html_text
