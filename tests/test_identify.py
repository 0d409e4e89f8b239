"""isp identify on bench logs of the independent simulator (tests/test_identify_simulator.py).

The truth is a two-joint gimbal file written here (not a preset); the fit starts from
a "CAD" file of the same gimbal whose axis moments are off by 10 to 15% and which
knows no friction. The rig: a holding PD at 1 kHz plus a multisine, the torque applied
2 ms later and held for a sample, 16-bit encoders.

Tolerances are the issue's: axis inertia within 2%, viscous within 10%, Coulomb within
5%, the delay within one sample, and every 95% interval holding the truth.
"""
from __future__ import annotations

import json

import numpy as np
import pytest
from test_identify_simulator import Rig, multisine, simulate_bench, write_log

from isp_codegen.cli import main
from isp_codegen.gimbal.gimbal_file import parse_gimbal

TRUTH = """
name = "bench-truth"
stabilize = "direction"
los_axis = "x"

[[joint]]
name = "pan"
axis = "z"
inertia = [6e-4, 4e-4, 5e-4, 0.0, 0.0, 0.0]
mass = 0.3
com = [0.0, 0.0, -0.015]
viscous = 3e-3
coulomb = 5e-3

[[joint]]
name = "tilt"
axis = "y"
inertia = [2.1e-4, 3.97e-4, 3.97e-4, 0.0, -4e-6, 0.0]
mass = 0.35
com = [5e-4, 0.0, 2e-4]
viscous = 1.5e-3
coulomb = 3e-3
"""
#: The CAD tool's file: the axis moments off, no friction (what identification corrects).
CAD = (TRUTH.replace('"bench-truth"', '"bench-cad"')
       .replace("[6e-4, 4e-4, 5e-4,", "[6e-4, 4e-4, 5.6e-4,")
       .replace("[2.1e-4, 3.97e-4, 3.97e-4,", "[2.1e-4, 3.5e-4, 3.97e-4,")
       .replace("viscous = 3e-3", "viscous = 0.0").replace("viscous = 1.5e-3", "viscous = 0.0")
       .replace("coulomb = 5e-3", "coulomb = 0.0").replace("coulomb = 3e-3", "coulomb = 0.0"))
RATE = 1000.0
DELAY = 2e-3
#: Holding PD: 2 Hz bandwidth, damping 0.7 on the effective inertias (file order).
INERTIA = np.array([5e-4 + 3.97e-4 + 0.35 * (5e-4 ** 2), 3.97e-4 + 0.35 * (5e-4 ** 2 + 2e-4 ** 2)])
KP = tuple(INERTIA * (2 * np.pi * 2.0) ** 2)
KD = tuple(2 * 0.7 * INERTIA * 2 * np.pi * 2.0)
TOLERANCE = {"axis_inertia": 0.02, "viscous": 0.10, "coulomb": 0.05}


def truth():
    return parse_gimbal(TRUTH.encode(), source="truth.toml")


def _true_values():
    g = truth()
    axis = {"pan": 2, "tilt": 1}
    return {j.name: {"axis_inertia": j.inertia[axis[j.name]], "viscous": j.viscous,
                     "coulomb": j.coulomb} for j in g.joints}


def bench_log(path, seconds=10.0, seed=1, amplitude=(0.03, 0.02), rig=None, excitation=None):
    gimbal = truth()
    if excitation is None:
        excitation = multisine(RATE, seconds, np.array(amplitude), (0.2, 20.0), seed)
    log = simulate_bench(gimbal, rig or Rig(rate=RATE, kp=KP, kd=KD, delay=DELAY), excitation)
    write_log(path, gimbal, log)
    return log


@pytest.fixture(scope="module")
def files(tmp_path_factory):
    folder = tmp_path_factory.mktemp("bench")
    cad = folder / "cad.toml"
    cad.write_text(CAD)
    bench_log(folder / "log1.csv", seed=1)
    bench_log(folder / "log2.csv", seed=2)
    return folder


@pytest.fixture(scope="module")
def identified(files):
    out = files / "fitted.toml"
    import contextlib
    import io
    buffer = io.StringIO()
    with contextlib.redirect_stdout(buffer):
        status = main(["identify", str(files / "log1.csv"), "--gimbal", str(files / "cad.toml"),
                       "--out", str(out), "--json", "--validate", str(files / "log2.csv"),
                       "--plot", str(files / "fit.png")])
    assert status == 0
    return json.loads(buffer.getvalue()), out


@pytest.mark.slow   # a fit of a 10 s log: some 20 s
def test_the_fit_recovers_each_joints_parameters_within_the_issues_tolerances(identified):
    report, _ = identified
    for joint, values in _true_values().items():
        for name, true in values.items():
            entry = report["joints"][joint][name]
            assert entry["identifiable"], entry
            assert abs(entry["value"] / true - 1) <= TOLERANCE[name], (joint, name, entry)


@pytest.mark.slow   # a fit of a 10 s log: some 20 s
def test_every_95_percent_interval_holds_the_truth(identified):
    report, _ = identified
    for joint, values in _true_values().items():
        for name, true in values.items():
            lo, hi = report["joints"][joint][name]["ci95"]
            assert lo <= true <= hi, (joint, name, lo, true, hi)
    lo, hi = report["delay_s"]["ci95"]
    assert lo <= DELAY <= hi


@pytest.mark.slow   # a fit of a 10 s log: some 20 s
def test_the_delay_is_found_within_one_sample(identified):
    report, _ = identified
    assert abs(report["delay_s"]["value"] - DELAY) <= 1 / RATE


@pytest.mark.slow   # a fit of a 10 s log: some 20 s
def test_the_residual_and_the_validation_are_reported(identified):
    report, _ = identified
    angle = report["residual"]["angle"]
    for joint in ("pan", "tilt"):
        # A few encoder counts at most: a 16-bit count is 9.6e-5 rad.
        assert angle["rms_counts"][joint] < 3
        assert 0 <= angle["ljung_box_p"][joint] <= 1
        assert report["validation"]["fit_percent"][joint] > 99


@pytest.mark.slow   # a fit of a 10 s log: some 20 s
def test_the_fitted_gimbal_file_holds_the_values_and_flies(identified, files, capsys):
    report, fitted = identified
    gimbal = parse_gimbal(fitted.read_bytes(), source=str(fitted))
    tilt = next(j for j in gimbal.joints if j.name == "tilt")
    assert tilt.inertia[1] == pytest.approx(report["joints"]["tilt"]["axis_inertia"]["value"],
                                            rel=1e-12)
    assert tilt.inertia[0] == 2.1e-4            # the tensor's other entries kept
    assert tilt.coulomb == pytest.approx(report["joints"]["tilt"]["coulomb"]["value"], rel=1e-12)
    assert main(["simulate", "--gimbal", str(fitted), "--controller", "pid", "--motion", "sine",
                 "--duration", "0.2"]) == 0
    assert (files / "fit.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


# --- logs that cannot tell everything ----------------------------------------------------

def _identify(capsys, log, cad, *extra):
    status = main(["identify", str(log), "--gimbal", str(cad), "--json", *extra])
    captured = capsys.readouterr()
    return status, captured


def test_a_missing_column_is_named(files, capsys, tmp_path):
    lines = (files / "log1.csv").read_text().splitlines()
    header = lines[1].split(",")
    keep = [i for i, c in enumerate(header) if not c.startswith("q_tilt")]
    text = "\n".join(",".join(line.split(",")[i] for i in keep) if k >= 1 else line
                     for k, line in enumerate(lines))
    (tmp_path / "missing.csv").write_text(text + "\n")
    status, captured = _identify(capsys, tmp_path / "missing.csv", files / "cad.toml")
    assert status == 2
    assert "missing column q_tilt" in captured.err
    assert captured.err.count("\n") == 1


def test_a_gap_is_named_with_its_line(files, capsys, tmp_path):
    lines = (files / "log1.csv").read_text().splitlines()
    del lines[1000:1010]          # ten samples lost: a gap of 11 ms
    (tmp_path / "gap.csv").write_text("\n".join(lines) + "\n")
    status, captured = _identify(capsys, tmp_path / "gap.csv", files / "cad.toml")
    assert status == 2
    assert "line 1001: a gap of 0.011 s" in captured.err


@pytest.mark.slow   # a fit of a 10 s log: some 20 s
def test_an_unexcited_joint_gets_a_line_not_a_number(files, capsys, tmp_path):
    excitation = multisine(RATE, 10.0, np.array([0.03, 0.02]), (0.2, 20.0), 3)
    excitation[:, 1] = 0.0               # tilt only held
    bench_log(tmp_path / "unexcited.csv", excitation=excitation)
    status, captured = _identify(capsys, tmp_path / "unexcited.csv", files / "cad.toml")
    assert status == 0
    report = json.loads(captured.out)
    for name in ("axis_inertia", "viscous", "coulomb"):
        entry = report["joints"]["tilt"][name]
        assert entry["value"] is None and entry["ci95"] is None
        assert "joint tilt is not excited" in entry["reason"]
    assert abs(report["joints"]["pan"]["axis_inertia"]["value"] / 5e-4 - 1) < 0.02


@pytest.mark.slow   # a fit of a 10 s log: some 20 s
def test_a_saturated_torque_gets_a_line_naming_the_parameters(files, capsys, tmp_path):
    rig = Rig(rate=RATE, kp=KP, kd=KD, delay=DELAY, torque_limit=(0.012, np.inf))
    bench_log(tmp_path / "saturated.csv", rig=rig, amplitude=(0.06, 0.02), seed=4)
    status, captured = _identify(capsys, tmp_path / "saturated.csv", files / "cad.toml")
    assert status == 0
    report = json.loads(captured.out)
    for name in ("axis_inertia", "viscous", "coulomb"):
        entry = report["joints"]["pan"][name]
        assert entry["value"] is None
        assert "the torque of joint pan is saturated" in entry["reason"]
    # the other joint is still identified, within the tolerances
    for name, true in _true_values()["tilt"].items():
        entry = report["joints"]["tilt"][name]
        assert abs(entry["value"] / true - 1) <= TOLERANCE[name], (name, entry)


@pytest.mark.slow   # a fit of a 10 s log: some 20 s
def test_a_joint_that_never_reverses_leaves_its_coulomb_friction_unidentified(files, capsys,
                                                                              tmp_path):
    seconds = 10.0
    excitation = multisine(RATE, seconds, np.array([0.01, 0.02]), (0.5, 20.0), 5)
    excitation[:, 0] += 0.02             # pan driven one way: a steady 0.02 N m
    rig = Rig(rate=RATE, kp=(0.0, KP[1]), kd=(0.0, KD[1]), delay=DELAY)
    bench_log(tmp_path / "one_way.csv", rig=rig, excitation=excitation)
    status, captured = _identify(capsys, tmp_path / "one_way.csv", files / "cad.toml")
    assert status == 0
    report = json.loads(captured.out)
    coulomb = report["joints"]["pan"]["coulomb"]
    assert coulomb["value"] is None
    assert "never reverses" in coulomb["reason"]
    assert any(line.startswith("pan.coulomb: joint pan never reverses")
               for line in report["unidentified"])


def test_parameters_not_fitted_yet_are_refused(files, capsys):
    for name in ("stribeck", "imbalance", "mode"):
        status, captured = _identify(capsys, files / "log1.csv", files / "cad.toml",
                                     "--fit", f"axis_inertia,{name}")
        assert status == 2
        assert f"--fit: {name} is not fitted yet" in captured.err
