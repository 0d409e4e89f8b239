"""Every figure carries its record and agrees with the tables: units, sigma's scale, words.

The issue: fuzzy_usage.png drew sigma growing steeply where health called it level,
tracking_error.png titled its panels in rad over axes in mrad, three figures carried
no record, the report left figures out and printed its table as a sideways-scrolling
<pre>, and the output used the paper's shorthand without a word of explanation.
"""
from __future__ import annotations

import json
import re
from html.parser import HTMLParser
from types import SimpleNamespace

import numpy as np
import pytest

from isp_codegen import cli
from isp_codegen.analysis import figures
from isp_codegen.motion import SineMotion
from isp_codegen.results import plots

#: A sigma the run health calls level may move by at most this share of the drawn
#: sigma panel's height (here it moves by 1e-3 of a + sigma over the run).
LEVEL_SHARE_OF_PANEL = 0.01


def _record_of(path) -> dict:
    from PIL import Image

    with Image.open(path) as image:
        return json.loads(image.text["isp-record"])


def _afsmc_run(rng: np.random.Generator, duration: float = 10.0):
    """An afsmc-like run: sigma growing linearly by 1e-3 of a = 1 over the run (health:
    level), f drifting off the identity, joints roll, pitch, yaw."""
    t = np.linspace(0.0, duration, 2001)
    sigma = np.outer(t / duration, [1e-3, 5e-4, 2e-3])
    f = np.repeat(np.eye(3)[None], t.size, axis=0) + 1e-3 * rng.standard_normal((t.size, 3, 3))
    e = 1e-4 * np.sin(np.outer(t, [1.0, 2.0, 3.0]))
    return SimpleNamespace(t=t, e=e, tau=e, q=e, q_ref=np.zeros_like(e), w=e, dw=e,
                           joints=("roll", "pitch", "yaw"), states={"sigma": sigma, "f": f},
                           metadata={"controller": "afsmc",
                                     "controller_params": {"a": [1.0, 1.0, 1.0]}})


def _usage() -> dict:
    sets = ["NB", "NM", "ZO", "PM", "PB"]
    joint = {"set_share": {s: (1.0 if s == "ZO" else 0.0) for s in sets}, "linear_share": 1.0,
             "saturated_share": 0.0, "max_abs_s": 0.002, "sigma_start": 0.0, "sigma_end": 1e-3}
    return {"sets": sets, "joints": {j: dict(joint) for j in ("roll", "pitch", "yaw")},
            "f_start": np.eye(3).tolist(), "f_end": np.eye(3).tolist(), "f_max_change": 3e-3}


def test_fuzzy_usage_draws_a_level_sigma_level_and_says_what_health_says(tmp_path, rng):
    """sigma grows linearly by 1e-3 of a + sigma: health calls it level (0.1% over the
    window, below its 5%). The panel draws a + sigma from 0, so the line moves by under
    1% of the panel, and each label gives health's share and verdict. Catches a panel
    autoscaled to sigma alone (the line would cross the whole panel)."""
    from isp_codegen.results.health import assess

    run = _afsmc_run(rng)
    health = assess(run)
    assert not any(g["growing"] for g in health["gains"].values())
    fig = figures.figure_fuzzy_usage({"afsmc": run}, {"afsmc": _usage()}, {"afsmc": health})
    ax = fig.axes[1]
    low, high = ax.get_ylim()
    assert low == 0.0
    for line, joint in zip(ax.get_lines(), ("roll", "pitch", "yaw")):
        y = line.get_ydata()
        assert np.ptp(y) / (high - low) < LEVEL_SHARE_OF_PANEL
        share = health["gains"][f"sigma[{joint}]"]["growth_share"]
        assert f"{100 * share:+.2g}% of a + sigma (level)" in line.get_label()
    assert ax.get_ylabel() == "sliding gain a + sigma [N m s/rad]"
    words = " ".join(t.get_text() for t in ax.texts)
    assert "adaptive weights of the fuzzy torques" in words   # what "f" is, said
    plots._pyplot().close(fig)


def test_a_growing_sigma_is_drawn_growing_and_called_so(rng):
    run = _afsmc_run(rng)
    run.states["sigma"] = np.outer(run.t, [0.5, 0.5, 0.5])   # 5 against a = 1: growing
    fig = figures.figure_fuzzy_usage({"afsmc": run}, {"afsmc": _usage()})
    ax = fig.axes[1]
    low, high = ax.get_ylim()
    assert all(np.ptp(line.get_ydata()) / (high - low) > 0.5 for line in ax.get_lines())
    assert all("(still growing)" in line.get_label() for line in ax.get_lines())
    plots._pyplot().close(fig)


def test_analysis_figures_carry_the_record(tmp_path, rng):
    record = {"command": "isolation", "config_toml": "", "n": 2}
    options = plots.FigureOptions(footer="made by a test", record=record)
    path = figures.plot_fuzzy_usage({"afsmc": _afsmc_run(rng)}, {"afsmc": _usage()},
                                    tmp_path / "fuzzy_usage.png", options)
    assert _record_of(path) == record
    payload = {"frequencies_hz": [1.0, 10.0], "base_rate_amplitude_rad_s": 0.05,
               "controllers": {"pid": {"roll": {"linear": [0.1, 0.2], "nonlinear": [0.1, 0.3],
                                                "nonlinear_viscous_only": [0.1, 0.2]}}}}
    path = figures.plot_isolation(payload, tmp_path / "isolation.png", options)
    assert _record_of(path) == record


def _unit(text: str) -> str | None:
    """The unit a title's MAE is given in ("MAE 0.1 mrad") or a label's "[unit]"."""
    match = re.search(r"MAE [-+0-9.e]+ (\w+)", text) or re.search(r"\[(\w+)\]", text)
    return None if match is None else match.group(1)


def test_tracking_error_titles_and_axes_use_one_unit(rng):
    """Each panel's title gives its MAE in the unit of its axis, and the number is the
    run's MAE in that unit."""
    motion = SineMotion()
    t = np.arange(3001) * 1e-3
    w, dw = motion.rates(t)
    e = 2e-4 * np.sin(2 * np.pi * np.outer(t, [0.2, 0.15, 0.1]))
    run = SimpleNamespace(t=t, e=e, tau=e, q=e, q_ref=np.zeros_like(e), w=w, dw=dw)
    fig = plots.figure_tracking_error({"afsmc": run}, plots.FigureOptions())
    panels = [ax for ax in fig.axes if ax.get_title()]
    assert len(panels) == 3
    axis_unit = _unit(panels[0].get_ylabel())
    assert axis_unit == "mrad"
    for k, ax in enumerate(panels):
        assert _unit(ax.get_title()) == axis_unit
        mae = float(re.search(r"MAE ([-+0-9.e]+) mrad", ax.get_title()).group(1))
        assert mae == pytest.approx(1e3 * np.mean(np.abs(e[:, k])), rel=1e-2)
    plots._pyplot().close(fig)


# --- the command line: every figure reruns, the report holds them all ---------------------

class _Report(HTMLParser):
    def __init__(self):
        super().__init__()
        self.images, self.section, self.in_comparison = [], None, []
        self._heading = False

    def handle_starttag(self, tag, attrs):
        self._heading = tag == "h2"
        if tag == "img":
            self.images.append(dict(attrs)["alt"])
        if self.section == "Comparison":
            self.in_comparison.append(tag)

    def handle_endtag(self, tag):
        if tag == "h2":
            self._heading = False

    def handle_data(self, data):
        if self._heading:
            self.section = data.strip()


@pytest.fixture(scope="module")
def compared(tmp_path_factory):
    """A short comparison beside the imbalanced gimbal, with figures and a report."""
    folder = tmp_path_factory.mktemp("compared")
    report = folder / "report.html"
    status = cli.main(["compare", "--motion", "boat", "--duration", "1", "--beside",
                       "paper-imbalanced", "--out", str(folder), "--plots", "--report",
                       str(report)])
    return status, folder, report


def test_every_compare_figure_carries_the_record(compared):
    status, folder, _ = compared
    assert status == 0
    drawn = sorted(p.name for p in folder.glob("*.png"))
    assert {"fuzzy_usage.png", "gimbal_beside.png", *plots.FIGURE_NAMES} == set(drawn)
    recorded = json.loads((folder / "compare.json").read_text())["record"]
    for name in drawn:
        assert _record_of(folder / name) == recorded, name


@pytest.mark.parametrize("figure", ["fuzzy_usage.png", "gimbal_beside.png"])
def test_the_new_figures_rerun(compared, figure, capsys):
    """`isp compare --from-record FIG.png` reruns the same comparison: the same MAEs."""
    _, folder, _ = compared
    capsys.readouterr()
    assert cli.main(["compare", "--from-record", str(folder / figure), "--json"]) == 0
    again = json.loads(capsys.readouterr().out)
    first = json.loads((folder / "compare.json").read_text())
    for name, f in first["controllers"].items():
        assert again["controllers"][name]["mae"] == f["mae"]


def test_the_report_holds_every_drawn_figure_and_tables_not_pre(compared):
    _, folder, report = compared
    parser = _Report()
    text = report.read_text(encoding="utf-8")
    parser.feed(text)
    assert sorted(parser.images) == sorted(p.name for p in folder.glob("*.png"))
    assert "table" in parser.in_comparison and "pre" not in parser.in_comparison
    assert re.search(r"<td>AFSMC \(ours, boat\)</td><td>[0-9.e+-]+</td>", text)
    assert "Fuzzy layer" in text and "adaptive weights of the fuzzy torques" in text


def test_smc_chattering_is_said_once_as_by_design_not_warned(compared, capsys):
    """The by-design chattering of smc: one line in the table, no warning."""
    _, folder, _ = compared
    table = (folder / "compare.txt").read_text()
    assert table.count("smc chatters by design (sign(s) switches every sample)") == 1
    assert "smc: healthy" in table
    payload = json.loads((folder / "compare.json").read_text())
    assert not any("smc" in p and "chatter" in p for p in payload["problems"])


def test_torque_titles_and_axes_use_one_unit(rng):
    """The torque panels: RMS in the title in N m, the axis in N m."""
    motion = SineMotion()
    t = np.arange(3001) * 1e-3
    w, dw = motion.rates(t)
    tau = 0.01 * np.sin(2 * np.pi * np.outer(t, [1.0, 2.0, 3.0]))
    run = SimpleNamespace(t=t, e=tau, tau=tau, q=tau, q_ref=np.zeros_like(tau), w=w, dw=dw)
    fig = plots.figure_torques({"pid": run}, plots.FigureOptions())
    panels = [ax for ax in fig.axes if ax.get_title()]
    assert "[N m]" in panels[0].get_ylabel()
    assert all(re.search(r"RMS [-+0-9.e]+ N m$", ax.get_title()) for ax in panels)
    plots._pyplot().close(fig)
