"""Traceability: every output carries the record of what produced it, and reproduces from it."""
from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
from PIL import Image

from isp_codegen import __version__, cli
from isp_codegen.config import Config
from isp_codegen.results import record
from isp_codegen.results.plots import FIGURE_NAMES

#: A non-default gimbal, friction, torque limit, controller rate and sea: everything
#: the issue found missing from compare.json.
CONFIG = """
[gimbal]
inertia = [6e-4, 4e-4, 4e-4, 6e-3, 3e-3, 4e-3, 8e-3, 2e-3, 7e-3]
viscous = [0.02, 0.02, 0.02]
coulomb = [0.015, 0.01, 0.01]
[simulation]
controller_rate = 10000.0
torque_limit = [0.8, 1.0, inf]
[motion.boat]
hs = 1.5
tp = 6.0
seed = 7
"""


def _run(capsys, *args: str) -> tuple[int, str, str]:
    status = cli.main(list(args))
    captured = capsys.readouterr()
    return status, captured.out, captured.err


@pytest.fixture(scope="module")
def compared(tmp_path_factory):
    """One comparison with figures and a report (drawn once for the module), and its JSON."""
    folder = tmp_path_factory.mktemp("record")
    config = folder / "gimbal.toml"
    config.write_text(CONFIG)
    out = folder / "out"
    status = cli.main(["compare", "--motion", "boat", "--duration", "0.4", "--config", str(config),
                       "--controllers", "afsmc,pid", "--require", "pointing_max=1", "--out",
                       str(out), "--plots", "--report", str(out / "report.html")])
    assert status == 0
    return out, json.loads((out / "compare.json").read_text())


def test_the_record_holds_the_whole_configuration(compared):
    out, payload = compared
    rec = payload["record"]
    assert rec["tool"] == {"name": "isp_codegen", "version": __version__}
    assert rec["generated"]["stamp"] == record.generated_stamp() and rec["generated"]["banner"]
    config = rec["config"]
    assert config["gimbal"]["inertia"][0] == 6e-4 and config["gimbal"]["coulomb"][0] == 0.015
    assert config["simulation"]["torque_limit"] == [0.8, 1.0, "inf"]
    assert config["simulation"]["controller_rate"] == 10000.0
    assert rec["motion"]["seed"] == 7 and rec["motion"]["hs"] == 1.5
    assert rec["arguments"]["controllers"] == "afsmc,pid" and rec["arguments"]["duration"] == 0.4
    assert rec["command_line"].startswith("isp compare --motion boat --duration 0.4")
    # The TOML reads back to the same configuration as the file it came from.
    assert record.config_of(rec, "test").to_dict() == record.config_of(
        {"config_toml": rec["config_toml"]}, "again").to_dict()
    assert json.loads((out / "metrics.csv.json").read_text())["record"] == rec
    for name in FIGURE_NAMES:
        with Image.open(out / name) as image:
            assert json.loads(image.text[record.PNG_KEY]) == rec


@pytest.mark.parametrize("source", ["compare.json", "torques.png", "report.html"])
def test_one_command_reproduces_the_comparison(compared, capsys, source):
    out, payload = compared
    status, text, _ = _run(capsys, "compare", "--from-record", str(out / source), "--json")
    again = json.loads(text)
    assert status == 0
    assert again["controllers"] == payload["controllers"]   # the same numbers, bit for bit
    assert again["record"]["config"] == payload["record"]["config"]
    assert again["requirements"] == payload["requirements"]


def test_from_record_refuses_run_flags_and_other_commands(compared, capsys, tmp_path):
    out, _ = compared
    status, _, err = _run(capsys, "compare", "--from-record", str(out / "compare.json"),
                          "--duration", "1")
    assert status == 2 and "drop --duration" in err and err.count("\n") == 1
    status, _, err = _run(capsys, "simulate", "--from-record", str(out / "compare.json"))
    assert status == 2 and "isp compare --from-record" in err
    plain = tmp_path / "plain.json"
    plain.write_text("{}")
    status, _, err = _run(capsys, "compare", "--from-record", str(plain))
    assert status == 2 and "holds no record" in err


def test_a_run_csv_reproduces_from_its_sidecar(tmp_path, capsys):
    log = tmp_path / "imu.csv"
    t = np.arange(0.0, 1.0 + 1e-9, 0.01)
    log.write_text("t,p,q,r\n" + "\n".join(f"{x:.2f},{0.2 * np.sin(3 * x):.6f},0.01,0"
                                            for x in t) + "\n")
    first = tmp_path / "first.csv"
    status, _, _ = _run(capsys, "simulate", "--controller", "afsmc", "--motion", f"csv:{log}",
                        "--duration", "1", "--out", str(first))
    assert status == 0
    side = json.loads((tmp_path / "first.csv.json").read_text())
    rec = side["metadata"]["record"]
    assert rec["motion"]["sha256"] and Path(rec["arguments"]["motion"][4:]).is_absolute()
    second = tmp_path / "second.csv"
    status, _, _ = _run(capsys, "simulate", "--from-record", str(tmp_path / "first.csv.json"),
                        "--out", str(second))
    assert status == 0
    assert second.read_text() == first.read_text()
    # A log that changed since is refused.
    log.write_text(log.read_text().replace("0.01,0\n", "0.02,0\n", 1))
    status, _, err = _run(capsys, "simulate", "--from-record", str(tmp_path / "first.csv.json"))
    assert status == 2 and "has changed since the record" in err


def test_npz_carries_the_record(tmp_path, capsys):
    out = tmp_path / "run.npz"
    status, _, _ = _run(capsys, "simulate", "--controller", "pid", "--motion", "sine",
                        "--duration", "0.2", "--out", str(out))
    assert status == 0
    rec = record.read(out)
    assert rec["command"] == "simulate" and rec["arguments"]["controller"] == "pid"
    assert record.config_of(rec, "npz").to_dict() == Config().to_dict()
