"""The embedded controllers' notch on their torque command ([hardware]
controller_notch_frequency, _width, _depth; ``isp_codegen/board/filters.py``, the C of
``derive/embedded.py``), against closed forms.

- The biquad is SciPy's bilinear transform of the analog notch prewarped at the sample
  rate, its response |H(e^(j w T))| the analog's at (2 / T) tan(w T / 2), its gain at
  f_n the depth d, 1 at DC.
- The C that `isp embed --config` writes (double and float, clean under -Wconversion
  and -Wdouble-promotion) runs that biquad on the law's torque, joint by joint; its
  steady response to a sine at f_n is d times the sine; the Python twin gives its
  torques.
- With the notch off the C's torques are those of the same C with the notch's code
  cut out, bit for bit.
- A two-mass roll joint (rotor J_m, shaft k, c) under a PID whose bandwidth sits below
  the mode: the hardware loop rings up at f_r = sqrt(k (1/J_m + 1/J_L)) / (2 pi) and
  diverges; with the controller's notch at f_r it flies, the torque at f_r cut by
  more than :data:`RESONANCE_DROP`.
- A law written in Python runs the same notch in its C and its twin.
- Bad settings are one line, exit 2; a sample rate below 2 f_n does not hold.
"""
from __future__ import annotations

import math
import re
import shutil
import subprocess
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest
from scipy import signal

from isp_codegen import cli
from isp_codegen.board import embedded
from isp_codegen.board.filters import (
    analog_notch,
    frequency_response,
    notch_coefficients,
    notch_filter,
    prewarped_frequency,
)
from isp_codegen.board.hardware import simulate_hardware
from isp_codegen.config import default_config, load_config
from isp_codegen.errors import SimulationDiverged
from isp_codegen.gimbal.gimbal_model import gimbal_model
from isp_codegen.loop import compiled
from isp_codegen.motion import BoatMotion
from isp_codegen.params import PidGains

ROOT = Path(__file__).resolve().parents[1]
REPLAY = Path(__file__).parent / "c" / "replay.c"
STRICT = ["-std=c99", "-Wall", "-Wextra", "-Werror", "-pedantic", "-Wconversion"]
PRECISION_FLAGS = {"double": [], "float": ["-DISP_REAL_FLOAT", "-Wdouble-promotion"]}
SAMPLE_TIME = 1e-4   # [s]
#: Closed forms of the biquad in double: a few roundings of tan and of five coefficients.
RESPONSE_RTOL = 1e-12
#: The C against NumPy's recursion of the same coefficients, relative to the peak torque:
#: double rounding over a few hundred samples of a recursion whose poles have |p| < 1.
DOUBLE_RTOL = 1e-12
#: The float build: float's 6e-8 rounding of the coefficients, amplified by the notch's
#: sensitivity near its zeros (measured 3e-6 of the peak).
FLOAT_RTOL = 1e-4
#: The steady response at f_n: the transient decays as |p|^k (|p| = 0.94 at 200 Hz,
#: 10 kHz, z = 0.5), gone to far below this after the 1500 samples it is given.
STEADY_ATOL = 1e-9
#: How much the controller's notch at f_r cuts the commanded torque's amplitude at f_r
#: over the first 0.3 s (measured: 12.4 N m without it, 2.8e-5 N m with it).
RESONANCE_DROP = 1e3


def _gcc() -> str:
    gcc = shutil.which("gcc")
    if gcc is None:
        pytest.skip("gcc is not available")
    return gcc


# --- The biquad, in closed form ------------------------------------------------------

@pytest.mark.parametrize("f_n, width, depth, fs", [(200.0, 0.5, 0.1, 10000.0),
                                                   (1500.0, 0.2, 0.0, 5000.0),
                                                   (40.0, 1.3, 0.6, 1000.0)])
def test_the_biquad_is_the_prewarped_bilinear_transform_of_the_analog_notch(f_n, width, depth,
                                                                            fs):
    """Coefficients: scipy.signal.bilinear of N(s) centred at the prewarped
    (fs / pi) tan(pi f_n / fs). Response at DC, between, at f_n, above and near Nyquist:
    |N(j (2 fs) tan(pi f / fs))| with that centre; at f_n exactly d; 1 at DC."""
    b, a = notch_coefficients(f_n, width, depth, fs)
    num, den = analog_notch(prewarped_frequency(f_n, fs), width, depth)
    b_ref, a_ref = signal.bilinear(num, den, fs)
    np.testing.assert_allclose(b, b_ref / a_ref[0], rtol=0, atol=RESPONSE_RTOL)
    np.testing.assert_allclose(a, a_ref / a_ref[0], rtol=0, atol=RESPONSE_RTOL)
    freqs = np.array([0.0, 0.3 * f_n, 0.9 * f_n, f_n, 1.1 * f_n, 1.7 * f_n, 0.45 * fs])
    digital = np.abs(frequency_response(b, a, freqs, fs))
    s = 1j * 2 * fs * np.tan(np.pi * freqs / fs)
    analog = np.abs(np.polyval(num, s) / np.polyval(den, s))
    np.testing.assert_allclose(digital, analog, rtol=RESPONSE_RTOL, atol=RESPONSE_RTOL)
    assert abs(digital[3] - depth) < RESPONSE_RTOL and abs(digital[0] - 1.0) < RESPONSE_RTOL
    assert np.all(np.abs(np.roots(a)) < 1)          # stable


@pytest.mark.parametrize("bad", [dict(frequency=5000.0), dict(frequency=0.0), dict(width=0.0),
                                 dict(depth=1.0), dict(depth=-0.1)])
def test_the_coefficients_refuse_what_no_notch_is(bad):
    values = dict(frequency=200.0, width=0.5, depth=0.1) | bad
    with pytest.raises(ValueError):
        notch_coefficients(values["frequency"], values["width"], values["depth"], 10000.0)


# --- The C --------------------------------------------------------------------------

def _config(notch: dict, gains: PidGains | None = None, step: float = SAMPLE_TIME):
    config = default_config()
    config = replace(config, hardware=replace(config.hardware, **notch),
                     simulation=replace(config.simulation, step=step))
    return replace(config, pid=gains) if gains is not None else config


def _replay(controller: str, folder: Path, inputs: np.ndarray, precision: str = "double",
            source: Path | None = None) -> np.ndarray:
    """tau (m, 3) [N m] of tests/c/replay.c on rows [q (3), dq (3), w (3)]."""
    gcc = _gcc()
    exe = folder / f"replay_{controller}_{precision}_{(source or folder).stem}"
    proc = subprocess.run(
        [gcc, *STRICT, *PRECISION_FLAGS[precision], "-O2", f"-DISP_CTRL={controller}",
         f'-DISP_HEADER="isp_{controller}.h"', f"-DISP_N_JOINTS=ISP_{controller.upper()}_N_JOINTS",
         "-I", str(folder), str(REPLAY), str(source or folder / f"isp_{controller}.c"),
         "-o", str(exe), "-lm"], capture_output=True, text=True)
    assert proc.returncode == 0 and proc.stderr == "", proc.stderr
    text = f"{SAMPLE_TIME!r} {len(inputs)}\n" + "\n".join(
        " ".join(repr(float(v)) for v in row) for row in inputs) + "\n"
    run = subprocess.run([str(exe)], input=text, capture_output=True, text=True, check=True)
    return np.loadtxt(run.stdout.splitlines(), ndmin=2)[:, :3]


def _rate_inputs(dq: np.ndarray) -> np.ndarray:
    """A still base, the joints at 0 (e = 0), the joint rates ``dq`` (m, 3)."""
    inputs = np.zeros((len(dq), 9))
    inputs[:, 3:6] = dq
    return inputs


#: A PID that is kd alone: tau = -kd dq on a still base at e = 0, linear in dq.
KD = np.array([1.0, 2.0, 3.0])
KD_ONLY = PidGains(kp=np.zeros(3), ki=np.zeros(3), kd=KD)
#: One notch per joint, each its own (the list form of the keys).
NOTCH = {"controller_notch_frequency": [200.0, 350.0, 1200.0],
         "controller_notch_width": [0.5, 0.3, 0.8], "controller_notch_depth": [0.1, 0.0, 0.5]}


@pytest.mark.parametrize("precision", ["double", "float"])
def test_the_c_runs_the_biquad_on_the_laws_torque(tmp_path, precision):
    """PID with kd alone, seeded rates: the C's torque is the biquad (NumPy's recursion
    of :func:`notch_coefficients`, started in steady state) of -kd dq, each joint its
    own notch, in double to 1e-12 of the peak and in float to FLOAT_RTOL; and not -kd dq."""
    embedded.copy_sources("pid", tmp_path, config=_config(NOTCH, KD_ONLY))
    rng = np.random.default_rng(23)
    samples = 600
    t = SAMPLE_TIME * np.arange(samples)
    dq = np.sin(2 * np.pi * np.outer(t, [200.0, 350.0, 90.0])) + 0.3 * rng.standard_normal((samples, 3))
    tau = _replay("pid", tmp_path, _rate_inputs(dq), precision)
    law = -dq * KD
    expected = np.column_stack([
        notch_filter(law[:, i], *notch_coefficients(NOTCH["controller_notch_frequency"][i],
                                                    NOTCH["controller_notch_width"][i],
                                                    NOTCH["controller_notch_depth"][i],
                                                    1 / SAMPLE_TIME)) for i in range(3)])
    scale = float(np.abs(expected).max())
    rtol = DOUBLE_RTOL if precision == "double" else FLOAT_RTOL
    np.testing.assert_allclose(tau, expected, rtol=0, atol=rtol * scale)
    assert np.abs(tau - law).max() > 0.1 * scale


def test_the_cs_steady_response_at_the_notch_is_its_depth(tmp_path):
    """A sine of rate at f_n = 200 Hz on every joint, notch at 200 Hz of depth 0.1: after
    the transient the torque is -kd d sin(w t + phi), its amplitude (least squares on
    sin and cos) 0.1 kd; the DC gain is 1 (a constant rate passes as it is)."""
    f_n, depth = 200.0, 0.1
    embedded.copy_sources("pid", tmp_path, config=_config(
        {"controller_notch_frequency": f_n, "controller_notch_depth": depth}, KD_ONLY))
    samples = 2000
    t = SAMPLE_TIME * np.arange(samples)
    dq = np.column_stack([np.sin(2 * np.pi * f_n * t)] * 3)
    tau = _replay("pid", tmp_path, _rate_inputs(dq))[1500:]
    basis = np.column_stack([np.sin(2 * np.pi * f_n * t[1500:]), np.cos(2 * np.pi * f_n * t[1500:])])
    fit, *_ = np.linalg.lstsq(basis, tau, rcond=None)
    np.testing.assert_allclose(np.hypot(fit[0], fit[1]), depth * KD, rtol=0, atol=STEADY_ATOL)
    constant = _replay("pid", tmp_path, _rate_inputs(np.full((50, 3), 0.7)))
    np.testing.assert_allclose(constant, np.tile(-0.7 * KD, (50, 1)), rtol=1e-13, atol=0)


@pytest.mark.parametrize("controller", ["afsmc", "smc"])
def test_the_twin_flies_the_cs_notch(tmp_path, controller):
    """`isp embed --config` with the notch on every joint: the C, fed seeded measurements
    (joints and base turning, noisy rates), gives the Python twin's torques with the
    same notch to 1e-12 of their peak, and not the twin's without it."""
    rng = np.random.default_rng(5)
    samples = 400
    t = SAMPLE_TIME * np.arange(samples)
    f = np.array([3.0, 4.0, 5.0])
    q = 0.01 * np.sin(2 * np.pi * np.outer(t, f))
    dq = 0.02 * np.pi * f * np.cos(2 * np.pi * np.outer(t, f)) + 0.05 * rng.standard_normal((samples, 3))
    w = 0.2 * np.sin(2 * np.pi * np.outer(t, [0.5, 0.7, 0.3]))
    inputs = np.hstack([q, dq, w])
    embedded.copy_sources(controller, tmp_path, config=_config(NOTCH))
    tau = _replay(controller, tmp_path, inputs)
    params = getattr(default_config(), controller)
    notch = tuple(NOTCH[key] for key in embedded.NOTCH_KEYS)
    twins = [embedded.DiscreteController(controller, params, SAMPLE_TIME, notch=n)
             for n in (notch, None)]
    with_notch, without = (np.array([twin.step(r[:3], r[3:6], r[6:]) for r in inputs])
                           for twin in twins)
    scale = float(np.abs(with_notch).max())
    np.testing.assert_allclose(tau, with_notch, rtol=0, atol=DOUBLE_RTOL * scale)
    assert np.abs(tau - without).max() > 1e-3 * scale


def _without_the_notch(text: str) -> str:
    """The C with the notch's loop in step() cut out (what the C was before it)."""
    cut, count = re.subn(r"  for \(i = 0; i < \d; \+\+i\) \{\n    if \(p->notch_frequency\[i\] > 0\) "
                         r"\{\n      const isp_real x = tau\[i\];.*?\n    \}\n  \}\n", "", text,
                         flags=re.S)
    assert count == 1
    return cut


@pytest.mark.parametrize("controller", ["pid", "afsmc", "smc"])
@pytest.mark.parametrize("precision", ["double", "float"])
def test_with_the_notch_off_the_c_is_the_c_without_it_bit_for_bit(tmp_path, controller,
                                                                  precision):
    """The paper preset's C as generated (the notch off by default) and the same C with
    the notch's code cut out, on the same seeded measurements: the same torques, 0.0
    difference."""
    folder = embedded.embedded_folder("paper")
    for name in (f"isp_{controller}.h", f"isp_{controller}.c"):
        shutil.copy(folder / name, tmp_path / name)
    cut = tmp_path / "cut" / f"isp_{controller}.c"
    cut.parent.mkdir()
    cut.write_text(_without_the_notch((tmp_path / f"isp_{controller}.c").read_text()))
    rng = np.random.default_rng(3)
    inputs = np.hstack([0.01 * rng.standard_normal((300, 3)), 0.1 * rng.standard_normal((300, 3)),
                        0.2 * rng.standard_normal((300, 3))])
    as_generated = _replay(controller, tmp_path, inputs, precision)
    before = _replay(controller, tmp_path, inputs, precision, source=cut)
    assert np.abs(as_generated).max() > 0
    np.testing.assert_array_equal(as_generated, before)


# --- The hardware loop on a two-mass joint ------------------------------------------

#: The paper's roll joint driving the camera through a shaft: rotor J_m, k, c.
MOTOR_INERTIA, SHAFT_STIFFNESS, SHAFT_DAMPING = 5e-5, 70.0, 1e-4
#: Roll's body inertia about its axis, I_Rx of the paper's Table 2: the innermost body,
#: principal, so at q = 0 it is what the shaft drives (M diagonal there).
ROLL_INERTIA = 4e-4


@pytest.fixture(scope="module")
def flex(tmp_path_factory):
    """The paper preset with the roll shaft, and a PID whose roll kd (0.05 N m s/rad, a
    23 Hz crossover) keeps the rigid loop below the mode but not the shaft's."""
    text = (ROOT / "isp_codegen" / "gimbals" / "paper.toml").read_text()
    text = text.replace('name = "paper"', 'name = "paper-roll-shaft"', 1)
    text += (f"motor_inertia = {MOTOR_INERTIA!r}\nshaft_stiffness = {SHAFT_STIFFNESS!r}\n"
             f"shaft_damping = {SHAFT_DAMPING!r}\n")   # the last [[joint]] is roll
    path = tmp_path_factory.mktemp("flex") / "paper-roll-shaft.toml"
    path.write_text(text)
    model = gimbal_model(path)
    config = load_config(ROOT / "examples" / "configs" / "soft-roll-pid.toml", gimbal=model)
    return model, config


def _amplitude(x: np.ndarray, f: float, dt: float) -> float:
    """The Hann-windowed amplitude of x at f [Hz] (a sine of amplitude A reads A)."""
    window = np.hanning(len(x))
    phase = np.exp(-2j * np.pi * f * dt * np.arange(len(x)))
    return float(2 * abs(np.sum(window * x * phase)) / window.sum())


@pytest.mark.skipif(compiled.compiler() is None, reason="no C compiler")
def test_the_controllers_notch_at_the_shaft_mode_holds_the_loop(flex):
    """Without the notch the roll command rings at f_r = sqrt(k (1/J_m + 1/J_L)) / (2 pi)
    (199.7 Hz: the spectrum's peak above 50 Hz within two bins of it) and the loop
    diverges within 1 s; with the controller's notch at f_r (z = 0.5, d = 0.1) it flies
    1 s, the command's amplitude at f_r over the first 0.3 s cut by RESONANCE_DROP."""
    model, config = flex
    f_r = math.sqrt(SHAFT_STIFFNESS * (1 / MOTOR_INERTIA + 1 / ROLL_INERTIA)) / (2 * math.pi)
    hw = replace(config.hardware, sample_rate=10000.0)
    notched = replace(hw, controller_notch_frequency=f_r)
    runs = {name: simulate_hardware("pid", BoatMotion(), 0.3, config, step=SAMPLE_TIME,
                                    log_every=1, hardware=h, gimbal=model)
            for name, h in (("off", hw), ("on", notched))}
    roll = {name: run.extras["tau_command"][:, 0] for name, run in runs.items()}
    spectrum = np.abs(np.fft.rfft(roll["off"] * np.hanning(len(roll["off"]))))
    freqs = np.fft.rfftfreq(len(roll["off"]), SAMPLE_TIME)
    above = freqs > 50.0
    peak = freqs[above][np.argmax(spectrum[above])]
    assert abs(peak - f_r) <= 2 * freqs[1], (peak, f_r)
    drop = _amplitude(roll["off"], f_r, SAMPLE_TIME) / _amplitude(roll["on"], f_r, SAMPLE_TIME)
    assert drop > RESONANCE_DROP, drop
    with pytest.raises(SimulationDiverged):
        simulate_hardware("pid", BoatMotion(), 1.0, config, step=SAMPLE_TIME, log_every=10,
                          hardware=hw, gimbal=model)
    held = simulate_hardware("pid", BoatMotion(), 1.0, config, step=SAMPLE_TIME, log_every=10,
                             hardware=notched, gimbal=model)
    assert np.all(np.isfinite(held.q)) and np.abs(held.e).max() < 0.01


# --- Bad settings ---------------------------------------------------------------------

@pytest.mark.parametrize("lines, words", [
    ("controller_notch_depth = 1.0", "hardware.controller_notch_depth must be in [0, 1)"),
    ("controller_notch_width = 0.0", "hardware.controller_notch_width must be positive"),
    ("controller_notch_frequency = -5.0", "hardware.controller_notch_frequency must not be"),
    ("controller_notch_frequency = [100.0, 200.0]",
     "hardware.controller_notch_frequency must be a number or a list of 3"),
    ("controller_notch_frequency = [[100.0]]", "hardware.controller_notch_frequency must be"),
    ("sample_rate = 1000.0\ncontroller_notch_frequency = 600.0",
     "below the Nyquist frequency of the controller's 1000 Hz sample rate (500 Hz)"),
])
def test_bad_notch_settings_are_one_line(tmp_path, capsys, lines, words):
    config = tmp_path / "bad.toml"
    config.write_text(f"[hardware]\n{lines}\n")
    status = cli.main(["embed", "--controller", "pid", "--config", str(config), "--out",
                       str(tmp_path / "out")])
    assert status == 2
    err = capsys.readouterr().err
    assert err.startswith("isp: error: ") and err.count("\n") == 1 and words in err, err
    assert not (tmp_path / "out").exists()


def test_a_number_is_every_joints_and_a_list_is_per_joint(tmp_path):
    """The keys read as a number for every joint or a list of one per joint, on a gimbal
    of two joints too."""
    path = tmp_path / "c.toml"
    path.write_text("[hardware]\ncontroller_notch_frequency = [150.0, 0.0]\n"
                    "controller_notch_depth = 0.2\n")
    model = gimbal_model("pan-tilt")
    hw = load_config(path, gimbal=model).hardware
    frequency, width, depth = embedded.notch_settings(hw, model.n, SAMPLE_TIME)
    np.testing.assert_array_equal(frequency, [150.0, 0.0])
    np.testing.assert_array_equal(width, [0.5, 0.5])
    np.testing.assert_array_equal(depth, [0.2, 0.2])


def test_a_sample_rate_below_twice_the_notch_does_not_hold():
    """`isp sample-rate`'s probe at 100 Hz with the notch at 60 Hz (above its 50 Hz
    Nyquist frequency): not flown, does not hold, says why."""
    from isp_codegen.board.sample_rate import BASE_STEP, _probe

    config = default_config()
    hw = replace(config.hardware, controller_notch_frequency=60.0)
    probe = _probe("pid", round(0.01 / BASE_STEP), hw, BoatMotion(), 0.1, config, None)
    assert probe.rate_hz == pytest.approx(100.0, rel=1e-12)
    assert not probe.holds and probe.pointing_max is None and probe.note == "notch above Nyquist"


# --- A law written in Python ------------------------------------------------------------

RATE_DAMPER = '''
from isp_codegen import law


@law(params={"kd": 1.0})
def rate_damper(x):
    """tau = -kd (dq - dq_ref)"""
    return -x.p.kd * (x.dq - x.dq_ref)
'''


def test_a_written_laws_c_runs_the_same_notch(tmp_path):
    """A law tau = -kd (dq - dq_ref), embedded for the paper preset with `isp embed
    --config` and the notch of :data:`NOTCH`: on a still base (dq_ref = 0) its C's torque
    is the biquad of -kd dq, joint by joint, and the law's twin's with the same notch
    (both to 1e-12 of the peak), in a build clean under -Wconversion."""
    from isp_codegen.board.law_c import LawTwin
    from isp_codegen.laws import load_law

    law_file = tmp_path / "damper.py"
    law_file.write_text(RATE_DAMPER)
    name = load_law(f"{law_file}:rate_damper").name
    config_file = tmp_path / "c.toml"
    config_file.write_text(f"[simulation]\nstep = {SAMPLE_TIME!r}\n[{name}]\nkd = [1.0, 2.0, 3.0]\n"
                           "[hardware]\n" + "".join(f"{k} = {v!r}\n" for k, v in NOTCH.items()))
    out = tmp_path / "c"
    assert cli.main(["embed", "--controller", f"{law_file}:rate_damper", "--config",
                     str(config_file), "--out", str(out)]) == 0
    exe = out / "replay"
    proc = subprocess.run([_gcc(), *STRICT, "-O2", f"-I{out}", f'-DLAW_HEADER="isp_{name}.h"',
                           f"-DLAW=isp_{name}", "-DN=3", str(Path(__file__).parent / "c" / "replay_law.c"),
                           str(out / f"isp_{name}.c"), "-lm", "-o", str(exe)],
                          capture_output=True, text=True)
    assert proc.returncode == 0 and proc.stderr == "", proc.stderr
    rng = np.random.default_rng(29)
    dq = rng.standard_normal((300, 3))
    inputs = np.hstack([np.zeros((300, 3)), dq, np.zeros((300, 9))])
    text = "\n".join(" ".join(repr(float(v)) for v in row) for row in inputs) + "\n"
    lines = subprocess.run([str(exe)], input=text, capture_output=True, text=True,
                           check=True).stdout.splitlines()
    tau = np.array([[float(v) for v in line.split()] for line in lines])[:, :3]
    law = -dq * KD
    expected = np.column_stack([notch_filter(law[:, i], *notch_coefficients(
        *(NOTCH[key][i] for key in embedded.NOTCH_KEYS), 1 / SAMPLE_TIME)) for i in range(3)])
    scale = float(np.abs(expected).max())
    np.testing.assert_allclose(tau, expected, rtol=0, atol=DOUBLE_RTOL * scale)
    model = gimbal_model("paper")
    config = load_config(config_file, gimbal=model)
    twin = LawTwin(name, model, config.params_of(name), SAMPLE_TIME,
                   notch=tuple(NOTCH[key] for key in embedded.NOTCH_KEYS))
    replayed = np.array([twin.step(*np.split(row, [3, 6, 9, 12])) for row in inputs])
    np.testing.assert_allclose(replayed, expected, rtol=0, atol=DOUBLE_RTOL * scale)


#: The hardware loop's C against the twin on the logged measurements: rounding (as
#: tests/test_sensors_filters.py's bound).
HARDWARE_TWIN_RTOL = 1e-10


@pytest.mark.skipif(compiled.compiler() is None, reason="no C compiler")
def test_the_hardware_loop_flies_the_notch_of_the_config():
    """[hardware] with the notch of :data:`NOTCH`, ideal sensors at the step rate, from
    rest on the boat: each sample's commanded torque is the twin's with that notch on the
    run's own q, dq, w, and not the twin's without it."""
    config = default_config()
    config = replace(config, simulation=replace(config.simulation, start="rest"),
                     hardware=replace(config.hardware, **NOTCH))
    run = simulate_hardware("pid", BoatMotion(), 0.1, config, step=SAMPLE_TIME, log_every=1)
    notch = tuple(NOTCH[key] for key in embedded.NOTCH_KEYS)
    tau = run.extras["tau_command"]
    for given, close in ((notch, True), (None, False)):
        twin = embedded.DiscreteController("pid", config.pid, SAMPLE_TIME, notch=given)
        expected = np.array([twin.step(run.q[k], run.dq[k], run.w[k]) for k in range(len(run.t))])
        scale = float(np.abs(expected).max())
        miss = float(np.abs(tau - expected).max())
        assert (miss <= HARDWARE_TWIN_RTOL * scale) == close, (miss, scale)
