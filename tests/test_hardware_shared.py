"""The hardware loop and the closed loop share their torque statistics and their sampling.

Both drivers' translation units carry one C file for the per-interval torque statistics
(isp_codegen/loop/c/interval_stats.c), and both turn a sample rate into steps per sample with
``run_spec.sample_steps``: a fix to either reaches both loops.
"""
from __future__ import annotations

import numpy as np
import pytest

from isp_codegen import cli
from isp_codegen.board import hardware
from isp_codegen.board.hardware import simulate_hardware
from isp_codegen.config import HardwareSettings
from isp_codegen.loop import compiled
from isp_codegen.loop.closed_loop import ClosedLoop
from isp_codegen.loop.run_spec import RunSpec, SettingError, sample_steps
from isp_codegen.loop.simulate import TORQUE_STAT_NAMES, simulate
from isp_codegen.motion import BoatMotion

pytestmark = pytest.mark.skipif(compiled.compiler() is None, reason="no C compiler")

#: 500 steps of 1e-4 s: enough intervals, a short run.
DURATION = 0.05  # [s]
#: Steps per log interval: not a divisor of the run, so the last interval is a short one.
LOG_EVERY = 7
#: The statistics integrate each step's RK4-weighted torque, (t + 2t + 2t + t) / 6 of
#: the torque t held over the step, which is t to an ulp or two; the logs give t. Measured
#: 4e-16 of the largest |torque| (of its square for the mean square); a missed jump
#: between intervals in the total variation is 5e-2 of it.
STATS_RTOL_OF_PEAK = 1e-13


def _closed_loop(log_every: int):
    # Sampled at 1/step: the torque is held over each step, and logged.
    return simulate("pid", BoatMotion(), DURATION, controller_rate=1e4, log_every=log_every)


def _hardware(log_every: int):
    # All off: sampled every step, no motor lag, so the logged torque is held over the step.
    return simulate_hardware("pid", BoatMotion(), DURATION, log_every=log_every)


def _interval_stats(tau: np.ndarray, every: int) -> dict[str, np.ndarray]:
    """Per-interval mean, mean square, peak |tau| and total variation, in NumPy, of the
    per-step torques ``tau`` (n_steps, 3): the definition both drivers must keep."""
    starts = np.arange(0, len(tau), every)
    counts = np.diff(np.append(starts, len(tau)))[:, None]
    # The first step of the run has no jump before it; every later one has, also the
    # first of an interval (from the last step of the interval before).
    jump = np.vstack([np.zeros((1, tau.shape[1])), np.abs(np.diff(tau, axis=0))])
    return {"tau_step_mean": np.add.reduceat(tau, starts) / counts,
            "tau_step_ms": np.add.reduceat(tau * tau, starts) / counts,
            "tau_step_peak": np.maximum.reduceat(np.abs(tau), starts),
            "tau_step_tv": np.add.reduceat(jump, starts)}


@pytest.mark.parametrize("run", [_closed_loop, _hardware], ids=["closed_loop", "hardware"])
def test_both_drivers_keep_the_interval_statistics_numpy_computes(run):
    n_steps = int(round(DURATION / 1e-4))
    tau = run(1).tau[:n_steps]                   # the torque of every step
    expected = _interval_stats(tau, LOG_EVERY)
    logged = run(LOG_EVERY)
    rows = len(expected["tau_step_mean"])
    assert len(logged.t) >= rows == -(-n_steps // LOG_EVERY)
    peak = np.max(np.abs(tau))
    assert np.all(expected["tau_step_tv"] > 0) and peak > 0   # the torque moves every interval
    for name in TORQUE_STAT_NAMES:
        scale = peak ** 2 if name == "tau_step_ms" else peak
        np.testing.assert_allclose(logged.extras[name][:rows], expected[name], rtol=0,
                                   atol=STATS_RTOL_OF_PEAK * scale, err_msg=name)


def test_both_translation_units_carry_the_one_statistics_file():
    stats = compiled.STATS_SOURCE.read_text()
    assert "stats_add" in stats
    closed = compiled.c_source(ClosedLoop("pid", "full", sampled=True))
    embedded = hardware.c_source("pid", "full")
    for source in (closed, embedded):
        assert source.count(stats) == 1
        assert source.count("stats_add(interval_stats*") == 1   # no second copy of its own


@pytest.mark.parametrize("rate, every", [(1e4, 1), (5e3, 2), (2500.0, 4), (1e3, 10)])
def test_both_loops_sample_as_often(rate, every):
    spec = RunSpec.build("pid", duration=1.0, step=1e-4, controller_rate=rate)
    assert spec.sample_every == every
    assert sample_steps("hardware.sample_rate", rate, 1e-4, zero="every step") == every
    run = simulate_hardware("pid", BoatMotion(), 0.01, step=1e-4,
                            hardware=HardwareSettings(sample_rate=rate))
    assert run.metadata["sample_rate_hz"] == pytest.approx(1.0 / (every * 1e-4), rel=1e-12)


@pytest.mark.parametrize("rate, problem", [
    (3000.0, "(3000 Hz): its period must be a whole number of steps of 0.0001 s"),
    (-1.0, "must be >= 0 Hz"),
    (float("nan"), "must be >= 0 Hz"),
])
def test_a_bad_sample_rate_is_one_error_naming_its_setting(rate, problem):
    with pytest.raises(SettingError, match=r"^simulation\.controller_rate ") as closed:
        RunSpec.build("pid", duration=1.0, step=1e-4, controller_rate=rate)
    with pytest.raises(SettingError, match=r"^hardware\.sample_rate ") as embedded:
        simulate_hardware("pid", BoatMotion(), 0.01, step=1e-4,
                          hardware=HardwareSettings(sample_rate=rate))
    assert problem in closed.value.problem and problem in embedded.value.problem
    assert embedded.value.key == "hardware.sample_rate"


def test_a_sample_rate_of_no_samples_at_all_is_refused():
    with pytest.raises(SettingError, match="hardware.sample_rate .* less than once"):
        simulate_hardware("pid", BoatMotion(), 0.01, hardware=HardwareSettings(sample_rate=1e-9))


def test_compare_reports_a_bad_hardware_sample_rate_on_one_line(capsys, tmp_path):
    config = tmp_path / "odd.toml"
    config.write_text("[hardware]\nsample_rate = 3000.0\n")
    status = cli.main(["compare", "--motion", "sine", "--duration", "0.05", "--hardware",
                       "--controllers", "pid", "--config", str(config)])
    err = capsys.readouterr().err.strip().splitlines()
    assert status == 2
    assert err[-1] == (f"isp: error: {config}: hardware.sample_rate (3000 Hz): its period must "
                       f"be a whole number of steps of 0.0001 s")
    assert not any("Traceback" in line for line in err)
