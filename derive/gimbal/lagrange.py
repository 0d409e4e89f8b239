"""The second, independent route to M and h: Lagrange's equations.

In the frame that translates with O the gimbal has the kinetic energy
T(q, dq, w) = sum_k 1/2 w_k . I_O,k w_k and the potential V(q, f) of its
imbalance in the specific-force field; the base's rates w(t) and f(t) are
prescribed functions of time. Lagrange's equations,

    d/dt (dT/d dq) - dT/dq + dV/dq = Q,

with d/dt g(q, dq, w) = g_q dq + g_dq ddq + g_w dw, give M = d^2 T / d dq^2 and the
rest. This route shares the angular velocities with Newton-Euler, but none of
its angular accelerations, torques or backward pass; the tests check both agree.
"""
from __future__ import annotations

import sympy as sp

from .chain import Chain
from .dynamics import GimbalDynamics, split_linear
from .energy import kinetic_energy, potential_energy
from .friction import joint_torques
from .kinematics import BodyMotion


def derive_dynamics_lagrange(chain: Chain, bodies: tuple[BodyMotion, ...]) -> GimbalDynamics:
    """M and h from Lagrange's equations, state order."""
    q, dq, ddq = chain.vector("q"), chain.vector("dq"), chain.vector("ddq")
    energy = kinetic_energy(chain, bodies)
    potential = potential_energy(chain, bodies)
    momentum = sp.Matrix([energy]).jacobian(dq).T   # dT/d dq
    momentum_rate = momentum.jacobian(q) * dq + momentum.jacobian(dq) * ddq \
        + momentum.jacobian(chain.w) * chain.dw
    side = momentum_rate - sp.Matrix([energy]).jacobian(q).T \
        + sp.Matrix([potential]).jacobian(q).T
    mass, bias = split_linear(side, ddq)
    torques = joint_torques(chain)
    return GimbalDynamics(mass_matrix=mass, bias=bias, joint_torques=torques,
                          generalized_forces=torques - bias)
