"""The documentation site: it builds with warnings as errors, its internal links hold, its
references are the tool's own, its tutorials run and say what an independent computation
says, and its pages (and an HTML report of `isp compare`) render in a real browser.

One build for the file (a copy of docs/, so that the checkout is not written to): Sphinx
with -E -W --keep-going -n, as `make docs`. It runs the two tutorials, a few closed-loop
runs of 0.5 to 2 s: tens of seconds, hence slow.
"""
from __future__ import annotations

import argparse
import json
import os
import re
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

ROOT = Path(__file__).resolve().parents[1]
DOCS = ROOT / "docs"
sys.path.insert(0, str(DOCS))
sys.path.insert(0, str(DOCS / "tools"))

pytestmark = pytest.mark.slow


@pytest.fixture(scope="module")
def site(tmp_path_factory):
    """(source copy, built site, Sphinx's output) of one build of the site."""
    pytest.importorskip("sphinx", reason="the docs extra is not installed (pip install -e '.[docs]')")
    pytest.importorskip("myst_parser", reason="the docs extra is not installed")
    pytest.importorskip("numpydoc", reason="the docs extra is not installed")
    base = tmp_path_factory.mktemp("docs")
    src, out = base / "src", base / "html"
    shutil.copytree(DOCS, src, ignore=shutil.ignore_patterns("_generated", "__pycache__"))
    done = subprocess.run([sys.executable, "-m", "sphinx", "-E", "-W", "--keep-going", "-n", "-q",
                           "-b", "html", str(src), str(out)], capture_output=True, text=True,
                          cwd=ROOT, env=dict(os.environ))
    return src, out, done


def test_site_builds_with_warnings_as_errors_and_every_internal_link_holds(site):
    from check_links import broken_links

    _, out, done = site
    assert done.returncode == 0, done.stdout + done.stderr
    assert (out / "index.html").is_file()
    assert broken_links(out) == []


def _all_flags() -> dict[str, set[str]]:
    from isp_codegen.cli import build_parser

    parser = build_parser()
    sub = next(a for a in parser._actions if isinstance(a, argparse._SubParsersAction))
    return {name: {o for a in cmd._actions for o in a.option_strings if o.startswith("--")}
            for name, cmd in sub.choices.items()}


def test_cli_reference_has_every_command_and_flag_of_the_parsers(site):
    """Read from the parsers themselves, not from the page's generator."""
    _, out, _ = site
    page = (out / "_generated" / "cli.html").read_text(encoding="utf-8")
    for name, flags in _all_flags().items():
        found = re.search(rf'<section id="isp-{name}">(.*?)</section>', page, re.S)
        assert found, f"isp {name}: no section in the CLI reference"
        section = re.sub(r"<[^>]+>", "", found.group(1))
        for flag in flags - {"--help"}:  # every command has --help
            assert re.search(rf"{flag}(?![\w-])", section), f"isp {name} {flag} missing"


#: Flags the pages name that are not `isp`'s: make's, pytest's, Sphinx's, pip's, the
#: compilers' and the browser's.
OTHER_TOOLS_FLAGS = {"--quiet", "--upgrade", "--keep-going", "--headless", "--dump-dom",
                     "--screenshot", "--no-sandbox", "--specs", "--gc-sections", "--dist",
                     "--report", "--module", "--sample", "--refresh", "--strict-markers"}


def test_pages_name_no_flag_the_tool_does_not_have():
    """Every `--flag` the README, CONTRIBUTING and the hand-written pages name is a flag
    of some `isp` command (or of another tool, listed)."""
    known = set().union(*_all_flags().values()) | OTHER_TOOLS_FLAGS | {"--help"}
    pages = [ROOT / "README.md", ROOT / "CONTRIBUTING.md", *sorted(DOCS.rglob("*.md"))]
    unknown = {}
    for page in pages:
        if "_generated" in page.parts or not page.exists():
            continue
        for flag in re.findall(r"(?<![\w-])--[a-z][a-z0-9-]*", page.read_text(encoding="utf-8")):
            if flag not in known:
                unknown.setdefault(flag, page.relative_to(ROOT).as_posix())
    assert unknown == {}


def test_package_structure_figure_draws_the_imports_the_code_has():
    """The committed figure's arrows are drawn from ``edges()``; every pair it finds is a
    real import: checked here by searching the importing package's sources."""
    import package_structure

    for a, b in package_structure.edges():
        folder = ROOT / "isp_codegen" / a if a != "(top)" else ROOT / "isp_codegen"
        files = folder.rglob("*.py") if a != "(top)" else folder.glob("*.py")
        pattern = re.compile(r"(from|import) +(isp_codegen|\.+)" + ("" if b == "(top)" else r"[\w.]*" + b))
        assert any(pattern.search(f.read_text(encoding="utf-8")) for f in files), (a, b)
    assert (DOCS / "figures" / "package_structure.png").is_file()


def test_tutorial_dynamics_agree_with_an_independent_newton_euler_model(site):
    """reproduce_paper prints ddq of the generated dynamics; the plain-NumPy Newton-Euler
    model of tests/reference_gimbal.py gives the same (to the 5 printed digits)."""
    from reference_gimbal import dynamics_full

    src, _, done = site
    assert done.returncode == 0, done.stderr
    page = (src / "_generated" / "tutorials" / "reproduce_paper.md").read_text(encoding="utf-8")
    printed = [float(v) for v in re.search(r"ddq \[roll, pitch, yaw\] \[rad/s\^2\]: \[(.*)\]", page)
               .group(1).replace("'", "").split(",")]
    inertia = [4e-4, 2.53e-4, 2.53e-4, 4.98e-3, 2.02e-3, 3.46e-3, 6.55e-3, 1.46e-3, 5.46e-3]
    expected = dynamics_full(np.array([0.1, -0.05, 0.2]), np.zeros(3), np.array([0.05, 0, 0]),
                             np.zeros(3), np.zeros(3), inertia, [0.01] * 3, [0.01] * 3)
    # 5 significant digits printed: half a unit of the last one, relative.
    np.testing.assert_allclose(printed, expected, rtol=5e-5)


#: The bench-log tutorial's fit against the preset its log was rehearsed on: identify's
#: own tolerances (tests/test_identify.py), the issue's 2 % on inertia, 10 % on viscous
#: and 5 % on Coulomb friction.
BENCH_INERTIA_RTOL, BENCH_VISCOUS_RTOL, BENCH_COULOMB_RTOL = 0.02, 0.10, 0.05


def test_bench_log_tutorial_recovers_the_presets_parameters(site):
    """The tutorial fits the CAD file (axis moments 12 % off, no friction) to a log
    rehearsed on the pan-tilt preset: its fitted file holds the preset's axis moments
    (Izz of the pan body, Iyy of the tilt body: principal, about their axes) and friction."""
    from isp_codegen.config import tomllib
    from isp_codegen.gimbal.gimbal_file import PRESET_DIR

    src, _, done = site
    assert done.returncode == 0, done.stderr
    work = src / "_generated" / "tutorials" / "bench_log"
    fitted = {j["name"]: j for j in tomllib.loads((work / "fitted.toml").read_text())["joint"]}
    preset = {j["name"]: j for j in tomllib.loads(
        (PRESET_DIR / "pan-tilt.toml").read_text())["joint"]}
    for name, axis_moment in (("pan", 2), ("tilt", 1)):
        got, truth = fitted[name], preset[name]
        assert got["inertia"][axis_moment] == pytest.approx(truth["inertia"][axis_moment],
                                                            rel=BENCH_INERTIA_RTOL), name
        assert got["viscous"] == pytest.approx(truth["viscous"], rel=BENCH_VISCOUS_RTOL), name
        assert got["coulomb"] == pytest.approx(truth["coulomb"], rel=BENCH_COULOMB_RTOL), name
    assert sorted(p.name for p in (work / "firmware").iterdir()) == ["isp_pid.c", "isp_pid.h"]


def test_own_gimbal_tutorial_wrote_its_outputs_for_its_two_joints(site):
    """The file's joints are listed base outward (pan, tilt); the state order, and so the
    embedded header's indices, runs from the camera inward: tilt 0, pan 1."""
    src, _, done = site
    assert done.returncode == 0, done.stderr
    work = src / "_generated" / "tutorials" / "own_gimbal"
    header = (work / "embedded" / "isp_afsmc.h").read_text()
    assert re.search(r"#define ISP_AFSMC_N_JOINTS 2\b", header)
    assert re.search(r"#define ISP_AFSMC_JOINT_TILT 0\b", header)
    assert re.search(r"#define ISP_AFSMC_JOINT_PAN\s+1\b", header)
    compare = json.loads((work / "out" / "compare.json").read_text())
    assert set(compare["controllers"]["afsmc"]["mae"]) == {"pan", "tilt"}
    summary = json.loads((work / "sweep" / "summary.json").read_text())
    assert summary["runs"] == 4
    mae = summary["controllers"]["afsmc"]["metrics"]["mae_pan"]
    assert mae["min"] <= mae["median"] <= mae["max"]


def test_every_key_and_file_a_tutorial_run_wrote_has_its_page(site):
    """The outputs page names each key of compare.json (its top and each controller's)
    and of the sweep's summary.json, and each file compare and sweep wrote, as the runs of
    the tutorial wrote them (not a list kept by hand)."""
    src, _, done = site
    assert done.returncode == 0, done.stderr
    page = (DOCS / "reference" / "outputs.md").read_text(encoding="utf-8")
    work = src / "_generated" / "tutorials" / "own_gimbal"
    compare = json.loads((work / "out" / "compare.json").read_text())
    summary = json.loads((work / "sweep" / "summary.json").read_text())
    keys = {*compare, *compare["controllers"]["afsmc"], *summary}
    files = {p.name for p in (work / "out").iterdir()} | {p.name for p in (work / "sweep").iterdir()}
    files -= {"report.html"}  # --report's name is the user's
    missing = sorted(k for k in keys | files if f"`{k}`" not in page)
    assert missing == []
    columns = (work / "sweep" / "runs.csv").read_text().splitlines()[0].split(",")
    for column in columns:
        generic = re.sub(r"_(pan|tilt)$", "_<joint>", column)
        assert generic.startswith("joint.") or f"`{generic}`" in page, column


def _browser() -> str | None:
    for name in ("chromium", "chromium-browser", "google-chrome", "google-chrome-stable"):
        path = shutil.which(name)
        if path:
            return path
    return None


#: Run after the page loads: every image's source, whether it finished loading and its
#: decoded width, as JSON in an element that --dump-dom then prints.
PROBE = """<script>window.addEventListener('load', function () {
var r = Array.from(document.images).map(function (i) {
  return [i.getAttribute('src').slice(0, 80), i.complete, i.naturalWidth]; });
var h = document.querySelector('h1');
var pre = document.createElement('pre'); pre.id = 'isp-probe';
pre.textContent = JSON.stringify({images: r, h1: h ? h.textContent : null});
document.body.appendChild(pre); });</script>"""


def _render(browser: str, page: Path) -> dict:
    """Open ``page`` (a copy with the probe beside it) in headless Chromium; the probe's
    finding."""
    probe = page.with_name(f"_probe_{page.name}")
    probe.write_text(page.read_text(encoding="utf-8").replace("</body>", PROBE + "</body>"),
                     encoding="utf-8")
    done = subprocess.run([browser, "--headless", "--no-sandbox", "--disable-gpu",
                           "--allow-file-access-from-files", "--virtual-time-budget=10000",
                           "--dump-dom", probe.as_uri()], capture_output=True, text=True,
                          timeout=120)
    probe.unlink()
    found = re.search(r'<pre id="isp-probe">(.*?)</pre>', done.stdout, re.S)
    assert found, f"{page.name}: no probe in the browser's DOM ({done.stderr[-500:]})"
    import html

    return json.loads(html.unescape(found.group(1)))


def test_pages_and_an_html_report_render_with_their_figures_in_a_browser(site):
    browser = _browser()
    if browser is None:
        pytest.skip("no Chromium on this machine (Debian: apt-get install chromium; .ci/run installs it)")
    src, out, done = site
    assert done.returncode == 0, done.stderr
    report = src / "_generated" / "tutorials" / "own_gimbal" / "out" / "report.html"
    pages = {out / "_generated" / "tutorials" / "own_gimbal.html": 2,
             out / "guide" / "compare.html": 4,
             out / "how-it-works.html": 1,
             out / "index.html": 1,
             report: 4}
    for page, least in pages.items():
        found = _render(browser, page)
        assert found["h1"], f"{page.name}: no heading rendered"
        images = found["images"]
        assert len(images) >= least, (page.name, images)
        broken = [src for src, complete, width in images if not (complete and width > 0)]
        assert broken == [], f"{page.name}: images not loaded: {broken}"
