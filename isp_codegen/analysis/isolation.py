"""Disturbance rejection: the camera's inertial rate over the base rate, against frequency.

For each joint j and frequency f, the base turns about its own axis j alone, its
Euler angle a sinusoid whose rate has amplitude ``amplitude`` [rad/s] (the other
axes still), and the compiled closed loop flies it from the reference
(``simulate``, the plant starting on the reference). The camera's inertial
rate is w_roll in R (the generated ``kinematics``); its component about the
same axis, and the base rate's, are fitted with a sine and cosine at f (and a
constant) over the last ``periods`` periods, after the loop's slowest mode has
settled. The ratio of the two amplitudes is the isolation at f: 1 means the
camera turns with the boat, 0 that it stays inertially still.

Beside it, the linear prediction |G_jj(i 2 pi f)| of ``LinearModel.isolation_ss``
at the same operating point. The nonlinear loop is flown twice: with the
gimbal's friction, and without its Coulomb part, which the linear model leaves
out (it has no linearization at dq = 0); there the two agree at small
amplitudes. Friction is what couples a balanced gimbal to the base at all:
without any, base rotation about a joint's axis reaches the camera only
through the small inertial cross-coupling, and both curves are ~0. For smc
the linear model is that of its linear part only (sign(s) has none).
"""
from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, replace
from typing import Any

import numpy as np

from .. import model
from ..config import Config, SineSettings
from ..motion import SineMotion
from .linearize import OPERATING_POINT, LinearModel, linearize

#: Default sweep: 0.05 to 50 Hz.
LOW_HZ, HIGH_HZ = 0.05, 50.0
#: Frequencies per decade of the default sweep (3 decades: 10 frequencies).
PER_DECADE = 3
#: Base rate amplitude of each sine [rad/s] (2.9 deg/s, a moderate boat's): small enough for the
#: laws to stay in their linear region (s stays far below the fuzzy sets'
#: 0.2 rad/s) and the angles below 10 deg at 0.05 Hz. Coulomb friction's share falls as
#: the amplitude grows (its torque does not grow with it): try --amplitude.
AMPLITUDE = 0.05
#: Periods fitted at each frequency (after the settling time).
PERIODS = 2
#: Settle for this many time constants of the loop's slowest mode first (e^-6 = 0.25%).
SETTLE_TIME_CONSTANTS = 6.0
#: Log at least this many samples per period of the sine.
SAMPLES_PER_PERIOD = 40
#: A pole slower than this [rad/s] is a frozen state's zero, not a settling mode.
_ZERO_POLE = 1e-9


def default_frequencies(per_decade: int = PER_DECADE) -> np.ndarray:
    """LOW_HZ to HIGH_HZ, ``per_decade`` frequencies a decade, both ends included [Hz]."""
    count = int(round(per_decade * math.log10(HIGH_HZ / LOW_HZ))) + 1
    return np.logspace(math.log10(LOW_HZ), math.log10(HIGH_HZ), count)


def fundamental(t: np.ndarray, x: np.ndarray, frequency: float) -> np.ndarray:
    """Amplitude of each column's component at ``frequency`` [Hz], least squares.

    Parameters
    ----------
    t : ndarray (n,) [s]; x : ndarray (n, k)

    Returns
    -------
    ndarray (k,): sqrt(a^2 + b^2) of the fit a sin + b cos + c.
    """
    arg = 2 * np.pi * frequency * t
    basis = np.column_stack([np.sin(arg), np.cos(arg), np.ones_like(t)])
    coef, *_ = np.linalg.lstsq(basis, x, rcond=None)
    return np.hypot(coef[0], coef[1])


def settle_time(linear: LinearModel) -> float:
    """SETTLE_TIME_CONSTANTS over the slowest moving pole's decay rate [s]."""
    rates = [-p.real for p in linear.poles if abs(p) > _ZERO_POLE and p.real < 0]
    return SETTLE_TIME_CONSTANTS / min(rates) if rates else 0.0


def without_coulomb(config: Config) -> Config:
    """``config`` with the Coulomb friction taken out (viscous friction kept)."""
    return replace(config, gimbal=replace(config.gimbal,
                                          coulomb=np.zeros_like(config.gimbal.coulomb)))


def linear_isolation(linear: LinearModel, frequencies: np.ndarray) -> np.ndarray:
    """|G_jj(i 2 pi f)| per frequency and joint, shape (len(frequencies), m)."""
    system = linear.isolation_ss()
    out = np.empty((len(frequencies), len(linear.joints)))
    for k, f in enumerate(frequencies):
        response = np.asarray(system(2j * np.pi * f)).reshape(len(linear.joints), -1)
        out[k] = np.abs(np.diag(response))
    return out


def nonlinear_point(controller: str, config: Config, joint: int, frequency: float,
                    amplitude: float, periods: int, settle: float) -> float:
    """The isolation ratio of the compiled loop at one frequency, base turning about ``joint``."""
    from ..simulate import simulate

    m = len(config.gimbal.viscous)
    omega = 2 * np.pi * frequency
    angle = np.zeros(m)
    angle[joint] = math.degrees(amplitude / omega)
    motion = SineMotion(SineSettings(amplitude_deg=angle, frequency=np.full(m, frequency),
                                     phase_deg=np.zeros(m)))
    step = config.simulation.step
    log_every = max(1, min(config.simulation.log_every,
                           int(1.0 / (frequency * SAMPLES_PER_PERIOD * step))))
    duration = settle + periods / frequency
    result = simulate(controller, motion, duration, config, log_every=log_every,
                      q0=np.zeros(m))
    keep = result.t >= result.t[-1] - periods / frequency - 1e-12
    kin = model.load("kinematics").map(int(np.count_nonzero(keep)))
    w_cam = np.array(kin(result.q[keep].T, result.dq[keep].T, result.w[keep].T)[2]).T
    t = result.t[keep]
    camera = fundamental(t, w_cam[:, [joint]], frequency)[0]
    base = fundamental(t, result.w[keep][:, [joint]], frequency)[0]
    return float(camera / base)


@dataclass
class Sweep:
    """One controller's isolation curves, per joint: frequency along the first axis."""

    nonlinear: np.ndarray
    linear: np.ndarray


def sweep(controller: str, config: Config, frequencies: np.ndarray,
          amplitude: float = AMPLITUDE, periods: int = PERIODS,
          progress: Callable[[str], None] | None = None) -> Sweep:
    """Nonlinear and linear isolation of ``controller`` with ``config``'s gimbal.

    Returns
    -------
    Sweep
        ``nonlinear`` and ``linear``, each (len(frequencies), m) [-].
    """
    from ..run_spec import loop_options

    linear = linearize(controller, config.gimbal, getattr(config, controller),
                       plant=config.simulation.plant, options=loop_options(config))
    settle = settle_time(linear)
    m = len(linear.joints)
    nonlinear = np.empty((len(frequencies), m))
    for j in range(m):
        for k, f in enumerate(frequencies):
            nonlinear[k, j] = nonlinear_point(controller, config, j, float(f), amplitude,
                                              periods, settle)
        if progress is not None:
            progress(f"{controller} {linear.joints[j]}")
    return Sweep(nonlinear=nonlinear, linear=linear_isolation(linear, frequencies))


def isolation_payload(controllers, config: Config, frequencies: np.ndarray,
                      amplitude: float = AMPLITUDE, periods: int = PERIODS,
                      viscous_only: bool = True,
                      progress: Callable[[str], None] | None = None) -> dict[str, Any]:
    """The JSON of `isp isolation` (the contract's shape, with the viscous-only curve beside).

    ``controllers.C.JOINT`` has ``nonlinear`` (the config's friction, Coulomb
    included), ``linear`` (the linear model, which has the viscous part only)
    and, with ``viscous_only``, ``nonlinear_viscous_only`` (the compiled loop
    without Coulomb friction: what the linear model describes); each a list
    over ``frequencies_hz``.
    """
    from ..analysis.linearize import axis_names

    joints = axis_names(len(config.gimbal.viscous))
    out: dict[str, Any] = {
        "frequencies_hz": [float(f) for f in frequencies],
        "base_rate_amplitude_rad_s": amplitude,
        "periods": periods,
        "quantity": "amplitude of the camera's inertial rate (w_roll in R, about the "
                    "excited axis) over the base rate's, at the excitation frequency",
        "operating_point": OPERATING_POINT,
        "friction": {"viscous": config.gimbal.viscous.tolist(),
                     "coulomb": config.gimbal.coulomb.tolist(),
                     "viscous_only": "the same gimbal with coulomb = 0"},
        "controllers": {},
    }
    for controller in controllers:
        per_joint: dict[str, dict[str, list[float]]] = {j: {} for j in joints}
        result = sweep(controller, config, frequencies, amplitude, periods, progress)
        for k, joint in enumerate(joints):
            per_joint[joint]["nonlinear"] = result.nonlinear[:, k].tolist()
            per_joint[joint]["linear"] = result.linear[:, k].tolist()
        if viscous_only:
            result = sweep(controller, without_coulomb(config), frequencies, amplitude,
                           periods, progress)
            for k, joint in enumerate(joints):
                per_joint[joint]["nonlinear_viscous_only"] = result.nonlinear[:, k].tolist()
        out["controllers"][controller] = per_joint
    return out
