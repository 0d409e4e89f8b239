"""Symbols and frame definitions of the three-axis gimbal chain.

Frames (see the project contract):

- B, the base (the boat); its body rates w = [p, q, r] are given in B.
- Y, the yaw gimbal: rotated by psi about z of B.
- P, the pitch gimbal: rotated by theta about y of Y.
- R, the roll gimbal: rotated by phi about x of P. The camera is fixed to R;
  its line of sight is x of R.

Rotation matrices are named ``a_R_b``: they map coordinates in frame b to
coordinates in frame a (``v_in_a = a_R_b @ v_in_b``).

Everything here is a time-dependent SymPy object (functions of ``t``) so that
the kinematics can be differentiated; ``to_plain`` then swaps the functions and
their derivatives for plain symbols that the generated functions take as
inputs.
"""
from __future__ import annotations

from dataclasses import dataclass

import sympy as sp

t = sp.Symbol("t", real=True)


def _rot_x(angle: sp.Expr) -> sp.Matrix:
    c, s = sp.cos(angle), sp.sin(angle)
    return sp.Matrix([[1, 0, 0], [0, c, -s], [0, s, c]])


def _rot_y(angle: sp.Expr) -> sp.Matrix:
    c, s = sp.cos(angle), sp.sin(angle)
    return sp.Matrix([[c, 0, s], [0, 1, 0], [-s, 0, c]])


def _rot_z(angle: sp.Expr) -> sp.Matrix:
    c, s = sp.cos(angle), sp.sin(angle)
    return sp.Matrix([[c, -s, 0], [s, c, 0], [0, 0, 1]])


@dataclass(frozen=True)
class GimbalSymbols:
    """The plain symbols that the generated functions take as inputs.

    Vectors are in the contract's order: angles [phi, theta, psi] (roll, pitch,
    yaw), base rates [p, q, r], inertia [I_Rx, I_Ry, I_Rz, I_Px, I_Py, I_Pz,
    I_Yx, I_Yy, I_Yz], friction [roll, pitch, yaw].
    """

    q: sp.Matrix        # relative gimbal angles [phi, theta, psi] [rad]
    dq: sp.Matrix       # their rates [rad/s]
    ddq: sp.Matrix      # their accelerations [rad/s^2]
    w: sp.Matrix        # base body rates [p, q, r] in B [rad/s]
    dw: sp.Matrix       # their time derivatives [rad/s^2]
    tau: sp.Matrix      # motor torques [tau_R, tau_P, tau_Y] [N m]
    inertia: sp.Matrix  # principal inertias, 9 [kg m^2]
    viscous: sp.Matrix  # viscous friction [D_R, D_P, D_Y] [N m s]
    coulomb: sp.Matrix  # Coulomb friction [F_R, F_P, F_Y] [N m]

    def inertia_of(self, gimbal: str) -> sp.Matrix:
        """Diagonal inertia tensor of gimbal 'R', 'P' or 'Y', in its own frame."""
        k = {"R": 0, "P": 3, "Y": 6}[gimbal]
        return sp.diag(*self.inertia[k:k + 3])


def make_symbols() -> GimbalSymbols:
    """Create the input symbols, named as the paper names them."""
    vec = lambda names: sp.Matrix(sp.symbols(names, real=True))
    return GimbalSymbols(
        q=vec("phi theta psi"),
        dq=vec("dphi dtheta dpsi"),
        ddq=vec("ddphi ddtheta ddpsi"),
        w=vec("p q r"),
        dw=vec("dp dq dr"),
        tau=vec("tau_R tau_P tau_Y"),
        inertia=sp.Matrix(sp.symbols(
            "I_Rx I_Ry I_Rz I_Px I_Py I_Pz I_Yx I_Yy I_Yz", positive=True)),
        viscous=sp.Matrix(sp.symbols("D_R D_P D_Y", nonnegative=True)),
        coulomb=sp.Matrix(sp.symbols("F_R F_P F_Y", nonnegative=True)),
    )


@dataclass(frozen=True)
class GimbalChain:
    """The chain B -> Y -> P -> R with time-dependent angles and base rates."""

    syms: GimbalSymbols
    q_t: sp.Matrix        # [phi(t), theta(t), psi(t)]
    w_t: sp.Matrix        # [p(t), q(t), r(t)]
    base_R_yaw: sp.Matrix
    yaw_R_pitch: sp.Matrix
    pitch_R_roll: sp.Matrix

    def to_plain(self, expr):
        """Replace q(t), w(t) and their time derivatives by plain symbols.

        Second derivatives go first so that the first-derivative pattern does not
        match inside them.
        """
        s = self.syms
        subs = {}
        for k in range(3):
            subs[sp.Derivative(self.q_t[k], (t, 2))] = s.ddq[k]
        for k in range(3):
            subs[sp.Derivative(self.q_t[k], t)] = s.dq[k]
            subs[sp.Derivative(self.w_t[k], t)] = s.dw[k]
        out = expr.subs(subs)
        return out.subs({**{self.q_t[k]: s.q[k] for k in range(3)},
                         **{self.w_t[k]: s.w[k] for k in range(3)}})


def make_chain(syms: GimbalSymbols | None = None) -> GimbalChain:
    """Build the gimbal chain of the contract's frames."""
    syms = syms or make_symbols()
    q_t = sp.Matrix([sp.Function(str(s), real=True)(t) for s in syms.q])
    w_t = sp.Matrix([sp.Function(str(s), real=True)(t) for s in syms.w])
    phi, theta, psi = q_t
    return GimbalChain(
        syms=syms,
        q_t=q_t,
        w_t=w_t,
        base_R_yaw=_rot_z(psi),
        yaw_R_pitch=_rot_y(theta),
        pitch_R_roll=_rot_x(phi),
    )
