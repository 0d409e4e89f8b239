"""The excitation a rig plays to identify a gimbal's joints: what ``isp experiment`` writes.

Each joint gets its own torque signal (the feed-forward of the rig's loop, [N m]):

- ``multisine`` (the default): sines on the harmonics of 1 / duration within the
  band, each joint on its own interleaved lines (joint k of n takes every n-th line
  from the k-th), so that the joints' responses are told apart by frequency, with
  Schroeder's phases (a low crest factor: more power for the same peak torque);
- ``chirp``: a logarithmic sweep over the band, one per joint, staggered in phase;
- ``prbs``: a maximum-length pseudo-random binary sequence (a linear-feedback shift
  register) clocked at 2.5 times the band's top, one seed per joint.

The rig may hold each joint with a weak PD loop, ``tau = plan - kp q - kd dq``
(q from the joint's zero at the start, dq its encoder rate), of bandwidth
``hold_hz`` and damping ratio ``hold_damping`` on the joint's effective inertia
M_kk (at q = 0): kp = M_kk (2 pi hold_hz)^2, kd = 2 zeta M_kk (2 pi hold_hz). The
holding keeps a joint near its zero without hiding its inertia: well above
hold_hz the joint answers the torque as a free inertia.

Each joint's plan is scaled down, if need be, until the linear joint (its
effective inertia, viscous friction and the holding loop) stays within
``joint_range`` [rad] of its zero and the total torque (plan and holding) within
``share`` of the motor's torque limit. Coulomb friction, left out of that model,
only shortens the excursion.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..errors import UserError

SIGNALS = ("multisine", "chirp", "prbs")
#: Defaults: the band [Hz], duration [s], rate [Hz], holding bandwidth [Hz] and damping.
DEFAULT_BAND = (0.5, 20.0)
DEFAULT_DURATION = 30.0
DEFAULT_RATE = 1000.0
DEFAULT_HOLD_HZ = 1.0
DEFAULT_HOLD_DAMPING = 0.7
DEFAULT_RANGE = 0.5        # [rad] either side of the joint's zero
#: Share of the motor's torque the plan and the holding loop may take together: the
#: rest is headroom for friction and the gravity of an imbalanced body.
TORQUE_SHARE = 0.8
#: PRBS: clock rate over the band's top; shift register length (2^10 - 1 states).
PRBS_CLOCK_OVER_BAND = 2.5
PRBS_BITS = 10
#: Start and end ramps of the plan [s] (a raised cosine): no step of torque at either end.
RAMP_S = 0.5


@dataclass(frozen=True)
class Plan:
    """An excitation plan: ``t`` (m,) [s], ``tau`` (m, n) [N m] in ``joints`` order,
    the holding gains ``kp`` [N m/rad], ``kd`` [N m s/rad], and the predicted peak
    excursion [rad] and peak total torque [N m] of each joint."""

    t: np.ndarray
    tau: np.ndarray
    joints: tuple[str, ...]
    signal: str
    band: tuple[float, float]
    rate: float
    kp: np.ndarray
    kd: np.ndarray
    peak_angle: np.ndarray
    peak_torque: np.ndarray
    torque_limit: np.ndarray
    joint_range: float
    effective_inertia: np.ndarray


def _ramp(t: np.ndarray, duration: float) -> np.ndarray:
    ramp = min(RAMP_S, duration / 10)
    w = np.ones_like(t)
    rise = t < ramp
    w[rise] = 0.5 - 0.5 * np.cos(np.pi * t[rise] / ramp)
    fall = t > duration - ramp
    w[fall] = 0.5 - 0.5 * np.cos(np.pi * (duration - t[fall]) / ramp)
    return w


def _multisine(t: np.ndarray, duration: float, band, n: int) -> np.ndarray:
    lines = np.arange(max(1, int(np.ceil(band[0] * duration))), int(np.floor(band[1] * duration)) + 1)
    if lines.size < n:
        raise UserError(f"--band {band[0]:g},{band[1]:g} Hz over --duration {duration:g} s holds "
                        f"{lines.size} harmonics of 1/duration, fewer than the {n} joints need: "
                        f"widen the band or lengthen the run")
    out = np.zeros((t.size, n))
    for k in range(n):
        own = lines[k::n]
        count = own.size
        phases = -np.pi * np.arange(1, count + 1) * np.arange(count) / count   # Schroeder
        out[:, k] = np.sin(2 * np.pi * np.outer(t, own / duration) + phases).sum(axis=1)
    return out


def _chirp(t: np.ndarray, duration: float, band, n: int) -> np.ndarray:
    from scipy.signal import chirp
    return np.stack([chirp(t, band[0], duration, band[1], method="logarithmic",
                           phi=-90 + 360 * k / n) for k in range(n)], axis=1)


def _prbs(t: np.ndarray, band, n: int, rate: float) -> np.ndarray:
    from scipy.signal import max_len_seq
    clock = PRBS_CLOCK_OVER_BAND * band[1]
    hold = max(1, int(round(rate / clock)))
    out = np.zeros((t.size, n))
    period = 2 ** PRBS_BITS - 1
    for k in range(n):
        state = np.zeros(PRBS_BITS, dtype=np.int8)
        state[(np.arange(PRBS_BITS) * (k + 1)) % PRBS_BITS] = 1    # a distinct start per joint
        sequence = max_len_seq(PRBS_BITS, state=state)[0].astype(float) * 2 - 1
        bits = sequence[(np.arange(t.size) // hold) % period]
        out[:, k] = bits
    return out


def _response(signal: np.ndarray, rate: float, inertia: float, damping: float, kp: float,
              kd: float) -> tuple[np.ndarray, np.ndarray]:
    """The linear joint's angle [rad] and holding torque [N m] for the plan ``signal``."""
    from scipy.signal import lsim

    t = np.arange(signal.size) / rate
    _, q, _ = lsim(([1.0], [inertia, damping + kd, kp]), signal, t)
    dq = np.gradient(q, 1.0 / rate)
    return q, -kp * q - kd * dq


def excitation(joints, effective_inertia, viscous, torque_limit, *, signal: str = "multisine",
               band=DEFAULT_BAND, duration: float = DEFAULT_DURATION, rate: float = DEFAULT_RATE,
               hold_hz: float = DEFAULT_HOLD_HZ, hold_damping: float = DEFAULT_HOLD_DAMPING,
               joint_range: float = DEFAULT_RANGE, excite=None) -> Plan:
    """The plan of :mod:`this module <isp_codegen.identify.experiment>`.

    Parameters
    ----------
    joints : tuple of str
        The gimbal's joints (state order).
    effective_inertia, viscous : ndarray (n,)
        M_kk at q = 0 [kg m^2] and the prior viscous friction [N m s].
    torque_limit : ndarray (n,)
        The motors' torque limits [N m] (finite, > 0).
    signal, band, duration, rate, hold_hz, hold_damping, joint_range : see the module.
    excite : iterable of str, optional
        The joints to excite (default all); the others get no plan, only the holding.

    Raises
    ------
    UserError
        A band beyond the rate's Nyquist frequency or below 1 / duration, an unknown
        signal or joint.
    """
    joints = tuple(joints)
    n = len(joints)
    if signal not in SIGNALS:
        raise UserError(f"--signal {signal}: unknown (one of {', '.join(SIGNALS)})")
    lo, hi = band
    if not 0 < lo < hi:
        raise UserError(f"--band {lo:g},{hi:g}: needs 0 < low < high [Hz]")
    if hi > rate / 4:
        raise UserError(f"--band {lo:g},{hi:g}: its top must stay below a quarter of --rate "
                        f"{rate:g} Hz ({rate / 4:g} Hz), so that each period has samples enough")
    if lo * duration < 1:
        raise UserError(f"--band {lo:g},{hi:g}: its low end must be at least 1/--duration "
                        f"({1 / duration:g} Hz): a run of {duration:g} s holds no slower period")
    if not 0 < joint_range <= np.pi:
        raise UserError(f"--range {joint_range:g}: must lie in (0, pi] rad")
    excite = set(joints if excite is None else excite)
    unknown = sorted(excite - set(joints))
    if unknown:
        raise UserError(f"--joint {', '.join(unknown)}: no such joint (joints: {', '.join(joints)})")
    m = int(round(duration * rate))
    t = np.arange(m) / rate
    order = [k for k in range(n) if joints[k] in excite]
    shapes = {"multisine": lambda: _multisine(t, duration, band, len(order)),
              "chirp": lambda: _chirp(t, duration, band, len(order)),
              "prbs": lambda: _prbs(t, band, len(order), rate)}[signal]()
    omega = 2 * np.pi * hold_hz
    inertia = np.asarray(effective_inertia, float)
    kp = inertia * omega ** 2
    kd = 2 * hold_damping * inertia * omega
    limit = np.asarray(torque_limit, float)
    tau = np.zeros((m, n))
    peak_angle, peak_torque = np.zeros(n), np.zeros(n)
    window = _ramp(t, duration)
    for column, k in enumerate(order):
        shape = shapes[:, column] * window
        shape /= np.max(np.abs(shape))
        q, hold = _response(shape, rate, inertia[k], float(viscous[k]), kp[k], kd[k])
        # Linear in the amplitude: the largest amplitude within both bounds.
        amplitude = min(TORQUE_SHARE * limit[k] / np.max(np.abs(shape + hold)),
                        joint_range / max(np.max(np.abs(q)), 1e-300))
        tau[:, k] = amplitude * shape
        peak_angle[k] = amplitude * np.max(np.abs(q))
        peak_torque[k] = amplitude * np.max(np.abs(shape + hold))
    return Plan(t=t, tau=tau, joints=joints, signal=signal, band=(float(lo), float(hi)),
                rate=float(rate), kp=kp, kd=kd, peak_angle=peak_angle, peak_torque=peak_torque,
                torque_limit=limit, joint_range=float(joint_range), effective_inertia=inertia)


def plan_csv(plan: Plan, gimbal_name: str, hold_hz: float, hold_damping: float,
             command: str) -> str:
    """The plan as CSV: a header of ``#`` comments (what to play and what to log), then
    ``t [s]`` and ``tau_<joint> [N m]`` at the plan's rate."""
    joints = plan.joints
    lines = [
        f"# Identification plan for gimbal {gimbal_name}, written by: {command}",
        f"# signal {plan.signal}, band {plan.band[0]:g} to {plan.band[1]:g} Hz, "
        f"{plan.t.size} samples at {plan.rate:g} Hz ({plan.t.size / plan.rate:g} s)",
        "# Play tau_<joint> as each motor's torque command, sample by sample, on top of the",
        "# holding loop  tau = tau_<joint> - kp (q - q0) - kd dq  (q0 the angle at the start,",
        "# dq the encoder's rate),"
        + (f" of {hold_hz:g} Hz bandwidth, damping ratio {hold_damping:g}:" if hold_hz > 0
           else " here none (kp = kd = 0):"),
    ]
    for k, joint in enumerate(joints):
        lines.append(f"#   {joint}: kp = {plan.kp[k]:.6g} N m/rad, kd = {plan.kd[k]:.6g} N m s/rad "
                     f"(M_kk {plan.effective_inertia[k]:.4g} kg m^2); predicted peak "
                     f"{plan.peak_angle[k]:.3g} rad (range {plan.joint_range:g}), peak total "
                     f"torque {plan.peak_torque[k]:.3g} of {plan.torque_limit[k]:.4g} N m")
    header_log = ", ".join(["t [s]", *(f"tau_{j} [N m]" for j in joints),
                            *(f"q_{j} [rad]" for j in joints)])
    lines += [
        "# Log at every sample, as a bench log (CSV, this header line first):",
        f"#   {header_log}",
        "# with tau_<joint> the TOTAL torque command sent to the motor (plan plus holding, after",
        "# any clamp) and q_<joint> the encoder angle; optionally gyro_x, gyro_y, gyro_z [rad/s]",
        "# and the base IMU p, q, r [rad/s], ax, ay, az [m/s^2]. Then: isp identify LOG --gimbal G",
        ",".join(["t [s]", *(f"tau_{j} [N m]" for j in joints)]),
    ]
    body = np.column_stack([plan.t, plan.tau])
    rows = [",".join(f"{v:.9g}" for v in row) for row in body]
    return "\n".join(lines + rows) + "\n"
