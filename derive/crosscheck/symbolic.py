"""Step 1, symbolic: decide whether a printed formula equals the derived one.

A decision procedure rather than a heuristic: the difference (or, for fractions,
the numerator of the difference over a common denominator) is written as a
polynomial in sin and cos of the three angles and reduced modulo
sin^2 + cos^2 = 1 to the normal form with no cos power above one. That normal form
is zero exactly when the difference is identically zero, and when it is not it is
the term that differs.
"""
from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import sympy as sp

#: The symbolic check is skipped (and said so) above this many expanded terms; it
#: keeps `make derive` short whatever the derivation grows into. Deterministic, so
#: the report does not depend on the speed of the machine.
SYMBOLIC_TERM_LIMIT = 20000


@dataclass(frozen=True)
class SymbolicResult:
    """The symbolic answer for one comparison.

    Attributes
    ----------
    decided : bool
        False when the comparison was skipped (above ``SYMBOLIC_TERM_LIMIT`` terms).
    zero : bool
        Whether derived - printed is identically zero; meaningful only when decided.
    remainder : sympy.Expr or sympy.Matrix
        The normal form of derived - printed, in sin/cos again (a column matrix
        for matrix comparisons, one entry per entry); ``nan`` when not decided.
    """

    decided: bool
    zero: bool
    remainder: sp.Expr


def trig_normal_form(expr: sp.Expr, angles: Sequence[sp.Symbol]) -> sp.Expr | None:
    """Normal form of a polynomial in sin/cos of ``angles`` modulo sin^2 + cos^2 = 1.

    Every cos(a)^k, k >= 2, becomes cos(a)^(k mod 2) (1 - sin(a)^2)^(k div 2); with
    cos of degree at most one per angle the representation is unique, so the
    polynomial is identically zero exactly when its normal form is 0.

    Parameters
    ----------
    expr : sympy.Expr
        A polynomial in sin and cos of ``angles`` (sums of angles are expanded first).
    angles : sequence of sympy.Symbol
        The angles [rad].

    Returns
    -------
    sympy.Expr or None
        The normal form, or None when the expanded polynomial has more than
        ``SYMBOLIC_TERM_LIMIT`` terms.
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


def symbolic_difference(paper_expr, derived_expr, angles: Sequence[sp.Symbol]) -> SymbolicResult:
    """Decide paper == derived for (matrices of) expressions polynomial or rational in trig.

    Parameters
    ----------
    paper_expr, derived_expr : sympy.Expr or sympy.Matrix
        The printed and the derived formula, the same shape.
    angles : sequence of sympy.Symbol
        The angles the sin and cos are of [rad].
    """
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


def torque_placeholders() -> tuple[sp.Symbol, sp.Symbol, sp.Symbol]:
    """Symbols that stand for the generalized torques [MXR, MYP, MZY] [N m]."""
    return sp.symbols("MXR MYP MZY", real=True)
