"""Eq. (12a-c), the simplified model (Assumption 1, I_Ry = I_Rz), against the derivation.

Compared with ``derive_all().simplified`` with the derived A_Ypsi under the same
assumption. Beside the verdict: what Assumption 1 costs against the full model, and
what the printed A_Ypsi (App. A1 Eq. 9) would cost in its place.
"""
from __future__ import annotations

import sympy as sp

from .. import paper
from ..simplified import assumption_1
from .findings import MATCH_RTOL, Context, Entry, Finding, decide, entry, two_digits
from .sampling import PAPER_INERTIA, differences, evaluate, evaluate_spec, with_torques
from .symbolic import symbolic_difference, torque_placeholders

#: The ids this check decides, with the row of [ddphi, ddtheta, ddpsi] each one is.
ROWS = {"eq12a": 1, "eq12b": 0, "eq12c": 2}
IDS = tuple(ROWS)


def check(ctx: Context) -> list[Entry]:
    """Eq. (12a-c) against the simplified model; their cost on other gimbals."""
    s, d, samples = ctx.s, ctx.d, ctx.samples
    xyz = torque_placeholders()
    derived_a_ypsi = d.dynamics.a_terms["A_Ypsi"].xreplace(assumption_1(s))
    printed = paper.eq12_simplified_accelerations(s, derived_a_ypsi, *xyz)
    derived = d.simplified.inverse_mass_matrix * sp.Matrix(xyz)
    a_placeholder = sp.Symbol("A_Ypsi")
    uses_a_ypsi = paper.eq12_simplified_accelerations(s, a_placeholder, *xyz)

    def torques_at(values):
        return with_torques(values, xyz, evaluate(d.dynamics.generalized_torques, values))

    def full_model(values):
        return evaluate_spec(d.functions["dynamics_full"], "ddq", values)

    scope = with_torques(ctx.values, xyz, ctx.gen_values)
    printed_values = evaluate(printed, scope)
    simplified_values = evaluate(d.simplified.ddq, ctx.values)
    # The same on gimbals that satisfy Assumption 1, against the full model ...
    printed_axis = evaluate(printed, torques_at(samples.axisymmetric))
    full_axis = full_model(samples.axisymmetric)
    # ... and what Assumption 1 costs on gimbals that do not satisfy it.
    full_general = full_model(ctx.values)
    # With the printed A_Ypsi instead: the paper's gimbal over its operating range,
    # and the random gimbals.
    with_printed = paper.eq12_simplified_accelerations(s, paper.a_terms(s)["A_Ypsi"], *xyz)
    op = samples.operating_eq12
    op_simplified = evaluate(d.simplified.ddq, op)
    op_with_printed = evaluate(with_printed, torques_at(op))
    general_with_printed = evaluate(with_printed, scope)

    out = []
    for id_, k in ROWS.items():
        sym = symbolic_difference(printed[k], derived[k], ctx.angles)
        num = differences(printed_values[:, [k]], simplified_values[:, [k]])
        f = decide(
            id_, sym, num,
            vs_full_axisymmetric=differences(printed_axis[:, [k]], full_axis[:, [k]])[1],
            vs_full_general=differences(printed_values[:, [k]], full_general[:, [k]])[1],
            involves_a_ypsi=uses_a_ypsi[k].has(a_placeholder),
            printed_a_ypsi_operating=differences(op_with_printed[:, [k]],
                                                 op_simplified[:, [k]])[1],
            printed_a_ypsi_general=differences(general_with_printed[:, [k]],
                                               simplified_values[:, [k]])[1])
        out.append(entry(f, *_explanations(f)))
    return out


def _explanations(f: Finding) -> list[str]:
    facts = f.facts
    label = f.id[2:]          # "eq12b" -> "12b"
    return [
        "Compared with derive_all().simplified (the mass matrix under Assumption 1, "
        "I_Rz -> I_Ry, exact MXR, MYP, MZY) with the derived A_Ypsi under the same "
        "assumption, on random gimbals (I_Ry != I_Rz). On gimbals with I_Ry = I_Rz it "
        + ("equals the full model too (max relative "
           if facts["vs_full_axisymmetric"] <= MATCH_RTOL else
           "does NOT equal the full model (max relative ")
        + f"{two_digits(facts['vs_full_axisymmetric'])}); "
        "on the general random gimbals it differs from the full model by up to "
        f"{two_digits(facts['vs_full_general'])} (their I_Ry and I_Rz differ by up to a "
        "factor 100): what Assumption 1 costs there.",
        "The paper's Table 2 gimbal has I_Ry = I_Rz, so for it Eq. (12) is exact."
        if PAPER_INERTIA[1] == PAPER_INERTIA[2] else "",
        "With the printed A_Ypsi (App. A1 Eq. 9) in place of the derived one, "
        f"Eq. ({label}) differs from the simplified model by up to "
        f"{two_digits(facts['printed_a_ypsi_operating'])} (relative) for the paper's gimbal "
        f"over pitch -10..0 deg, and up to {two_digits(facts['printed_a_ypsi_general'])} on "
        "the random gimbals and angles (where I_Px > I_Yz the printed "
        "A_Ypsi - I_Rx sin^2(theta) can vanish)."
        if facts["involves_a_ypsi"] else f"Eq. ({label}) does not involve A_Ypsi.",
    ]
