"""Energies of the gimbal in the frame that translates with O.

- Kinetic: T = sum_k 1/2 w_k . I_O,k w_k, with w_k the inertial angular velocity
  (the energy of the common translation with O, which no joint can change, is left out).
- Potential: V = sum_k m_k (base_R_k c_k) . f, the imbalance in the specific-force
  field f = a_O - g (at rest and level: the gravitational potential m g h).

Along a motion, d(T2 - T0 + V)/dt = Q . dq - dT/dw . dw + dV/df . df, with T2 and
T0 the parts of T quadratic in and free of dq (the Jacobi integral of Lagrange's
equations with the base's w(t) and f(t) prescribed); with the base still it is
d(T + V)/dt = Q . dq.
"""
from __future__ import annotations

import sympy as sp

from .bodies import inertia_about_origin
from .chain import Chain
from .kinematics import BodyMotion
from .specific_force import field_potential


def kinetic_energy(chain: Chain, bodies: tuple[BodyMotion, ...]) -> sp.Expr:
    """T [J]."""
    total = sp.Integer(0)
    for joint, body in zip(chain.joints, bodies):
        total += (body.w.T * inertia_about_origin(joint) * body.w)[0, 0] / 2
    return total


def potential_energy(chain: Chain, bodies: tuple[BodyMotion, ...]) -> sp.Expr:
    """V [J]."""
    return field_potential(chain, bodies)
