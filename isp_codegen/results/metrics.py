"""Figures of merit of a closed-loop run: tracking error, torque, chattering, pointing.

Every figure is computed on the logged samples of a
:class:`isp_codegen.loop.simulate.Result` (every ``log_every``-th integration step,
1 kHz at the defaults), from ``t0 + skip`` on; the paper leaves out no initial
transient, so ``skip`` defaults to 0. Per-axis figures are keyed by the joints'
names (``Result.joints``): [roll, pitch, yaw] on the paper's gimbal.

Definitions (e: tracking error q - q_ref [rad], tau: control torque [N m],
n logged samples, T the time they span):

- ``mae``: mean absolute error, sum |e_i| / n, the paper's Eq. (43) [rad].
- ``rmse``: sqrt(sum e_i^2 / n) [rad]; ``max_abs``: max |e_i| [rad].
- ``torque_rms``: sqrt(sum tau_i^2 / n); ``torque_peak``: max |tau_i| [N m].
- ``chattering``: total variation of the torque per second,
  sum |tau_(i+1) - tau_i| / T [N m/s]. A smooth torque of amplitude A at
  frequency f scores 4 A f; switching adds to it.
- ``chattering_motor``: the total variation per second of what the motor sees, the
  torque averaged over consecutive windows of ``motor_window`` (1 ms: a current loop of
  about 1 kHz bandwidth, the small-gimbal preset's, integrates the commanded torque
  over that long), sum |m_(k+1) - m_k| / T over the window means m_k [N m/s]. Unlike
  ``chattering``, which sums every step-to-step jump and so grows as the step shrinks
  for a torque that switches from step to step (the Coulomb relay's kicks, smc's
  sign), it converges in the step: the window, not the step, sets what it resolves.
  Windows are whole numbers of log intervals (at least one).
- ``torque_hf_share``: share of the torque's power above ``hf_cutoff`` (20 Hz
  by default, well above the sea's band of a few tenths of a hertz and below
  the 500 Hz Nyquist frequency of the default log): the mean is removed, a
  Hann window applied against leakage, and sum |X_k|^2 over f_k > cutoff
  divided by the sum over all f_k > 0 [-]. ``None`` when the log cannot resolve
  the cutoff (Nyquist <= cutoff) or the torque is constant.

The three torque figures use every integration step when the Result carries
the simulator's per-interval statistics (``tau_step_*``, see ``simulate.Result``):
a torque that switches at the step rate would otherwise alias in a log of every
10th step. Then RMS and peak are over all steps, the total variation sums every
step-to-step jump, and the power above the cutoff is the windowed share of the
interval means plus all the variance inside the intervals (which lies above the
log rate, hence above the cutoff). Without them (a Result built by hand), the
logged samples are used as they are.

- ``pointing_error_mean``, ``pointing_error_rms``, ``pointing_error_max``: the
  mean, the root mean square sqrt(sum a_i^2 / n) (the figure a pointing
  requirement is usually written in) and the largest of the angle a [rad] between
  the camera's actual and desired lines of sight. The line of sight is x of R,
  in B: base_R_yaw(psi) yaw_R_pitch(theta) pitch_R_roll(phi) e_x =
  Rz(psi) Ry(theta) e_x, evaluated at q and at q_ref at the same instant (the
  base attitude, common to both, drops out of the angle). Roll about the line
  of sight rotates the image but does not move the line of sight, so it does
  not enter this figure. On any other gimbal the line of sight is its file's
  ``los_axis`` of the innermost body, through its chain
  (``GimbalModel.line_of_sight``).
"""
from __future__ import annotations

from typing import Any

import numpy as np

from ..params import AXES

#: Default cutoff of the high-frequency torque share [Hz].
DEFAULT_HF_CUTOFF = 20.0
#: What the motor averages the commanded torque over for ``chattering_motor`` [s]: the
#: time constant of a 1 kHz current loop, the small-gimbal preset's motor bandwidth.
DEFAULT_MOTOR_WINDOW = 1e-3
#: Relative size of the rounding left by ms - mean^2 (a few units in the last place of ms).
_CANCELLATION = 16 * np.finfo(float).eps


def line_of_sight(q: np.ndarray, gimbal=None) -> np.ndarray:
    """The camera's line of sight in B for joint angles q, the gimbal's own
    (``GimbalModel.line_of_sight``).

    Parameters
    ----------
    q : ndarray, shape (n, joints)
        Joint angles [rad], state order.
    gimbal : GimbalModel, a preset's name or a file; None: the paper preset, whose
        line of sight is x of R: Rz(psi) Ry(theta) Rx(phi) e_x = [c_psi c_theta,
        s_psi c_theta, -s_theta] for q = [phi, theta, psi].

    Returns
    -------
    ndarray, shape (n, 3)
        Unit vectors in B.
    """
    from ..gimbal.gimbal_model import gimbal_model

    return gimbal_model(gimbal).line_of_sight(np.atleast_2d(np.asarray(q, dtype=float)))


def pointing_error(q: np.ndarray, q_ref: np.ndarray, gimbal=None) -> np.ndarray:
    """Angle [rad] between the lines of sight of q and q_ref on ``gimbal`` (None: the
    paper preset), shape (n,).

    atan2(|a x b|, a . b) rather than arccos(a . b): it keeps full precision for
    the micro-radian angles a good stabilizer leaves.
    """
    return angle_between(line_of_sight(q, gimbal), line_of_sight(q_ref, gimbal))


def angle_between(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Angle [rad] between unit vectors a and b, each (n, 3), shape (n,) (see above)."""
    return np.arctan2(np.linalg.norm(np.cross(a, b), axis=1), np.sum(a * b, axis=1))


def total_variation_rate(t: np.ndarray, x: np.ndarray) -> np.ndarray:
    """Total variation per second, sum |x_(i+1) - x_i| / (t_end - t_0), per column."""
    span = t[-1] - t[0]
    return np.sum(np.abs(np.diff(x, axis=0)), axis=0) / span


def resolves(t: np.ndarray, cutoff: float) -> bool:
    """Whether a log at the evenly spaced times ``t`` [s] has frequencies above ``cutoff`` [Hz]."""
    dt = (t[-1] - t[0]) / (t.size - 1)
    return bool(np.fft.rfftfreq(t.size, dt)[-1] > cutoff)


def high_frequency_share(t: np.ndarray, x: np.ndarray, cutoff: float) -> list[float | None]:
    """Share of each column's power above ``cutoff`` [Hz] (see the module docstring).

    ``t`` must be evenly spaced (a Result's log is).
    """
    if not resolves(t, cutoff):
        return [None] * x.shape[1]
    freq = np.fft.rfftfreq(t.size, (t[-1] - t[0]) / (t.size - 1))
    # Periodic Hann window: its leakage off a tone's bin stops at the neighbouring bins.
    window = (0.5 - 0.5 * np.cos(2 * np.pi * np.arange(t.size) / t.size))[:, None]
    power = np.abs(np.fft.rfft((x - x.mean(axis=0)) * window, axis=0)) ** 2
    total = power[1:].sum(axis=0)
    high = power[freq > cutoff].sum(axis=0)
    # A constant column leaves only the rounding of its mean: no power to share.
    flat = np.var(x, axis=0) <= _CANCELLATION * np.mean(x ** 2, axis=0)
    return [float(h / s) if s > 0 and not f else None for h, s, f in zip(high, total, flat)]


def _per_axis(values, joints: tuple[str, ...] = AXES) -> dict[str, Any]:
    return {axis: (None if v is None else float(v)) for axis, v in zip(joints, values)}


def compute_metrics(result, skip: float = 0.0, hf_cutoff: float = DEFAULT_HF_CUTOFF,
                    gimbal=None, motor_window: float = DEFAULT_MOTOR_WINDOW) -> dict[str, Any]:
    """The figures of merit of one run (definitions in the module docstring).

    Parameters
    ----------
    result : Result
        Needs ``t`` (n,) [s], ``e``, ``tau``, ``q``, ``q_ref`` (n, J) and
        optionally ``joints`` (J names; the paper's axes when absent).
    skip : float
        Leave out the first ``skip`` seconds [s] (default 0, as the paper).
    hf_cutoff : float
        Cutoff of ``torque_hf_share`` [Hz].
    gimbal : GimbalModel, optional
        The gimbal flown, for its line of sight; None: the paper preset.
    motor_window : float
        The averaging window of ``chattering_motor`` [s].

    Returns
    -------
    dict
        ``mae``, ``rmse``, ``max_abs``, ``torque_rms``, ``torque_peak``,
        ``chattering``, ``torque_hf_share``: each {joint: value} (the paper's
        {"roll", "pitch", "yaw"});
        ``pointing_error_mean``, ``pointing_error_rms``, ``pointing_error_max``
        [rad]; ``skip_s``,
        ``hf_cutoff_hz``, ``samples``.

    Raises
    ------
    ValueError
        Fewer than two samples left after ``skip``.
    """
    t = np.asarray(result.t, dtype=float)
    keep = t >= t[0] + skip - 1e-12 * max(1.0, abs(t[-1]))
    first = int(np.argmax(keep)) if keep.any() else t.size
    if keep[first:].all():   # the log's times increase: a slice, views not copies
        keep = slice(first, None)
    if t[keep].size < 2:
        raise ValueError(f"fewer than two samples after skipping {skip} s of a {t[-1] - t[0]:g} s run")
    t = t[keep]
    e = np.asarray(result.e)[keep]
    joints = tuple(getattr(result, "joints", AXES))
    los = pointing_error(np.asarray(result.q)[keep], np.asarray(result.q_ref)[keep], gimbal)
    torque = _step_torque_figures(result, keep, t, hf_cutoff)
    if torque is None:
        tau = np.asarray(result.tau)[keep]
        torque = (np.sqrt(np.mean(tau ** 2, axis=0)), np.max(np.abs(tau), axis=0),
                  total_variation_rate(t, tau), high_frequency_share(t, tau, hf_cutoff))
    rms, peak, variation, hf_share = torque
    return {
        "mae": _per_axis(np.mean(np.abs(e), axis=0), joints),
        "rmse": _per_axis(np.sqrt(np.mean(e ** 2, axis=0)), joints),
        "max_abs": _per_axis(np.max(np.abs(e), axis=0), joints),
        "torque_rms": _per_axis(rms, joints),
        "torque_peak": _per_axis(peak, joints),
        "chattering": _per_axis(variation, joints),
        "chattering_motor": _per_axis(motor_variation(result, keep, t, motor_window), joints),
        "torque_hf_share": _per_axis(hf_share, joints),
        "pointing_error_mean": float(np.mean(los)),
        "pointing_error_rms": float(np.sqrt(np.mean(los ** 2))),
        "pointing_error_max": float(np.max(los)),
        "skip_s": float(skip),
        "hf_cutoff_hz": float(hf_cutoff),
        "samples": int(t.size),
    }


def _step_torque_figures(result, keep: np.ndarray | slice, t: np.ndarray, hf_cutoff: float):
    """Torque RMS, peak, total variation per second and HF share over every step.

    Uses the simulator's per-interval statistics (the steps from each logged row
    to the next); None when the Result has none.
    """
    extras = getattr(result, "extras", None) or {}
    if "tau_step_ms" not in extras:
        return None
    mean, ms, peak, tv = (np.asarray(extras[f"tau_step_{k}"])[keep]
                          for k in ("mean", "ms", "peak", "tv"))
    rows = np.all(np.isfinite(ms), axis=1)  # the last row has no interval after it
    if np.count_nonzero(rows) < 2:
        return None
    mean, ms, peak, tv, t_rows = mean[rows], ms[rows], peak[rows], tv[rows], t[rows]
    # Each valid row covers the interval up to the next row; a valid last row (a run
    # that does not end on a logged step) covers about one more log interval.
    span = t[-1] - t[0] + (np.median(np.diff(t)) if rows[-1] else 0.0)
    within = np.mean(np.maximum(ms - mean ** 2, 0.0), axis=0)  # variance inside the intervals
    # ms - mean^2 cancels, and so does the variance of means that are all one value: a
    # torque constant over the run (one held at its limit) leaves a few ulps of ms, not
    # a variance; below that it is taken as none.
    between = np.var(mean, axis=0)                                # variance of their means
    for variance in (within, between):
        variance[variance <= _CANCELLATION * np.mean(ms, axis=0)] = 0.0
    share_of_means = high_frequency_share(t_rows, mean, hf_cutoff)
    hf_share = []
    for k in range(mean.shape[1]):
        total = within[k] + between[k]
        # Interval means that are constant have no share of their own (None), yet the
        # variance inside the intervals still lies above the cutoff: share 1.
        if total == 0 or not resolves(t_rows, hf_cutoff):
            hf_share.append(None)
        else:
            hf_share.append((within[k] + (share_of_means[k] or 0.0) * between[k]) / total)
    return (np.sqrt(np.mean(ms, axis=0)), np.max(peak, axis=0), np.sum(tv, axis=0) / span,
            hf_share)


def motor_variation(result, keep: np.ndarray | slice, t: np.ndarray, window: float) -> np.ndarray:
    """``chattering_motor`` (module docstring) of the kept rows [N m/s], per joint: from the
    simulator's per-interval torque means when the Result has them, else from the logged
    torque."""
    extras = getattr(result, "extras", None) or {}
    if "tau_step_mean" in extras:
        mean = np.asarray(extras["tau_step_mean"])[keep]
        rows = np.all(np.isfinite(np.asarray(extras["tau_step_ms"])[keep]), axis=1)
        mean, t = mean[rows], t[rows]
    else:
        mean = np.asarray(result.tau)[keep]
    if len(t) < 2:
        return np.full(mean.shape[1], np.nan)
    interval = float(np.median(np.diff(t)))
    per_window = max(1, int(round(window / interval)))
    blocks = len(mean) // per_window
    if blocks < 2:
        return np.zeros(mean.shape[1])
    # Equal intervals: a window's mean torque is the mean of its intervals' means.
    means = mean[:blocks * per_window].reshape(blocks, per_window, -1).mean(axis=1)
    return np.sum(np.abs(np.diff(means, axis=0)), axis=0) / (blocks * per_window * interval)


def reduction_percent(baseline: dict[str, float],
                      ours: dict[str, float]) -> dict[str, float | None]:
    """Error reduction 100 (1 - ours / baseline) per axis (joint) [%], as the paper states it.

    ``None`` on an axis where the baseline's error is zero (a base that does not move).
    """
    return {axis: (100.0 * (1.0 - ours[axis] / baseline[axis]) if baseline[axis] > 0 else None)
            for axis in baseline}


#: Names of the base's body rates w = [p, q, r] about x, y, z of B.
RATE_NAMES = ("p", "q", "r")


def _rms_peak_mean(x: np.ndarray, names) -> dict[str, dict[str, float]]:
    return {"rms": dict(zip(names, np.sqrt(np.mean(x ** 2, axis=0)).tolist())),
            "peak": dict(zip(names, np.max(np.abs(x), axis=0).tolist())),
            "mean": dict(zip(names, np.mean(x, axis=0).tolist()))}


def base_motion_statistics(t: np.ndarray, w: np.ndarray, dw: np.ndarray,
                           attitude: np.ndarray | None = None) -> dict[str, Any]:
    """RMS, peak |.| and mean of the base motion per axis, over the samples given.

    Parameters
    ----------
    t : ndarray (n,) [s]
    w, dw : ndarray (n, 3): body rates [p, q, r] of B in B [rad/s] and their
        derivatives [rad/s^2].
    attitude : ndarray (n, 3) or None: the base's ZYX Euler angles [roll, pitch,
        yaw] [rad], when the motion knows them (a log of rates does not).

    Returns
    -------
    dict
        ``attitude_rad`` (None without attitude), ``rate_rad_s``, ``accel_rad_s2``:
        each {"rms", "peak", "mean"} -> {axis: value}; ``samples``, ``span_s``.
        The RMS is about zero (not about the mean), as a sea state's roll is quoted.
    """
    t = np.asarray(t, dtype=float)
    return {
        "attitude_rad": None if attitude is None else _rms_peak_mean(np.asarray(attitude), AXES),
        "rate_rad_s": _rms_peak_mean(np.asarray(w), RATE_NAMES),
        "accel_rad_s2": _rms_peak_mean(np.asarray(dw), RATE_NAMES),
        "samples": int(t.size),
        "span_s": float(t[-1] - t[0]) if t.size else 0.0,
    }
