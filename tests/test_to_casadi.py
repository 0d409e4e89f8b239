"""The SymPy-to-CasADi translator on its own."""
from __future__ import annotations

import casadi as ca
import numpy as np
import pytest

sp = pytest.importorskip("sympy")
from isp_codegen.derive.to_casadi import SympyToCasadi, UnsupportedExpression, to_casadi  # noqa: E402

x, y = sp.symbols("x y", real=True)

#: Both sides evaluate the same operations in double precision.
TRANSLATE_RTOL = 1e-14

EXPRESSIONS = [
    sp.sin(x) * sp.cos(y) + sp.tan(x / 3),
    x ** 2 + y ** 3 - (1 + x ** 2) ** -2 + 1 / (2 + y) + sp.sqrt(x ** 2 + 1),
    x ** 5 + sp.Abs(y) ** sp.Rational(3, 2),
    sp.sign(x) * y,
    sp.Abs(x - y),
    sp.Min(x, y, 0.3),
    sp.Max(x, y) - sp.Min(x, 2 * y),
    sp.Piecewise((x, x < -0.5), (y ** 2, x <= 0.5), (sp.exp(-x), True)),
    sp.Piecewise((1, sp.And(x > 0, y > 0)), (-1, sp.Or(x < -1, y < -1)), (0, True)),
    sp.Heaviside(x) + sp.Heaviside(y, 1),
    sp.atan2(y, x + 3) + sp.atan2(x - 3, y) + sp.atan(x) + sp.tanh(y) + sp.log(1 + x ** 2),
    sp.pi * x + sp.E + sp.Rational(2, 3),
]


@pytest.mark.parametrize("expr", EXPRESSIONS, ids=[str(e)[:40] for e in EXPRESSIONS])
def test_translation_matches_sympy(expr, rng):
    xs, ys = ca.SX.sym("x"), ca.SX.sym("y")
    f = ca.Function("f", [xs, ys], [to_casadi(expr, {x: xs, y: ys})])
    points = np.concatenate([rng.uniform(-2, 2, (300, 2)),
                             [[0, 0], [0, 1], [-0.5, 0.2], [0.5, -0.3], [1e-9, -1e-9]]])
    for px, py in points:
        expected = float(expr.subs({x: px, y: py}).evalf(30))
        got = float(f(px, py))
        assert got == pytest.approx(expected, rel=TRANSLATE_RTOL, abs=1e-15), (px, py)


def test_matrices_keep_their_shape():
    xs = ca.SX.sym("x")
    out = to_casadi(sp.Matrix([[x, 0], [sp.sin(x), 1]]), {x: xs})
    assert out.shape == (2, 2)
    np.testing.assert_allclose(np.array(ca.Function("f", [xs], [out])(0.5)),
                               [[0.5, 0], [np.sin(0.5), 1]])


def test_shared_subexpressions_are_translated_once():
    big = sp.sin(x) * sp.cos(y) + x ** 2
    expr = big * big + sp.exp(big)
    xs, ys = ca.SX.sym("x"), ca.SX.sym("y")
    shared = ca.Function("f", [xs, ys], [to_casadi(expr, {x: xs, y: ys})])
    once = ca.Function("g", [xs, ys], [to_casadi(big, {x: xs, y: ys})])
    # three uses of `big` cost little more than one, not three times as much
    assert shared.n_instructions() < once.n_instructions() + 8


def test_bound_intermediates_are_used():
    z = sp.Symbol("z")
    xs = ca.SX.sym("x")
    translate = SympyToCasadi({x: xs})
    translate.bind(z, translate(x ** 2 + 1))
    f = ca.Function("f", [xs], [translate(3 * z)])
    assert float(f(2.0)) == pytest.approx(15.0)


def test_unknown_symbols_and_functions_are_refused():
    with pytest.raises(UnsupportedExpression, match="free symbol"):
        to_casadi(x + y, {x: ca.SX.sym("x")})
    with pytest.raises(UnsupportedExpression, match="gamma"):
        to_casadi(sp.gamma(x), {x: ca.SX.sym("x")})
    with pytest.raises(UnsupportedExpression, match="otherwise"):
        to_casadi(sp.Piecewise((x, x > 0)), {x: ca.SX.sym("x")})
