"""The ``csv:PATH`` motion: a measured IMU log of body rates, splined."""
from __future__ import annotations

import csv
import hashlib
import math
import re
import warnings
from pathlib import Path
from typing import Any

import numpy as np

from ..errors import UserError
from .attitude import _times
from .gravity import GravityFromRates

#: Fewest samples a log may have (a cubic spline needs four to be a cubic).
MIN_LOG_SAMPLES = 4


class NaturalCubicSpline:
    """Natural cubic spline through (x_i, y_i), column by column (numpy only).

    Twice continuously differentiable; the second derivative is zero at both
    ends. Outside [x_0, x_n] it continues the end polynomials (callers refuse
    times outside the log).

    Parameters
    ----------
    x : ndarray, shape (n,)
        Strictly increasing knots, n >= 3.
    y : ndarray, shape (n, m)
        Values at the knots.
    """

    def __init__(self, x: np.ndarray, y: np.ndarray):
        x = np.asarray(x, dtype=float)
        y = np.asarray(y, dtype=float).reshape(x.size, -1)
        h = np.diff(x)
        n = x.size
        # Tridiagonal system for the interior second derivatives M_1..M_{n-2}:
        # h_{i-1} M_{i-1} + 2 (h_{i-1} + h_i) M_i + h_i M_{i+1} = 6 (slope_i - slope_{i-1}).
        slope = np.diff(y, axis=0) / h[:, None]
        m = np.zeros_like(y)
        if n > 2:
            rhs = 6 * np.diff(slope, axis=0)
            diag = 2 * (h[:-1] + h[1:])
            off = h[1:-1]
            m[1:-1] = _solve_tridiagonal(off, diag, off, rhs)
        self.x, self.y, self.h, self.m = x, y, h, m

    def _locate(self, t: np.ndarray):
        i = np.clip(np.searchsorted(self.x, t, side="right") - 1, 0, self.x.size - 2)
        return i, (t - self.x[i])[:, None], self.h[i][:, None]

    def __call__(self, t: np.ndarray, derivative: int = 0) -> np.ndarray:
        """Values (derivative 0), first (1) or second derivatives (2) at ``t``, shape (len(t), m)."""
        i, d, h = self._locate(np.asarray(t, dtype=float))
        y0, y1, m0, m1 = self.y[i], self.y[i + 1], self.m[i], self.m[i + 1]
        b = (y1 - y0) / h - h * (2 * m0 + m1) / 6     # first derivative at x_i
        if derivative == 0:
            return y0 + d * (b + d * (m0 / 2 + d * (m1 - m0) / (6 * h)))
        if derivative == 1:
            return b + d * (m0 + d * (m1 - m0) / (2 * h))
        if derivative == 2:
            return m0 + d * (m1 - m0) / h
        raise ValueError("derivative must be 0, 1 or 2")


def _solve_tridiagonal(lower: np.ndarray, diag: np.ndarray, upper: np.ndarray,
                       rhs: np.ndarray) -> np.ndarray:
    """Thomas algorithm for a diagonally dominant tridiagonal system, rhs (n, m)."""
    n = diag.size
    c = np.empty(n)
    d = np.empty_like(rhs)
    c[0] = upper[0] / diag[0] if n > 1 else 0.0
    d[0] = rhs[0] / diag[0]
    for i in range(1, n):
        denom = diag[i] - lower[i - 1] * c[i - 1]
        c[i] = upper[i] / denom if i < n - 1 else 0.0
        d[i] = (rhs[i] - lower[i - 1] * d[i - 1]) / denom
    for i in range(n - 2, -1, -1):
        d[i] -= c[i] * d[i + 1]
    return d


#: A header cell: a name, then optionally a unit as "[unit]", "(unit)" or "_unit".
_HEADER = re.compile(r"^\s*([A-Za-z]+)\s*(?:[\[(]\s*([^\])]*?)\s*[\])]|_(.+))?\s*$")
_RATE_UNITS = {"": 1.0, "rad/s": 1.0, "rad_s": 1.0, "rads": 1.0,
               "deg/s": math.pi / 180, "deg_s": math.pi / 180, "dps": math.pi / 180}
_TIME_UNITS = {"": 1.0, "s": 1.0, "ms": 1e-3}
#: Accelerometer units; "g" is standard gravity, 9.80665 m/s^2 (ISO 80000-3).
STANDARD_GRAVITY = 9.80665
_ACCEL_UNITS = {"": 1.0, "m/s^2": 1.0, "m/s2": 1.0, "m_s2": 1.0, "m_s^2": 1.0, "mps2": 1.0,
                "g": STANDARD_GRAVITY}
_TIME_NAMES = ("t", "time")
_RATE_KEYS = ("p", "q", "r")
_ACCEL_KEYS = ("ax", "ay", "az")


def _parse_header(cell: str) -> tuple[str, str] | None:
    match = _HEADER.match(cell)
    if not match:
        return None
    name, unit = match.group(1).lower(), (match.group(2) or match.group(3) or "").lower()
    return name, unit.replace(" ", "")


class CsvMotion:
    """Body rates from an IMU log: columns t, p, q, r, interpolated by a cubic spline.

    File format (comma-separated, UTF-8):

    - Lines that begin with ``#`` and blank lines are ignored.
    - The first other line is the header. It must name the columns ``t`` (or
      ``time``), ``p``, ``q``, ``r`` (case does not matter, any order, other
      columns are ignored). A unit may follow a name as ``p [deg/s]``,
      ``p (deg/s)`` or ``p_deg_s``: rates in ``rad/s`` (the default, also
      ``rad_s``) or ``deg/s`` (also ``deg_s``, ``dps``); time in ``s`` (default)
      or ``ms``.
    - Optionally the accelerometer: all three of ``ax``, ``ay``, ``az`` (one or
      two of them are not an accelerometer: ignored, with a warning), the
      specific force a - g along x, y, z of B (at rest and level: 0, 0, -g), in
      ``m/s^2`` (the default, also ``m/s2``, ``m_s2``, ``mps2``) or ``g``
      (9.80665 m/s^2), e.g. ``az [g]``. The IMU is taken to sit at O, the
      gimbal's centre (move its readings there first if it does not).
    - Every other line holds finite numbers; time strictly increasing.
    - At least :data:`MIN_LOG_SAMPLES` samples.

    The rates are gyro readings of the base: p, q, r about x, y, z of B (forward,
    starboard, down for a boat), in B. Simulation time 0 is the log's first
    time; :attr:`end_time` is the log's length. Between samples a natural cubic
    spline interpolates each rate, and dw is that spline's derivative, so the
    two are consistent. The log's attitude is not known: :meth:`attitude`
    returns ``None``.

    The specific force at O (:meth:`specific_force`) is the accelerometer's,
    splined like the rates, when the log has it; without it, gravity alone,
    through the attitude integrated from the rates with the base level at the
    log's first sample (:class:`.gravity.GravityFromRates`): the heave, sway and
    surge of the base are then unknown and left out.
    A run may last up to one sample interval (the log's median) past the last
    sample: a log of 120000 samples at 200 Hz lasts 599.995 s and still flies
    ``--duration 600``. Over that last bit the spline continues its end
    polynomial, and :meth:`describe` records how long (``extrapolated_s``).

    Parameters
    ----------
    path : Path
        The CSV file.

    Raises
    ------
    UserError
        Unreadable file, a missing column, a bad number, NaN or infinity, time
        not strictly increasing, too few samples; the message names the file and
        the line or column.
    """

    name = "csv"

    def __init__(self, path: Path):
        self.path = Path(path)
        t, rates, accel, self._columns = _read_log(self.path)
        self.t0 = float(t[0])
        self.samples = int(t.size)
        self.end_time = float(t[-1] - t[0])
        #: the median spacing of the samples [s]
        self.sample_interval = float(np.median(np.diff(t)))
        self._spline = NaturalCubicSpline(t - t[0], rates)
        self._accel = None if accel is None else NaturalCubicSpline(t - t[0], accel)
        self._gravity: dict[float, GravityFromRates] = {}
        self._sha256 = hashlib.sha256(self.path.read_bytes()).hexdigest()
        self._duration: float | None = None

    def rates(self, t: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Body rates [p, q, r] of B in B [rad/s] and their derivatives, shape (n, 3).

        ``t`` [s] counts from the log's first sample.
        """
        t = _times(t)
        return self._spline(t), self._spline(t, derivative=1)

    def rates_with_jerk(self, t: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """w [rad/s], dw [rad/s^2] and ddw [rad/s^3] of the spline, each shape (n, 3)."""
        t = _times(t)
        return self._spline(t), self._spline(t, derivative=1), self._spline(t, derivative=2)

    def knot_times(self, t_start: float, t_end: float) -> np.ndarray:
        """The log's own sample times [s] from the last one at or before ``t_start`` to
        the first one at or after ``t_end`` (within the log).

        Between two samples the spline is one cubic, which a quintic Hermite
        interpolant through its values and two derivatives at the samples
        reproduces exactly (see :mod:`isp_codegen.motion.knots`).
        """
        x = self._spline.x
        first = max(int(np.searchsorted(x, t_start, side="right")) - 1, 0)
        last = min(int(np.searchsorted(x, t_end, side="left")), x.size - 1)
        return x[first:max(last, first + 1) + 1]

    def attitude(self, t: np.ndarray) -> None:
        """Not known from rates alone."""
        return None

    @property
    def has_accelerometer(self) -> bool:
        return self._accel is not None

    def specific_force(self, t: np.ndarray, gravity: float) -> np.ndarray:
        """a - g at O in B [m/s^2], shape (n, 3): the accelerometer's, else gravity
        through the attitude integrated from the rates (level at t = 0), |g| = ``gravity``."""
        t = _times(t)
        if self._accel is not None:
            return self._accel(t)
        return self._gravity_from_rates(gravity)(t)

    def knot_values(self, t: np.ndarray, gravity: float) -> np.ndarray:
        """[w, dw, ddw, f, df, ddf] at t [s], shape (n, 18): the rates' spline and its two
        derivatives, and the specific force (:meth:`specific_force`) with its two: the
        accelerometer's spline's, else those of gravity through the integrated rates
        (``GravityFromRates.with_derivatives``). The IMU is at O: no lever arm."""
        t = _times(t)
        w, dw, ddw = self.rates_with_jerk(t)
        if self._accel is not None:
            force = [self._accel(t, derivative=k) for k in range(3)]
        else:
            force = [self._gravity_from_rates(gravity).with_derivatives(t, w, dw)]
        return np.hstack([w, dw, ddw, *force])

    def _gravity_from_rates(self, gravity: float) -> GravityFromRates:
        if gravity not in self._gravity:
            self._gravity[gravity] = GravityFromRates(self.rates, gravity)
        return self._gravity[gravity]

    def require(self, duration: float) -> None:
        """UserError when the log ends more than one sample interval before ``duration`` [s]."""
        if duration > (self.end_time + self.sample_interval) * (1 + 1e-12):
            raise UserError(f"{self.path}: the log lasts {self.end_time:g} s (samples every "
                            f"{self.sample_interval:g} s), shorter than the requested duration "
                            f"{duration:g} s")
        self._duration = float(duration)

    def describe(self) -> dict[str, Any]:
        """The log: path, SHA-256 of its bytes (what a record checks), samples, times [s]."""
        extrapolated = max(0.0, (self._duration or 0.0) - self.end_time)
        return {"name": self.name, "path": str(self.path), "sha256": self._sha256,
                "samples": self.samples, "t0": self.t0, "end_time": self.end_time,
                "sample_interval": self.sample_interval,
                "extrapolated_s": extrapolated, "columns": self._columns}


def _read_log(path: Path) -> tuple[np.ndarray, np.ndarray, np.ndarray | None, dict[str, str]]:
    try:
        with path.open(newline="", encoding="utf-8") as handle:
            rows = [(number, row) for number, row in enumerate(csv.reader(handle), start=1)]
    except FileNotFoundError:
        raise UserError(f"{path}: no such file") from None
    except (OSError, UnicodeDecodeError) as exc:
        raise UserError(f"{path}: cannot read: {exc}") from None
    except csv.Error as exc:
        raise UserError(f"{path}: not a CSV file: {exc}") from None
    rows = [(n, row) for n, row in rows
            if row and any(c.strip() for c in row) and not row[0].lstrip().startswith("#")]
    if not rows:
        raise UserError(f"{path}: empty log (no header line with t, p, q, r)")
    header_line, header = rows[0]
    where: dict[str, tuple[int, float, str]] = {}
    for index, cell in enumerate(header):
        parsed = _parse_header(cell)
        if parsed is None:
            continue
        name, unit = parsed
        key = "t" if name in _TIME_NAMES else name
        if key not in ("t", *_RATE_KEYS, *_ACCEL_KEYS):
            continue
        units = _TIME_UNITS if key == "t" else (_ACCEL_UNITS if key in _ACCEL_KEYS
                                                 else _RATE_UNITS)
        if unit not in units:
            raise UserError(f"{path}: line {header_line}, column {index + 1} ({cell.strip()!r}): "
                            f"unknown unit {unit!r} (use {', '.join(u for u in units if u)})")
        if key in where:
            raise UserError(f"{path}: line {header_line}: column {key} appears twice")
        where[key] = (index, units[unit], cell.strip())
    missing = [key for key in ("t", "p", "q", "r") if key not in where]
    if missing:
        raise UserError(f"{path}: line {header_line}: missing column{'s' if len(missing) > 1 else ''} "
                        f"{', '.join(missing)} (the header needs t, p, q, r)")
    accel = [key for key in _ACCEL_KEYS if key in where]
    if accel and len(accel) < 3:
        absent = [key for key in _ACCEL_KEYS if key not in where]
        warnings.warn(f"{path}: line {header_line}: column{'s' if len(accel) > 1 else ''} "
                      f"{', '.join(accel)} without {', '.join(absent)}: not an accelerometer, "
                      f"ignored (the specific force comes from gravity through the rates)",
                      RuntimeWarning, stacklevel=3)
        accel = []
    keys = ("t", *_RATE_KEYS, *accel)
    data = np.empty((len(rows) - 1, len(keys)))
    for k, (number, row) in enumerate(rows[1:]):
        for j, key in enumerate(keys):
            index, scale, label = where[key]
            if index >= len(row):
                raise UserError(f"{path}: line {number}: no value in column {label!r}")
            try:
                value = float(row[index])
            except ValueError:
                raise UserError(f"{path}: line {number}, column {label!r}: "
                                f"{row[index].strip()!r} is not a number") from None
            if not math.isfinite(value):
                raise UserError(f"{path}: line {number}, column {label!r}: "
                                f"{row[index].strip()} is not a finite number")
            data[k, j] = value * scale
    if data.shape[0] < MIN_LOG_SAMPLES:
        raise UserError(f"{path}: too short a log: {data.shape[0]} samples, "
                        f"at least {MIN_LOG_SAMPLES} needed")
    steps = np.diff(data[:, 0])
    if np.any(steps <= 0):
        k = int(np.flatnonzero(steps <= 0)[0])
        number = rows[k + 2][0]
        verb = "repeats" if steps[k] == 0 else "goes backwards"
        raise UserError(f"{path}: line {number}: time {verb} ({data[k + 1, 0]:g} s after "
                        f"{data[k, 0]:g} s); it must strictly increase")
    columns = {key: where[key][2] for key in keys}
    return data[:, 0], data[:, 1:4], (data[:, 4:7] if accel else None), columns
