"""Hardware in the loop: the embedded C controller through sensors and motors.

All off it is the simulator's ideal sampled loop; each item does what its model says;
noise is seeded and grows the error.
"""
from __future__ import annotations

import json
import math

import numpy as np
import pytest

from isp_codegen import cli
from isp_codegen.board.hardware import simulate_hardware
from isp_codegen.config import SMALL_GIMBAL, HardwareSettings, config_from_dict
from isp_codegen.errors import UserError
from isp_codegen.loop.simulate import simulate
from isp_codegen.motion import BoatMotion
from isp_codegen.results.metrics import compute_metrics

CONTROLLERS = ("afsmc", "pid", "smc")
#: Long enough for the boat's motion to load every axis, short enough for the suite.
DURATION = 1.0  # [s]

#: All off, the C flies at 1/step on exact measurements, as the simulator's sampled
#: controller does; the only difference is the controller's reference, Heun's rule
#: over the sample against RK4 over the step, both O(h^2): ~1e-9 rad in 5 s here.
ALL_OFF_ANGLE_ATOL = 1e-8  # [rad]
#: The true reference is integrated by the same RK4 of the same generated function in
#: both loops: rounding only.
TRUE_REFERENCE_ATOL = 1e-14  # [rad]
#: "Within a few percent of the continuous controller" at 10 kHz: measured 3e-4 relative
#: on the MAE; 1 % is the bound the tests hold it to.
CONTINUOUS_MAE_RTOL = 0.01
#: The float build against the double one in the loop: float rounding (~1e-8 rad of the
#: angles, see test_embedded) against errors of ~1e-4 rad.
FLOAT_MAE_RTOL = 1e-3
#: Rounding of the exact first-order-lag update exp(-w h) in double.
LAG_ATOL = 1e-15  # [N m]


def _boat():
    return BoatMotion()


def _mae(result) -> np.ndarray:
    return np.array(list(compute_metrics(result)["mae"].values()))


@pytest.mark.parametrize("controller", CONTROLLERS)
def test_all_off_equals_the_ideal_sampled_loop(controller):
    # From rest, the first sample sees a real error: started on the reference, its error
    # is the last bit of two computations of the reference rate (the C's, CasADi's; see
    # isp_codegen.board.hardware), whose sign smc's sign(s) turns into a kick.
    ideal = simulate(controller, _boat(), DURATION, controller_rate=1e4, start="rest")
    hw = simulate_hardware(controller, _boat(), DURATION, start="rest")
    n = len(hw.t)
    assert len(ideal.t) >= n > 100
    np.testing.assert_allclose(hw.q_ref, ideal.q_ref[:n], rtol=0, atol=TRUE_REFERENCE_ATOL)
    np.testing.assert_allclose(hw.q, ideal.q[:n], rtol=0, atol=ALL_OFF_ANGLE_ATOL)
    np.testing.assert_allclose(hw.states["q_ref_controller"], hw.q_ref, rtol=0,
                               atol=ALL_OFF_ANGLE_ATOL)
    assert np.max(np.abs(hw.e)) > 100 * ALL_OFF_ANGLE_ATOL  # the comparison is not vacuous


@pytest.mark.parametrize("controller", CONTROLLERS)
def test_embedded_at_10_khz_is_within_a_few_percent_of_the_continuous_loop(controller):
    # smc's own "continuous" run is its law sampled at 1/step (simulate's default).
    continuous = simulate(controller, _boat(), DURATION)
    hw = simulate_hardware(controller, _boat(), DURATION,
                           hardware=HardwareSettings(sample_rate=1e4))
    np.testing.assert_allclose(_mae(hw), _mae(continuous), rtol=CONTINUOUS_MAE_RTOL)


def test_an_explicit_all_off_section_is_the_default_bit_for_bit():
    off = config_from_dict({"hardware": {
        "sample_rate": 0.0, "computation_delay": False, "encoder_counts": 0,
        "joint_rate": "ideal", "gyro_noise_density": 0.0, "gyro_bias": [0.0, 0.0, 0.0],
        "gyro_bias_instability": 0.0, "motor_bandwidth": 0.0, "seed": 5}})
    a = simulate_hardware("pid", _boat(), 0.3)
    b = simulate_hardware("pid", _boat(), 0.3, off)
    np.testing.assert_array_equal(a.q, b.q)
    np.testing.assert_array_equal(a.tau, b.tau)


def test_the_hardware_section_leaves_the_ideal_runs_alone():
    preset = config_from_dict({"hardware": {"preset": "small-gimbal"}})
    a, b = simulate("afsmc", _boat(), 0.3), simulate("afsmc", _boat(), 0.3, preset)
    np.testing.assert_array_equal(a.q, b.q)


def test_seeded_noise_reproduces_bit_for_bit_and_another_seed_differs():
    noisy = HardwareSettings(gyro_noise_density=1e-3, gyro_bias_instability=1e-3, seed=7)
    a = simulate_hardware("pid", _boat(), 0.5, hardware=noisy)
    b = simulate_hardware("pid", _boat(), 0.5, hardware=noisy)
    c = simulate_hardware("pid", _boat(), 0.5, hardware=HardwareSettings(
        gyro_noise_density=1e-3, gyro_bias_instability=1e-3, seed=8))
    np.testing.assert_array_equal(a.q, b.q)
    np.testing.assert_array_equal(a.tau, b.tau)
    assert np.max(np.abs(a.q - c.q)) > 0


#: Gyro noise densities [rad/s/sqrt(Hz)] at which the noise dominates the error (a good
#: MEMS gyro is 5e-5): below that the MAE of one seed can go either way, as the noise
#: dithers the Coulomb friction's stick-slip or a random walk happens to offset a
#: systematic error. On the slope-following boat pid's 1 s MAE is 7.9e-4 rad without
#: noise and 7.6e-4 at 1e-3 (seed 1: dither), 8.9e-4 at 2e-3, 1.9e-3 at 5e-3. afsmc
#: stops at 1e-3: noise pumps its adaptation (f grows, without f_leak) until the loop
#: goes unstable (at 2e-3 it diverges within 1 s).
NOISE_LEVELS = {"afsmc": (0.0, 3e-4, 1e-3), "pid": (0.0, 2e-3, 5e-3), "smc": (0.0, 1e-3, 3e-3)}


@pytest.mark.parametrize("controller", CONTROLLERS)
def test_mae_grows_with_the_gyro_noise(controller):
    mae = [_mae(simulate_hardware(controller, _boat(), DURATION, hardware=HardwareSettings(
        gyro_noise_density=level, seed=1))).mean() for level in NOISE_LEVELS[controller]]
    assert mae[0] < mae[1] < mae[2], mae


def test_mae_grows_as_the_encoder_coarsens():
    # Once a count (2 pi / 1024 = 6 mrad) is coarser than the error the loop holds (~1 mrad),
    # the error grows with it; finer encoders sit below the error and dither it either
    # way (pid with 4096 counts: 7.3e-4 rad against 8.6e-4 with exact angles).
    counts = (0, 1024, 256)
    mae = [_mae(simulate_hardware("pid", _boat(), DURATION, hardware=HardwareSettings(
        encoder_counts=n))).mean() for n in counts]
    assert mae[0] < mae[1] < mae[2], mae


def test_the_encoder_reads_whole_counts():
    counts = 4096
    hw = simulate_hardware("pid", _boat(), 0.01, hardware=HardwareSettings(encoder_counts=counts))
    # The controller holds the first reading: the initial angles rounded to a count.
    latched = hw.states["q_ref_controller"][0] / (2 * math.pi / counts)
    np.testing.assert_allclose(latched, np.round(latched), rtol=0, atol=1e-9)
    assert np.max(np.abs(hw.states["q_ref_controller"][0] - hw.q[0])) > 0


def test_a_constant_gyro_bias_walks_the_controllers_reference():
    """At the level start of the boat motion the yaw reference rate is -r; a bias b on r
    moves the controller's yaw reference away from the true one at -b."""
    bias = 1e-3  # [rad/s]
    hw = simulate_hardware("pid", _boat(), DURATION,
                           hardware=HardwareSettings(gyro_bias=np.array([0.0, 0.0, bias])))
    drift = hw.states["q_ref_controller"][:, 2] - hw.q_ref[:, 2]
    slope = np.polyfit(hw.t, drift, 1)[0]
    assert slope == pytest.approx(-bias, rel=0.05)


def test_one_sample_of_delay_applies_each_torque_one_sample_later():
    """Both runs take their first sample from the same initial state; without delay its
    torque is applied at once, with delay one sample period later (zero until then)."""
    rate, step = 1e4, 2e-5
    every = int(round(1 / (rate * step)))
    runs = {delay: simulate_hardware("pid", _boat(), 0.002, step=step, log_every=1,
                                     hardware=HardwareSettings(sample_rate=rate,
                                                               computation_delay=delay),
                                     start="rest")
            for delay in (False, True)}
    now, later = runs[False].extras["tau_command"], runs[True].extras["tau_command"]
    first = now[0]
    assert np.max(np.abs(first)) > 0  # from rest on a moving base: de != 0
    np.testing.assert_array_equal(now[:every], np.tile(first, (every, 1)))
    np.testing.assert_array_equal(later[:every], 0.0)
    np.testing.assert_array_equal(later[every:2 * every], np.tile(first, (every, 1)))


def test_the_motor_follows_the_command_through_a_first_order_lag():
    bandwidth, step = 2000.0, 2e-5  # [Hz], [s]
    hw = simulate_hardware("pid", _boat(), 0.01, step=step, log_every=1,
                           hardware=HardwareSettings(sample_rate=1e4, motor_bandwidth=bandwidth))
    tau, command = hw.tau, hw.extras["tau_command"]
    decay = math.exp(-2 * math.pi * bandwidth * step)
    # Within a step the command is held: tau(t + h) = u + (tau(t) - u) exp(-2 pi f h).
    predicted = command[:-1] + (tau[:-1] - command[:-1]) * decay
    np.testing.assert_allclose(tau[1:], predicted, rtol=0, atol=LAG_ATOL)
    assert np.max(np.abs(tau - command)) > 1e-4  # the lag is visible
    np.testing.assert_array_equal(tau[0], 0.0)    # the motor starts from rest


def test_the_float_build_flies_like_the_double_one():
    a = simulate_hardware("afsmc", _boat(), DURATION)
    b = simulate_hardware("afsmc", _boat(), DURATION, hardware=HardwareSettings(precision="float"))
    assert b.metadata["backend"] == "embedded C (float)"
    np.testing.assert_allclose(_mae(b), _mae(a), rtol=FLOAT_MAE_RTOL)
    assert not np.array_equal(a.tau, b.tau)


def test_the_preset_has_the_documented_values_and_keys_override_it():
    config = config_from_dict({"hardware": {"preset": "small-gimbal", "seed": 3,
                                            "motor_bandwidth": 2000.0}})
    hw = config.hardware
    assert (hw.sample_rate, hw.computation_delay, hw.encoder_counts) == (1e4, True, 16384)
    assert hw.gyro_noise_density == SMALL_GIMBAL.gyro_noise_density == 4.9e-5
    assert (hw.seed, hw.motor_bandwidth) == (3, 2000.0)


@pytest.mark.parametrize("table, words", [
    ({"gyro_noise": 1.0}, "unknown key hardware.gyro_noise"),
    ({"preset": "big-gimbal"}, "hardware.preset"),
    ({"encoder_counts": -1}, "hardware.encoder_counts"),
    ({"joint_rate": "tachometer"}, "hardware.joint_rate"),
    ({"gyro_noise_density": -1e-5}, "hardware.gyro_noise_density"),
    ({"gyro_bias_time": 0.0}, "hardware.gyro_bias_time"),
    ({"precision": "half"}, "hardware.precision"),
    ({"encoder_counts": 1.5}, "hardware.encoder_counts must be an integer"),
])
def test_bad_hardware_settings_are_rejected(table, words):
    with pytest.raises(UserError, match=words.replace(".", r"\.")):
        config_from_dict({"hardware": table})


def test_a_sample_period_that_is_not_whole_steps_is_bad_input():
    with pytest.raises(UserError, match="whole number of steps"):
        simulate_hardware("pid", _boat(), 0.1, hardware=HardwareSettings(sample_rate=3000.0))


def test_compare_hardware_adds_the_rows(capsys, tmp_path):
    status = cli.main(["compare", "--motion", "boat", "--duration", "0.3", "--hardware", "--json"])
    out = capsys.readouterr().out
    assert status == 0
    payload = json.loads(out)
    assert set(payload["controllers"]) == {*CONTROLLERS, *(f"{c}@hardware" for c in CONTROLLERS)}
    assert payload["diverged"] == {}
    for name in CONTROLLERS:
        ours, embedded = payload["controllers"][name], payload["controllers"][f"{name}@hardware"]
        assert embedded["mae"]["pitch"] == pytest.approx(ours["mae"]["pitch"], rel=0.05)


def test_compare_hardware_reports_a_row_that_diverges(capsys, tmp_path):
    config = tmp_path / "slow.toml"
    config.write_text("[hardware]\nsample_rate = 1000.0\n")  # far too slow for the paper's gains
    status = cli.main(["compare", "--motion", "boat", "--duration", "0.3", "--hardware", "--json",
                       "--config", str(config)])
    payload = json.loads(capsys.readouterr().out)
    assert status == 1
    assert "afsmc@hardware" in payload["diverged"]
    # A diverged row says so (when and how) beside the rows that completed.
    assert payload["controllers"]["afsmc@hardware"]["status"] == "diverged"
    assert payload["controllers"]["afsmc"]["status"] == "ok"


def test_the_search_finds_the_slowest_period_that_holds(monkeypatch):
    """The bisection over whole plant steps, on a synthetic criterion: holds at 3 kHz and up."""
    from isp_codegen.board import sample_rate

    def fake(controller, every, hardware, motion, duration, config, threshold, gimbal=None):
        rate = 1.0 / (every * sample_rate.BASE_STEP)
        holds = rate >= 3000.0
        return sample_rate.Probe(rate, holds, 1e-4 if holds else None, None)

    monkeypatch.setattr(sample_rate, "_probe", fake)
    found = sample_rate.slowest_sample_rate("pid", HardwareSettings(), None, 1.0)
    assert found.slowest_hz == pytest.approx(1.0 / (33 * sample_rate.BASE_STEP))  # 3030 Hz
    rates = [p.rate_hz for p in found.probes]
    assert rates == sorted(rates, reverse=True) and len(rates) < 15
    assert found.threshold == pytest.approx(sample_rate.FACTOR * 1e-4)


@pytest.mark.slow
def test_pid_holds_down_to_its_sampled_stability_bound():
    """PID's derivative pole -kd/I_Rx needs T < 2 I_Rx/kd = 0.4 ms: 2.5 kHz."""
    from isp_codegen.board.sample_rate import slowest_sample_rate

    found = slowest_sample_rate("pid", HardwareSettings(), _boat(), 2.0)
    assert 2200.0 < found.slowest_hz <= 2500.0
