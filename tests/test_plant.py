"""The plant a real joint has (``loop/plant_elements``), against closed forms.

- A two-mass joint (rotor J_m, shaft k, c, body J_load) left without a motor torque
  (``--controller none``) is a free pair of inertias on a spring: its poles are the
  roots of s^2 + c (1/J_m + 1/J_L) s + k (1/J_m + 1/J_L), at the outermost joint
  (stator on the base), a middle one (stator on a body that the rotor's reaction
  turns) and the innermost; ``isp analyze --json`` lists them.
- Without friction, shaft damping or a motor torque on a still base, a gimbal of
  two-mass joints keeps its energy (the bodies', the rotors' 1/2 J_m (a . w_P + theta')^2,
  the shafts' 1/2 k (theta - q)^2) and its angular momentum about the base's joint axis:
  the rotors' reactions and their axial momentum turning with the parents are right.
- The camera's rate over the base's about that joint's axis is, with the bearing's
  viscous friction b the only link to the base,
  b / (J_L s + b + (c s + k) J_m s / (J_m s^2 + c s + k)): the isolation curve's
  peak is that of this closed form.
- The harness's spring k_c and its Dahl friction's stiffness sigma put a rigid
  joint's poles at +-i sqrt((k_c + sigma) / J).
- A motor with the electrics turns its joint up to the speed where the voltage-limited
  torque k_t (V - k_e w) / R meets the friction b w: w = k_t V / (R b + k_t k_e);
  without inductance its torque is that bound at every instant on the way, and the run
  health reports the drive at its bus voltage.
- Cogging -A sin(N theta) on a joint turning at the rate r (the base yawing, the
  line of sight held still) is a torque at N r / (2 pi) Hz of amplitude A, which the
  controller's torque cancels.
- The drive's notch (s^2 + 2 d z w s + w^2) / (s^2 + 2 z w s + w^2) passes a sine
  command scaled by its modulus, d at the notch; its poles are -z w +- i w sqrt(1 - z^2).
- Every new key at its default (0): the loop, its step and a run are today's, bit
  for bit.
"""
from __future__ import annotations

import json
import math
import textwrap

import numpy as np
import pytest

from isp_codegen.analysis.isolation import linear_isolation
from isp_codegen.analysis.linearize import linearize_config
from isp_codegen.cli import main
from isp_codegen.config import default_config
from isp_codegen.errors import UserError
from isp_codegen.gimbal.gimbal_file import gimbal_toml, parse_gimbal
from isp_codegen.gimbal.gimbal_model import GimbalModel
from isp_codegen.laws import load_law
from isp_codegen.loop.closed_loop import ClosedLoop
from isp_codegen.loop.run_spec import LoopOptions
from isp_codegen.loop.simulate import simulate

#: Poles of an undamped or damped two-mass pair against the closed form: the
#: linearization is exact (CasADi's Jacobian), eigenvalues to rounding of |A| ~ 1e7.
POLE_RTOL = 1e-9
#: The tool's linear isolation against the closed-form transfer function.
ISOLATION_RTOL = 1e-6
#: The terminal speed after 8 time constants (e^-8 = 3.4e-4 of the start's gap) with
#: the cogging's ripple averaged over whole periods.
SPEED_RTOL = 1e-3
#: The cogging torque the PID cancels: its loop gain at ~1 Hz is large (its error's
#: share there is below 1 %).
CANCEL_RTOL = 0.02

#: A three-joint chain no preset has: azimuth (z), elevation (x), cross (y); principal
#: bodies, no imbalance, so M is diagonal at q = 0; no bearing friction, so the only
#: damping is the shafts'.
THREE = """
name = "az-el-cross"
stabilize = "attitude"
los_axis = "y"

[[joint]]
name = "az"
axis = "z"
inertia = [7e-3, 6e-3, 9e-3, 0.0, 0.0, 0.0]
motor_inertia = 3e-4
shaft_stiffness = 400.0

[[joint]]
name = "el"
axis = "x"
inertia = [3e-3, 2.5e-3, 2e-3, 0.0, 0.0, 0.0]
motor_inertia = 1.5e-4
shaft_stiffness = 150.0
shaft_damping = 2e-3

[[joint]]
name = "cross"
axis = "y"
inertia = [6e-4, 9e-4, 5e-4, 0.0, 0.0, 0.0]
motor_inertia = 5e-5
shaft_stiffness = 60.0
"""

#: Two joints: pan (z) two-mass with bearing friction (the isolation's only link to
#: the base); tilt (y) rigid with a harness spring and its Dahl hysteresis.
PAN_TILT = """
name = "pan-tilt-flex"
stabilize = "direction"
los_axis = "x"

[[joint]]
name = "pan"
axis = "z"
inertia = [8e-3, 8e-3, 1.2e-2, 0.0, 0.0, 0.0]
viscous = 0.02
motor_inertia = 4e-4
shaft_stiffness = 30.0
shaft_damping = 1e-3

[[joint]]
name = "tilt"
axis = "y"
inertia = [2e-3, 3e-3, 2.5e-3, 0.0, 0.0, 0.0]
cable_stiffness = 0.05
cable_hysteresis = 0.004
cable_hysteresis_stiffness = 0.7
"""

#: A motor on the pan joint: R, k_t = k_e, bus V; cogging of 12 periods a revolution.
MOTOR = """
name = "pan-tilt-motor"
stabilize = "direction"

[[joint]]
name = "pan"
axis = "z"
inertia = [1e-2, 1e-2, 2e-2, 0.0, 0.0, 0.0]
viscous = 0.01
winding_resistance = 1.5
torque_constant = 0.12
bus_voltage = 2.0
cogging_amplitude = 0.003
cogging_harmonic = 12
cogging_phase = 0.4

[[joint]]
name = "tilt"
axis = "y"
inertia = [4e-3, 5e-3, 4e-3, 0.0, 0.0, 0.0]
viscous = 0.01
"""

#: The same motor with inductance and a PI current loop.
INDUCTIVE = MOTOR.replace('name = "pan-tilt-motor"', 'name = "pan-tilt-inductive"').replace(
    "cogging_amplitude = 0.003\ncogging_harmonic = 12\ncogging_phase = 0.4\n",
    "winding_inductance = 2e-3\ncurrent_bandwidth = 400.0\nback_emf_constant = 0.1\n")

CONSTANT_LAW = '''
from isp_codegen import law


@law(params={"torque": [0.0, 3.0]})   # state order [tilt, pan]: 3 N m asked of pan
def spin(x):
    """A constant torque command per joint."""
    return 0 * x.q + x.p.torque
'''


def _model(tmp_path, text: str) -> GimbalModel:
    path = tmp_path / (parse_gimbal(text.encode()).name + ".toml")
    path.write_text(text)
    return GimbalModel(str(path))


def _two_mass_poles(jm: float, jl: float, k: float, c: float) -> np.ndarray:
    scale = 1 / jm + 1 / jl
    return np.roots([1.0, c * scale, k * scale])


def _loads(model: GimbalModel) -> np.ndarray:
    """Each joint's J_load: M_kk at q = 0 (M diagonal there, checked)."""
    m = model.mass_matrix(np.zeros(model.n))
    assert np.allclose(m, np.diag(np.diag(m)), rtol=0, atol=1e-15)
    return np.diag(m)


def test_two_mass_joints_resonate_at_the_closed_form_among_the_open_loop_poles(tmp_path):
    model = _model(tmp_path, THREE)
    linear = linearize_config("none", default_config(model), model)
    poles = linear.poles
    loads = dict(zip(model.joints, _loads(model)))
    plants = dict(zip(model.joints, model.description.plants()))
    for joint in model.joints:
        plant = plants[joint]
        for expected in _two_mass_poles(plant.motor_inertia, loads[joint],
                                        plant.shaft_stiffness, plant.shaft_damping):
            nearest = poles[np.argmin(np.abs(poles - expected))]
            assert abs(nearest - expected) < POLE_RTOL * abs(expected), (joint, nearest, expected)


#: RK4 at h = 1e-5 s over 0.05 s on modes up to 1.2e3 rad/s (h w = 0.012): the
#: energy's drift is ~(h w)^5 per radian of the fastest mode, far below this.
CONSERVED_RTOL = 1e-8


def test_a_free_gimbal_of_two_mass_joints_keeps_its_energy_and_momentum(tmp_path, rng):
    import casadi as ca

    from isp_codegen.analysis.linearize import run_spec
    from isp_codegen.gimbal.gimbal_file import AXES

    model = _model(tmp_path, THREE.replace("shaft_damping = 2e-3", "shaft_damping = 0.0"))
    spec = run_spec("none", default_config(model), model)
    loop = ClosedLoop("none", gimbal=model)
    n, joints = model.n, model.joints
    q0, dq0 = rng.uniform(-0.6, 0.6, n), rng.uniform(-2, 2, n)
    x = loop.initial_state(q0, spec.law_params, dq0)
    for joint in joints:   # the rotors turning against their bodies: the shafts swing
        start, _ = loop.state.offsets[f"rotor_rate_{joint}"]
        x[start] += rng.uniform(-3, 3)
    p = loop.parameter_vector(spec.bodies, spec.law_params, spec.options)

    # Energy and momentum written from the model's statement, on CasADi symbols.
    xs = ca.SX.sym("x", loop.state.size)
    v = loop.state.split(xs)
    bodies = {k: spec.bodies[k] for k in ("body_inertia", "mass", "com")}
    zero3 = ca.DM.zeros(3)
    kinetic = model.function("kinetic_energy")(q=v["q"], dq=v["dq"], w=zero3, **bodies)["T"]
    angular = model.function("kinematics")(q=v["q"], dq=v["dq"], ddq=ca.DM.zeros(n), w=zero3,
                                           dw=zero3)
    potential = 0
    plants = model.description.plants()
    outer_rotor = 0
    for k, (joint, plant) in enumerate(zip(joints, plants)):
        w_parent = angular[f"w_{joints[k + 1]}"] if k + 1 < n else zero3
        spin = ca.dot(ca.DM(AXES[model.description.state_joints[k].axis]), w_parent) \
            + v[f"rotor_rate_{joint}"]
        kinetic += 0.5 * plant.motor_inertia * spin ** 2
        potential += 0.5 * plant.shaft_stiffness * (v[f"rotor_angle_{joint}"] - v["q"][k]) ** 2
        if k == n - 1:
            outer_rotor = plant.motor_inertia * spin
    momentum = ca.jacobian(kinetic, v["dq"])[n - 1] + outer_rotor   # about the base's axis
    figures = ca.Function("figures", [xs], [kinetic + potential, momentum])

    still = np.zeros(9)
    start = [float(value) for value in figures(x)]
    for _ in range(5000):
        x = np.array(loop.step(x, still, still, still, 1e-5, p)[0]).ravel()
    end = [float(value) for value in figures(x)]
    assert abs(end[0] - start[0]) < CONSERVED_RTOL * start[0]
    assert abs(end[1] - start[1]) < CONSERVED_RTOL * np.abs(start[1]) + 1e-15


#: A three-joint chain with products of inertia: M is not diagonal at q = 0.
SKEW = """
name = "skew"
stabilize = "attitude"

[[joint]]
name = "pan"
axis = "z"
inertia = [7e-3, 6e-3, 9e-3, 4e-4, -3e-4, 2e-4]
motor_inertia = 3e-4
shaft_stiffness = 400.0

[[joint]]
name = "roll"
axis = "x"
inertia = [3e-3, 2.5e-3, 2e-3, 2e-4, 1e-4, -3e-4]
motor_inertia = 1.5e-4
shaft_stiffness = 150.0

[[joint]]
name = "tilt"
axis = "y"
inertia = [6e-4, 9e-4, 5e-4, 5e-5, -4e-5, 6e-5]
motor_inertia = 5e-5
shaft_stiffness = 60.0
"""
#: Each mode alone against the coupled three: M's off-diagonal entries (~2 % of the
#: diagonal) couple them at second order, ~1e-5 here.
COUPLED_RTOL = 1e-4


def test_with_cross_coupled_bodies_j_load_is_the_inertia_the_body_presents(tmp_path):
    """J_load = 1 / (a^T J M^-1 J^T a): at q = 0 body k turns with its own joint and
    those between it and the base (state order k, k+1, ..., n-1), about their axes in B,
    so J^T a has the entries a_j . a_k of those and 0 for the others."""
    from isp_codegen.gimbal.gimbal_file import AXES

    model = _model(tmp_path, SKEW)
    inverse = np.linalg.inv(model.mass_matrix(np.zeros(model.n)))
    axes = [np.array(AXES[j.axis], float) for j in model.description.state_joints]
    poles = linearize_config("none", default_config(model), model).poles
    for k, plant in enumerate(model.description.plants()):
        torque = np.array([axes[j] @ axes[k] if j >= k else 0.0 for j in range(model.n)])
        load = 1 / (torque @ inverse @ torque)
        expected = math.sqrt(plant.shaft_stiffness * (1 / plant.motor_inertia + 1 / load))
        assert np.min(np.abs(poles - 1j * expected)) < COUPLED_RTOL * expected


def test_analyze_json_lists_the_resonance(tmp_path, capsys):
    model = _model(tmp_path, THREE)
    assert main(["analyze", "--controller", "none", "--gimbal", str(model.spec), "--json"]) == 0
    payload = json.loads(capsys.readouterr().out)["controllers"]["none"]
    poles = np.array([complex(*p) for p in payload["poles"]])
    az = model.description.joints[0]
    expected = math.sqrt(az.plant.shaft_stiffness * (1 / az.plant.motor_inertia
                                                       + 1 / _loads(model)[-1]))
    assert np.min(np.abs(poles - 1j * expected)) < POLE_RTOL * expected
    # ... and names each joint's passive mode (no loop: no crossover to be inside).
    modes = payload["structural_modes"]
    assert set(modes) == set(model.joints)
    assert abs(modes["az"]["passive_hz"] * 2 * math.pi / expected - 1) < 1e-12
    assert modes["az"]["inside_bandwidth"] is False


def test_analyze_says_when_a_shaft_mode_is_inside_the_loops_bandwidth(tmp_path):
    from isp_codegen.analysis.report import analyze

    model = _model(tmp_path, PAN_TILT)
    mode = analyze(["pid"], gimbal=model)["controllers"]["pid"]["structural_modes"]["pan"]
    assert mode["crossover_hz"] > mode["passive_hz"] and mode["inside_bandwidth"]
    paper = analyze(["pid"])["controllers"]["pid"]
    assert "structural_modes" not in paper


def _pan_isolation(model: GimbalModel, s: np.ndarray) -> np.ndarray:
    pan = model.description.joints[0]
    jm, k, c, b = (pan.plant.motor_inertia, pan.plant.shaft_stiffness,
                   pan.plant.shaft_damping, pan.viscous)
    jl = _loads(model)[-1]
    return np.abs(b / (jl * s + b + (c * s + k) * jm * s / (jm * s ** 2 + c * s + k)))


def test_the_isolation_curve_peaks_at_the_two_mass_resonance(tmp_path):
    model = _model(tmp_path, PAN_TILT)
    linear = linearize_config("none", default_config(model), model)
    pan = model.description.joints[0].plant
    resonance = math.sqrt(pan.shaft_stiffness * (1 / pan.motor_inertia
                                                 + 1 / _loads(model)[-1])) / (2 * math.pi)
    frequencies = resonance * np.linspace(0.5, 1.5, 201)
    curve = linear_isolation(linear, frequencies)[:, model.joints.index("pan")]
    expected = _pan_isolation(model, 2j * np.pi * frequencies)
    np.testing.assert_allclose(curve, expected, rtol=ISOLATION_RTOL)
    peak = frequencies[np.argmax(curve)]
    # The peak is the lightly damped pole's: within the grid's step of the resonance.
    assert abs(peak - resonance) <= 0.01 * resonance
    # Three times what the joint would pass there were it rigid (rotor on the body).
    rigid = model.description.joints[0].viscous / np.abs(
        (_loads(model)[-1] + pan.motor_inertia) * 2j * np.pi * peak)
    assert curve.max() > 3 * rigid


def test_a_harness_spring_and_its_hysteresis_set_the_rigid_joints_pole(tmp_path):
    model = _model(tmp_path, PAN_TILT)
    poles = linearize_config("none", default_config(model), model).poles
    tilt = model.description.joints[1]
    stiffness = tilt.plant.cable_stiffness + tilt.plant.cable_hysteresis_stiffness
    expected = 1j * math.sqrt(stiffness / _loads(model)[0])
    assert np.min(np.abs(poles - expected)) < POLE_RTOL * abs(expected)


def _spin(tmp_path, text: str, duration: float):
    law = tmp_path / "spin.py"
    law.write_text(CONSTANT_LAW)
    name = load_law(f"{law}:spin").name
    model = _model(tmp_path, text)
    return model, simulate(name, Still(), duration, default_config(model), gimbal=model,
                           step=1e-4, log_every=5)


class Still:
    """A base at rest, no attitude."""

    name = "still"
    end_time = None

    def rates(self, t):
        n = np.asarray(t, dtype=float).size
        return np.zeros((n, 3)), np.zeros((n, 3))

    def describe(self):
        return {"name": self.name}


def _terminal_speed(model: GimbalModel) -> float:
    pan = model.description.joints[0]
    plant = pan.plant
    return plant.torque_constant * plant.bus_voltage / (
        plant.winding_resistance * pan.viscous + plant.torque_constant * plant.back_emf_constant)


def _mean_over_periods(t, x, period):
    end = t[-1]
    keep = t >= end - period * math.floor((end - t[0]) / period / 4)
    return float(np.mean(x[keep][:-1]))


def test_a_motor_at_speed_gives_at_most_kt_v_minus_ke_w_over_r(tmp_path):
    model, run = _spin(tmp_path, MOTOR, 12.0)
    pan = model.joints.index("pan")
    plant = model.description.joints[0].plant
    speed = run.dq[:, pan]
    bound = plant.torque_constant * (plant.bus_voltage - plant.back_emf_constant * speed) \
        / plant.winding_resistance
    electric = run.extras["tau_electric"][:, pan]
    assert run.tau[0, pan] == 3.0 and np.all(electric < run.tau[:, pan])  # voltage-limited
    np.testing.assert_allclose(electric, bound, rtol=0, atol=1e-12)
    period = 2 * math.pi / plant.cogging_harmonic / _terminal_speed(model)
    mean = _mean_over_periods(run.t, speed, period)
    assert abs(mean / _terminal_speed(model) - 1) < SPEED_RTOL
    # The run health says so: the drive at its bus the whole run, pan only.
    from isp_codegen.results.health import assess

    health = assess(run, gimbal=model)
    assert health["joints"]["pan"]["at_voltage_share"] == 1.0
    assert health["joints"]["tilt"]["at_voltage_share"] is None
    assert [p["where"] for p in health["problems"] if p["kind"] == "motor_voltage"] == [["pan"]]


def test_the_current_loop_saturates_at_the_bus_voltage(tmp_path):
    model, run = _spin(tmp_path, INDUCTIVE, 12.0)
    pan = model.joints.index("pan")
    plant = model.description.joints[0].plant
    w = _terminal_speed(model)
    assert abs(run.dq[-1, pan] / w - 1) < SPEED_RTOL
    # The winding at rest: i = (V - k_e w) / R, the torque the friction takes.
    current = run.states["current_pan"][-1, 0]
    assert abs(current * plant.winding_resistance
               / (plant.bus_voltage - plant.back_emf_constant * w) - 1) < SPEED_RTOL


class Yawing:
    """The base yawing at a constant rate r [rad/s], no attitude."""

    name = "yawing"
    end_time = None

    def __init__(self, rate: float):
        self.rate = rate

    def rates(self, t):
        n = np.asarray(t, dtype=float).size
        w = np.zeros((n, 3))
        w[:, 2] = self.rate
        return w, np.zeros((n, 3))

    def describe(self):
        return {"name": self.name, "rate": self.rate}


def _amplitude_at(t: np.ndarray, x: np.ndarray, frequency: float) -> float:
    arg = 2 * np.pi * frequency * t
    basis = np.column_stack([np.sin(arg), np.cos(arg), np.ones_like(t)])
    coef, *_ = np.linalg.lstsq(basis, x, rcond=None)
    return float(np.hypot(coef[0], coef[1]))


def test_cogging_is_a_torque_at_its_harmonic_of_the_joints_rotation(tmp_path):
    model = _model(tmp_path, MOTOR)
    rate = 0.6
    run = simulate("pid", Yawing(rate), 6.0, default_config(model), gimbal=model,
                   step=1e-4, log_every=10)
    pan = model.joints.index("pan")
    plant = model.description.joints[0].plant
    assert abs(np.mean(run.dq[run.t > 2, pan]) + rate) < 1e-3   # the LOS held: q' = -r
    harmonic = plant.cogging_harmonic * rate / (2 * math.pi)
    keep = run.t >= run.t[-1] - 4 / harmonic * math.floor(harmonic)   # whole periods
    t, tau = run.t[keep], run.tau[keep, pan] - np.mean(run.tau[keep, pan])
    spectrum = np.abs(np.fft.rfft(tau * np.hanning(len(tau))))
    frequencies = np.fft.rfftfreq(len(tau), t[1] - t[0])
    assert abs(frequencies[np.argmax(spectrum)] - harmonic) <= frequencies[1]
    assert abs(_amplitude_at(t, run.extras["tau_cogging"][keep, pan], harmonic)
               / plant.cogging_amplitude - 1) < 1e-6
    assert abs(_amplitude_at(t, tau, harmonic) / plant.cogging_amplitude - 1) < CANCEL_RTOL


SINE_LAW = '''
import casadi

from isp_codegen import law


@law(params={"amplitude": 0.01, "frequency": 1.0})
def sine(x):
    """A sine command on every joint."""
    return x.p.amplitude * casadi.sin(2 * casadi.pi * x.p.frequency * x.t)
'''

NOTCH = MOTOR.replace('name = "pan-tilt-motor"', 'name = "pan-tilt-notch"').replace(
    "winding_resistance = 1.5\ntorque_constant = 0.12\nbus_voltage = 2.0\n",
    "notch_frequency = 40.0\nnotch_width = 0.3\nnotch_depth = 0.1\n")


def _notch_gain(plant, frequency: float) -> float:
    s, w = 2j * np.pi * frequency, 2 * np.pi * plant.notch_frequency
    z, d = plant.notch_width, plant.notch_depth
    return abs((s ** 2 + 2 * d * z * w * s + w ** 2) / (s ** 2 + 2 * z * w * s + w ** 2))


@pytest.mark.parametrize("ratio", [1.0, 0.5, 2.0])
def test_the_notch_passes_a_sine_command_by_its_modulus(tmp_path, ratio):
    from isp_codegen.config import load_config

    law = tmp_path / "sine.py"
    law.write_text(SINE_LAW)
    name = load_law(f"{law}:sine").name
    model = _model(tmp_path, NOTCH)
    plant = model.description.joints[0].plant
    frequency = ratio * plant.notch_frequency
    config_file = tmp_path / "sine.toml"
    config_file.write_text(f"[sine]\nfrequency = [{frequency!r}, {frequency!r}]\n")
    config = load_config(config_file, gimbal=model)
    run = simulate(name, Still(), 0.3, config, gimbal=model, step=1e-4, log_every=1)
    keep = run.t >= 0.3 - 4 / frequency - 1e-12
    pan = model.joints.index("pan")
    out = _amplitude_at(run.t[keep], run.extras["tau_electric"][keep, pan], frequency)
    given = _amplitude_at(run.t[keep], run.tau[keep, pan], frequency)
    assert abs(out / given / _notch_gain(plant, frequency) - 1) < 1e-5
    tilt = model.joints.index("tilt")   # no notch there: the command itself
    np.testing.assert_array_equal(run.extras["tau_electric"][:, tilt], run.tau[:, tilt])


def test_the_notchs_poles_are_among_the_open_loop_poles(tmp_path):
    model = _model(tmp_path, NOTCH)
    plant = model.description.joints[0].plant
    poles = linearize_config("none", default_config(model), model).poles
    w, z = 2 * np.pi * plant.notch_frequency, plant.notch_width
    for expected in (complex(-z * w, w * math.sqrt(1 - z * z)),
                     complex(-z * w, -w * math.sqrt(1 - z * z))):
        assert np.min(np.abs(poles - expected)) < POLE_RTOL * abs(expected)


def _with_zero_keys(text: str) -> str:
    zeros = "".join(f"{key} = 0.0\n" for key in (
        "motor_inertia", "winding_resistance", "cogging_amplitude", "cable_stiffness",
        "cable_hysteresis", "notch_frequency"))
    return text.replace("viscous = 0.01\n", "viscous = 0.01\n" + zeros)


def test_every_new_key_at_its_default_flies_todays_loop(tmp_path, rng):
    from isp_codegen.gimbal.gimbal_file import PRESET_DIR

    text = (PRESET_DIR / "paper.toml").read_text().replace('name = "paper"', 'name = "same"')
    (tmp_path / "a").mkdir()
    (tmp_path / "b").mkdir()
    plain = _model(tmp_path / "a", text)
    zeros = _model(tmp_path / "b", _with_zero_keys(text))
    assert zeros.description.content_hash != plain.description.content_hash
    loops = [ClosedLoop("afsmc", gimbal=m) for m in (plain, zeros)]
    for layout in ("state", "params", "outputs"):
        assert [(b.name, b.size) for b in getattr(loops[0], layout).blocks] == \
            [(b.name, b.size) for b in getattr(loops[1], layout).blocks]
    assert not loops[1].elements.active
    law = plain.law_defaults()["afsmc"]
    x = loops[0].initial_state(np.zeros(3), law) + 0.1 * rng.normal(size=loops[0].state.size)
    motions = [rng.normal(size=9) for _ in range(3)]
    p = loops[0].parameter_vector(plain.body_parameters(), law, LoopOptions())
    steps = [np.array(loop.step(x, *motions, 1e-4, p)[0]).ravel() for loop in loops]
    assert np.array_equal(steps[0], steps[1])
    runs = [simulate("pid", Yawing(0.3), 0.2, default_config(m), gimbal=m) for m in (plain, zeros)]
    assert np.max(np.abs(runs[0].q - runs[1].q)) <= 1e-12
    assert np.max(np.abs(runs[0].tau - runs[1].tau)) <= 1e-12


def test_the_compiled_loop_flies_the_elements_as_casadi_does(tmp_path):
    """Every element on the pan joint (its shaft's mode at 3.1e3 rad/s, stable under the
    PID): the compiled C and CasADi's evaluation of the same step agree."""
    model = _model(tmp_path, INDUCTIVE.replace(
        "back_emf_constant = 0.1\n",
        "back_emf_constant = 0.1\nmotor_inertia = 2e-4\nshaft_stiffness = 2000.0\n"
        "shaft_damping = 0.02\n"
        "cogging_amplitude = 0.002\ncogging_harmonic = 7\n"))
    runs = [simulate("pid", Yawing(0.4), 0.05, default_config(model), gimbal=model,
                     backend=backend) for backend in ("compiled", "casadi")]
    for name in ("q", "dq", "tau"):
        a, b = getattr(runs[0], name), getattr(runs[1], name)
        assert np.max(np.abs(a - b)) <= 1e-10 * max(np.max(np.abs(b)), 1.0), name


@pytest.mark.parametrize("keys,problem", [
    ("motor_inertia = 1e-4\n", "shaft_stiffness: missing or zero"),
    ("shaft_stiffness = 10.0\n", "shaft_stiffness: set without a rotor"),
    ("winding_resistance = 1.0\ntorque_constant = 0.1\n", "bus_voltage: missing or zero"),
    ("winding_resistance = 1.0\ntorque_constant = 0.1\nbus_voltage = 12.0\n"
     "winding_inductance = 1e-3\n", "current_bandwidth: missing or zero"),
    ("cogging_amplitude = 0.01\ncogging_harmonic = 2.5\n", "cogging_harmonic: must be a whole"),
    ("cable_hysteresis = 0.01\n", "cable_hysteresis_stiffness: missing or zero"),
    ("cable_stiffness = -0.1\n", "cable_stiffness: must not be negative"),
    ("motor_inertia = true\n", "motor_inertia: must be a number"),
    ("notch_frequency = 100.0\n", "notch_width: missing or zero"),
    ("notch_frequency = 100.0\nnotch_width = 0.3\nnotch_depth = 1.0\n",
     "notch_depth: must be below 1"),
    ("notch_depth = 0.5\n", "notch_depth: set without a notch filter"),
])
def test_a_bad_plant_key_names_the_joint_and_the_key(keys, problem):
    text = PAN_TILT.replace('cable_stiffness = 0.05\ncable_hysteresis = 0.004\n'
                            'cable_hysteresis_stiffness = 0.7\n', keys)
    with pytest.raises(UserError, match=r"joint\[1\] \(tilt\)\." + problem):
        parse_gimbal(text.encode(), source="g.toml")


def test_a_gimbal_file_written_back_keeps_its_plant():
    gimbal = parse_gimbal(textwrap.dedent(MOTOR).encode())
    again = parse_gimbal(gimbal_toml(gimbal).encode())
    assert again.plants() == gimbal.plants()
    assert again.joints[0].plant.back_emf_constant == again.joints[0].plant.torque_constant


def test_the_plant_keys_do_not_reach_the_derivation():
    rigid = parse_gimbal(PAN_TILT.encode())
    assert "motor_inertia" not in rigid.joints[0].to_dict()
    assert rigid.joints[0].plant.two_mass and rigid.joints[1].plant.cable_hysteresis_on
