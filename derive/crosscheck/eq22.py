"""Eq. (22), the matrix F that the controller uses for the inverse mass matrix.

F rests on two approximations of Eq. (12): Assumption 3
(A_Ypsi - I_Rx sin^2(theta) ~ A_Ypsi) and Eq. (14) (A_Ypsi ~ I_Yz + I_Pz + I_Rz). The
check shows symbolically that F follows from Eq. (12) by them, and that F is the
exact inverse mass matrix where they are exact (theta = 0, I_Ry = I_Rz); elsewhere
``approximation_figures`` says how far it is from it over the operating range.
"""
from __future__ import annotations

import numpy as np
import sympy as sp

from .. import paper
from ..simplified import assumption_1
from .findings import Context, Entry, Finding, decide, entry, how, two_digits
from .sampling import N_SAMPLES, OPERATING_PITCH_DEG, PAPER_INERTIA, differences, evaluate
from .symbolic import symbolic_difference, torque_placeholders

#: The ids this check decides.
IDS = ("eq22_F",)

#: The entries of F that are not zero, (row, column) in [phi, theta, psi].
F_ENTRIES = {"F_phi_phi": (0, 0), "F_phi_psi": (0, 2), "F_theta_theta": (1, 1),
             "F_psi_psi": (2, 2)}


def check(ctx: Context) -> list[Entry]:
    """F against Eq. (12) under its approximations, and against the exact inverse."""
    s = ctx.s
    theta = s.q[1]
    i_rx = s.inertia[0]
    f_printed = paper.eq22_matrix_f(s)
    # (i) F is Eq. (12)'s coefficient matrix after Assumption 3 and Eq. (14).
    a_sym = sp.Symbol("A_Ypsi", positive=True)
    xyz = sp.Matrix(torque_placeholders())
    coefficients = paper.eq12_simplified_accelerations(s, a_sym, *xyz).jacobian(xyz)
    k_sum = s.inertia[8] + s.inertia[5] + s.inertia[2]
    approximated = (coefficients.xreplace({a_sym - i_rx * sp.sin(theta) ** 2: a_sym})
                    .xreplace({a_sym: k_sum}))
    follows = symbolic_difference(f_printed, approximated, ctx.angles)
    # (ii) Where those approximations are exact, theta = 0 on a gimbal with I_Ry = I_Rz,
    # F is the exact inverse mass matrix.
    at_level = {theta: 0}
    exact_inverse = ctx.d.simplified.inverse_mass_matrix
    sym = symbolic_difference(f_printed.xreplace(assumption_1(s)).xreplace(at_level),
                              exact_inverse.xreplace(at_level), ctx.angles)
    level = ctx.samples.level
    inverse_full = np.linalg.inv(evaluate(ctx.d.dynamics.mass_matrix, level).reshape(-1, 3, 3))
    num = differences(evaluate(f_printed, level), inverse_full.reshape(-1, 9))
    follows_from_eq12 = follows.decided and follows.zero
    f = decide("eq22_F", sym, num, also_required=follows_from_eq12,
               follows_from_eq12=follows_from_eq12, approximation=approximation_figures(ctx))
    summary = None
    if f.verdict == "match":
        summary = ("where its approximations are exact, theta = 0 on a gimbal with I_Ry = I_Rz, "
                   f"F equals the exact inverse mass matrix, {how(f)}, and at {N_SAMPLES} random "
                   "roll, yaw and gimbals (the differences given)")
    return [entry(f, _explanation(f), summary=summary)]


def _explanation(f: Finding) -> str:
    a = f.facts["approximation"]
    return (
        ("F follows from Eq. (12) by Assumption 3 (A_Ypsi - I_Rx sin^2(theta) ~ A_Ypsi) and "
         "Eq. (14) (A_Ypsi ~ I_Yz + I_Pz + I_Rz), symbolically. "
         if f.facts["follows_from_eq12"] else
         "F does NOT follow from Eq. (12) by Assumption 3 and Eq. (14). ")
        + "Elsewhere it is an approximation. Over the "
        "operating range (pitch -10..0 deg, any roll and yaw, Table 2 gimbal) its relative "
        "error against the exact inverse mass matrix is at most "
        f"{two_digits(a['F_vs_exact_inverse']['max'])} (median "
        f"{two_digits(a['F_vs_exact_inverse']['p50'])}, spectral norm), entry by entry at most "
        f"{two_digits(a['F_worst_entry']['max'])}; against the simplified model's inverse the "
        f"same ({two_digits(a['F_vs_simplified_inverse']['max'])}), since Table 2 has "
        "I_Ry = I_Rz. See the Approximations section of crosscheck.md.")


def _entry_errors(f: np.ndarray, exact: np.ndarray) -> dict[str, np.ndarray]:
    """|F_ij / exact_ij - 1| per sample for the entries of ``F_ENTRIES``.

    F_phi_psi and its exact value both vanish with sin(theta); their ratio is still
    well defined (both are sin(theta) times a smooth function) and the random
    samples never hit theta = 0 exactly.
    """
    return {name: np.abs(f[:, i, j] / exact[:, i, j] - 1) for name, (i, j) in F_ENTRIES.items()}


def _stats(x: np.ndarray) -> dict[str, float]:
    return {"max": float(np.max(x)), "p50": float(np.percentile(x, 50)),
            "p95": float(np.percentile(x, 95)), "p99": float(np.percentile(x, 99))}


def _spectral(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """||a - b|| / ||b|| per sample in the spectral norm; a, b of shape (n, 3, 3)."""
    return np.linalg.norm(a - b, 2, axis=(1, 2)) / np.linalg.norm(b, 2, axis=(1, 2))


def approximation_figures(ctx: Context) -> dict:
    """How far Eq. (22)'s F is from the exact inverse mass matrix, over the operating range.

    The paper's gimbal (Table 2), pitch uniform in [-10, 0] deg, roll and yaw over the
    whole circle (``samples.operating``). Errors are relative, in the spectral norm,
    ||F - M^-1|| / ||M^-1||, and per entry for the entries F gives (the others are
    zero on both sides for this gimbal); each as max, median (p50), p95 and p99 over
    the samples. Also the two approximations F rests on, one by one, and for scale
    the same pitched anywhere within ``WIDE_PITCH_DEG`` (``samples.wide``).
    """
    s, d = ctx.s, ctx.d
    values = ctx.samples.operating
    theta = values[s.q[1]]
    f = evaluate(paper.eq22_matrix_f(s), values).reshape(-1, 3, 3)
    inv_full = np.linalg.inv(evaluate(d.dynamics.mass_matrix, values).reshape(-1, 3, 3))
    inv_simple = np.linalg.inv(evaluate(d.simplified.mass_matrix, values).reshape(-1, 3, 3))
    entries = {name: _stats(rel) for name, rel in _entry_errors(f, inv_full).items()}
    a_ypsi = evaluate(d.dynamics.a_terms["A_Ypsi"], values)[:, 0]
    a_ypsi_printed = evaluate(paper.a_terms(s)["A_Ypsi"], values)[:, 0]
    i = dict(zip((str(x) for x in s.inertia), PAPER_INERTIA))
    k_sum = i["I_Yz"] + i["I_Pz"] + i["I_Rz"]
    reduced = a_ypsi - i["I_Rx"] * np.sin(theta) ** 2
    reduced_printed = a_ypsi_printed - i["I_Rx"] * np.sin(theta) ** 2
    wide = ctx.samples.wide
    f_wide = evaluate(paper.eq22_matrix_f(s), wide).reshape(-1, 3, 3)
    inv_wide = np.linalg.inv(evaluate(d.dynamics.mass_matrix, wide).reshape(-1, 3, 3))
    return {
        "F_vs_exact_inverse_wide": _stats(_spectral(f_wide, inv_wide)),
        "F_worst_entry_wide": _stats(np.max(np.column_stack(
            list(_entry_errors(f_wide, inv_wide).values())), axis=1)),
        "F_worst_entry": _stats(np.max(np.column_stack(
            list(_entry_errors(f, inv_full).values())), axis=1)),
        "samples": len(theta),
        "pitch_deg": list(OPERATING_PITCH_DEG),
        "F_vs_exact_inverse": _stats(_spectral(f, inv_full)),
        "F_vs_simplified_inverse": _stats(_spectral(f, inv_simple)),
        "full_vs_simplified_inverse": float(np.max(_spectral(inv_simple, inv_full))),
        "entries_vs_exact": entries,
        "assumption3": _stats(np.abs(i["I_Rx"] * np.sin(theta) ** 2 / a_ypsi)),
        "eq14": _stats(np.abs(k_sum / reduced - 1)),
        "eq14_with_printed_a_ypsi": _stats(np.abs(k_sum / reduced_printed - 1)),
    }
