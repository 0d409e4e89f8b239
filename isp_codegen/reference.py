"""Where the line-of-sight reference starts: the camera on its target at t = 0.

The target is the horizon straight ahead: the camera level (no roll, no pitch
against the horizon) and looking along the base's heading. Shared by the
simulator (its default initial angles) and ``isp verify`` (Assumption 4 is about
the pitch relative to the horizon).
"""
from __future__ import annotations

import math
from typing import Protocol

import numpy as np


class _HasAttitude(Protocol):
    def attitude(self, t: np.ndarray) -> np.ndarray | None: ...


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


def initial_reference(motion: _HasAttitude) -> np.ndarray:
    """Where the line-of-sight reference starts [rad], shape (3,).

    Level, on the horizon, when the motion knows its attitude (``attitude(t)``,
    as sine and boat do): Assumption 4 is about the pitch relative to the
    horizon. Zero otherwise (a log of rates only: the paper's zero initial
    conditions, the base taken as level at t = 0).
    """
    attitude = getattr(motion, "attitude", None)
    base = attitude(np.zeros(1)) if callable(attitude) else None
    if base is None:
        return np.zeros(3)
    return leveling_angles(np.asarray(base, float).reshape(-1, 3)[0])
