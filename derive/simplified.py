"""The simplified dynamics of the paper's Eq. (12), derived from the full model.

Assumption 1 (Eq. 8) makes the roll gimbal axisymmetric about its own axis:
I_Ry = I_Rz. Applied to the mass matrix it removes the pitch-yaw coupling
A_Ppsi = A_Ytheta = (I_Ry - I_Rz) sin(phi) cos(phi) cos(theta) and turns A_Ptheta into
I_Py + I_Ry. The generalized torques MXR, MYP, MZY are kept exact, as Eq. (12)
keeps them ("defined in Appendix A1"), so the simplified model differs from the
full one only by the mass matrix, and equals it when the gimbal satisfies the
assumption.

The substitution is I_Rz -> I_Ry (Eq. 12a is written with I_Py + I_Ry).
"""
from __future__ import annotations

from dataclasses import dataclass

import sympy as sp

from .dynamics import Dynamics, tidy
from .frames import GimbalSymbols


@dataclass(frozen=True)
class SimplifiedDynamics:
    """Eq. (12): ddq = inverse_mass_matrix * [MXR, MYP, MZY]."""

    mass_matrix: sp.Matrix          # M with I_Rz -> I_Ry [kg m^2]
    inverse_mass_matrix: sp.Matrix  # its inverse, the coefficients of Eq. (12) [1/(kg m^2)]
    ddq: sp.Matrix                  # [rad/s^2]


def assumption_1(syms: GimbalSymbols) -> dict[sp.Symbol, sp.Symbol]:
    """Eq. (8), I_Ry = I_Rz, as a substitution."""
    i_ry, i_rz = syms.inertia[1], syms.inertia[2]
    return {i_rz: i_ry}


def derive_simplified(syms: GimbalSymbols, full: Dynamics) -> SimplifiedDynamics:
    """Apply Assumption 1 to the full model's mass matrix and solve for ddq."""
    phi = syms.q[0]
    # sin^2 + cos^2 = 1 removes phi, which the assumption leaves only in that sum.
    pythagoras = {sp.sin(phi) ** 2: 1 - sp.cos(phi) ** 2}
    mass = full.mass_matrix.subs(assumption_1(syms)).subs(pythagoras).applyfunc(tidy)
    # Adjugate over determinant keeps each coefficient of Eq. (12) readable.
    determinant = sp.factor(tidy(mass.det(method="berkowitz")))
    inverse = mass.adjugate().applyfunc(tidy) / determinant
    return SimplifiedDynamics(
        mass_matrix=mass,
        inverse_mass_matrix=inverse,
        ddq=inverse * full.generalized_torques,
    )
