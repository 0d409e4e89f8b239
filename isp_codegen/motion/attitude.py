"""Attitude motions: ZYX Euler angles of the base -> its body rates and their derivatives."""
from __future__ import annotations

import numpy as np

from .gravity import base_rotation, specific_force_from_attitude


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


def body_rate_jerk(angles: np.ndarray, dangles: np.ndarray, ddangles: np.ndarray,
                   dddangles: np.ndarray) -> np.ndarray:
    """Second time derivative ddw of the body rates of :func:`body_rates_from_euler`.

    With A = s_phi c_theta and C = c_phi c_theta (so that q = c_phi dtheta + A dpsi
    and r = -s_phi dtheta + C dpsi), the product rule applied twice to each rate.

    Parameters
    ----------
    angles, dangles, ddangles, dddangles : ndarray, shape (n, 3)
        [phi, theta, psi] [rad] and their first three time derivatives.

    Returns
    -------
    ndarray, shape (n, 3)
        [ddp, ddq, ddr] [rad/s^3].
    """
    phi, theta = angles[:, 0], angles[:, 1]
    dphi, dtheta, dpsi = dangles.T
    ddphi, ddtheta, ddpsi = ddangles.T
    dddphi, dddtheta, dddpsi = dddangles.T
    sf, cf, st, ct = np.sin(phi), np.cos(phi), np.sin(theta), np.cos(theta)
    a, c = sf * ct, cf * ct
    da = cf * ct * dphi - sf * st * dtheta
    dc = -sf * ct * dphi - cf * st * dtheta
    dda = (-sf * ct * dphi ** 2 - 2 * cf * st * dphi * dtheta + cf * ct * ddphi
           - sf * ct * dtheta ** 2 - sf * st * ddtheta)
    ddc = (-cf * ct * dphi ** 2 + 2 * sf * st * dphi * dtheta - sf * ct * ddphi
           - cf * ct * dtheta ** 2 - cf * st * ddtheta)
    return np.column_stack([
        dddphi + st * dtheta ** 2 * dpsi - ct * (ddtheta * dpsi + 2 * dtheta * ddpsi)
        - st * dddpsi,
        -cf * dphi ** 2 * dtheta - sf * ddphi * dtheta - 2 * sf * dphi * ddtheta
        + cf * dddtheta + dda * dpsi + 2 * da * ddpsi + a * dddpsi,
        sf * dphi ** 2 * dtheta - cf * ddphi * dtheta - 2 * cf * dphi * ddtheta
        - sf * dddtheta + ddc * dpsi + 2 * dc * ddpsi + c * dddpsi,
    ])


def _times(t: np.ndarray) -> np.ndarray:
    t = np.asarray(t, dtype=float)
    return t.reshape(-1) if t.ndim != 1 else t


class _AttitudeMotion:
    """A motion given by its attitude and its first three derivatives, analytically.

    Subclasses give ``_euler(t, order)``: the angles and their first ``order``
    derivatives, and ``bandwidth``: the highest angular frequency in the angles
    [rad/s], which sets how densely the simulator samples the motion (see
    :mod:`isp_codegen.motion.knots`).
    """

    name = "attitude"
    end_time: float | None = None
    bandwidth: float = 0.0

    def _euler(self, t: np.ndarray, order: int = 2) -> tuple[np.ndarray, ...]:
        raise NotImplementedError

    def rates(self, t: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Body rates [p, q, r] of B in B [rad/s] and their derivatives, shape (n, 3)."""
        return body_rates_from_euler(*self._euler(_times(t)))

    def rates_with_jerk(self, t: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """w [rad/s], dw [rad/s^2] and ddw [rad/s^3] of B in B, each shape (n, 3)."""
        derivatives = self._euler(_times(t), 3)
        w, dw = body_rates_from_euler(*derivatives[:3])
        return w, dw, body_rate_jerk(*derivatives)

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

    def _euler_and_acceleration_derivatives(self, t: np.ndarray):
        """(the Euler angles and their first three derivatives, the linear acceleration
        and its first two derivatives or None) at t: what :meth:`knot_values` needs."""
        return self._euler(t, 3), None

    def knot_values(self, t: np.ndarray, gravity: float) -> np.ndarray:
        """[w, dw, ddw, v, dv, ddv] at t, shape (n, 18): the body rates and their first
        two derivatives (:meth:`rates_with_jerk`), and the specific force at the centre
        of motion v = R^T (a_c - g) [m/s^2] in B with its first two time derivatives.

        With R' = R [w]x: v' = -w x v + R^T a_c' and
        v'' = -dw x v - w x v' - w x (R^T a_c') + R^T a_c''. The specific force at O adds
        the lever arm's dw x r + w x (w x r) (:meth:`specific_force`), which the loop's
        driver computes from its interpolated w and dw (``motion.knots``).
        """
        t = _times(t)
        (angles, dangles, ddangles, dddangles), acceleration = \
            self._euler_and_acceleration_derivatives(t)
        w, dw = body_rates_from_euler(angles, dangles, ddangles)
        ddw = body_rate_jerk(angles, dangles, ddangles, dddangles)
        rotation = base_rotation(angles)
        inertial = np.zeros((t.size, 3)) if acceleration is None else np.array(acceleration[0])
        inertial[:, 2] -= gravity
        v = np.einsum("nji,nj->ni", rotation, inertial)  # R^T (a_c - g)
        if acceleration is None:
            dv = -np.cross(w, v)
            ddv = -np.cross(dw, v) - np.cross(w, dv)
        else:
            jerk = np.einsum("nji,nj->ni", rotation, acceleration[1])   # R^T a_c'
            dv = jerk - np.cross(w, v)
            ddv = (np.einsum("nji,nj->ni", rotation, acceleration[2]) - np.cross(w, jerk)
                   - np.cross(dw, v) - np.cross(w, dv))
        return np.hstack([w, dw, ddw, v, dv, ddv])
