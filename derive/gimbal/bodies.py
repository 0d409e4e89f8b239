"""Inertia of each body about the common centre O: the centre-of-mass offsets.

A gimbal file gives each body's inertia tensor about its own centre of mass c
(in its frame), its mass m and c from O. All the joint axes pass through O, and
O is fixed in every body, so each body's rotation is best described about O:

    I_O = I_c + m (|c|^2 E - c c^T)        (parallel-axis theorem, full tensor)
"""
from __future__ import annotations

import sympy as sp

from .chain import ChainJoint


def inertia_tensor(six: sp.Matrix) -> sp.Matrix:
    """The symmetric tensor of [Ixx, Iyy, Izz, Ixy, Ixz, Iyz] (its own entries) [kg m^2]."""
    xx, yy, zz, xy, xz, yz = six
    return sp.Matrix([[xx, xy, xz], [xy, yy, yz], [xz, yz, zz]])


def inertia_about_origin(joint: ChainJoint) -> sp.Matrix:
    """Tensor of the body that ``joint`` turns, about O, in the body's frame [kg m^2]."""
    c = joint.com
    return inertia_tensor(joint.inertia) + joint.mass * ((c.T * c)[0, 0] * sp.eye(3) - c * c.T)


def first_moment(joint: ChainJoint) -> sp.Matrix:
    """m c: the body's imbalance about O, in its frame [kg m]."""
    return joint.mass * joint.com
