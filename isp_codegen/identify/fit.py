"""The grey-box fit of a gimbal's joint parameters and the torque's delay to a bench log.

The model is the gimbal's own derived dynamics (its generated ``mass_matrix`` and
``generalized_forces``): with the applied torque the logged command delayed by
``d`` and held for a sample (a digital loop's zero-order hold, which is half a
sample of delay more),

    tau(t - d - T/2) = M(q; theta) ddq - h(q, dq, w, dw, f; theta)|tau=0

for every joint, where theta holds the fitted parameters: per joint the moment of
its body about its own axis (the body tensor's other entries kept), viscous D and
Coulomb F friction. The right side is affine in theta (M and h are linear in the
inertia components and in D, F), so for each delay the fit is a linear least-squares
problem, whose regressor CasADi gives exactly (the Jacobian of the generated
functions); the delay is found by minimizing the profiled residual, and the
covariance of (theta, d) comes from the Jacobian of the whole residual.

Derivatives of the encoder angles come from a zero-phase low-pass filter L
(Butterworth, forward and backward) and five-point differences. The same filter is
applied to each side: ddq and dq enter as L applied to q, the logged torque as
L[tau], and each nonlinear term (sign(dq), the Coriolis and gravity terms) is
computed from the filtered angles and then filtered again, so that both sides see
L alike and the filter's gain within the band cancels.

Samples where a joint turns slowly are left out of its equation (Coulomb friction
there is stiction, which the model's F sign(dq) does not describe), and so are those
within the filter's memory of them; a saturated torque is left out likewise.

This equation-error fit starts the output-error fit (:mod:`.output_error`), whose
values :func:`identify` reports: the generated dynamics flown on the logged torque
must reproduce the logged angles. The 95% interval is that fit's (clustered by
shooting segment), widened in quadrature by its largest disagreement with this fit,
with the same fit on segments twice as long and with the fit of smoothed Coulomb
friction. Where the log leaves too few whole segments, this fit stands alone, its
intervals from a heteroscedasticity- and autocorrelation-consistent (Newey-West)
covariance (the residual of a filtered equation is coloured).
"""
from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import casadi as ca
import numpy as np
from scipy import signal
from scipy.interpolate import CubicSpline
from scipy.optimize import minimize_scalar
from scipy.stats import chi2

from ..errors import UserError
from .bench_log import BenchLog

#: What ``--fit`` may name, and what it fits by default.
FIT_PARAMETERS = ("axis_inertia", "viscous", "coulomb", "delay")
DEFAULT_FIT = FIT_PARAMETERS
#: Per-joint parameters, their units and the gimbal file's key.
JOINT_PARAMETERS = {"axis_inertia": "kg m^2", "viscous": "N m s", "coulomb": "N m"}
#: Two-sided 95% quantile of the normal distribution.
Z95 = 1.959963984540054
#: Order of the Butterworth low-pass (applied forward and backward: twice that).
FILTER_ORDER = 4
#: Default cutoff of the filter (:func:`default_cutoff`): this many times the band of
#: the excitation, kept within [MIN_CUTOFF_HZ, sample rate x MAX_CUTOFF_SHARE].
CUTOFF_OVER_BAND = 1.5
BAND_POWER = 0.99
#: The band's edge: the torque's spectrum this many times its noise floor; Welch's
#: segments of this length [s] (a resolution of 1/WELCH_SECONDS Hz).
NOISE_MARGIN = 30.0
WELCH_SECONDS = 2.0
MIN_CUTOFF_HZ = 2.0
MAX_CUTOFF_SHARE = 0.1
#: Largest delay searched [s] and the coarse grid's spacing [samples].
MAX_DELAY_S = 0.05
DELAY_GRID_SAMPLES = 0.25
#: A sample is "moving" when |dq| exceeds this share of the joint's RMS rate.
SLOW_SHARE = 0.15
#: Samples within this many filter time constants (1 / cutoff) of a slow or
#: saturated one are left out too: the filter spreads its error that far.
MEMORY_TIME_CONSTANTS = 0.5
#: A joint is not excited when its angle spans fewer than this many encoder counts,
#: or fewer than :data:`MIN_MOVING_SHARE` of its samples are usable.
MIN_COUNTS = 50
MIN_MOVING_SHARE = 0.05
#: A joint "never reverses" when fewer than this share of its usable samples turn
#: the other way: then F sign(dq) is a constant torque, an offset as much as friction.
MIN_REVERSE_SHARE = 0.02
#: The torque is saturated where it sits at its extreme for this many samples in a row.
PLATEAU_SAMPLES = 3
#: A saturated share above this leaves the joint's parameters unidentified.
MAX_SATURATED_SHARE = 0.2
#: The delay's interval is at least this many samples either side: where within a sample
#: the motor's torque changes depends on what the model leaves out (the current loop's
#: rise, the PWM period), so a delay is known to a share of a sample at best.
DELAY_FLOOR_SAMPLES = 0.25
#: The smoothed-friction variant's velocity is this many times the smallest RK4 is stable at.
SMOOTHING_MARGIN = 2.0
#: ... on RK4 steps this many to a part of a sample (finer than the fit's: a sharper tanh).
SMOOTHED_SUBSTEPS = 4
#: Fewest whole shooting segments (no saturated sample) the output-error stage needs.
MIN_SEGMENTS = 8
#: A parameter whose 95% interval is wider than this share of its value (either
#: side) is reported as not determined by the log.
MAX_RELATIVE_HALF_WIDTH = 0.5
#: Lags of the residual's whiteness test (at the filter's Nyquist rate).
WHITENESS_LAGS = 20


@dataclass(frozen=True)
class Parameter:
    """One fitted unknown: ``joint`` (None for the delay), ``name``, where it sits."""

    joint: str | None
    name: str
    unit: str
    #: index into the generated functions' input ``kind`` (body_inertia, viscous, coulomb)
    kind: str = ""
    index: int = -1


@dataclass
class Estimate:
    parameter: Parameter
    value: float | None
    ci95: tuple[float, float] | None
    prior: float | None
    identifiable: bool
    reason: str = ""
    #: the first (equation-error) stage's value, where there was one
    equation_error: float | None = None

    def to_json(self) -> dict[str, Any]:
        return {"value": self.value, "ci95": None if self.ci95 is None else list(self.ci95),
                "unit": self.parameter.unit, "prior": self.prior,
                "identifiable": self.identifiable, **({"reason": self.reason} if self.reason else {})}


@dataclass
class Fit:
    """What :func:`identify` found (see :meth:`to_json`)."""

    estimates: list[Estimate]
    delay: Estimate
    residual: dict[str, Any]
    cutoff_hz: float
    samples_used: dict[str, int]
    log: BenchLog
    prediction: dict[str, np.ndarray] = field(default_factory=dict)
    validation: dict[str, Any] | None = None
    output_error: Any = None

    def joint_values(self) -> dict[str, dict[str, float]]:
        """The identified values, ``{joint: {param: value}}`` (unidentified left out)."""
        out: dict[str, dict[str, float]] = {}
        for e in self.estimates:
            if e.identifiable and e.value is not None:
                out.setdefault(e.parameter.joint, {})[e.parameter.name] = e.value
        return out

    def unidentified(self) -> list[Estimate]:
        return [e for e in [*self.estimates, self.delay] if not e.identifiable]


# --- signals ------------------------------------------------------------------------------

def _lowpass(cutoff_hz: float, rate: float):
    return signal.butter(FILTER_ORDER, cutoff_hz, fs=rate, output="sos")


def _filtered(sos, x: np.ndarray) -> np.ndarray:
    return signal.sosfiltfilt(sos, x, axis=0)



def _base_motion(log: BenchLog, gimbal, cutoff: float) -> tuple[np.ndarray, ...]:
    """(w [rad/s], dw [rad/s^2], specific force [m/s^2]) of the base at each sample, in B:
    the logged IMU's (its rates differentiated through the same low-pass as the angles),
    or a still, level base."""
    m, h = log.samples, log.period
    if log.base_rates is None:
        w = dw = np.zeros((m, 3))
    else:
        w = log.base_rates
        dw = _derivative(_filtered(_lowpass(cutoff, 1 / h), log.base_rates), h)
    force = log.base_accel if log.base_accel is not None \
        else np.tile(gimbal.description.specific_force_at_rest(), (m, 1))
    return w, dw, force

def _derivative(x: np.ndarray, h: float) -> np.ndarray:
    """Five-point central first derivative along axis 0 (ends: second order)."""
    out = np.gradient(x, h, axis=0)
    out[2:-2] = (x[:-4] - 8 * x[1:-3] + 8 * x[3:-1] - x[4:]) / (12 * h)
    return out


def _second_derivative(x: np.ndarray, h: float) -> np.ndarray:
    """Five-point central second derivative along axis 0 (ends: from the first)."""
    out = np.gradient(np.gradient(x, h, axis=0), h, axis=0)
    out[2:-2] = (-x[:-4] + 16 * x[1:-3] - 30 * x[2:-2] + 16 * x[3:-1] - x[4:]) / (12 * h * h)
    return out


def default_cutoff(log: BenchLog) -> float:
    """The filter's cutoff [Hz]: :data:`CUTOFF_OVER_BAND` times the excitation's band.

    The band is the highest frequency where the torque's spectrum (Welch, each joint's
    normalized to its own power, summed) stands :data:`NOISE_MARGIN` times above its
    floor, the median over the top half of the frequencies: a holding loop on encoder
    counts adds white torque noise up to the Nyquist frequency, which a share of the
    power would count as band. Without a floor (a noiseless log) the band holds
    :data:`BAND_POWER` of the power."""
    rate = 1.0 / log.period
    tau = log.tau - log.tau.mean(axis=0)
    segment = min(tau.shape[0], int(round(WELCH_SECONDS * rate)))
    f, power = signal.welch(tau, fs=rate, nperseg=segment, axis=0)
    scale = power.sum(axis=0)
    power = (power / np.where(scale > 0, scale, 1.0)).sum(axis=1)
    floor = float(np.median(power[f >= rate / 4]))
    above = np.flatnonzero(power > NOISE_MARGIN * floor) if floor > 0 else np.zeros(0, int)
    if above.size:
        band = f[above[-1]]
    else:
        total = np.cumsum(power)
        band = f[min(int(np.searchsorted(total, BAND_POWER * total[-1])), f.size - 1)]
    return float(np.clip(CUTOFF_OVER_BAND * band, MIN_CUTOFF_HZ, MAX_CUTOFF_SHARE * rate))


def encoder_resolution(q: np.ndarray) -> np.ndarray:
    """Each joint's smallest step of angle in the log [rad] (its encoder's count)."""
    steps = np.abs(np.diff(q, axis=0))
    out = np.empty(q.shape[1])
    for j in range(q.shape[1]):
        moving = steps[:, j][steps[:, j] > 0]
        out[j] = np.percentile(moving, 1) if moving.size else 0.0
    return out


def quantized(q: np.ndarray, resolution: np.ndarray) -> np.ndarray:
    """Per joint: True when the log's angle steps are whole multiples of ``resolution``
    (an encoder's counts, unfiltered and noiseless), so that counts mean something."""
    steps = np.diff(q, axis=0)
    out = np.zeros(q.shape[1], dtype=bool)
    for j in range(q.shape[1]):
        if resolution[j] > 0:
            ratio = steps[:, j] / resolution[j]
            out[j] = bool(np.mean(np.abs(ratio - np.round(ratio)) < 0.01) > 0.95)
    return out


def angle_noise(q: np.ndarray) -> np.ndarray:
    """Each joint's white angle noise [rad], from its second difference (whose motion part
    is negligible at a rig's rate): std(q[k+1] - 2 q[k] + q[k-1]) / sqrt(6). A rounded
    angle's is about the count over sqrt(12)."""
    second = np.diff(q, 2, axis=0)
    return np.maximum(np.std(second, axis=0) / np.sqrt(6), 1e-12)


def _grow(mask: np.ndarray, width: int) -> np.ndarray:
    """True within ``width`` samples of a True in ``mask`` (per column)."""
    if width <= 0:
        return mask
    kernel = np.ones(2 * width + 1)
    return np.stack([np.convolve(mask[:, j].astype(float), kernel, mode="same") > 0
                     for j in range(mask.shape[1])], axis=1)


def saturated_samples(tau: np.ndarray, torque_limit: float | None) -> np.ndarray:
    """Samples (m, n) where a joint's torque sits at its limit: at or beyond
    ``torque_limit`` [N m] when given, else on a plateau at its own extreme."""
    out = np.zeros(tau.shape, dtype=bool)
    for j in range(tau.shape[1]):
        magnitude = np.abs(tau[:, j])
        if torque_limit is not None:
            out[:, j] = magnitude >= torque_limit * (1 - 1e-9)
            continue
        at_peak = magnitude >= magnitude.max() * (1 - 1e-9)
        # only runs of PLATEAU_SAMPLES or more: a single peak of a signal is no limit
        run = np.convolve(at_peak.astype(int), np.ones(PLATEAU_SAMPLES, int), mode="valid")
        starts = np.flatnonzero(run == PLATEAU_SAMPLES)
        for s in starts:
            out[s:s + PLATEAU_SAMPLES, j] = True
    return out


# --- the regressor ------------------------------------------------------------------------

def _parameters(gimbal, fit: tuple[str, ...], joints: tuple[str, ...]) -> list[Parameter]:
    axes = [j.axis.lstrip("-") for j in gimbal.description.state_joints]
    names = list(gimbal.joints)
    out = []
    for joint in joints:
        k = names.index(joint)
        for name in ("axis_inertia", "viscous", "coulomb"):
            if name not in fit:
                continue
            if name == "axis_inertia":
                out.append(Parameter(joint, name, JOINT_PARAMETERS[name], "body_inertia",
                                     6 * k + "xyz".index(axes[k])))
            else:
                out.append(Parameter(joint, name, JOINT_PARAMETERS[name], name, k))
    return out


def _regressor_function(gimbal, parameters: list[Parameter], bodies: dict[str, np.ndarray]):
    """CasADi: (q, dq, ddq, w, dw, f) -> M ddq and h|tau=0 at theta = 0, and their
    (exact, constant) Jacobians with respect to theta."""
    n = gimbal.n
    theta = ca.SX.sym("theta", len(parameters))
    values = {key: ca.SX(ca.DM(np.asarray(bodies[key], float))) for key in
              ("body_inertia", "mass", "com", "viscous", "coulomb")}
    for i, p in enumerate(parameters):
        values[p.kind][p.index] = theta[i]
    q, dq, ddq = ca.SX.sym("q", n), ca.SX.sym("dq", n), ca.SX.sym("ddq", n)
    w, dw, f = ca.SX.sym("w", 3), ca.SX.sym("dw", 3), ca.SX.sym("f", 3)
    mass_matrix = gimbal.function("mass_matrix")(
        q=q, body_inertia=values["body_inertia"], mass=values["mass"], com=values["com"])["M"]
    inertial = mass_matrix @ ddq
    forces = gimbal.function("generalized_forces")(
        q=q, dq=dq, w=w, dw=dw, specific_force=f, tau=ca.SX.zeros(n), **values)["h"]
    zero = ca.DM.zeros(len(parameters))
    outputs = [ca.substitute(inertial, theta, zero), ca.jacobian(inertial, theta),
               ca.substitute(forces, theta, zero), ca.jacobian(forces, theta)]
    return ca.Function("identify_regressor", [q, dq, ddq, w, dw, f], outputs,
                       ["q", "dq", "ddq", "w", "dw", "f"], ["a0", "ya", "h0", "yh"])


@dataclass
class _Problem:
    """The fit's arrays over the samples kept (time along axis 0)."""

    t: np.ndarray
    constant: np.ndarray          # (m, n): M ddq - L[h] at theta = 0
    regressor: np.ndarray         # (m, n, p)
    torque: CubicSpline           # L[tau](t), (n,) per time
    use: np.ndarray               # (m, n) bool
    hold: float                   # half a sample [s]
    _normal: tuple | None = None

    def residual(self, theta: np.ndarray, delay: float) -> np.ndarray:
        """(m, n): model minus the delayed torque, zero where not used."""
        tau = self.torque(self.t - delay - self.hold)
        return np.where(self.use, self.constant + self.regressor @ theta - tau, 0.0)

    def solve(self, delay: float, weights: np.ndarray) -> tuple[np.ndarray, float]:
        """Weighted least squares in theta at ``delay``; (theta, weighted sum of squares).

        The regressor does not depend on the delay: its normal matrix is formed once
        per weighting (columns scaled to unit norm) and each delay costs one product."""
        key = tuple(weights)
        if self._normal is None or self._normal[0] != key:
            a = (self.regressor * weights[None, :, None])[self.use]
            norms = np.linalg.norm(a, axis=0)
            norms = np.where(norms > 0, norms, 1.0)
            a = a / norms
            self._normal = (key, a, norms, np.linalg.pinv(a.T @ a))
        _, a, norms, inverse = self._normal
        tau = self.torque(self.t - delay - self.hold)
        b = ((tau - self.constant) * weights[None, :])[self.use]
        scaled = inverse @ (a.T @ b)
        return scaled / norms, float(np.sum((a @ scaled - b) ** 2))


def _build(log: BenchLog, gimbal, parameters, bodies, cutoff: float,
           exclude: np.ndarray) -> _Problem:
    h = log.period
    rate = 1.0 / h
    sos = _lowpass(cutoff, rate)
    q = _filtered(sos, log.q)
    dq, ddq = _derivative(q, h), _second_derivative(q, h)
    m, n = log.q.shape
    if log.base_rates is not None:
        w = _filtered(sos, log.base_rates)
        dw = _derivative(w, h)
    else:
        w = dw = np.zeros((m, 3))
    if log.base_accel is not None:
        f = _filtered(sos, log.base_accel)
    else:
        f = np.tile(gimbal.description.specific_force_at_rest(), (m, 1))
    function = _regressor_function(gimbal, parameters, bodies).map(m)
    out = function(q=q.T, dq=dq.T, ddq=ddq.T, w=w.T, dw=dw.T, f=f.T)
    p = len(parameters)
    a0 = np.array(out["a0"]).T
    ya = np.array(out["ya"]).reshape(n, m, p).transpose(1, 0, 2)
    h0 = _filtered(sos, np.array(out["h0"]).T)
    yh = _filtered(sos, np.array(out["yh"]).reshape(n, m, p).transpose(1, 0, 2))
    memory = int(np.ceil(MEMORY_TIME_CONSTANTS * rate / cutoff))
    trim = memory + int(np.ceil(MAX_DELAY_S * rate)) + 3
    use = ~_grow(exclude, memory)
    use[:trim] = use[-trim:] = False
    return _Problem(t=log.t, constant=a0 - h0, regressor=ya - yh,
                    torque=CubicSpline(log.t, _filtered(sos, log.tau), axis=0),
                    use=use, hold=h / 2)


# --- statistics ---------------------------------------------------------------------------

def _newey_west(scores: np.ndarray, lags: int) -> np.ndarray:
    """sum over |l| <= lags of (1 - |l| / (lags + 1)) sum_t s_t s_{t+l}^T, scores (m, k)."""
    omega = scores.T @ scores
    for lag in range(1, lags + 1):
        gamma = scores[:-lag].T @ scores[lag:]
        omega += (1 - lag / (lags + 1)) * (gamma + gamma.T)
    return omega


def _correlation_lags(residual: np.ndarray, use: np.ndarray, floor: int) -> int:
    """Lags until every joint's residual autocorrelation first drops below 0.05, twice over."""
    longest = floor
    for j in range(residual.shape[1]):
        r = residual[use[:, j], j]
        if r.size < 10:
            continue
        r = r - r.mean()
        spectrum = np.fft.rfft(r, 2 * r.size)
        acf = np.fft.irfft(spectrum * np.conj(spectrum))[:r.size]
        acf /= acf[0]
        below = np.flatnonzero(np.abs(acf[: r.size // 4]) < 0.05)
        if below.size:
            longest = max(longest, 2 * int(below[0]))
    return longest


def whiteness(residual: np.ndarray, use: np.ndarray, step: int, joints) -> dict[str, Any]:
    """Ljung-Box test of each joint's residual, taken every ``step`` samples (the
    filter's Nyquist rate: faster, a low-passed residual is coloured by construction)."""
    out = {}
    for j, joint in enumerate(joints):
        r = residual[use[:, j], j][::step]
        if r.size <= 2 * WHITENESS_LAGS:
            out[joint] = {"ljung_box_p": None, "lags_outside_95": None, "white": None}
            continue
        r = r - r.mean()
        acf = np.array([np.dot(r[:-k], r[k:]) for k in range(1, WHITENESS_LAGS + 1)]) / np.dot(r, r)
        stat = r.size * (r.size + 2) * np.sum(acf ** 2 / (r.size - np.arange(1, WHITENESS_LAGS + 1)))
        p_value = float(chi2.sf(stat, WHITENESS_LAGS))
        outside = float(np.mean(np.abs(acf) > Z95 / np.sqrt(r.size)))
        out[joint] = {"ljung_box_p": p_value, "lags_outside_95": outside,
                      "white": bool(p_value > 0.05), "acf": acf.tolist()}
    return out


# --- the fit ------------------------------------------------------------------------------

def _checks(log: BenchLog, gimbal, joints, cutoff, torque_limit):
    """Per joint: samples to exclude, and reasons its parameters cannot be identified."""
    h = log.period
    q_smooth = _filtered(_lowpass(cutoff, 1.0 / h), log.q)
    dq = _derivative(q_smooth, h)
    # a count: the encoder's, or for a noisy (or filtered) angle its noise
    resolution = np.maximum(encoder_resolution(log.q), angle_noise(log.q))
    saturated = saturated_samples(log.tau, torque_limit)
    rms = np.sqrt(np.mean(dq ** 2, axis=0))
    slow = np.abs(dq) <= SLOW_SHARE * rms[None, :]
    exclude = slow | saturated
    memory = int(np.ceil(MEMORY_TIME_CONSTANTS / (cutoff * h)))
    usable = ~_grow(exclude, memory)
    reasons: dict[str, dict[str, str]] = {}
    names = list(gimbal.joints)
    for joint in joints:
        k = names.index(joint)
        span = np.ptp(log.q[:, k])
        counts = span / resolution[k] if resolution[k] > 0 else 0.0
        sat = float(np.mean(saturated[:, k]))
        share = float(np.mean(usable[:, k]))
        why: dict[str, str] = {}
        if counts < MIN_COUNTS:
            text = (f"joint {joint} is not excited: its angle spans {counts:.0f} encoder counts "
                    f"({span:.3g} rad), fewer than {MIN_COUNTS}")
            why = dict.fromkeys(JOINT_PARAMETERS, text)
        elif sat > MAX_SATURATED_SHARE:
            text = (f"the torque of joint {joint} is saturated (at its limit "
                    f"{np.max(np.abs(log.tau[:, k])):.4g} N m) on {100 * sat:.0f}% of the samples: "
                    f"the motor's torque there is not the logged command")
            why = dict.fromkeys(JOINT_PARAMETERS, text)
        elif share < MIN_MOVING_SHARE:
            text = (f"joint {joint} is not excited enough: only {100 * share:.0f}% of its "
                    f"samples turn "
                    f"faster than {SLOW_SHARE:g} of its RMS rate, away from stiction and saturation")
            why = dict.fromkeys(JOINT_PARAMETERS, text)
        else:
            moving = dq[usable[:, k], k]
            reverse = min(np.mean(moving > 0), np.mean(moving < 0))
            if reverse < MIN_REVERSE_SHARE:
                why["coulomb"] = (f"joint {joint} never reverses ({100 * reverse:.1f}% of its "
                                  f"moving samples turn the other way): Coulomb friction F sign(dq) "
                                  f"is then a constant torque, which an offset explains as well")
        reasons[joint] = why
    return exclude, reasons, saturated


def identify(log: BenchLog, gimbal, fit: tuple[str, ...] = DEFAULT_FIT,
             joints: tuple[str, ...] | None = None, cutoff_hz: float | None = None,
             torque_limit: float | None = None, delay_s: float | None = None) -> Fit:
    """Fit the gimbal's joint parameters and the torque's delay to ``log``.

    Parameters
    ----------
    log : BenchLog
        Read for this gimbal's joints.
    gimbal : GimbalModel
        Its file gives the model and every parameter not fitted (the priors).
    fit : tuple of str
        Among :data:`FIT_PARAMETERS`.
    joints : tuple of str, optional
        The joints whose parameters to fit (default: all).
    cutoff_hz : float, optional
        The low-pass filter's cutoff [Hz] (default :func:`default_cutoff`).
    torque_limit : float, optional
        The motor's torque limit [N m]: logged torques at it are saturated.
    delay_s : float, optional
        The delay [s] when it is not fitted (default 0).

    Returns
    -------
    Fit
    """
    unknown = [name for name in fit if name not in FIT_PARAMETERS]
    if unknown:
        raise UserError(f"--fit: unknown parameter {', '.join(unknown)} (known: "
                        f"{', '.join(FIT_PARAMETERS)})")
    joints = tuple(gimbal.joints) if joints is None else tuple(joints)
    rate = 1.0 / log.period
    cutoff = default_cutoff(log) if cutoff_hz is None else float(cutoff_hz)
    if not 0 < cutoff < rate / 2:
        raise UserError(f"--cutoff {cutoff:g} Hz: must lie between 0 and half the log's sample "
                        f"rate ({rate / 2:g} Hz)")
    bodies = gimbal.body_parameters()
    exclude, reasons, saturated = _checks(log, gimbal, joints, cutoff, torque_limit)
    names = list(gimbal.joints)
    # A joint none of whose parameters can be identified: fixed at the file, rows dropped.
    dropped = [j for j in joints if len(reasons[j]) == len(JOINT_PARAMETERS)]
    for joint in dropped:
        exclude[:, names.index(joint)] = True
    fitted_joints = tuple(j for j in joints if j not in dropped)
    # A parameter the log cannot tell (a joint that never reverses: its Coulomb term) is
    # kept at the file's value, not fitted: fitted, it would absorb an offset.
    parameters = [p for p in _parameters(gimbal, fit, fitted_joints)
                  if p.name not in reasons[p.joint]]
    if not parameters and "delay" not in fit:
        raise UserError(f"{log.path}: nothing to fit: " + "; ".join(
            dict.fromkeys(r for j in joints for r in reasons[j].values())))
    if all(exclude[:, k].all() for k in range(gimbal.n)):
        raise UserError(f"{log.path}: no joint is excited: " + "; ".join(
            dict.fromkeys(r for j in joints for r in reasons[j].values())))
    problem = _build(log, gimbal, parameters, bodies, cutoff, exclude)

    fit_delay = "delay" in fit
    weights = np.ones(gimbal.n)
    delay = 0.0 if delay_s is None else float(delay_s)
    for _ in range(2):   # unit weights, then each joint's equation by its residual's scale
        if fit_delay:
            delay = _best_delay(problem, weights, rate)
        theta, _ = problem.solve(delay, weights)
        residual = problem.residual(theta, delay)
        scale = np.array([np.sqrt(np.mean(residual[problem.use[:, k], k] ** 2))
                          if problem.use[:, k].any() else 1.0 for k in range(gimbal.n)])
        weights = 1.0 / np.where(scale > 0, scale, 1.0)
    theta_equation, delay_equation = theta.copy(), delay

    from .output_error import SEGMENT_S

    refined = _output_error(log, gimbal, parameters, bodies, theta, delay, fit_delay, cutoff,
                            saturated, SEGMENT_S)
    if refined is not None:
        theta, delay = refined.theta, refined.delay
        sigma = np.sqrt(np.clip(np.diag(refined.covariance), 0, None))
        # The same fit on segments twice as long: how much the answer hangs on a setting.
        longer = _output_error(log, gimbal, parameters, bodies, theta, delay, fit_delay,
                               cutoff, saturated, 2 * SEGMENT_S)
        # ... and with Coulomb friction smoothed (stiction modelled as a creep rather
        # than the chatter of sign(dq)): how much the answer hangs on the sticking.
        smooth = _output_error(log, gimbal, parameters, bodies, theta, delay, fit_delay,
                               cutoff, saturated, SEGMENT_S, SMOOTHED_SUBSTEPS,
                               smoothing=_smoothing(gimbal, parameters, theta, bodies, log))
        others = [np.append(theta_equation, delay_equation)]
        for other in (longer, smooth):
            if other is not None:
                others.append(np.append(other.theta, other.delay))
        # The interval: the statistical one, widened in quadrature by the largest
        # disagreement with the other estimates (the equation-error fit, the longer
        # segments): a model-form error that the statistics of one fit cannot see.
        spread = np.max([np.abs(np.append(theta, delay) - other) for other in others], axis=0)
    else:
        covariance = _covariance(problem, theta, delay, weights, fit_delay, rate, cutoff)
        sigma = np.sqrt(np.clip(np.diag(covariance), 0, None))
        spread = np.zeros(sigma.size)
    if not fit_delay:
        spread, sigma = spread[:len(parameters)], sigma[:len(parameters)]
    half = np.hypot(Z95 * sigma[:spread.size], spread)
    if fit_delay:
        half[-1] = max(half[-1], DELAY_FLOOR_SAMPLES * log.period)
    priors = {"axis_inertia": lambda p: bodies["body_inertia"][p.index],
              "viscous": lambda p: bodies["viscous"][p.index],
              "coulomb": lambda p: bodies["coulomb"][p.index]}
    estimates = []
    for i, p in enumerate(parameters):
        ci = (theta[i] - half[i], theta[i] + half[i])
        reason = ""
        if not (half[i] <= MAX_RELATIVE_HALF_WIDTH * abs(theta[i])):
            reason = (f"the log does not determine {p.joint}.{p.name}: its 95% interval "
                      f"[{ci[0]:.3g}, {ci[1]:.3g}] {p.unit} is wider than "
                      f"{100 * MAX_RELATIVE_HALF_WIDTH:.0f}% of the value {theta[i]:.3g}")
        if not reason and theta[i] <= 0:
            reason = f"the fit gives {p.joint}.{p.name} = {theta[i]:.3g} {p.unit}, not positive"
        estimate = Estimate(p, None if reason else float(theta[i]),
                            None if reason else (float(ci[0]), float(ci[1])),
                            float(priors[p.name](p)), not reason, reason)
        estimate.equation_error = float(theta_equation[i])
        estimates.append(estimate)
    for joint in joints:
        fitted = {p.name for p in parameters if p.joint == joint}
        for p in _parameters(gimbal, fit, (joint,)):
            if p.name not in fitted:
                estimates.append(Estimate(p, None, None, float(priors[p.name](p)), False,
                                          reasons[joint][p.name]))
    delay_parameter = Parameter(None, "delay", "s")
    if fit_delay:
        delay_estimate = Estimate(delay_parameter, float(delay),
                                  (float(delay - half[-1]), float(delay + half[-1])), None, True)
        if delay >= MAX_DELAY_S * (1 - 1e-6):
            delay_estimate = Estimate(delay_parameter, None, None, None, False,
                                      f"the delay reaches the largest searched, {MAX_DELAY_S:g} s")
        elif half[-1] > max(MAX_RELATIVE_HALF_WIDTH * delay,
                            1.000001 * DELAY_FLOOR_SAMPLES * log.period):
            delay_estimate = Estimate(
                delay_parameter, None, None, None, False,
                f"the log does not determine the delay: its 95% interval "
                f"[{1e3 * (delay - half[-1]):.3g}, {1e3 * (delay + half[-1]):.3g}] ms is wider "
                f"than {100 * MAX_RELATIVE_HALF_WIDTH:.0f}% of the value {1e3 * delay:.3g} ms")
        delay_estimate.equation_error = float(delay_equation)
    else:
        delay_estimate = Estimate(delay_parameter, delay, None, None, True, "")

    residual = problem.residual(theta, delay)
    tau = problem.torque(problem.t - delay - problem.hold)
    step = max(1, int(rate / (2 * cutoff)))
    stats = _residual_stats(residual, tau, problem.use, gimbal.joints, step)
    result = _finish(estimates, delay_estimate, stats, cutoff, problem, gimbal, log, tau,
                     residual, saturated)
    result.output_error = refined
    if refined is not None:
        resolution = encoder_resolution(log.q)
        result.residual["angle"] = _angle_stats(
            refined, gimbal.joints, np.where(quantized(log.q, resolution), resolution, 0.0))
    return result


def _smoothing(gimbal, parameters, theta, bodies, log) -> np.ndarray:
    """Per joint the velocity [rad/s] of F tanh(dq / v): as small as RK4 stays stable on
    at the fit's substep, h F / (M_kk v) = RK4's limit 2.78 over :data:`SMOOTHING_MARGIN`."""
    coulomb = np.array(bodies["coulomb"], float)
    for i, p in enumerate(parameters):
        if p.name == "coulomb":
            coulomb[p.index] = abs(theta[i])
    inertia = gimbal.effective_inertia()
    h = log.period / SMOOTHED_SUBSTEPS
    return np.maximum(SMOOTHING_MARGIN * h * coulomb / (2.78 * inertia), 1e-9)


def _output_error(log, gimbal, parameters, bodies, theta, delay, fit_delay, cutoff, saturated,
                  segment_s, substeps=None, smoothing=None):
    """The output-error refinement (:mod:`.output_error`) from the equation-error fit, or
    None when the log leaves it too few whole segments (then the first fit stands)."""
    from . import output_error

    h = log.period
    samples = max(int(round(segment_s / h)), 20)
    # Segments are cut where a fitted joint's torque saturates; a joint none of whose
    # parameters is fitted (unexcited, saturated) follows its logged motion, prescribed.
    fitted = sorted({list(gimbal.joints).index(p.joint) for p in parameters})
    keep = ~saturated[:, fitted].any(axis=1) if fitted else np.ones(log.samples, bool)
    base = _base_motion(log, gimbal, cutoff)
    q_smooth = _filtered(_lowpass(cutoff, 1 / h), log.q)
    dq = _derivative(q_smooth, h)
    kept = np.array([k not in fitted for k in range(gimbal.n)])
    prescribed = (kept, q_smooth, dq, _second_derivative(q_smooth, h)) \
        if fitted and kept.any() else None
    shooting = output_error.Shooting(log, gimbal, parameters, bodies, samples, keep, base,
                                     fit_delay, int(np.ceil(MAX_DELAY_S / h)) + 1, prescribed,
                                     substeps or output_error.SUBSTEPS, smoothing)
    if shooting.segments < MIN_SEGMENTS:
        return None
    noise = angle_noise(log.q)
    if fitted:
        noise = np.where(np.isin(np.arange(gimbal.n), fitted), noise, np.inf)
    return output_error.fit_output_error(shooting, theta, delay, dq, noise,
                                         max_delay=MAX_DELAY_S)


def _angle_stats(refined, joints, resolution) -> dict[str, Any]:
    """The output-error residual (simulated minus logged angle) per joint."""
    out: dict[str, Any] = {"rms_rad": {}, "rms_counts": {}, "ljung_box_p": {}, "segments":
                           int(refined.starts.size), "iterations": refined.iterations}
    for k, joint in enumerate(joints):
        r = refined.residual[:, :, k]
        out["rms_rad"][joint] = float(np.sqrt(np.mean(r ** 2)))
        out["rms_counts"][joint] = float(out["rms_rad"][joint] / resolution[k]) \
            if resolution[k] > 0 else None
        rows = r - r.mean(axis=1, keepdims=True)
        acf = np.array([np.sum(rows[:, :-lag] * rows[:, lag:]) for lag in
                        range(1, WHITENESS_LAGS + 1)]) / max(np.sum(rows ** 2), 1e-300)
        count = rows.size
        stat = count * (count + 2) * np.sum(acf ** 2 / (count - np.arange(1, WHITENESS_LAGS + 1)))
        out["ljung_box_p"][joint] = float(chi2.sf(stat, WHITENESS_LAGS))
    return out


def _finish(estimates, delay_estimate, stats, cutoff, problem, gimbal, log, tau, residual,
            saturated) -> Fit:
    fit = Fit(estimates=estimates, delay=delay_estimate, residual=stats, cutoff_hz=cutoff,
              samples_used={j: int(problem.use[:, k].sum()) for k, j in enumerate(gimbal.joints)},
              log=log, prediction={"t": problem.t, "measured": tau,
                                   "predicted": np.where(problem.use, tau + residual,
                                                         np.nan), "use": problem.use})
    fit.residual["saturated_share"] = {j: float(np.mean(saturated[:, k]))
                                       for k, j in enumerate(gimbal.joints)}
    return fit


def _best_delay(problem: _Problem, weights: np.ndarray, rate: float) -> float:
    """The delay in [0, MAX_DELAY_S] of least profiled residual (grid, then Brent)."""
    grid = np.arange(0.0, MAX_DELAY_S + 1e-12, DELAY_GRID_SAMPLES / rate)
    costs = np.array([problem.solve(d, weights)[1] for d in grid])
    k = int(np.argmin(costs))
    lo, hi = grid[max(k - 1, 0)], grid[min(k + 1, grid.size - 1)]
    if hi <= lo:
        return float(grid[k])
    found = minimize_scalar(lambda d: problem.solve(d, weights)[1], bounds=(lo, hi),
                            method="bounded", options={"xatol": 1e-4 / rate})
    return float(found.x) if found.fun <= costs[k] else float(grid[k])


def _covariance(problem: _Problem, theta, delay, weights, fit_delay, rate, cutoff) -> np.ndarray:
    """Newey-West covariance of (theta[, delay]) from the weighted residual's Jacobian."""
    use = problem.use
    residual = problem.residual(theta, delay) * weights[None, :]
    jac = problem.regressor * weights[None, :, None]
    if fit_delay:
        # d/dd of -L[tau](t - d - T/2) is +L[tau]'(t - d - T/2)
        slope = problem.torque(problem.t - delay - problem.hold, 1) * weights[None, :]
        jac = np.concatenate([jac, slope[:, :, None]], axis=2)
    jac = np.where(use[:, :, None], jac, 0.0)
    residual = np.where(use, residual, 0.0)
    scores = np.einsum("mnp,mn->mp", jac, residual)
    information = np.einsum("mnp,mnq->pq", jac, jac)
    lags = _correlation_lags(residual, use, floor=int(np.ceil(4 * rate / cutoff)))
    omega = _newey_west(scores, lags)
    inverse = np.linalg.pinv(information)
    return inverse @ omega @ inverse


def _residual_stats(residual, tau, use, joints, step) -> dict[str, Any]:
    out: dict[str, Any] = {"rms": {}, "torque_rms": {}, "explained": {}}
    for k, joint in enumerate(joints):
        rows = use[:, k]
        if not rows.any():
            out["rms"][joint] = out["torque_rms"][joint] = out["explained"][joint] = None
            continue
        r, t = residual[rows, k], tau[rows, k]
        out["rms"][joint] = float(np.sqrt(np.mean(r ** 2)))
        out["torque_rms"][joint] = float(np.sqrt(np.mean((t - t.mean()) ** 2)))
        out["explained"][joint] = float(1 - np.sum(r ** 2) / np.sum((t - t.mean()) ** 2))
    out["whiteness"] = whiteness(residual, use, step, joints)
    return out


def fitted_bodies(fit: Fit, gimbal) -> dict[str, np.ndarray]:
    """The gimbal's body parameters (state order) with the identified values in place."""
    bodies = {k: np.array(v, float) for k, v in gimbal.body_parameters().items()}
    for e in fit.estimates:
        if e.identifiable and e.value is not None:
            bodies[e.parameter.kind][e.parameter.index] = e.value
    return bodies


def validate(fit: Fit, log: BenchLog, gimbal) -> dict[str, Any]:
    """The fitted model on a second log: each segment's start fitted, the parameters and
    the delay held at the fit's, the angles' residual per joint.

    Returns
    -------
    dict
        ``log``, ``rms_rad`` and ``rms_counts`` per joint, ``fit_percent`` per joint
        (100 (1 - |residual| / |angle - its mean|), the System Identification
        Toolbox's NRMSE fit, over the segments), ``segments``.
    """
    from . import output_error

    bodies = fitted_bodies(fit, gimbal)
    delay = fit.delay.value if fit.delay.value is not None else 0.0
    saturated = saturated_samples(log.tau, None)
    h = log.period
    cutoff = default_cutoff(log)
    keep = ~saturated.any(axis=1)
    base = _base_motion(log, gimbal, cutoff)
    samples = max(int(round(output_error.SEGMENT_S / h)), 20)
    shooting = output_error.Shooting(log, gimbal, [], bodies, samples, keep, base, True,
                                     int(np.ceil(MAX_DELAY_S / h)) + 1)
    if shooting.segments < 1:
        raise UserError(f"{log.path}: no whole segment of {samples} samples without a "
                        f"saturated torque to validate on")
    dq = _derivative(_filtered(_lowpass(cutoff, 1 / h), log.q), h)
    noise = angle_noise(log.q)
    result = output_error.fit_output_error(shooting, np.zeros(0), delay, dq, noise,
                                           fix_parameters=True)
    resolution = np.where(quantized(log.q, encoder_resolution(log.q)),
                          encoder_resolution(log.q), 0.0)
    measured = shooting.logged()
    out: dict[str, Any] = {"log": str(log.path), "segments": shooting.segments, "rms_rad": {},
                           "rms_counts": {}, "fit_percent": {}}
    for k, joint in enumerate(gimbal.joints):
        r = result.residual[:, :, k]
        spread = measured[:, :, k] - measured[:, :, k].mean()
        out["rms_rad"][joint] = float(np.sqrt(np.mean(r ** 2)))
        out["rms_counts"][joint] = float(out["rms_rad"][joint] / resolution[k]) \
            if resolution[k] > 0 else None
        norm = np.linalg.norm(spread)
        out["fit_percent"][joint] = float(100 * (1 - np.linalg.norm(r) / norm)) if norm > 0 \
            else None
    out["prediction"] = {"starts": result.starts, "simulated": result.simulated,
                         "measured": measured}
    return out
