"""An independent numeric model of the gimbal chain, for cross-checking the generated code.

Plain NumPy, written from the frame definitions only (no SymPy, no generated
code): the recursive Newton-Euler form that robotics texts give. For a child
frame c rotated by angle a about unit axis e of its parent p,

    w_c  = R^T w_p + e da
    dw_c = R^T dw_p + (R^T w_p) x (e da) + e dda

and each body needs T = I dw + w x I w. The mass matrix and the bias are found
by evaluating the joint torques at unit accelerations, not from any formula.
"""
from __future__ import annotations

import numpy as np

E_X, E_Y, E_Z = np.eye(3)


def rotation(axis: np.ndarray, angle: float) -> np.ndarray:
    """Rotation matrix parent_R_child for a rotation by ``angle`` about ``axis``."""
    k = np.array([[0, -axis[2], axis[1]], [axis[2], 0, -axis[0]], [-axis[1], axis[0], 0]])
    return np.eye(3) + np.sin(angle) * k + (1 - np.cos(angle)) * k @ k


def chain_rates(q, dq, ddq, w, dw):
    """Angular velocity and acceleration of Y, P, R in their own frames."""
    phi, theta, psi = q
    links = ((E_Z, psi, dq[2], ddq[2]), (E_Y, theta, dq[1], ddq[1]), (E_X, phi, dq[0], ddq[0]))
    out = []
    w_parent, dw_parent = np.asarray(w, float), np.asarray(dw, float)
    for axis, angle, rate, accel in links:
        r_t = rotation(axis, angle).T
        w_child = r_t @ w_parent + axis * rate
        dw_child = r_t @ dw_parent + np.cross(r_t @ w_parent, axis * rate) + axis * accel
        out.append((w_child, dw_child))
        w_parent, dw_parent = w_child, dw_child
    return out  # [(w_yaw, dw_yaw), (w_pitch, dw_pitch), (w_roll, dw_roll)]


def euler_side(q, dq, ddq, w, dw, inertia):
    """Joint torques [roll, pitch, yaw] the motion needs (motor minus friction) [N m]."""
    inertia = np.asarray(inertia, float)
    (w_y, dw_y), (w_p, dw_p), (w_r, dw_r) = chain_rates(q, dq, ddq, w, dw)
    body = {}
    for key, wb, dwb, k in (("Y", w_y, dw_y, 6), ("P", w_p, dw_p, 3), ("R", w_r, dw_r, 0)):
        i_b = np.diag(inertia[k:k + 3])
        body[key] = i_b @ dwb + np.cross(wb, i_b @ wb)
    phi, theta, _ = q
    outboard_pitch = body["P"] + rotation(E_X, phi) @ body["R"]
    outboard_yaw = body["Y"] + rotation(E_Y, theta) @ outboard_pitch
    return np.array([body["R"][0], outboard_pitch[1], outboard_yaw[2]])


def mass_matrix(q, inertia):
    zero = np.zeros(3)
    bias = euler_side(q, zero, zero, zero, zero, inertia)
    return np.column_stack([euler_side(q, zero, e, zero, zero, inertia) - bias for e in np.eye(3)])


def joint_torques(dq, tau, viscous, coulomb):
    return np.asarray(tau) - np.asarray(viscous) * dq - np.asarray(coulomb) * np.sign(dq)


def generalized_torques(q, dq, w, dw, tau, inertia, viscous, coulomb):
    """[MXR, MYP, MZY] = joint torques - bias, so that M ddq = [MXR, MYP, MZY]."""
    bias = euler_side(q, dq, np.zeros(3), w, dw, inertia)
    return joint_torques(dq, tau, viscous, coulomb) - bias


def dynamics_full(q, dq, w, dw, tau, inertia, viscous, coulomb):
    return np.linalg.solve(mass_matrix(q, inertia),
                           generalized_torques(q, dq, w, dw, tau, inertia, viscous, coulomb))


def roll_rate(q, dq, w):
    """Inertial angular velocity of the roll gimbal, in R [rad/s]."""
    return chain_rates(q, dq, np.zeros(3), w, np.zeros(3))[2][0]
