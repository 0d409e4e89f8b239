"""Coupled gimbal dynamics by Newton-Euler, put in the paper's form (Eq. 7, App. A1).

Each gimbal is a rigid body rotating about the common point of the three joint
axes (balanced gimbals: no gravity or base-translation torques), with a diagonal
inertia tensor in its own frame. Euler's equation gives the torque each body
needs,

    T_i = I_i dw_i + w_i x (I_i w_i)            (in frame i)

and the joint torque about each axis carries everything outboard of it:

    roll joint  (x of P = x of R): M_PRx = x . T_R
    pitch joint (y of Y = y of P): M_YPy = y . (T_P + pitch_R_roll T_R)
    yaw joint   (z of B = z of Y): M_BYz = z . (T_Y + yaw_R_pitch (T_P + pitch_R_roll T_R))

with the joint torque M_i = tau_i - D_i dq_i - F_i sign(dq_i). The left-hand sides
are linear in ddq: M(q) ddq + h(q, dq, w, dw) = M_joint. The mass matrix M holds
the paper's A-terms, and the generalized torques are [MXR, MYP, MZY] = M_joint - h,
so that M ddq = [MXR, MYP, MZY].

Rows and columns are ordered [phi, theta, psi] (roll, pitch, yaw) everywhere.
"""
from __future__ import annotations

from dataclasses import dataclass

import sympy as sp

from .frames import GimbalChain, GimbalSymbols
from .kinematics import Kinematics

#: (row, column) of each A-term in the mass matrix, paper App. A1 Eq. (1)-(3):
#:   A_Rphi ddphi + A_Rpsi ddpsi = MXR
#:   A_Ptheta ddtheta + A_Ppsi ddpsi = MYP
#:   A_Yphi ddphi + A_Ytheta ddtheta + A_Ypsi ddpsi = MZY
A_TERM_INDEX = {
    "A_Rphi": (0, 0),
    "A_Rpsi": (0, 2),
    "A_Ptheta": (1, 1),
    "A_Ppsi": (1, 2),
    "A_Yphi": (2, 0),
    "A_Ypsi": (2, 2),
    "A_Ytheta": (2, 1),
}


@dataclass(frozen=True)
class Dynamics:
    """The dynamics in the paper's form; all in the plain input symbols."""

    mass_matrix: sp.Matrix            # 3x3 [kg m^2]
    joint_torques: sp.Matrix          # [M_PRx, M_YPy, M_BYz]: motor minus friction [N m]
    bias: sp.Matrix                   # h: everything in the Euler side without ddq [N m]
    generalized_torques: sp.Matrix    # [MXR, MYP, MZY] = joint_torques - bias [N m]

    @property
    def a_terms(self) -> dict[str, sp.Expr]:
        return {name: self.mass_matrix[i, j] for name, (i, j) in A_TERM_INDEX.items()}


def euler_torque(inertia: sp.Matrix, w: sp.Matrix, dw: sp.Matrix) -> sp.Matrix:
    """Torque a rigid body needs: I dw + w x (I w), all in its own frame [N m]."""
    return inertia * dw + w.cross(inertia * w)


def joint_torques(syms: GimbalSymbols) -> sp.Matrix:
    """Motor torque minus viscous and Coulomb friction on each joint, Eq. (A14-A16)."""
    return sp.Matrix([
        syms.tau[k] - syms.viscous[k] * syms.dq[k] - syms.coulomb[k] * sp.sign(syms.dq[k])
        for k in range(3)
    ])


def split_linear(euler_side: sp.Matrix, ddq: sp.Matrix) -> tuple[sp.Matrix, sp.Matrix]:
    """Split expressions linear in ddq into (coefficient matrix, remainder)."""
    mass = euler_side.jacobian(ddq).applyfunc(tidy)
    bias = euler_side.subs({a: 0 for a in ddq})
    return mass, bias


def tidy(expr: sp.Expr) -> sp.Expr:
    """Expanded, then collected by inertia and factored: the paper's way of writing A-terms."""
    expanded = sp.expand(expr)
    inertias = sorted((s for s in expanded.free_symbols if s.name.startswith("I_")), key=str)
    collected = sp.collect(expanded, inertias, evaluate=False)
    by_inertia = sp.Add(*(sp.factor(coeff) * key for key, coeff in collected.items()))
    return min(by_inertia, sp.factor(expanded), key=sp.count_ops)


def derive_dynamics(chain: GimbalChain, kin: Kinematics) -> Dynamics:
    """Newton-Euler equations of the three gimbals in the paper's form."""
    s = chain.syms
    torque_roll = euler_torque(s.inertia_of("R"), kin.w_roll, kin.dw_roll)
    torque_pitch = euler_torque(s.inertia_of("P"), kin.w_pitch, kin.dw_pitch)
    torque_yaw = euler_torque(s.inertia_of("Y"), kin.w_yaw, kin.dw_yaw)
    # Torque the pitch joint transmits, in P, and the yaw joint, in Y.
    outboard_of_pitch = torque_pitch + chain.to_plain(chain.pitch_R_roll) * torque_roll
    outboard_of_yaw = torque_yaw + chain.to_plain(chain.yaw_R_pitch) * outboard_of_pitch
    euler_side = sp.Matrix([torque_roll[0], outboard_of_pitch[1], outboard_of_yaw[2]])
    mass, bias = split_linear(euler_side, s.ddq)
    joint = joint_torques(s)
    return Dynamics(
        mass_matrix=mass,
        joint_torques=joint,
        bias=bias,
        generalized_torques=joint - bias,
    )


def solve_accelerations(mass: sp.Matrix, rhs: sp.Matrix) -> tuple[sp.Matrix, tuple]:
    """ddq = M^-1 rhs by Cramer's rule, the form of Eq. (7).

    Returns the solution in placeholder symbols for the entries of M, of rhs and
    for det M, and the (placeholder, expression) pairs that define them, in the
    order they must be evaluated. Keeping the placeholders keeps the generated
    code to one evaluation of each A-term and generalized torque; substituting
    them back gives the explicit expression.
    """
    m = sp.Matrix(3, 3, lambda i, j: sp.Symbol(f"_M{i}{j}"))
    b = sp.Matrix(3, 1, lambda i, _: sp.Symbol(f"_b{i}"))
    det = sp.Symbol("_det")
    rows = []
    for k in range(3):
        replaced = m.copy()
        replaced[:, k] = b
        rows.append(replaced.det(method="berkowitz") / det)
    definitions = [(m[i, j], mass[i, j]) for i in range(3) for j in range(3)]
    definitions += [(b[i], rhs[i]) for i in range(3)]
    definitions.append((det, m.det(method="berkowitz")))
    return sp.Matrix(rows), tuple(definitions)


def kinetic_energy(chain: GimbalChain, kin: Kinematics) -> sp.Expr:
    """Kinetic energy of the three gimbals [J]: sum of 1/2 w_i . I_i w_i."""
    s = chain.syms
    total = sp.Integer(0)
    for name, w in (("R", kin.w_roll), ("P", kin.w_pitch), ("Y", kin.w_yaw)):
        total += (w.T * s.inertia_of(name) * w)[0, 0] / 2
    return total
