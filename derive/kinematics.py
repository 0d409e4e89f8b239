"""Gimbal kinematics: inertial angular velocities and accelerations (paper Eq. 3-5).

Each gimbal's inertial angular velocity is the previous body's, rotated into the
gimbal's frame, plus its own joint rate about its joint axis:

    w_yaw_in_yaw     = yaw_R_base    @ w             + [0, 0, dpsi]
    w_pitch_in_pitch = pitch_R_yaw   @ w_yaw_in_yaw  + [0, dtheta, 0]
    w_roll_in_roll   = roll_R_pitch  @ w_pitch_in_pitch + [dphi, 0, 0]

The accelerations are the time derivatives of these coordinate vectors, which is
the body-frame derivative Euler's equations need.
"""
from __future__ import annotations

from dataclasses import dataclass

import sympy as sp

from .frames import GimbalChain, t


@dataclass(frozen=True)
class Kinematics:
    """Angular velocities and accelerations of Y, P, R, each in its own frame.

    The ``*_t`` members are functions of time (for further differentiation);
    the plain members are in the input symbols of ``GimbalSymbols``.
    """

    w_yaw_t: sp.Matrix
    w_pitch_t: sp.Matrix
    w_roll_t: sp.Matrix
    w_yaw: sp.Matrix         # [rad/s], in Y
    w_pitch: sp.Matrix       # [rad/s], in P
    w_roll: sp.Matrix        # [rad/s], in R
    dw_yaw: sp.Matrix        # [rad/s^2], in Y, contains ddq
    dw_pitch: sp.Matrix      # [rad/s^2], in P
    dw_roll: sp.Matrix       # [rad/s^2], in R


def derive_kinematics(chain: GimbalChain) -> Kinematics:
    """Angular velocities of the chain and their time derivatives."""
    phi, theta, psi = chain.q_t
    dphi, dtheta, dpsi = (sp.diff(a, t) for a in chain.q_t)
    w_yaw_t = chain.base_R_yaw.T * chain.w_t + sp.Matrix([0, 0, dpsi])
    w_pitch_t = chain.yaw_R_pitch.T * w_yaw_t + sp.Matrix([0, dtheta, 0])
    w_roll_t = chain.pitch_R_roll.T * w_pitch_t + sp.Matrix([dphi, 0, 0])
    plain = chain.to_plain
    return Kinematics(
        w_yaw_t=w_yaw_t,
        w_pitch_t=w_pitch_t,
        w_roll_t=w_roll_t,
        w_yaw=plain(w_yaw_t),
        w_pitch=plain(w_pitch_t),
        w_roll=plain(w_roll_t),
        dw_yaw=plain(w_yaw_t.diff(t)),
        dw_pitch=plain(w_pitch_t.diff(t)),
        dw_roll=plain(w_roll_t.diff(t)),
    )
