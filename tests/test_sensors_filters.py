"""The embedded controllers' own filters: PID's derivative filter and the sliding laws'
filter on s (derive/embedded.py), in the C that `isp embed` writes and in the hardware loop.

- The C's step response of each filter is the backward-Euler recursion's closed form,
  y_k = 1 - (1 - y_0)(1 - a)^k with a = w_c T_s / (1 + w_c T_s), read off the torque of
  a law that is linear in it (PID with kd alone; smc with its adaptation off, whose
  switching term is constant while s > 0).
- The C written by `isp embed --config` with the filters set replays recorded inputs
  to the torques of the Python twin with the same filters.
- The hardware loop passes [hardware] derivative_filter and sliding_filter to the C:
  its commanded torques are the twin's on the measurements the run logs.
"""
from __future__ import annotations

import math
import shutil
import subprocess
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from isp_codegen.board import embedded
from isp_codegen.board.hardware import simulate_hardware
from isp_codegen.config import HardwareSettings, default_config
from isp_codegen.motion import BoatMotion
from isp_codegen.params import PidGains

REPLAY = Path(__file__).parent / "c" / "replay.c"
STRICT = ["-std=c99", "-Wall", "-Wextra", "-Werror", "-pedantic"]
SAMPLE_TIME = 1e-4   # [s]
#: The C's recursion against its closed form in double: rounding of (1 - a)^k over
#: ~100 samples, relative to the torque.
STEP_RESPONSE_RTOL = 1e-12
#: The C against the twin on the same inputs: as tests/test_embedded.py's double bound.
TWIN_TORQUE_RTOL = 1e-12


def _gcc() -> str:
    gcc = shutil.which("gcc")
    if gcc is None:
        pytest.skip("gcc is not available")
    return gcc


def _embed(controller: str, folder: Path, hardware: dict, gains=None) -> Path:
    """`isp embed`'s files for the paper preset with a config whose [hardware] sets the
    filters (and [<controller>] ``gains`` when given), into ``folder``."""
    config = default_config()
    config = replace(config, hardware=replace(config.hardware, **hardware),
                     simulation=replace(config.simulation, step=SAMPLE_TIME))
    if gains is not None:
        config = replace(config, **{controller: gains})
    embedded.copy_sources(controller, folder, config=config)
    return folder


def _replay(controller: str, include: Path, inputs: np.ndarray) -> np.ndarray:
    """tau (m, 3) [N m] of tests/c/replay.c on rows [q (3), dq (3), w (3)]."""
    gcc = _gcc()
    exe = include / f"replay_{controller}"
    proc = subprocess.run(
        [gcc, *STRICT, "-O2", f"-DISP_CTRL={controller}", f'-DISP_HEADER="isp_{controller}.h"',
         f"-DISP_N_JOINTS=ISP_{controller.upper()}_N_JOINTS", "-I", str(include), str(REPLAY),
         str(include / f"isp_{controller}.c"), "-o", str(exe), "-lm"],
        capture_output=True, text=True)
    assert proc.returncode == 0 and proc.stderr == "", proc.stderr
    text = f"{SAMPLE_TIME!r} {len(inputs)}\n" + "\n".join(
        " ".join(repr(float(v)) for v in row) for row in inputs) + "\n"
    run = subprocess.run([str(exe)], input=text, capture_output=True, text=True, check=True)
    return np.loadtxt(run.stdout.splitlines(), ndmin=2)[:, :3]


def _step_inputs(first_rate: float, rate: float, samples: int) -> np.ndarray:
    """A still base, the joints at 0 (so e = 0: the reference is the first angles) and
    every joint rate ``first_rate`` at the first sample, ``rate`` after."""
    inputs = np.zeros((samples, 9))
    inputs[:, 3:6] = rate
    inputs[0, 3:6] = first_rate
    return inputs


@pytest.mark.parametrize("corner", [50.0, 400.0])
def test_pids_derivative_filter_is_the_backward_euler_low_pass(tmp_path, corner):
    """PID with kp = ki = 0, kd = [1, 2, 3]: tau = -kd y with y the filtered de. The rate
    steps from 0.5 to 1 rad/s after the first sample: y_k = 1 - 0.5 (1 - a)^k,
    a = w_c T_s / (1 + w_c T_s), w_c = 2 pi f. Catches the corner in rad/s for Hz, the
    forward-Euler form (a = w_c T_s), the filter started at 0."""
    kd = np.array([1.0, 2.0, 3.0])
    gains = PidGains(kp=np.zeros(3), ki=np.zeros(3), kd=kd)
    folder = _embed("pid", tmp_path, {"derivative_filter": corner}, gains)
    samples = 120
    tau = _replay("pid", folder, _step_inputs(0.5, 1.0, samples))
    wt = 2 * math.pi * corner * SAMPLE_TIME
    y = 1.0 - 0.5 * (1.0 - wt / (1.0 + wt)) ** np.arange(samples)
    np.testing.assert_allclose(tau, -np.outer(y, kd), rtol=STEP_RESPONSE_RTOL, atol=0)


def test_the_sliding_filter_is_the_backward_euler_low_pass_of_s(tmp_path):
    """smc with its adaptation off (gamma = eta = 0, f = f0 = I, sigma = 0) on e = 0:
    s = de, and while s > 0, tau = -(a y + Phi_PB) with y the filtered s. The rate steps
    from 0.5 to 1 rad/s after the first sample: y_k = 1 - 0.5 (1 - a_f)^k. Catches the
    filter on de where it should be on s (the same here: see the next test), the law
    handed the raw s."""
    corner = 120.0
    folder = _embed("smc", tmp_path, {"sliding_filter": corner})
    params = default_config().smc
    samples = 120
    tau = _replay("smc", folder, _step_inputs(0.5, 1.0, samples))
    wt = 2 * math.pi * corner * SAMPLE_TIME
    y = 1.0 - 0.5 * (1.0 - wt / (1.0 + wt)) ** np.arange(samples)
    phi_pb = np.asarray(params.outputs, float)[:, -1]
    expected = -(np.outer(y, np.asarray(params.a, float)) + phi_pb)
    np.testing.assert_allclose(tau, expected, rtol=STEP_RESPONSE_RTOL, atol=0)


@pytest.mark.parametrize("controller", ["pid", "afsmc"])
def test_the_embedded_c_with_its_filter_replays_to_the_twins_torques(tmp_path, controller):
    """`isp embed --config` with derivative_filter = 300 Hz and sliding_filter = 200 Hz:
    its C, fed seeded measurements (the joints and the base turning, rate noise that the
    filter smooths), gives the Python twin's torques with the same filter to 1e-12 of
    their peak; and not the unfiltered twin's. For afsmc the filtered s enters the fuzzy
    sets and the adaptation: its de = y - c e must give the law s = y."""
    rng = np.random.default_rng(11)
    samples = 400
    t = SAMPLE_TIME * np.arange(samples)
    q = 0.01 * np.sin(2 * np.pi * np.outer(t, [3.0, 4.0, 5.0]))
    dq = 0.01 * 2 * np.pi * np.array([3.0, 4.0, 5.0]) * np.cos(2 * np.pi * np.outer(t, [3.0, 4.0, 5.0]))
    dq += 0.05 * rng.standard_normal(dq.shape)
    w = 0.2 * np.sin(2 * np.pi * np.outer(t, [0.5, 0.7, 0.3]))
    inputs = np.hstack([q, dq, w])
    hz = 300.0 if controller == "pid" else 200.0
    folder = _embed(controller, tmp_path, {"derivative_filter": 300.0, "sliding_filter": 200.0})
    tau = _replay(controller, folder, inputs)
    params = getattr(default_config(), controller)
    twins = {f: embedded.DiscreteController(controller, params, SAMPLE_TIME, filter_hz=f)
             for f in (hz, 0.0)}
    expected = {f: np.array([twin.step(row[:3], row[3:6], row[6:]) for row in inputs])
                for f, twin in twins.items()}
    scale = float(np.abs(expected[hz]).max())
    np.testing.assert_allclose(tau, expected[hz], rtol=0, atol=TWIN_TORQUE_RTOL * scale)
    assert np.abs(tau - expected[0.0]).max() > 1e-3 * scale


#: The hardware loop's C against the twin on the logged measurements: rounding.
HARDWARE_TWIN_RTOL = 1e-10


@pytest.mark.parametrize("controller", ["pid", "afsmc"])
def test_the_hardware_loop_flies_the_controllers_filter(controller):
    """[hardware] derivative_filter = 300 Hz, sliding_filter = 200 Hz, ideal sensors at
    the step rate, from rest on the boat: each sample's commanded torque is the twin's
    (with that filter) on the run's own q, dq, w; the filter's state is logged."""
    hw = HardwareSettings(derivative_filter=300.0, sliding_filter=200.0)
    config = default_config()
    config = replace(config, simulation=replace(config.simulation, start="rest"))
    run = simulate_hardware(controller, BoatMotion(), 0.1, config, step=SAMPLE_TIME,
                            log_every=1, hardware=hw)
    twin = embedded.DiscreteController(controller, getattr(config, controller), SAMPLE_TIME,
                                       filter_hz=300.0 if controller == "pid" else 200.0)
    expected = np.array([twin.step(run.q[k], run.dq[k], run.w[k]) for k in range(len(run.t))])
    tau = run.extras["tau_command"]
    scale = float(np.abs(expected).max())
    np.testing.assert_allclose(tau, expected, rtol=0, atol=HARDWARE_TWIN_RTOL * scale)
    state = "de_filtered" if controller == "pid" else "s_filtered"
    assert state in run.states and np.abs(run.states[state]).max() > 0
