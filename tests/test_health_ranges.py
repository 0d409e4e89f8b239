"""Joint ranges by joint name: the [health] table, its defaults, its errors, and who reads it.

``[health] joint_range_deg`` is a table keyed by the gimbal's joint names (a joint left
out keeps its assumed range, by the axis letter it turns about); the run health judges
each joint against its own entry, and ``isp verify`` samples the gimbal checks within
the entries the file sets.
"""
from __future__ import annotations

import json
import math
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pytest
from gimbal_helpers import NOD_SWIVEL

from isp_codegen import cli
from isp_codegen.config import (
    PAPER_JOINT_RANGE_DEG,
    HealthSettings,
    assumed_joint_ranges,
    default_config,
    load_config,
)
from isp_codegen.errors import UserError
from isp_codegen.gimbal.gimbal_model import gimbal_model
from isp_codegen.results.health import assess


@pytest.fixture(scope="module")
def nod_swivel(tmp_path_factory) -> Path:
    path = tmp_path_factory.mktemp("gimbal") / "nod_swivel.toml"
    path.write_text(NOD_SWIVEL)
    return path


def _write(tmp_path: Path, text: str, name: str = "config.toml") -> Path:
    path = tmp_path / name
    path.write_text(text)
    return path


# --- the format ----------------------------------------------------------------------------

def test_the_papers_default_is_unchanged():
    """The paper's assumed ranges, by name: roll +-45, pitch -90..45, yaw +-180 deg;
    the same from the paper preset's axes (x, y, z) as from no gimbal at all."""
    expected = {"roll": (-45.0, 45.0), "pitch": (-90.0, 45.0), "yaw": (-180.0, 180.0)}
    assert default_config().health.joint_range_deg == expected
    assert assumed_joint_ranges(gimbal_model("paper")) == expected == PAPER_JOINT_RANGE_DEG
    assert default_config().health.joint_range_set == ()


def test_a_table_by_joint_name_sets_those_joints_and_leaves_the_others_assumed(tmp_path):
    """pan-tilt's state order is tilt, pan: a table naming pan alone sets pan's range and
    leaves tilt's assumed one (about y: -90..45 deg); the file's choice is recorded."""
    pan_tilt = gimbal_model("pan-tilt")
    config = load_config(_write(tmp_path, "[health.joint_range_deg]\npan = [-170.0, 170.0]\n"),
                         gimbal=pan_tilt)
    assert list(config.health.joint_range_deg) == ["tilt", "pan"]
    assert config.health.joint_range_deg == {"tilt": (-90.0, 45.0), "pan": (-170.0, 170.0)}
    assert config.health.joint_range_set == ("pan",)
    # The inline spelling is the same table.
    inline = load_config(_write(tmp_path, "[health]\njoint_range_deg = {pan = [-170.0, 170.0]}\n"),
                         gimbal=pan_tilt)
    assert inline.health == config.health


def test_a_list_of_rows_in_state_order_is_read_too(tmp_path):
    config = load_config(_write(tmp_path, "[health]\njoint_range_deg = [[-10.0, 10.0], "
                                          "[-20.0, 20.0], [-30.0, 30.0]]\n"))
    assert config.health.joint_range_deg == {"roll": (-10.0, 10.0), "pitch": (-20.0, 20.0),
                                             "yaw": (-30.0, 30.0)}
    with pytest.raises(UserError, match=r"2 x 2 nested list.*pan-tilt: tilt, pan"):
        load_config(_write(tmp_path, "[health]\njoint_range_deg = [[-10.0, 10.0], "
                                     "[-20.0, 20.0], [-30.0, 30.0]]\n"),
                    gimbal=gimbal_model("pan-tilt"))


@pytest.mark.parametrize("refused, accepted", [
    ("[10.0, 10.0]", "[10.0, 10.000001]"),        # min < max, strictly
    ("[180.0, -180.0]", "[-180.0, 180.0]"),
])
def test_each_range_must_rise(tmp_path, refused, accepted):
    with pytest.raises(UserError, match=r"health\.joint_range_deg\.pitch must be \[min, max\]"):
        load_config(_write(tmp_path, f"[health.joint_range_deg]\npitch = {refused}\n"))
    good = load_config(_write(tmp_path, f"[health.joint_range_deg]\npitch = {accepted}\n"))
    assert good.health.joint_range_deg["pitch"] == tuple(json.loads(accepted))


@pytest.mark.parametrize("text, words", [
    ("[health.joint_range_deg]\nroll = [-30.0, 30.0]\n",
     "health.joint_range_deg.roll: no joint 'roll' on the gimbal pan-tilt (its joints: tilt, pan)"),
    ("[health]\njoint_range_deg = 3\n", "health.joint_range_deg must be a table"),
    ('[health.joint_range_deg]\ntilt = [-30.0, "up"]\n', "health.joint_range_deg.tilt must be"),
    ("[health.joint_range_deg]\ntilt = [-30.0, 0.0, 30.0]\n", "health.joint_range_deg.tilt must"),
    ('[health]\njoint_range_set = ["tilt"]\n', "unknown key health.joint_range_set"),
])
def test_a_bad_range_is_one_error_line_naming_file_and_key(tmp_path, capsys, text, words):
    """Exit 2, one line ``isp: error: FILE: KEY ...``, no traceback, no output file."""
    config = _write(tmp_path, text)
    status = cli.main(["config", "--gimbal", "pan-tilt", "--config", str(config),
                       "--out", str(tmp_path / "out.toml")])
    err = capsys.readouterr().err
    assert status == 2
    assert err.count("\n") == 1 and err.startswith(f"isp: error: {config}: ")
    assert words in err and "Traceback" not in err
    assert not (tmp_path / "out.toml").exists()


def test_isp_config_prints_the_table_and_reads_it_back(tmp_path, capsys):
    """``isp config --gimbal pan-tilt`` prints the ranges of tilt and pan by name (the
    assumed ones as a comment to uncomment), and the file it prints loads back to the
    same settings, the same of them assumed; a range the file sets is printed as a key."""
    assert cli.main(["config", "--gimbal", "pan-tilt"]) == 0
    text = capsys.readouterr().out
    assert not any(x.startswith("joint_range_deg") for x in text.splitlines())
    line = next(x for x in text.splitlines() if "joint_range_deg = " in x)
    assert line == ("# assumed (not set; uncomment to set): joint_range_deg = "
                    "{tilt = [-90.0, 45.0], pan = [-180.0, 180.0]}")
    pan_tilt = gimbal_model("pan-tilt")
    again = load_config(_write(tmp_path, text), gimbal=pan_tilt)
    assert again.health.joint_range_deg == default_config(pan_tilt).health.joint_range_deg
    assert again.health.joint_range_set == ()
    mine = _write(tmp_path, "[health.joint_range_deg]\ntilt = [-60.0, 20.0]\n", "mine.toml")
    assert cli.main(["config", "--gimbal", "pan-tilt", "--config", str(mine)]) == 0
    lines = capsys.readouterr().out.splitlines()
    assert "joint_range_deg = {tilt = [-60.0, 20.0]}" in lines
    assert "# assumed (not set; uncomment to set): joint_range_deg = {pan = [-180.0, 180.0]}" \
        in lines


def test_a_joint_about_a_negative_axis_has_the_mirrored_range(nod_swivel):
    """nod turns about -y: a positive nod is a negative turn about y, so the assumed
    -90..45 deg about y is -45..90 deg of nod; swivel, about z, a full turn. Reading the
    description needs no derivation."""
    model = gimbal_model(nod_swivel)
    assert assumed_joint_ranges(model) == {"swivel": (-180.0, 180.0), "nod": (-45.0, 90.0)}


# --- who reads it ----------------------------------------------------------------------------

def _two_joint_run(joints, q_ref_deg):
    """A Result-like 2 s run of two joints at rest, with the given reference [deg]."""
    t = np.arange(2001) * 1e-3
    q_ref = np.radians(np.column_stack([np.full(t.size, v) for v in q_ref_deg]))
    tau = np.zeros_like(q_ref)
    return SimpleNamespace(t=t, tau=tau, e=np.zeros_like(tau), q=q_ref.copy(), q_ref=q_ref,
                           w=np.zeros((t.size, 3)), dw=np.zeros((t.size, 3)), states={},
                           extras={}, metadata={"controller": "test"}, joints=joints)


def test_the_health_judges_each_joint_by_its_own_name():
    """Tilt held at 50 deg is outside the assumed -90..45 deg of a joint about y; pan at
    50 deg is inside its full turn. A table that names tilt -90..60 clears it. Catches
    ranges taken by row from the paper's roll/pitch/yaw (tilt would get roll's +-45 and
    pan pitch's -90..45, flagging both or the wrong one)."""
    pan_tilt = gimbal_model("pan-tilt")
    run = _two_joint_run(("tilt", "pan"), (50.0, 50.0))
    health = assess(run, default_config(pan_tilt).health, gimbal=pan_tilt)
    assert list(health["joints"]) == ["tilt", "pan"]
    assert health["thresholds"]["joint_range_deg"] == {"tilt": [-90.0, 45.0],
                                                       "pan": [-180.0, 180.0]}
    reference = [p for p in health["problems"] if p["kind"] == "reference_range"]
    assert len(reference) == 1 and reference[0]["where"] == ["tilt"]
    assert "an assumed range for tilt" in reference[0]["message"]
    assert health["joints"]["pan"]["range_rad"] == pytest.approx([-math.pi, math.pi])
    wider = HealthSettings(joint_range_deg={"tilt": (-90.0, 60.0), "pan": (-180.0, 180.0)},
                           joint_range_set=("tilt",))
    assert not assess(run, wider, gimbal=pan_tilt)["problems"]


def test_a_joint_the_settings_do_not_name_takes_its_assumed_range(nod_swivel):
    """The paper's default settings (roll, pitch, yaw) on nod-swivel's run: each joint
    falls back to its own assumed range, nod's mirrored -45..90 deg."""
    model = gimbal_model(nod_swivel)
    run = _two_joint_run(("swivel", "nod"), (170.0, -50.0))
    health = assess(run, HealthSettings(), gimbal=model)
    ranges = health["thresholds"]["joint_range_deg"]
    assert ranges == {"swivel": [-180.0, 180.0], "nod": [-45.0, 90.0]}
    assert [p["where"] for p in health["problems"] if p["kind"] == "angle_range"] == [["nod"]]


def test_verify_samples_the_gimbal_checks_within_the_configs_ranges(tmp_path, capsys):
    """pan-tilt's tilt set to -30..10 deg in the config: verify's gimbal checks sample it
    there and say so; pan, not set, keeps verify's own default (a full turn);
    --joint-range overrides the config. Catches verify ignoring the config's ranges."""
    config = _write(tmp_path, "[health.joint_range_deg]\ntilt = [-30.0, 10.0]\n")
    base = ["verify", "--gimbal", "pan-tilt", "--config", str(config), "--json",
            "--samples", "50"]
    assert cli.main(base) in (0, 1)
    gimbal = json.loads(capsys.readouterr().out)["gimbal"]
    assert gimbal["joint_range_deg"] == {"tilt": [-30.0, 10.0], "pan": [-180.0, 180.0]}
    assert gimbal["joint_range_from"] == {"tilt": "the config's health.joint_range_deg",
                                          "pan": "a full turn"}
    # The coupling's worst sample lies within the ranges drawn from.
    for pair in gimbal["checks"]["coupling"]["figures"]["pairs"].values():
        tilt = pair["at_deg"][0]
        assert -30.0 <= tilt <= 10.0
    assert cli.main([*base, "--joint-range", "tilt", "-5", "5"]) in (0, 1)
    gimbal = json.loads(capsys.readouterr().out)["gimbal"]
    assert gimbal["joint_range_deg"]["tilt"] == [-5.0, 5.0]
    assert gimbal["joint_range_from"]["tilt"] == "--joint-range"


def test_verify_refuses_a_config_naming_a_joint_the_gimbal_lacks(tmp_path, capsys):
    config = _write(tmp_path, "[health.joint_range_deg]\nroll = [-30.0, 30.0]\n")
    assert cli.main(["verify", "--gimbal", "pan-tilt", "--config", str(config), "--json"]) == 2
    captured = capsys.readouterr()
    assert captured.out == ""
    assert captured.err == (f"isp: error: {config}: health.joint_range_deg.roll: no joint "
                            f"'roll' on the gimbal pan-tilt (its joints: tilt, pan)\n")
