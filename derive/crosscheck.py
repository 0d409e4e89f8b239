"""Cross-check of the paper's printed equations (``derive.paper``) against the derivation.

Each contract id is compared two ways:

- symbolically, by a decision procedure rather than a heuristic: the difference
  (or, for fractions, the numerator of the difference over a common denominator)
  is written as a polynomial in sin and cos of the three angles and reduced modulo
  sin^2 + cos^2 = 1 to the normal form with no cos power above one. That normal
  form is zero exactly when the difference is identically zero, and when it is not
  it is the term that differs;
- numerically, at ``N_SAMPLES`` seeded random states, base motions, torques and
  gimbals (angles over the whole circle, inertias 1e-4 to 1e-2 kg m^2).

Verdicts: ``match`` when both agree that the formula equals the derivation,
``mismatch`` when they agree that it does not, ``garbled`` when the printed text
could not be read as one expression and its best reading (see ``derive.paper``)
matches. Should the two ways disagree, the cross-check raises: that is a bug here,
not a finding.

The differences in the report: ``max_abs_diff`` is the largest |paper - derived|
over the samples and entries; ``max_rel_diff`` the largest
|paper - derived| / max(|paper|, |derived|, 1e-3 RMS(derived)), the floor keeping
a sample where the value happens to cross zero from calling round-off a relative
difference.

``write_crosscheck(folder)`` writes crosscheck.json and crosscheck.md; export calls it.
"""
from __future__ import annotations

import json
from collections.abc import Callable
from dataclasses import dataclass, field
from functools import lru_cache
from pathlib import Path

import numpy as np
import sympy as sp

from . import paper
from .dynamics import A_TERM_INDEX, kinetic_energy, solve_accelerations
from .functions import Derivation, FunctionSpec, derive_all
from .lagrange import derive_dynamics_lagrange
from .simplified import assumption_1

#: Every random input of the cross-check comes from this seed.
SEED = 20260303
#: Random states per comparison: enough that a difference confined to a corner of
#: the state space (a sign on a term that needs base motion and a pitch angle) shows.
N_SAMPLES = 2000
#: Largest relative difference still called equal. Both sides are evaluated in
#: double precision in different orders; Eq. (7) divides by det M, which for the
#: random gimbals can be small against its terms, so round-off reaches ~1e-12.
MATCH_RTOL = 1e-9
#: Differences below this relative size are round-off: reported as 0 so that the
#: report does not change with the order NumPy happens to add terms in.
ROUNDOFF_RTOL = 1e-11
#: The symbolic check is skipped (and said so) above this many expanded terms; it
#: keeps `make derive` short whatever the derivation grows into. Deterministic, so
#: the report does not depend on the speed of the machine.
SYMBOLIC_TERM_LIMIT = 20000
#: The paper's operating range, Eq. (11) and (15): pitch between -10 and 0 degrees.
OPERATING_PITCH_DEG = (-10.0, 0.0)
#: The paper's gimbal, Table 2 [kg m^2] (the same values as isp_codegen.params,
#: repeated because derive/ does not import the run-time package).
PAPER_INERTIA = (4e-4, 2.53e-4, 2.53e-4, 4.98e-3, 2.02e-3, 3.46e-3, 6.55e-3, 1.46e-3, 5.46e-3)
#: A valid gimbal (each body's inertias satisfy the triangle inequality) whose pitch
#: gimbal is larger than its yaw gimbal, I_Px > I_Yz: what Assumption 2 excludes.
LARGE_PITCH_GIMBAL = (4e-4, 2.53e-4, 2.53e-4, 8e-3, 5e-3, 5e-3, 1.5e-3, 1.5e-3, 2e-3)
LARGE_PITCH_ANGLE_DEG = -80.0
#: Beyond the operating range, for scale only: pitch within 80 degrees of level.
WIDE_PITCH_DEG = (-80.0, 80.0)

IDS = ("A_Rphi", "A_Rpsi", "A_Ptheta", "A_Ppsi", "A_Yphi", "A_Ypsi", "A_Ytheta",
       "MXR", "MYP", "MZY", "eq3_yaw_accel", "eq7_phi", "eq7_theta", "eq7_psi",
       "eq12a", "eq12b", "eq12c", "eq22_F", "eq23_detF")

PAPER_EQ = {
    "A_Rphi": "App. A1 Eq. (4)", "A_Rpsi": "App. A1 Eq. (5) (printed as A_Rth)",
    "A_Ptheta": "App. A1 Eq. (6)", "A_Ppsi": "App. A1 Eq. (7)", "A_Yphi": "App. A1 Eq. (8)",
    "A_Ypsi": "App. A1 Eq. (9)", "A_Ytheta": "App. A1 Eq. (10)",
    "MXR": "App. A1 Eq. (11), (14)", "MYP": "App. A1 Eq. (12), (15)",
    "MZY": "App. A1 Eq. (13) (printed as ZY), (16)", "eq3_yaw_accel": "Eq. (3)",
    "eq7_phi": "Eq. (7c)", "eq7_theta": "Eq. (7b)", "eq7_psi": "Eq. (7a)",
    "eq12a": "Eq. (12a)", "eq12b": "Eq. (12b)", "eq12c": "Eq. (12c)",
    "eq22_F": "Eq. (22)", "eq23_detF": "Eq. (23)",
}

#: Ids whose printed text cannot be read as one expression (how each was read is
#: in derive/paper.py, in the comments that start with "Reading:").
GARBLED = {
    "MYP": "the braces after I_Ry and the parenthesis after I_Rz do not close where "
           "the physics needs them; read as I_Ry({..} s_phi + {..} c_phi) and "
           "I_Rz((..) c_phi - [..] s_phi)",
    "MZY": "labelled ZY; omega^Y_YYX read as omega^Y_IYx; the roll part of the c_theta "
           "group repeats fragments of lines and is read as s_phi (I_Ry group) + c_phi "
           "(I_Rz group), both as MYP prints them",
    "eq23_detF": "the second line ends in x 1/(23), the equation number slid into a "
                 "fraction, and reads 1/(I_Rx - sin^2/K): a 1/(kg m^2) subtracted from a "
                 "kg m^2",
}


# --- Symbolic: a normal form modulo sin^2 + cos^2 = 1 ------------------------------------

@dataclass(frozen=True)
class SymbolicResult:
    decided: bool            # False when skipped (too large)
    zero: bool               # meaningful only when decided
    remainder: sp.Expr       # the normal form of the difference, in sin/cos again


def trig_normal_form(expr: sp.Expr, angles) -> sp.Expr | None:
    """Normal form of a polynomial in sin/cos of ``angles`` modulo sin^2 + cos^2 = 1.

    Returns None when the expanded polynomial has more than SYMBOLIC_TERM_LIMIT terms.
    Every cos(a)^k, k >= 2, becomes cos(a)^(k mod 2) (1 - sin(a)^2)^(k div 2); with
    cos of degree at most one per angle the representation is unique, so the
    polynomial is identically zero exactly when its normal form is 0.
    """
    sin_of = {a: sp.Dummy(f"s_{a}") for a in angles}
    cos_of = {a: sp.Dummy(f"c_{a}") for a in angles}
    forward = {}
    for a in angles:
        forward[sp.sin(a)] = sin_of[a]
        forward[sp.cos(a)] = cos_of[a]
    poly = sp.expand(sp.expand_trig(expr).xreplace(forward))
    if len(sp.Add.make_args(poly)) > SYMBOLIC_TERM_LIMIT:
        return None
    if poly.has(sp.sin, sp.cos):
        raise ValueError("trig_normal_form: sin/cos of something other than the angles")
    reduce = {}
    for power in poly.atoms(sp.Pow):
        for a, c in cos_of.items():
            if power.base == c and power.exp.is_Integer and power.exp >= 2:
                k = int(power.exp)
                reduce[power] = c ** (k % 2) * (1 - sin_of[a] ** 2) ** (k // 2)
    poly = sp.expand(poly.xreplace(reduce))
    backward = {v: sp.sin(a) for a, v in sin_of.items()}
    backward.update({v: sp.cos(a) for a, v in cos_of.items()})
    return poly.xreplace(backward)


def _column(expr) -> sp.Matrix:
    matrix = expr if isinstance(expr, sp.MatrixBase) else sp.Matrix([expr])
    return sp.Matrix(matrix).reshape(len(matrix), 1)


def symbolic_difference(paper_expr, derived_expr, angles) -> SymbolicResult:
    """Decide paper == derived for (matrices of) expressions polynomial or rational in trig."""
    paper_m, derived_m = _column(paper_expr), _column(derived_expr)
    remainders = []
    for a, b in zip(paper_m, derived_m):
        numerator, _ = sp.fraction(sp.together(b - a))
        form = trig_normal_form(numerator, angles)
        if form is None:
            return SymbolicResult(decided=False, zero=False, remainder=sp.nan)
        remainders.append(form)
    zero = all(r == 0 for r in remainders)
    remainder = remainders[0] if len(remainders) == 1 else sp.Matrix(remainders)
    return SymbolicResult(decided=True, zero=zero, remainder=remainder)


# --- Numeric ----------------------------------------------------------------------------

def random_values(rng: np.random.Generator, d: Derivation, n: int, *,
                  inertia=None, pitch_deg=None, still_base: bool = False,
                  no_torque: bool = False, axisymmetric_roll: bool = False
                  ) -> dict[sp.Symbol, np.ndarray]:
    """Seeded random inputs for every symbol of the derivation, shape (n,) each.

    Angles over the whole circle (pitch in ``pitch_deg`` if given) [rad]; joint rates
    +-3 rad/s and accelerations +-10 rad/s^2; base rates +-2 rad/s and their
    derivatives +-5 rad/s^2; torques +-0.5 N m; friction 0-0.05. Inertias log-uniform
    1e-4 to 1e-2 kg m^2 unless given; ``axisymmetric_roll`` sets I_Rz = I_Ry
    (Assumption 1).
    """
    s = d.chain.syms
    values: dict[sp.Symbol, np.ndarray] = {}

    def put(symbols, array):
        for k, sym in enumerate(symbols):
            values[sym] = np.ascontiguousarray(array[:, k])

    angles = rng.uniform(-np.pi, np.pi, (n, 3))
    if pitch_deg is not None:
        angles[:, 1] = np.deg2rad(rng.uniform(*pitch_deg, n))
    put(s.q, angles)
    put(s.dq, rng.uniform(-3, 3, (n, 3)))
    put(s.ddq, rng.uniform(-10, 10, (n, 3)))
    base_scale = 0.0 if still_base else 1.0
    put(s.w, base_scale * rng.uniform(-2, 2, (n, 3)))
    put(s.dw, base_scale * rng.uniform(-5, 5, (n, 3)))
    drive_scale = 0.0 if no_torque else 1.0
    put(s.tau, drive_scale * rng.uniform(-0.5, 0.5, (n, 3)))
    put(s.viscous, drive_scale * rng.uniform(0, 0.05, (n, 3)))
    put(s.coulomb, drive_scale * rng.uniform(0, 0.05, (n, 3)))
    inertias = (np.tile(np.asarray(inertia, float), (n, 1)) if inertia is not None
                else 10 ** rng.uniform(-4, -2, (n, 9)))
    if axisymmetric_roll:
        inertias[:, 2] = inertias[:, 1]
    put(s.inertia, inertias)
    return values


def evaluate(expr, values: dict[sp.Symbol, np.ndarray]) -> np.ndarray:
    """Evaluate a scalar or matrix expression at every sample: shape (n, entries)."""
    entries = list(expr) if isinstance(expr, sp.MatrixBase) else [expr]
    n = len(next(iter(values.values())))
    columns = []
    for entry in entries:
        symbols = sorted(entry.free_symbols, key=str)
        f = sp.lambdify(symbols, entry, "numpy")
        out = f(*(values[sym] for sym in symbols))
        columns.append(np.broadcast_to(np.asarray(out, float), (n,)))
    return np.column_stack(columns)


def evaluate_spec(spec: FunctionSpec, output: str, values: dict) -> np.ndarray:
    """A generated function's output at every sample, through its intermediates."""
    scope = dict(values)
    for symbol, expr in spec.intermediates:
        scope[symbol] = evaluate(expr, scope)[:, 0]
    return evaluate(dict(spec.outputs)[output], scope)


def differences(paper_values: np.ndarray, derived_values: np.ndarray) -> tuple[float, float]:
    """(max |paper - derived|, max relative difference) as the module docstring defines."""
    diff = np.abs(paper_values - derived_values)
    rms = np.sqrt(np.mean(derived_values ** 2, axis=0))
    scale = np.maximum(np.maximum(np.abs(paper_values), np.abs(derived_values)), 1e-3 * rms)
    with np.errstate(invalid="ignore", divide="ignore"):
        rel = np.where(diff == 0, 0.0, diff / scale)
    return float(np.max(diff)), float(np.max(rel))


def _rounded(x: float) -> float:
    return float(f"{x:.3g}")


# --- One finding per id ------------------------------------------------------------------

@dataclass
class Finding:
    id: str
    equal: bool
    symbolic: SymbolicResult | None
    max_abs_diff: float
    max_rel_diff: float
    facts: dict = field(default_factory=dict)

    @property
    def verdict(self) -> str:
        if not self.equal:
            return "mismatch"
        return "garbled" if self.id in GARBLED else "match"


def _decide(id_: str, symbolic: SymbolicResult | None, abs_rel: tuple[float, float], *,
            also_required: bool = True, **facts) -> Finding:
    """Combine the symbolic and the numeric answer; they must agree.

    ``also_required`` is a further condition for equality that the id needs (a second
    line of the same equation, a second route to it); the differences reported stay
    those of the main comparison.
    """
    max_abs, max_rel = abs_rel
    numeric_equal = max_rel <= MATCH_RTOL
    if symbolic is not None and symbolic.decided and symbolic.zero != numeric_equal:
        raise AssertionError(f"{id_}: symbolic ({symbolic.zero}) and numeric "
                             f"(max rel {max_rel:.3g}) comparisons disagree")
    if max_rel < ROUNDOFF_RTOL:
        max_abs = max_rel = 0.0
    return Finding(id_, numeric_equal and also_required, symbolic, _rounded(max_abs),
                   _rounded(max_rel), facts)


@dataclass(frozen=True)
class Context:
    d: Derivation
    rng: np.random.Generator
    values: dict          # the general random sample
    gen_values: np.ndarray   # derived [MXR, MYP, MZY] at it, shape (n, 3)

    @property
    def s(self):
        return self.d.chain.syms

    @property
    def angles(self):
        return tuple(self.s.q)


def _placeholders():
    return sp.symbols("MXR MYP MZY", real=True)


def _check_a_terms(ctx: Context) -> list[Finding]:
    printed = paper.a_terms(ctx.s)
    out = []
    for name in ("A_Rphi", "A_Rpsi", "A_Ptheta", "A_Ppsi", "A_Yphi", "A_Ypsi", "A_Ytheta"):
        derived = ctx.d.dynamics.a_terms[name]
        sym = symbolic_difference(printed[name], derived, ctx.angles)
        num = differences(evaluate(printed[name], ctx.values), evaluate(derived, ctx.values))
        out.append(_decide(name, sym, num))
    return out


def _check_eq3(ctx: Context) -> Finding:
    printed = paper.eq3_yaw_angular_acceleration(ctx.s)
    derived = ctx.d.kinematics.dw_yaw
    sym = symbolic_difference(printed, derived, ctx.angles)
    num = differences(evaluate(printed, ctx.values), evaluate(derived, ctx.values))
    return _decide("eq3_yaw_accel", sym, num)


def _printed_torques(ctx: Context) -> dict[str, sp.Expr]:
    k = ctx.d.kinematics
    return {"MXR": paper.mxr(ctx.s, k.w_roll),
            "MYP": paper.myp(ctx.s, k.w_pitch, k.w_roll),
            "MZY": paper.mzy(ctx.s, k.w_yaw, k.w_pitch, k.w_roll)}


def _check_torques(ctx: Context) -> list[Finding]:
    printed = _printed_torques(ctx)
    out = []
    derived_joint = ctx.d.dynamics.joint_torques
    friction = symbolic_difference(paper.joint_torques(ctx.s), derived_joint, ctx.angles)
    for k, name in enumerate(("MXR", "MYP", "MZY")):
        derived = ctx.d.dynamics.generalized_torques[k]
        sym = symbolic_difference(printed[name], derived, ctx.angles)
        num = differences(evaluate(printed[name], ctx.values), ctx.gen_values[:, [k]])
        facts = {"friction_equal": friction.decided and friction.remainder[k] == 0}
        if name == "MZY":
            facts.update(_mzy_terms_facts(ctx, sym))
        out.append(_decide(name, sym, num, **facts))
    return out


def _differing_inertias(ctx: Context, remainder: sp.Expr) -> list[str]:
    """The inertias whose coefficient in a (normal-form) difference is not zero."""
    expanded = sp.expand(remainder)
    return [str(i) for i in ctx.s.inertia if expanded.coeff(i) != 0]


#: Corrections of the printed MZY to try, each one sign of one printed group.
def _mzy_corrections(s) -> dict[str, tuple[str, Callable[[sp.Expr], sp.Expr]]]:
    dr = s.dw[2]
    return {
        "yaw_gyro": ("the sign of the yaw gimbal's gyroscopic term "
                     "+(I_Yy - I_Yx) w_Yx w_Yy", lambda e: -e),
        "s_theta_pitch": ("the sign of dr in the I_Px bracket [dr - (p c_psi + q s_psi) dtheta]",
                          lambda e: e.xreplace({dr: -dr})),
        "s_theta_roll": ("the sign of the roll gimbal's group inside s_theta(...), "
                         "-I_Rx{...} - (I_Rz - I_Ry) w_Rz w_Ry", lambda e: -e),
    }


def _mzy_terms_facts(ctx: Context, sym: SymbolicResult) -> dict:
    """Which printed groups of MZY differ: per inertia, and per one-sign correction."""
    k = ctx.d.kinematics
    terms = paper.mzy_terms(ctx.s, k.w_yaw, k.w_pitch, k.w_roll)
    derived = ctx.d.dynamics.generalized_torques[2]
    facts = {"differing_inertias": _differing_inertias(ctx, sym.remainder) if sym.decided else None}
    corrections = _mzy_corrections(ctx.s)
    per_correction = {}
    for group, (_, fix) in corrections.items():
        fixed = dict(terms)
        fixed[group] = fix(terms[group])
        rem = symbolic_difference(sp.Add(*fixed.values()), derived, ctx.angles).remainder
        per_correction[group] = _differing_inertias(ctx, rem)
    all_fixed = {g: corrections[g][1](e) if g in corrections else e for g, e in terms.items()}
    facts["remaining_after_each_correction"] = per_correction
    facts["all_corrections_match"] = symbolic_difference(
        sp.Add(*all_fixed.values()), derived, ctx.angles).zero
    facts["corrections"] = {g: text for g, (text, _) in corrections.items()}
    return facts


def _check_eq7(ctx: Context) -> list[Finding]:
    # Symbolic: Eq. (7) against Cramer's rule for a matrix with the derived zero
    # pattern, everything a placeholder: it then holds whatever the A-terms are.
    x, y, z = _placeholders()
    mass = ctx.d.dynamics.mass_matrix
    cramer, definitions = solve_accelerations(mass, sp.Matrix([x, y, z]))
    entry = {sym: expr for sym, expr in definitions}
    generic = {name: sp.Symbol(name) for name in ctx.d.dynamics.a_terms}
    placeholder_of = {}
    for name, (i, j) in A_TERM_INDEX.items():
        placeholder_of[sp.Symbol(f"_M{i}{j}")] = generic[name]
    for i in range(3):
        for j in range(3):
            m_ij = sp.Symbol(f"_M{i}{j}")
            if m_ij not in placeholder_of:
                placeholder_of[m_ij] = entry[m_ij]      # the structural zeros
    det_expr = entry[sp.Symbol("_det")].xreplace(placeholder_of)
    cramer_generic = cramer.xreplace({sp.Symbol("_det"): det_expr}).xreplace(placeholder_of)
    cramer_generic = cramer_generic.xreplace({sp.Symbol(f"_b{i}"): v for i, v in enumerate((x, y, z))})
    printed_generic = paper.eq7_accelerations(generic, x, y, z)
    # Numeric: with the derived A-terms and torques against dynamics_full.
    printed = paper.eq7_accelerations(ctx.d.dynamics.a_terms, x, y, z)
    scope = dict(ctx.values)
    scope.update({x: ctx.gen_values[:, 0], y: ctx.gen_values[:, 1], z: ctx.gen_values[:, 2]})
    printed_values = evaluate(printed, scope)
    derived_values = evaluate_spec(ctx.d.functions["dynamics_full"], "ddq", ctx.values)
    out = []
    denominator = sp.fraction(printed_generic[2])[1]
    minus_det = symbolic_difference(denominator, -det_expr, ctx.angles)
    for k, id_ in enumerate(("eq7_phi", "eq7_theta", "eq7_psi")):
        sym = symbolic_difference(printed_generic[k], cramer_generic[k], ctx.angles)
        num = differences(printed_values[:, [k]], derived_values[:, [k]])
        out.append(_decide(id_, sym, num, denominator_is_minus_det=minus_det.zero))
    return out


def _check_eq12(ctx: Context) -> list[Finding]:
    s = ctx.s
    x, y, z = _placeholders()
    a1 = assumption_1(s)
    a_ypsi = ctx.d.dynamics.a_terms["A_Ypsi"].xreplace(a1)
    printed = paper.eq12_simplified_accelerations(s, a_ypsi, x, y, z)
    derived = ctx.d.simplified.inverse_mass_matrix * sp.Matrix([x, y, z])
    scope = dict(ctx.values)
    scope.update({x: ctx.gen_values[:, 0], y: ctx.gen_values[:, 1], z: ctx.gen_values[:, 2]})
    printed_values = evaluate(printed, scope)
    simplified_values = evaluate(ctx.d.simplified.ddq, ctx.values)

    # The same on gimbals that satisfy Assumption 1, against the full model.
    axis_values = random_values(ctx.rng, ctx.d, N_SAMPLES, axisymmetric_roll=True)
    axis_gen = evaluate(ctx.d.dynamics.generalized_torques, axis_values)
    axis_scope = dict(axis_values)
    axis_scope.update({x: axis_gen[:, 0], y: axis_gen[:, 1], z: axis_gen[:, 2]})
    printed_axis = evaluate(printed, axis_scope)
    full_axis = evaluate_spec(ctx.d.functions["dynamics_full"], "ddq", axis_values)
    # ... and what Assumption 1 costs on gimbals that do not satisfy it.
    full_general = evaluate_spec(ctx.d.functions["dynamics_full"], "ddq", ctx.values)
    # With the printed A_Ypsi instead: the paper's gimbal over its operating range,
    # and the random gimbals.
    printed_a_ypsi = paper.a_terms(s)["A_Ypsi"]
    with_printed = paper.eq12_simplified_accelerations(s, printed_a_ypsi, x, y, z)
    op_values = random_values(ctx.rng, ctx.d, N_SAMPLES, inertia=PAPER_INERTIA,
                              pitch_deg=OPERATING_PITCH_DEG)
    op_gen = evaluate(ctx.d.dynamics.generalized_torques, op_values)
    op_scope = dict(op_values)
    op_scope.update({x: op_gen[:, 0], y: op_gen[:, 1], z: op_gen[:, 2]})
    op_simplified = evaluate(ctx.d.simplified.ddq, op_values)
    op_with_printed = evaluate(with_printed, op_scope)
    general_with_printed = evaluate(with_printed, scope)

    out = []
    for k, id_ in ((1, "eq12a"), (0, "eq12b"), (2, "eq12c")):
        sym = symbolic_difference(printed[k], derived[k], ctx.angles)
        num = differences(printed_values[:, [k]], simplified_values[:, [k]])
        facts = {
            "vs_full_axisymmetric": differences(printed_axis[:, [k]], full_axis[:, [k]])[1],
            "vs_full_general": differences(printed_values[:, [k]], full_general[:, [k]])[1],
            "printed_a_ypsi_operating": differences(op_with_printed[:, [k]],
                                                    op_simplified[:, [k]])[1],
            "printed_a_ypsi_general": differences(general_with_printed[:, [k]],
                                                  simplified_values[:, [k]])[1],
        }
        out.append(_decide(id_, sym, num, **facts))
    return out


def _check_eq22(ctx: Context) -> tuple[Finding, dict]:
    s = ctx.s
    theta = s.q[1]
    i_rx, i_ry = s.inertia[0], s.inertia[1]
    a1 = assumption_1(s)
    f_printed = paper.eq22_matrix_f(s)
    # (i) F is Eq. (12)'s coefficient matrix after Assumption 3 (A_Ypsi - I_Rx sin^2 ~ A_Ypsi)
    # and Eq. (14) (A_Ypsi ~ I_Yz + I_Pz + I_Rz).
    x, y, z = _placeholders()
    a_sym = sp.Symbol("A_Ypsi", positive=True)
    eq12 = paper.eq12_simplified_accelerations(s, a_sym, x, y, z)
    coefficients = eq12.jacobian(sp.Matrix([x, y, z]))
    k_sum = s.inertia[8] + s.inertia[5] + s.inertia[2]
    approximated = coefficients.xreplace({a_sym - i_rx * sp.sin(theta) ** 2: a_sym}).xreplace({a_sym: k_sum})
    follows = symbolic_difference(f_printed, approximated, ctx.angles)
    # (ii) Where those approximations are exact, theta = 0 on a gimbal with I_Ry = I_Rz,
    # F is the exact inverse mass matrix.
    at_level = {theta: 0}
    exact_inverse = ctx.d.simplified.inverse_mass_matrix
    sym = symbolic_difference(f_printed.xreplace(a1).xreplace(at_level),
                              exact_inverse.xreplace(at_level), ctx.angles)
    level_values = random_values(ctx.rng, ctx.d, N_SAMPLES, axisymmetric_roll=True)
    level_values[theta] = np.zeros(N_SAMPLES)
    inverse_full = np.linalg.inv(evaluate(ctx.d.dynamics.mass_matrix, level_values).reshape(-1, 3, 3))
    num = differences(evaluate(f_printed, level_values), inverse_full.reshape(-1, 9))
    approximation = approximation_figures(ctx)
    follows_from_eq12 = follows.decided and follows.zero
    finding = _decide("eq22_F", sym, num, also_required=follows_from_eq12,
                      follows_from_eq12=follows_from_eq12, approximation=approximation)
    return finding, approximation


#: The entries of F that are not zero, (row, column) in [phi, theta, psi].
F_ENTRIES = {"F_phi_phi": (0, 0), "F_phi_psi": (0, 2), "F_theta_theta": (1, 1),
             "F_psi_psi": (2, 2)}


def _entry_errors(f: np.ndarray, exact: np.ndarray) -> dict[str, np.ndarray]:
    """|F_ij / exact_ij - 1| per sample for the entries of ``F_ENTRIES``.

    F_phi_psi and its exact value both vanish with sin(theta); their ratio is still
    well defined (both are sin(theta) times a smooth function) and the random
    samples never hit theta = 0 exactly.
    """
    return {name: np.abs(f[:, i, j] / exact[:, i, j] - 1) for name, (i, j) in F_ENTRIES.items()}


def approximation_figures(ctx: Context) -> dict:
    """How far Eq. (22)'s F is from the exact inverse mass matrix, over the operating range.

    The paper's gimbal (Table 2), pitch uniform in [-10, 0] deg, roll and yaw over the
    whole circle. Errors are relative, in the spectral norm, ||F - M^-1|| / ||M^-1||,
    and per entry for the entries F gives (the others are zero on both sides for this
    gimbal). Also the two approximations F rests on, one by one.
    """
    s, d = ctx.s, ctx.d
    values = random_values(ctx.rng, d, N_SAMPLES, inertia=PAPER_INERTIA,
                           pitch_deg=OPERATING_PITCH_DEG)
    theta = values[s.q[1]]
    f = evaluate(paper.eq22_matrix_f(s), values).reshape(-1, 3, 3)
    inv_full = np.linalg.inv(evaluate(d.dynamics.mass_matrix, values).reshape(-1, 3, 3))
    inv_simple = np.linalg.inv(evaluate(d.simplified.mass_matrix, values).reshape(-1, 3, 3))

    def spectral(a, b):
        return np.linalg.norm(a - b, 2, axis=(1, 2)) / np.linalg.norm(b, 2, axis=(1, 2))

    def stats(x):
        return {"max": float(np.max(x)), "p50": float(np.percentile(x, 50)),
                "p95": float(np.percentile(x, 95)), "p99": float(np.percentile(x, 99))}

    entries = {name: stats(rel) for name, rel in _entry_errors(f, inv_full).items()}
    a_ypsi = evaluate(d.dynamics.a_terms["A_Ypsi"], values)[:, 0]
    a_ypsi_printed = evaluate(paper.a_terms(s)["A_Ypsi"], values)[:, 0]
    i = dict(zip((str(x) for x in s.inertia), PAPER_INERTIA))
    k_sum = i["I_Yz"] + i["I_Pz"] + i["I_Rz"]
    reduced = a_ypsi - i["I_Rx"] * np.sin(theta) ** 2
    reduced_printed = a_ypsi_printed - i["I_Rx"] * np.sin(theta) ** 2
    det_f = evaluate(paper.eq23_det_f(s), values)[:, 0]
    # For scale: the same gimbal with the pitch anywhere away from gimbal lock.
    wide = random_values(ctx.rng, d, N_SAMPLES, inertia=PAPER_INERTIA, pitch_deg=WIDE_PITCH_DEG)
    f_wide = evaluate(paper.eq22_matrix_f(s), wide).reshape(-1, 3, 3)
    inv_wide = np.linalg.inv(evaluate(d.dynamics.mass_matrix, wide).reshape(-1, 3, 3))
    return {
        "F_vs_exact_inverse_wide": stats(spectral(f_wide, inv_wide)),
        "F_worst_entry_wide": stats(np.max(np.column_stack(
            list(_entry_errors(f_wide, inv_wide).values())), axis=1)),
        "F_worst_entry": stats(np.max(np.column_stack(
            list(_entry_errors(f, inv_full).values())), axis=1)),
        "samples": N_SAMPLES,
        "pitch_deg": list(OPERATING_PITCH_DEG),
        "F_vs_exact_inverse": stats(spectral(f, inv_full)),
        "F_vs_simplified_inverse": stats(spectral(f, inv_simple)),
        "full_vs_simplified_inverse": float(np.max(spectral(inv_simple, inv_full))),
        "entries_vs_exact": entries,
        "assumption3": stats(np.abs(i["I_Rx"] * np.sin(theta) ** 2 / a_ypsi)),
        "eq14": stats(np.abs(k_sum / reduced - 1)),
        "eq14_with_printed_a_ypsi": stats(np.abs(k_sum / reduced_printed - 1)),
        "det_f_min": float(np.min(det_f)),
    }


def _check_eq23(ctx: Context) -> Finding:
    s = ctx.s
    det_of_f = paper.eq22_matrix_f(s).det()
    line1 = paper.eq23_det_f(s)
    literal = paper.eq23_det_f_factored_as_printed(s)
    plausible = paper.eq23_det_f_factored_plausible(s)
    det_values = evaluate(det_of_f, ctx.values)
    sym1 = symbolic_difference(line1, det_of_f, ctx.angles)
    num1 = differences(evaluate(line1, ctx.values), det_values)
    sym_plausible = symbolic_difference(plausible, det_of_f, ctx.angles)
    num_plausible = differences(evaluate(plausible, ctx.values), det_values)
    sym_literal = symbolic_difference(literal, det_of_f, ctx.angles)
    literal_rel = differences(evaluate(literal, ctx.values), det_values)[1]
    # The verdict is on the best reading: line one, and line two as the factorization.
    plausible_equal = _decide("eq23_detF", sym_plausible, num_plausible).equal
    return _decide("eq23_detF", sym1, num1, also_required=plausible_equal,
                   literal_equal=sym_literal.decided and sym_literal.zero,
                   literal_rel=_rounded(literal_rel))


# --- Evidence: which side is right ------------------------------------------------------

def _evidence(ctx: Context) -> dict:
    """Re-runnable checks that decide between the printed and the derived formulas."""
    s, d = ctx.s, ctx.d
    lag = _lagrange()
    printed_a = paper.a_terms(s)
    printed_m = _printed_torques(ctx)
    ev = {}
    # A_Ypsi: the kinetic energy's Hessian, and the Lagrange route.
    energy = kinetic_energy(d.chain, d.kinematics)
    hessian_psi = sp.diff(energy, s.dq[2], 2)
    ev["hessian_minus_derived"] = symbolic_difference(hessian_psi, d.dynamics.a_terms["A_Ypsi"],
                                                      ctx.angles).remainder
    ev["hessian_minus_printed"] = symbolic_difference(printed_a["A_Ypsi"], hessian_psi,
                                                      ctx.angles).remainder
    lag_a = evaluate(lag.mass_matrix[2, 2], ctx.values)
    ev["lagrange_a_ypsi_vs_derived"] = differences(evaluate(d.dynamics.a_terms["A_Ypsi"], ctx.values), lag_a)[1]
    ev["lagrange_a_ypsi_vs_printed"] = differences(evaluate(printed_a["A_Ypsi"], ctx.values), lag_a)[1]
    # Assumption 2 is not needed with the derived A_Ypsi.
    phi, theta = s.q[0], s.q[1]
    i_rx, i_ry, i_rz, i_px, _, i_pz, _, _, i_yz = s.inertia
    sum_of_positives = (i_yz + i_px * sp.sin(theta) ** 2
                        + sp.cos(theta) ** 2 * (i_pz + i_ry * sp.sin(phi) ** 2 + i_rz * sp.cos(phi) ** 2))
    ev["reduced_is_sum_of_positives"] = symbolic_difference(
        d.dynamics.a_terms["A_Ypsi"] - i_rx * sp.sin(theta) ** 2, sum_of_positives, ctx.angles).zero
    # A gimbal with I_Px > I_Yz: eigenvalues of M with the printed and the derived A_Ypsi.
    big = {sym: np.array([v]) for sym, v in zip(s.inertia, LARGE_PITCH_GIMBAL)}
    big.update({s.q[0]: np.array([0.3]), s.q[1]: np.array([np.deg2rad(LARGE_PITCH_ANGLE_DEG)]),
                s.q[2]: np.array([0.0])})
    m_derived = evaluate(d.dynamics.mass_matrix, big).reshape(3, 3)
    m_printed = m_derived.copy()
    m_printed[2, 2] = evaluate(printed_a["A_Ypsi"], big)[0, 0]
    ev["large_pitch_min_eig_derived"] = float(np.min(np.linalg.eigvalsh(m_derived)))
    ev["large_pitch_min_eig_printed"] = float(np.min(np.linalg.eigvalsh(m_printed)))
    ev["large_pitch_a_ypsi_printed"] = float(m_printed[2, 2])
    # Power balance, still base, no torque or friction: d/dt T = 0 along the motion.
    # Table 2's gimbal: with random gimbals the printed A_Ypsi can make M singular,
    # and the residual would then measure that rather than the energy balance.
    still = random_values(ctx.rng, d, N_SAMPLES, inertia=PAPER_INERTIA, still_base=True,
                          no_torque=True)
    ev["power_derived"] = _power_residual(ctx, still, d.dynamics.mass_matrix,
                                          d.dynamics.generalized_torques)
    m_with_printed_a = d.dynamics.mass_matrix.copy()
    m_with_printed_a[2, 2] = printed_a["A_Ypsi"]
    ev["power_printed_a_ypsi"] = _power_residual(ctx, still, m_with_printed_a,
                                                 d.dynamics.generalized_torques)
    gen_printed_mzy = d.dynamics.generalized_torques.copy()
    gen_printed_mzy[2] = printed_m["MZY"]
    ev["power_printed_mzy"] = _power_residual(ctx, still, d.dynamics.mass_matrix, gen_printed_mzy)
    k = d.kinematics
    terms = paper.mzy_terms(s, k.w_yaw, k.w_pitch, k.w_roll)
    terms["s_theta_roll"] = -terms["s_theta_roll"]
    gen_roll_fixed = d.dynamics.generalized_torques.copy()
    gen_roll_fixed[2] = sp.Add(*terms.values())
    ev["power_mzy_roll_sign_fixed"] = _power_residual(ctx, still, d.dynamics.mass_matrix,
                                                      gen_roll_fixed)
    # The printed A_Ypsi on Table 2's gimbal over the operating range.
    op = random_values(ctx.rng, d, N_SAMPLES, inertia=PAPER_INERTIA, pitch_deg=OPERATING_PITCH_DEG)
    ev["printed_a_ypsi_operating"] = differences(evaluate(printed_a["A_Ypsi"], op),
                                                 evaluate(d.dynamics.a_terms["A_Ypsi"], op))[1]
    # MZY against the Lagrange route, everywhere.
    lag_mzy = evaluate(lag.generalized_torques[2], ctx.values)
    ev["lagrange_mzy_vs_derived"] = differences(ctx.gen_values[:, [2]], lag_mzy)[1]
    ev["lagrange_mzy_vs_printed"] = differences(evaluate(printed_m["MZY"], ctx.values), lag_mzy)[1]
    return ev


@lru_cache(maxsize=1)
def _lagrange():
    """The Lagrange route of ``derive_all()``'s chain (about a second; once per process)."""
    d = derive_all()
    return derive_dynamics_lagrange(d.chain, d.kinematics)


def _power_residual(ctx: Context, values: dict, mass: sp.Matrix, gen: sp.Matrix) -> float:
    """max |dT/dt| / max(|dT/dq . dq| + |dT/d dq . ddq|) with ddq = mass^-1 gen.

    With the base still and no torque or friction the kinetic energy T of the
    gimbals is conserved; the ratio says how far a model is from that, against the
    size of the two terms that have to cancel.
    """
    s, d = ctx.s, ctx.d
    energy = kinetic_energy(d.chain, d.kinematics)
    m = evaluate(mass, values).reshape(-1, 3, 3)
    b = evaluate(gen, values)
    ddq = np.linalg.solve(m, b[:, :, None])[:, :, 0]
    dq = np.column_stack([values[x] for x in s.dq])
    by_angle = evaluate(sp.Matrix([sp.diff(energy, a) for a in s.q]), values)
    by_rate = evaluate(sp.Matrix([sp.diff(energy, r) for r in s.dq]), values)
    first, second = np.sum(by_angle * dq, axis=1), np.sum(by_rate * ddq, axis=1)
    return float(np.max(np.abs(first + second)) / np.max(np.abs(first) + np.abs(second)))


# --- Notes --------------------------------------------------------------------------------

def _g(x: float) -> str:
    """Two significant digits; round-off as a bound, so that notes do not flicker with it."""
    return f"<{ROUNDOFF_RTOL:g} (round-off)" if abs(x) < ROUNDOFF_RTOL else f"{x:.2g}"


def _note(f: Finding, ev: dict, ctx: Context) -> str:
    """The note for one finding: chosen by its computed verdict, filled with computed numbers."""
    s = ctx.s
    i_px, theta = s.inertia[3], s.q[1]
    how = ("symbolically (normal form modulo sin^2+cos^2=1 is 0)" if f.symbolic and f.symbolic.decided
           and f.symbolic.zero else "numerically")
    head = {"match": f"Equal to the derivation, {how}, and at {N_SAMPLES} random states.",
            "garbled": f"The best reading equals the derivation, {how}, and at {N_SAMPLES} "
                       f"random states. Read as: {GARBLED.get(f.id, '')}.",
            "mismatch": f"Differs from the derivation: {_mismatch_summary(f, ctx)}."}[f.verdict]
    if f.id == "eq22_F" and f.verdict == "match":
        head = ("Where its approximations are exact, theta = 0 on a gimbal with I_Ry = I_Rz, F "
                f"equals the exact inverse mass matrix, {how}, and at {N_SAMPLES} random roll, "
                "yaw and gimbals (the differences given).")
    parts = [head]
    if f.id == "eq3_yaw_accel":
        parts.append("Derived: derive_all().kinematics.dw_yaw. The left-hand side is printed "
                     "dot(phi)^Y_IY; read as dot(omega)^Y_IY.")
    if f.id in ("A_Rphi", "A_Rpsi", "A_Ptheta", "A_Ppsi", "A_Yphi", "A_Ytheta", "A_Ypsi"):
        parts.append(f"Derived: derive_all().dynamics.a_terms['{f.id}'].")
    if f.id == "A_Rpsi":
        parts.append("The paper labels it A_Rth; it is the ddpsi coefficient of App. A1 Eq. (1).")
    if f.id == "A_Ypsi":
        expected = 2 * i_px * sp.sin(theta) ** 2
        rem = f.symbolic.remainder if f.symbolic else None
        if f.verdict == "mismatch" and rem is not None and sp.expand(rem - expected) == 0:
            parts.append(
                "The paper prints "
                "-sin^2(theta)(I_Px - I_Rx), i.e. -I_Px sin^2(theta); the derivation has "
                "+(I_Px + I_Rx) sin^2(theta). The derived one is right: A_Ypsi is the "
                "second derivative of the gimbals' kinetic energy T = sum 1/2 w_i.I_i w_i "
                "(derive.dynamics.kinetic_energy) with respect to dpsi, and d2T/ddpsi2 - "
                f"derived = {ev['hessian_minus_derived']} while d2T/ddpsi2 - printed = "
                f"{ev['hessian_minus_printed']} (the pitch gimbal spinning at dpsi about z of Y "
                "has 1/2 I_Px (sin(theta) dpsi)^2 of kinetic energy, which cannot be negative). "
                "The Lagrange route (derive/lagrange.py) agrees with the derived A_Ypsi to "
                f"{_g(ev['lagrange_a_ypsi_vs_derived'])} and differs from the printed one by "
                f"{_g(ev['lagrange_a_ypsi_vs_printed'])} (max relative). With the printed "
                "A_Ypsi in M the still-base, torque-free motion does not conserve kinetic "
                f"energy (Table 2 gimbal, random angles and rates): power residual "
                f"{_g(ev['power_printed_a_ypsi'])} against {_g(ev['power_derived'])} with the "
                "derived one (max |dT/dt| over max |dT/dq.dq| + |dT/ddq.ddq|). For Table 2 "
                "over pitch -10..0 deg the printed A_Ypsi is off by up to "
                f"{_g(ev['printed_a_ypsi_operating'])} (relative). For a valid gimbal with "
                f"I_Px > I_Yz (inertia {list(LARGE_PITCH_GIMBAL)}, theta = "
                f"{LARGE_PITCH_ANGLE_DEG:g} deg) the printed A_Ypsi is "
                f"{ev['large_pitch_a_ypsi_printed']:.3g} kg m^2 and M's smallest eigenvalue "
                f"{ev['large_pitch_min_eig_printed']:.3g} (indefinite: negative kinetic "
                f"energy), the derived M's {ev['large_pitch_min_eig_derived']:.3g}. "
                + ("With the derived A_Ypsi, A_Ypsi - I_Rx sin^2(theta) = I_Yz + I_Px "
                   "sin^2(theta) + cos^2(theta)(I_Pz + I_Ry sin^2(phi) + I_Rz cos^2(phi)) > 0 "
                   "for any gimbal, so Assumption 2 (Eq. 9, I_Yz > I_Px), which Eq. (13) needs "
                   "with the printed sign, is not needed."
                   if ev["reduced_is_sum_of_positives"] else ""))
    if f.id in ("MXR", "MYP", "MZY"):
        k = ("MXR", "MYP", "MZY").index(f.id)
        parts.append(f"Derived: derive_all().dynamics.generalized_torques[{k}]; the omega "
                     "components the paper leaves unexpanded are taken from derive.kinematics.")
        parts.append("The joint torque (App. A1 Eq. 14-16, motor minus viscous and Coulomb "
                     "friction) equals the derived one." if f.facts.get("friction_equal")
                     else "The joint torque (App. A1 Eq. 14-16) differs from the derived one.")
    if f.id == "MZY" and f.verdict == "mismatch":
        parts.append(_mzy_note(f, ev))
    if f.id.startswith("eq7"):
        parts.append("Eq. (7) is Cramer's rule: compared with derive.dynamics.solve_accelerations "
                     "for any A-terms in the derived zero pattern (symbolic, A-terms and torques "
                     "as placeholders) and, numerically, with the derived A-terms and torques "
                     "against dynamics_full. "
                     + ("The paper's common denominator is -det M. "
                        if f.facts.get("denominator_is_minus_det") else "")
                     + "With the printed A-terms it inherits A_Ypsi's error.")
    if f.id.startswith("eq12"):
        facts = f.facts
        text = ("Compared with derive_all().simplified (the mass matrix under Assumption 1, "
                "I_Rz -> I_Ry, exact MXR, MYP, MZY) with the derived A_Ypsi under the same "
                f"assumption, on random gimbals (I_Ry != I_Rz). On gimbals with I_Ry = I_Rz it "
                f"equals the full model too (max relative {_g(facts['vs_full_axisymmetric'])}); "
                f"on the general random gimbals it differs from the full model by up to "
                f"{_g(facts['vs_full_general'])} (their I_Ry and I_Rz differ by up to a factor 100): "
                "what Assumption 1 costs there."
                + (" The paper's Table 2 gimbal has I_Ry = I_Rz, so for it Eq. (12) is exact."
                   if PAPER_INERTIA[1] == PAPER_INERTIA[2] else ""))
        if f.id != "eq12a":
            text += (" With the printed A_Ypsi (App. A1 Eq. 9) in place of the derived one, "
                     f"Eq. ({f.id[2:]}) differs from the simplified model by up to "
                     f"{_g(facts['printed_a_ypsi_operating'])} (relative) for the paper's gimbal "
                     f"over pitch -10..0 deg, and up to {_g(facts['printed_a_ypsi_general'])} on "
                     "the random gimbals and angles (where I_Px > I_Yz the printed "
                     "A_Ypsi - I_Rx sin^2(theta) can vanish).")
        else:
            text += " Eq. (12a) does not involve A_Ypsi."
        parts.append(text)
    if f.id == "eq22_F":
        a = f.facts["approximation"]
        parts.append(
            ("F follows from Eq. (12) by Assumption 3 (A_Ypsi - I_Rx sin^2(theta) ~ A_Ypsi) and "
             "Eq. (14) (A_Ypsi ~ I_Yz + I_Pz + I_Rz), symbolically. "
             if f.facts["follows_from_eq12"] else
             "F does NOT follow from Eq. (12) by Assumption 3 and Eq. (14). ")
            + "Elsewhere it is an approximation. Over the "
            f"operating range (pitch -10..0 deg, any roll and yaw, Table 2 gimbal) its relative "
            f"error against the exact inverse mass matrix is at most "
            f"{_g(a['F_vs_exact_inverse']['max'])} (median {_g(a['F_vs_exact_inverse']['p50'])}, "
            f"spectral norm), entry by entry at most {_g(a['F_worst_entry']['max'])}; against the simplified model's inverse the same "
            f"({_g(a['F_vs_simplified_inverse']['max'])}), since Table 2 has I_Ry = I_Rz. "
            "See the Approximations section of crosscheck.md.")
    if f.id == "eq23_detF":
        parts.append(
            "Line one is det F of Eq. (22) (derived by SymPy's det). "
            + ("Line two as printed, 1/((I_Py+I_Ry)K) x 1/(I_Rx - sin^2/K), is not: max relative "
               f"difference {_g(f.facts['literal_rel'])}; read as 1/((I_Py+I_Ry)K) x (1/I_Rx - "
               "sin^2/K) it is." if not f.facts["literal_equal"] else
               "Line two as printed equals it too.")
            + (f" det F stays positive over the operating range for Table 2 (smallest "
               f"{f.facts['det_f_min']:.3g} 1/(kg m^2)^3), as the paper says."
               if f.facts["det_f_min"] > 0 else
               f" det F is not positive over the operating range for Table 2 (smallest "
               f"{f.facts['det_f_min']:.3g}), against the paper's claim."))
    return " ".join(parts)


def _mismatch_summary(f: Finding, ctx: Context) -> str:
    """One line that says what differs, from the computed facts (no ". " inside)."""
    if f.id == "MZY" and f.facts.get("all_corrections_match"):
        return ("exactly three printed signs, " + "; ".join(f.facts["corrections"].values())
                + " (derived signs right)")
    rem = f.symbolic.remainder if f.symbolic and f.symbolic.decided else None
    if rem is not None and len(str(rem)) <= 120:
        return f"derived - printed = {rem}"
    return "see below"


def _mzy_note(f: Finding, ev: dict) -> str:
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
                     "see derive.crosscheck._mzy_terms_facts.")
        lines.append(f"Also garbled: {GARBLED['MZY']}.")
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
        f"conservation of kinetic energy, power residual {_g(ev['power_printed_mzy'])}, "
        f"{_g(ev['power_mzy_roll_sign_fixed'])} with (3) corrected, {_g(ev['power_derived'])} "
        "with the derived MZY. The independent Lagrange route (derive/lagrange.py) agrees "
        f"with the derived MZY to {_g(ev['lagrange_mzy_vs_derived'])} and differs from the "
        f"printed one by {_g(ev['lagrange_mzy_vs_printed'])} (max relative); so does the "
        "NumPy Newton-Euler model tests/reference_gimbal.py (tests/test_crosscheck.py).")
    lines.append(f"Also garbled: {GARBLED['MZY']}.")
    return " ".join(lines)


# --- Run and write -------------------------------------------------------------------------

@dataclass(frozen=True)
class CrossCheck:
    records: list          # the JSON records, in IDS order
    findings: dict         # id -> Finding
    approximation: dict
    evidence: dict


@lru_cache(maxsize=1)
def run_crosscheck() -> CrossCheck:
    """Compare every contract id; deterministic (seeded), cached per process."""
    d = derive_all()
    rng = np.random.default_rng(SEED)
    values = random_values(rng, d, N_SAMPLES)
    ctx = Context(d, rng, values, evaluate(d.dynamics.generalized_torques, values))
    findings = {}
    for f in (_check_a_terms(ctx) + [_check_eq3(ctx)] + _check_torques(ctx)
              + _check_eq7(ctx) + _check_eq12(ctx)):
        findings[f.id] = f
    eq22, approximation = _check_eq22(ctx)
    findings["eq22_F"] = eq22
    eq23 = _check_eq23(ctx)
    eq23.facts["det_f_min"] = approximation["det_f_min"]
    findings["eq23_detF"] = eq23
    evidence = _evidence(ctx)
    assert set(findings) == set(IDS), sorted(set(IDS) ^ set(findings))
    records = [{"id": i, "paper_eq": PAPER_EQ[i], "verdict": findings[i].verdict,
                "max_abs_diff": findings[i].max_abs_diff,
                "max_rel_diff": findings[i].max_rel_diff,
                "note": _note(findings[i], evidence, ctx)} for i in IDS]
    return CrossCheck(records, findings, approximation, evidence)


def _markdown(check: CrossCheck) -> str:
    from .export import banner_lines

    out = ["<!-- " + " | ".join(banner_lines()) + " -->", "",
           "# The paper's equations, cross-checked against the derivation", "",
           "Each printed formula (transcribed in `derive/paper.py`) is compared with the "
           "SymPy derivation: symbolically, by reducing the difference to its normal form "
           "modulo sin^2 + cos^2 = 1 (zero exactly when the two are identical), and "
           f"numerically at {N_SAMPLES} seeded random states, base motions, torques and "
           f"gimbals (seed {SEED}). Verdicts: **match**, **mismatch**, or **garbled** (the "
           "scanned text cannot be read as one expression; its best reading is compared). "
           "max rel = max |paper - derived| / max(|paper|, |derived|, 1e-3 RMS(derived)); "
           f"differences below {ROUNDOFF_RTOL:g} relative are round-off and shown as 0. "
           "The same records are in `crosscheck.json`.", "",
           "| id | paper | verdict | max abs diff | max rel diff |", "|---|---|---|---|---|"]
    for r in check.records:
        out.append(f"| {r['id']} | {r['paper_eq']} | {r['verdict']} | "
                   f"{r['max_abs_diff']:.3g} | {r['max_rel_diff']:.3g} |")
    out += ["", "## Notes", ""]
    for r in check.records:
        out += [f"### {r['id']} ({r['paper_eq']}): {r['verdict']}", "", r["note"], ""]
    a = check.approximation
    out += ["## Approximations: Eq. (22)'s F over the operating range", "",
            f"Table 2 gimbal, pitch uniform in [{a['pitch_deg'][0]:g}, {a['pitch_deg'][1]:g}] deg, "
            f"roll and yaw over the whole circle, {a['samples']} samples. Relative errors: "
            "||F - M^-1|| / ||M^-1|| in the spectral norm (which the large 1/I_Rx entry "
            "dominates), and |F_ij / (M^-1)_ij - 1| entry by entry.", "",
            "| quantity | max | median | 95 % | 99 % |", "|---|---|---|---|---|"]

    def number(x):
        return f"<{ROUNDOFF_RTOL:g}" if abs(x) < ROUNDOFF_RTOL else f"{x:.3g}"

    def row(label, st):
        return "| " + " | ".join([label] + [number(st[k]) for k in ("max", "p50", "p95", "p99")]) + " |"

    out.append(row("F vs exact M^-1 (spectral norm)", a["F_vs_exact_inverse"]))
    out.append(row("F vs simplified M_s^-1 (spectral norm)", a["F_vs_simplified_inverse"]))
    for name, st in a["entries_vs_exact"].items():
        out.append(row(f"{name} vs exact", st))
    out.append(row("Assumption 3: I_Rx sin^2(theta) / A_Ypsi", a["assumption3"]))
    out.append(row("Eq. (14): (I_Yz+I_Pz+I_Rz) / (A_Ypsi - I_Rx sin^2) - 1", a["eq14"]))
    out.append(row("Eq. (14) with the printed A_Ypsi", a["eq14_with_printed_a_ypsi"]))
    out.append(row("F, worst of its entries vs exact", a["F_worst_entry"]))
    wide = f"pitch {WIDE_PITCH_DEG[0]:g}..{WIDE_PITCH_DEG[1]:g} deg"
    out.append(row(f"for scale, {wide}: F vs exact M^-1 (spectral norm)",
                   a["F_vs_exact_inverse_wide"]))
    out.append(row(f"for scale, {wide}: F, worst of its entries", a["F_worst_entry_wide"]))
    out += ["", f"Exact and simplified inverses differ by at most "
            f"{number(a['full_vs_simplified_inverse'])} here (Table 2 has I_Ry = I_Rz). "
            f"det F (Eq. 23) is at least {a['det_f_min']:.4g} over the range.", ""]
    return "\n".join(out)


def write_crosscheck(folder: Path) -> None:
    """Write crosscheck.json (the contract's list of records) and crosscheck.md."""
    check = run_crosscheck()
    (folder / "crosscheck.json").write_text(json.dumps(check.records, indent=1) + "\n")
    (folder / "crosscheck.md").write_text(_markdown(check))
