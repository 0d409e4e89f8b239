"""The contract's generated functions, as SymPy expressions with named inputs and outputs.

``build_functions()`` runs the whole derivation (frames -> kinematics -> dynamics
-> simplified -> line of sight) and returns one ``FunctionSpec`` per generated
function. ``export`` turns them into CasADi and C; the tests evaluate the same
specs with SymPy to cross-check the backends.
"""
from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache

import sympy as sp

from .controllers import controller_laws
from .dynamics import derive_dynamics, kinetic_energy, solve_accelerations
from .frames import make_chain
from .kinematics import derive_kinematics
from .los import derive_los_rates
from .paper_functions import printed_formulas
from .simplified import derive_simplified


@dataclass(frozen=True)
class FunctionSpec:
    """One generated function: ordered, named inputs and outputs."""

    name: str
    doc: str
    inputs: tuple[tuple[str, sp.Matrix], ...]    # (name, column of symbols)
    outputs: tuple[tuple[str, sp.Matrix], ...]   # (name, matrix of expressions)
    #: (symbol, expression) pairs the outputs use, evaluated in order; each
    #: expression may use the inputs and the symbols defined before it.
    intermediates: tuple[tuple[sp.Symbol, sp.Expr], ...] = ()

    def explicit_outputs(self) -> list[sp.Matrix]:
        """The outputs with every intermediate substituted: in the inputs only."""
        outputs = [expr for _, expr in self.outputs]
        for symbol, expr in reversed(self.intermediates):
            outputs = [out.xreplace({symbol: expr}) for out in outputs]
        return outputs


@dataclass(frozen=True)
class Derivation:
    """Everything the derivation produced, for export, reports and tests."""

    chain: object
    kinematics: object
    dynamics: object
    simplified: object
    los: object
    functions: dict[str, FunctionSpec]


@lru_cache(maxsize=1)
def derive_all() -> Derivation:
    """Run the derivation once per process (it takes a few seconds)."""
    chain = make_chain()
    s = chain.syms
    kin = derive_kinematics(chain)
    dyn = derive_dynamics(chain, kin)
    simple = derive_simplified(s, dyn)
    los = derive_los_rates(s, kin)
    ddq_full, cramer_definitions = solve_accelerations(dyn.mass_matrix, dyn.generalized_torques)

    state = (("q", s.q), ("dq", s.dq), ("w", s.w), ("dw", s.dw), ("tau", s.tau),
             ("inertia", s.inertia), ("viscous", s.viscous), ("coulomb", s.coulomb))
    a_terms = dyn.a_terms
    gen = dyn.generalized_torques
    specs = [
        FunctionSpec(
            "kinematics",
            "Inertial angular velocity of each gimbal in its own frame [rad/s] (Eq. 3-5).",
            (("q", s.q), ("dq", s.dq), ("w", s.w)),
            (("w_yaw", kin.w_yaw), ("w_pitch", kin.w_pitch), ("w_roll", kin.w_roll)),
        ),
        FunctionSpec(
            "a_terms",
            "The paper's A-terms, the entries of the mass matrix [kg m^2] (App. A1 Eq. 4-10).",
            (("q", s.q), ("inertia", s.inertia)),
            tuple((name, sp.Matrix([expr])) for name, expr in a_terms.items()),
        ),
        FunctionSpec(
            "mass_matrix",
            "Mass matrix M(q) [kg m^2], rows and columns [phi, theta, psi].",
            (("q", s.q), ("inertia", s.inertia)),
            (("M", dyn.mass_matrix),),
        ),
        FunctionSpec(
            "generalized_torques",
            "MXR, MYP, MZY [N m], so that M ddq = [MXR, MYP, MZY] (App. A1 Eq. 11-13).",
            state,
            tuple((name, sp.Matrix([gen[k]])) for k, name in enumerate(("MXR", "MYP", "MZY"))),
        ),
        FunctionSpec(
            "dynamics_full",
            "Joint accelerations ddq [rad/s^2] of the full coupled model (Eq. 7).",
            state,
            (("ddq", ddq_full),),
            cramer_definitions,
        ),
        FunctionSpec(
            "dynamics_simplified",
            "Joint accelerations ddq [rad/s^2] under Assumption 1, I_Ry = I_Rz (Eq. 12).",
            state,
            (("ddq", simple.ddq),),
        ),
        FunctionSpec(
            "los_rates",
            "Joint rates dq [rad/s] and accelerations ddq [rad/s^2] that keep the roll "
            "gimbal (the camera) inertially still.",
            (("q", s.q), ("w", s.w), ("dw", s.dw)),
            (("dq", los.dq), ("ddq", los.ddq)),
        ),
        FunctionSpec(
            "kinetic_energy",
            "Kinetic energy of the three gimbals [J] (not in the paper; used by the checks).",
            (("q", s.q), ("dq", s.dq), ("w", s.w), ("inertia", s.inertia)),
            (("T", sp.Matrix([kinetic_energy(chain, kin)])),),
        ),
    ]
    specs += [FunctionSpec(law.name, law.doc, law.inputs, law.outputs) for law in controller_laws()]
    # The paper's printed F and A_Ypsi, for isp verify to judge (not part of the model).
    specs += [FunctionSpec(f.name, f.doc, f.inputs, f.outputs) for f in printed_formulas(s)]
    return Derivation(
        chain=chain,
        kinematics=kin,
        dynamics=dyn,
        simplified=simple,
        los=los,
        functions={spec.name: spec for spec in specs},
    )
