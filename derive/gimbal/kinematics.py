"""Angular velocities and accelerations of the bodies, outward from the base.

Body k's inertial angular velocity, in its own frame, is its parent's rotated
into it plus its own joint rate about its axis; its derivative follows by the
transport theorem (d/dt body_R_parent = -[a dq]x body_R_parent):

    w_k  = body_R_parent w_parent + a_k dq_k
    dw_k = body_R_parent dw_parent + (body_R_parent w_parent) x (a_k dq_k) + a_k ddq_k

starting from the base's w and dw in B. The derivative of the coordinates of an
angular velocity in its own body's frame is the inertial angular acceleration in
that frame, which is what Euler's equation needs.
"""
from __future__ import annotations

from dataclasses import dataclass

import sympy as sp

from .chain import Chain


@dataclass(frozen=True)
class BodyMotion:
    """One body's orientation and rotation rates (all in the chain's symbols)."""

    base_R_body: sp.Matrix   # 3x3, in q
    w: sp.Matrix             # inertial angular velocity in the body's frame [rad/s]
    dw: sp.Matrix            # its time derivative, in the body's frame [rad/s^2], with ddq
    jacobian: sp.Matrix      # d w / d dq, 3 x n, columns in state order [-]


def derive_kinematics(chain: Chain) -> tuple[BodyMotion, ...]:
    """The motion of every body, from the base outward."""
    dq_state = chain.vector("dq")
    base_R, w, dw = sp.eye(3), chain.w, chain.dw
    bodies = []
    for joint in chain.joints:
        body_R_parent = joint.parent_R_body.T
        carried = body_R_parent * w
        own = joint.axis * joint.dq
        w = carried + own
        dw = body_R_parent * dw + carried.cross(own) + joint.axis * joint.ddq
        base_R = base_R * joint.parent_R_body
        bodies.append(BodyMotion(base_R_body=base_R, w=w, dw=dw, jacobian=w.jacobian(dq_state)))
    return tuple(bodies)
