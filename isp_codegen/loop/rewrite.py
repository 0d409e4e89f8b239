"""The RK4 step rewritten for speed: once per run what can be, no library calls where none are needed.

One RK4 step evaluates the closed loop's right-hand side four times.
:func:`split_step` rebuilds a CasADi SX function instruction by instruction,
the same arithmetic in the same order except for these rewrites:

1. Hoisting. What depends on the run's fixed inputs alone (the parameters p and
   the step h: sums of inertias, h/2 and h/6, the widths of the fuzzy sets) is
   computed once, by ``prepare(h, p) -> pp``; the step reads it from ``pp``.
   CasADi's C computes it at every stage of every step otherwise, and the
   compiler cannot move it out of the driver's loop (the work arrays may alias p).
2. Reciprocals. A division by a hoisted value becomes a multiplication by its
   reciprocal, itself hoisted: the fuzzy law divides by the widths of its sets
   dozens of times per stage, and a division costs several multiplications.
   x / d and x * (1 / d) differ by at most one rounding.
3. Selects for fmin and fmax. C99's fmin and fmax are calls into libm (gcc
   inlines them only under -ffinite-math-only, which would also drop the
   driver's isfinite checks); a comparison and a select give the same value for
   every finite or infinite operand. They differ only when an operand is NaN,
   where the state the loop checks is NaN already.
4. tan x as sin x / cos x where cos x is computed anyway (the reference's
   kinematics use both): the compiler then pairs sin and cos of one angle into
   one sincos call. The two differ by an ulp or two.

The split step agrees with the original to rounding (tests/test_rewrite.py).
"""
from __future__ import annotations

from dataclasses import dataclass

import casadi as ca

#: How a work value depends on the inputs.
_CONST, _FIXED, _MOVING = "const", "fixed", "moving"


@dataclass(frozen=True)
class SplitStep:
    """A function split into what is computed once per run and what once per step."""

    prepare: ca.Function   # (the fixed inputs) -> pp
    step: ca.Function      # (the other inputs, pp) -> the original outputs
    n_hoisted: int         # how many values pp holds


def split_step(f: ca.Function, fixed: tuple[str, ...], prefix: str) -> SplitStep:
    """Split the SX function ``f`` and rewrite it (see the module docstring).

    Parameters
    ----------
    f : casadi.Function
        An SX function with named inputs and outputs.
    fixed : names of the inputs that stay fixed during a run, e.g. ``("h", "p")``.
    prefix : the two functions are ``<prefix>_prepare`` and ``<prefix>_hoisted``.

    Returns
    -------
    SplitStep
        ``prepare`` takes the fixed inputs in ``f``'s order; ``step`` takes the
        other inputs in ``f``'s order, then ``pp``, and returns ``f``'s outputs.
    """
    return _Rebuild(f, fixed).split(prefix)


class _Value:
    """One instruction's result: its expression and how it depends on the inputs."""

    __slots__ = ("expr", "kind")

    def __init__(self, expr: ca.SX, kind: str):
        self.expr, self.kind = expr, kind


class _Rebuild:
    """Values are named by the index of the instruction that computes them."""

    def __init__(self, f: ca.Function, fixed: tuple[str, ...]):
        self.f = f
        names = f.name_in()
        unknown = set(fixed) - set(names)
        if unknown:
            raise ValueError(f"{f.name()} has no input {', '.join(sorted(unknown))}")
        self.symbols = [ca.SX.sym(name, f.sparsity_in(i)) for i, name in enumerate(names)]
        self.fixed = [i for i, name in enumerate(names) if name in fixed]
        self.values: dict[int, _Value] = {}
        self.hoisted: list[ca.SX] = []      # what prepare computes, in pp order
        self.pp: list[ca.SX] = []           # the step's symbols for them
        self.slot: dict[object, int] = {}   # value name -> index in pp
        self.memo: dict[tuple, _Value] = {}

    def view(self, name, value: _Value) -> ca.SX:
        """The expression the step uses: a pp element for a hoisted value."""
        if value.kind != _FIXED:
            return value.expr
        if name not in self.slot:
            self.slot[name] = len(self.hoisted)
            self.hoisted.append(value.expr)
            self.pp.append(ca.SX.sym(f"pp_{len(self.pp)}"))
        return self.pp[self.slot[name]]

    def once(self, key: tuple, make) -> _Value:
        """The value ``make()`` builds, built once per key (one node, however often used)."""
        if key not in self.memo:
            self.memo[key] = make()
        return self.memo[key]

    def apply(self, op: int, names: list[int], with_cos: set[int]) -> _Value:
        values = [self.values[n] for n in names]
        kinds = {v.kind for v in values}
        if _MOVING not in kinds:  # rewrite 1: a value of the fixed inputs alone
            return _Value(_op(op, [v.expr for v in values]), _FIXED if _FIXED in kinds else _CONST)
        views = lambda: [self.view(n, v) for n, v in zip(names, values)]
        if op == ca.OP_DIV and values[1].kind == _FIXED:  # rewrite 2
            inverse = self.once(("inverse", names[1]),
                                lambda: _Value(1 / values[1].expr, _FIXED))
            return _Value(self.view(names[0], values[0])
                          * self.view(("inverse", names[1]), inverse), _MOVING)
        if op in (ca.OP_FMIN, ca.OP_FMAX):  # rewrite 3
            a, b = views()
            take_b = (a < b) if op == ca.OP_FMAX else (b < a)
            return _Value(_op(ca.OP_IF_ELSE_ZERO, [take_b, b])
                          + _op(ca.OP_IF_ELSE_ZERO, [_op(ca.OP_NOT, [take_b]), a]), _MOVING)
        if op in (ca.OP_SIN, ca.OP_COS) or (op == ca.OP_TAN and names[0] in with_cos):
            (angle,) = views()   # rewrite 4, and one sin and one cos node per angle
            sin = lambda: self.once((ca.OP_SIN, names[0]),
                                    lambda: _Value(ca.sin(angle), _MOVING))
            cos = lambda: self.once((ca.OP_COS, names[0]),
                                    lambda: _Value(ca.cos(angle), _MOVING))
            if op == ca.OP_SIN:
                return sin()
            if op == ca.OP_COS:
                return cos()
            return _Value(sin().expr / cos().expr, _MOVING)
        return _Value(_op(op, views()), _MOVING)

    def split(self, prefix: str) -> SplitStep:
        f = self.f
        program = [(f.instruction_id(k), f.instruction_input(k), f.instruction_output(k))
                   for k in range(f.n_instructions())]
        # CasADi reuses work slots: name each instruction's inputs by the instruction
        # that last wrote the slot.
        writer: dict[int, int] = {}
        sources: list[list[int]] = []
        for k, (op, args, out) in enumerate(program):
            if op in (ca.OP_INPUT, ca.OP_CONST):
                sources.append([])
            else:
                sources.append([writer[a] for a in args])
            if op != ca.OP_OUTPUT:
                writer[out[0]] = k
        with_cos = {src[0] for (op, _, _), src in zip(program, sources) if op == ca.OP_COS}
        outputs = [ca.SX.zeros(f.sparsity_out(i)) for i in range(f.n_out())]
        for k, ((op, args, out), src) in enumerate(zip(program, sources)):
            if op == ca.OP_INPUT:
                index, nz = args
                self.values[k] = _Value(self.symbols[index].nz[nz],
                                        _FIXED if index in self.fixed else _MOVING)
            elif op == ca.OP_CONST:
                self.values[k] = _Value(ca.SX(f.instruction_constant(k)), _CONST)
            elif op == ca.OP_OUTPUT:
                index, nz = out
                outputs[index].nz[nz] = self.view(src[0], self.values[src[0]])
            else:
                self.values[k] = self.apply(op, src, with_cos)
        names = f.name_in()
        moving = [i for i in range(len(names)) if i not in self.fixed]
        pp = ca.vertcat(*self.pp) if self.pp else ca.SX(0, 1)
        prepare = ca.Function(f"{prefix}_prepare", [self.symbols[i] for i in self.fixed],
                              [ca.vertcat(*self.hoisted) if self.hoisted else ca.SX(0, 1)],
                              [names[i] for i in self.fixed], ["pp"])
        step = ca.Function(f"{prefix}_hoisted", [self.symbols[i] for i in moving] + [pp],
                           outputs, [names[i] for i in moving] + ["pp"], f.name_out())
        return SplitStep(prepare, step, len(self.hoisted))


def _op(op: int, exprs: list[ca.SX]) -> ca.SX:
    return ca.SX.unary(op, exprs[0]) if len(exprs) == 1 else ca.SX.binary(op, *exprs)
