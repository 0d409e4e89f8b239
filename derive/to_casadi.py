"""Translate SymPy expressions into CasADi SX expressions.

A plain ``lambdify`` into CasADi breaks on ``sign``, ``Min``, ``Max`` and
``Piecewise``: SymPy prints them as Python conditionals, which cannot branch on
a symbolic value. This translator walks the SymPy tree instead and maps each
node to CasADi's own operation (``sign``, ``fmin``, ``fmax``, ``if_else``, ...).

Translation is memoized per SymPy node, so a subexpression that SymPy shares
(the same tree in several places) becomes one shared CasADi node, and the
generated C computes it once.
"""
from __future__ import annotations

from collections.abc import Mapping

import casadi as ca
import sympy as sp
from sympy.logic.boolalg import BooleanFalse, BooleanTrue

_UNARY = {
    sp.sin: ca.sin, sp.cos: ca.cos, sp.tan: ca.tan,
    sp.asin: ca.asin, sp.acos: ca.acos, sp.atan: ca.atan,
    sp.sinh: ca.sinh, sp.cosh: ca.cosh, sp.tanh: ca.tanh,
    sp.exp: ca.exp, sp.log: ca.log, sp.sign: ca.sign, sp.Abs: ca.fabs,
    sp.floor: ca.floor, sp.ceiling: ca.ceil,
}

_RELATIONAL = {
    sp.StrictLessThan: lambda a, b: a < b,
    sp.LessThan: lambda a, b: a <= b,
    sp.StrictGreaterThan: lambda a, b: a > b,
    sp.GreaterThan: lambda a, b: a >= b,
    sp.Equality: lambda a, b: a == b,
    sp.Unequality: lambda a, b: a != b,
}


class UnsupportedExpression(TypeError):
    """Raised for a SymPy node that has no CasADi counterpart here."""


class SympyToCasadi:
    """Translator bound to a map from SymPy symbols to CasADi SX expressions."""

    def __init__(self, symbol_map: Mapping[sp.Symbol, ca.SX]):
        self._memo: dict[sp.Basic, ca.SX] = dict(symbol_map)

    def bind(self, symbol: sp.Symbol, value: ca.SX) -> None:
        """Give an intermediate symbol its CasADi value (for ``FunctionSpec.intermediates``)."""
        self._memo[symbol] = value

    def __call__(self, expr) -> ca.SX:
        if isinstance(expr, sp.MatrixBase):
            rows, cols = expr.shape
            out = ca.SX(rows, cols)
            for i in range(rows):
                for j in range(cols):
                    out[i, j] = self(expr[i, j])
            return out
        return self._translate(sp.sympify(expr))

    def _translate(self, node: sp.Basic) -> ca.SX:
        cached = self._memo.get(node)
        if cached is not None:
            return cached
        result = self._translate_new(node)
        self._memo[node] = result
        return result

    def _translate_new(self, node: sp.Basic) -> ca.SX:
        args = node.args
        if node.is_Symbol:
            raise UnsupportedExpression(f"free symbol {node} has no CasADi input")
        if isinstance(node, BooleanTrue):
            return ca.SX(1)
        if isinstance(node, BooleanFalse):
            return ca.SX(0)
        if node.is_Number or node in (sp.pi, sp.E):
            return ca.SX(float(node))
        if node.is_Add:
            return _fold(ca.plus, [self._translate(a) for a in args])
        if node.is_Mul:
            return _fold(ca.times, [self._translate(a) for a in args])
        if node.is_Pow:
            return self._power(*args)
        func = node.func
        if func in _UNARY:
            return _UNARY[func](self._translate(args[0]))
        if func is sp.atan2:
            return ca.atan2(self._translate(args[0]), self._translate(args[1]))
        if func is sp.Min:
            return _fold(ca.fmin, [self._translate(a) for a in args])
        if func is sp.Max:
            return _fold(ca.fmax, [self._translate(a) for a in args])
        if func is sp.Heaviside:
            # SymPy's default Heaviside(0) is 1/2; honour an explicit second argument.
            x = self._translate(args[0])
            at_zero = self._translate(args[1]) if len(args) > 1 else ca.SX(0.5)
            return ca.if_else(x > 0, 1, ca.if_else(x < 0, 0, at_zero))
        if func is sp.Piecewise:
            return self._piecewise(args)
        if func in _RELATIONAL:
            return _RELATIONAL[func](self._translate(args[0]), self._translate(args[1]))
        if func is sp.And:
            return _fold(ca.logic_and, [self._translate(a) for a in args])
        if func is sp.Or:
            return _fold(ca.logic_or, [self._translate(a) for a in args])
        if func is sp.Not:
            return ca.logic_not(self._translate(args[0]))
        raise UnsupportedExpression(f"no CasADi translation for {func.__name__}: {node}")

    def _power(self, base: sp.Expr, exponent: sp.Expr) -> ca.SX:
        b = self._translate(base)
        if exponent == sp.Rational(1, 2):
            return ca.sqrt(b)
        if exponent == -1:
            return 1 / b
        if exponent.is_Integer and 2 <= abs(int(exponent)) <= 4:
            # Repeated products keep small powers exact and cheap in the C code.
            n = abs(int(exponent))
            prod = _fold(ca.times, [b] * n)
            return prod if exponent > 0 else 1 / prod
        return ca.power(b, self._translate(exponent))

    def _piecewise(self, pieces) -> ca.SX:
        # Build from the last piece backwards: if_else(c1, e1, if_else(c2, e2, ...)).
        *init, (last_expr, last_cond) = pieces
        if last_cond != sp.true:
            raise UnsupportedExpression(
                "Piecewise without a final 'otherwise' branch is undefined somewhere")
        out = self._translate(last_expr)
        for expr, cond in reversed(init):
            out = ca.if_else(self._translate(cond), self._translate(expr), out)
        return out


def _fold(op, items: list[ca.SX]) -> ca.SX:
    out = items[0]
    for item in items[1:]:
        out = op(out, item)
    return out


def to_casadi(expr, symbol_map: Mapping[sp.Symbol, ca.SX]) -> ca.SX:
    """Translate one SymPy expression or matrix with the given symbol map."""
    return SympyToCasadi(symbol_map)(expr)
