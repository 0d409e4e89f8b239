"""The base motion where the loop runs: knots, and the quintic Hermite interpolant between them.

The simulator does not evaluate a motion at every RK4 stage. It samples the
motion once at its own bandwidth, at *knots* t_i, each carrying w, dw and ddw
(the body rates of B in B and their first two time derivatives), and the C
driver interpolates between knots with the quintic Hermite polynomial that
matches all three at both ends of the interval. The dw the loop uses is the
exact derivative of the w it uses, so the two stay consistent, and both are
continuous across knots.

Where the knots come from:

- a motion with ``knot_times(t_start, t_end)`` (an IMU log): its own samples.
  The log's natural cubic spline is one cubic between two samples, and a
  quintic Hermite interpolant through a cubic's values and two derivatives is
  that cubic: the interpolation is exact.
- a motion with ``bandwidth`` [rad/s] and ``rates_with_jerk`` (sine, boat): an
  even grid of spacing 1 / (KNOTS_PER_RADIAN * bandwidth), at most
  MAX_KNOT_SPACING. The accepted error is MOTION_RTOL: on any such motion the
  interpolated w and dw differ from the exact ones by less than MOTION_RTOL times
  the peak of |w| and of |dw| (tests/test_knots.py checks it for the sine and
  the boat across seeds, spectra, amplitudes and harmonics). The angles are sums
  of harmonics up to the bandwidth; the body rates hold products of them, so
  their content reaches a few times the bandwidth, and the grid has room for it.
- any other motion (rates only): knots at every half step, which are the very
  instants the driver evaluates, so it sees the motion's exact values (and the
  motion costs what it did when it was evaluated at every stage).

The specific force f (a_O - g at O, in B) travels in the knots too, for a loop
that uses it (an unbalanced gimbal's; ``motion_knots(..., gravity=g)``): such a
loop's knots are always at every half step, with f exact at each, and the driver
interpolates f linearly between knots, which at a knot is the knot's own value
to the bit. So the loop sees the motion's exact w, dw and f, as before the
motion was interpolated; MOTION_RTOL, a bound on the even grid of w and dw, is
not involved. A loop that does not use f gets zeros in its columns.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ..errors import UserError

#: Knots per radian of the fastest harmonic of the angles: 20 puts ~125 knots in
#: one period of that harmonic (a 100 Hz grid for the default boat, whose waves
#: reach 5 rad/s), where the quintic interpolant's error is near 1e-11 of the peak.
KNOTS_PER_RADIAN = 20.0
#: The accepted interpolation error of w and dw, relative to the peak of each.
MOTION_RTOL = 1e-9
#: Widest spacing of an even grid [s]: a motion that barely moves still gets knots.
MAX_KNOT_SPACING = 0.05
#: Columns of a knot: w (3), dw (3), ddw (3), specific force f (3).
KNOT_SIZE = 12


@dataclass(frozen=True)
class Knots:
    """The base motion at increasing times ``t`` [s], shape (n,), n >= 2.

    ``values`` (n, 12): w [rad/s], dw [rad/s^2], ddw [rad/s^3], each [p, q, r] in B,
    and the specific force f [m/s^2] (x, y, z of B; zeros for a loop that does not use it).
    """

    t: np.ndarray
    values: np.ndarray


def knot_spacing(motion, step: float, gravity: float | None = None) -> float | None:
    """Spacing [s] of the motion's even grid of knots, or None when the knots are
    its own samples (``knot_times``) or every half step (a motion of rates only, or
    a loop that uses the specific force: ``gravity`` given)."""
    if gravity is not None or hasattr(motion, "knot_times"):
        return None
    bandwidth = getattr(motion, "bandwidth", None)
    if bandwidth is None or not hasattr(motion, "rates_with_jerk"):
        return None
    spacing = MAX_KNOT_SPACING if bandwidth <= 0 else \
        min(MAX_KNOT_SPACING, 1.0 / (KNOTS_PER_RADIAN * bandwidth))
    return None if spacing <= step / 2 else spacing


def describe_knots(motion, step: float, gravity: float | None = None) -> dict:
    """Where the loop's motion comes from, for a run's metadata."""
    spacing = knot_spacing(motion, step, gravity)
    if spacing is not None:
        return {"knots": "even grid", "spacing_s": spacing, "rtol": MOTION_RTOL}
    if gravity is None and hasattr(motion, "knot_times") and hasattr(motion, "rates_with_jerk"):
        return {"knots": "the log's samples (exact)"}
    return {"knots": "every half step (exact)", "spacing_s": step / 2}


def motion_knots(motion, first_step: int, n_steps: int, step: float,
                 gravity: float | None = None) -> Knots:
    """Knots that cover the steps ``first_step`` to ``first_step + n_steps`` of ``step`` [s].

    Knots lie on one global grid (an even one, the log's samples or the half
    steps), so the interpolated motion does not depend on how a run is cut into
    chunks. With ``gravity`` [m/s^2] (a loop that uses the specific force; the
    motion gives ``specific_force(t, gravity)``, see ``motion.with_specific_force``)
    the knots are every half step and carry f. Raises UserError when the motion is
    not finite there.
    """
    t_start, t_end = first_step * step, (first_step + n_steps) * step
    spacing = knot_spacing(motion, step, gravity)
    if gravity is not None:
        times = (first_step + 0.5 * np.arange(2 * n_steps + 1)) * step
        # First: a boat evaluates both at once and keeps the rates.
        f = np.asarray(motion.specific_force(times, gravity), dtype=float)
        w, dw = motion.rates(times)
        return _checked(times, np.hstack([w, dw, np.zeros_like(w), f]))
    if hasattr(motion, "knot_times") and hasattr(motion, "rates_with_jerk"):
        times = np.asarray(motion.knot_times(t_start, t_end), dtype=float)
    elif spacing is not None:
        first = max(math.floor(t_start / spacing) - 1, 0)
        last = math.ceil(t_end / spacing) + 1
        times = np.arange(first, last + 1) * spacing
    else:
        # The driver's own instants, computed as it computes them: (k + j/2) h.
        times = (first_step + 0.5 * np.arange(2 * n_steps + 1)) * step
        w, dw = motion.rates(times)
        return _checked(times, np.hstack([w, dw, np.zeros_like(w), np.zeros_like(w)]))
    w, dw, ddw = motion.rates_with_jerk(times)
    return _checked(times, np.hstack([w, dw, ddw, np.zeros_like(w)]))


def grid_knots(grid: np.ndarray, first_step: int, step: float) -> Knots:
    """Knots from the motion already evaluated at every half step: [w, dw], shape
    (2n + 1, 6), or [w, dw, specific_force], shape (2n + 1, 9)."""
    grid = np.asarray(grid, dtype=float)
    if grid.ndim != 2 or grid.shape[1] not in (6, 9):
        raise ValueError("a motion grid is (2n + 1, 6) [w, dw] or (2n + 1, 9) [w, dw, f]")
    times = (first_step + 0.5 * np.arange(grid.shape[0])) * step
    zeros = np.zeros((grid.shape[0], 3))
    f = grid[:, 6:9] if grid.shape[1] == 9 else zeros
    return Knots(times, np.hstack([grid[:, :6], zeros, f]))


def _checked(times: np.ndarray, values: np.ndarray) -> Knots:
    values = np.ascontiguousarray(values, dtype=np.float64)
    if not np.all(np.isfinite(values[:, :9])):
        raise UserError("the base motion has non-finite rates")
    if not np.all(np.isfinite(values)):
        raise UserError("the base motion has a non-finite specific force (accelerometer)")
    return Knots(np.ascontiguousarray(times, dtype=np.float64), values)


def interpolate(knots: Knots, t: np.ndarray) -> np.ndarray:
    """[w, dw, f] at times ``t`` [s], shape (len(t), 9): the driver's interpolant, in NumPy.

    On [t_i, t_(i+1)], with H = t_(i+1) - t_i and s = (t - t_i) / H, each rate is
    the quintic that matches w, dw and ddw at both ends; dw is its derivative; the
    specific force f is linear between the two knots' values.
    """
    t = np.atleast_1d(np.asarray(t, dtype=float))
    kt, kv = knots.t, knots.values
    i = np.clip(np.searchsorted(kt, t, side="right") - 1, 0, kt.size - 2)
    h = (kt[i + 1] - kt[i])[:, None]
    s = ((t - kt[i]) / (kt[i + 1] - kt[i]))[:, None]
    y0, d0, a0 = kv[i, 0:3], kv[i, 3:6], kv[i, 6:9]
    y1, d1, a1 = kv[i + 1, 0:3], kv[i + 1, 3:6], kv[i + 1, 6:9]
    b, d = hermite_basis(s)
    # At a knot every term but the knot's own is an exact zero: its values to the bit.
    w = b[0] * y0 + b[3] * y1 + h * (b[1] * d0 + b[4] * d1 + h * (b[2] * a0 + b[5] * a1))
    dw = d[0] * (y0 - y1) * (1.0 / h) + d[1] * d0 + d[4] * d1 + h * (d[2] * a0 + d[5] * a1)
    f0, f1 = kv[i, 9:12], kv[i + 1, 9:12]
    f = (1.0 - s) * f0 + s * f1
    return np.hstack([w, dw, f])


def hermite_basis(s):
    """The quintic Hermite basis at s in [0, 1] and its derivatives in s.

    Order: value, slope, curvature at s = 0, then the same at s = 1 (the slope
    terms scaled by H, the curvature terms by H^2). The value terms' derivatives
    are opposite (their sum is 1), so slopes[3] = -slopes[0] and is not used.
    Written as the driver writes it (isp_codegen/loop/c/driver.c).
    """
    s2 = s * s
    s3 = s2 * s
    basis = (1 + s3 * (-10 + s * (15 - 6 * s)),
             s + s3 * (-6 + s * (8 - 3 * s)),
             0.5 * s2 * (1 + s * (-3 + s * (3 - s))),
             s3 * (10 + s * (-15 + 6 * s)),
             s3 * (-4 + s * (7 - 3 * s)),
             0.5 * s3 * (1 + s * (-2 + s)))
    slopes = (s2 * (-30 + s * (60 - 30 * s)),
              1 + s2 * (-18 + s * (32 - 15 * s)),
              0.5 * s * (2 + s * (-9 + s * (12 - 5 * s))),
              s2 * (30 + s * (-60 + 30 * s)),
              s2 * (-12 + s * (28 - 15 * s)),
              0.5 * s2 * (3 + s * (-8 + 5 * s)))
    return basis, slopes
