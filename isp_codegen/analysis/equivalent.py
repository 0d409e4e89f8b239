"""The sliding-mode laws as linear gains where the fuzzy sets act linearly.

The afsmc law is tau = -((a + sigma) s + f u_f) with s = de + c e. Its fuzzy
output u_f,i is the piecewise-linear interpolation of the outputs Phi over the
peaks a2..a6 of the sets, constant outside them (see ``derive/controllers``).
Around s = 0 it is linear, u_f,i = k_i s_i, on the run of segments that share
the slope at 0: the *linear region*. There the law is a PD on each axis::

    tau_i = -(kd_i de_i + kp_i e_i),  kd_i = a_i + sigma_i + f_ii k_i,  kp_i = c_i kd_i

plus cross-axis terms f_ij k_j s_j where f is not diagonal. s leaves the
linear region at its ends (an error of end / c at rest, de = 0), and u_f
saturates beyond a2 and a6. For smc, u_f = Phi_PB sign(s) switches at s = 0:
it has no linear region and the linear model keeps only (a + sigma) s.
"""
from __future__ import annotations

from typing import Any

import numpy as np

from .linearize import axis_names

#: Two segments' slopes this close (relative) are one line (Table 3's are equal exactly).
SLOPE_RTOL = 1e-9


def fuzzy_linear_region(breakpoints: np.ndarray, outputs: np.ndarray) -> dict[str, Any]:
    """The linear region of one axis's fuzzy output around s = 0.

    Parameters
    ----------
    breakpoints : ndarray, shape (7,), a1..a7 [rad/s]
    outputs : ndarray, shape (5,), Phi of NB..PB [N m]

    Returns
    -------
    dict
        ``slope`` k [N m s/rad] (du_f/ds at 0), ``region`` [lo, hi] of s [rad/s]
        (empty, [0, 0], at a kink; None when s = 0 is saturated), ``saturation``
        [a2, a6] [rad/s].
    """
    peaks = np.asarray(breakpoints, dtype=float)[1:6]
    phi = np.asarray(outputs, dtype=float)
    slopes = np.diff(phi) / np.diff(peaks)
    saturation = [float(peaks[0]), float(peaks[-1])]
    if not peaks[0] < 0 < peaks[-1]:
        return {"slope": 0.0, "region": None, "saturation": saturation}
    right = int(np.searchsorted(peaks, 0.0, side="right")) - 1   # segment holding 0+
    left = right - 1 if np.isclose(peaks[right], 0.0, rtol=0, atol=0) else right
    same = lambda a, b: abs(a - b) <= SLOPE_RTOL * max(abs(a), abs(b))
    if not same(slopes[left], slopes[right]):
        return {"slope": float(0.5 * (slopes[left] + slopes[right])), "region": [0.0, 0.0],
                "saturation": saturation}
    slope = slopes[right]
    lo, hi = left, right
    while lo > 0 and same(slopes[lo - 1], slope):
        lo -= 1
    while hi < len(slopes) - 1 and same(slopes[hi + 1], slope):
        hi += 1
    return {"slope": float(slope), "region": [float(peaks[lo]), float(peaks[hi + 1])],
            "saturation": saturation}


def equivalent_gains(controller: str, params, joints=None) -> dict[str, dict[str, Any]]:
    """Per joint: the PD gains the sliding-mode law equals at s = 0, and where that stops.

    Parameters
    ----------
    controller : "afsmc" or "smc"
    params : AfsmcParams (its sigma0 and f0 are the adaptive gains used)
    joints : the gimbal's joint names in state order (default: the paper's axes)

    Returns
    -------
    dict keyed by joint name, each with ``kd`` [N m s/rad], ``kp`` [N m/rad],
    ``fuzzy_slope`` [N m s/rad], ``linear_region_s`` [rad/s] and
    ``linear_region_e_rad`` (the error at rest that reaches its ends) [rad],
    ``saturation_s`` [rad/s], and ``cross_kd`` (f_ij k_j, j != i) [N m s/rad].
    For smc: ``kd``, ``kp`` of the linear part only, ``switching_nm`` (Phi_PB)
    and ``linear_region_s`` None.
    """
    c, a = np.asarray(params.c, float), np.asarray(params.a, float)
    sigma0, f0 = np.asarray(params.sigma0, float), np.asarray(params.f0, float)
    n = c.size
    joints = axis_names(n) if joints is None else list(joints)
    out: dict[str, dict[str, Any]] = {}
    if controller == "smc":
        for i, name in enumerate(joints):
            kd = float(a[i] + sigma0[i])
            out[name] = {"kd": kd, "kp": float(c[i] * kd),
                         "switching_nm": float(np.asarray(params.outputs)[i, -1] * f0[i, i]),
                         "linear_region_s": None,
                         "note": "u_f = Phi_PB sign(s) switches at s = 0: no linear region; "
                                 "kd and kp are the linear part (a + sigma) s only"}
        return out
    regions = [fuzzy_linear_region(params.breakpoints[i], params.outputs[i]) for i in range(n)]
    slopes = np.array([r["slope"] for r in regions])
    for i, name in enumerate(joints):
        kd = float(a[i] + sigma0[i] + f0[i, i] * slopes[i])
        region = regions[i]["region"]
        out[name] = {
            "kd": kd, "kp": float(c[i] * kd), "fuzzy_slope": float(slopes[i]),
            "linear_region_s": region,
            "linear_region_e_rad": None if region is None else [v / c[i] for v in region],
            "saturation_s": regions[i]["saturation"],
            "cross_kd": {joints[j]: float(f0[i, j] * slopes[j]) for j in range(n) if j != i},
        }
    return out
