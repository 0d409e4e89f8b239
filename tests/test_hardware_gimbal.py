"""The hardware loop on gimbals of the designer's own: two and three joints, other axis
orders, products of inertia, imbalance.

The gimbal files here are none of the presets: a two-joint azimuth-elevation head whose
elevation turns about -y, and a three-joint roll -> pitch -> yaw chain (base outward)
that holds the camera's attitude. Both have products of inertia and off-centre masses,
so that their plants take the base's specific force. Each is derived (its functions and
its embedded C) once per module.
"""
from __future__ import annotations

import json
import math
from dataclasses import replace

import numpy as np
import pytest

from isp_codegen import cli
from isp_codegen.board.hardware import simulate_hardware
from isp_codegen.config import Config, HardwareSettings, default_config, load_config
from isp_codegen.errors import UserError
from isp_codegen.gimbal.gimbal_model import gimbal_model
from isp_codegen.loop import compiled
from isp_codegen.loop.simulate import simulate
from isp_codegen.motion import BoatMotion
from isp_codegen.results.metrics import compute_metrics

pytestmark = pytest.mark.skipif(compiled.compiler() is None, reason="no C compiler")

AZIMUTH_ELEVATION = """
name = "azimuth-elevation"
description = "two joints: azimuth about z, then elevation about -y (a test's own gimbal)"
stabilize = "direction"
los_axis = "x"
gravity = 9.81

[[joint]]
name = "azimuth"
axis = "z"
inertia = [7e-4, 5e-4, 6e-4, 0.0, 2e-5, 0.0]
mass = 0.4
com = [0.0, 0.002, -0.012]
viscous = 2e-3
coulomb = 3e-3

[[joint]]
name = "elevation"
axis = "-y"
inertia = [2.5e-4, 4.2e-4, 4.0e-4, 1e-6, -5e-6, 0.0]
mass = 0.3
com = [6e-4, 0.0, 3e-4]
viscous = 2e-3
coulomb = 3e-3
"""

ROLL_PITCH_YAW = """
name = "roll-pitch-yaw"
description = "three joints, roll -> pitch -> yaw from the base (a test's own gimbal)"
stabilize = "attitude"
los_axis = "x"
gravity = 9.81

[[joint]]
name = "outer_roll"
axis = "x"
inertia = [9e-4, 8e-4, 6e-4, 3e-5, 0.0, 0.0]
mass = 0.35
com = [0.01, 0.0, -0.02]
viscous = 1e-3
coulomb = 2e-3

[[joint]]
name = "mid_pitch"
axis = "y"
inertia = [5e-4, 6e-4, 4e-4, 0.0, -4e-5, 0.0]
mass = 0.3
com = [0.0, -0.003, 0.002]
viscous = 1e-3
coulomb = 2e-3

[[joint]]
name = "inner_yaw"
axis = "z"
inertia = [3e-4, 5e-4, 4.5e-4, 1e-5, 2e-5, -1e-5]
mass = 0.5
com = [4e-4, 1e-4, -2e-4]
viscous = 1e-3
coulomb = 2e-3
"""

CONTROLLERS = ("afsmc", "pid", "smc")
#: All sensors off at 1/step, from rest, the embedded C flies the simulator's sampled
#: loop of the same gimbal: only the controller's reference differs (Heun over the sample
#: against RK4 over the step, O(T_s^2)), measured 2.7e-10 rad over 0.3 s on both gimbals.
SAMPLED_LOOP_ATOL = 1e-8   # [rad]
#: compare's figures of C and C@hardware over 0.3 s. Both sampled at 10 kHz from rest:
#: the runs above, the sampled one logging one row more (its final state), which moves a
#: figure over 300 rows by up to ~1/300 of that row's distance from it; measured 9e-3
#: (smc's chattering torque rms on three joints), 3e-3 for the others. With the defaults
#: (afsmc and pid continuous, from the reference): measured 5e-3 (smc on three joints).
COMPARE_FIGURE_RTOL = 0.02
#: Rounding of the exact first-order-lag update exp(-w h) in double.
LAG_ATOL = 1e-15  # [N m]
#: Float against double in the loop: float rounding against errors of ~1e-4 rad.
FLOAT_MAE_RTOL = 1e-3


@pytest.fixture(scope="module")
def gimbal_files(tmp_path_factory) -> dict[int, str]:
    folder = tmp_path_factory.mktemp("gimbals")
    files = {}
    for n, text in ((2, AZIMUTH_ELEVATION), (3, ROLL_PITCH_YAW)):
        path = folder / f"gimbal{n}.toml"
        path.write_text(text)
        files[n] = str(path)
    return files


def _from_rest(model) -> Config:
    """The gimbal's defaults, flown from rest: the first sample's error is then a real one
    (from the reference it is the last bit of the reference rate, which smc's sign(s)
    turns into a kick: see isp_codegen.board.hardware)."""
    config = default_config(model)
    return replace(config, simulation=replace(config.simulation, start="rest"))


@pytest.mark.parametrize("n", [2, 3])
@pytest.mark.parametrize("controller", CONTROLLERS)
def test_ideal_sensors_at_the_step_rate_fly_the_sampled_simulation(gimbal_files, n, controller):
    model = gimbal_model(gimbal_files[n])
    config = _from_rest(model)
    hw = simulate_hardware(controller, BoatMotion(), 0.3, config, gimbal=model)
    sampled = simulate(controller, BoatMotion(), 0.3, config, controller_rate=1e4, gimbal=model)
    rows = len(hw.t)
    assert hw.joints == sampled.joints == model.joints and hw.q.shape == (rows, n)
    assert rows == len(sampled.t) - 1 > 20   # the sampled run logs its final state too
    assert hw.specific_force is not None     # an imbalanced gimbal's plant takes it
    np.testing.assert_allclose(hw.specific_force, sampled.specific_force[:rows], rtol=0,
                               atol=1e-12)
    np.testing.assert_allclose(hw.q_ref, sampled.q_ref[:rows], rtol=0, atol=1e-13)
    np.testing.assert_allclose(hw.q, sampled.q[:rows], rtol=0, atol=SAMPLED_LOOP_ATOL)
    assert np.max(np.abs(hw.e)) > 1e4 * SAMPLED_LOOP_ATOL   # not vacuous
    for name, value in sampled.states.items():   # the C's adaptive states: the law's
        assert hw.states[name].shape == value[:rows].shape
    assert set(compute_metrics(hw, gimbal=model)["mae"]) == set(model.joints)


@pytest.mark.parametrize("sampled", [True, False], ids=["sampled-from-rest", "defaults"])
@pytest.mark.parametrize("n", [2, 3])
def test_compare_hardware_agrees_with_the_simulated_rows_keyed_by_the_joints(
        gimbal_files, n, sampled, tmp_path, capsys):
    config = tmp_path / "sampled.toml"
    config.write_text("[simulation]\ncontroller_rate = 10000.0\nstart = \"rest\"\n"
                      if sampled else "")
    status = cli.main(["compare", "--hardware", "--gimbal", gimbal_files[n], "--motion", "boat",
                       "--duration", "0.3", "--config", str(config), "--json"])
    payload = json.loads(capsys.readouterr().out)
    joints = list(gimbal_model(gimbal_files[n]).joints)
    assert status == 0 and payload["diverged"] == {}
    for controller in CONTROLLERS:
        ours, embedded = (payload["controllers"][controller],
                          payload["controllers"][f"{controller}@hardware"])
        for name in ("mae", "rmse", "max_abs", "torque_rms"):
            assert list(embedded[name]) == joints, name
            for joint in joints:
                assert embedded[name][joint] == pytest.approx(ours[name][joint],
                                                              rel=COMPARE_FIGURE_RTOL), \
                    (controller, name, joint)
        assert embedded["pointing_error_max"] == pytest.approx(ours["pointing_error_max"],
                                                               rel=COMPARE_FIGURE_RTOL)
        assert list(embedded["health"]["joints"]) == joints


def test_sample_rate_searches_a_two_joint_gimbal_keyed_by_its_joints(gimbal_files, capsys):
    status = cli.main(["sample-rate", "--gimbal", gimbal_files[2], "--controller", "pid",
                       "--motion", "sine", "--duration", "0.02", "--json"])
    payload = json.loads(capsys.readouterr().out)
    joints = ["elevation", "azimuth"]   # state order: from the camera inward
    assert status == 0
    assert payload["joints"] == joints and payload["gimbal"]["joints"] == joints
    assert list(payload["continuous"]["pid"]["mae"]) == joints
    assert {r["sensors"] for r in payload["results"]} == {"ideal", "small-gimbal"}
    for result in payload["results"]:
        assert result["slowest_hz"] is not None and 0 < result["slowest_hz"] <= 1e5
        held = [p for p in result["probes"] if p["mae"] is not None]
        assert held and all(list(p["mae"]) == joints for p in held)
        # The slowest rate that holds is one of the probes, and it holds.
        assert any(p["holds"] and p["rate_hz"] == pytest.approx(result["slowest_hz"])
                   for p in result["probes"])


def test_the_encoders_and_the_motor_lag_act_on_each_of_the_files_joints(gimbal_files):
    model = gimbal_model(gimbal_files[2])
    counts, bandwidth, step = 4096, 2000.0, 2e-5   # [counts/turn], [Hz], [s]
    hw = simulate_hardware("pid", BoatMotion(), 0.01, step=step, log_every=1, gimbal=model,
                           hardware=HardwareSettings(sample_rate=1e4, encoder_counts=counts,
                                                     motor_bandwidth=bandwidth))
    # The controller holds its first reading: the initial angles rounded to a count.
    latched = hw.states["q_ref_controller"][0] / (2 * math.pi / counts)
    assert latched.shape == (2,)
    np.testing.assert_allclose(latched, np.round(latched), rtol=0, atol=1e-9)
    tau, command = hw.tau, hw.extras["tau_command"]
    decay = math.exp(-2 * math.pi * bandwidth * step)
    np.testing.assert_allclose(tau[1:], command[:-1] + (tau[:-1] - command[:-1]) * decay,
                               rtol=0, atol=LAG_ATOL)
    assert np.all(np.max(np.abs(tau - command), axis=0) > 1e-6)   # on both joints


def test_the_float_build_flies_a_two_joint_gimbal_like_the_double_one(gimbal_files):
    model = gimbal_model(gimbal_files[2])
    a = simulate_hardware("afsmc", BoatMotion(), 0.3, gimbal=model)
    b = simulate_hardware("afsmc", BoatMotion(), 0.3, gimbal=model,
                          hardware=HardwareSettings(precision="float"))
    assert b.metadata["backend"] == "embedded C (float)"
    assert b.metadata["joints"] == list(model.joints)
    mae = [np.array(list(compute_metrics(r, gimbal=model)["mae"].values())) for r in (a, b)]
    np.testing.assert_allclose(mae[1], mae[0], rtol=FLOAT_MAE_RTOL)
    assert not np.array_equal(a.tau, b.tau)


def test_angles_for_another_number_of_joints_are_refused(gimbal_files):
    model = gimbal_model(gimbal_files[2])
    with pytest.raises(UserError, match="q0 needs 2 angles"):
        simulate_hardware("pid", BoatMotion(), 0.01, gimbal=model, q0=np.zeros(3))
    with pytest.raises(UserError, match="made for the gimbal"):
        simulate_hardware("pid", BoatMotion(), 0.01, load_config(None), gimbal=model)


def _one_error_line(capsys) -> str:
    err = capsys.readouterr().err.strip().splitlines()
    assert not any("Traceback" in line for line in err)
    return err[-1]


def test_bad_input_is_one_line_and_exit_2(gimbal_files, tmp_path, capsys):
    missing = tmp_path / "no-such-gimbal.toml"
    assert cli.main(["sample-rate", "--gimbal", str(missing), "--duration", "0.02"]) == 2
    line = _one_error_line(capsys)
    assert line.startswith("isp: error:") and "no-such-gimbal" in line
    assert cli.main(["sample-rate", "--gimbal", gimbal_files[2], "--duration", "1e-4"]) == 2
    assert _one_error_line(capsys).startswith("isp: error: --duration 0.0001 s is too short")
    config = tmp_path / "odd.toml"
    config.write_text("[hardware]\nsample_rate = 3000.0\n")
    status = cli.main(["compare", "--hardware", "--gimbal", gimbal_files[2], "--motion", "sine",
                       "--duration", "0.05", "--controllers", "pid", "--config", str(config)])
    assert status == 2
    assert _one_error_line(capsys) == (f"isp: error: {config}: hardware.sample_rate (3000 Hz): "
                                       f"its period must be a whole number of steps of 0.0001 s")


def test_compare_hardware_draws_and_reports_a_two_joint_gimbal(gimbal_files, tmp_path, capsys):
    out, report = tmp_path / "out", tmp_path / "report.html"
    status = cli.main(["compare", "--hardware", "--gimbal", gimbal_files[2], "--motion", "boat",
                       "--duration", "0.2", "--controllers", "afsmc,pid", "--plots",
                       "--out", str(out), "--report", str(report)])
    assert status == 0
    assert "Traceback" not in capsys.readouterr().err
    assert (out / "mae_bars.png").stat().st_size > 0 and (out / "tracking_error.png").exists()
    html = report.read_text()
    for row in ("afsmc@hardware elevation", "pid@hardware azimuth"):   # the health table
        assert row in html, row
