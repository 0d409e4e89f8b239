"""`--gimbal` on the command line: compare, simulate, verify and config fly any gimbal.

Per-joint figures come under the joints' names; two-joint gimbals work end to end;
bad gimbal or motion input keeps the contract (one line, exit 2, nothing written).
"""
from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest

from isp_codegen import cli
from isp_codegen.config import load_config
from isp_codegen.gimbal.gimbal_model import gimbal_model

CONTRACT_KEYS = ("mae", "rmse", "max_abs", "torque_rms", "chattering")
#: The PID's torque on the imbalanced twin minus the balanced one, against the twin's
#: load, in 90 % of the samples after 0.2 s: the two runs' errors differ a little, and
#: with them the other torques (observed 0.2-0.8 % of the load's peak on the boat). The
#: other 10 % hold the Coulomb reversals, which the two runs reach a little apart: there
#: the difference is the friction's 2F jump, up to 20 times the load's peak, so a mean
#: would measure the reversals' timing, not the load. A load left out or of the wrong
#: sign would be 100-200 %.
LOAD_TRACKING_RTOL = 0.1
#: The share of the samples held to it.
LOAD_TRACKING_QUANTILE = 90
#: A user's own gimbal: a roll-tilt head (x, then -y), a camera looking along x,
#: a little nose-heavy; not like any preset.
USER_GIMBAL = """\
name = "roll-tilt"
stabilize = "direction"
los_axis = "x"

[[joint]]
name = "bank"
axis = "x"
inertia = [5e-4, 7e-4, 6e-4, 0.0, 0.0, 1e-5]
mass = 0.4
com = [0.0, 0.001, -0.01]
viscous = 2e-3
coulomb = 3e-3

[[joint]]
name = "nod"
axis = "-y"
inertia = [3e-4, 4e-4, 4e-4, 0.0, 2e-6, 0.0]
mass = 0.5
com = [0.0008, 0.0, 0.0002]
viscous = 2e-3
coulomb = 3e-3
"""


@pytest.fixture(scope="module")
def user_gimbal(tmp_path_factory) -> Path:
    path = tmp_path_factory.mktemp("gimbal") / "roll-tilt.toml"
    path.write_text(USER_GIMBAL)
    return path


def _run(capsys, *args: str) -> tuple[int, str, str]:
    status = cli.main(list(args))
    captured = capsys.readouterr()
    return status, captured.out, captured.err


def _check_joints(payload: dict, joints: tuple[str, ...]) -> None:
    assert payload["gimbal"]["joints"] == list(joints)
    assert set(payload["controllers"]) == {"afsmc", "pid", "smc"}
    for figures in payload["controllers"].values():
        for key in CONTRACT_KEYS:
            assert list(figures[key]) == list(joints), key
            assert all(math.isfinite(v) and v >= 0 for v in figures[key].values())
        assert 0 <= figures["pointing_error_mean"] <= figures["pointing_error_max"] < 0.1
        assert figures["mae"][joints[0]] > 0         # the base moved the joints


@pytest.mark.parametrize("gimbal", ["pan-tilt", "yaw-roll-pitch", "user"])
def test_compare_gives_per_joint_figures_under_the_joints_names(capsys, gimbal, user_gimbal):
    spec = str(user_gimbal) if gimbal == "user" else gimbal
    status, out, _ = _run(capsys, "compare", "--gimbal", spec, "--motion", "boat",
                          "--duration", "0.5", "--json")
    assert status == 0
    payload = json.loads(out)
    _check_joints(payload, gimbal_model(spec).joints)
    assert "paper" not in payload     # the paper's Table 1 is about the paper's chain


@pytest.mark.slow
@pytest.mark.parametrize("gimbal", ["pan-tilt", "yaw-roll-pitch", "user"])
def test_compare_over_20_s_of_boat_motion(capsys, gimbal, user_gimbal):
    spec = str(user_gimbal) if gimbal == "user" else gimbal
    status, out, _ = _run(capsys, "compare", "--gimbal", spec, "--motion", "boat",
                          "--duration", "20", "--json")
    assert status == 0
    payload = json.loads(out)
    _check_joints(payload, gimbal_model(spec).joints)
    assert payload["duration_s"] == 20.0


def test_the_table_names_the_joints_and_leaves_the_paper_out(capsys):
    status, out, _ = _run(capsys, "compare", "--gimbal", "pan-tilt", "--motion", "sine",
                          "--duration", "0.3")
    assert status == 0
    header = next(line for line in out.splitlines() if line.startswith("Algorithm"))
    assert header.split()[1:] == ["Tilt", "[rad]", "Pan", "[rad]"]
    assert "paper:" not in out and "afsmc tilt" in out and "afsmc pan" in out


def test_beside_flies_the_imbalanced_twin_with_its_load(capsys, tmp_path):
    out_dir = tmp_path / "out"
    status, out, err = _run(capsys, "compare", "--motion", "boat", "--duration", "0.5", "--json",
                            "--beside", "paper-imbalanced", "--out", str(out_dir))
    assert status == 0, err
    payload = json.loads(out)
    beside = payload["beside"]
    assert beside["gimbal"]["name"] == "paper-imbalanced"
    assert set(beside["controllers"]) == {"afsmc", "pid", "smc"}
    for name, load in beside["load_torque_rms"].items():
        assert all(v == 0 for v in load["paper"].values())          # balanced
        # A few g cm of imbalance under gravity: 1e-4 to 1e-3 N m on every joint.
        assert all(1e-5 < v < 1e-2 for v in load["paper-imbalanced"].values()), name
    assert "paper-imbalanced beside paper" in (out_dir / "compare.txt").read_text()


def test_the_torque_difference_follows_the_imbalance_load(tmp_path):
    """What gimbal_beside.png draws: the same controller on the imbalanced twin needs, on
    top of its balanced torque, the load of its imbalance (once the start-up is over)."""
    from isp_codegen.loop.simulate import simulate
    from isp_codegen.motion import RatesMemo, motion_from_spec
    from isp_codegen.results.plots import plot_beside

    paper, twin = gimbal_model("paper"), gimbal_model("paper-imbalanced")
    motion = RatesMemo(motion_from_spec("boat"))
    balanced = {"pid": simulate("pid", motion, 1.0, gimbal=paper)}
    imbalanced = {"pid": simulate("pid", motion, 1.0, gimbal=twin)}
    load = twin.load_torque(imbalanced["pid"].q, imbalanced["pid"].specific_force)
    settled = imbalanced["pid"].t > 0.2
    difference = (imbalanced["pid"].tau - balanced["pid"].tau)[settled]
    scale = np.abs(load[settled]).max(axis=0)
    assert np.all(scale > 1e-4)                       # a few g cm under gravity
    residual = np.percentile(np.abs(difference - load[settled]), LOAD_TRACKING_QUANTILE, axis=0)
    assert np.all(residual < LOAD_TRACKING_RTOL * scale), residual / scale
    path = plot_beside(paper, twin, balanced, imbalanced, None, tmp_path / "beside.png")
    assert path.stat().st_size > 0


def test_simulate_writes_a_two_joint_run(capsys, tmp_path):
    path = tmp_path / "run.csv"
    status, out, _ = _run(capsys, "simulate", "--gimbal", "pan-tilt", "--controller", "afsmc",
                          "--motion", "boat", "--duration", "0.2", "--out", str(path))
    assert status == 0
    assert "tilt" in out and "pan" in out
    header = path.read_text().splitlines()[0].split(",")
    assert header[:3] == ["t_s", "joint_angle_tilt_rad", "joint_angle_pan_rad"]


def test_config_for_a_gimbal_loads_back_for_it(capsys, tmp_path):
    path = tmp_path / "pan-tilt.toml"
    status, _, _ = _run(capsys, "config", "--gimbal", "pan-tilt", "--out", str(path))
    assert status == 0
    text = path.read_text()
    assert "[gimbal]" not in text and "tilt: the paper's pitch row" in text
    model = gimbal_model("pan-tilt")
    config = load_config(path, gimbal=model)
    np.testing.assert_array_equal(config.pid.kp, model.law_defaults()["pid"].kp)
    status, out, _ = _run(capsys, "simulate", "--gimbal", "pan-tilt", "--config", str(path),
                          "--controller", "pid", "--motion", "sine", "--duration", "0.05")
    assert status == 0


def test_verify_checks_any_gimbal(capsys):
    status, out, _ = _run(capsys, "verify", "--gimbal", "yaw-roll-pitch", "--json",
                          "--samples", "2000")
    data = json.loads(out)
    assert data["checks"] == {}          # the paper's assumptions are about its chain
    checks = data["gimbal"]["checks"]
    assert set(checks) == {"coupling", "gravity_torque", "acceleration_torque", "torque_headroom"}
    # The handheld gimbal's tilt body has products of inertia and its arms are off O.
    assert checks["coupling"]["status"] == "fails" and checks["coupling"]["value"] > 0.1
    assert checks["gravity_torque"]["status"] == "fails"
    assert status == 1
    status, out, _ = _run(capsys, "verify", "--json", "--samples", "2000")
    data = json.loads(out)
    assert status == 0 and "assumption_1" in data["checks"]
    assert data["gimbal"]["safe_simplifications"] == ["coupling", "gravity_torque",
                                                      "acceleration_torque", "torque_headroom"]


def test_verify_coupling_of_the_papers_gimbal_by_hand(capsys):
    """Roll and yaw couple through I_Rx sin(theta): M_13 = -I_Rx sin(theta) and
    M_33 = I_Yz + (I_Px + I_Rx) sin^2 + cos^2 (I_Pz + I_Rz) (I_Ry = I_Rz), largest at
    the end of the pitch range, theta = -10 deg."""
    status, out, _ = _run(capsys, "verify", "--json", "--samples", "20000")
    coupling = json.loads(out)["gimbal"]["checks"]["coupling"]
    i_rx, i_rz, i_px, i_pz, i_yz = 4e-4, 2.53e-4, 4.98e-3, 3.46e-3, 5.46e-3
    s, c = np.sin(np.radians(-10)), np.cos(np.radians(-10))
    m33 = i_yz + (i_px + i_rx) * s ** 2 + c ** 2 * (i_pz + i_rz)
    by_hand = i_rx * abs(s) / np.sqrt(i_rx * m33)
    # 20000 uniform samples come within ~1e-3 deg of -10 deg: 1e-4 of the value.
    assert by_hand * (1 - 1e-3) < coupling["value"] <= by_hand * (1 + 1e-12)
    assert coupling["figures"]["pairs"]["pitch-yaw"]["max"] < 1e-12    # I_Ry = I_Rz


@pytest.mark.parametrize("args, message", [
    (["compare", "--gimbal", "no-such-gimbal", "--motion", "sine", "--duration", "0.1"],
     "neither a gimbal preset"),
    (["compare", "--gimbal", "pan-tilt", "--beside", "paper", "--motion", "sine",
      "--duration", "0.1"], "joints"),
    (["simulate", "--gimbal", "pan-tilt", "--plant", "simplified", "--controller", "pid",
      "--motion", "sine", "--duration", "0.1"], "Eq. 12"),
    (["verify", "--gimbal", "pan-tilt", "--joint-range", "roll", "0", "1"], "no such joint"),
    (["verify", "--gimbal", "pan-tilt", "--joint-range", "tilt", "0", "nan"], "tilt"),
])
def test_bad_gimbal_input_is_one_line_and_exit_2(capsys, args, message):
    status, out, err = _run(capsys, *args)
    assert status == 2
    lines = err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("isp: error:") and message in lines[0], err


def test_a_bad_gimbal_file_or_config_writes_nothing(capsys, tmp_path):
    bad = tmp_path / "bad.toml"
    bad.write_text(USER_GIMBAL.replace('axis = "-y"', 'axis = "x"'))   # two joints on one axis
    out = tmp_path / "run.npz"
    status, _, err = _run(capsys, "simulate", "--gimbal", str(bad), "--controller", "pid",
                          "--motion", "boat", "--duration", "0.1", "--out", str(out))
    assert status == 2 and err.startswith("isp: error:") and "parallel" in err
    config = tmp_path / "three.toml"
    config.write_text("[pid]\nkp = [1.0, 2.0, 3.0]\n")
    status, _, err = _run(capsys, "simulate", "--gimbal", "pan-tilt", "--config", str(config),
                          "--controller", "pid", "--motion", "boat", "--duration", "0.1",
                          "--out", str(out))
    assert status == 2 and "pid.kp" in err and "tilt, pan" in err
    assert len(err.strip().splitlines()) == 1
    status, _, err = _run(capsys, "compare", "--gimbal", "pan-tilt", "--config",
                          str(tmp_path / "gimbal.toml"), "--motion", "sine", "--duration", "0.1")
    assert status == 2
    paper_section = tmp_path / "gimbal.toml"
    paper_section.write_text("[gimbal]\nviscous = [0.02, 0.02, 0.02]\n")
    status, _, err = _run(capsys, "compare", "--gimbal", "pan-tilt", "--config",
                          str(paper_section), "--motion", "sine", "--duration", "0.1")
    assert status == 2 and "[gimbal]" in err and "its file" in err
    assert sorted(p.name for p in tmp_path.iterdir()) == ["bad.toml", "gimbal.toml", "three.toml"]


def test_a_bad_accelerometer_log_is_one_line(capsys, tmp_path):
    log = tmp_path / "imu.csv"
    rows = [f"{0.01 * k},0.01,0,0,0,0,{'nan' if k == 3 else -1.0}" for k in range(20)]
    log.write_text("t,p,q,r,ax [g],ay [g],az [g]\n" + "\n".join(rows) + "\n")
    status, _, err = _run(capsys, "compare", "--gimbal", "pan-tilt", "--motion", f"csv:{log}",
                          "--duration", "0.1")
    assert status == 2 and "az" in err and len(err.strip().splitlines()) == 1
    bad_unit = tmp_path / "unit.csv"
    bad_unit.write_text("t,p,q,r,ax [furlong],ay,az\n0,0,0,0,0,0,0\n")
    status, _, err = _run(capsys, "simulate", "--gimbal", "pan-tilt", "--controller", "pid",
                          "--motion", f"csv:{bad_unit}", "--duration", "0.1")
    assert status == 2 and "unknown unit" in err
