"""Attitude motions: ZYX Euler angles of the base -> its body rates and their derivatives."""
from __future__ import annotations

import numpy as np

from .gravity import specific_force_from_attitude


def body_rates_from_euler(angles: np.ndarray, dangles: np.ndarray,
                          ddangles: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Body rates of B, in B, and their derivatives from ZYX Euler angles.

    With B = Rz(psi) Ry(theta) Rx(phi) relative to the inertial frame::

        p = dphi - s_theta dpsi
        q = c_phi dtheta + s_phi c_theta dpsi
        r = -s_phi dtheta + c_phi c_theta dpsi

    and dw is the exact time derivative of these.

    Parameters
    ----------
    angles, dangles, ddangles : ndarray, shape (n, 3)
        [phi, theta, psi] [rad], their rates [rad/s] and accelerations [rad/s^2].

    Returns
    -------
    w, dw : ndarray, shape (n, 3)
        [p, q, r] [rad/s] and [dp, dq, dr] [rad/s^2].
    """
    phi, theta = angles[:, 0], angles[:, 1]
    dphi, dtheta, dpsi = dangles.T
    ddphi, ddtheta, ddpsi = ddangles.T
    sf, cf, st, ct = np.sin(phi), np.cos(phi), np.sin(theta), np.cos(theta)
    w = np.column_stack([
        dphi - st * dpsi,
        cf * dtheta + sf * ct * dpsi,
        -sf * dtheta + cf * ct * dpsi,
    ])
    dw = np.column_stack([
        ddphi - ct * dtheta * dpsi - st * ddpsi,
        -sf * dphi * dtheta + cf * ddtheta
        + (cf * dphi * ct - sf * st * dtheta) * dpsi + sf * ct * ddpsi,
        -cf * dphi * dtheta - sf * ddtheta
        + (-sf * dphi * ct - cf * st * dtheta) * dpsi + cf * ct * ddpsi,
    ])
    return w, dw


def _times(t: np.ndarray) -> np.ndarray:
    t = np.asarray(t, dtype=float)
    return t.reshape(-1) if t.ndim != 1 else t


class _AttitudeMotion:
    """A motion given by its attitude and its first two derivatives, analytically."""

    name = "attitude"
    end_time: float | None = None

    def _euler(self, t: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        raise NotImplementedError

    def rates(self, t: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Body rates [p, q, r] of B in B [rad/s] and their derivatives, shape (n, 3)."""
        return body_rates_from_euler(*self._euler(_times(t)))

    def attitude(self, t: np.ndarray) -> np.ndarray:
        """Base ZYX Euler angles [roll, pitch, yaw] [rad], shape (n, 3)."""
        return self._euler(_times(t))[0]

    def euler_rates(self, t: np.ndarray) -> np.ndarray:
        """Time derivatives of the Euler angles [rad/s], shape (n, 3) (not body rates)."""
        return self._euler(_times(t))[1]

    #: O from the base's centre of motion, in B [m]; None: O is that centre.
    lever_arm: np.ndarray | None = None

    def _linear_acceleration(self, t: np.ndarray) -> np.ndarray | None:
        """Inertial acceleration of the centre of motion [m/s^2] (x forward, z down),
        shape (n, 3); None: it does not translate."""
        return None

    def specific_force(self, t: np.ndarray, gravity: float) -> np.ndarray:
        """What an accelerometer at O reads, a_O - g, in B [m/s^2], shape (n, 3).

        Gravity through the attitude, plus the centre of motion's acceleration and,
        with a lever arm r, the rotation's dw x r + w x (w x r)
        (:func:`.gravity.specific_force_from_attitude`).
        """
        t = _times(t)
        (angles, dangles, ddangles), acceleration = self._euler_and_acceleration(t)
        w = dw = None
        if self.lever_arm is not None:
            w, dw = body_rates_from_euler(angles, dangles, ddangles)
        return specific_force_from_attitude(angles, gravity, acceleration, w, dw, self.lever_arm)

    def _euler_and_acceleration(self, t: np.ndarray):
        """(the Euler angles and their two derivatives, the linear acceleration) at t."""
        return self._euler(t), self._linear_acceleration(t)
