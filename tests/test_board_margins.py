"""`isp analyze --hardware`: each joint's margins with the board's delay, sensor lags and the
controller's filters in the loop (``analysis.hardware_margins``), against closed forms.

- A PD on a rigid joint of a gimbal whose joints do not couple at the operating point
  (principal bodies, no imbalance: M diagonal at q = 0, checked) has the loop gain
  L(s) = (kd s + kp) / (J s^2 + c s): its crossover and phase margin by hand. A delay
  e^{-sT} leaves |L| and the crossover as they are and takes w_c T from the phase
  margin, exactly; the board's hold and one sample of computation delay,
  e^{-sT} (1 - e^{-sT}) / (sT), move the crossover to the root of |L0| sinc(w T / 2) = 1.
- A second-order sensor lag w_n^2 / (s^2 + 2 zeta w_n s + w_n^2) on both measured
  signals (the payload gyro, direct stabilization) costs the loop its own phase at the
  crossover, -atan2(2 zeta w / w_n, 1 - (w / w_n)^2).
- With no element, the frequency-response margins are python-control's to 1e-9 (on a
  three-joint gimbal whose joints couple, products of inertia).
- The tracking observer's response is the one of the observer the board steps, driven
  by a sampled sine in the test.
- The poles at 0 are named by the states they live on; `isp isolation`'s band flags,
  and a two-mass joint's resonance at ~120 Hz in the simulated isolation curve.
"""
from __future__ import annotations

import json
import math

import numpy as np
import pytest
from scipy.optimize import brentq

from isp_codegen.analysis import hardware_margins as hm
from isp_codegen.analysis.linearize import linearize_config
from isp_codegen.analysis.margins import all_margins
from isp_codegen.analysis.report import analyze_controller
from isp_codegen.cli import main
from isp_codegen.config import load_config
from isp_codegen.gimbal.gimbal_file import parse_gimbal
from isp_codegen.gimbal.gimbal_model import GimbalModel
from isp_codegen.loop.loops import closed_loop

#: Margins from the frequency response against closed forms and python-control: the
#: crossings are refined by Brent's method to 1e-14 rad/s; the rest is rounding.
MARGIN_RTOL = 1e-9

#: Pan (z) and tilt (y), principal bodies, balanced, viscous friction only.
PAN_TILT = """
name = "margins-pan-tilt"
stabilize = "direction"
los_axis = "x"

[[joint]]
name = "pan"
axis = "z"
inertia = [6e-3, 7e-3, 1.1e-2, 0.0, 0.0, 0.0]
viscous = 0.03

[[joint]]
name = "tilt"
axis = "y"
inertia = [1.5e-3, 2.2e-3, 1.8e-3, 0.0, 0.0, 0.0]
viscous = 0.01
"""
#: By hand at q = 0: tilt's J is its body's I_yy; pan's the pan body's I_zz plus tilt's.
J = {"tilt": 2.2e-3, "pan": 1.1e-2 + 1.8e-3}
C = {"tilt": 0.01, "pan": 0.03}
#: PD gains, state order [tilt, pan] (ki = 0).
KP = {"tilt": 4.0, "pan": 6.0}
KD = {"tilt": 0.08, "pan": 0.15}
PD = """
[simulation]
step = 1e-4

[pid]
kp = [4.0, 6.0]
ki = [0.0, 0.0]
kd = [0.08, 0.15]
"""

#: Three joints whose loops couple: products of inertia in every body.
COUPLED = """
name = "margins-coupled"
stabilize = "attitude"
los_axis = "x"

[[joint]]
name = "outer"
axis = "z"
inertia = [8e-3, 9e-3, 1.2e-2, 4e-4, -3e-4, 2e-4]
viscous = 0.02

[[joint]]
name = "middle"
axis = "y"
inertia = [3e-3, 4e-3, 3.5e-3, 2e-4, 1e-4, -1.5e-4]
viscous = 0.01

[[joint]]
name = "inner"
axis = "x"
inertia = [1.2e-3, 9e-4, 1e-3, -5e-5, 8e-5, 6e-5]
viscous = 0.005
"""


LAW = '''
from isp_codegen import law


@law(params={"kp": [4.0, 6.0], "kd": [0.08, 0.15]})
def pd(x):
    """A PD on the joint errors."""
    return -(x.p.kp * (x.q - x.q_ref) + x.p.kd * (x.dq - x.dq_ref))
'''


def _model(tmp_path, text: str) -> GimbalModel:
    path = tmp_path / (parse_gimbal(text.encode()).name + ".toml")
    path.write_text(text)
    return GimbalModel(str(path))


def _config(tmp_path, model: GimbalModel, text: str):
    path = tmp_path / "config.toml"
    path.write_text(text)
    return load_config(path, gimbal=model), path


def _pd(joint: str, w):
    """L0(j w) = (kd j w + kp) / (J (j w)^2 + c j w)."""
    s = 1j * np.asarray(w, dtype=float)
    return (KD[joint] * s + KP[joint]) / (J[joint] * s * s + C[joint] * s)


def _pd_crossover(joint: str) -> float:
    """|kd j w + kp| = |J (j w)^2 + c j w|: J^2 w^4 + (c^2 - kd^2) w^2 - kp^2 = 0 [rad/s]."""
    a, b, c = J[joint] ** 2, C[joint] ** 2 - KD[joint] ** 2, -KP[joint] ** 2
    return math.sqrt((-b + math.sqrt(b * b - 4 * a * c)) / (2 * a))


def _pd_phase_margin(joint: str, w: float) -> float:
    """180 + arg L0(j w) [deg]: 180 + atan(kd w / kp) - 90 - atan(J w / c)."""
    return 90.0 + math.degrees(math.atan2(KD[joint] * w, KP[joint])
                               - math.atan2(J[joint] * w, C[joint]))


def _split(model, config, controller):
    linear = linearize_config(controller, config, model)
    loop = closed_loop(controller, "full", False, model)
    return linear, hm.split_loop(linear, tuple(loop.law_state_names))


def test_the_pd_loops_margins_are_the_closed_forms_and_the_board_off_changes_nothing(tmp_path):
    model = _model(tmp_path, PAN_TILT)
    m = model.mass_matrix(np.zeros(model.n))
    np.testing.assert_allclose(m, np.diag([J[j] for j in model.joints]), rtol=1e-12, atol=1e-15)
    config, _ = _config(tmp_path, model, PD)
    out = analyze_controller("pid", config, gimbal=model, hardware=True)
    for joint in model.joints:
        wc = _pd_crossover(joint)
        plain = out["margins"][joint]
        assert abs(plain["crossover_hz"] * 2 * math.pi / wc - 1) < MARGIN_RTOL
        assert abs(plain["phase_deg"] / _pd_phase_margin(joint, wc) - 1) < MARGIN_RTOL
        assert plain["gain_db"] is None        # the phase never reaches -180 deg
        without = out["hardware_margins"]["joints"][joint]["without"]
        assert {k: without[k] for k in plain} == plain
        assert abs(without["delay_margin_s"]
                   / (math.radians(_pd_phase_margin(joint, wc)) / wc) - 1) < MARGIN_RTOL


def test_a_delay_takes_w_c_t_from_the_phase_margin_exactly(tmp_path):
    model = _model(tmp_path, PAN_TILT)
    config, _ = _config(tmp_path, model, PD)
    _, split = _split(model, config, "pid")
    delay = 2.5e-3   # [s]
    element = hm.Element("delay", "torque", hm.delay(delay), "test")
    for j, joint in enumerate(model.joints):
        wc = _pd_crossover(joint)
        grid = hm.frequency_grid(split, 1e5)
        board = hm.grid_margins(lambda w, j=j: hm.loop_response(split, [element], j, w), grid)
        assert abs(board["crossover_hz"] * 2 * math.pi / wc - 1) < MARGIN_RTOL
        expected = _pd_phase_margin(joint, wc) - math.degrees(wc * delay)
        assert abs(board["phase_deg"] - expected) < MARGIN_RTOL * abs(expected)
        assert abs(board["delay_margin_s"] / (math.radians(expected) / wc) - 1) < MARGIN_RTOL
        # The loop's response is the closed form's at every frequency, delay and all.
        w = np.logspace(-1, 4, 30)
        np.testing.assert_allclose(hm.loop_response(split, [element], j, w),
                                   _pd(joint, w) * np.exp(-1j * w * delay), rtol=1e-12)


def test_the_boards_hold_and_computation_delay_through_the_config(tmp_path):
    model = _model(tmp_path, PAN_TILT)
    period = 1e-3   # 1 kHz: ten of the plant's steps
    config, path = _config(tmp_path, model, PD + "\n[hardware]\nsample_rate = 1000.0\n"
                           "computation_delay = true\n")
    out = analyze_controller("pid", config, gimbal=model, hardware=True)["hardware_margins"]
    assert out["delay_s"] == pytest.approx(1.5 * period, rel=1e-15)
    assert [e["name"] for e in out["elements"]] == ["zero-order hold", "computation delay"]
    for joint in model.joints:
        # |L0(j w)| sinc(w T / 2) = 1 moves the crossover a little; the phase is
        # L0's less w (T + T / 2).
        gain = lambda w, joint=joint: abs(_pd(joint, w)) * abs(
            math.sin(w * period / 2) / (w * period / 2)) - 1
        wc = brentq(gain, 0.5 * _pd_crossover(joint), 2 * _pd_crossover(joint), xtol=1e-14)
        expected = _pd_phase_margin(joint, wc) - math.degrees(1.5 * wc * period)
        board = out["joints"][joint]
        assert abs(board["with"]["crossover_hz"] * 2 * math.pi / wc - 1) < MARGIN_RTOL
        assert abs(board["with"]["phase_deg"] / expected - 1) < MARGIN_RTOL
        cost = board["phase_cost_deg"]
        assert cost["zero-order hold"] == pytest.approx(-math.degrees(wc * period / 2), rel=1e-9)
        assert cost["computation delay"] == pytest.approx(-math.degrees(wc * period), rel=1e-9)
        assert cost["total"] == pytest.approx(-math.degrees(1.5 * wc * period), rel=1e-9)


@pytest.mark.parametrize("keys, names", [
    ({"payload_gyro_bandwidth": 12.0}, ["payload gyro"]),
    ({"payload_gyro_bandwidth": 25.0, "anti_alias_bandwidth": 9.0},
     ["payload gyro", "anti-alias filter"]),
])
def test_a_second_order_sensor_lag_costs_its_own_phase_at_crossover(tmp_path, keys, names):
    model = _model(tmp_path, PAN_TILT)
    lines = "".join(f"{k} = {v}\n" for k, v in keys.items())
    config, _ = _config(tmp_path, model, PD + f'\n[hardware]\nstabilization = "direct"\n{lines}')
    out = analyze_controller("pid", config, gimbal=model, hardware=True)["hardware_margins"]
    for joint in model.joints:
        board = out["joints"][joint]
        w = board["with"]["crossover_hz"] * 2 * math.pi
        for name, key in zip(names, keys):
            wn, zeta = 2 * math.pi * keys[key], 1 / math.sqrt(2)
            expected = -math.degrees(math.atan2(2 * zeta * w / wn, 1 - (w / wn) ** 2))
            # the joints do not couple here, so a lag on every channel is the loop's own
            assert board["phase_cost_deg"][name] == pytest.approx(expected, rel=1e-9, abs=1e-9)
        assert board["with"]["phase_deg"] < board["without"]["phase_deg"]


def test_the_controllers_notch_costs_its_biquads_phase_at_crossover_on_its_joint(tmp_path):
    """[hardware] controller_notch_* on the tilt joint only: at the board's crossover the
    notch takes arg H(e^{j w_c T}) of its biquad (board/filters.py, the embedded C's) on
    tilt and nothing on pan (a number per joint, state order [tilt, pan])."""
    from isp_codegen.board.filters import frequency_response, notch_coefficients

    model = _model(tmp_path, PAN_TILT)
    rate, f_n, width, depth = 2000.0, 60.0, 0.7, 0.05
    config, _ = _config(tmp_path, model, PD + f"\n[hardware]\nsample_rate = {rate}\n"
                        f"controller_notch_frequency = [{f_n}, 0.0]\n"
                        f"controller_notch_width = {width}\ncontroller_notch_depth = {depth}\n")
    out = analyze_controller("pid", config, gimbal=model, hardware=True)["hardware_margins"]
    assert [e["name"] for e in out["elements"]] == ["zero-order hold", "controller notch"]
    b, a = notch_coefficients(f_n, width, depth, rate)
    tilt, pan = out["joints"]["tilt"], out["joints"]["pan"]
    f_c = tilt["with"]["crossover_hz"]
    expected = math.degrees(np.angle(frequency_response(b, a, f_c, rate)))
    assert expected < -1.0   # the notch's phase lag below its centre is what is measured
    assert tilt["phase_cost_deg"]["controller notch"] == pytest.approx(expected, rel=1e-9)
    assert pan["phase_cost_deg"]["controller notch"] == pytest.approx(0.0, abs=1e-12)


#: The sampled loop's margins at the period where its eigenvalues reach |z| = 1 (found to
#: 1e-15 s): 0 to the rounding of the bisection's period.
LIMIT_ATOL = 1e-6


@pytest.mark.parametrize("delay", [0, 1])
def test_the_sampled_loops_margins_vanish_where_its_eigenvalues_reach_the_unit_circle(
        tmp_path, delay):
    """Two independent routes to the sampled loop's stability: its eigenvalues
    (``stability.sampled_loop_radius``) and its frequency response (the Nyquist
    criterion): at the period where the first says |z| = 1 the second's gain or phase
    margin is 0 on the joint that sets it, and a little below it every margin is positive."""
    from isp_codegen.analysis.stability import sampled_loop_radius
    from isp_codegen.config import HardwareSettings

    model = _model(tmp_path, PAN_TILT)
    # with an integral gain (at ki = 0 the integral no gain reads is a pole at z = 1)
    config, _ = _config(tmp_path, model, PD.replace("ki = [0.0, 0.0]", "ki = [2.0, 3.0]"))
    linear, split = _split(model, config, "pid")
    periods = np.logspace(-4, 0, 81)
    radius = np.array([sampled_loop_radius(linear, t, delay) for t in periods])
    k = int(np.flatnonzero(radius >= 1)[0])
    limit = brentq(lambda t: sampled_loop_radius(linear, t, delay) - 1, periods[k - 1],
                   periods[k], xtol=1e-15)

    def margins(period):
        elements, _ = hm.loop_elements(HardwareSettings(computation_delay=bool(delay)), "pid",
                                       period)
        loop = hm.sampled_loop(split, elements, period)
        nyquist = math.pi / period
        grid = hm.frequency_grid(split, nyquist)
        grid = grid[grid < nyquist * (1 - hm.NYQUIST_MARGIN)]
        return [hm.grid_margins(lambda w, j=j: hm.broken(hm.sampled_matrix(loop, elements, w), j),
                                grid, nyquist) for j in range(model.n)]

    at_limit = margins(limit)
    nearest = min(min(abs(m["gain_db"]) if m["gain_db"] is not None else math.inf,
                      abs(m["phase_deg"]) if m["phase_deg"] is not None else math.inf)
                  for m in at_limit)
    assert nearest < LIMIT_ATOL
    for m in margins(0.99 * limit):
        assert m["phase_deg"] is None or m["phase_deg"] > 0
        assert m["gain_db"] is None or m["gain_db"] > 0


def test_one_more_element_is_one_more_transfer_function_on_its_joint(tmp_path):
    """The hook for a controller's notch: a "torque" element with one response per joint
    multiplies that joint's loop by it (the joints do not couple here) and leaves the
    other's as it was."""
    model = _model(tmp_path, PAN_TILT)
    config, _ = _config(tmp_path, model, PD)
    _, split = _split(model, config, "pid")
    notch = hm.notch(5.0, 0.4, 0.1)
    tilt = model.joints.index("tilt")

    def per_joint(w):
        out = np.ones((len(w), model.n), complex)
        out[:, tilt] = notch(w)
        return out

    element = hm.Element("controller notch", "torque", per_joint, "test")
    w = np.logspace(0, 3, 40)
    for j in range(model.n):
        ratio = hm.loop_response(split, [element], j, w) / hm.loop_response(split, [], j, w)
        np.testing.assert_allclose(ratio, notch(w) if j == tilt else np.ones(len(w)),
                                   rtol=1e-12)
    # its depth at the centre: d
    assert abs(notch(np.array([2 * math.pi * 5.0]))[0] - 0.1) < 1e-12


@pytest.mark.parametrize("controller", ["pid", "afsmc"])
def test_without_an_element_the_margins_are_python_controls(tmp_path, controller):
    model = _model(tmp_path, COUPLED)
    config, _ = _config(tmp_path, model, "")
    linear, split = _split(model, config, controller)
    old = all_margins(linear)
    lowest_hz = hm.GRID_LOWEST_RAD_S / (2 * math.pi)
    for j, joint in enumerate(model.joints):
        if (old[joint]["phase_crossover_hz"] or math.inf) < lowest_hz:
            # PID's integrator on a joint without stiffness: L -> -ki / (J s^3 ...) as
            # w -> 0, its phase tends to -180 deg, and python-control reports a crossing
            # at 3.5e-8 Hz (|L| ~ 1e16) below the grid's lowest frequency.
            old[joint] = {**old[joint], "gain_db": None, "phase_crossover_hz": None}
        new = hm.grid_margins(lambda w, j=j: hm.loop_response(split, [], j, w),
                              hm.frequency_grid(split, 1e7))
        for key, value in old[joint].items():
            if value is None:
                assert new[key] is None, (joint, key)
            else:
                assert abs(new[key] - value) <= MARGIN_RTOL * abs(value), (joint, key)
        # Two solves of (j w I - A) against python-control's one: they agree to the
        # conditioning of A at w = 0.1 rad/s (PID's integrator: |L| ~ 1e6 there).
        w = np.logspace(-1, 5, 25)
        ref = np.array([complex(linear.loop_gain(j)(1j * x)) for x in w])
        np.testing.assert_allclose(hm.loop_response(split, [], j, w), ref, rtol=1e-8)


def test_the_observers_response_is_the_sampled_observers(rng):
    """The board's observer (x1 += T (x2 + k1 (q - x1)), x2 += T k2 (q - x1)) driven by
    q_k = sin(w k T): its rate's steady sine over the true rate's, by least squares."""
    period, bandwidth = 1e-3, 40.0
    wo = 2 * math.pi * bandwidth
    k1, k2 = 2 * wo, wo * wo
    for w in rng.uniform(20.0, 2000.0, 3):
        k = np.arange(6000)
        q = np.sin(w * k * period)
        x1, x2, rates = q[0], 0.0, np.empty(len(k))
        for i, qk in enumerate(q):
            if i:
                miss = qk - x1
                x1, x2 = x1 + period * (x2 + k1 * miss), x2 + period * k2 * miss
            rates[i] = x2
        tail = slice(3000, None)
        basis = np.column_stack([np.cos(w * k * period), np.sin(w * k * period)])[tail]
        (a, b), *_ = np.linalg.lstsq(basis, rates[tail], rcond=None)
        measured = (a - 1j * b) / w       # the rate over the true rate w cos(w t)
        expected = hm.observer_rate(bandwidth, period)(np.array([w]))[0]
        assert abs(measured - expected) < 1e-9 * abs(expected)
    # As T -> 0 it is the continuous w_o^2 / (s + w_o)^2.
    w = np.array([10.0, 250.0, 900.0])
    np.testing.assert_allclose(hm.observer_rate(bandwidth, 1e-8)(w),
                               wo ** 2 / (1j * w + wo) ** 2, rtol=1e-5)


def test_analyze_hardware_json_is_additive_and_a_bad_rate_is_one_line(tmp_path, capsys):
    model = _model(tmp_path, PAN_TILT)
    _, path = _config(tmp_path, model, PD + '\n[hardware]\npreset = "small-gimbal"\n'
                      'joint_rate = "observer"\nderivative_filter = 300.0\n')
    args = ["analyze", "--controller", "pid", "--gimbal", str(model.spec), "--config", str(path),
            "--json"]
    assert main(args) == 0
    plain = json.loads(capsys.readouterr().out)["controllers"]["pid"]
    assert "hardware_margins" not in plain
    assert main(args + ["--hardware"]) == 0
    board = json.loads(capsys.readouterr().out)["controllers"]["pid"]
    assert {k: v for k, v in board.items() if k != "hardware_margins"} == plain
    names = [e["name"] for e in board["hardware_margins"]["elements"]]
    assert names == ["zero-order hold", "computation delay", "motor lag", "rate observer",
                     "derivative filter"]
    for joint in model.joints:
        assert set(board["hardware_margins"]["joints"][joint]["phase_cost_deg"]) == {
            *names, "total"}
    path.write_text(PD + "\n[hardware]\nsample_rate = 3000.0\n")
    assert main(args + ["--hardware"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("isp: error:") and "hardware.sample_rate" in err[0]
    # A law written in Python has no filters in its C, as the hardware loop says too.
    law = tmp_path / "pd.py"
    law.write_text(LAW)
    path.write_text(PD + "\n[hardware]\nderivative_filter = 100.0\n")
    written = ["analyze", "--controller", f"{law}:pd", "--gimbal", str(model.spec), "--config",
               str(path), "--hardware"]
    assert main(written) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "hardware.derivative_filter" in err[0]


def test_the_poles_at_zero_are_named_by_their_states(tmp_path):
    from isp_codegen.analysis.report import format_analysis, zero_pole_states

    model = _model(tmp_path, PAN_TILT.replace("viscous = 0.01", "viscous = 0.0"))
    config, _ = _config(tmp_path, model, PD)
    # Without control or friction the tilt joint is free: its angle and rate carry two
    # poles at 0; pan's viscous friction damps its rate, not its angle.
    names = zero_pole_states(linearize_config("none", config, model))
    assert set(names) == {"q[tilt]", "dq[tilt]", "q[pan]", "q_ref[tilt]", "q_ref[pan]"}
    # PD (ki = 0): the reference, and the integral no gain reads.
    assert set(zero_pole_states(linearize_config("pid", config, model))) == {
        "q_ref[tilt]", "q_ref[pan]", "integral[tilt]", "integral[pan]"}
    out = analyze_controller("afsmc", config, gimbal=model)
    bases = {n.split("[")[0] for n in out["zero_pole_states"]}
    assert bases == {"q_ref", "sigma", "f"}
    text = format_analysis({"operating_point": "-", "controllers": {"afsmc": out}})
    assert "(on q_ref, sigma, f: the reference, the adaptive gains)" in text
    # Stick-slip friction's mode and switch instant stand still at the point: named,
    # not taken for adaptive gains.
    sticky = _model(tmp_path, PAN_TILT.replace('name = "margins-pan-tilt"',
                                               'name = "margins-pan-tilt-sticky"').replace(
        "viscous = 0.03", 'viscous = 0.03\ncoulomb = 0.02\nfriction = "stick-slip"'))
    config, _ = _config(tmp_path, sticky, PD)
    bases = {n.split("[")[0] for n in zero_pole_states(linearize_config("pid", config, sticky))}
    assert bases == {"q_ref", "integral", "friction_mode", "friction_event_t"}


#: A two-mass pan joint: rotor J_m on a shaft of stiffness k to the body J_L, the
#: bearing's viscous friction b its only link to the base; tilt rigid.
FLEX = """
name = "margins-flex-120"
stabilize = "direction"
los_axis = "x"

[[joint]]
name = "pan"
axis = "z"
inertia = [8e-3, 8e-3, 1e-2, 0.0, 0.0, 0.0]
viscous = 0.1
motor_inertia = 1e-3
shaft_stiffness = 526.3
shaft_damping = 0.01

[[joint]]
name = "tilt"
axis = "y"
inertia = [2e-3, 3e-3, 2.5e-3, 0.0, 0.0, 0.0]
viscous = 0.05
"""
#: The simulated curve against the closed form b / (J_L s + b + (c s + k) J_m s /
#: (J_m s^2 + c s + k)), as a share of its peak: RK4 at 1e-4 s on a 754 rad/s mode
#: (h w = 0.075) and a fit over two periods after six time constants of the slowest
#: mode, whose e^-6 of transient is left (measured: 1.4e-3 of the peak, at the dip
#: below the resonance).
FLOWN_SHARE = 3e-3


def test_isolation_sweeps_above_50_hz_and_shows_a_120_hz_shaft_mode(tmp_path, capsys):
    model = _model(tmp_path, FLEX)
    # J_L: the pan body's I_zz and the tilt body's (M_pan,pan at q = 0)
    jl, jm, k, c, b = 1e-2 + 2.5e-3, 1e-3, 526.3, 0.01, 0.1
    resonance = math.sqrt(k * (1 / jm + 1 / jl)) / (2 * math.pi)     # 120.0 Hz
    assert abs(resonance - 120.0) < 0.1
    args = ["isolation", "--controller", "none", "--gimbal", str(model.spec), "--json",
            "--min-frequency", "100", "--max-frequency", "140", "--per-decade", "200"]
    assert main(args) == 0
    payload = json.loads(capsys.readouterr().out)
    f = np.array(payload["frequencies_hz"])
    assert f[0] == pytest.approx(100.0) and f[-1] == pytest.approx(140.0)
    flown = np.array(payload["controllers"]["none"]["pan"]["nonlinear"])
    s = 2j * np.pi * f
    expected = np.abs(b / (jl * s + b + (c * s + k) * jm * s / (jm * s * s + c * s + k)))
    assert np.max(np.abs(flown - expected)) < FLOWN_SHARE * expected.max()
    # The flown curve peaks within the grid's step (10^(1/200) - 1 = 1.2 %) of the
    # resonance, a peak of several times its ends.
    assert abs(f[np.argmax(flown)] / resonance - 1) < 10 ** (1 / 200) - 1
    assert flown.max() > 3 * max(flown[0], flown[-1])


@pytest.mark.parametrize("flags, message", [
    (["--min-frequency", "-1"], "--min-frequency must be a positive frequency"),
    (["--min-frequency", "20", "--max-frequency", "10"], "must be below --max-frequency"),
    (["--max-frequency", "6000"], "Nyquist frequency"),
])
def test_isolation_refuses_a_bad_band_in_one_line(flags, message, capsys):
    assert main(["isolation", "--controller", "pid", *flags]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("isp: error:") and message in err[0]


def test_the_zero_poles_text_says_what_plant_states_are():
    from isp_codegen.analysis.report import _zero_pole_text

    assert _zero_pole_text(["q_ref[0]", "q_ref[1]", "cable_friction_roll[0]",
                            "current_integral_pan[0]", "mystery[0]"]) == (
        "q_ref, cable_friction_roll, current_integral_pan, mystery: the reference, the cable "
        "harness's Dahl friction, the current loops' integrals")
    assert _zero_pole_text(["mystery[0]"]) == "mystery"
