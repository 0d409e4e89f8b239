"""Stick-slip events located inside a step: the NumPy twin of the C driver's.

A loop with a stick-slip joint (``closed_loop``, ``friction_mode`` in its state) holds
each joint's mode constant within a step. Its ``friction`` function gives per joint an
event function g: a slipping joint's mode times its rate (it reaches zero when the joint
stops), a stuck joint's breakaway torque less its holding torque (it reaches zero when
the joint breaks away), 1 for a joint of another model. One step of the driver from
t_a to t_b = t0 + h:

1. At t_a, any g below zero (a stuck joint whose holding torque already exceeds its
   breakaway torque: at the run's start, after a sample changed the held torque) switches
   the modes first (:func:`switch_modes`).
2. RK4 from t_a over t_b - t_a. No g of the end state below zero: done.
3. Else the earliest crossing of the joints whose g went negative is located in the
   step's fraction theta: Illinois (the regula falsi that halves the stale end) on
   G(theta) = min of those joints' g after RK4 over theta (t_b - t_a) from t_a, to a
   bracket of :data:`THETA_TOLERANCE`; the state at the bracket's far end (the event
   just passed) is taken, the modes switch there and the step goes on from 2 with
   t_a the event's instant, at most :data:`MAX_EVENTS` times in one step.

Switching (:func:`switch_modes`): a slipping joint whose g crossed is stuck, its rate
set to exactly zero; then, as long as a stuck joint's holding torque exceeds its
breakaway torque (g < 0), the one that exceeds it most slips the way the torque on it
pushes (-sign of the holding torque), at most once per joint and instant. A joint that
sticks and at once breaks away the other way is a reversal.

The compiled driver (``c/driver.c``, ``loop_advance_events``) does the same, step for
step; ``CasadiBackend`` runs this one.
"""
from __future__ import annotations

from collections.abc import Callable

import numpy as np

#: Events located in one step at most (beyond: the rest of the step is taken as it is).
MAX_EVENTS = 16
#: The located event's bracket, as a fraction of the remaining step: far below any
#: figure (1e-13 of a 1e-4 s step is 1e-17 s).
THETA_TOLERANCE = 1e-13
#: Illinois iterations at most (it converges superlinearly: some ten are used).
MAX_ITERATIONS = 80


def switch_modes(x: np.ndarray, t: float, crossed: np.ndarray, friction: Callable,
                 stick_slip: np.ndarray, dq_at: int, mode_at: int, n: int) -> np.ndarray:
    """The state with the modes switched at an event at t [s] (module docstring).

    ``crossed``: the joints whose event function went below zero; ``friction(x, t)`` ->
    (g, hold); ``stick_slip`` the joints of that model; ``dq_at`` and
    ``mode_at`` where the rates and the modes start in x (the instants of the last
    switch follow the modes: a joint whose mode changes gets t there).
    """
    x = x.copy()
    before = x[mode_at:mode_at + n].copy()
    for k in range(n):
        if stick_slip[k] and crossed[k] and x[mode_at + k] != 0:
            x[mode_at + k] = 0.0
            x[dq_at + k] = 0.0
    released = np.zeros(n, bool)
    for _ in range(n):
        g, hold = friction(x, t)
        worst, at = 0.0, -1
        for k in range(n):
            if stick_slip[k] and x[mode_at + k] == 0 and not released[k] and g[k] < worst:
                worst, at = g[k], k
        if at < 0:
            break
        x[mode_at + at] = -np.sign(hold[at]) if hold[at] != 0 else 1.0
        released[at] = True
    for k in range(n):
        if x[mode_at + k] != before[k] or (released[k] and crossed[k]):
            x[mode_at + n + k] = t
    return x


def step_with_events(x: np.ndarray, t0: float, h: float, step: Callable, friction: Callable,
                     stick_slip: np.ndarray, dq_at: int, mode_at: int, n: int,
                     located: list | None = None) -> tuple[np.ndarray, np.ndarray]:
    """One driver step from t0 over h with its events located (module docstring).

    ``step(x, t, dt, whole)`` -> (x after RK4 from t over dt, the torque it applied),
    ``whole`` when it is the whole step from t0 (the driver's step as it is hoisted);
    ``friction(x, t)`` -> (g, hold). Returns (x at t0 + h, the step's torque: each
    piece's weighted by its share of h). ``located``, a list, gets (instant [s], the
    joints whose event it is) of each event located inside the step.
    """
    t_a, t_end = t0, t0 + h
    tau = None
    g0, _ = friction(x, t_a)
    if np.any(g0 < 0):
        x = switch_modes(x, t_a, g0 < 0, friction, stick_slip, dq_at, mode_at, n)
        g0, _ = friction(x, t_a)
    whole = True
    for event in range(MAX_EVENTS + 1):
        span = h if whole else t_end - t_a
        x_end, tau_end = step(x, t_a, span, whole)
        g_end, _ = friction(x_end, t_a + span)
        crossed = g_end < 0
        if not np.any(crossed) or event == MAX_EVENTS:
            tau = _weighted(tau, tau_end, span / h)
            return x_end, tau

        lo, g_lo = 0.0, max(float(np.min(g0[crossed])), 0.0)
        hi, g_hi = 1.0, float(np.min(g_end[crossed]))
        x_hi, tau_hi, gs_hi = x_end, tau_end, g_end
        side = 0
        for _iteration in range(MAX_ITERATIONS):
            if hi - lo <= THETA_TOLERANCE:
                break
            theta = hi - g_hi * (hi - lo) / (g_hi - g_lo) if g_hi != g_lo else 0.5 * (lo + hi)
            if not lo < theta < hi:
                theta = 0.5 * (lo + hi)
            x_theta, tau_theta = step(x, t_a, theta * span, False)
            g_theta, _ = friction(x_theta, t_a + theta * span)
            value = float(np.min(g_theta[crossed]))
            if value < 0:
                hi, g_hi, x_hi, tau_hi, gs_hi = theta, value, x_theta, tau_theta, g_theta
                if side == -1:
                    g_lo *= 0.5
                side = -1
            else:
                lo, g_lo = theta, value
                if side == 1:
                    g_hi *= 0.5
                side = 1
                if value == 0:  # on the crossing itself
                    hi, x_hi, tau_hi, gs_hi = theta, x_theta, tau_theta, g_theta
                    break
        tau = _weighted(tau, tau_hi, hi * span / h)
        t_a += hi * span
        if located is not None:
            located.append((t_a, tuple(int(k) for k in np.flatnonzero(crossed))))
        x = switch_modes(x_hi, t_a, crossed & (gs_hi <= 0), friction, stick_slip, dq_at,
                         mode_at, n)
        g0, _ = friction(x, t_a)
        whole = False
    raise AssertionError("unreachable")


def _weighted(total, tau, share):
    piece = np.asarray(tau, float) * share
    return piece if total is None else total + piece
