"""Disturbance rejection: the camera's inertial rate over the base rate, against frequency.

For each joint j of the gimbal (a preset or a file, two or three joints) and
frequency f, the base turns about joint j's axis alone (the axis of B, x, y or
z, that the joint turns about at q = 0, its sign dropped), its Euler angle a
sinusoid whose rate has amplitude ``amplitude`` [rad/s] (the other axes still),
and the compiled closed loop flies it from q = 0 (``simulate``'s ``fly``, the
plant starting on the reference). The camera's inertial rate is the gimbal's
``kinematics`` output for its first joint, in the camera's frame (w_roll in R on
the paper's gimbal); its component about the same axis, and the base rate's,
are fitted with a sine and cosine at f (and a constant) over the last
``periods`` periods, after the loop's slowest mode has settled. The ratio of
the two amplitudes is the isolation at f: 1 means the camera turns with the
boat, 0 that it stays inertially still.

Beside it, the linear prediction |G_jj(i 2 pi f)| of ``LinearModel.isolation_ss``
at the same operating point. The nonlinear loop is flown twice: with the
gimbal's friction, and without its Coulomb part, which the linear model leaves
out (it has no linearization at dq = 0); there the two agree at small
amplitudes. Friction is what couples a balanced gimbal to the base at all:
without any, base rotation about a joint's axis reaches the camera only
through the small inertial cross-coupling, and both curves are ~0. For smc
the linear model is that of its linear part only (sign(s) has none).

Step convergence (``[health] step_convergence``, on by default): the friction curve is
flown again at half the step (the log at the same instants, the fit over the same
periods), and ``convergence`` holds, per frequency, the relative change of the ratio,
|r(h/2) - r(h)| / |r(h/2)|. A change past ``[health] convergence_rtol`` is listed in
``problems`` and marked in the table: Coulomb friction is a sign(dq) that fixed-step
RK4 integrates at h |lambda| near its limit, and at the default step its ratio at low
frequencies is not converged. The curve without Coulomb friction and the linear one
are not checked (smooth, and exact).
"""
from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, replace
from typing import Any

import numpy as np

from ..config import Config, SineSettings
from ..errors import UserError
from ..gimbal.gimbal_model import GimbalModel, gimbal_model
from ..motion import SineMotion
from .linearize import (
    BASE_AXES,
    OPERATING_POINT,
    LinearModel,
    joint_axes,
    linearize,
    run_spec,
    without_coulomb,
)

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


def default_frequencies(per_decade: int = PER_DECADE, low: float = LOW_HZ,
                        high: float = HIGH_HZ) -> np.ndarray:
    """``low`` to ``high`` [Hz] (default LOW_HZ to HIGH_HZ), ``per_decade`` frequencies a
    decade (at least the two ends), both ends included [Hz]."""
    count = max(2, int(round(per_decade * math.log10(high / low))) + 1)
    return np.logspace(math.log10(low), math.log10(high), count)


def check_band(low: float, high: float, step: float) -> None:
    """The sweep's band [Hz]: positive, ``low`` < ``high``, and ``high`` below the Nyquist
    frequency 1 / (2 ``step``) of the plant's step [s]; a ``UserError`` naming the flag."""
    if not (math.isfinite(low) and low > 0):
        raise UserError(f"--min-frequency must be a positive frequency in Hz, got {low:g}")
    if not (math.isfinite(high) and high > 0):
        raise UserError(f"--max-frequency must be a positive frequency in Hz, got {high:g}")
    if not low < high:
        raise UserError(f"--min-frequency {low:g} Hz must be below --max-frequency {high:g} Hz")
    nyquist = 0.5 / step
    if not high < nyquist:
        raise UserError(f"--max-frequency {high:g} Hz must be below the step's Nyquist "
                        f"frequency 1 / (2 x {step:g} s) = {nyquist:g} Hz: use a smaller "
                        f"[simulation] step")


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


def linear_isolation(linear: LinearModel, frequencies: np.ndarray) -> np.ndarray:
    """|G_aa(i 2 pi f)| per frequency and joint, shape (len(frequencies), m): the camera's
    rate about a joint's axis a over the base rate about it."""
    system = linear.isolation_ss()
    out = np.empty((len(frequencies), len(linear.joints)))
    axes = np.asarray(linear.joint_axes)
    for k, f in enumerate(frequencies):
        response = np.asarray(system(2j * np.pi * f)).reshape(len(BASE_AXES), len(BASE_AXES))
        out[k] = np.abs(response[axes, axes])
    return out


def _camera_rate(model: GimbalModel, result, keep: np.ndarray) -> np.ndarray:
    """The camera's inertial rate in its frame over the kept rows, shape (k, 3) [rad/s]."""
    count = int(np.count_nonzero(keep))
    kinematics = model.function("kinematics").map(count)
    return np.array(kinematics(q=result.q[keep].T, dq=result.dq[keep].T,
                               ddq=np.zeros((model.n, count)), w=result.w[keep].T,
                               dw=result.dw[keep].T)[f"w_{model.joints[0]}"]).T


def half_step(config: Config) -> Config:
    """``config`` with its step halved and its log every twice as many steps (the same
    instants)."""
    sim = config.simulation
    return replace(config, simulation=replace(sim, step=sim.step / 2, log_every=2 * sim.log_every))


def point_log_every(config: Config, frequency: float) -> int:
    """Log every this many steps at ``frequency``: SAMPLES_PER_PERIOD a period at least."""
    step = config.simulation.step
    return max(1, min(config.simulation.log_every,
                      int(1.0 / (frequency * SAMPLES_PER_PERIOD * step))))


def nonlinear_point(spec, model: GimbalModel, axis: int, frequency: float,
                    amplitude: float, periods: int, settle: float, config: Config, *,
                    log_every: int | None = None) -> float:
    """The isolation ratio of the compiled loop at one frequency, base turning about
    B's axis ``axis`` (0 x, 1 y, 2 z).

    ``spec`` is the run (``run_spec.RunSpec``: controller, gimbal, bodies, gains), its
    duration and logging set here; ``config`` gives the step and logging period
    (``log_every``: log every this many steps instead, as a half-step rerun does). On
    an imbalanced gimbal, q = 0 at rest is not an equilibrium: gravity's torque sets
    off a transient of the loop's slow modes that the fit would take for response.
    The same run on a still base is flown beside it and its camera rate taken out
    (to first order the response to the base's motion is what is left).
    """
    from ..loop.run_spec import RunSpec
    from ..loop.simulate import fly

    omega = 2 * np.pi * frequency
    log_every = point_log_every(config, frequency) if log_every is None else log_every
    duration = settle + periods / frequency

    def run(scale: float):
        angle = np.zeros(len(BASE_AXES))
        angle[axis] = scale * math.degrees(amplitude / omega)
        motion = SineMotion(SineSettings(amplitude_deg=angle, frequency=np.full(3, frequency),
                                         phase_deg=np.zeros(3)))
        timed = RunSpec.build(spec.controller, config, duration=duration, log_every=log_every,
                              plant=spec.plant, motion=motion, gimbal=model)
        timed = replace(timed, bodies=spec.bodies, law_params=spec.law_params)
        return fly(timed, motion, q0=np.zeros(model.n))

    result = run(1.0)
    keep = result.t >= result.t[-1] - periods / frequency - 1e-12
    w_cam = _camera_rate(model, result, keep)
    if model.imbalanced():
        w_cam = w_cam - _camera_rate(model, run(0.0), keep)
    t = result.t[keep]
    camera = fundamental(t, w_cam[:, [axis]], frequency)[0]
    base = fundamental(t, result.w[keep][:, [axis]], frequency)[0]
    return float(camera / base)


@dataclass
class Sweep:
    """One controller's isolation curves, per joint: frequency along the first axis;
    ``convergence``, the nonlinear curve's relative change at half the step (None when
    not checked)."""

    nonlinear: np.ndarray
    linear: np.ndarray
    convergence: np.ndarray | None = None


def sweep(controller: str, config: Config, frequencies: np.ndarray,
          amplitude: float = AMPLITUDE, periods: int = PERIODS,
          progress: Callable[[str], None] | None = None,
          gimbal: GimbalModel | str | None = None, coulomb: bool = True,
          converge: bool = False) -> Sweep:
    """Nonlinear and linear isolation of ``controller`` with ``config`` on ``gimbal``.

    Parameters
    ----------
    config : Config made for ``gimbal`` (None: the paper preset)
    coulomb : False flies the gimbal with its Coulomb friction set to zero
    converge : also fly each point at half the step (``Sweep.convergence``)

    Returns
    -------
    Sweep
        ``nonlinear`` and ``linear``, each (len(frequencies), m) [-], joints in state order.
    """
    model = gimbal_model(gimbal)
    spec = run_spec(controller, config, model)
    if not coulomb:
        spec = replace(spec, bodies=without_coulomb(spec.bodies))
    linear = linearize(spec)
    settle = settle_time(linear)
    m = len(linear.joints)
    nonlinear = np.empty((len(frequencies), m))
    convergence = np.empty((len(frequencies), m)) if converge else None
    for j in range(m):
        for k, f in enumerate(frequencies):
            nonlinear[k, j] = nonlinear_point(spec, model, linear.joint_axes[j], float(f),
                                              amplitude, periods, settle, config)
            if converge:
                fine = nonlinear_point(spec, model, linear.joint_axes[j], float(f), amplitude,
                                       periods, settle, half_step(config),
                                       log_every=2 * point_log_every(config, float(f)))
                convergence[k, j] = abs(fine - nonlinear[k, j]) / abs(fine) if fine else 0.0
        if progress is not None:   # the two sweeps of isolation_payload told apart
            progress(f"{controller} {linear.joints[j]} "
                     f"({'with friction' if coulomb else 'without Coulomb friction'})")
    return Sweep(nonlinear=nonlinear, linear=linear_isolation(linear, frequencies),
                 convergence=convergence)


def isolation_payload(controllers, config: Config, frequencies: np.ndarray,
                      amplitude: float = AMPLITUDE, periods: int = PERIODS,
                      viscous_only: bool = True,
                      progress: Callable[[str], None] | None = None,
                      gimbal: GimbalModel | str | None = None) -> dict[str, Any]:
    """The JSON of `isp isolation` (the contract's shape, with the viscous-only curve beside).

    ``controllers.C.JOINT`` (the gimbal's joints) has ``nonlinear`` (the gimbal's
    friction, Coulomb included), ``linear`` (the linear model, which has the
    viscous part only) and, with ``viscous_only``, ``nonlinear_viscous_only`` (the
    compiled loop without Coulomb friction: what the linear model describes); each a
    list over ``frequencies_hz``. ``excited_axes``: the axis of B the base turns
    about for each joint.
    """
    model = gimbal_model(gimbal)
    joints = list(model.joints)
    bodies = model.body_parameters(config.gimbal)
    out: dict[str, Any] = {
        "gimbal": model.describe(),
        "joints": joints,
        "frequencies_hz": [float(f) for f in frequencies],
        "base_rate_amplitude_rad_s": amplitude,
        "periods": periods,
        "quantity": f"amplitude of the camera's inertial rate (w_{joints[0]} in its frame, "
                    "about the excited axis) over the base rate's, at the excitation frequency",
        "excited_axes": {j: BASE_AXES[a] for j, a in zip(joints, joint_axes(model))},
        "operating_point": OPERATING_POINT,
        "friction": {**{name: dict(zip(joints, np.asarray(bodies[name], float).tolist()))
                        for name in ("viscous", "coulomb")},
                     "viscous_only": "the same gimbal with coulomb = 0"},
        "controllers": {},
    }
    health = config.health
    converge = health.step_convergence
    if converge:
        out["step_convergence"] = {"step_s": config.simulation.step,
                                   "half_step_s": config.simulation.step / 2,
                                   "tolerance": health.convergence_rtol,
                                   "curve": "nonlinear (with the gimbal's friction)"}
    out["problems"] = []
    for controller in controllers:
        per_joint: dict[str, dict[str, list[float]]] = {j: {} for j in joints}
        result = sweep(controller, config, frequencies, amplitude, periods, progress, model,
                       converge=converge)
        for k, joint in enumerate(joints):
            per_joint[joint]["nonlinear"] = result.nonlinear[:, k].tolist()
            per_joint[joint]["linear"] = result.linear[:, k].tolist()
            if converge:
                changes = result.convergence[:, k]
                per_joint[joint]["convergence"] = changes.tolist()
                over = [(float(f), float(c)) for f, c in zip(frequencies, changes)
                        if c > health.convergence_rtol]
                if over:
                    out["problems"].append(
                        f"{controller} {joint}: the isolation with friction is not converged in "
                        f"the step at " + ", ".join(f"{f:.3g} Hz ({100 * c:.2g}%)"
                                                    for f, c in over)
                        + f" when it halves to {config.simulation.step / 2:g} s "
                        f"[health.convergence_rtol {100 * health.convergence_rtol:g}%] - use a "
                        f"smaller step ([simulation] step)")
        if viscous_only:
            result = sweep(controller, config, frequencies, amplitude, periods, progress, model,
                           coulomb=False)
            for k, joint in enumerate(joints):
                per_joint[joint]["nonlinear_viscous_only"] = result.nonlinear[:, k].tolist()
        out["controllers"][controller] = per_joint
    return out


def format_isolation(payload: dict) -> str:
    """A table per controller: frequency, then nonlinear / linear per joint."""
    lines = [f"Isolation |camera rate| / |base rate| (base rate {payload['base_rate_amplitude_rad_s']:g}"
             " rad/s). Each cell is nl / no-C / lin: the nonlinear loop with the gimbal's "
             "friction / the nonlinear loop without Coulomb friction / the linear model"]
    if "excited_axes" in payload:
        lines.append(f"gimbal {payload['gimbal']['name']}: the base turns about "
                     + ", ".join(f"{axis} for {joint}"
                                 for joint, axis in payload["excited_axes"].items()))
    lines.append("")
    for name, joints in payload["controllers"].items():
        head = ["f [Hz]"] + [f"{j} nl / no-C / lin" for j in joints]
        rows = []
        for k, f in enumerate(payload["frequencies_hz"]):
            cells = [f"{f:.3g}"]
            for curves in joints.values():
                nv = curves.get("nonlinear_viscous_only")
                tolerance = payload.get("step_convergence", {}).get("tolerance", math.inf)
                mark = "*" if (curves.get("convergence") or [0.0] * (k + 1))[k] > tolerance \
                    else ""
                cells.append(f"{mark}{curves['nonlinear'][k]:.2e} / "
                             f"{'-' if nv is None else format(nv[k], '.2e')} / "
                             f"{curves['linear'][k]:.2e}")
            rows.append(cells)
        widths = [max(len(r[i]) for r in [head, *rows]) for i in range(len(head))]
        lines.append(name)
        lines += ["  " + "  ".join(c.rjust(w) for c, w in zip(r, widths)) for r in [head, *rows]]
        lines.append("")
    if "step_convergence" in payload:
        conv = payload["step_convergence"]
        lines.append(f"*: not converged in the step: the nonlinear ratio with friction moves "
                     f"more than {100 * conv['tolerance']:g}% when the step halves from "
                     f"{conv['step_s']:g} to {conv['half_step_s']:g} s (JSON: "
                     f"controllers.C.JOINT.convergence)")
        lines += [f"  {line}" for line in payload.get("problems", [])]
        lines.append("")
    return "\n".join(lines)


class Isolation(dict):
    """The JSON object of `isp isolation` (a dict: the contract's keys), with
    :meth:`to_json` (the object) and :meth:`to_table` (the text `isp isolation` prints)."""

    def to_json(self) -> dict[str, Any]:
        return dict(self)

    def to_table(self) -> str:
        return format_isolation(self)


def isolation(controllers=None, config: Config | None = None, *,
              gimbal: GimbalModel | str | None = None, per_decade: int = PER_DECADE,
              amplitude: float = AMPLITUDE, periods: int = PERIODS,
              progress: Callable[[str], None] | None = None,
              min_frequency: float = LOW_HZ, max_frequency: float = HIGH_HZ) -> Isolation:
    """Disturbance rejection against frequency on ``gimbal`` (``isolation_payload`` at
    :func:`default_frequencies`), as an :class:`Isolation`.

    Parameters
    ----------
    controllers : names (default: every controller).
    config : a Config made for ``gimbal`` (None: its defaults).
    per_decade : frequencies per decade from ``min_frequency`` to ``max_frequency``.
    amplitude : the base rate's amplitude [rad/s].
    periods : periods fitted at each frequency.
    min_frequency, max_frequency : the sweep's band [Hz] (default 0.05 to 50 Hz; checked
        by :func:`check_band` against the config's step).
    """
    from ..config import default_config
    from ..params import CONTROLLERS

    model = gimbal_model(gimbal)
    config = config if config is not None else default_config(model)
    controllers = list(CONTROLLERS) if controllers is None else list(controllers)
    check_band(min_frequency, max_frequency, config.simulation.step)
    frequencies = default_frequencies(per_decade, min_frequency, max_frequency)
    return Isolation(isolation_payload(controllers, config, frequencies,
                                       amplitude, periods, progress=progress, gimbal=model))
