"""The ``boat`` motion: a seeded random sea through a small hull's roll, pitch and yaw."""
from __future__ import annotations

import math
from dataclasses import asdict
from typing import TYPE_CHECKING, Any

import numpy as np

from ..files import json_safe
from .attitude import _AttitudeMotion

if TYPE_CHECKING:
    from ..config import BoatSettings

#: Standard gravity [m/s^2], deep-water dispersion k = omega^2 / g.
GRAVITY = 9.80665
#: Evaluate sums of harmonics in blocks of this many times: (block, harmonics)
#: complex arrays stay a few MB even when the caller asks for a million times.
_BLOCK = 4096
#: Multiply-adds of one product of the sums (rows x 2 harmonics x columns) below which
#: OpenBLAS keeps it on the calling thread (it threads those above 65536 x 4): waking
#: its threads costs more than such a product, and on a loaded machine several times
#: more (a chunk's knots of the boat with its specific force took 4 ms, 0.6 ms in blocks).
_ONE_THREAD_PRODUCT = 200_000
#: The columns a block's rows are sized for: the angles with three derivatives and the
#: centre's acceleration with two (``_euler_and_acceleration_derivatives``, 12 + 9).
_WIDEST = 21
#: Times this close to an even grid [s] count as on it: the phase error w * tol
#: (w < 10 rad/s) stays below 1e-11 rad, far under the integrator's error.
_UNIFORM_TOL = 1e-12


def sea_steepness(hs: float, tp: float) -> dict[str, float]:
    """The sea's significant steepness: Hs over the deep-water wavelength of the peak.

    L_p = g Tp^2 / (2 pi) [m]; steepness S = Hs / L_p = 2 pi Hs / (g Tp^2) [-]. The
    hull follows the wave slope (about pi S), so two seas of equal steepness move
    it alike: Hs 1 m, Tp 5 s and Hs 2 m, Tp 7 s are both near S = 1/39.
    """
    wavelength = GRAVITY * tp ** 2 / (2 * math.pi)
    return {"hs_m": float(hs), "tp_s": float(tp), "peak_wavelength_m": wavelength,
            "steepness": float(hs) / wavelength}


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
    effective slope coefficient, excites the hull as a long-wave slope follower, each
    axis through a second-order response with unit static gain,
    H_i(w) = wn_i^2 / (wn_i^2 - w^2 + 2 j zeta_i wn_i w). Roll and pitch follow the
    surface's slope, which is in quadrature with its elevation: a wave from beta off
    the bow travels along -(cos beta, sin beta), so at the hull
    d eta/dx = Re(j k a cos(beta) e^{j w t}) and d eta/dy = Re(j k a sin(beta) e^{j w t});
    the deck follows the surface with pitch = d eta/dx (bow up where the surface rises
    ahead) and roll = -d eta/dy (z down: starboard up where it rises to starboard).
    A small hull that follows the slope exactly (``effective_slope`` 1, short natural
    periods, O at the centre of motion) then has a_c - g normal to its deck, to first
    order in the slope, as a particle of the free surface does (a - g is normal to the
    surface): it reads almost no deck-parallel specific force. Yaw takes ``yaw_gain``
    sin(2 beta) of the slope in phase with the elevation (a free parameter, whose phase
    nothing here fixes).
    The angle is the sum of the responses plus the mean trim; it and its
    derivatives are analytic (a finite sum of sinusoids), so the motion is
    smooth and reproducible from the seed. The boat keeps station (no forward
    speed, hence no encounter-frequency shift); yaw is about a mean heading.

    The same waves move the hull's centre of motion (heave, sway and surge), in
    the inertial frame of the attitude (x along the mean heading, z down):

    - heave: the surface elevation eta through a second-order response of
      natural period ``heave_period`` and damping ratio ``heave_damping``, static
      gain ``heave_gain`` (1: in long waves the hull rides the surface);
    - surge and sway: the surface's horizontal orbital displacement, a_k along
      each component's direction of travel and a quarter period ahead of its
      elevation (deep water), times ``surge_sway_gain`` (1: a small hull drifts
      with the water in waves longer than itself; it has no horizontal restoring
      force, hence no resonance).

    With the lever arm r of O from the centre of motion (``lever_arm``, in B),
    the specific force at O is f = R^T (a_c - g) + dw x r + w x (w x r)
    (:meth:`specific_force`); its heave and the rotation about a centre below O
    load an imbalanced gimbal beside gravity.

    Defaults (see :class:`isp_codegen.config.BoatSettings`) are typical
    small-craft values from seakeeping practice, not measurements of a boat.
    """

    name = "boat"
    #: Band of wave frequencies, as multiples of the peak frequency: it holds
    #: all but a fraction of a percent of the variance of either spectrum.
    BAND = (0.4, 4.0)

    def __init__(self, settings: BoatSettings | None = None):
        if settings is None:
            from ..config import BoatSettings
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
        # The spectrum's shape at Hs = 1 m (S scales as Hs^2), scaled to Hs after: a tiny
        # Hs would underflow S to 0 before the normalization divided by it.
        amplitude = np.sqrt(2 * wave_spectrum(omega, 1.0, s.tp, s.spectrum,
                                              s.peak_enhancement) * width)
        amplitude *= (s.hs / 4) / math.sqrt(0.5 * np.sum(amplitude ** 2))
        elevation = amplitude * np.exp(1j * phase)   # eta = Re sum elevation e^{j w t} [m]
        slope = s.effective_slope * amplitude * omega ** 2 / GRAVITY   # [rad]
        beta = np.radians(s.heading_deg) + direction
        # Roll -d eta/dy and pitch d eta/dx, in quadrature with the elevation (see above).
        excitation = np.stack([-1j * np.sin(beta), 1j * np.cos(beta),
                               s.yaw_gain * np.sin(2 * beta)])
        wn = 2 * np.pi / np.asarray(s.natural_period, dtype=float)[:, None]
        zeta = np.asarray(s.damping, dtype=float)[:, None]
        response = wn ** 2 / (wn ** 2 - omega ** 2 + 2j * zeta * wn * omega)  # (3, n)
        #: Complex amplitude of each axis and component: angle = Re sum C e^{j w t}.
        self._coef = (excitation * slope * response * np.exp(1j * phase)).T  # (n, 3)
        self._omega = omega
        #: Complex amplitude of the centre of motion's inertial acceleration [m/s^2],
        #: (n, 3): x, y along the travel -(cos beta, sin beta) of waves from beta off
        #: the bow, displaced -j eta (a quarter period ahead); z down, -H_z eta.
        wz = 2 * np.pi / s.heave_period
        heave = s.heave_gain * wz ** 2 / (wz ** 2 - omega ** 2 + 2j * s.heave_damping * wz * omega)
        horizontal = s.surge_sway_gain * (-1j) * elevation
        displacement = np.stack([-np.cos(beta) * horizontal, -np.sin(beta) * horizontal,
                                 -heave * elevation]).T
        self._displacement_coef = displacement
        self._accel_coef = (1j * omega)[:, None] ** 2 * displacement
        self.lever_arm = np.asarray(s.lever_arm, dtype=float)
        #: The highest wave frequency [rad/s]: the angles hold no higher one.
        self.bandwidth = float(np.max(omega))
        self._trim = np.radians(s.trim_deg)
        self._table: np.ndarray | None = None
        self._table_key: float | None = None
        self._last: tuple | None = None

    def _euler(self, t, order=2):
        if order == 2:
            cached = self._cached(t)
            if cached is not None:
                return cached[0]
        jw = 1j * self._omega
        # One product gives the angle and its derivatives: columns [C, jwC, -w^2 C, ...].
        # Always the four columns [C, jwC, -w^2 C, -jw^3 C]: the sums of a product of one
        # width are the same bits whichever derivatives are kept (rates, rates_with_jerk).
        powers = (np.ones_like(jw), jw, jw ** 2, jw ** 3)
        out = self._sums(t, np.hstack([power[:, None] * self._coef for power in powers]))
        euler = (out[:, 0:3] + self._trim, *(out[:, 3 * k:3 * k + 3] for k in range(1, order + 1)))
        if order == 2:
            self._last = (self._key(t), euler, None)
        return euler

    def _linear_acceleration(self, t):
        return self._euler_and_acceleration(t)[1]

    def _euler_and_acceleration(self, t):
        """The Euler angles with their derivatives, and the centre's acceleration, at t.

        One product gives all of them, columns [C, jwC, -w^2 C, A] (reading the table
        of rotors is what costs). The simulator asks for the specific force, then the
        rates, at the same times: the last evaluation is kept for the second call.
        """
        cached = self._cached(t)
        if cached is not None and cached[1] is not None:
            return cached
        jw = 1j * self._omega
        out = self._sums(t, np.hstack([self._coef, jw[:, None] * self._coef,
                                       (jw ** 2)[:, None] * self._coef, self._accel_coef]))
        value = (out[:, 0:3] + self._trim, out[:, 3:6], out[:, 6:9]), out[:, 9:12]
        self._last = (self._key(t), *value)
        return value

    def _euler_and_acceleration_derivatives(self, t):
        """The Euler angles with three derivatives and the centre's acceleration with two,
        at t, from one product: columns [C, jwC, -w^2 C, -jw^3 C, A, jwA, -w^2 A]."""
        jw = 1j * self._omega
        powers = (np.ones_like(jw), jw, jw ** 2, jw ** 3)
        # Two products on each block's rotors: the angles' four columns alone give the
        # same bits as rates_with_jerk's product of that width (a wider product may sum
        # a column in another order: BLAS picks its kernels by the width).
        angles, accelerations = self._sums(
            t, np.hstack([power[:, None] * self._coef for power in powers]),
            np.hstack([power[:, None] * self._accel_coef for power in powers[:3]]))
        euler = (angles[:, 0:3] + self._trim, *(angles[:, 3 * k:3 * k + 3] for k in (1, 2, 3)))
        return euler, tuple(accelerations[:, 3 * k:3 * k + 3] for k in range(3))

    def centre_displacement(self, t: np.ndarray) -> np.ndarray:
        """Surge, sway and heave of the centre of motion [m] in the inertial frame (x along
        the mean heading, z down), shape (n, 3); its second derivative is what the
        specific force adds."""
        return self._sums(np.asarray(t, dtype=float).reshape(-1), self._displacement_coef)

    @staticmethod
    def _key(t: np.ndarray):
        return (t.size, float(t[0]), float(t[-1])) if t.size else None

    def _cached(self, t: np.ndarray):
        """(euler, acceleration or None) of the last evaluation when it was at these times."""
        key = self._key(t)
        if key is None or self._last is None or self._last[0] != key:
            return None
        return self._last[1], self._last[2]

    def _sums(self, t, *coefs: np.ndarray):
        """Re sum_k coef[k, :] e^{j w_k t} at the times t, shape (len(t), coef columns),
        for each coefficient matrix given (a tuple when more than one): one reading of
        each block's rotors serves them all."""
        outs = [np.empty((t.size, coef.shape[1])) for coef in coefs]
        # The same rows for every width, so that each time's sums do not depend on the
        # columns asked with them (BLAS may sum a block's last rows in another order).
        rows = max(1, min(_BLOCK, _ONE_THREAD_PRODUCT // (2 * coefs[0].shape[0] * _WIDEST)))
        for start in range(0, t.size, rows):
            block = t[start:start + rows]
            rotor, shift = self._rotor(block)
            for coef, out in zip(coefs, outs):
                shifted = coef * shift[:, None]
                # Re(R @ C) as one real product: R viewed as [Re, Im] pairs, C as [Re, -Im].
                real_coef = np.empty((2 * shifted.shape[0], coef.shape[1]))
                real_coef[0::2], real_coef[1::2] = shifted.real, -shifted.imag
                out[start:start + block.size] = rotor.view(float) @ real_coef
        return outs[0] if len(outs) == 1 else tuple(outs)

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
            if self._table_key is None or len(self._table) < t.size or \
                    np.max(np.abs(t - (t[0] + k * self._table_key))) > _UNIFORM_TOL:
                h = (t[-1] - t[0]) / (t.size - 1)
                if h > 0 and np.max(np.abs(t - (t[0] + k * h))) <= _UNIFORM_TOL:
                    # As many rows as the blocks of _sums use (a complex exp costs some
                    # 80 ns: a table of _BLOCK rows would cost a whole run's knots again).
                    self._table = np.exp(np.outer(np.arange(t.size) * h, jw))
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
