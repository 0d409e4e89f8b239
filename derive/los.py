"""Line-of-sight reference: joint rates that keep the camera inertially still.

The camera is fixed to the roll gimbal R. Its inertial angular velocity is
affine in the joint rates,

    w_roll_in_roll = J(q) dq + b(q, w),     J = d w_roll / d dq,

so the joint rates that cancel the base motion are dq = -J^-1 b. Keeping
w_roll = 0 for all time also zeroes its derivative, J ddq + c(q, dq, w, dw) = 0,
which gives ddq = -J^-1 c at those rates. det J = cos(theta): the solution
exists away from gimbal lock at theta = +-90 deg.
"""
from __future__ import annotations

from dataclasses import dataclass

import sympy as sp

from .frames import GimbalSymbols
from .kinematics import Kinematics


@dataclass(frozen=True)
class LineOfSightRates:
    dq: sp.Matrix    # [rad/s], function of q and w
    ddq: sp.Matrix   # [rad/s^2], function of q, w, dw


def derive_los_rates(syms: GimbalSymbols, kin: Kinematics) -> LineOfSightRates:
    """Solve w_roll = 0 and d/dt w_roll = 0 for the joint rates and accelerations."""
    jac = kin.w_roll.jacobian(syms.dq)
    offset = kin.w_roll.subs({d: 0 for d in syms.dq})
    jac_inv = jac.inv().applyfunc(sp.trigsimp)
    dq = (-jac_inv * offset).applyfunc(sp.trigsimp)
    accel_offset = kin.dw_roll.subs({a: 0 for a in syms.ddq})
    ddq = -jac_inv * accel_offset.subs(dict(zip(syms.dq, dq)))
    return LineOfSightRates(dq=dq, ddq=ddq)
