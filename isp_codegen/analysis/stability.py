"""Which steps and sample periods keep the linearized loop stable, and the warning before a run.

``stability_limits`` gives, from ``linearize``'s model, the poles, the fastest
one, the largest stable RK4 step of the continuous loop and the largest
zero-order-hold period of the sampled one; ``sampled_loop_radius`` the largest
|z| of the loop sampled at a given period with its torque applied a whole number
of samples late (a board's computation delay), which the run health reports.
``check_step`` is the hook that ``simulate`` calls before flying any gimbal: a
step (or sample period) beyond the limit makes the loop diverge near its
operating point, and it says so with a ``StepWarning`` before the run rather
than a non-finite state after it.

The limits are those of the linearization (see ``linearize``'s operating
point). Coulomb friction, which has no linearization at dq = 0, is a relay in
the loop: its switching can kick the lightly damped fast mode of a step close
to the limit, so a run with F sign(dq) may diverge a little below it (on the
sine motion afsmc survives 0.9 of the limit and diverged at 0.95 when it
started at rest). With friction off or smoothed the limit is sharp.
"""
from __future__ import annotations

import math
import warnings
from dataclasses import dataclass, fields, is_dataclass, replace

import numpy as np

from .linearize import LinearModel, linearize
from .rk4 import (
    UNIT_RADIUS,
    max_stable_rk4_step,
    max_stable_sample_period,
    sampled_spectral_radius,
    zero_order_hold,
)

#: check_step's results by parameters: a sweep or a tuning flies the same loop many times.
_CHECKED: dict[tuple, StabilityLimits] = {}
_CHECKED_MAX = 256


class StepWarning(UserWarning):
    """The integration step or the controller's sample period is past the stable limit."""


@dataclass(frozen=True)
class StabilityLimits:
    """Stability figures of one linearized loop.

    poles [rad/s] (complex, fastest first); fastest_pole_rad_s = |fastest| [rad/s];
    max_stable_rk4_step_s: the continuous law integrated by RK4 [s];
    limiting_pole: the pole that sets it; max_stable_sample_period_s: the law
    sampled with zero-order hold, the plant integrated exactly [s].
    """

    poles: np.ndarray
    fastest_pole_rad_s: float
    max_stable_rk4_step_s: float
    limiting_pole: complex | None
    max_stable_sample_period_s: float


def open_loop(linear: LinearModel) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(A_open, B_tau, K) of the moving states: A_open = A - B_tau K, the plant with tau held."""
    keep = linear.moving()
    a_open = linear.A - linear.B_tau @ linear.K
    return a_open[np.ix_(keep, keep)], linear.B_tau[keep], linear.K[:, keep]


def stability_limits(linear: LinearModel, sampled: bool = True) -> StabilityLimits:
    """The poles of ``linear`` and the largest stable step and sample period.

    ``sampled=False`` skips the sample period (NaN), which costs the most.
    """
    poles = linear.poles
    step, limiting = max_stable_rk4_step(poles)
    period = math.nan
    if sampled:
        period = max_stable_sample_period(*open_loop(linear))
    fastest = float(np.max(np.abs(poles))) if poles.size else 0.0
    return StabilityLimits(poles=poles, fastest_pole_rad_s=fastest, max_stable_rk4_step_s=step,
                           limiting_pole=limiting, max_stable_sample_period_s=period)


def _exact(params) -> tuple:
    """A dataclass's (or a dict of arrays', or a written law's ``LawParams``) values to the
    last bit, as a hashable key."""
    items = params.items() if isinstance(params, dict) else vars(params).items() \
        if not is_dataclass(params) else ((f.name, getattr(params, f.name)) for f in fields(params))
    return tuple((name, np.asarray(value, dtype=float).tobytes()) for name, value in items)


def check_step(spec, q0) -> StabilityLimits:
    """Warn (``StepWarning``) when a run's step or sample period will make its loop diverge.

    Parameters
    ----------
    spec : run_spec.RunSpec: controller, plant, gimbal and its bodies, law
        parameters, loop options, step [s] and, for a sampled controller, its period [s]
    q0 : joint angles the run starts at [rad]; the loop is linearized there

    Returns
    -------
    StabilityLimits
        Its ``max_stable_sample_period_s`` is inf when the sample period is stable
        (the limit is not searched for then) and NaN for a continuous law.
    """
    controller, step = spec.controller, spec.step
    sample_period = spec.sample_time if spec.sampled else None
    loop_key = spec.gimbal_model.loop_key
    from ..controllers import controller_info

    key = (controller_info(controller).identity, spec.plant, loop_key, _exact(spec.bodies),
           _exact(spec.law_params), _exact(spec.options), np.asarray(q0, dtype=float).tobytes(),
           sample_period)
    limits = _CHECKED.get(key)
    if limits is None:
        linear = linearize(spec, q0=q0)
        limits = stability_limits(linear, sampled=False)
        if sample_period is not None:
            # One matrix exponential says whether this period is stable; the bisection
            # for the limit itself runs only to word the warning.
            a_open, b_tau, k = open_loop(linear)
            if sampled_spectral_radius(a_open, b_tau, k, sample_period) > UNIT_RADIUS:
                period = max_stable_sample_period(a_open, b_tau, k)
            else:
                period = math.inf  # stable: the limit lies above, not needed here
            limits = replace(limits, max_stable_sample_period_s=period)
        if len(_CHECKED) >= _CHECKED_MAX:
            _CHECKED.clear()
        _CHECKED[key] = limits
    if limits.limiting_pole is not None and limits.max_stable_rk4_step_s == 0.0:
        # A pole in the right half plane: the loop itself grows (a body above its joint
        # with no torque to hold it, say); no step or sample rate makes it stable.
        pole = limits.limiting_pole
        warnings.warn(
            f"{controller}: the linearized loop is unstable at the start (pole "
            f"{pole.real:.4g}{pole.imag:+.4g}j rad/s, growing e-fold in {1 / pole.real:.3g} s): "
            f"the gimbal and its controller, not the step, make it grow (see `isp analyze`)",
            StepWarning, stacklevel=3)
        return limits
    if sample_period is None:
        limit, what = limits.max_stable_rk4_step_s, f"the RK4 step h = {step:g} s"
        value, advice = step, "use a smaller --step"
    else:
        limit, what = limits.max_stable_sample_period_s, \
            f"the controller's sample period {sample_period:g} s"
        value, advice = sample_period, "sample faster (controller_rate) or use a smaller --step"
    if math.isfinite(limit) and value > limit:
        pole = limits.limiting_pole
        where = f" (pole {pole.real:.4g}{pole.imag:+.4g}j rad/s)" if pole is not None \
            and sample_period is None else ""
        warnings.warn(
            f"{controller}: {what} is above the stable limit {limit:.4g} s of the linearized "
            f"loop{where}; the run will diverge: {advice} (see `isp analyze`)",
            StepWarning, stacklevel=3)
    return limits


def limit_note(limits: StabilityLimits | None, sampled: bool) -> str:
    """"; the linearized loop is stable up to X s (`isp analyze`)" for a divergence message."""
    if limits is None:
        return ""
    limit = limits.max_stable_sample_period_s if sampled else limits.max_stable_rk4_step_s
    if not math.isfinite(limit):
        return ""
    what = "a sample period" if sampled else "a step"
    return f"; the linearized loop is stable up to {what} of {limit:.4g} s (see `isp analyze`)"


def delayed_loop_matrix(a_open: np.ndarray, b_tau: np.ndarray, k: np.ndarray, period: float,
                        delay: int = 0) -> np.ndarray:
    """The sampled loop's matrix per sample, the torque applied ``delay`` samples late.

    With zero-order hold over T = ``period``: x_(k+1) = Phi x_k + Gamma u_(k-d),
    u_k = K x_k (computed at sample k from the state then, applied from sample
    k + d). The state is augmented with the d torques computed but not yet applied,
    [x_k, u_(k-1), ..., u_(k-d)]; d = 0 gives Phi + Gamma K.
    """
    phi, gamma = zero_order_hold(a_open, b_tau, period)
    if delay == 0:
        return phi + gamma @ k
    n, m = b_tau.shape
    size = n + delay * m
    loop = np.zeros((size, size))
    loop[:n, :n] = phi
    loop[:n, n + (delay - 1) * m:] = gamma          # u_(k-d) enters the plant
    loop[n:n + m, :n] = k                            # u_k, to be applied d samples later
    for i in range(1, delay):                        # each waiting torque moves up one place
        loop[n + i * m:n + (i + 1) * m, n + (i - 1) * m:n + i * m] = np.eye(m)
    return loop


def sampled_loop_radius(linear: LinearModel, period: float, delay: int = 0,
                        gain: float = 1.0) -> float:
    """Largest |z| of the linearized loop with its controller sampled at ``period`` [s]
    (zero-order hold) and its torque applied ``delay`` whole samples after it is computed.

    Below 1 the sampled loop is stable near the operating point; at or above 1 it
    is not. States that nothing in the loop moves are left out: the frozen ones
    (``LinearModel.frozen``: the adaptive gains) and those whose rows of A_open and
    B_tau are zero (the reference, which only the base rate drives). Their rows of
    the sampled matrix are rows of the identity, so each adds an eigenvalue of
    exactly 1 whatever the period, and the others are those of the rest.

    Parameters
    ----------
    linear : LinearModel
    period : the controller's sample period T [s], > 0
    delay : samples between computing a torque and applying it (0: at once; a board
        that writes its torque at the next interrupt: 1)
    gain : the controller's feedback K scaled by this (1: as it is; 2: the loop's
        gain doubled, what a 6 dB gain margin must survive)

    Returns
    -------
    float
    """
    if not period > 0 or int(delay) != delay or delay < 0:
        raise ValueError(f"the sample period must be positive and the delay a whole number "
                         f"of samples >= 0, got {period!r} s and {delay!r}")
    a_open, b_tau, k = open_loop(linear)
    driven = np.flatnonzero(np.any(a_open != 0, axis=1) | np.any(b_tau != 0, axis=1))
    matrix = delayed_loop_matrix(a_open[np.ix_(driven, driven)], b_tau[driven],
                                 gain * k[:, driven], period, int(delay))
    return float(np.max(np.abs(np.linalg.eigvals(matrix)), initial=0.0))
