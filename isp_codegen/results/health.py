"""Run health: what a closed-loop run did that its figures of merit do not show.

A run can track well on paper and still be one a designer must not trust: a
motor held at its torque limit, a torque that switches back and forth hundreds
of times a second (a limit cycle at the limit, or chattering below it), an
adaptive gain that is still growing when the run ends, or a reference that asks
a joint to turn past its stops. :func:`assess` measures each of these on a
:class:`~isp_codegen.loop.simulate.Result`, per joint (the gimbal's, by name, in state
order: roll, pitch, yaw on the paper's; each judged against its own entry of
``joint_range_deg``, :func:`joint_ranges`), and lists
every one that crosses its threshold (``[health]`` of the configuration,
:class:`~isp_codegen.config.HealthSettings`) as a problem: a one-line message
the command line prints as ``isp: warning: ...`` and an entry in the JSON.

Definitions (the torque's from ``t0 + max(skip, startup)`` on, so that a start-up
transient is not taken for a limit cycle, or from ``t0 + skip`` on for a run shorter
than twice ``startup``; the gains' over the last part of the run; the angles' over
the whole run):

- ``at_limit_share``: share of the logged samples whose torque is at its limit,
  |tau_i| >= limit_i (1 - :data:`AT_LIMIT_RTOL`) [-]. None without a limit.
- ``torque_hf_share``: the metrics' share of the torque's power above
  ``metrics.hf_cutoff`` (:func:`isp_codegen.results.metrics.compute_metrics`) [-].
- ``switching_rate_hz``: full swings of the torque per second, its total
  variation per second over its standard deviation, TV / (2 std) [1/s],
  both over every integration step when the Result carries the per-step torque
  statistics. A square wave switching N times a second between +-A scores N;
  a sine of frequency f scores 2 sqrt(2) f; a torque that follows the sea
  (below 1 Hz) a few per second.
- ``oscillation``: "limit_cycle" when both the HF share and the switching rate
  pass their thresholds and the joint is at its limit for more than
  ``at_limit_share`` of the time (bang-bang between the limits), "chattering"
  when they pass with the torque inside its limits, else None.
- Adaptive gains (sigma_i and f_ij of the sliding-mode laws; PID has none): the
  least-squares slope of the gain over the last ``growth_window`` of the run,
  times the window's length, signed so that positive means a growing |gain|,
  over the gain's scale: a_i + |sigma_i| for sigma (sigma adds to the fixed gain
  a), max(1, |f_ij|) for f (f0 = identity). ``growing`` when that share exceeds
  ``growth_share``. A gain that levels off scores near 0; one that grows like
  the cube root of time (eta s^2 against a steady disturbance) 9 % over the
  last quarter; one that grows linearly 25 %.
- Effective gains (sliding-mode laws): each joint's effective derivative gain, the
  slope of its torque in s where the loop is fastest, kd_i = a_i + sigma_i + f_ii k_i
  with k_i the steepest slope of its fuzzy output between the peaks a2..a6 (0 for
  smc's sign term; the cross gains f_ij, i != j, left out) [N m s/rad]; its drift,
  the least-squares slope over the same window [N m s/rad per s]; and, where it still
  rises, ``limit`` (the gain at which the linearized loop, with that joint's feedback
  scaled, leaves its stable region: :func:`stable_gain_factors`, times the gain the
  loop is linearized at, a_i + sigma0_i + f0_ii k_i) and ``time_to_limit_s``,
  (limit - kd_end) / drift: when the loop would leave its stable region at that rate
  (None for a loop already outside it at its configured gains: the "sampled_loop"
  problem says so). Only a ``steady`` drift counts (its rise over the window more than
  :data:`STEADY_RISE_SIGMAS` standard deviations of the gain about its line): a bounded
  gain that wanders with the sea state is not creeping. "gain_drift" is a problem
  when that time is shorter than ``drift_horizon``.
- Angles: the smallest and largest joint angle q_i and reference q_ref,i over
  the run [rad], against ``joint_range_deg``.
- By design: smc's sign(s) law switches every sample, so its torque always scores as
  chattering. That is the law, not a fault of the run: it is listed once under
  ``notes`` (:data:`BY_DESIGN`), not among the problems; smc at its torque limit
  (a limit cycle) and any other controller's chattering stay problems.
- ``at_voltage_share`` (only on a gimbal whose joints have the motor's electrics,
  ``loop.plant_elements``): share of the samples whose winding voltage is at its bus,
  |v_i| >= V_i (1 - :data:`AT_LIMIT_RTOL`) [-], None at a joint without electrics.
  "motor_voltage" is a problem when it passes ``at_limit_share``: there the torque the
  motor gives is bounded by k_t (V - k_e w) / R, not by the command.
- Sampled loop (a controller sampled at a rate, with or without a computation
  delay): the largest |z| of the linearized loop sampled so
  (:func:`sampled_loop_check`), "sampled_loop" when it is unstable or near it.
"""
from __future__ import annotations

import math
from typing import Any

import numpy as np

from ..params import AXES

#: A torque within this relative distance of its limit is at the limit. The loop
#: clamps with fmin/fmax, so a clamped torque equals the limit to the last bit;
#: the margin only absorbs the limit's round trip through the parameter vector.
AT_LIMIT_RTOL = 1e-9

#: The range of a joint neither the settings nor its gimbal's assumptions name [deg].
FULL_TURN_DEG = (-180.0, 180.0)

#: Problem kinds, in the order they are listed.
KINDS = ("torque_limit", "limit_cycle", "chattering", "gain_growth", "gain_drift",
         "reference_range", "angle_range")


#: Controllers whose torque chatters by design, and why (said once, as a note).
BY_DESIGN = {"smc": "sign(s) switches every sample"}


def _settings(settings):
    if settings is None:
        from ..config import HealthSettings
        settings = HealthSettings()
    return settings


def _as_limits(value) -> np.ndarray:
    """Torque limits [N m] from a vector or from the metadata's JSON-safe form ("inf")."""
    if value is None:
        return np.full(3, np.inf)
    return np.array([float(v) for v in value], dtype=float)


def _number(value: float | None) -> float | None:
    return None if value is None or not math.isfinite(value) else float(value)


def switching_rate(variation_per_s: float, std: float) -> float:
    """Full swings per second, TV rate / (2 std) [1/s] (see the module docstring); 0 if std is 0."""
    return float(variation_per_s / (2.0 * std)) if std > 0 else 0.0


def torque_std(result, keep: np.ndarray) -> np.ndarray:
    """Standard deviation of each joint's torque [N m], over every step when the Result
    has the per-step statistics (within-interval plus between-interval variance)."""
    extras = getattr(result, "extras", None) or {}
    if "tau_step_ms" in extras:
        mean = np.asarray(extras["tau_step_mean"])[keep]
        ms = np.asarray(extras["tau_step_ms"])[keep]
        rows = np.all(np.isfinite(ms), axis=1)
        if np.count_nonzero(rows) >= 2:
            variance = np.mean(ms[rows], axis=0) - np.mean(mean[rows], axis=0) ** 2
            return np.sqrt(np.maximum(variance, 0.0))
    return np.std(np.asarray(result.tau)[keep], axis=0)


def gain_trend(t: np.ndarray, g: np.ndarray, window: float, scale: float) -> dict[str, Any]:
    """Trend of one gain over the last ``window`` share of ``t`` (see the module docstring).

    Parameters
    ----------
    t : ndarray (n,) [s]; g : ndarray (n,), the gain's logged values.
    window : share of the run's span, in (0, 1).
    scale : the magnitude against which its growth is judged (> 0).
    """
    start = t[-1] - window * (t[-1] - t[0])
    last = t >= start
    if np.count_nonzero(last) < 2:
        last = np.zeros_like(t, dtype=bool)
        last[-2:] = True
    tw, gw = t[last], g[last]
    slope = float(np.polyfit(tw - tw[0], gw, 1)[0]) if np.ptp(gw) > 0 else 0.0
    end = float(g[-1])
    direction = 1.0 if end >= 0 else -1.0
    span = float(tw[-1] - tw[0])
    share = direction * slope * span / max(scale, abs(end))
    return {"start": float(g[0]), "end": end, "max_abs": float(np.max(np.abs(g))),
            "slope_per_s": slope, "window_s": span, "growth_share": share}


def assess(result, settings=None, *, figures: dict | None = None, skip: float = 0.0,
           hf_cutoff: float | None = None, torque_limit=None, law_params=None,
           name: str | None = None, gimbal=None) -> dict[str, Any]:
    """The health of one run: per-joint figures, adaptive gains, and the problems found.

    Parameters
    ----------
    result : Result
        The run (``t``, ``q``, ``q_ref``, ``tau``, ``states``, ``extras``, ``metadata``).
    settings : HealthSettings or None
        The thresholds (None: the defaults).
    figures : dict or None
        The run's :func:`~isp_codegen.results.metrics.compute_metrics` output (computed here
        when None, with ``skip`` and ``hf_cutoff``).
    torque_limit : (J,) [N m] or None
        None: the run's own, from its metadata.
    law_params : the controller's parameters or None (from the metadata): ``a``
        sets the scale of sigma's growth.
    name : what the messages call the run (default: its controller), e.g. ``afsmc@hardware``.
    gimbal : GimbalModel or None: the gimbal flown, for the figures' line of sight and
        the assumed range of a joint ``health.joint_range_deg`` does not name (None: the
        paper's). The joints are the run's own (``result.joints``), each judged against
        its entry of ``health.joint_range_deg`` by name.

    Returns
    -------
    dict
        ``joints`` {joint: {...}}, ``gains`` {"sigma[roll]": {...}, "f[roll,pitch]": ...}
        (the run's joint names),
        ``thresholds``, ``problems`` (list of {"kind", "controller", "message", ...})
        and ``healthy`` (no problem).
    """
    from .metrics import DEFAULT_HF_CUTOFF, compute_metrics

    settings = _settings(settings)
    meta = getattr(result, "metadata", None) or {}
    controller = name or meta.get("controller", "run")
    hf_cutoff = DEFAULT_HF_CUTOFF if hf_cutoff is None else hf_cutoff
    if figures is None:
        figures = compute_metrics(result, skip=skip, hf_cutoff=hf_cutoff, gimbal=gimbal)
    skip = figures.get("skip_s", skip)
    limits = _as_limits(torque_limit if torque_limit is not None
                        else meta.get("options", {}).get("torque_limit"))
    t = np.asarray(result.t, dtype=float)
    gains_keep = t >= t[0] + skip - 1e-12 * max(1.0, abs(t[-1]))
    start = skip
    if t[-1] - t[0] >= 2 * settings.startup and settings.startup > skip:
        start = settings.startup
        figures = compute_metrics(result, skip=start, hf_cutoff=hf_cutoff, gimbal=gimbal)
    keep = t >= t[0] + start - 1e-12 * max(1.0, abs(t[-1]))
    tau = np.asarray(result.tau)[keep]
    std = torque_std(result, keep)

    joints: dict[str, dict[str, Any]] = {}
    q, q_ref = np.asarray(result.q), np.asarray(result.q_ref)
    axes = tuple(getattr(result, "joints", None) or (AXES if gimbal is None else gimbal.joints))
    ranges_deg = joint_ranges(settings, axes, gimbal)
    for k, axis in enumerate(axes):
        limit = limits[k]
        at_limit = (float(np.mean(np.abs(tau[:, k]) >= limit * (1 - AT_LIMIT_RTOL)))
                    if math.isfinite(limit) else None)
        hf = figures["torque_hf_share"][axis]
        rate = switching_rate(figures["chattering"][axis], float(std[k]))
        swings = rate >= settings.switching_rate and (hf is None or hf >= settings.hf_share)
        oscillation = None
        if swings:
            oscillation = ("limit_cycle" if at_limit is not None and at_limit >= settings.at_limit_share
                           else "chattering")
        joints[axis] = {
            "torque_limit_Nm": _number(limit) if math.isfinite(limit) else "inf",
            "at_limit_share": at_limit,
            "torque_hf_share": hf,
            "switching_rate_hz": rate,
            "oscillation": oscillation,
            "q_min_rad": float(q[:, k].min()), "q_max_rad": float(q[:, k].max()),
            "q_ref_min_rad": float(q_ref[:, k].min()), "q_ref_max_rad": float(q_ref[:, k].max()),
            "range_rad": [math.radians(ranges_deg[axis][0]), math.radians(ranges_deg[axis][1])],
            "range_assumed": axis not in settings.joint_range_set,
        }

    voltage = voltage_shares(result, keep, gimbal)
    for axis, share in zip(axes, voltage or ()):
        joints[axis]["at_voltage_share"] = share
    gains = _gains(result, gains_keep, settings, law_params if law_params is not None
                   else meta.get("controller_params", {}), axes)
    problems = _problems(controller, joints, gains, figures, settings, hf_cutoff, meta)
    problems += voltage_problems(controller, joints, settings, gimbal)
    problems, notes = _by_design(problems, meta.get("controller"), joints)
    sampled_loop = sampled_loop_check(result, law_params, gimbal)
    problems += sampled_loop_problems(controller, sampled_loop)
    effective = effective_gains(result, gains_keep, settings, law_params, axes, gimbal)
    problems += drift_problems(controller, effective, settings)
    problems += pointing_drift_problems(controller, meta.get("pointing_drift"))
    return {
        "joints": joints,
        "gains": gains,
        "checked_from_s": float(start),
        "thresholds": {
            "startup_s": float(settings.startup), "at_limit_share": settings.at_limit_share,
            "hf_share": settings.hf_share,
            "hf_cutoff_hz": float(hf_cutoff), "switching_rate_hz": settings.switching_rate,
            "growth_window": settings.growth_window, "growth_share": settings.growth_share,
            "drift_horizon_s": settings.drift_horizon,
            "joint_range_deg": {joint: list(ranges_deg[joint]) for joint in axes},
        },
        "problems": problems,
        "notes": notes,
        "healthy": not problems,
        "sampled_loop": sampled_loop,
        "effective_gains": effective,
    }


def voltage_shares(result, keep: np.ndarray, gimbal) -> list[float | None] | None:
    """Per joint, the share of the kept samples whose motor winding is at its bus voltage;
    None for a gimbal without the motor's electrics (or a run that did not log them)."""
    extras = getattr(result, "extras", None) or {}
    if gimbal is None or "voltage" not in extras:
        return None
    from ..loop.plant_elements import bus_voltages

    bus = bus_voltages(gimbal)
    if not np.isfinite(bus).any():
        return None
    volts = np.abs(np.asarray(extras["voltage"], dtype=float))[keep]
    return [float(np.mean(volts[:, k] >= bus[k] * (1 - AT_LIMIT_RTOL)))
            if math.isfinite(bus[k]) else None for k in range(len(bus))]


def voltage_problems(controller: str, joints: dict, settings, gimbal) -> list[dict[str, Any]]:
    """"motor_voltage": the joints whose motor is at its bus voltage more than
    ``at_limit_share`` of the time."""
    hit = [a for a, j in joints.items() if (j.get("at_voltage_share") or 0) > settings.at_limit_share]
    if not hit:
        return []
    from ..loop.plant_elements import bus_voltages

    bus = dict(zip(joints, bus_voltages(gimbal)))
    parts = [f"{a} {_pct(joints[a]['at_voltage_share'])} of the time at its {bus[a]:g} V bus"
             for a in hit]
    return [{"kind": "motor_voltage", "controller": controller, "where": hit,
             "message": f"{controller}: motor at its voltage limit: " + "; ".join(parts)
             + f", where the torque it gives is k_t (V - k_e w) / R at its speed w, not the "
               f"command [health.at_limit_share = {_pct(settings.at_limit_share)}]"}]


def joint_ranges(settings, joints: tuple[str, ...], gimbal=None) -> dict[str, tuple[float, float]]:
    """Each joint's [min, max] [deg], by name: ``settings.joint_range_deg``'s entry, else the
    joint's assumed range on ``gimbal`` (None: the paper's), else a full turn.

    Parameters
    ----------
    settings : HealthSettings
    joints : the run's joint names, state order.
    gimbal : GimbalModel or None
    """
    from ..config import assumed_joint_ranges

    assumed = assumed_joint_ranges(gimbal)
    given = settings.joint_range_deg
    return {joint: tuple(float(v) for v in given.get(joint, assumed.get(joint, FULL_TURN_DEG)))
            for joint in joints}


def _param(params, name: str):
    value = params.get(name) if isinstance(params, dict) else getattr(params, name, None)
    return None if value is None else np.asarray(value, dtype=float)


def _gains(result, keep: np.ndarray, settings, params,
           axes: tuple[str, ...]) -> dict[str, dict[str, Any]]:
    """The trend of each adaptive gain (sigma_i, f_ij), over the kept samples."""
    states = getattr(result, "states", None) or {}
    if "sigma" not in states or "f" not in states:   # the sliding-mode laws' own states
        return {}
    t = np.asarray(result.t, dtype=float)[keep]
    a = _param(params, "a")
    a = np.zeros(len(axes)) if a is None else a
    gains = {}
    sigma = np.asarray(states["sigma"])[keep]
    for i, axis in enumerate(axes):
        trend = gain_trend(t, sigma[:, i], settings.growth_window, a[i] + abs(float(sigma[-1, i])))
        gains[f"sigma[{axis}]"] = {**trend, "growing": trend["growth_share"] > settings.growth_share}
    f = np.asarray(states["f"])[keep]
    for i, row in enumerate(axes):
        for j, col in enumerate(axes):
            trend = gain_trend(t, f[:, i, j], settings.growth_window, 1.0)
            gains[f"f[{row},{col}]"] = {**trend,
                                        "growing": trend["growth_share"] > settings.growth_share}
    return gains


def fuzzy_slopes(params, fuzzy: bool, n: int) -> np.ndarray:
    """Each joint's steepest slope of its fuzzy output between the peaks a2..a6 [N m s/rad]
    (0 for a law without fuzzy sets)."""
    breakpoints, outputs = _param(params, "breakpoints"), _param(params, "outputs")
    if not fuzzy or breakpoints is None or outputs is None:
        return np.zeros(n)
    peaks = breakpoints.reshape(n, -1)[:, 1:6]
    return np.max(np.abs(np.diff(outputs.reshape(n, -1), axis=1) / np.diff(peaks, axis=1)),
                  axis=1)


def effective_gains(result, keep: np.ndarray, settings, law_params, axes: tuple[str, ...],
                    gimbal=None) -> dict[str, dict[str, Any]] | None:
    """Each joint's effective gain, its drift and, where it rises, the time at which the
    loop would leave its stable region (module docstring). None without sliding states."""
    from ..controllers import REGISTRY

    states = getattr(result, "states", None) or {}
    meta = getattr(result, "metadata", None) or {}
    info = REGISTRY.get(meta.get("controller"))
    if "sigma" not in states or "f" not in states or info is None:
        return None
    params = law_params if law_params is not None else meta.get("controller_params", {})
    a = _param(params, "a")
    if a is None:
        return None
    n = len(axes)
    t = np.asarray(result.t, dtype=float)[keep]
    sigma, f = np.asarray(states["sigma"])[keep], np.asarray(states["f"])[keep]
    slopes = fuzzy_slopes(params, info.fuzzy, n)
    kd = a[None, :] + sigma + np.stack([f[:, i, i] for i in range(n)], axis=1) * slopes
    out: dict[str, dict[str, Any]] = {}
    factors = None
    for i, axis in enumerate(axes):
        trend = gain_trend(t, kd[:, i], settings.growth_window, abs(float(kd[-1, i])))
        drift = trend["slope_per_s"]
        steady = _steady(t, kd[:, i], settings.growth_window, drift * trend["window_s"])
        entry = {"start": trend["start"], "end": trend["end"], "drift_per_s": drift,
                 "drift_per_hour": 3600.0 * drift, "window_s": trend["window_s"],
                 "steady": steady, "limit": None, "time_to_limit_s": None}
        if drift > 0 and steady and np.isfinite(kd[-1, i]):
            if factors is None:
                factors = stable_gain_factors(result, law_params, gimbal) or (lambda _: None)
            factor = factors(i)
            if factor is not None and np.isfinite(factor) and factor > 1:
                # The factor is of the gains as configured (the linearization's: sigma0, f0).
                start_kd = float(a[i] + float(np.asarray(params_value(params, "sigma0", n))[i])
                                 + float(np.asarray(params_value(params, "f0", n)).reshape(n, n)[i, i])
                                 * slopes[i])
                limit = factor * start_kd
                entry["limit"] = limit
                entry["time_to_limit_s"] = max(0.0, (limit - trend["end"]) / drift)
        out[axis] = entry
    return out


#: A drift is steady (a creep, not a bounded gain wandering with the sea) when its rise
#: over the window exceeds this many standard deviations of the gain about its line.
STEADY_RISE_SIGMAS = 3.0


def _steady(t: np.ndarray, g: np.ndarray, window: float, rise: float) -> bool:
    """Whether the gain's rise over the last ``window`` share of the run stands out of
    its wandering about the fitted line (see :data:`STEADY_RISE_SIGMAS`)."""
    last = t >= t[-1] - window * (t[-1] - t[0])
    if np.count_nonzero(last) < 3 or not np.all(np.isfinite(g[last])):
        return False
    tw, gw = t[last] - t[last][0], g[last]
    residual = gw - np.polyval(np.polyfit(tw, gw, 1), tw)
    return bool(rise > STEADY_RISE_SIGMAS * float(np.std(residual)))


def params_value(params, name: str, n: int) -> np.ndarray:
    """A law parameter, or zeros (n x n identity for f0) when the record lacks it."""
    value = _param(params, name)
    if value is not None:
        return value
    return np.eye(n).ravel() if name == "f0" else np.zeros(n)


#: Bisection of the stable gain factor: relative resolution and the largest factor tried.
GAIN_FACTOR_RTOL = 1e-3
GAIN_FACTOR_MAX = 1e3


def stable_gain_factors(result, law_params=None, gimbal=None):
    """A function of a joint's index: the factor on that joint's feedback (its row of
    the linearized loop's K) at which the loop leaves its stable region; for a sampled
    run (the hardware loop, a controller_rate) on :func:`sampled_loop_radius` at its
    period and delay, for a continuous run on RK4's largest stable step against the
    run's step. Bisected to :data:`GAIN_FACTOR_RTOL`; inf beyond
    :data:`GAIN_FACTOR_MAX`. None when the run's record does not say enough."""
    from dataclasses import replace

    from ..analysis.linearize import linearize
    from ..analysis.rk4 import max_stable_rk4_step
    from ..analysis.stability import sampled_loop_radius

    meta = getattr(result, "metadata", None) or {}
    if "controller" not in meta:
        return None
    if meta.get("embedded"):
        rate = meta.get("sample_rate_hz")
        delay = 1 if (meta.get("hardware") or {}).get("computation_delay") else 0
    else:
        rate, delay = meta.get("controller_rate_hz"), 0
    step = meta.get("step_s")
    sampled = isinstance(rate, (int, float)) and rate > 0
    if not sampled and not (isinstance(step, (int, float)) and step > 0):
        return None
    try:
        spec = _sampled_spec(meta, law_params, gimbal)
    except (KeyError, TypeError, ValueError):
        return None
    q0 = meta.get("q0")
    joints = tuple(getattr(result, "joints", None) or ())
    linear = linearize(spec, q0=None if q0 is None or (joints and len(q0) != len(joints))
                       else q0)

    def stable(joint: int, gain: float) -> bool:
        k = linear.K.copy()
        k[joint] *= gain
        model = replace(linear, A=linear.A + linear.B_tau @ (k - linear.K), K=k)
        if sampled:
            return sampled_loop_radius(model, 1.0 / float(rate), delay) <= UNSTABLE_RADIUS
        return max_stable_rk4_step(model.poles)[0] >= float(step)

    def factor(joint: int) -> float:
        if not stable(joint, 1.0):
            return 1.0
        low, high = 1.0, 2.0
        while stable(joint, high):
            low, high = high, 2 * high
            if high > GAIN_FACTOR_MAX:
                return math.inf
        while high - low > GAIN_FACTOR_RTOL * low:
            mid = 0.5 * (low + high)
            low, high = (mid, high) if stable(joint, mid) else (low, mid)
        return low

    return factor


def drift_problems(controller: str, effective: dict | None, settings) -> list[dict[str, Any]]:
    """The "gain_drift" problem: an effective gain that would leave the stable region
    within ``settings.drift_horizon`` at its present drift."""
    if not effective:
        return []
    soon = [(axis, g) for axis, g in effective.items()
            if g["time_to_limit_s"] is not None and g["time_to_limit_s"] < settings.drift_horizon]
    if not soon:
        return []
    parts = [f"{axis} kd {g['end']:.4g} N m s/rad rising {g['drift_per_hour']:.3g} per hour "
             f"reaches the stable limit {g['limit']:.4g} in {g['time_to_limit_s']:.4g} s"
             for axis, g in soon]
    return [{"kind": "gain_drift", "controller": controller, "where": [a for a, _ in soon],
             "message": f"{controller}: effective gains drifting out of the stable region: "
                        + "; ".join(parts) + f" [health.drift_horizon {settings.drift_horizon:g} s]"
                        " - bound the adaptation (afsmc.f_leak, sigma_leak, e_mod, f_bound)"}]


def _pct(x: float | None) -> str:
    return "-" if x is None else f"{100 * x:.3g}%"


def _problems(controller: str, joints: dict, gains: dict, figures: dict, settings,
              hf_cutoff: float, meta: dict) -> list[dict[str, Any]]:
    problems: list[dict[str, Any]] = []

    def add(kind: str, where: list[str], message: str, **extra) -> None:
        problems.append({"kind": kind, "controller": controller, "where": where,
                         "message": f"{controller}: {message}", **extra})

    rate_note = ""
    if meta.get("controller_rate_hz") not in (None, "continuous"):
        rate_note = f" (controller sampled at {float(meta['controller_rate_hz']):g} Hz)"

    axes = tuple(joints)
    saturated = [a for a in axes if (joints[a]["at_limit_share"] or 0) > settings.at_limit_share]
    if saturated:
        parts = [f"{a} {_pct(joints[a]['at_limit_share'])} of the time at its "
                 f"{joints[a]['torque_limit_Nm']:g} N m limit (torque RMS "
                 f"{figures['torque_rms'][a]:.3g} N m, max |e| {figures['max_abs'][a]:.3g} rad)"
                 for a in saturated]
        add("torque_limit", saturated, "torque saturates: " + "; ".join(parts)
            + f" [more than health.at_limit_share = {_pct(settings.at_limit_share)}]")

    for kind, words in (("limit_cycle", "torque in a limit cycle, bang-bang between its limits"),
                        ("chattering", "torque chatters")):
        hit = [a for a in axes if joints[a]["oscillation"] == kind]
        if not hit:
            continue
        parts = [f"{a}: {_pct(joints[a]['torque_hf_share'])} of its power above {hf_cutoff:g} Hz, "
                 f"{joints[a]['switching_rate_hz']:.3g} swings/s" for a in hit]
        advice = ""
        if kind == "limit_cycle":
            advice = (" - its sign(s) law switches by design, and at the limit it is bang-bang"
                      if controller == "smc" else
                      " - the loop is unstable inside the limits: raise the controller rate or "
                      "lower the gains")
        add(kind, hit, f"{words}{rate_note}: " + "; ".join(parts)
            + f" [health.hf_share {_pct(settings.hf_share)}, health.switching_rate "
              f"{settings.switching_rate:g}/s]" + advice)

    growing = [name for name, g in gains.items() if g["growing"]]
    if growing:
        leak = meta.get("controller_params", {}).get("sigma_leak")
        parts = [f"{name} {gains[name]['start']:.3g} -> {gains[name]['end']:.3g} "
                 f"(+{_pct(gains[name]['growth_share'])} over the last "
                 f"{gains[name]['window_s']:.3g} s)" for name in growing]
        hints = []
        params = meta.get("controller_params", {})
        for gain, key in (("sigma", "sigma_leak"), ("f", "f_leak")):
            value = leak if gain == "sigma" else params.get(key)
            if any(n.startswith(gain + "[") for n in growing) and value is not None \
                    and not np.any(np.asarray(value, dtype=float) > 0) \
                    and not np.any(np.asarray(params.get("e_mod", 0.0), dtype=float) > 0):
                hints.append(f"with {controller}.{key} = 0 {gain} has no bound")
        hint = (" - " + "; ".join(hints)) if hints else ""
        add("gain_growth", growing, "adaptive gains still growing at the end: " + "; ".join(parts)
            + f" [health.growth_share {_pct(settings.growth_share)}]" + hint)

    for kind, key, words in (("reference_range", "q_ref", "the reference"),
                             ("angle_range", "q", "the joint angle")):
        out = []
        for a in axes:
            lo, hi = joints[a]["range_rad"]
            low, high = joints[a][f"{key}_min_rad"], joints[a][f"{key}_max_rad"]
            if low < lo or high > hi:
                out.append((a, low, high, lo, hi))
        if out:
            parts = [f"{a} spans {math.degrees(low):.3g}..{math.degrees(high):.3g} deg, outside "
                     f"{math.degrees(lo):.3g}..{math.degrees(hi):.3g} deg"
                     for a, low, high, lo, hi in out]
            assumed = [o[0] for o in out if joints[o[0]].get("range_assumed", True)]
            note = (f", an assumed range for {', '.join(assumed)}: set your gimbal's"
                    if assumed else "")
            add(kind, [o[0] for o in out], f"{words} leaves the joint range: " + "; ".join(parts)
                + f" [health.joint_range_deg{note}]")
    return problems


def _by_design(problems: list[dict[str, Any]], law: str | None,
               joints: dict[str, dict[str, Any]]) -> tuple[list[dict], list[dict]]:
    """(the problems left, the notes): a problem that is the law's design
    (:data:`BY_DESIGN`: smc's chattering) becomes a note of one line,
    "smc chatters by design (sign(s) switches every sample): roll 1e+04 swings/s, ..."."""
    if law not in BY_DESIGN:
        return problems, []
    kept, notes = [], []
    for problem in problems:
        if problem["kind"] != "chattering":
            kept.append(problem)
            continue
        swings = ", ".join(f"{a} {joints[a]['switching_rate_hz']:.3g}" for a in problem["where"])
        notes.append({**problem, "by_design": True,
                      "message": f"{problem['controller']} chatters by design "
                                 f"({BY_DESIGN[law]}): {swings} swings/s"})
    return kept, notes


def note_lines(health_by_controller: dict[str, dict | None]) -> list[str]:
    """Every note's message (what a law does by design), controller by controller."""
    return [n["message"] for health in health_by_controller.values() if health
            for n in health.get("notes", [])]


def problem_lines(health_by_controller: dict[str, dict | None]) -> list[str]:
    """Every problem's message, controller by controller, kind by kind."""
    lines = []
    for health in health_by_controller.values():
        if health:
            lines += [p["message"] for p in health["problems"]]
    return lines


# -- The sampled loop: a controller's rate and delay against the gimbal's loop ---------

KINDS = (*KINDS, "sampled_loop")
#: The sampled loop is "near" instability when it would be unstable with every gain of
#: its feedback twice as large: less than the 6 dB gain margin a digital loop is
#: usually given. That much covers a joint whose inertia is half the modelled one (a
#: lighter payload, a balance weight off) or a motor's torque constant twice the
#: assumed; and a loop within it rings, lightly damped, at a good share of the sample
#: rate. The largest |z| alone cannot say "near": the loop's slow modes (the integral,
#: the sliding surface's c) sit at |z| = e^(-|lambda| T), within 1e-3 of 1 at fast rates,
#: however healthy.
SAMPLED_GAIN_MARGIN = 2.0
#: |z| above this is unstable: 1 plus the rounding of the matrix exponential and the
#: eigenvalues (a loop's own pole at 0 stays at |z| = 1 to rounding, and is not).
UNSTABLE_RADIUS = 1.0 + 1e-9


def _sampled_spec(meta: dict, law_params, gimbal):
    """The run's loop as ``analysis.linearize`` takes it, from the Result's metadata."""
    from dataclasses import replace

    from ..config import default_config
    from ..gimbal.gimbal_model import gimbal_model
    from ..loop.run_spec import LoopOptions, RunSpec
    from ..params import Gimbal

    model = gimbal_model(gimbal if gimbal is not None
                         else (meta.get("gimbal") or {}).get("source"))
    controller, plant = meta["controller"], meta.get("plant", "full")
    spec = RunSpec.build(controller, default_config(model), plant=plant, gimbal=model)
    options = meta.get("options") or {}
    limit = options.get("torque_limit", meta.get("torque_limit"))
    spec = replace(spec, options=LoopOptions(
        torque_limit=tuple(float(v) for v in limit) if limit is not None
        else spec.options.torque_limit,
        friction_smoothing=float(options.get("friction_smoothing", 0.0))))
    if law_params is None and meta.get("controller_params"):
        law_params = type(spec.law_params)(**{k: np.asarray(v, float)
                                               for k, v in meta["controller_params"].items()})
    if law_params is not None:
        spec = replace(spec, law_params=law_params)
    bodies = meta.get("gimbal") or {}
    if "body_inertia" in bodies:   # the bodies the run flew
        spec = replace(spec, bodies={k: np.asarray(bodies[k], float)
                                     for k in model.description.parameters()})
    elif "inertia" in bodies:      # an older run's record: the paper's [gimbal] section
        spec = replace(spec, bodies=model.body_parameters(Gimbal(**{
            k: np.asarray(bodies[k], float) for k in ("inertia", "viscous", "coulomb")})))
    return spec


def sampled_loop_check(result, law_params=None, gimbal=None) -> dict[str, Any] | None:
    """The largest |z| of a sampled run's loop, linearized, at its rate and delay.

    The controller sampled with zero-order hold at period T and its torque applied
    d samples after it is computed (``analysis.stability.sampled_loop_radius``): d = 0
    for ``simulate``'s ``controller_rate`` (and smc's sampling at 1/step), d = 1 for
    ``[hardware] computation_delay``. The loop is the run's: its controller, plant,
    gimbal and bodies, friction options and the gains (``law_params``, else the
    Result's), linearized at the run's q0 (``analysis.linearize``); the hardware run's
    sensors and motor lag are not in it (a motor lag only adds to the delay).

    Returns
    -------
    dict or None
        None for a continuous controller (or a Result without the metadata);
        else ``period_s``, ``delay_samples``, ``largest_abs_z`` (the loop as flown),
        ``largest_abs_z_gain_x2`` (its gains doubled), ``gain_margin_factor``
        (:data:`SAMPLED_GAIN_MARGIN`), ``unstable`` (largest |z| >= 1) and ``near``
        (stable, but unstable with the gains doubled).
    """
    from ..analysis.linearize import linearize
    from ..analysis.stability import sampled_loop_radius

    meta = getattr(result, "metadata", None) or {}
    if "controller" not in meta:
        return None
    if meta.get("embedded"):     # the hardware loop: its own sample rate and delay
        rate = meta.get("sample_rate_hz")
        delay = 1 if (meta.get("hardware") or {}).get("computation_delay") else 0
    else:
        rate = meta.get("controller_rate_hz")
        delay = 0
    if not isinstance(rate, (int, float)) or not rate > 0:
        return None
    spec = _sampled_spec(meta, law_params, gimbal)
    q0 = meta.get("q0")
    joints = tuple(getattr(result, "joints", None) or ())
    if q0 is None or (joints and len(q0) != len(joints)):
        q0 = None
    linear = linearize(spec, q0=q0)
    period = 1.0 / float(rate)
    radius = sampled_loop_radius(linear, period, delay)
    doubled = sampled_loop_radius(linear, period, delay, gain=SAMPLED_GAIN_MARGIN)
    return {"period_s": period, "delay_samples": delay, "largest_abs_z": radius,
            "largest_abs_z_gain_x2": doubled, "gain_margin_factor": SAMPLED_GAIN_MARGIN,
            "unstable": radius > UNSTABLE_RADIUS,
            "near": radius <= UNSTABLE_RADIUS < doubled}


def pointing_drift_problems(controller: str, drift: dict[str, Any] | None) -> list[dict[str, Any]]:
    """The "pointing_drift" problem of a hardware run stabilized indirectly on a base gyro
    with a bias (its ``metadata["pointing_drift"]``, ``hardware.pointing_drift``): the
    reference integrates the bias, and the line of sight drifts with it."""
    if not drift or drift.get("stabilization") != "indirect" or not drift.get("predicted_rad_s"):
        return []
    return [{"kind": "pointing_drift", "controller": controller, "where": [],
             "message": f"{controller}: the line of sight drifts at "
                        f"{drift['measured_rad_s']:.3g} rad/s: the base gyro's bias "
                        f"({drift['bias_rad_s']:.3g} rad/s, {drift['predicted_rad_s']:.3g} "
                        f"rad/s about the held axes) is integrated into the reference; a "
                        f"payload gyro ([hardware] stabilization = \"direct\") closes the "
                        f"loop on the camera's own rate",
             "drift_rad_s": drift["measured_rad_s"], "predicted_rad_s": drift["predicted_rad_s"]}]


def sampled_loop_problems(controller: str, check: dict[str, Any] | None) -> list[dict[str, Any]]:
    """The "sampled_loop" problem of :func:`sampled_loop_check`'s figures, if any."""
    if check is None or not (check["unstable"] or check["near"]):
        return []
    how = (f"sampled at {1.0 / check['period_s']:g} Hz"
           + (f" with {check['delay_samples']} sample(s) of delay" if check["delay_samples"]
              else ""))
    if check["unstable"]:
        words = (f"the loop {how} is unstable near its operating point: the linearized "
                 f"sampled loop's largest |z| is {check['largest_abs_z']:.4g} >= 1 (the run "
                 f"may diverge, or be held only by a saturation: a limit cycle)")
    else:
        words = (f"the loop {how} is near instability: stable (largest |z| "
                 f"{check['largest_abs_z']:.4g}), but with its gains x{SAMPLED_GAIN_MARGIN:g} "
                 f"its largest |z| is {check['largest_abs_z_gain_x2']:.4g} >= 1: less than a "
                 f"6 dB gain margin (a joint of half the modelled inertia would be unstable)")
    return [{"kind": "sampled_loop", "controller": controller, "where": [],
             "message": f"{controller}: {words}; raise the rate, shorten the delay or lower "
                        f"the gains (see `isp analyze`, `isp sample-rate`)",
             "largest_abs_z": check["largest_abs_z"]}]
