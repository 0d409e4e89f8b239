"""The A-terms, the entries of the mass matrix (App. A1 Eq. 4-10), against the derivation."""
from __future__ import annotations

import sympy as sp

from .. import paper
from .evidence import LARGE_PITCH_ANGLE_DEG, LARGE_PITCH_GIMBAL
from .findings import Context, Entry, Finding, decide, entry, two_digits
from .sampling import differences, evaluate
from .symbolic import symbolic_difference

#: The ids this check decides.
IDS = ("A_Rphi", "A_Rpsi", "A_Ptheta", "A_Ppsi", "A_Yphi", "A_Ypsi", "A_Ytheta")


def check(ctx: Context) -> list[Entry]:
    """Each printed A-term against ``derive_all().dynamics.a_terms``."""
    printed = paper.a_terms(ctx.s)
    out = []
    for name in IDS:
        derived = ctx.d.dynamics.a_terms[name]
        sym = symbolic_difference(printed[name], derived, ctx.angles)
        num = differences(evaluate(printed[name], ctx.values), evaluate(derived, ctx.values))
        f = decide(name, sym, num)
        out.append(entry(f, f"Derived: derive_all().dynamics.a_terms['{name}'].",
                         _label(name), _a_ypsi_explanation(f, ctx)))
    return out


def _label(name: str) -> str:
    if name == "A_Rpsi":
        return "The paper labels it A_Rth; it is the ddpsi coefficient of App. A1 Eq. (1)."
    return ""


def _a_ypsi_explanation(f: Finding, ctx: Context) -> str:
    """Why the derived A_Ypsi is right; only when the difference is the one explained."""
    i_px, theta = ctx.s.inertia[3], ctx.s.q[1]
    rem = f.symbolic.remainder if f.symbolic else None
    if (f.id != "A_Ypsi" or f.verdict != "mismatch" or rem is None
            or sp.expand(rem - 2 * i_px * sp.sin(theta) ** 2) != 0):
        return ""
    ev = ctx.evidence
    assumption_2 = ("With the derived A_Ypsi, A_Ypsi - I_Rx sin^2(theta) = I_Yz + I_Px "
                    "sin^2(theta) + cos^2(theta)(I_Pz + I_Ry sin^2(phi) + I_Rz cos^2(phi)) > 0 "
                    "for any gimbal, so Assumption 2 (Eq. 9, I_Yz > I_Px), which Eq. (13) needs "
                    "with the printed sign, is not needed."
                    if ev["reduced_is_sum_of_positives"] else "")
    return (
        "The paper prints "
        "-sin^2(theta)(I_Px - I_Rx), i.e. -I_Px sin^2(theta); the derivation has "
        "+(I_Px + I_Rx) sin^2(theta). The derived one is right: A_Ypsi is the "
        "second derivative of the gimbals' kinetic energy T = sum 1/2 w_i.I_i w_i "
        "(derive.dynamics.kinetic_energy) with respect to dpsi, and d2T/ddpsi2 - "
        f"derived = {ev['hessian_minus_derived']} while d2T/ddpsi2 - printed = "
        f"{ev['hessian_minus_printed']} (the pitch gimbal spinning at dpsi about z of Y "
        "has 1/2 I_Px (sin(theta) dpsi)^2 of kinetic energy, which cannot be negative). "
        "The Lagrange route (derive/lagrange.py) agrees with the derived A_Ypsi to "
        f"{two_digits(ev['lagrange_a_ypsi_vs_derived'])} and differs from the printed one by "
        f"{two_digits(ev['lagrange_a_ypsi_vs_printed'])} (max relative). With the printed "
        "A_Ypsi in M the still-base, torque-free motion does not conserve kinetic "
        f"energy (Table 2 gimbal, random angles and rates): power residual "
        f"{two_digits(ev['power_printed_a_ypsi'])} against {two_digits(ev['power_derived'])} "
        "with the derived one (max |dT/dt| over max |dT/dq.dq| + |dT/ddq.ddq|). For Table 2 "
        "over pitch -10..0 deg the printed A_Ypsi is off by up to "
        f"{two_digits(ev['printed_a_ypsi_operating'])} (relative). For a valid gimbal with "
        f"I_Px > I_Yz (inertia {list(LARGE_PITCH_GIMBAL)}, theta = "
        f"{LARGE_PITCH_ANGLE_DEG:g} deg) the printed A_Ypsi is "
        f"{ev['large_pitch_a_ypsi_printed']:.3g} kg m^2 and M's smallest eigenvalue "
        f"{ev['large_pitch_min_eig_printed']:.3g} (indefinite: negative kinetic "
        f"energy), the derived M's {ev['large_pitch_min_eig_derived']:.3g}. "
        + assumption_2)
