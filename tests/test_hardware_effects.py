"""The hardware loop's sensor models, each against its definition (isp_codegen.board.hardware).

Every figure here is recomputed independently from what the run logs: the controller's
own reference (``states["q_ref_controller"]``), which integrates the measured base
rates, shows what the gyro measured; PID's logged integral and the torque it commands
show the joint angles and rates the encoders gave it. On a still base the true
reference stays at zero, so everything the controller's reference does is the gyro's.
Per-axis values differ, so that a setting applied in another axis order shows.
"""
from __future__ import annotations

import json

import numpy as np
import pytest

from isp_codegen import cli
from isp_codegen.board.hardware import simulate_hardware
from isp_codegen.config import HardwareSettings, SineSettings, config_from_dict
from isp_codegen.motion import BoatMotion, SineMotion
from isp_codegen.params import PidGains
from isp_codegen.results.metrics import compute_metrics

#: The plant's step [s] and a controller sampled every second step (5 kHz, fast enough
#: for the paper's PID on its 4e-4 kg m^2 roll: pole x T_s = 1 < 2), so that a model
#: that took the step for the sample period shows.
STEP = 1e-4
SAMPLE_RATE = 5000.0   # [Hz]
T_S = 2e-4             # [s]

#: The same Heun recursion on the same numbers in NumPy as in C: rounding only [rad].
RECURSION_ATOL = 1e-15
#: Variance of 3 x 10000 seeded gyro samples against its expectation: the estimator's
#: relative standard error is ~1 % (increments are MA(1)), so 5 % is ~5 of them.
NOISE_VARIANCE_RTOL = 0.05
#: A Gauss-Markov bias with tau = 10 samples over 20000 samples, 3 axes: ~2000 correlation
#: times in all, the variance's relative standard error ~3 %.
GAUSS_MARKOV_VARIANCE_RTOL = 0.10
#: Its autocorrelation at one correlation time, e^-1, from the same samples: standard
#: error ~0.02.
AUTOCORRELATION_ATOL = 0.06
#: Encoder readings are whole counts to rounding of q / d (~1e2 counts here).
COUNT_ATOL = 1e-9
#: The controller's reference rate (Heun over T_s) against the true one (RK4 over the
#: step) on the fast sine below: ~1.5e-3 rad/s, against a count over T_s of 7.7 rad/s.
RATE_ATOL = 1e-2   # [rad/s]


class Still:
    """A base at rest: w = dw = 0, no attitude (the camera starts at q = 0)."""

    name = "still"
    end_time = None

    def rates(self, t):
        n = np.asarray(t, dtype=float).size
        return np.zeros((n, 3)), np.zeros((n, 3))

    def describe(self):
        return {"name": self.name}


def _reference_rate(q_ref: np.ndarray, w: np.ndarray) -> np.ndarray:
    """Joint rates that hold the camera inertially still, the line-of-sight kinematics
    of the roll-pitch-yaw gimbal [rad/s]: q_ref = [roll, pitch, yaw], w in B."""
    across = w[0] * np.cos(q_ref[2]) + w[1] * np.sin(q_ref[2])
    return np.array([-across / np.cos(q_ref[1]),
                     w[0] * np.sin(q_ref[2]) - w[1] * np.cos(q_ref[2]),
                     -w[2] - across * np.tan(q_ref[1])])


def _still(duration: float, **hardware):
    return simulate_hardware("pid", Still(), duration, step=STEP, log_every=2,
                             hardware=HardwareSettings(sample_rate=SAMPLE_RATE, **hardware))


def test_a_constant_gyro_bias_per_axis_turns_the_controllers_reference():
    """On a still base the gyro reads the bias b = [2e-3, -1e-3, 5e-4] rad/s alone; the
    controller's reference is then Heun's rule over T_s on the line-of-sight rates of b,
    from 0, sample by sample. Catches the bias's axes exchanged, its sign, the bias
    ignored, and the sample period taken as the step."""
    bias = np.array([2e-3, -1e-3, 5e-4])
    run = _still(0.05, gyro_bias=bias)
    q_ref, rate = np.zeros(3), _reference_rate(np.zeros(3), bias)
    expected = [q_ref]
    for _ in range(len(run.t) - 1):
        predicted = _reference_rate(q_ref + T_S * rate, bias)
        q_ref = q_ref + 0.5 * T_S * (rate + predicted)
        rate = _reference_rate(q_ref, bias)
        expected.append(q_ref)
    np.testing.assert_allclose(run.states["q_ref_controller"], np.array(expected), rtol=0,
                               atol=RECURSION_ATOL)
    np.testing.assert_array_equal(run.q_ref, 0.0)   # the true reference does not move
    # About -b per second on each axis (roll and pitch of a level camera follow -p, -q).
    drift = run.states["q_ref_controller"][-1] / run.t[-1]
    np.testing.assert_allclose(drift, -bias, rtol=1e-3)


def test_gyro_white_noise_has_the_density_over_root_sample_time():
    """White noise of density N is N / sqrt(T_s) per sample: on a still base Heun's rule
    turns it into reference increments -T_s (n_k + n_k+1) / 2 of variance T_s N^2 / 2
    (T_s the sample period, not the step), on every axis. Catches the noise scaled by
    the step, by T_s instead of its root, the density ignored, and noise on one axis only."""
    density = 1e-3   # [rad/s/sqrt(Hz)]
    run = _still(2.0, gyro_noise_density=density, seed=3)
    increments = np.diff(run.states["q_ref_controller"], axis=0)
    ratio = increments.var(axis=0) / (T_S * density ** 2 / 2)
    np.testing.assert_allclose(ratio, 1.0, rtol=NOISE_VARIANCE_RTOL)
    np.testing.assert_array_equal(run.q_ref, 0.0)


def test_gyro_bias_instability_is_a_gauss_markov_process_of_its_std_and_time():
    """A Gauss-Markov bias of standard deviation sigma_b and correlation time tau: on a
    still base the controller's reference turns at minus the bias, so its increments over
    T_s give the bias back (to the half-sample average of Heun's rule), with variance
    sigma_b^2 and autocorrelation exp(-lag / tau). Catches the correlation time ignored
    (the bias would stay put: autocorrelation 1), an innovation of the wrong size (the
    variance would not be stationary at sigma_b^2) and the std ignored."""
    sigma, tau = 2e-3, 10 * T_S   # [rad/s], [s]
    run = _still(4.0, gyro_bias_instability=sigma, gyro_bias_time=tau, seed=3)
    bias = -np.diff(run.states["q_ref_controller"], axis=0) / T_S
    # The half-sample average shrinks the variance by (1 + phi) / 2 with phi = e^(-T_s/tau).
    phi = np.exp(-T_S / tau)
    variance = np.mean(bias.var(axis=0)) / ((1 + phi) / 2)
    assert variance == pytest.approx(sigma ** 2, rel=GAUSS_MARKOV_VARIANCE_RTOL)
    lag = 10   # one correlation time
    for axis in range(3):
        correlation = np.corrcoef(bias[lag:, axis], bias[:-lag, axis])[0, 1]
        assert correlation == pytest.approx(np.exp(-1.0), abs=AUTOCORRELATION_ATOL)


#: A fast sine (20, 15, 10 deg at 1, 0.8, 0.6 Hz, unequal phases) that turns every joint
#: by many counts per sample period.
_FAST_SINE = SineSettings(amplitude_deg=np.array([20.0, 15.0, 10.0]),
                          frequency=np.array([1.0, 0.8, 0.6]),
                          phase_deg=np.array([30.0, 60.0, 90.0]))


@pytest.mark.parametrize("joint_rate", ["ideal", "encoder"])
def test_encoders_round_to_the_nearest_count_and_the_rate_is_theirs_or_the_true_one(joint_rate):
    """With encoder_counts = 4096, PID's error at each sample (its logged integral's
    increment over T_s) plus its reference is the measured angle: the true angle rounded
    to the nearest count d = 2 pi / 4096. Its error rate, recovered from the commanded
    torque tau = -(kp e + ki I + kd de), plus the reference rate is the measured joint
    rate: the true rate with joint_rate = "ideal", the encoder angles' difference over
    T_s (from the first reading) with "encoder". Catches floor or truncation for
    rounding, the count ignored, and joint_rate read but ignored."""
    counts = 4096
    d = 2 * np.pi / counts
    gains = PidGains()
    run = simulate_hardware("pid", SineMotion(_FAST_SINE), 0.2, step=STEP, log_every=2,
                            hardware=HardwareSettings(sample_rate=SAMPLE_RATE,
                                                      encoder_counts=counts,
                                                      joint_rate=joint_rate))
    integral = run.states["integral"]
    error = np.diff(integral, axis=0) / T_S                  # e at samples 1, 2, ...
    measured = error + run.states["q_ref_controller"][1:]
    np.testing.assert_allclose(measured, np.round(run.q[1:] / d) * d, rtol=0, atol=COUNT_ATOL * d)
    assert np.abs(run.q[1:] - measured).max() > 0.4 * d      # the counts are visible
    tau = run.extras["tau_command"][1:]
    de = -(tau + gains.kp * error + gains.ki * integral[:-1]) / gains.kd
    rate = de + run.dq_ref[1:]
    readings = np.vstack([np.round(run.q[:1] / d) * d, measured])
    by_encoder = np.diff(readings, axis=0) / T_S
    expected, other = (run.dq[1:], by_encoder) if joint_rate == "ideal" else \
        (by_encoder, run.dq[1:])
    np.testing.assert_allclose(rate, expected, rtol=0, atol=RATE_ATOL)
    assert np.abs(rate - other).max() > 100 * RATE_ATOL       # the two rates differ


def test_the_torque_limit_per_axis_is_the_controllers():
    """[simulation] torque_limit is applied inside the embedded controller, each axis its
    own: the commanded torque reaches roll's 0.004 and yaw's 0.002 N m and never passes
    them, pitch's is unlimited. Catches the limits in another axis order or not passed
    to the C."""
    config = config_from_dict({"simulation": {"torque_limit": [0.004, float("inf"), 0.002]}})
    run = simulate_hardware("pid", BoatMotion(), 0.3, config)
    peak = np.abs(run.extras["tau_command"]).max(axis=0)
    assert peak[0] == pytest.approx(0.004, rel=1e-12)
    assert peak[2] == pytest.approx(0.002, rel=1e-12)
    assert peak[1] > 0.004


#: `isp compare --hardware` and simulate_hardware fly the same C on the same numbers;
#: the figures go through JSON's shortest round-trip repr.
CLI_RTOL = 1e-12


def test_compare_hardware_flies_the_configs_hardware_section(tmp_path, capsys):
    """The pid@hardware row of `isp compare --hardware` has the figures of
    simulate_hardware with the config's [hardware] section (a per-axis gyro bias, an
    encoder, 5 kHz), and they are not those of the all-off loop. Catches the command
    reading [hardware] but flying the defaults, or dropping a key on the way."""
    toml = tmp_path / "hardware.toml"
    toml.write_text("[hardware]\nsample_rate = 5000.0\nencoder_counts = 16384\n"
                    "gyro_bias = [2e-3, -1e-3, 5e-4]\n")
    status = cli.main(["compare", "--motion", "boat", "--duration", "0.3", "--hardware",
                       "--controllers", "pid", "--config", str(toml), "--json"])
    payload = json.loads(capsys.readouterr().out)
    assert status == 0
    row = payload["controllers"]["pid@hardware"]
    config = config_from_dict({"hardware": {"sample_rate": 5000.0, "encoder_counts": 16384,
                                            "gyro_bias": [2e-3, -1e-3, 5e-4]}})
    expected = compute_metrics(simulate_hardware("pid", BoatMotion(), 0.3, config))
    off = compute_metrics(simulate_hardware("pid", BoatMotion(), 0.3))
    for name in ("mae", "max_abs", "torque_rms"):
        np.testing.assert_allclose([row[name][a] for a in ("roll", "pitch", "yaw")],
                                   [expected[name][a] for a in ("roll", "pitch", "yaw")],
                                   rtol=CLI_RTOL)
    assert max(abs(expected["mae"][a] / off["mae"][a] - 1) for a in ("roll", "pitch", "yaw")) > 0.01


def test_the_preset_flies_its_sensors_with_the_keys_beside_it_overriding():
    """[hardware] preset = "small-gimbal" with seed = 5 beside it flies exactly the
    preset's sensors with that seed, and not the all-off loop. Catches the preset read
    but not applied to the run, and a key beside it ignored."""
    import dataclasses

    from isp_codegen.config import SMALL_GIMBAL

    config = config_from_dict({"hardware": {"preset": "small-gimbal", "seed": 5}})
    run = simulate_hardware("pid", BoatMotion(), 0.1, config)
    expected = simulate_hardware("pid", BoatMotion(), 0.1,
                                 hardware=dataclasses.replace(SMALL_GIMBAL, seed=5))
    other_seed = simulate_hardware("pid", BoatMotion(), 0.1, hardware=SMALL_GIMBAL)
    off = simulate_hardware("pid", BoatMotion(), 0.1)
    np.testing.assert_array_equal(run.tau, expected.tau)
    assert not np.array_equal(run.tau, other_seed.tau)
    assert not np.array_equal(run.tau, off.tau)


#: All sensors off, the embedded C at 1/step flies the simulator's sampled loop: only
#: the controller's reference differs (Heun over the sample against RK4 over the step),
#: ~1e-9 rad over a second (as ALL_OFF_ANGLE_ATOL in test_hardware).
SAMPLED_LOOP_ATOL = 1e-8   # [rad]


@pytest.mark.parametrize("plant", ["full", "simplified"])
def test_the_simulation_section_reaches_the_hardware_loops_plant(plant):
    """With a gimbal where the plants differ (I_Rz != I_Ry), smooth Coulomb friction,
    per-axis torque limits and start = "rest", the all-off hardware loop flies the
    simulator's loop sampled at 1/step with the same [simulation], on either plant, and not
    the default one. Catches a [simulation] key that the hardware loop ignores (only the
    defaults were compared)."""
    from isp_codegen.loop.simulate import simulate

    config = config_from_dict({
        "gimbal": {"inertia": [4e-4, 2.53e-4, 5e-4, 4.98e-3, 2.02e-3, 3.46e-3, 6.55e-3,
                               1.46e-3, 5.46e-3], "coulomb": [0.02, 0.01, 0.03]},
        "simulation": {"plant": plant, "friction_smoothing": 0.05, "start": "rest",
                       "torque_limit": [0.02, float("inf"), 0.015]}})
    motion = BoatMotion()
    hardware = simulate_hardware("pid", motion, 0.5, config)
    sampled = simulate("pid", motion, 0.5, config, controller_rate=1e4)
    n = len(hardware.t)
    np.testing.assert_allclose(hardware.q, sampled.q[:n], rtol=0, atol=SAMPLED_LOOP_ATOL)
    np.testing.assert_array_equal(hardware.dq[0], 0.0)                  # start = "rest"
    default = simulate_hardware("pid", motion, 0.5)
    assert np.abs(hardware.q - default.q[:n]).max() > 1e3 * SAMPLED_LOOP_ATOL
    assert np.abs(hardware.extras["tau_command"][:, 0]).max() == pytest.approx(0.02)


#: Controller states of the embedded C and of the simulator's sampled law over 0.3 s:
#: the same sums in another order, and the reference's Heun-against-RK4 difference.
STATE_ATOL = 1e-9


@pytest.mark.parametrize("controller", ["afsmc", "pid", "smc"])
def test_every_controller_key_reaches_the_embedded_c(controller):
    """With every gain changed (unequal per axis, gamma and f0 not symmetric, smc's
    adaptation on), the all-off hardware loop keeps the controller states and angles of
    the simulator's law sampled at 1/step with the same config. Catches a key packed into
    the C's parameter vector in another order, transposed or left at its default."""
    from isp_codegen.loop.simulate import simulate

    sliding = {"c": [12.0, 25.0, 8.0], "a": [0.8, 2.5, 1.2], "eta": [14.0, 20.0, 11.0],
               "gamma": [[8.0, 3.0, 1.0], [0.5, 12.0, 2.0], [4.0, 0.2, 9.0]],
               "sigma_leak": [3.0, 1.0, 6.0], "sigma0": [0.02, 0.05, 0.01],
               "f0": [[1.1, 0.2, -0.1], [0.05, 0.9, 0.3], [-0.2, 0.1, 1.2]]}
    config = config_from_dict({"afsmc": sliding, "smc": sliding,
                               "pid": {"kp": [5.0, 7.0, 9.0], "ki": [15.0, 4.0, 25.0],
                                       "kd": [1.5, 2.5, 2.2]}})
    # From rest: a first error that is not the last bit of the reference rate (which
    # smc's sign(s) would turn into a kick; see test_hardware's all-off test).
    hardware = simulate_hardware(controller, BoatMotion(), 0.3, config, start="rest")
    sampled = simulate(controller, BoatMotion(), 0.3, config, controller_rate=1e4, start="rest")
    default = simulate(controller, BoatMotion(), 0.3, controller_rate=1e4, start="rest")
    n = len(hardware.t)
    np.testing.assert_allclose(hardware.q, sampled.q[:n], rtol=0, atol=SAMPLED_LOOP_ATOL)
    for name, value in sampled.states.items():
        np.testing.assert_allclose(hardware.states[name], value[:n], rtol=0, atol=STATE_ATOL)
        assert np.abs(value[:n] - default.states[name][:n]).max() > 1e3 * STATE_ATOL, name
