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
that uses it (an unbalanced gimbal's; ``motion_knots(..., gravity=g)``), on the
same knots as the rates. A knot carries the specific force v at the base's
centre of motion and its first two time derivatives, interpolated by the same
quintic, and the lever arm r of O from that centre (in B, constant over a run);
the driver adds the swing of O about the centre, dw x r + w x (w x r), from the
interpolated w and dw (``motion.gravity.specific_force_from_attitude``). Where v
comes from is the motion's ``knot_values``: the sine's attitude, the boat's
attitude and heave, sway and surge, an IMU log's accelerometer (its spline:
exact), or gravity through the attitude integrated from the rates. Between knots
the error of f is below MOTION_RTOL of its peak, as for w and dw. A motion that
gives only ``specific_force(t, gravity)`` gets knots at every half step, with f
exact at each. A loop that does not use f gets zeros in its columns.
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
#: Rungs of the spacings' ladder per halving (see on_spacing_ladder): 8, rungs 9 % apart.
SPACING_LADDER = 8
#: Columns of a knot: w (3), dw (3), ddw (3); the specific force v at the centre of
#: motion (3), dv (3), ddv (3); the lever arm r of O from that centre (3).
KNOT_SIZE = 21
#: Where each group of columns starts (see Knots).
W_AT, DW_AT, DDW_AT, FORCE_AT, DFORCE_AT, DDFORCE_AT, LEVER_AT = range(0, KNOT_SIZE, 3)


@dataclass(frozen=True)
class Knots:
    """The base motion at increasing times ``t`` [s], shape (n,), n >= 2.

    ``values`` (n, KNOT_SIZE): w [rad/s], dw [rad/s^2], ddw [rad/s^3], each [p, q, r]
    in B; the specific force v at the base's centre of motion [m/s^2] and its first two
    time derivatives, each x, y, z of B; the lever arm r of O from that centre [m], in B.
    The specific force at O is f = v + dw x r + w x (w x r); its columns are zeros for a
    loop that does not use it.
    """

    t: np.ndarray
    values: np.ndarray


def knot_spacing(motion, step: float, gravity: float | None = None) -> float | None:
    """Spacing [s] of the motion's even grid of knots, or None when the knots are
    its own samples (``knot_times``) or every half step (a motion of rates only, or
    one that gives its specific force only at given instants, for a loop that uses it:
    ``gravity`` given and no ``knot_values``)."""
    if hasattr(motion, "knot_times") or (gravity is not None and not _has_knot_values(motion)):
        return None
    bandwidth = getattr(motion, "bandwidth", None)
    if bandwidth is None or not hasattr(motion, "rates_with_jerk"):
        return None
    spacing = MAX_KNOT_SPACING if bandwidth <= 0 else \
        min(MAX_KNOT_SPACING, 1.0 / (KNOTS_PER_RADIAN * bandwidth))
    spacing = on_spacing_ladder(spacing)
    return None if spacing <= step / 2 else spacing


def on_spacing_ladder(spacing: float) -> float:
    """The widest spacing of the ladder MAX_KNOT_SPACING 2^(-k / SPACING_LADDER) (k = 0,
    1, ...) at most ``spacing`` [s]: seas of nearly the same bandwidth (a sweep's seeds,
    within a few per cent) then share their knots' times, and their runs fly together in
    one batch with their motion interpolated at once (loop.batch), at most 9 % more knots
    than the bandwidth asks for."""
    rungs = math.ceil(SPACING_LADDER * math.log2(MAX_KNOT_SPACING / spacing) - 1e-9)
    return MAX_KNOT_SPACING * 2.0 ** (-max(rungs, 0) / SPACING_LADDER)


def _has_knot_values(motion) -> bool:
    return callable(getattr(motion, "knot_values", None))


def _own_samples(motion, gravity: float | None) -> bool:
    """Whether the knots are the motion's own samples (an IMU log's)."""
    return (hasattr(motion, "knot_times") and hasattr(motion, "rates_with_jerk")
            and (gravity is None or _has_knot_values(motion)))


def describe_knots(motion, step: float, gravity: float | None = None) -> dict:
    """Where the loop's motion comes from, for a run's metadata."""
    spacing = knot_spacing(motion, step, gravity)
    if spacing is not None:
        return {"knots": "even grid", "spacing_s": spacing, "rtol": MOTION_RTOL}
    if _own_samples(motion, gravity):
        return {"knots": "the log's samples (exact)"}
    return {"knots": "every half step (exact)", "spacing_s": step / 2}


def motion_knots(motion, first_step: int, n_steps: int, step: float,
                 gravity: float | None = None) -> Knots:
    """Knots that cover the steps ``first_step`` to ``first_step + n_steps`` of ``step`` [s].

    Knots lie on one global grid (an even one, the log's samples or the half
    steps), so the interpolated motion does not depend on how a run is cut into
    chunks. With ``gravity`` [m/s^2] (a loop that uses the specific force) the knots
    also carry it: from the motion's ``knot_values(t, gravity)`` (the knots' first 18
    columns) and ``lever_arm``, or, for a motion that gives only
    ``specific_force(t, gravity)`` (see ``motion.with_specific_force``), as f at every
    half step. Raises UserError when the motion is not finite there.
    """
    t_start, t_end = first_step * step, (first_step + n_steps) * step
    spacing = knot_spacing(motion, step, gravity)
    if _own_samples(motion, gravity):
        times = np.asarray(motion.knot_times(t_start, t_end), dtype=float)
    elif spacing is not None:
        first = max(math.floor(t_start / spacing) - 1, 0)
        last = math.ceil(t_end / spacing) + 1
        times = np.arange(first, last + 1) * spacing
    else:
        # The driver's own instants, computed as it computes them: (k + j/2) h.
        times = (first_step + 0.5 * np.arange(2 * n_steps + 1)) * step
    values = np.zeros((times.size, KNOT_SIZE))
    if gravity is not None and _has_knot_values(motion):
        values[:, :LEVER_AT] = motion.knot_values(times, gravity)
        lever_arm = getattr(motion, "lever_arm", None)
        if lever_arm is not None:
            values[:, LEVER_AT:] = np.asarray(lever_arm, dtype=float).reshape(3)
        return _checked(times, values)
    if gravity is not None:
        # First: a boat evaluates both at once and keeps the rates.
        values[:, FORCE_AT:DFORCE_AT] = motion.specific_force(times, gravity)
    if spacing is None and not _own_samples(motion, gravity):
        values[:, :DDW_AT] = np.hstack(motion.rates(times))
    else:
        values[:, :FORCE_AT] = np.hstack(motion.rates_with_jerk(times))
    return _checked(times, values)


def grid_knots(grid: np.ndarray, first_step: int, step: float) -> Knots:
    """Knots from the motion already evaluated at every half step: [w, dw], shape
    (2n + 1, 6), or [w, dw, specific_force], shape (2n + 1, 9)."""
    grid = np.asarray(grid, dtype=float)
    if grid.ndim != 2 or grid.shape[1] not in (6, 9):
        raise ValueError("a motion grid is (2n + 1, 6) [w, dw] or (2n + 1, 9) [w, dw, f]")
    times = (first_step + 0.5 * np.arange(grid.shape[0])) * step
    values = np.zeros((grid.shape[0], KNOT_SIZE))
    values[:, :DDW_AT] = grid[:, :6]
    if grid.shape[1] == 9:
        values[:, FORCE_AT:DFORCE_AT] = grid[:, 6:9]
    return Knots(times, values)


def _checked(times: np.ndarray, values: np.ndarray) -> Knots:
    values = np.ascontiguousarray(values, dtype=np.float64)
    if not np.all(np.isfinite(values[:, :FORCE_AT])):
        raise UserError("the base motion has non-finite rates")
    if not np.all(np.isfinite(values)):
        raise UserError("the base motion has a non-finite specific force (accelerometer)")
    return Knots(np.ascontiguousarray(times, dtype=np.float64), values)


def interpolate(knots: Knots, t: np.ndarray) -> np.ndarray:
    """[w, dw, f] at times ``t`` [s], shape (len(t), 9): the driver's interpolant, in NumPy.

    On [t_i, t_(i+1)], with H = t_(i+1) - t_i and s = (t - t_i) / H, each rate and
    each component of v is the quintic that matches its value and two derivatives at
    both ends; dw is the derivative of w's; f = v + dw x r + w x (w x r), r the lever
    arm of knot i.
    """
    t = np.atleast_1d(np.asarray(t, dtype=float))
    kt, kv = knots.t, knots.values
    i = np.clip(np.searchsorted(kt, t, side="right") - 1, 0, kt.size - 2)
    h = (kt[i + 1] - kt[i])[:, None]
    s = ((t - kt[i]) / (kt[i + 1] - kt[i]))[:, None]
    b, d = hermite_basis(s)

    def quintic(at: int) -> np.ndarray:
        y0, d0, a0 = kv[i, at:at + 3], kv[i, at + 3:at + 6], kv[i, at + 6:at + 9]
        y1, d1, a1 = kv[i + 1, at:at + 3], kv[i + 1, at + 3:at + 6], kv[i + 1, at + 6:at + 9]
        # At a knot every term but the knot's own is an exact zero: its values to the bit.
        return b[0] * y0 + b[3] * y1 + h * (b[1] * d0 + b[4] * d1 + h * (b[2] * a0 + b[5] * a1))

    y0, d0, a0 = kv[i, W_AT:DW_AT], kv[i, DW_AT:DDW_AT], kv[i, DDW_AT:FORCE_AT]
    y1, d1, a1 = kv[i + 1, W_AT:DW_AT], kv[i + 1, DW_AT:DDW_AT], kv[i + 1, DDW_AT:FORCE_AT]
    w = quintic(W_AT)
    dw = d[0] * (y0 - y1) * (1.0 / h) + d[1] * d0 + d[4] * d1 + h * (d[2] * a0 + d[5] * a1)
    r = kv[i, LEVER_AT:]
    f = quintic(FORCE_AT) + (np.cross(dw, r) + np.cross(w, np.cross(w, r)))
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
