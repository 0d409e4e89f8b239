"""The HTML report: one self-contained file with the table, health, motion, figures, record."""
from __future__ import annotations

import base64
import json
import shutil
import subprocess
from html.parser import HTMLParser

import pytest

from isp_codegen import cli
from isp_codegen.results.plots import FIGURE_NAMES

PNG_MAGIC = b"\x89PNG\r\n\x1a\n"


class _Collector(HTMLParser):
    """Every <img>, every external reference and the text of the record's <script>."""

    def __init__(self):
        super().__init__()
        self.images: list[dict[str, str]] = []
        self.external: list[str] = []
        self.scripts: dict[str, str] = {}
        self._script: str | None = None
        self.text: list[str] = []

    def handle_starttag(self, tag, attrs):
        attrs = dict(attrs)
        if tag == "img":
            self.images.append(attrs)
        for key in ("src", "href"):
            value = attrs.get(key, "")
            if value and not value.startswith("data:"):
                self.external.append(value)
        if tag == "script":
            self._script = attrs.get("id", "")
            self.scripts[self._script] = ""

    def handle_endtag(self, tag):
        if tag == "script":
            self._script = None

    def handle_data(self, data):
        if self._script is not None:
            self.scripts[self._script] += data
        else:
            self.text.append(data)


@pytest.fixture(scope="module")
def report(tmp_path_factory):
    folder = tmp_path_factory.mktemp("report")
    config = folder / "limits.toml"
    config.write_text("[simulation]\ntorque_limit = [0.02, 1.0, 1.0]\n")
    path = folder / "report.html"
    status = cli.main(["compare", "--motion", "boat", "--duration", "1", "--config", str(config),
                       "--require", "pointing_max=1e-6", "--report", str(path)])
    return status, path


def test_every_figure_is_embedded_and_nothing_is_fetched(report):
    status, path = report
    assert status == 1   # the requirement is not met
    parser = _Collector()
    parser.feed(path.read_text(encoding="utf-8"))
    # Every figure the run drew: the comparison's and the fuzzy layer's usage.
    assert [img["alt"] for img in parser.images] == [*FIGURE_NAMES, "fuzzy_usage.png"]
    for img in parser.images:
        prefix = "data:image/png;base64,"
        assert img["src"].startswith(prefix)
        data = base64.b64decode(img["src"][len(prefix):], validate=True)
        assert data[:8] == PNG_MAGIC and len(data) > 10_000
    assert parser.external == []


def test_the_report_holds_table_health_motion_requirements_and_record(report):
    _, path = report
    parser = _Collector()
    parser.feed(path.read_text(encoding="utf-8"))
    text = " ".join(parser.text)
    for words in ("Mean absolute error, Eq. (43)", "Run health", "Base motion", "attitude rms",
                  "Requirements", "not met", "What produced it", "[gimbal]"):
        assert words in text, words
    # The 0.02 N m roll limit saturates: the health problem is in the report.
    assert "torque saturates: roll" in text
    record = json.loads(parser.scripts["isp-record"])
    assert record["command"] == "compare"
    assert record["config"]["simulation"]["torque_limit"] == [0.02, 1.0, 1.0]


@pytest.mark.skipif(not any(shutil.which(b) for b in ("chromium", "chromium-browser",
                                                       "google-chrome")),
                    reason="no headless browser here")
def test_a_headless_browser_renders_it(report, tmp_path):
    _, path = report
    browser = next(shutil.which(b) for b in ("chromium", "chromium-browser", "google-chrome")
                   if shutil.which(b))
    shot = tmp_path / "shot.png"
    subprocess.run([browser, "--headless", "--disable-gpu", "--no-sandbox",
                    f"--screenshot={shot}", "--window-size=1400,4000", path.as_uri()],
                   check=True, capture_output=True, timeout=120)
    assert shot.read_bytes()[:8] == PNG_MAGIC


def test_text_tables_turns_each_grid_into_a_table_and_the_rest_into_paragraphs():
    """A grid (header, rule of dashes, rows) becomes a <table> cell by cell, its last
    column whole; the line after it that is no row a paragraph; no <pre>."""
    from isp_codegen.results.report import text_tables
    from isp_codegen.results.tables import grid

    lines = ["Title of it", *grid(["name", "MAE [rad]", "note"],
                                  [["afsmc roll", "1.0e-04", "ok"], ["  paper: PID", "2.2e-02",
                                                                     "a long note"]]),
             "afsmc: healthy, and a line longer than the grid is wide", "", "after a gap"]
    html = text_tables("\n".join(lines))
    assert "<pre>" not in html and html.count("<table>") == 1
    assert "<tr><th>name</th><th>MAE [rad]</th><th>note</th></tr>" in html
    assert "<tr><td>afsmc roll</td><td>1.0e-04</td><td>ok</td></tr>" in html
    assert "<td>&emsp;paper: PID</td><td>2.2e-02</td><td>a long note</td>" in html
    assert html.startswith("<p>Title of it</p>")
    assert "<p>afsmc: healthy, and a line longer than the grid is wide</p>" in html
    assert html.endswith("<p>after a gap</p>")
