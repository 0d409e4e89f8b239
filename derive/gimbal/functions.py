"""The contract's functions of a gimbal, as CasADi functions with named inputs and outputs.

SymPy provides M, h, the line-of-sight pieces and the energies as expressions;
CasADi solves the small linear systems (ddq = M^-1 h by Cramer's rule, as the
paper's Eq. 7 does), so that SymPy never inverts a symbolic matrix, and CasADi's
common-subexpression elimination keeps each function's graph small.

Inputs, every per-joint vector in state order (n joints):

    q, dq, ddq (n) [rad, rad/s, rad/s^2]; w, dw (3) base rates in B [rad/s, rad/s^2];
    specific_force (3) a_O - g in B [m/s^2]; tau (n) [N m];
    body_inertia (6 n) [kg m^2]; mass (n) [kg]; com (3 n) [m]; viscous (n) [N m s];
    coulomb (n) [N m]
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import casadi as ca
import sympy as sp

from ..to_casadi import SympyToCasadi
from .chain import Chain, make_chain
from .dynamics import GimbalDynamics, derive_dynamics
from .energy import kinetic_energy, potential_energy
from .kinematics import BodyMotion, derive_kinematics
from .los import LineOfSight, derive_line_of_sight

BODY = ("body_inertia", "mass", "com")
FULL_STATE = ("q", "dq", "w", "dw", "specific_force", "tau", *BODY, "viscous", "coulomb")

#: name -> (inputs, doc); the outputs are set in ``gimbal_functions``.
SIGNATURES: dict[str, tuple[tuple[str, ...], str]] = {
    "mass_matrix": (("q", *BODY), "Mass matrix M(q) [kg m^2], rows and columns in state order."),
    "generalized_forces": (FULL_STATE, "h [N m], so that M ddq = h: motor torques minus "
                           "friction, minus the gyroscopic, base-motion and imbalance terms."),
    "dynamics": (FULL_STATE, "Joint accelerations ddq [rad/s^2] = M^-1 h (Cramer's rule)."),
    "los_rates": (("q", "w", "dw"), "Joint rates dq [rad/s] and accelerations ddq [rad/s^2] "
                  "that hold the camera's attitude (or, for \"direction\", its line of sight)."),
    "kinetic_energy": (("q", "dq", "w", *BODY), "Kinetic energy T [J] in the frame that "
                       "translates with O: sum of 1/2 w_k . I_O,k w_k."),
    "potential_energy": (("q", "specific_force", "mass", "com"), "Potential energy V [J] of "
                         "the imbalance in the specific-force field: sum of m_k (base_R_k c_k) . f."),
    "kinematics": (("q", "dq", "ddq", "w", "dw"), "Each body's inertial angular velocity "
                   "w_<joint> [rad/s] and acceleration dw_<joint> [rad/s^2], in its own frame."),
}


@dataclass(frozen=True)
class GimbalDerivation:
    """Everything SymPy derived for one gimbal (Newton-Euler route)."""

    chain: Chain
    bodies: tuple[BodyMotion, ...]
    dynamics: GimbalDynamics
    line_of_sight: LineOfSight
    kinetic_energy: sp.Expr
    potential_energy: sp.Expr


def derive_gimbal(description: dict[str, Any]) -> GimbalDerivation:
    """Run the derivation of a description (``GimbalDescription.to_dict()``)."""
    chain = make_chain(description)
    bodies = derive_kinematics(chain)
    return GimbalDerivation(
        chain=chain, bodies=bodies, dynamics=derive_dynamics(chain, bodies),
        line_of_sight=derive_line_of_sight(chain, bodies),
        kinetic_energy=kinetic_energy(chain, bodies),
        potential_energy=potential_energy(chain, bodies),
    )


def solve_small(a: ca.SX, b: ca.SX) -> ca.SX:
    """a^-1 b for a 2 x 2 or 3 x 3 matrix by Cramer's rule (columns replaced by b)."""
    n = a.shape[0]
    if n == 2:
        det = a[0, 0] * a[1, 1] - a[0, 1] * a[1, 0]
        return ca.vertcat(b[0] * a[1, 1] - a[0, 1] * b[1], a[0, 0] * b[1] - b[0] * a[1, 0]) / det
    if n == 3:
        def det3(c0, c1, c2):
            return ca.dot(c0, ca.cross(c1, c2))
        cols = [a[:, k] for k in range(3)]
        det = det3(*cols)
        return ca.vertcat(*[det3(*[b if j == k else cols[j] for j in range(3)])
                            for k in range(3)]) / det
    raise ValueError(f"solve_small takes 2 x 2 or 3 x 3, got {n} x {n}")


def gimbal_functions(derivation: GimbalDerivation) -> dict[str, ca.Function]:
    """The generated functions of a gimbal, each with named SX inputs and outputs."""
    chain = derivation.chain
    symbols = dict(chain.inputs())
    symbols["ddq"] = chain.vector("ddq")
    sx = {name: ca.SX.sym(name, column.shape[0]) for name, column in symbols.items()}
    translate = SympyToCasadi({sym: sx[name][k] for name, column in symbols.items()
                               for k, sym in enumerate(column)})
    dyn, los = derivation.dynamics, derivation.line_of_sight

    mass = translate(dyn.mass_matrix)
    forces = translate(dyn.generalized_forces)
    # Line of sight: rates from S J dq = -S b, then accelerations from S J ddq = -S c at them.
    jac = translate(los.jacobian)
    dq_los = -solve_small(jac, translate(los.rate_offset))
    accel_offset = ca.substitute(translate(los.accel_offset), sx["dq"], dq_los)
    ddq_los = -solve_small(jac, accel_offset)
    kinematics = []
    for joint, body in reversed(list(zip(chain.joints, derivation.bodies))):
        kinematics += [(f"w_{joint.name}", translate(body.w)), (f"dw_{joint.name}", translate(body.dw))]

    outputs = {
        "mass_matrix": [("M", mass)],
        "generalized_forces": [("h", forces)],
        "dynamics": [("ddq", solve_small(mass, forces))],
        "los_rates": [("dq", dq_los), ("ddq", ddq_los)],
        "kinetic_energy": [("T", translate(derivation.kinetic_energy))],
        "potential_energy": [("V", translate(derivation.potential_energy))],
        "kinematics": kinematics,
    }
    functions = {}
    for name, (inputs, _) in SIGNATURES.items():
        outs = outputs[name]
        functions[name] = ca.Function(
            name, [sx[i] for i in inputs], [expr for _, expr in outs],
            list(inputs), [o for o, _ in outs], {"cse": True})
    return functions
