"""The hardware loop's stabilization architectures and sensor dynamics, against closed forms.

A frictionless pan-tilt head of this file's own (none of the presets) on a still or gently
turning base:

- a payload rate gyro's angle random walk gives the board's pointing error the variance
  the loop's rate bandwidth predicts (the exact sampled loop's, and the continuous
  N^2 / (2 w_c));
- with a base-gyro bias, indirect stabilization drifts at the bias's rate and direct
  stabilization holds, drifting only at the payload gyro's own bias;
- the base gyro's bandwidth and the anti-alias filter are Butterworth pairs: the
  controller's reference sees the base rate through their product;
- the tracking observer's rate is its recursion on the encoder angles;
- every payload-gyro key is inert while the loop is indirect, the observer's without it.

Each closed form is computed here independently of the tool: the mass-matrix entries
of the file's inertias, the sampled loop as a linear recursion, the filters' transfer
functions at the sine's frequency.
"""
from __future__ import annotations

import math
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest
from scipy.linalg import solve_discrete_lyapunov

from isp_codegen.board.hardware import simulate_hardware
from isp_codegen.config import HardwareSettings, SineSettings, default_config
from isp_codegen.gimbal.gimbal_model import gimbal_model
from isp_codegen.loop import compiled
from isp_codegen.motion import SineMotion
from isp_codegen.params import PidGains
from isp_codegen.results.health import assess

pytestmark = pytest.mark.skipif(compiled.compiler() is None, reason="no C compiler")

PAN_TILT = """
name = "pan-tilt-bare"
description = "a frictionless pan-tilt head (a test's own gimbal)"
stabilize = "direction"
los_axis = "x"

[[joint]]
name = "pan"
axis = "z"
inertia = [3e-3, 3e-3, 4e-3, 0.0, 0.0, 0.0]
viscous = 0.0
coulomb = 0.0

[[joint]]
name = "tilt"
axis = "y"
inertia = [1.5e-3, 2e-3, 1e-3, 0.0, 0.0, 0.0]
viscous = 0.0
coulomb = 0.0
"""
#: The joints' inertias about their axes at q = 0 [kg m^2], state order (tilt, pan): the
#: tilt body's I_yy; the pan body's I_zz plus the tilt body's I_zz, which it carries.
INERTIA = np.array([2e-3, 4e-3 + 1e-3])
#: The camera's held rate components (its y and z: across the line of sight x) are, at
#: q = 0, the tilt's and the pan's rates: g_y -> tilt, g_z -> pan.
HELD = {"tilt": 1, "pan": 2}

STEP = 1e-4         # [s] the plant's step
SAMPLE_RATE = 2000.0  # [Hz]
T_S = 1.0 / SAMPLE_RATE


class Still:
    """A base at rest: w = dw = 0."""

    name = "still"
    end_time = None

    def rates(self, t):
        n = np.asarray(t, dtype=float).size
        return np.zeros((n, 3)), np.zeros((n, 3))

    def describe(self):
        return {"name": self.name}


@pytest.fixture(scope="module")
def pan_tilt(tmp_path_factory):
    path = tmp_path_factory.mktemp("gimbal") / "pan-tilt-bare.toml"
    path.write_text(PAN_TILT)
    return gimbal_model(str(path))


def _pid_config(model, kp, kd, ki=None):
    config = default_config(model)
    n = model.n
    return replace(config, pid=PidGains(kp=np.asarray(kp, float), kd=np.asarray(kd, float),
                                        ki=np.zeros(n) if ki is None else np.asarray(ki, float)))


# -- the payload gyro's angle random walk ---------------------------------------------

#: A rate loop of bandwidth w_c = kd / J on each joint [rad/s].
W_C = 100.0
NOISE_DENSITY = 1e-4    # [rad/s/sqrt(Hz)]: the angle random walk N sqrt(t)
ARW_DURATION = 60.0     # [s]
ARW_SKIP = 0.3          # [s]: 30 time constants of the loop's start from e = 0
#: The estimate's relative standard error comes from the exact recursion's
#: autocorrelation (below, ~1.8 % over 60 s); the test allows 4 of them.
ARW_SIGMAS = 4.0
#: Lags summed for that error: the loop's correlation decays as exp(-w_c T_s m).
ARW_LAGS = 2000
#: The sampled loop against the continuous one: w_c T_s = 0.05 moves the variance by
#: ~w_c T_s / 2; allowed 10 %.
SAMPLING_RTOL = 0.10


def _sampled_rate_loop(kp: float, kd: float, inertia: float, sample_time: float):
    """The direct loop on one rigid joint sampled at T_s, as a linear recursion: the gyro
    reads g_k = w_k + n_k; the board's pointing error is e_k = e_(k-1) + T_s g_k (e_0 = 0);
    PID (no integral) commands u_k = -kp e_k - kd g_k, held over T_s on J dw/dt = u.
    In z_k = (w_k, e_(k-1)): z_(k+1) = F z_k + G n_k, e_k = c z_(k+1). With kp = 0 the
    error does not feed back: e_k = -(J / kd) (w_(k+1) - w_1), so in z = w alone, with
    c = -J / kd (and the run's e about its mean, the constant w_1). Returns (F, G, c)."""
    t, b = sample_time, sample_time / inertia
    if kp == 0:
        return (np.array([[1.0 - b * kd]]), np.array([-b * kd]), np.array([-inertia / kd]))
    f = np.array([[1.0 - b * (kp * t + kd), -b * kp], [t, 1.0]])
    g = np.array([-b * (kp * t + kd), t])
    return f, g, np.array([0.0, 1.0])


@pytest.mark.parametrize("critically_damped", [False, True])
def test_the_payload_gyros_random_walk_gives_the_pointing_jitter_of_the_rate_loop(
        pan_tilt, critically_damped):
    """Direct stabilization, a payload gyro of noise density N and nothing else on a
    still base, PID with kd = w_c J (and kp = kd^2 / (4 J), or 0: a pure rate loop).
    Continuous, the board's pointing error is e = J s / (J s^2 + kd s + kp) n, of
    variance N^2 J / (2 kd) = N^2 / (2 w_c) whatever kp (N^2 the gyro rate's two-sided
    density: the angle's random walk is N sqrt(t); with a one-sided density N_1 = sqrt(2)
    N it is N_1^2 / (4 w_c)). Sampled, the exact variance is the recursion's stationary
    one (a discrete Lyapunov equation), which the seeded 60 s run meets within 4 of its
    estimate's standard errors on both joints. Catches the noise density misscaled by
    the sample time, the noise on another axis than the held ones, the pointing error
    not the integral of the reading."""
    kd = W_C * INERTIA
    kp = kd ** 2 / (4 * INERTIA) if critically_damped else np.zeros(2)
    config = _pid_config(pan_tilt, kp, kd)
    hw = HardwareSettings(sample_rate=SAMPLE_RATE, stabilization="direct",
                          payload_gyro_noise_density=NOISE_DENSITY, seed=3)
    run = simulate_hardware("pid", Still(), ARW_DURATION, config, step=STEP,
                            log_every=round(T_S / STEP), hardware=hw, gimbal=pan_tilt)
    keep = run.t >= ARW_SKIP
    board = run.extras["e_board"][keep]
    assert pan_tilt.joints == ("tilt", "pan")
    continuous = NOISE_DENSITY ** 2 / (2 * W_C)
    for k in range(2):
        f, g, c = _sampled_rate_loop(kp[k], kd[k], INERTIA[k], T_S)
        p = solve_discrete_lyapunov(f, np.outer(g, g) * NOISE_DENSITY ** 2 / T_S)
        exact = float(c @ p @ c)
        assert exact == pytest.approx(continuous, rel=SAMPLING_RTOL)
        # The estimate's standard error: 2/n sum_m rho_m^2 (Gaussian, stationary).
        cov, rho2 = p.copy(), 0.0
        for _ in range(1, ARW_LAGS):
            cov = f @ cov
            rho2 += (float(c @ cov @ c) / exact) ** 2
        relative_se = math.sqrt(2.0 * (1.0 + 2.0 * rho2) / board.shape[0])
        measured = float(np.var(board[:, k]))
        assert abs(measured / exact - 1.0) < ARW_SIGMAS * relative_se, (k, measured, exact)
        assert relative_se < 0.03      # the test can tell a factor 2 (one- or two-sided)


# -- direct holds, indirect drifts ------------------------------------------------------

BASE_BIAS = np.array([1e-3, 2e-3, -1.5e-3])      # [rad/s] in B
PAYLOAD_BIAS = np.array([4e-4, 5e-4, -3e-4])     # [rad/s] in the camera's frame
#: A gentle base (1 deg): the line-of-sight kinematics are the small-angle ones to ~1e-4.
GENTLE = SineSettings(amplitude_deg=np.array([1.0, 1.0, 1.0]),
                      frequency=np.array([0.3, 0.2, 0.25]), phase_deg=np.array([0.0, 30.0, 60.0]))
DRIFT_DURATION = 4.0
DRIFT_FROM = 1.0   # [s]: the fit starts after PID's integral has taken up the ramp
#: The joints' drift rates against the bias's: the base's 1 deg turns the camera's axes
#: by ~2e-4 rad against the base's, and PID's ramp error decays ~exp(-t); 2 % of |b|.
DRIFT_RTOL = 0.02


def _drift(run) -> np.ndarray:
    """Each joint's least-squares slope of e = q - q_ref after DRIFT_FROM [rad/s]."""
    keep = run.t >= DRIFT_FROM
    t = run.t[keep] - run.t[keep].mean()
    e = (run.q - run.q_ref)[keep]
    return t @ (e - e.mean(axis=0)) / (t @ t)


def test_direct_stabilization_holds_the_line_of_sight_where_indirect_drifts(pan_tilt):
    """A base gyro biased by b = [1e-3, 2e-3, -1.5e-3] rad/s. Indirect, the controller's
    reference integrates w + b, so the camera turns at -b about its held axes: the tilt
    drifts at -b_y, the pan at -b_z, and health reports a "pointing_drift" problem
    naming that rate. Direct, on a perfect payload gyro, the same base gyro does not
    matter: no drift (1 % of |b|), no problem. Direct on a payload gyro biased by b_p,
    the loop nulls the reading, so the camera turns at -b_p: tilt -b_p,y, pan -b_p,z.
    Catches the direct loop still reading the base gyro, the payload bias's axes or
    sign, the drift figure not the run's."""
    config = default_config(pan_tilt)
    motion = SineMotion(GENTLE)
    common = dict(sample_rate=SAMPLE_RATE, gyro_bias=BASE_BIAS)
    runs = {name: simulate_hardware("pid", motion, DRIFT_DURATION, config, step=STEP,
                                    hardware=HardwareSettings(**common, **extra),
                                    gimbal=pan_tilt)
            for name, extra in (("indirect", {}), ("direct", {"stabilization": "direct"}),
                                ("direct_biased", {"stabilization": "direct",
                                                   "payload_gyro_bias": PAYLOAD_BIAS}))}
    scale = float(np.linalg.norm(BASE_BIAS))
    expected = {"indirect": -np.array([BASE_BIAS[1], BASE_BIAS[2]]),
                "direct": np.zeros(2),
                "direct_biased": -np.array([PAYLOAD_BIAS[1], PAYLOAD_BIAS[2]])}
    for name, run in runs.items():
        np.testing.assert_allclose(_drift(run), expected[name], rtol=0,
                                   atol=DRIFT_RTOL * scale, err_msg=name)
        drift = run.metadata["pointing_drift"]
        assert drift["measured_rad_s"] == pytest.approx(np.linalg.norm(expected[name]),
                                                        abs=DRIFT_RTOL * scale)
        kinds = [p["kind"] for p in assess(run, gimbal=pan_tilt)["problems"]]
        assert ("pointing_drift" in kinds) == (name == "indirect"), (name, kinds)
    indirect = runs["indirect"].metadata["pointing_drift"]
    assert indirect["predicted_rad_s"] == pytest.approx(math.hypot(BASE_BIAS[1], BASE_BIAS[2]),
                                                        rel=DRIFT_RTOL)
    # Where indirect has drifted by |b| t, direct holds to its loop's own error.
    end_indirect = np.abs(runs["indirect"].q[-1] - runs["indirect"].q_ref[-1]).max()
    end_direct = np.abs(runs["direct"].q[-1] - runs["direct"].q_ref[-1]).max()
    assert end_indirect > 0.5 * 2e-3 * DRIFT_DURATION > 100 * end_direct


def test_the_payload_gyros_scale_factor_and_misalignment_turn_its_reading(pan_tilt):
    """A payload gyro biased by b_p, its axes the camera's turned by R = exp([theta]x),
    reading (1 + s_i) times the rate along each: it reads M w_cam + b_p with
    M = (I + diag(s)) R^T. On a still base the joints turn the camera about its held
    axes (y, z) alone, and the loop nulls the reading's held components, so the camera
    drifts at w_held = -(M_held)^-1 b_p,held (the tilt at its y, the pan at its z).
    Catches R for R^T, the scale factor on the wrong side, either one ignored."""
    theta = np.array([0.5, 0.05, -0.05])
    scale = np.array([0.01, 0.4, -0.3])
    angle = np.linalg.norm(theta)
    k = np.array([[0, -theta[2], theta[1]], [theta[2], 0, -theta[0]],
                  [-theta[1], theta[0], 0]]) / angle
    rotation = np.eye(3) + math.sin(angle) * k + (1 - math.cos(angle)) * (k @ k)
    m = np.diag(1 + scale) @ rotation.T
    # The camera's rate is (0, w_y, w_z) here (the joints turn it about y and z alone).
    held = [1, 2]
    w_held = -np.linalg.solve(m[np.ix_(held, held)], PAYLOAD_BIAS[held])
    hw = HardwareSettings(sample_rate=SAMPLE_RATE, stabilization="direct",
                          payload_gyro_bias=PAYLOAD_BIAS, payload_gyro_scale_factor=scale,
                          payload_gyro_misalignment=theta)
    config = default_config(pan_tilt)
    run = simulate_hardware("pid", Still(), DRIFT_DURATION, config, step=STEP, hardware=hw,
                            gimbal=pan_tilt)
    # State order (tilt, pan): the camera's y rate is the tilt's, its z rate the pan's.
    np.testing.assert_allclose(_drift(run), w_held, rtol=0,
                               atol=DRIFT_RTOL * float(np.abs(w_held).max()))
    plain = simulate_hardware("pid", Still(), DRIFT_DURATION, config, step=STEP,
                              hardware=replace(hw, payload_gyro_scale_factor=np.zeros(3),
                                               payload_gyro_misalignment=np.zeros(3)),
                              gimbal=pan_tilt)
    assert np.abs(_drift(plain) - w_held).max() > 5 * DRIFT_RTOL * float(np.abs(w_held).max())


# -- the sensors' dynamics ----------------------------------------------------------------

def _butterworth(f: float, corner: float) -> complex:
    """A second-order Butterworth low-pass w_n^2 / (s^2 + sqrt(2) w_n s + w_n^2) at
    s = j 2 pi f, w_n = 2 pi corner."""
    x = f / corner
    return 1.0 / complex(1.0 - x * x, math.sqrt(2.0) * x)


def _phasor(t: np.ndarray, y: np.ndarray, f: float) -> complex:
    """The complex amplitude of y at f (least squares on 1, cos, sin): y ~ Re(A e^{jwt})."""
    w = 2 * math.pi * f
    basis = np.column_stack([np.ones_like(t), np.cos(w * t), np.sin(w * t)])
    c = np.linalg.lstsq(basis, y, rcond=None)[0]
    return complex(c[1], -c[2])


#: The controller's reference (Heun over T_s = 1e-4 s) against the filtered rate's
#: integral: (w T_s)^2 / 12 ~ 3e-5 at 10 Hz; the fit over whole periods: rounding.
FILTER_RTOL = 1e-3


@pytest.mark.parametrize("gyro, anti_alias", [(10.0, 0.0), (0.0, 10.0), (10.0, 25.0)])
def test_the_base_gyros_bandwidth_and_the_anti_alias_filter_are_butterworth_pairs(
        pan_tilt, gyro, anti_alias):
    """A base yawing at 10 Hz (0.5 deg): the pan's true reference is -psi, and the
    controller's, which integrates the sampled gyro, is -psi through the gyro's
    bandwidth and the anti-alias filter: its phasor over the true one is
    B(f / f_gyro) B(f / f_aa), B the second-order Butterworth (|B| = 1/sqrt(2), -90 deg
    at its corner). Catches a first-order filter, the corner in rad/s for Hz, the
    damping, a stage dropped, the filters started away from steady state for long."""
    f = 10.0
    sine = SineSettings(amplitude_deg=np.array([0.0, 0.0, 0.5]), frequency=np.array([0.0, 0.0, f]),
                        phase_deg=np.zeros(3))
    hw = HardwareSettings(gyro_bandwidth=gyro, anti_alias_bandwidth=anti_alias)
    run = simulate_hardware("pid", SineMotion(sine), 1.5, default_config(pan_tilt), step=STEP,
                            log_every=1, hardware=hw, gimbal=pan_tilt)
    keep = run.t >= 0.5 - 1e-9
    t = run.t[keep]
    pan = pan_tilt.joints.index("pan")
    seen = _phasor(t, run.states["q_ref_controller"][keep, pan], f)
    true = _phasor(t, run.q_ref[keep, pan], f)
    expected = (_butterworth(f, gyro) if gyro else 1.0) * \
        (_butterworth(f, anti_alias) if anti_alias else 1.0)
    assert abs(seen / true - expected) < FILTER_RTOL * abs(expected), (seen / true, expected)


def test_the_payload_gyros_bandwidth_filters_the_rate_the_board_integrates(pan_tilt):
    """Direct on a still base, a 100 rad/s loop (critically damped PD) through a payload
    gyro of 80 Hz bandwidth behind a 200 Hz anti-alias filter, biased by b_p: the
    reading is b_p + B w_cam, the loop nulls it, and at DC B = 1, so the camera drifts
    at -b_p as unfiltered. Catches the filters' DC gain not 1."""
    kd = W_C * INERTIA
    config = _pid_config(pan_tilt, kd ** 2 / (4 * INERTIA), kd)
    common = dict(sample_rate=SAMPLE_RATE, stabilization="direct",
                  payload_gyro_bias=PAYLOAD_BIAS)
    filtered = simulate_hardware("pid", Still(), DRIFT_DURATION, config, step=STEP,
                                 hardware=HardwareSettings(**common, payload_gyro_bandwidth=80.0,
                                                           anti_alias_bandwidth=200.0),
                                 gimbal=pan_tilt)
    scale = float(np.linalg.norm(PAYLOAD_BIAS))
    np.testing.assert_allclose(_drift(filtered), -PAYLOAD_BIAS[[1, 2]], rtol=0,
                               atol=DRIFT_RTOL * scale)


#: The observer's recursion replayed in NumPy on the same numbers, its rate recovered
#: from PID's torque over kd = 0.2-0.5: rounding [rad/s].
OBSERVER_ATOL = 1e-9


def test_the_tracking_observers_rate_is_its_recursion_on_the_encoder_angles(pan_tilt):
    """joint_rate = "observer" (50 Hz) on the pan-tilt head under a base yawing 10 deg at
    2 Hz, PD (ki = 0) at 2 kHz: PID's rate error, recovered from its torque
    tau = -(kp e + kd de) with e the measured angle less the controller's reference,
    plus the reference rate (the pan's -r, the tilt's 0: a level base yawing) is the
    observer's rate: the recursion (forward Euler over T_s, critically damped:
    k1 = 2 w_o, k2 = w_o^2) started on the first angle at rest, replayed here on the
    true angles. Catches the gains exchanged, the bandwidth in Hz for rad/s, the
    observer's output taken before its update."""
    sine = SineSettings(amplitude_deg=np.array([0.0, 0.0, 10.0]),
                        frequency=np.array([0.0, 0.0, 2.0]), phase_deg=np.zeros(3))
    w_o = 2 * math.pi * 50.0
    kd = W_C * INERTIA
    kp = kd ** 2 / (4 * INERTIA)
    run = simulate_hardware("pid", SineMotion(sine), 0.5, _pid_config(pan_tilt, kp, kd),
                            step=STEP, log_every=round(T_S / STEP), gimbal=pan_tilt,
                            hardware=HardwareSettings(sample_rate=SAMPLE_RATE,
                                                      joint_rate="observer",
                                                      observer_bandwidth=50.0))
    angle, rate = run.q[0].copy(), np.zeros(2)
    replay = [rate.copy()]
    for q in run.q[1:]:
        miss = q - angle
        angle = angle + T_S * (rate + 2 * w_o * miss)
        rate = rate + T_S * w_o * w_o * miss
        replay.append(rate.copy())
    replay = np.array(replay)
    error = run.q - run.states["q_ref_controller"]
    de = -(run.extras["tau_command"] + kp * error) / kd
    pan = pan_tilt.joints.index("pan")
    reference_rate = np.zeros_like(de)
    reference_rate[:, pan] = -run.w[:, 2]
    np.testing.assert_allclose(de + reference_rate, replay, rtol=0, atol=OBSERVER_ATOL)
    assert np.abs(replay - run.dq).max() > 1e-3   # it lags the truth [rad/s]


# -- off by default -------------------------------------------------------------------------

def test_the_payload_keys_are_inert_while_indirect_and_the_observers_without_it(pan_tilt):
    """Every payload-gyro key, and observer_bandwidth, set while stabilization is
    "indirect" and joint_rate "ideal": the run is bit for bit the run without them (the
    base gyro's draws unchanged: the payload gyro draws from a stream of its own)."""
    config = default_config(pan_tilt)
    base = HardwareSettings(sample_rate=SAMPLE_RATE, gyro_noise_density=1e-4,
                            gyro_bias_instability=1e-4, seed=5)
    loaded = replace(base, payload_gyro_bandwidth=50.0, payload_gyro_noise_density=1e-3,
                     payload_gyro_bias=PAYLOAD_BIAS, payload_gyro_bias_instability=1e-3,
                     payload_gyro_scale_factor=np.array([0.1, 0.1, 0.1]),
                     payload_gyro_misalignment=np.array([0.1, 0.0, 0.0]),
                     observer_bandwidth=3.0)
    runs = [simulate_hardware("pid", SineMotion(GENTLE), 0.5, config, step=STEP, hardware=hw,
                              gimbal=pan_tilt) for hw in (base, loaded)]
    np.testing.assert_array_equal(runs[0].q, runs[1].q)
    np.testing.assert_array_equal(runs[0].tau, runs[1].tau)


LAW_FILE = f"{Path(__file__).parents[1] / 'examples' / 'laws' / 'computed_torque.py'}:computed_torque"


@pytest.mark.parametrize("keys", [{"stabilization": "direct"}, {"derivative_filter": 100.0}])
def test_a_law_written_in_python_is_refused_what_only_the_built_in_c_does(keys):
    """Direct stabilization hands the law errors, not joint angles, and the controller
    filters live in the built-in controllers' C: a written law is refused either, with
    the key named, before anything flies."""
    from isp_codegen.board.hardware import hardware_spec
    from isp_codegen.errors import UserError
    from isp_codegen.laws import load_law

    config = default_config()
    config = replace(config, hardware=replace(config.hardware, **keys))
    with pytest.raises(UserError, match=next(iter(keys))):
        hardware_spec(load_law(LAW_FILE).name, config, 0.1, motion=Still())
