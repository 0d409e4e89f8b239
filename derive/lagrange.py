"""A second, independent route to the same dynamics: Lagrange's equations.

With the base rates prescribed functions of time, the kinetic energy
T(q, dq, t) = sum_i 1/2 w_i . I_i w_i gives

    d/dt (dT/d dq) - dT/dq = M_joint        (the joints' motor minus friction torques)

This shares only the kinematics with the Newton-Euler route of ``dynamics``; the
tests check that both give the same mass matrix and generalized torques.
"""
from __future__ import annotations

import sympy as sp

from .dynamics import Dynamics, joint_torques, split_linear
from .frames import GimbalChain, t
from .kinematics import Kinematics


def derive_dynamics_lagrange(chain: GimbalChain, kin: Kinematics) -> Dynamics:
    """Mass matrix and generalized torques from Lagrange's equations."""
    s = chain.syms
    energy_t = sp.Integer(0)
    for name, w in (("R", kin.w_roll_t), ("P", kin.w_pitch_t), ("Y", kin.w_yaw_t)):
        energy_t += (w.T * s.inertia_of(name) * w)[0, 0] / 2
    rates_t = [sp.diff(a, t) for a in chain.q_t]
    euler_side = sp.Matrix([
        sp.diff(sp.diff(energy_t, rate), t) - sp.diff(energy_t, angle)
        for angle, rate in zip(chain.q_t, rates_t)
    ])
    mass, bias = split_linear(chain.to_plain(euler_side), s.ddq)
    joint = joint_torques(s)
    return Dynamics(mass_matrix=mass, joint_torques=joint, bias=bias,
                    generalized_torques=joint - bias)
