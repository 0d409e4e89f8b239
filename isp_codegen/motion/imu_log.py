"""The ``csv:PATH`` motion: a measured IMU log of body rates, splined."""
from __future__ import annotations

import codecs
import csv
import hashlib
import math
import os
import re
import stat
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
        # The right-hand side is built in m's own rows, a block of samples at a time, and
        # solved there, so that a long log needs no array beside x, y, h and m but one
        # column (a log of ten million samples: 88 bytes a sample at the peak).
        m = np.zeros(y.shape, order="F")   # columns contiguous: solved in place
        for start in range(1, n - 1, _SPLINE_BLOCK):
            stop = min(start + _SPLINE_BLOCK, n - 1)
            slope = np.diff(y[start - 1:stop + 1], axis=0) / h[start - 1:stop, None]
            m[start:stop] = 6 * np.diff(slope, axis=0)
        if n > 2:
            diag = 2 * (h[:-1] + h[1:])
            off = h[1:-1].copy()
            del h   # the intervals are x's differences again where needed (_locate)
            _solve_symmetric_tridiagonal(diag, off, m[1:-1])
        self.x, self.y, self.m = x, y, m

    def _locate(self, t: np.ndarray):
        i = np.clip(np.searchsorted(self.x, t, side="right") - 1, 0, self.x.size - 2)
        return i, (t - self.x[i])[:, None], (self.x[i + 1] - self.x[i])[:, None]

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


#: Samples a block of the spline's right-hand side holds (a few MB of temporaries).
_SPLINE_BLOCK = 2**16


def _solve_symmetric_tridiagonal(diag: np.ndarray, off: np.ndarray, rhs: np.ndarray) -> None:
    """Solve the symmetric positive definite tridiagonal system (``diag``, ``off``) for
    each column of ``rhs`` (n, m), in place: LAPACK's dpttrf / dpttrs (a log of ten
    million samples in a second, where a loop in Python took minutes)."""
    from scipy.linalg.lapack import dpttrf, dpttrs

    if diag.size == 1:  # one unknown (LAPACK's wrappers want a non-empty off-diagonal)
        rhs /= diag[0]
        return
    d, e, info = dpttrf(diag, off, overwrite_d=True, overwrite_e=True)
    if info != 0:  # pragma: no cover - the system is diagonally dominant
        raise ValueError(f"the spline's system is singular (LAPACK info {info})")
    for column in range(rhs.shape[1]):
        x, info = dpttrs(d, e, rhs[:, column], overwrite_b=True)
        if not np.shares_memory(x, rhs):  # pragma: no cover - a copy was made
            rhs[:, column] = x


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
        t, rates, accel, self._columns, self._sha256 = _read_log(self.path)
        self.t0 = float(t[0])
        self.samples = int(t.size)
        self.end_time = float(t[-1] - t[0])
        #: the median spacing of the samples [s]
        self.sample_interval = float(np.median(np.diff(t)))
        t -= self.t0   # t is the log's own copy: from the first sample, in place
        self._spline = NaturalCubicSpline(t, rates)
        self._accel = None if accel is None else NaturalCubicSpline(t, accel)
        self._gravity: dict[float, GravityFromRates] = {}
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


#: A number as a log may write it: C-locale decimal, ASCII digits only, a point as the
#: decimal mark (``0,05`` is two cells, ``1_0`` and other scripts' digits are refused).
_NUMBER = r"[+-]?(?:[0-9]+\.?[0-9]*|\.[0-9]+)(?:[eE][+-]?[0-9]+)?"
_NUMBER_CELL = re.compile(rf"[ \t]*{_NUMBER}[ \t]*")
#: A character no C-locale number nor a comma or a line break has.
_NOT_NUMERIC = re.compile(r"[^0-9.eE+\-,\n]")
_NOT_FINITE = re.compile(r"[ \t]*[+-]?(?:nan|inf|infinity)[ \t]*", re.IGNORECASE)
#: Bytes read at a time: the memory a log's text takes, whatever its length.
READ_BLOCK_BYTES = 4 * 2**20
#: Largest log read [bytes]; its samples (32 bytes each) and spline are what stay.
MAX_LOG_BYTES = 8 * 2**30
_BOM = "\ufeff"


class _LogReader:
    """One pass over a log's bytes: hashed as read, decoded, split into lines, the data
    lines of a block checked by one regular expression and converted by NumPy (a line
    the fast check does not take is read alone, for its comment or its error)."""

    def __init__(self, path: Path):
        self.path = path
        self.sha256 = hashlib.sha256()
        self.header: list[str] | None = None
        self.header_line = 0
        self.line = 0
        self.blocks: list[np.ndarray] = []
        self.rows = 0
        self.keys: tuple[str, ...] = ()
        self.where: dict[str, tuple[int, float, str]] = {}

    def fail(self, line: int, problem: str):
        raise UserError(f"{self.path}: line {line}{problem}")

    def read(self) -> None:
        decoder = codecs.getincrementaldecoder("utf-8")()
        offset = 0
        rest = ""
        first = True
        try:
            with open(self.path, "rb") as handle:
                mode = os.fstat(handle.fileno()).st_mode
                if stat.S_ISDIR(mode):
                    raise UserError(f"{self.path}: is a folder, not an IMU log")
                if not (stat.S_ISREG(mode) or stat.S_ISFIFO(mode)):
                    raise UserError(f"{self.path}: not a regular file (a device or socket), "
                                    f"not an IMU log")
                while True:
                    raw = handle.read(READ_BLOCK_BYTES)
                    self.sha256.update(raw)
                    try:
                        text = decoder.decode(raw, final=not raw)
                    except UnicodeDecodeError as exc:
                        raise UserError(f"{self.path}: not UTF-8 text (byte "
                                        f"{offset + exc.start}): save it as UTF-8") from None
                    offset += len(raw)
                    if offset > MAX_LOG_BYTES:
                        raise UserError(f"{self.path}: larger than {MAX_LOG_BYTES / 2**30:g} "
                                        f"GiB, too large a log")
                    if first and text:
                        text = text[1:] if text.startswith(_BOM) else text
                        first = False
                    text = rest + text
                    if not raw:
                        if text:
                            self._lines(text + "\n")
                        break
                    cut = text.rfind("\n") + 1
                    rest = text[cut:]
                    if cut:
                        self._lines(text[:cut])
        except FileNotFoundError:
            raise UserError(f"{self.path}: no such file") from None
        except IsADirectoryError:
            raise UserError(f"{self.path}: is a folder, not an IMU log") from None
        except OSError as exc:
            raise UserError(f"{self.path}: cannot read: {exc.strerror or exc}") from None

    def _lines(self, text: str) -> None:
        """Whole lines (each ending in a newline)."""
        if self.header is None:
            while text and self.header is None:
                end = text.index("\n") + 1
                self._one_line(text[:end])
                text = text[end:]
            if not text:
                return
        values = self._fast_block(text)
        if values is not None:
            self._add(values, self.line + 1)
            self.line += values.shape[0]
            return
        rows, lines = [], []
        for line in text.splitlines(keepends=True):
            row = self._one_line(line)
            if row is not None:
                rows.append(row)
                lines.append(self.line)
        if rows:
            self._append(np.array(rows), np.array(lines))

    def _fast_block(self, text: str) -> np.ndarray | None:
        """The block's cells as numbers (lines, width) when every line holds exactly the
        header's count of cells, each a C-locale number (only the characters of one,
        and Python's float reads it); None when a line needs reading alone."""
        text = text.replace("\r\n", "\n")
        if _NOT_NUMERIC.search(text):
            return None
        lines = text.split("\n")
        lines.pop()  # the text ends with a newline
        commas = self.width - 1
        if not all(line.count(",") == commas for line in lines):
            return None
        try:
            values = np.array(",".join(lines).split(","), dtype=float)
        except ValueError:  # an empty cell, "1.2.3", "1e": read alone, for its message
            return None
        return values.reshape(len(lines), self.width)

    def _one_line(self, line: str) -> list[float] | None:
        """The samples of one line (scaled), None for a comment, blank or the header."""
        self.line += 1
        number = self.line
        if not line.strip() or line.lstrip().startswith("#"):
            return None
        try:
            cells = next(csv.reader([line]))
        except (csv.Error, StopIteration) as exc:
            self.fail(number, f": not a CSV line: {exc}")
        if not any(c.strip() for c in cells) or cells[0].lstrip().startswith("#"):
            return None
        if self.header is None:
            self._set_header(cells, number)
            return None
        if len(cells) > self.width:
            self.fail(number, f": {len(cells)} cells, the header (line {self.header_line}) "
                      f"has {self.width}")
        row = []
        for key in self.keys:
            index, scale, label = self.where[key]
            if index >= len(cells):
                self.fail(number, f": no value in column {label!r}")
            cell = cells[index]
            if not _NUMBER_CELL.fullmatch(cell):
                if _NOT_FINITE.fullmatch(cell):
                    self.fail(number, f", column {label!r}: {cell.strip()} is not a finite "
                              f"number")
                self.fail(number, f", column {label!r}: {cell.strip()!r} is not a number "
                          f"(digits 0-9, a point as the decimal mark)")
            row.append(float(cell) * scale)
        return row

    def _set_header(self, cells: list[str], number: int) -> None:
        where: dict[str, tuple[int, float, str]] = {}
        for index, cell in enumerate(cells):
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
                self.fail(number, f", column {index + 1} ({cell.strip()!r}): unknown unit "
                          f"{unit!r} (use {', '.join(u for u in units if u)})")
            if key in where:
                self.fail(number, f": column {key} appears twice")
            where[key] = (index, units[unit], cell.strip())
        missing = [key for key in ("t", "p", "q", "r") if key not in where]
        if missing:
            self.fail(number, f": missing column{'s' if len(missing) > 1 else ''} "
                      f"{', '.join(missing)} (the header needs t, p, q, r)")
        accel = [key for key in _ACCEL_KEYS if key in where]
        if accel and len(accel) < 3:
            absent = [key for key in _ACCEL_KEYS if key not in where]
            warnings.warn(f"{self.path}: line {number}: column{'s' if len(accel) > 1 else ''} "
                          f"{', '.join(accel)} without {', '.join(absent)}: not an "
                          f"accelerometer, ignored (the specific force comes from gravity "
                          f"through the rates)", RuntimeWarning, stacklevel=4)
            accel = []
        self.header, self.header_line, self.where = cells, number, where
        self.keys = ("t", *_RATE_KEYS, *accel)
        self.width = len(cells)
        self._columns = [where[key][0] for key in self.keys]
        self._scales = np.array([where[key][1] for key in self.keys])

    def _add(self, values: np.ndarray, first_line: int) -> None:
        """A block of whole data lines, every cell a number: the log's columns, scaled."""
        self._append(values[:, self._columns] * self._scales, first_line)

    def _append(self, rows: np.ndarray, lines: int | np.ndarray) -> None:
        """Samples and their lines: the first of a block of consecutive lines, or each."""
        bad = ~np.isfinite(rows)
        if np.any(bad):
            k, j = (int(i[0]) for i in np.nonzero(bad))
            self.fail(_line(lines, k), f", column {self.where[self.keys[j]][2]!r}: beyond "
                      f"the range of a double")
        limits = np.array([_LIMITS[key[0] if key != "t" else "t"] for key in self.keys])
        beyond = np.abs(rows) > limits
        if np.any(beyond):
            k, j = (int(i[0]) for i in np.nonzero(beyond))
            key = self.keys[j]
            self.fail(_line(lines, k), f", column {self.where[key][2]!r}: {rows[k, j]:g} "
                      f"{_LIMIT_UNITS[key[0] if key != 't' else 't']} is beyond any "
                      f"{_LIMIT_WHAT[key[0] if key != 't' else 't']} "
                      f"(at most {limits[j]:g} in magnitude)")
        self.blocks.append((rows, lines))
        self.rows += rows.shape[0]

    def data(self) -> tuple[np.ndarray, np.ndarray, np.ndarray | None,
                            list[tuple[int, int | np.ndarray]]]:
        """The samples: times, rates (n, 3), the accelerometer (n, 3) or None, and where
        each block of them starts with its lines (for the messages)."""
        if self.header is None:
            raise UserError(f"{self.path}: empty log (no header line with t, p, q, r)")
        t = np.empty(self.rows)
        rates = np.empty((self.rows, 3))
        accel = np.empty((self.rows, 3)) if len(self.keys) > 4 else None
        k = 0
        starts = []
        self.blocks.reverse()
        while self.blocks:  # each block freed once copied: the samples are held once
            rows, lines = self.blocks.pop()
            end = k + rows.shape[0]
            t[k:end], rates[k:end] = rows[:, 0], rows[:, 1:4]
            if accel is not None:
                accel[k:end] = rows[:, 4:7]
            starts.append((k, lines))
            k = end
        return t, rates, accel, starts


#: What a log's values may be at most, in magnitude, in SI units: a gyro reads some
#: 35 rad/s (2000 deg/s) at full scale, the fastest 100; an accelerometer some 16 g,
#: shock sensors 1000 g; time 1e9 s (32 years).
_LIMITS = {"t": 1e9, "p": 1e3, "q": 1e3, "r": 1e3, "a": 1e4}
_LIMIT_UNITS = {"t": "s", "p": "rad/s", "q": "rad/s", "r": "rad/s", "a": "m/s^2"}
_LIMIT_WHAT = {"t": "log's time", "p": "gyro's rate", "q": "gyro's rate", "r": "gyro's rate",
               "a": "accelerometer's reading"}


def _line(lines: int | np.ndarray, k: int) -> int:
    return lines + k if isinstance(lines, int) else int(lines[k])


def _line_of(starts: list[tuple[int, int | np.ndarray]], k: int) -> int:
    """The file's line of sample ``k``."""
    for first_sample, lines in reversed(starts):
        if k >= first_sample:
            return _line(lines, k - first_sample)
    return 0


def _read_log(path: Path) -> tuple[np.ndarray, np.ndarray, np.ndarray | None, dict[str, str],
                                   str]:
    """The log's times, rates, accelerometer (or None), columns, and the SHA-256 of the
    bytes read (one pass: a log from a pipe is read once)."""
    reader = _LogReader(path)
    reader.read()
    t, rates, accel, starts = reader.data()
    if t.size < MIN_LOG_SAMPLES:
        raise UserError(f"{path}: too short a log: {t.size} samples, "
                        f"at least {MIN_LOG_SAMPLES} needed")
    steps = np.diff(t)
    if np.any(steps <= 0):
        k = int(np.flatnonzero(steps <= 0)[0])
        number = _line_of(starts, k + 1)
        verb = "repeats" if steps[k] == 0 else "goes backwards"
        raise UserError(f"{path}: line {number}: time {verb} ({t[k + 1]:g} s after "
                        f"{t[k]:g} s); it must strictly increase")
    del steps
    columns = {key: reader.where[key][2] for key in reader.keys}
    return t, rates, accel, columns, reader.sha256.hexdigest()
