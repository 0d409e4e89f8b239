"""The generated controller laws: the fuzzy sets as read from Table 3, signs, adaptation."""
from __future__ import annotations

import numpy as np

from isp_codegen.model import load
from isp_codegen.params import AfsmcParams, PidGains

#: The laws are a handful of flops: only rounding differs from the closed forms.
LAW_RTOL = 1e-12


def sliding_inputs(params: AfsmcParams, e, de, sigma=None, f=None) -> dict:
    return {"e": e, "de": de, "sigma": np.zeros(3) if sigma is None else sigma,
            "f": (np.eye(3) if f is None else f).ravel(), "c": params.c, "a": params.a,
            "gamma": params.gamma.ravel(), "eta": params.eta, "leak": params.sigma_leak,
            "breakpoints": params.breakpoints.ravel(), "outputs": params.outputs.ravel()}


def fuzzy_at(s: np.ndarray, params=None) -> np.ndarray:
    params = params or AfsmcParams()
    law = load("afsmc_law")
    out = law(**sliding_inputs(params, np.zeros(3), s))
    return np.array(out["u_f"]).ravel()


def test_fuzzy_output_interpolates_phi_over_the_peaks_a2_to_a6(rng):
    """Set k has feet a_k, a_(k+2) and peak a_(k+1): neighbours sum to one, so the
    weighted mean (Eq. 42) is the linear interpolation of Phi over a2..a6, and s is
    clamped there (the outer sets saturate)."""
    params = AfsmcParams()
    for _ in range(300):
        s = rng.uniform(-1.5, 1.5, 3) * params.breakpoints[:, -1]
        expected = [np.interp(s[i], params.breakpoints[i, 1:6], params.outputs[i])
                    for i in range(3)]
        np.testing.assert_allclose(fuzzy_at(s), expected, rtol=LAW_RTOL, atol=1e-15)


def test_fuzzy_output_hits_phi_at_each_peak_and_saturates():
    params = AfsmcParams()
    for k in range(5):
        np.testing.assert_allclose(fuzzy_at(params.breakpoints[:, k + 1]), params.outputs[:, k],
                                   atol=1e-15)
    np.testing.assert_allclose(fuzzy_at(10 * params.breakpoints[:, -1]), params.outputs[:, -1])
    np.testing.assert_allclose(fuzzy_at(10 * params.breakpoints[:, 0]), params.outputs[:, 0])


def test_membership_functions_are_configurable():
    params = AfsmcParams()
    wide = params.breakpoints * 2
    custom = AfsmcParams(breakpoints=wide)
    s = params.breakpoints[:, 4]  # PM peak of the default sets
    np.testing.assert_allclose(fuzzy_at(s, custom),
                               [np.interp(s[i], wide[i, 1:6], params.outputs[i]) for i in range(3)])


def test_sliding_mode_law_pushes_against_the_error():
    params = AfsmcParams()
    e = np.array([0.01, -0.02, 0.03])
    for name in ("afsmc_law", "smc_law"):
        tau = np.array(load(name)(**sliding_inputs(params, e, np.zeros(3)))["tau"]).ravel()
        assert np.all(np.sign(tau) == -np.sign(e)), name


def test_adaptation_rates_follow_eq_28_and_29(rng):
    params = AfsmcParams(sigma_leak=np.array([0.5, 0.0, 2.0]))
    e, de, sigma = rng.uniform(-0.05, 0.05, 3), rng.uniform(-1, 1, 3), rng.uniform(0, 3, 3)
    out = load("afsmc_law")(**sliding_inputs(params, e, de, sigma))
    s = de + params.c * e
    u_f = np.array(out["u_f"]).ravel()
    np.testing.assert_allclose(np.array(out["s"]).ravel(), s, rtol=LAW_RTOL)
    np.testing.assert_allclose(np.array(out["df"]).ravel(),
                               (params.gamma * np.outer(s, u_f)).ravel(), rtol=LAW_RTOL)
    np.testing.assert_allclose(np.array(out["dsigma"]).ravel(),
                               params.eta * s ** 2 - params.sigma_leak * sigma, rtol=LAW_RTOL)


def test_smc_switches_at_the_outer_output_value():
    params = AfsmcParams()
    s = np.array([1e-6, -1e-6, 2.0])
    out = load("smc_law")(**sliding_inputs(params, np.zeros(3), s))
    np.testing.assert_allclose(np.array(out["u_f"]).ravel(),
                               params.outputs[:, -1] * np.sign(s))


def test_pid_law():
    gains = PidGains()
    e, de, integral = np.array([0.1, -0.2, 0.3]), np.array([1.0, 2.0, -3.0]), np.ones(3)
    out = load("pid_law")(e=e, de=de, integral=integral, kp=gains.kp, ki=gains.ki, kd=gains.kd)
    np.testing.assert_allclose(np.array(out["tau"]).ravel(),
                               -(gains.kp * e + gains.ki * integral + gains.kd * de))
    np.testing.assert_allclose(np.array(out["dintegral"]).ravel(), e)
