"""Base motions: the boat's body rates w = [p, q, r] in B and their derivatives dw.

A motion is any object with

- ``name: str``
- ``rates(t) -> (w, dw)``: body rates of B, in B [rad/s] and their time
  derivatives [rad/s^2], each shape (n, 3), at the times ``t`` [s], shape (n,);
  vectorized, any times in [0, end_time] in any order.
- ``attitude(t) -> ndarray (n, 3) | None``: the base's ZYX Euler angles
  [roll, pitch, yaw] = [phi, theta, psi] [rad] relative to the inertial frame,
  where known (``None`` for a log of rates only).
- ``end_time: float | None``: the last time the motion is defined at [s]
  (``None``: forever).
- ``describe() -> dict``: JSON-able parameters, for the run's metadata.

:func:`motion_from_spec` turns ``"sine"``, ``"boat"`` or ``"csv:PATH"`` into one.

The attitude motions (sine, boat) give angles and their first two time
derivatives analytically; body rates follow from the ZYX kinematic relation
(:func:`body_rates_from_euler`), so that w integrates back to the attitude
exactly, and dw is the exact derivative of w.
"""
from __future__ import annotations

import csv
import math
import re
from dataclasses import asdict
from pathlib import Path
from typing import TYPE_CHECKING, Any, Protocol, runtime_checkable

import numpy as np

from .errors import UserError
from .files import json_safe

if TYPE_CHECKING:
    from .config import BoatSettings, Config, SineSettings

#: Standard gravity [m/s^2], deep-water dispersion k = omega^2 / g.
GRAVITY = 9.80665
#: Evaluate sums of harmonics in blocks of this many times: (block, harmonics)
#: complex arrays stay a few MB even when the caller asks for a million times.
_BLOCK = 4096
#: Times this close to an even grid [s] count as on it: the phase error w * tol
#: (w < 10 rad/s) stays below 1e-11 rad, far under the integrator's error.
_UNIFORM_TOL = 1e-12
#: Fewest samples a log may have (a cubic spline needs four to be a cubic).
MIN_LOG_SAMPLES = 4


@runtime_checkable
class Motion(Protocol):
    """What the simulator needs from a base motion (see the module docstring)."""

    name: str
    end_time: float | None

    def rates(self, t: np.ndarray) -> tuple[np.ndarray, np.ndarray]: ...

    def attitude(self, t: np.ndarray) -> np.ndarray | None: ...

    def describe(self) -> dict[str, Any]: ...


# --- Euler angles -> body rates --------------------------------------------------------

def body_rates_from_euler(angles: np.ndarray, dangles: np.ndarray,
                          ddangles: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Body rates of B, in B, and their derivatives from ZYX Euler angles.

    With B = Rz(psi) Ry(theta) Rx(phi) relative to the inertial frame::

        p = dphi - s_theta dpsi
        q = c_phi dtheta + s_phi c_theta dpsi
        r = -s_phi dtheta + c_phi c_theta dpsi

    and dw is the exact time derivative of these.

    Parameters
    ----------
    angles, dangles, ddangles : ndarray, shape (n, 3)
        [phi, theta, psi] [rad], their rates [rad/s] and accelerations [rad/s^2].

    Returns
    -------
    w, dw : ndarray, shape (n, 3)
        [p, q, r] [rad/s] and [dp, dq, dr] [rad/s^2].
    """
    phi, theta = angles[:, 0], angles[:, 1]
    dphi, dtheta, dpsi = dangles.T
    ddphi, ddtheta, ddpsi = ddangles.T
    sf, cf, st, ct = np.sin(phi), np.cos(phi), np.sin(theta), np.cos(theta)
    w = np.column_stack([
        dphi - st * dpsi,
        cf * dtheta + sf * ct * dpsi,
        -sf * dtheta + cf * ct * dpsi,
    ])
    dw = np.column_stack([
        ddphi - ct * dtheta * dpsi - st * ddpsi,
        -sf * dphi * dtheta + cf * ddtheta
        + (cf * dphi * ct - sf * st * dtheta) * dpsi + sf * ct * ddpsi,
        -cf * dphi * dtheta - sf * ddtheta
        + (-sf * dphi * ct - cf * st * dtheta) * dpsi + cf * ct * ddpsi,
    ])
    return w, dw


def _times(t: np.ndarray) -> np.ndarray:
    t = np.asarray(t, dtype=float)
    return t.reshape(-1) if t.ndim != 1 else t


class _AttitudeMotion:
    """A motion given by its attitude and its first two derivatives, analytically."""

    name = "attitude"
    end_time: float | None = None

    def _euler(self, t: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        raise NotImplementedError

    def rates(self, t: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Body rates [p, q, r] of B in B [rad/s] and their derivatives, shape (n, 3)."""
        return body_rates_from_euler(*self._euler(_times(t)))

    def attitude(self, t: np.ndarray) -> np.ndarray:
        """Base ZYX Euler angles [roll, pitch, yaw] [rad], shape (n, 3)."""
        return self._euler(_times(t))[0]

    def euler_rates(self, t: np.ndarray) -> np.ndarray:
        """Time derivatives of the Euler angles [rad/s], shape (n, 3) (not body rates)."""
        return self._euler(_times(t))[1]


# --- sine ------------------------------------------------------------------------------

class SineMotion(_AttitudeMotion):
    """Each base Euler angle a sinusoid: angle_i = A_i sin(2 pi f_i t + phase_i).

    Parameters
    ----------
    settings : SineSettings
        ``amplitude_deg`` [deg], ``frequency`` [Hz], ``phase_deg`` [deg], per axis
        [roll, pitch, yaw]. Defaults: 5 deg at 0.2 Hz, 3 deg at 0.15 Hz, 2 deg at 0.1 Hz.
    """

    name = "sine"

    def __init__(self, settings: SineSettings | None = None):
        if settings is None:
            from .config import SineSettings
            settings = SineSettings()
        self.settings = settings
        self._amplitude = np.radians(settings.amplitude_deg)
        self._omega = 2 * np.pi * np.asarray(settings.frequency, dtype=float)
        self._phase = np.radians(settings.phase_deg)

    def _euler(self, t):
        arg = np.outer(t, self._omega) + self._phase
        s, c = np.sin(arg), np.cos(arg)
        a, w = self._amplitude, self._omega
        return a * s, a * w * c, -a * w ** 2 * s

    def describe(self) -> dict[str, Any]:
        return {"name": self.name, **json_safe(asdict(self.settings))}


# --- boat ------------------------------------------------------------------------------

def wave_spectrum(omega: np.ndarray, hs: float, tp: float, kind: str = "jonswap",
                  peak_enhancement: float = 3.3) -> np.ndarray:
    """One-sided wave elevation spectrum S(omega) [m^2 s/rad].

    Pierson-Moskowitz in its two-parameter (Bretschneider / ITTC) form,
    S = 5/16 Hs^2 wp^4 / w^5 exp(-5/4 (wp/w)^4), times gamma^r for JONSWAP with
    r = exp(-(w - wp)^2 / (2 sigma^2 wp^2)), sigma 0.07 below the peak and 0.09
    above. The JONSWAP form is not renormalized here; :class:`BoatMotion` scales
    its realization to the variance (Hs/4)^2 anyway.

    Parameters
    ----------
    omega : ndarray
        Wave frequencies [rad/s], positive.
    hs, tp : float
        Significant wave height [m] and peak period [s].
    """
    omega = np.asarray(omega, dtype=float)
    wp = 2 * np.pi / tp
    s = 5.0 / 16.0 * hs ** 2 * wp ** 4 / omega ** 5 * np.exp(-1.25 * (wp / omega) ** 4)
    if kind == "jonswap":
        sigma = np.where(omega <= wp, 0.07, 0.09)
        s = s * peak_enhancement ** np.exp(-((omega - wp) ** 2) / (2 * sigma ** 2 * wp ** 2))
    elif kind != "pierson-moskowitz":
        raise ValueError(f"unknown spectrum {kind!r}")
    return s


class BoatMotion(_AttitudeMotion):
    """Synthetic sea motion of a small boat: waves through a second-order hull.

    The sea is a seeded sum of ``harmonics`` wave components: frequencies
    spread over [0.4, 4] times the peak frequency (one random frequency in each
    equal band, so the record does not repeat), amplitudes a_k = sqrt(2 S(w_k)
    dw) from :func:`wave_spectrum` scaled so that the elevation variance is
    exactly (Hs/4)^2, random phases, and (short-crested sea) directions drawn
    from the ITTC cos^2 spreading around the mean heading beta_0.

    Each component's wave slope k_k a_k (deep water, k = w^2/g), times the
    effective slope coefficient, excites the hull as a long-wave slope follower: roll by sin(beta), pitch by cos(beta),
    yaw by ``yaw_gain`` sin(2 beta), each through a second-order response with
    unit static gain, H_i(w) = wn_i^2 / (wn_i^2 - w^2 + 2 j zeta_i wn_i w).
    The angle is the sum of the responses plus the mean trim; it and its
    derivatives are analytic (a finite sum of sinusoids), so the motion is
    smooth and reproducible from the seed. The boat keeps station (no forward
    speed, hence no encounter-frequency shift); yaw is about a mean heading.

    Defaults (see :class:`isp_codegen.config.BoatSettings`) are typical
    small-craft values from seakeeping practice, not measurements of a boat.
    """

    name = "boat"
    #: Band of wave frequencies, as multiples of the peak frequency: it holds
    #: all but a fraction of a percent of the variance of either spectrum.
    BAND = (0.4, 4.0)

    def __init__(self, settings: BoatSettings | None = None):
        if settings is None:
            from .config import BoatSettings
            settings = BoatSettings()
        self.settings = s = settings
        rng = np.random.default_rng(s.seed)
        n = s.harmonics
        wp = 2 * np.pi / s.tp
        edges = np.linspace(self.BAND[0] * wp, self.BAND[1] * wp, n + 1)
        width = np.diff(edges)
        omega = edges[:-1] + width * rng.uniform(0.0, 1.0, n)
        phase = rng.uniform(0.0, 2 * np.pi, n)
        direction = _cos2_directions(rng, n) if s.spreading else np.zeros(n)
        amplitude = np.sqrt(2 * wave_spectrum(omega, s.hs, s.tp, s.spectrum,
                                              s.peak_enhancement) * width)
        if s.hs > 0:
            amplitude *= (s.hs / 4) / math.sqrt(0.5 * np.sum(amplitude ** 2))
        slope = s.effective_slope * amplitude * omega ** 2 / GRAVITY   # [rad]
        beta = np.radians(s.heading_deg) + direction
        excitation = np.stack([np.sin(beta), np.cos(beta), s.yaw_gain * np.sin(2 * beta)])
        wn = 2 * np.pi / np.asarray(s.natural_period, dtype=float)[:, None]
        zeta = np.asarray(s.damping, dtype=float)[:, None]
        response = wn ** 2 / (wn ** 2 - omega ** 2 + 2j * zeta * wn * omega)  # (3, n)
        #: Complex amplitude of each axis and component: angle = Re sum C e^{j w t}.
        self._coef = (excitation * slope * response * np.exp(1j * phase)).T  # (n, 3)
        self._omega = omega
        self._trim = np.radians(s.trim_deg)
        self._table: np.ndarray | None = None
        self._table_key: float | None = None

    def _euler(self, t):
        out = np.empty((t.size, 9))
        jw = 1j * self._omega
        # One product gives the angle and both derivatives: columns [C, jwC, -w^2 C].
        coef = np.hstack([self._coef, jw[:, None] * self._coef, (jw ** 2)[:, None] * self._coef])
        for start in range(0, t.size, _BLOCK):
            block = t[start:start + _BLOCK]
            rotor, shift = self._rotor(block)
            shifted = coef * shift[:, None]
            # Re(R @ C) as one real product: R viewed as [Re, Im] pairs, C as [Re, -Im].
            real_coef = np.empty((2 * shifted.shape[0], 9))
            real_coef[0::2], real_coef[1::2] = shifted.real, -shifted.imag
            out[start:start + block.size] = rotor.view(float) @ real_coef
        return out[:, 0:3] + self._trim, out[:, 3:6], out[:, 6:9]

    def _rotor(self, t: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(R, shift) with exp(j w_k t_i) = R[i, k] shift[k], R of shape (len(t), harmonics).

        The simulator asks for evenly spaced times; then R is a cached table
        exp(j w k h) and shift = exp(j w t_0), which saves an exp per entry.
        Any other times take the direct exp (shift = 1).
        """
        jw = 1j * self._omega
        if t.size > 2:
            k = np.arange(t.size)
            # Reuse the table when these times lie on its grid (the spacing a
            # caller computes varies in the last bits from chunk to chunk).
            if self._table_key is None or \
                    np.max(np.abs(t - (t[0] + k * self._table_key))) > _UNIFORM_TOL:
                h = (t[-1] - t[0]) / (t.size - 1)
                if h > 0 and np.max(np.abs(t - (t[0] + k * h))) <= _UNIFORM_TOL:
                    self._table = np.exp(np.outer(np.arange(_BLOCK) * h, jw))
                    self._table_key = h
                else:
                    return np.exp(np.outer(t, jw)), np.ones_like(jw)
            return self._table[:t.size], np.exp(t[0] * jw)
        return np.exp(np.outer(t, jw)), np.ones_like(jw)

    def describe(self) -> dict[str, Any]:
        return {"name": self.name, **json_safe(asdict(self.settings))}


def _cos2_directions(rng: np.random.Generator, n: int) -> np.ndarray:
    """n directions [rad] drawn from D(theta) = 2/pi cos^2(theta) on [-pi/2, pi/2]."""
    grid = np.linspace(-np.pi / 2, np.pi / 2, 2001)
    cdf = (grid + np.pi / 2) / np.pi + np.sin(2 * grid) / (2 * np.pi)
    return np.interp(rng.uniform(0.0, 1.0, n), cdf, grid)


# --- csv: a measured IMU log -----------------------------------------------------------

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
        """Values (derivative 0) or first derivatives (1) at ``t``, shape (len(t), m)."""
        i, d, h = self._locate(np.asarray(t, dtype=float))
        y0, y1, m0, m1 = self.y[i], self.y[i + 1], self.m[i], self.m[i + 1]
        b = (y1 - y0) / h - h * (2 * m0 + m1) / 6     # first derivative at x_i
        if derivative == 0:
            return y0 + d * (b + d * (m0 / 2 + d * (m1 - m0) / (6 * h)))
        if derivative == 1:
            return b + d * (m0 + d * (m1 - m0) / (2 * h))
        raise ValueError("derivative must be 0 or 1")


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
_TIME_NAMES = ("t", "time")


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
    - Every other line holds finite numbers; time strictly increasing.
    - At least :data:`MIN_LOG_SAMPLES` samples.

    The rates are gyro readings of the base: p, q, r about x, y, z of B (forward,
    starboard, down for a boat), in B. Simulation time 0 is the log's first
    time; :attr:`end_time` is the log's length. Between samples a natural cubic
    spline interpolates each rate, and dw is that spline's derivative, so the
    two are consistent. The log's attitude is not known: :meth:`attitude`
    returns ``None``.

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
        t, rates, self._columns = _read_log(self.path)
        self.t0 = float(t[0])
        self.samples = int(t.size)
        self.end_time = float(t[-1] - t[0])
        self._spline = NaturalCubicSpline(t - t[0], rates)

    def rates(self, t: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Body rates [p, q, r] of B in B [rad/s] and their derivatives, shape (n, 3).

        ``t`` [s] counts from the log's first sample.
        """
        t = _times(t)
        return self._spline(t), self._spline(t, derivative=1)

    def attitude(self, t: np.ndarray) -> None:
        """Not known from rates alone."""
        return None

    def require(self, duration: float) -> None:
        """UserError when the log is shorter than ``duration`` [s]."""
        if duration > self.end_time * (1 + 1e-12):
            raise UserError(f"{self.path}: the log lasts {self.end_time:g} s, shorter than the "
                            f"requested duration {duration:g} s")

    def describe(self) -> dict[str, Any]:
        return {"name": self.name, "path": str(self.path), "samples": self.samples,
                "t0": self.t0, "end_time": self.end_time, "columns": self._columns}


def _read_log(path: Path) -> tuple[np.ndarray, np.ndarray, dict[str, str]]:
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
        if key not in ("t", "p", "q", "r"):
            continue
        units = _TIME_UNITS if key == "t" else _RATE_UNITS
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
    data = np.empty((len(rows) - 1, 4))
    for k, (number, row) in enumerate(rows[1:]):
        for j, key in enumerate(("t", "p", "q", "r")):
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
    columns = {key: where[key][2] for key in ("t", "p", "q", "r")}
    return data[:, 0], data[:, 1:], columns


# --- from the command line -------------------------------------------------------------

MOTION_SPECS = ("sine", "boat", "csv:PATH")


def motion_from_spec(spec: str, config: Config | None = None) -> Motion:
    """The motion a ``--motion`` value names.

    Parameters
    ----------
    spec : str
        ``"sine"``, ``"boat"`` or ``"csv:PATH"``.
    config : Config or None
        Its ``motion.sine`` / ``motion.boat`` settings are used; None = defaults.

    Raises
    ------
    UserError
        Any other spec, or a log that cannot be used.
    """
    if config is None:
        from .config import Config
        config = Config()
    if spec == "sine":
        return SineMotion(config.motion.sine)
    if spec == "boat":
        return BoatMotion(config.motion.boat)
    if spec.startswith("csv:") and len(spec) > 4:
        return CsvMotion(Path(spec[4:]))
    raise UserError(f"unknown motion {spec!r} (use {', '.join(MOTION_SPECS)})")


def require_duration(motion: Motion, duration: float) -> None:
    """UserError when ``motion`` ends before ``duration`` [s] (a log that is too short)."""
    if isinstance(motion, CsvMotion):
        motion.require(duration)
    elif getattr(motion, "end_time", None) is not None and duration > motion.end_time:
        raise UserError(f"motion {motion.name} ends at {motion.end_time:g} s, "
                        f"before the requested duration {duration:g} s")


class RatesMemo:
    """A motion that remembers the rates it computed, up to ``limit_bytes``.

    ``isp compare`` flies every controller over the same time grid: evaluating a
    boat's hundred harmonics once instead of once per controller. Everything
    else is the wrapped motion's.
    """

    def __init__(self, motion: Motion, limit_bytes: int = 256 * 2 ** 20):
        self.motion = motion
        self.limit_bytes = limit_bytes
        self._memo: dict[tuple[int, float, float], tuple[np.ndarray, np.ndarray]] = {}
        self._bytes = 0

    def __getattr__(self, name: str):
        return getattr(self.motion, name)

    def rates(self, t: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        t = np.asarray(t, dtype=float)
        key = (t.size, float(t[0]), float(t[-1])) if t.size else (0, 0.0, 0.0)
        if key in self._memo:
            return self._memo[key]
        w, dw = self.motion.rates(t)
        size = w.nbytes + dw.nbytes
        if self._bytes + size <= self.limit_bytes:
            self._memo[key] = (w, dw)
            self._bytes += size
        return w, dw
