"""Joint torques: the motor's minus viscous and Coulomb friction.

Each acts about the joint's signed axis, the axis its angle turns about, so
tau dq is the motor's power and friction always takes power out:

    Q_k = tau_k - D_k dq_k - F_k sign(dq_k)
"""
from __future__ import annotations

import sympy as sp

from .chain import Chain


def joint_torques(chain: Chain) -> sp.Matrix:
    """Q in state order [N m]."""
    return sp.Matrix([j.tau - j.viscous * j.dq - j.coulomb * sp.sign(j.dq) for j in chain.state])
