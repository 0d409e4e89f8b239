"""Newton-Euler about the common centre O: M(q) and h with M ddq = h.

In the frame that translates with O, each body turns about the fixed point O, so
the torque the joints must put on body k about O, in its frame, is

    T_k = I_O,k dw_k + w_k x (I_O,k w_k) + m_k c_k x f_k

(rate of change of its angular momentum about O, minus the specific-force field's
torque m c x (-f); see ``bodies`` and ``specific_force``). Joint k carries every body
outboard of it; the torque it transmits, in body k's frame, sums backward from the
camera:

    T_out,k = T_k + k_R_(k+1) T_out,(k+1)

Its component along the joint's axis is the joint torque, motor minus friction
(the reaction forces and the perpendicular reaction torques do no work along it):

    a_k . T_out,k = Q_k

The left-hand sides are linear in ddq: the coefficients form M(q), the rest is
the bias b, and h = Q - b. Rows and columns are in state order.
"""
from __future__ import annotations

from dataclasses import dataclass

import sympy as sp

from .bodies import first_moment, inertia_about_origin
from .chain import Chain
from .friction import joint_torques
from .kinematics import BodyMotion
from .specific_force import specific_force_in_body


@dataclass(frozen=True)
class GimbalDynamics:
    """M ddq = h, in the chain's symbols, state order."""

    mass_matrix: sp.Matrix          # n x n [kg m^2]
    bias: sp.Matrix                 # everything on the Newton-Euler side without ddq [N m]
    joint_torques: sp.Matrix        # Q: motor minus friction [N m]
    generalized_forces: sp.Matrix   # h = Q - bias [N m]


def body_torque(chain: Chain, k: int, body: BodyMotion) -> sp.Matrix:
    """T_k: torque the joints put on body k about O, in its frame [N m]."""
    joint = chain.joints[k]
    inertia = inertia_about_origin(joint)
    return (inertia * body.dw + body.w.cross(inertia * body.w)
            + first_moment(joint).cross(specific_force_in_body(chain, body)))


def split_linear(side: sp.Matrix, unknowns: sp.Matrix) -> tuple[sp.Matrix, sp.Matrix]:
    """(coefficient matrix, remainder) of expressions linear in ``unknowns``."""
    return side.jacobian(unknowns), side.xreplace({u: 0 for u in unknowns})


def derive_dynamics(chain: Chain, bodies: tuple[BodyMotion, ...]) -> GimbalDynamics:
    """M and h by the Newton-Euler backward pass."""
    n = len(chain.joints)
    axial = [None] * n
    outboard = sp.zeros(3, 1)
    for k in reversed(range(n)):
        if k + 1 < n:
            outboard = chain.joints[k + 1].parent_R_body * outboard
        outboard = body_torque(chain, k, bodies[k]) + outboard
        axial[k] = (chain.joints[k].axis.T * outboard)[0, 0]
    side = sp.Matrix(list(reversed(axial)))  # state order
    mass, bias = split_linear(side, chain.vector("ddq"))
    q = joint_torques(chain)
    return GimbalDynamics(mass_matrix=mass, bias=bias, joint_torques=q,
                          generalized_forces=q - bias)
