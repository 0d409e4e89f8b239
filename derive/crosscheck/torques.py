"""The generalized torques MXR, MYP, MZY (App. A1 Eq. 11-16) against the derivation.

Where the printed MZY differs, the check finds which printed groups differ: the
inertias whose coefficients differ, and which of them each one-sign correction of a
printed group removes (``mzy_terms_facts``).
"""
from __future__ import annotations

from collections.abc import Callable

import sympy as sp

from .. import paper
from ..frames import GimbalSymbols
from ..kinematics import Kinematics
from .findings import Context, Entry, Finding, decide, default_summary, entry, two_digits
from .sampling import differences, evaluate
from .symbolic import SymbolicResult, symbolic_difference

#: The ids this check decides, in the order of the derived generalized torques.
IDS = ("MXR", "MYP", "MZY")

#: How the text that cannot be read as one expression was read (the comments that
#: start with "Reading:" in derive/paper.py have the details).
READINGS = {
    "MYP": "the braces after I_Ry and the parenthesis after I_Rz do not close where "
           "the physics needs them; read as I_Ry({..} s_phi + {..} c_phi) and "
           "I_Rz((..) c_phi - [..] s_phi)",
    "MZY": "labelled ZY; omega^Y_YYX read as omega^Y_IYx; the roll part of the c_theta "
           "group repeats fragments of lines and is read as s_phi (I_Ry group) + c_phi "
           "(I_Rz group), both as MYP prints them",
}


def printed_torques(s: GimbalSymbols, k: Kinematics) -> dict[str, sp.Expr]:
    """The printed MXR, MYP, MZY [N m], the omegas they leave unexpanded from ``k``."""
    return {"MXR": paper.mxr(s, k.w_roll),
            "MYP": paper.myp(s, k.w_pitch, k.w_roll),
            "MZY": paper.mzy(s, k.w_yaw, k.w_pitch, k.w_roll)}


def check(ctx: Context) -> list[Entry]:
    """Each printed torque against ``derive_all().dynamics.generalized_torques``."""
    printed = printed_torques(ctx.s, ctx.d.kinematics)
    friction = symbolic_difference(paper.joint_torques(ctx.s), ctx.d.dynamics.joint_torques,
                                   ctx.angles)
    out = []
    for k, name in enumerate(IDS):
        derived = ctx.d.dynamics.generalized_torques[k]
        sym = symbolic_difference(printed[name], derived, ctx.angles)
        num = differences(evaluate(printed[name], ctx.values), ctx.gen_values[:, [k]])
        facts = {"friction_equal": friction.decided and friction.remainder[k] == 0}
        if name == "MZY":
            facts.update(mzy_terms_facts(ctx, sym))
        f = decide(name, sym, num, reading=READINGS.get(name), **facts)
        out.append(entry(
            f,
            f"Derived: derive_all().dynamics.generalized_torques[{k}]; the omega "
            "components the paper leaves unexpanded are taken from derive.kinematics.",
            "The joint torque (App. A1 Eq. 14-16, motor minus viscous and Coulomb "
            "friction) equals the derived one." if f.facts["friction_equal"]
            else "The joint torque (App. A1 Eq. 14-16) differs from the derived one.",
            _mzy_explanation(f, ctx.evidence),
            summary=_mzy_summary(f)))
    return out


def _differing_inertias(s: GimbalSymbols, remainder: sp.Expr) -> list[str]:
    """The inertias whose coefficient in a (normal-form) difference is not zero."""
    expanded = sp.expand(remainder)
    return [str(i) for i in s.inertia if expanded.coeff(i) != 0]


def _mzy_corrections(s: GimbalSymbols) -> dict[str, tuple[str, Callable[[sp.Expr], sp.Expr]]]:
    """Corrections of the printed MZY to try, each one sign of one printed group."""
    dr = s.dw[2]
    return {
        "yaw_gyro": ("the sign of the yaw gimbal's gyroscopic term "
                     "+(I_Yy - I_Yx) w_Yx w_Yy", lambda e: -e),
        "s_theta_pitch": ("the sign of dr in the I_Px bracket [dr - (p c_psi + q s_psi) dtheta]",
                          lambda e: e.xreplace({dr: -dr})),
        "s_theta_roll": ("the sign of the roll gimbal's group inside s_theta(...), "
                         "-I_Rx{...} - (I_Rz - I_Ry) w_Rz w_Ry", lambda e: -e),
    }


def mzy_terms_facts(ctx: Context, sym: SymbolicResult) -> dict:
    """Which printed groups of MZY differ: per inertia, and per one-sign correction.

    Returns ``differing_inertias`` (None when ``sym`` is undecided),
    ``remaining_after_each_correction`` (group -> inertias still differing),
    ``all_corrections_match`` (all corrections together leave no difference) and
    ``corrections`` (group -> what is flipped, in words).
    """
    k = ctx.d.kinematics
    terms = paper.mzy_terms(ctx.s, k.w_yaw, k.w_pitch, k.w_roll)
    derived = ctx.d.dynamics.generalized_torques[2]
    facts = {"differing_inertias": (_differing_inertias(ctx.s, sym.remainder)
                                    if sym.decided else None)}
    corrections = _mzy_corrections(ctx.s)
    per_correction = {}
    for group, (_, fix) in corrections.items():
        fixed = dict(terms)
        fixed[group] = fix(terms[group])
        rem = symbolic_difference(sp.Add(*fixed.values()), derived, ctx.angles).remainder
        per_correction[group] = _differing_inertias(ctx.s, rem)
    all_fixed = {g: corrections[g][1](e) if g in corrections else e for g, e in terms.items()}
    facts["remaining_after_each_correction"] = per_correction
    facts["all_corrections_match"] = symbolic_difference(
        sp.Add(*all_fixed.values()), derived, ctx.angles).zero
    facts["corrections"] = {g: text for g, (text, _) in corrections.items()}
    return facts


def _mzy_summary(f: Finding) -> str:
    if f.verdict == "mismatch" and f.facts.get("all_corrections_match"):
        return ("exactly three printed signs, " + "; ".join(f.facts["corrections"].values())
                + " (derived signs right)")
    return default_summary(f)


def _mzy_explanation(f: Finding, ev: dict) -> str:
    """Which printed groups of MZY differ and why the derived signs are right.

    Only for a mismatch, and the why only when the corrections tried are the whole
    difference.
    """
    if f.id != "MZY" or f.verdict != "mismatch":
        return ""
    facts = f.facts
    differing = facts["differing_inertias"]
    remaining = facts["remaining_after_each_correction"]
    lines = [f"The coefficients of {', '.join(differing)} differ (the normal form of derived - "
             "printed, per inertia)."]
    for group, text in facts["corrections"].items():
        removed = [i for i in differing if i not in remaining[group]]
        if removed:
            lines.append(f"Flipping {text} removes the difference in {', '.join(removed)}.")
    if not facts["all_corrections_match"]:
        # The explanation below is for those three signs only; anything else is new.
        lines.append("The three sign corrections do not account for the whole difference; "
                     "see derive.crosscheck.torques.mzy_terms_facts.")
        lines.append(f"Also garbled: {f.reading}.")
        return " ".join(lines)
    lines.append("With all three flipped the printed MZY equals the derived one "
                 "symbolically: these three signs are the whole difference.")
    lines.append(
        "The derived signs are right. (1) Euler's equation for the yaw gimbal, z row: "
        "I_Yz dw_z + (I_Yy - I_Yx) w_x w_y, so the right-hand side gets -(I_Yy - I_Yx) w_Yx w_Yy, "
        "the pattern the paper itself prints in MXR, -(I_Rz - I_Ry) w_Rz w_Ry, and MYP, "
        "-(I_Px - I_Pz) w_Px w_Pz. (2) The I_Px bracket is the bias of d/dt w_Px, "
        "w_Px = (p c_psi + q s_psi) c_theta - (r + dpsi) s_theta, whose time derivative "
        "contains -dr sin(theta), as MXR and the I_Rx bracket beside it print it. (3) x of P is "
        "x of R, so the yaw joint carries the pitch and the roll gimbal's x-torques alike, "
        "both with the same sign; the printed text gives them opposite signs. With the base "
        "still and no torque or friction (where only (3) matters; Table 2 gimbal, random "
        "angles and rates) the printed MZY breaks "
        f"conservation of kinetic energy, power residual {two_digits(ev['power_printed_mzy'])}, "
        f"{two_digits(ev['power_mzy_roll_sign_fixed'])} with (3) corrected, "
        f"{two_digits(ev['power_derived'])} with the derived MZY. The independent Lagrange route "
        f"(derive/lagrange.py) agrees with the derived MZY to "
        f"{two_digits(ev['lagrange_mzy_vs_derived'])} and differs from the printed one by "
        f"{two_digits(ev['lagrange_mzy_vs_printed'])} (max relative); so does the "
        "NumPy Newton-Euler model tests/reference_gimbal.py (tests/test_crosscheck.py).")
    lines.append(f"Also garbled: {f.reading}.")
    return " ".join(lines)
