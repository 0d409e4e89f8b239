"""Eq. (7), the joint accelerations by Cramer's rule, against the derivation.

Symbolically against ``derive.dynamics.solve_accelerations`` for a mass matrix with
the derived zero pattern and every entry and torque a placeholder, so that it holds
whatever the A-terms are; numerically, with the derived A-terms and torques, against
the generated ``dynamics_full``.
"""
from __future__ import annotations

import sympy as sp

from .. import paper
from ..dynamics import A_TERM_INDEX, solve_accelerations
from .findings import MATCH_RTOL, Context, Entry, decide, entry
from .sampling import differences, evaluate, evaluate_spec, with_torques
from .symbolic import symbolic_difference, torque_placeholders

#: The ids this check decides, in the order [phi, theta, psi] of the accelerations.
IDS = ("eq7_phi", "eq7_theta", "eq7_psi")


def _cramer_generic(ctx: Context, rhs: sp.Matrix) -> tuple[sp.Matrix, sp.Expr, dict]:
    """Cramer's rule for A-term placeholders in the derived zero pattern.

    Returns the accelerations (3 x 1), det M, and the A-term placeholders by name.
    """
    cramer, definitions = solve_accelerations(ctx.d.dynamics.mass_matrix, rhs)
    entry_of = {sym: expr for sym, expr in definitions}
    generic = {name: sp.Symbol(name) for name in ctx.d.dynamics.a_terms}
    placeholder_of = {}
    for name, (i, j) in A_TERM_INDEX.items():
        placeholder_of[sp.Symbol(f"_M{i}{j}")] = generic[name]
    for i in range(3):
        for j in range(3):
            m_ij = sp.Symbol(f"_M{i}{j}")
            if m_ij not in placeholder_of:
                placeholder_of[m_ij] = entry_of[m_ij]      # the structural zeros
    det_expr = entry_of[sp.Symbol("_det")].xreplace(placeholder_of)
    accelerations = cramer.xreplace({sp.Symbol("_det"): det_expr}).xreplace(placeholder_of)
    accelerations = accelerations.xreplace({sp.Symbol(f"_b{i}"): v for i, v in enumerate(rhs)})
    return accelerations, det_expr, generic


def check(ctx: Context) -> list[Entry]:
    """Eq. (7a-c) against Cramer's rule and against ``dynamics_full``."""
    x, y, z = torque_placeholders()
    cramer_generic, det_expr, generic = _cramer_generic(ctx, sp.Matrix([x, y, z]))
    printed_generic = paper.eq7_accelerations(generic, x, y, z)
    printed = paper.eq7_accelerations(ctx.d.dynamics.a_terms, x, y, z)
    printed_values = evaluate(printed, with_torques(ctx.values, (x, y, z), ctx.gen_values))
    derived_values = evaluate_spec(ctx.d.functions["dynamics_full"], "ddq", ctx.values)
    denominator = sp.fraction(printed_generic[2])[1]
    minus_det = symbolic_difference(denominator, -det_expr, ctx.angles)
    out = []
    for k, id_ in enumerate(IDS):
        sym = symbolic_difference(printed_generic[k], cramer_generic[k], ctx.angles)
        num = differences(printed_values[:, [k]], derived_values[:, [k]])
        f = decide(id_, sym, num, denominator_is_minus_det=minus_det.zero)
        out.append(entry(
            f,
            "Eq. (7) is Cramer's rule: compared with derive.dynamics.solve_accelerations "
            "for any A-terms in the derived zero pattern (symbolic, A-terms and torques "
            "as placeholders) and, numerically, with the derived A-terms and torques "
            "against dynamics_full. "
            + ("The paper's common denominator is -det M. "
               if f.facts["denominator_is_minus_det"] else "")
            + _inherits_a_ypsi(ctx)))
    return out


def _inherits_a_ypsi(ctx: Context) -> str:
    """Said only when the printed A_Ypsi is shown wrong (against the Lagrange route)."""
    if ctx.evidence["lagrange_a_ypsi_vs_printed"] > MATCH_RTOL:
        return "With the printed A-terms it inherits A_Ypsi's error."
    return ""
