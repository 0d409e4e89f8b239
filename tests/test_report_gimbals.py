"""`compare --plots --report` and `verify --json` on gimbals of 2 and 3 joints, end to end.

On the pan-tilt preset and on two gimbal files the suite does not otherwise fly (a
nod(-y) -> swivel(z) head, and a ring(x) -> fork(y) -> head(z) gimbal with products of
inertia and imbalance) each command answers without a traceback, writes every output,
and keys every per-joint figure by the gimbal's joint names in state order.
"""
from __future__ import annotations

import csv
import json
from html.parser import HTMLParser

import pytest
from gimbal_helpers import NOD_SWIVEL

from isp_codegen import cli
from isp_codegen.results.plots import FIGURE_NAMES

RING_FORK_HEAD = """
name = "ring-fork-head"
description = "three axes, ring (x) -> fork (y) -> head (z), products of inertia, imbalance"
stabilize = "attitude"
los_axis = "x"
gravity = 9.81

[[joint]]
name = "ring"
axis = "x"
inertia = [6.5e-3, 5.5e-3, 4.5e-3, 1e-5, 0.0, -2e-5]
mass = 0.8
com = [0.0, 0.0, 0.0]
viscous = 4e-3
coulomb = 5e-3

[[joint]]
name = "fork"
axis = "y"
inertia = [3.5e-3, 2.0e-3, 3.4e-3, 0.0, 3e-5, 0.0]
mass = 0.5
com = [0.0, 1e-3, 0.0]
viscous = 4e-3
coulomb = 5e-3

[[joint]]
name = "head"
axis = "z"
inertia = [5.1e-4, 2.6e-4, 3.0e-4, 2e-6, 0.0, 1e-6]
mass = 0.4
com = [1e-3, 0.0, 5e-4]
viscous = 4e-3
coulomb = 5e-3
"""

#: gimbal -> its joints in state order (from the camera inward).
GIMBALS = {"pan-tilt": ("tilt", "pan"), "nod_swivel.toml": ("swivel", "nod"),
           "ring_fork_head.toml": ("head", "fork", "ring")}
PAPER_AXES = {"roll", "pitch", "yaw"}


@pytest.fixture(scope="module")
def gimbal_files(tmp_path_factory) -> dict[str, str]:
    folder = tmp_path_factory.mktemp("gimbals")
    (folder / "nod_swivel.toml").write_text(NOD_SWIVEL)
    (folder / "ring_fork_head.toml").write_text(RING_FORK_HEAD)
    return {name: (name if not name.endswith(".toml") else str(folder / name))
            for name in GIMBALS}


class _Cells(HTMLParser):
    """The text of every table cell of the run health section, and every <img>'s alt."""

    def __init__(self):
        super().__init__()
        self.cells: list[str] = []
        self.images: list[str] = []
        self._in_cell = False
        self._in_heading = False
        self._section = ""

    def handle_starttag(self, tag, attrs):
        self._in_cell = tag == "td" and self._section == "Run health"
        self._in_heading = tag == "h2"
        if tag == "img":
            self.images.append(dict(attrs)["alt"])

    def handle_data(self, data):
        if self._in_heading:
            self._section, self._in_heading = data.strip(), False
        if self._in_cell:
            self.cells.append(data)
            self._in_cell = False


def _keys_of_every_per_joint_figure(figures: dict) -> list[tuple[str, tuple]]:
    """(where, keys) of each per-joint dict of one controller's figures in the JSON."""
    keyed = [(key, tuple(figures[key])) for key in
             ("mae", "rmse", "max_abs", "torque_rms", "torque_peak", "chattering",
              "torque_hf_share")]
    health = figures["health"]
    keyed += [("health.joints", tuple(health["joints"])),
              ("health.thresholds.joint_range_deg",
               tuple(health["thresholds"]["joint_range_deg"]))]
    if "fuzzy_usage" in figures:
        keyed.append(("fuzzy_usage.joints", tuple(figures["fuzzy_usage"]["joints"])))
    return keyed


@pytest.mark.parametrize("gimbal", list(GIMBALS))
def test_compare_plots_and_report_on_any_gimbal(gimbal, gimbal_files, tmp_path, capsys):
    joints = GIMBALS[gimbal]
    out, report = tmp_path / "out", tmp_path / "report.html"
    status = cli.main(["compare", "--gimbal", gimbal_files[gimbal], "--motion", "boat",
                       "--duration", "0.5", "--controllers", "afsmc,pid", "--out", str(out),
                       "--plots", "--report", str(report), "--json"])
    captured = capsys.readouterr()
    assert status == 0, captured.err
    assert "Traceback" not in captured.err and "not drawn" not in captured.err
    for file in ("compare.json", "compare.txt", "metrics.csv", *FIGURE_NAMES,
                 "fuzzy_usage.png"):
        assert (out / file).stat().st_size > 0, file
    payload = json.loads(captured.out)
    assert payload == json.loads((out / "compare.json").read_text())
    assert payload["gimbal"]["joints"] == list(joints)
    assert "paper" not in payload   # the paper's Table 1 is of another chain
    for name in ("afsmc", "pid"):
        for where, keys in _keys_of_every_per_joint_figure(payload["controllers"][name]):
            assert keys == joints, f"{name} {where}"
    with (out / "metrics.csv").open() as handle:
        rows = list(csv.DictReader(handle))
    assert [row["joint"] for row in rows] == list(joints) * 2
    # The report: a health row per controller and joint, by name, and every figure.
    cells = _Cells()
    cells.feed(report.read_text())
    assert set(cells.images) == {*FIGURE_NAMES, "fuzzy_usage.png"}   # every figure drawn
    rows = [c for c in cells.cells if c.startswith(("afsmc ", "pid "))]
    assert [r for r in rows if "[" not in r] == [f"{n} {j}" for n in ("afsmc", "pid") for j in joints]
    assert [r for r in rows if "sigma[" in r] == [f"afsmc sigma[{j}]" for j in joints]
    if not PAPER_AXES & set(joints):
        assert not any(word in (out / "compare.txt").read_text().lower()
                       for word in ("afsmc roll", "afsmc pitch", "afsmc yaw"))


@pytest.mark.parametrize("gimbal", list(GIMBALS))
def test_verify_json_on_any_gimbal(gimbal, gimbal_files, capsys):
    joints = GIMBALS[gimbal]
    status = cli.main(["verify", "--gimbal", gimbal_files[gimbal], "--json", "--samples", "100"])
    captured = capsys.readouterr()
    assert status in (0, 1) and "Traceback" not in captured.err
    checks = json.loads(captured.out)["gimbal"]
    assert checks["joints"] == list(joints)
    assert tuple(checks["joint_range_deg"]) == joints
    assert tuple(checks["joint_range_from"]) == joints
    for key in ("gravity_torque", "acceleration_torque"):
        figures = checks["checks"][key]["figures"]
        assert tuple(figures["torque"]) == joints and tuple(figures["coulomb"]) == joints
    assert tuple(checks["checks"]["coupling"]["figures"]["effective_inertia"]) == joints


def test_a_failing_figure_keeps_the_tables_the_json_and_the_other_figures(tmp_path, capsys,
                                                                          monkeypatch):
    """A figure that raises while drawing: compare.json, compare.txt, metrics.csv and the
    other figures are written, the report says which figure is missing and why, one
    warning names it, and the exit status is 1 (not a traceback)."""
    from isp_codegen.results import plots

    def broken(*args, **kwargs):
        raise KeyError("tilt")

    monkeypatch.setattr(plots, "figure_mae_bars", broken)
    out, report = tmp_path / "out", tmp_path / "report.html"
    status = cli.main(["compare", "--gimbal", "pan-tilt", "--motion", "sine", "--duration", "0.3",
                       "--controllers", "pid", "--out", str(out), "--plots",
                       "--report", str(report)])
    captured = capsys.readouterr()
    assert status == 1
    assert "Traceback" not in captured.err
    warnings = [line for line in captured.err.splitlines() if "not drawn" in line]
    assert warnings == ["isp: warning: mae_bars.png not drawn (KeyError: 'tilt'); the tables "
                        "and the JSON are complete"]
    assert captured.out.startswith("Mean absolute error")   # the table is still printed
    for file in ("compare.json", "compare.txt", "metrics.csv", "base_motion.png"):
        assert (out / file).is_file(), file
    assert not (out / "mae_bars.png").exists()
    assert "mae_bars.png could not be drawn: KeyError: &#x27;tilt&#x27;" in report.read_text()
