"""The line-of-sight reference: where it starts, and how it moves with the base.

The target is the horizon straight ahead: the camera level (no roll, no pitch
against the horizon) and looking along the base's heading at t = 0
(:func:`initial_reference`, shared by the simulator and ``isp verify``). From
there the reference q_ref keeps the camera inertially still: dq_ref is the
generated ``los_rates`` at (q_ref, w), integrated along the base motion by
:func:`reference_trajectory`.

The simulator integrates the same ODE with the same RK4 scheme, but as a block
of its closed-loop state (``closed_loop``): each RK4 stage of the plant needs
q_ref, dq_ref and ddq_ref at that stage's own perturbed state, which a
trajectory sampled at the step ends cannot give. The two agree to rounding
on the same step and motion (the tests check it).
"""
from __future__ import annotations

import math
from typing import TYPE_CHECKING

import casadi as ca
import numpy as np

from .. import model
from ..errors import UserError
from ..loop.integrate import rk4_step

if TYPE_CHECKING:
    from ..motion import Motion

#: Default step of :func:`reference_trajectory` [s]: RK4 with an error ~(h f)^4 for base
#: motions of a few tenths of a hertz, negligible at 1 ms.
DEFAULT_REFERENCE_STEP = 1e-3


def leveling_angles(base_attitude: np.ndarray) -> np.ndarray:
    """Joint angles that level the camera (roll and pitch zero) on a base at this attitude.

    With base_R_roll = Rz(psi) Ry(theta) Rx(phi) and the base's ZYX Euler angles
    [phi_b, theta_b, psi_b], the camera keeps the base's heading and is level when
    base_R_roll = Rx(-phi_b) Ry(-theta_b); its ZYX angles are the joint angles.

    Parameters
    ----------
    base_attitude : ndarray
        Base ZYX Euler angles [roll, pitch, yaw] [rad], shape (3,).

    Returns
    -------
    ndarray
        [phi, theta, psi] [rad], shape (3,); about -[phi_b, theta_b, 0] for small angles.
    """
    phi_b, theta_b, _ = np.asarray(base_attitude, float)
    c, s = np.cos, np.sin
    rx = np.array([[1, 0, 0], [0, c(-phi_b), -s(-phi_b)], [0, s(-phi_b), c(-phi_b)]])
    ry = np.array([[c(-theta_b), 0, s(-theta_b)], [0, 1, 0], [-s(-theta_b), 0, c(-theta_b)]])
    g = rx @ ry
    return np.array([math.atan2(g[2, 1], g[2, 2]), -math.asin(float(np.clip(g[2, 0], -1, 1))),
                     math.atan2(g[1, 0], g[0, 0])])


def initial_reference(motion: Motion) -> np.ndarray:
    """Where the line-of-sight reference starts [rad], shape (3,).

    Level, on the horizon, when the motion knows its attitude (``attitude(t)``,
    as sine and boat do): Assumption 4 is about the pitch relative to the
    horizon. Zero otherwise (a log of rates only: the paper's zero initial
    conditions, the base taken as level at t = 0).

    The paper preset's ``GimbalModel.initial_reference``, which every run starts from
    (:func:`leveling_angles` is its closed form on the paper's chain; the two agree
    to rounding, and a run's start must be the same to the last bit wherever it is
    computed: a switching law's sign(s) at s = 0 sees the difference).
    """
    from .gimbal_model import paper_model

    return paper_model().initial_reference(motion)


def reference_trajectory(motion: Motion, duration: float,
                         step: float = DEFAULT_REFERENCE_STEP,
                         q0: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
    """Integrate the line-of-sight reference dq_ref = los_rates(q_ref, w)["dq"] (RK4).

    Parameters
    ----------
    motion : object with ``rates(t) -> (w, dw)``
        Base body rates w [rad/s] and dw [rad/s^2] in B, each shape (n, 3), at
        times t [s], shape (n,); dw is not used (dq_ref depends on q_ref and w only).
    duration : float
        Time span [s].
    step : float
        RK4 step [s]; rounded down so that a whole number of steps spans ``duration``.
    q0 : ndarray, optional
        Initial reference [phi, theta, psi] [rad], shape (3,); zero when not given
        (callers pass :func:`initial_reference`).

    Returns
    -------
    t : ndarray
        Times [s], shape (n + 1,).
    q_ref : ndarray
        Reference joint angles [phi, theta, psi] [rad], shape (n + 1, 3).
    """
    if not (math.isfinite(duration) and duration > 0):
        raise UserError(f"duration must be a positive number of seconds, got {duration}")
    if not (math.isfinite(step) and 0 < step <= duration):
        raise UserError(f"reference step must be in (0, duration], got {step}")
    # The 1e-9 keeps a duration that is a whole number of steps from gaining one
    # to the rounding of duration / step.
    n = int(math.ceil(duration / step - 1e-9))
    h = duration / n
    # RK4 needs the base rates at each step's start, middle and end.
    t_half = np.arange(2 * n + 1) * (h / 2)
    w, _ = motion.rates(t_half)
    w = np.asarray(w, float).reshape(2 * n + 1, 3)
    los = model.load("los_rates")
    q = ca.SX.sym("q", 3)
    w0, wm, w1 = ca.SX.sym("w0", 3), ca.SX.sym("wm", 3), ca.SX.sym("w1", 3)
    zero = ca.DM.zeros(3)

    def rate(qq, ww):
        return los(q=qq, w=ww, dw=zero)["dq"]

    rk4 = ca.Function("los_rk4", [q, w0, wm, w1], [rk4_step(rate, q, w0, wm, w1, h)[0]])
    # mapaccum runs all n steps in one call, carrying q from each step to the next.
    steps = rk4.mapaccum(n)
    start = np.zeros(3) if q0 is None else np.asarray(q0, float)
    out = np.array(steps(start, w[0:-1:2].T, w[1::2].T, w[2::2].T)).T
    return np.arange(n + 1) * h, np.vstack([start, out])
