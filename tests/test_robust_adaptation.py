"""Bounded adaptation: leakage of f (f_leak), e-modification, projection, and the health
report of the effective gains' drift."""
from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from isp_codegen.board.embedded import DiscreteController
from isp_codegen.board.hardware import simulate_hardware
from isp_codegen.config import HardwareSettings, config_from_dict
from isp_codegen.errors import SimulationDiverged
from isp_codegen.model import load
from isp_codegen.motion import BoatMotion
from isp_codegen.params import AfsmcParams
from isp_codegen.results.health import assess, fuzzy_slopes
from tests.test_controllers import LAW_RTOL, sliding_inputs

#: The gyro of the issue's measurement: 3e-4 rad/s/sqrt(Hz), sampled at 10 kHz.
NOISY_GYRO = HardwareSettings(sample_rate=1e4, gyro_noise_density=3e-4, seed=0)
#: The run the bound is shown on: 30 s of boat motion.
LONG_RUN = 30.0  # [s]
#: Leaks that hold it (measured: f_leak alone still lets sigma pump, diverging at 17 s;
#: sigma_leak alone diverges at 2.5 s): 10/s on both [1/s].
LEAK = 10.0


def _robust(params: AfsmcParams) -> dict:
    return {k: np.asarray(v).ravel() for k, v in params.robust_modifications().items()}


def _law(params, e, de, sigma, f):
    return load("afsmc_law")(**sliding_inputs(params, e, de, sigma, f), **_robust(params))


def test_leakage_and_e_modification_pull_f_towards_f0_and_sigma_towards_0(rng):
    params = AfsmcParams(f_leak=np.array([3.0, 0.5, 7.0]), e_mod=np.array([2.0, 0.0, 11.0]),
                         sigma_leak=np.array([0.5, 0.0, 2.0]))
    for _ in range(50):
        e, de = rng.uniform(-0.05, 0.05, 3), rng.uniform(-1, 1, 3)
        sigma, f = rng.uniform(0, 3, 3), params.f0 + rng.uniform(-2, 2, (3, 3))
        out = _law(params, e, de, sigma, f)
        s = de + params.c * e
        u_f = np.array(out["u_f"]).ravel()
        damping = params.f_leak + params.e_mod * np.abs(s)
        expected_df = params.gamma * np.outer(s, u_f) - damping[:, None] * (f - params.f0)
        np.testing.assert_allclose(np.array(out["df"]).ravel(), expected_df.ravel(),
                                   rtol=LAW_RTOL, atol=1e-14)
        expected_dsigma = params.eta * s ** 2 - (params.sigma_leak + params.e_mod * np.abs(s)) * sigma
        np.testing.assert_allclose(np.array(out["dsigma"]).ravel(), expected_dsigma,
                                   rtol=LAW_RTOL)


def test_projection_drops_the_outward_rate_at_the_bound_and_keeps_the_inward_one():
    params = AfsmcParams(f_bound=np.array([0.5, 0.5, 0.0]), sigma_max=np.array([1.0, 0.0, 1.0]))
    e, de = np.zeros(3), np.array([0.05, 0.05, 0.05])   # s > 0, u_f > 0: f_ii and sigma rise
    at_bound = params.f0 + np.diag([0.5, -0.5, 0.5])
    out = _law(params, e, de, np.array([1.0, 5.0, 1.0]), at_bound)
    df = np.array(out["df"]).reshape(3, 3)
    free = _law(AfsmcParams(), e, de, np.array([1.0, 5.0, 1.0]), at_bound)
    free_df = np.array(free["df"]).reshape(3, 3)
    assert free_df[0, 0] > 0 and free_df[1, 1] > 0
    assert df[0, 0] == 0.0                          # outward at the upper bound: dropped
    assert df[1, 1] == free_df[1, 1]                # inward from the lower bound: kept
    assert df[2, 2] == free_df[2, 2]                # f_bound 0: no bound
    dsigma, free_dsigma = np.array(out["dsigma"]).ravel(), np.array(free["dsigma"]).ravel()
    assert dsigma[0] == 0.0 and free_dsigma[0] > 0  # at sigma_max: held
    assert dsigma[1] == free_dsigma[1]              # sigma_max 0: no bound


def test_all_off_the_rates_are_the_papers_bit_for_bit(rng):
    params = AfsmcParams()
    e, de = rng.uniform(-0.05, 0.05, 3), rng.uniform(-1, 1, 3)
    sigma, f = rng.uniform(0, 3, 3), rng.uniform(-2, 2, (3, 3))
    out = _law(params, e, de, sigma, f)
    s = np.array(out["s"]).ravel()
    u_f = np.array(out["u_f"]).ravel()
    assert np.array_equal(np.array(out["df"]).ravel(), (params.gamma * np.outer(s, u_f)).ravel())


def test_the_boards_discrete_controller_leaks_f_towards_f0():
    """The board's afsmc (the C's Python twin, whose C tests/test_embedded holds to it)
    takes f_leak and f0 among its fields: one sample from f0 + 1 with no error moves f
    by -T_s f_leak (f - f0)."""
    params = AfsmcParams(f_leak=np.array([4.0, 4.0, 4.0]), f0=np.eye(3) + 1.0)
    twin = DiscreteController("afsmc", params, 1e-3)
    twin.states["f"] = (params.f0 + 1.0).ravel()
    twin.step(np.zeros(3), np.zeros(3), np.zeros(3))
    np.testing.assert_allclose(twin.states["f"], (params.f0 + 1.0 - 1e-3 * 4.0).ravel(),
                               rtol=LAW_RTOL)


def _noisy_config(**afsmc):
    return config_from_dict({"afsmc": {k: [v] * 3 for k, v in afsmc.items()}})


def test_with_f_leak_the_embedded_afsmc_flies_30_s_of_noisy_boat_motion_with_bounded_gains():
    """The bound of derive.controllers.robust_rates on the hardware loop: with leakage on f
    and sigma, 30 s of boat motion at 10 kHz under a 3e-4 rad/s/sqrt(Hz) gyro neither
    diverge nor leave a gain growing, and roll's effective gain stays inside the zero-order
    hold's stable region, kd < 2 I_Rx / T (I_Rx = 4e-4 kg m^2, T = 1e-4 s)."""
    config = _noisy_config(f_leak=LEAK, sigma_leak=LEAK)
    result = simulate_hardware("afsmc", BoatMotion(), LONG_RUN, config, hardware=NOISY_GYRO)
    assert result.t[-1] >= LONG_RUN - 1e-3   # the last logged sample, 1 ms before the end
    health = assess(result)
    assert not any(g["growing"] for g in health["gains"].values()), health["gains"]
    assert not any(p["kind"] in ("gain_growth", "gain_drift") for p in health["problems"])
    params = config.afsmc
    f, sigma = np.asarray(result.states["f"]), np.asarray(result.states["sigma"])
    kd_roll = params.a[0] + sigma[:, 0] + f[:, 0, 0] * fuzzy_slopes(params, True, 3)[0]
    assert kd_roll.max() < 2 * 4e-4 / 1e-4


def test_without_f_leak_the_noisy_run_is_reported_diverged():
    """The same run with only sigma's leak: f is pumped until the sampled loop goes
    unstable (the issue measured 2.5 s); the run is reported, not passed."""
    with pytest.raises(SimulationDiverged) as caught:
        simulate_hardware("afsmc", BoatMotion(), LONG_RUN, _noisy_config(sigma_leak=LEAK),
                          hardware=NOISY_GYRO)
    assert caught.value.t < LONG_RUN


def test_the_stable_limit_of_the_effective_gain_is_the_zero_order_hold_limit():
    """A sampled loop's fastest mode, roll's kd / I_Rx, is stable under zero-order hold for
    T kd / I_Rx < 2: the limit of roll's effective gain at 10 kHz is 2 I_Rx / T = 8 N m s/rad
    (I_Rx = 4e-4 kg m^2); yaw and pitch, slower, reach theirs far above their gains.
    Ideal sensors: f creeps up with the boat's motion (no leak), as the issue measured."""
    result = simulate_hardware("afsmc", BoatMotion(), 20.0,
                               hardware=HardwareSettings(sample_rate=1e4))
    effective = assess(result)["effective_gains"]
    roll = effective["roll"]
    assert roll["steady"] and roll["drift_per_s"] > 0
    # Bisection to 1e-3; the linearization's other modes move the limit a little.
    assert roll["limit"] == pytest.approx(2 * 4e-4 / 1e-4, rel=5e-3)
    assert roll["time_to_limit_s"] == pytest.approx((roll["limit"] - roll["end"])
                                                    / roll["drift_per_s"])
    params = AfsmcParams()
    kd0 = params.a + fuzzy_slopes(params, True, 3) * np.diag(params.f0)
    np.testing.assert_allclose([effective[j]["start"] for j in ("roll", "pitch", "yaw")], kd0,
                               rtol=1e-6)


def test_fuzzy_slopes_are_the_steepest_between_the_peaks():
    params = dataclasses.replace(AfsmcParams())
    # Table 3: roll 0.5 N m over 0.1 rad/s, pitch 1.5 over 0.5, yaw 0.5 over 1.
    np.testing.assert_allclose(fuzzy_slopes(params, True, 3), [5.0, 15.0, 0.5])
    assert not fuzzy_slopes(params, False, 3).any()
