"""The sampled loop's largest |z| for a sample period and a delay, and the health warning on it."""
from __future__ import annotations

import json
from types import SimpleNamespace

import numpy as np
import pytest

from isp_codegen import cli
from isp_codegen.analysis.linearize import linearize_config
from isp_codegen.analysis.rk4 import max_stable_sample_period
from isp_codegen.analysis.stability import open_loop, sampled_loop_radius
from isp_codegen.config import default_config
from isp_codegen.gimbal.gimbal_model import gimbal_model
from isp_codegen.results.health import SAMPLED_GAIN_MARGIN, sampled_loop_check, sampled_loop_problems

#: Eigenvalues of a small matrix against np.roots of the polynomial worked by hand.
ROOT_RTOL = 1e-10
#: The issue's hand figure for pan-tilt's default afsmc at 2 kHz and one sample of delay,
#: |z| = 1.15, given to three digits.
HAND_FIGURE_RTOL = 5e-3
#: The bisection for the largest stable period stops at 1e-6 relative; 1 % either side of
#: it is far outside that.
SIDE = 0.01


def _rate_loop(inertia: float, kd: float):
    """A joint's rate loop alone: dq' = tau / I, tau = -kd dq (one state, one joint)."""
    a = np.array([[-kd / inertia]])
    return SimpleNamespace(A=a, B_tau=np.array([[1.0 / inertia]]), K=np.array([[-kd]]),
                           moving=lambda: np.array([0]))


@pytest.mark.parametrize("delay", [0, 1, 2])
def test_a_rate_loop_with_delay_has_the_roots_of_its_polynomial(delay):
    """With the torque held over T and applied d samples late, w_(k+1) = w_k - g w_(k-d),
    g = kd T / I: the characteristic polynomial is z^(d+1) - z^d + g. Its largest root's
    modulus is the function's, at gain 1 and with the gain doubled (g -> 2 g). Catches the
    delay's shift register wired one place off (d and d - 1 samples) and the gain
    applied to the plant's matrix rather than the feedback's."""
    inertia, kd, period = 4e-4, 1.5, 1e-4
    linear = _rate_loop(inertia, kd)
    for gain in (1.0, SAMPLED_GAIN_MARGIN):
        g = gain * kd * period / inertia
        polynomial = np.zeros(delay + 2)
        polynomial[0], polynomial[1], polynomial[-1] = 1.0, -1.0, g
        if delay == 0:
            polynomial = np.array([1.0, g - 1.0])
        expected = np.max(np.abs(np.roots(polynomial)))
        got = sampled_loop_radius(linear, period, delay, gain=gain)
        assert got == pytest.approx(expected, rel=ROOT_RTOL), (delay, gain)


def test_the_pan_tilt_afsmc_at_2_khz_with_a_delay_is_unstable():
    """The issue's case: the default gains scaled to pan-tilt, sampled at 2 kHz with one
    sample of delay: |z| = 1.15 by hand; without the delay the loop is stable."""
    model = gimbal_model("pan-tilt")
    linear = linearize_config("afsmc", default_config(model), model)
    assert sampled_loop_radius(linear, 1 / 2000, 1) == pytest.approx(1.15, rel=HAND_FIGURE_RTOL)
    assert sampled_loop_radius(linear, 1 / 2000, 0) < 1.0


@pytest.mark.parametrize("gimbal", ["paper", "pan-tilt"])
def test_without_delay_the_radius_crosses_1_at_the_largest_stable_period(gimbal):
    """Delay 0 is the sampled loop `isp analyze` bisects for its largest stable period:
    just below it |z| < 1, just above |z| > 1."""
    model = gimbal_model(gimbal)
    linear = linearize_config("pid", default_config(model), model)
    limit = max_stable_sample_period(*open_loop(linear))
    assert sampled_loop_radius(linear, (1 - SIDE) * limit) < 1.0
    assert sampled_loop_radius(linear, (1 + SIDE) * limit) > 1.0


def _hardware_result(rate: float, delay: bool, gimbal: str = "pan-tilt"):
    """A stand-in for a hardware run's Result: the metadata the check reads."""
    model = gimbal_model(gimbal)
    return SimpleNamespace(joints=model.joints, metadata={
        "controller": "afsmc", "embedded": True, "plant": "full", "sample_rate_hz": rate,
        "hardware": {"computation_delay": delay}, "q0": [0.0] * model.n,
        "gimbal": {"source": gimbal}})


def test_health_says_unstable_near_or_nothing():
    """pan-tilt's afsmc on a board: at 2 kHz with one sample of delay, unstable (|z| 1.15);
    at 2 kHz without it, stable but unstable with the gains doubled (near: less than
    6 dB of gain margin); at 20 kHz without it, neither. A continuous run has no check.
    Catches the delay not read from the hardware settings, and "near" said of a loop
    whose doubled gains are still stable."""
    params = default_config(gimbal_model("pan-tilt")).afsmc
    unstable = sampled_loop_check(_hardware_result(2000.0, True), params)
    assert unstable["delay_samples"] == 1 and unstable["unstable"] and not unstable["near"]
    assert unstable["largest_abs_z"] == pytest.approx(1.15, rel=HAND_FIGURE_RTOL)
    [problem] = sampled_loop_problems("afsmc@hardware", unstable)
    assert problem["kind"] == "sampled_loop"
    assert problem["message"].startswith("afsmc@hardware: the loop sampled at 2000 Hz with 1 "
                                         "sample(s) of delay is unstable")
    assert "1.15" in problem["message"]
    near = sampled_loop_check(_hardware_result(2000.0, False), params)
    assert near["near"] and not near["unstable"] and near["largest_abs_z_gain_x2"] > 1.0
    assert "near instability" in sampled_loop_problems("afsmc", near)[0]["message"]
    fast = sampled_loop_check(_hardware_result(20000.0, False), params)
    assert not fast["near"] and not fast["unstable"]
    assert sampled_loop_problems("afsmc", fast) == []
    continuous = SimpleNamespace(joints=("tilt", "pan"), metadata={
        "controller": "afsmc", "controller_rate_hz": "continuous"})
    assert sampled_loop_check(continuous, params) is None


def test_simulate_warns_of_a_loop_sampled_near_instability(capsys):
    """`isp simulate --gimbal pan-tilt --controller afsmc --controller-rate 2000`: the run
    flies, its health has the sampled loop's figures, and the warning is printed."""
    assert cli.main(["simulate", "--gimbal", "pan-tilt", "--controller", "afsmc", "--motion",
                     "sine", "--duration", "0.2", "--controller-rate", "2000", "--json"]) == 0
    captured = capsys.readouterr()
    summary = json.loads(captured.out)
    loop = summary["health"]["sampled_loop"]
    assert loop["period_s"] == pytest.approx(5e-4) and loop["delay_samples"] == 0
    assert loop["near"] and loop["largest_abs_z"] < 1.0
    assert any("near instability" in p for p in summary["problems"])
    assert "isp: warning: afsmc: the loop sampled at 2000 Hz is near instability" in captured.err
