"""The embedded controller's notch on its torque command, as transfer functions.

The controller's notch (``[hardware] controller_notch_frequency``, ``_width``,
``_depth``; in the C's structs ``notch_frequency``, ``notch_width``, ``notch_depth``)
is discrete, in the firmware: a biquad on each joint's torque command, after the law
and before the torque limit. It is not the drive's notch of a gimbal file
(``notch_frequency`` of a ``[[joint]]``, ``loop/plant_elements.py``), which is
continuous, in the plant.

The analog prototype, of centre w_n = 2 pi f_n [rad/s], damping (width) z and depth d
(its gain at w_n)::

    N(s) = (s^2 + 2 d z w_n s + w_n^2) / (s^2 + 2 z w_n s + w_n^2)

and the biquad is N by the bilinear transform s = (2 / T_s) (1 - z^-1) / (1 + z^-1)
with w_n prewarped, w_a = (2 / T_s) tan(w_n T_s / 2), so that the discrete notch has
its depth at f_n exactly. With W = tan(pi f_n T_s)::

    b = [1 + 2 d z W + W^2, 2 (W^2 - 1), 1 - 2 d z W + W^2] / a0
    a = [1, 2 (W^2 - 1) / a0, (1 - 2 z W + W^2) / a0],  a0 = 1 + 2 z W + W^2

unity at DC and at Nyquist, stable for z > 0 and f_n < 1 / (2 T_s). The C
(``derive/embedded.py``) computes these in ``init`` and runs the biquad in transposed
direct form II, started in steady state on the first sample's command.

The C's lines are here too (:func:`c_init_lines`, :func:`c_step_lines`), shared by the
built-in controllers' derivation (``derive/embedded.py``) and the laws written in Python
(``law_c.py``), so that both fly the same notch.

A leaf: NumPy only, for the board, its twin and the analysis of the sampled loop.
"""
from __future__ import annotations

import math

import numpy as np


def check_notch(frequency: float, width: float, depth: float, sample_rate: float) -> None:
    """ValueError unless f_n [Hz] is in (0, sample_rate / 2), width > 0 and depth in [0, 1)."""
    if not (math.isfinite(sample_rate) and sample_rate > 0):
        raise ValueError(f"the sample rate must be positive, got {sample_rate!r}")
    if not 0 < frequency < 0.5 * sample_rate:
        raise ValueError(f"the notch's frequency {frequency:g} Hz must lie in (0, {0.5 * sample_rate:g}) "
                         f"Hz, below the Nyquist frequency of the {sample_rate:g} Hz sample rate")
    if not (math.isfinite(width) and width > 0):
        raise ValueError(f"the notch's width (damping) must be positive, got {width!r}")
    if not 0 <= depth < 1:
        raise ValueError(f"the notch's depth (its gain at f_n) must be in [0, 1), got {depth!r}")


def notch_coefficients(frequency: float, width: float, depth: float,
                       sample_rate: float) -> tuple[np.ndarray, np.ndarray]:
    """The controller's notch as a biquad (the module's formulas).

    Parameters
    ----------
    frequency : f_n, the centre [Hz], in (0, sample_rate / 2).
    width : z, the analog prototype's damping (-3 dB at about f_n (1 +- z)) [-], > 0.
    depth : d, the gain at f_n [-], in [0, 1) (0: a full notch).
    sample_rate : 1 / T_s, the controller's [Hz].

    Returns
    -------
    (b, a)
        Numerator and denominator in powers of z^-1, each shape (3,), a[0] = 1
        (``scipy.signal.lfilter``'s convention): y_k = b0 x_k + b1 x_(k-1) + b2 x_(k-2)
        - a1 y_(k-1) - a2 y_(k-2).

    Raises
    ------
    ValueError
        Values outside those ranges (:func:`check_notch`).
    """
    check_notch(frequency, width, depth, sample_rate)
    w = math.tan(math.pi * frequency / sample_rate)
    w2 = w * w
    zw = 2.0 * width * w
    a0 = 1.0 + zw + w2     # the C's order of operations (derive/embedded.py)
    b1 = 2.0 * (w2 - 1.0) / a0
    b = np.array([(1.0 + depth * zw + w2) / a0, b1, (1.0 - depth * zw + w2) / a0])
    a = np.array([1.0, b1, (1.0 - zw + w2) / a0])
    return b, a


def analog_notch(frequency: float, width: float, depth: float) -> tuple[np.ndarray, np.ndarray]:
    """N(s) of centre ``frequency`` [Hz] (the module's formula): (num, den), polynomials in s
    [rad/s] in descending powers, each shape (3,)."""
    wn = 2.0 * math.pi * frequency
    return (np.array([1.0, 2.0 * depth * width * wn, wn * wn]),
            np.array([1.0, 2.0 * width * wn, wn * wn]))


def prewarped_frequency(frequency: float, sample_rate: float) -> float:
    """The analog prototype's centre [Hz] that the bilinear transform maps to
    ``frequency``: (fs / pi) tan(pi f / fs)."""
    return sample_rate / math.pi * math.tan(math.pi * frequency / sample_rate)


def frequency_response(b, a, frequencies, sample_rate: float) -> np.ndarray:
    """H(e^(j w T_s)) of the biquad (b, a) at ``frequencies`` [Hz], complex, their shape."""
    z1 = np.exp(-2j * math.pi * np.asarray(frequencies, dtype=float) / sample_rate)
    return (b[0] + b[1] * z1 + b[2] * z1 * z1) / (a[0] + a[1] * z1 + a[2] * z1 * z1)


def notch_filter(x, b, a) -> np.ndarray:
    """The biquad over the samples ``x`` (first axis: time), as the C runs it: transposed
    direct form II, started in steady state on x[0] (the output equals x[0] there)."""
    x = np.asarray(x, dtype=float)
    y = np.empty_like(x)
    z0 = (1.0 - b[0]) * x[0]
    z1 = (b[2] - a[2]) * x[0]
    for k in range(len(x)):
        y[k] = b[0] * x[k] + z0
        z0 = b[1] * x[k] - a[1] * y[k] + z1
        z1 = b[2] * x[k] - a[2] * y[k]
    return y


# --- The C ---------------------------------------------------------------------------
# In the controller's parameter struct p: notch_frequency[n], notch_width[n],
# notch_depth[n], sample_time; in its state struct s: notch_b[n][3], notch_a[n][2]
# (a1, a2), notch_z[n][2]. ISP_R, ISP_TAN and ISP_PI are the file's macros (isp_real's
# precision), ``i`` an int of the function, ``first`` nonzero at the first step.

def c_init_lines(n: int) -> list[str]:
    """init()'s lines: each joint's coefficients (the module's formulas, in this order of
    operations, as :func:`notch_coefficients`), the identity where the notch is off, and
    the memory cleared."""
    return [
        f"  for (i = 0; i < {n}; ++i) {{",
        "    s->notch_b[i][0] = ISP_R(1);",
        "    s->notch_b[i][1] = ISP_R(0);",
        "    s->notch_b[i][2] = ISP_R(0);",
        "    s->notch_a[i][0] = ISP_R(0);",
        "    s->notch_a[i][1] = ISP_R(0);",
        "    if (p->notch_frequency[i] > 0) {",
        "      const isp_real w = ISP_TAN(ISP_PI * p->notch_frequency[i] * p->sample_time);",
        "      const isp_real w2 = w * w;",
        "      const isp_real zw = ISP_R(2) * p->notch_width[i] * w;",
        "      const isp_real a0 = ISP_R(1) + zw + w2;",
        "      s->notch_b[i][0] = (ISP_R(1) + p->notch_depth[i] * zw + w2) / a0;",
        "      s->notch_b[i][1] = ISP_R(2) * (w2 - ISP_R(1)) / a0;",
        "      s->notch_b[i][2] = (ISP_R(1) - p->notch_depth[i] * zw + w2) / a0;",
        "      s->notch_a[i][0] = s->notch_b[i][1];",
        "      s->notch_a[i][1] = (ISP_R(1) - zw + w2) / a0;",
        "    }",
        "    s->notch_z[i][0] = ISP_R(0);",
        "    s->notch_z[i][1] = ISP_R(0);",
        "  }"]


def c_step_lines(n: int) -> list[str]:
    """step()'s lines, on the law's torque tau[n] before the limit: each joint's biquad in
    transposed direct form II, started in steady state on the first command (its output
    equals it); tau as it was where the notch is off."""
    return [
        f"  for (i = 0; i < {n}; ++i) {{",
        "    if (p->notch_frequency[i] > 0) {",
        "      const isp_real x = tau[i];",
        "      if (first) {",
        "        s->notch_z[i][0] = (ISP_R(1) - s->notch_b[i][0]) * x;",
        "        s->notch_z[i][1] = (s->notch_b[i][2] - s->notch_a[i][1]) * x;",
        "      }",
        "      tau[i] = s->notch_b[i][0] * x + s->notch_z[i][0];",
        "      s->notch_z[i][0] = s->notch_b[i][1] * x - s->notch_a[i][0] * tau[i] + s->notch_z[i][1];",
        "      s->notch_z[i][1] = s->notch_b[i][2] * x - s->notch_a[i][1] * tau[i];",
        "    }",
        "  }"]


def twin_step(tau: np.ndarray, memory: np.ndarray, coefficients: list, first: bool) -> np.ndarray:
    """:func:`c_step_lines` in NumPy: ``tau`` (n,) through each joint's biquad
    (``coefficients[i]``: (b, a) of :func:`notch_coefficients`, None: off), ``memory``
    (n, 2) updated in place; returns the filtered torque (a new array)."""
    tau = np.array(tau, dtype=float)
    for i, pair in enumerate(coefficients):
        if pair is None:
            continue
        (b0, b1, b2), (_, a1, a2) = pair
        x, z = tau[i], memory[i]
        if first:
            z[0], z[1] = (1.0 - b0) * x, (b2 - a2) * x
        tau[i] = b0 * x + z[0]
        z[0], z[1] = b1 * x - a1 * tau[i] + z[1], b2 * x - a2 * tau[i]
    return tau
