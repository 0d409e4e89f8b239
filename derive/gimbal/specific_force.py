"""The specific-force field: gravity and the base's acceleration on unbalanced bodies.

The base carries O with inertial acceleration a_O. In the frame that translates
with O (without rotating), every body feels the uniform field -(a_O - g) per unit
mass: minus the specific force f = a_O - g, what an accelerometer at O reads (at
rest and level, B's z down: f = [0, 0, -g]). It acts at each centre of mass, so
about O a body with first moment m c feels the torque

    m c x (-f_body),        f_body = body_R_base f,

and the field has the potential V = sum_k m_k (base_R_k c_k) . f.
"""
from __future__ import annotations

import sympy as sp

from .bodies import first_moment
from .chain import Chain, ChainJoint
from .kinematics import BodyMotion


def specific_force_in_body(chain: Chain, body: BodyMotion) -> sp.Matrix:
    """f in the body's frame [m/s^2]."""
    return body.base_R_body.T * chain.specific_force


def field_torque(chain: Chain, joint: ChainJoint, body: BodyMotion) -> sp.Matrix:
    """Torque of the field on the body about O, in its frame: m c x (-f_body) [N m]."""
    return -first_moment(joint).cross(specific_force_in_body(chain, body))


def field_potential(chain: Chain, bodies: tuple[BodyMotion, ...]) -> sp.Expr:
    """Potential energy of the imbalance in the field [J]: sum of m (base_R c) . f."""
    total = sp.Integer(0)
    for joint, body in zip(chain.joints, bodies):
        total += ((body.base_R_body * first_moment(joint)).T * chain.specific_force)[0, 0]
    return total
