"""The paper's controller laws written again in plain NumPy, for checking logged runs."""
from __future__ import annotations

import numpy as np


def triangle(x: float, left: float, peak: float, right: float) -> float:
    if x <= left or x >= right:
        return 1.0 if x == peak else 0.0
    return (x - left) / (peak - left) if x <= peak else (right - x) / (right - peak)


def fuzzy_output(s: float, breakpoints: np.ndarray, outputs: np.ndarray) -> float:
    """Eq. (42): weighted mean of five triangular sets, s clamped to [a2, a6]."""
    s = min(max(s, breakpoints[1]), breakpoints[5])
    mu = np.array([triangle(s, *breakpoints[k:k + 3]) for k in range(5)])
    return float(mu @ outputs / mu.sum())


def sliding_mode_torque(e, de, sigma, f, params, fuzzy: bool) -> np.ndarray:
    """tau = -((a + sigma) s + f u_f), s = de + c e."""
    s = de + params.c * e
    if fuzzy:
        u_f = np.array([fuzzy_output(s[i], params.breakpoints[i], params.outputs[i])
                        for i in range(len(s))])
    else:
        u_f = params.outputs[:, -1] * np.sign(s)
    return -((params.a + sigma) * s + f @ u_f)


def pid_torque(e, de, integral, gains) -> np.ndarray:
    return -(gains.kp * e + gains.ki * integral + gains.kd * de)
