"""A law written in Python (``isp_codegen.laws``) evaluated on CasADi symbols.

:class:`LawInputs` is the ``x`` a law sees; :func:`evaluate` calls the law on it
inside :func:`symbolic_guard` and returns its torque and state rates as CasADi
expressions, or refuses the law with one line that says what and where:

- Python control flow on a symbol (``if x.q[0] > 0``): CasADi cannot decide it;
- ``float()``, ``int()`` or a ``math`` function of a symbol: CasADi would return NaN
  in silence, so the guard makes them raise;
- a NumPy call on a symbol (``np.sin(x.q)``, ``np.eye(2) @ x.q``): refused, so
  that a law means one thing whichever NumPy mode CasADi is in (use ``casadi.sin``,
  ``casadi.DM(...)``);
- a torque or a rate that is not one number per joint, a rate for a state the law
  does not declare (or none for one it does), or an expression with NaN in it.

Everything the law sees is per joint in state order (from the camera inward),
n x 1 columns, except the base motion (3 x 1, in B) and ``t`` (1 x 1) [s].
"""
from __future__ import annotations

import contextlib
from collections.abc import Iterator
from typing import Any

import casadi as ca
import numpy as np

from ..laws import Law, LawError, line_in


class Namespace:
    """Named symbols as attributes (``x.p.kp``); ``names`` lists them in order."""

    def __init__(self, kind: str, law: str, values: dict[str, Any]):
        object.__setattr__(self, "_kind", kind)
        object.__setattr__(self, "_law", law)
        object.__setattr__(self, "values", dict(values))

    @property
    def names(self) -> tuple[str, ...]:
        return tuple(self.values)

    def __getattr__(self, name: str):
        values = object.__getattribute__(self, "values")
        if name in values:
            return values[name]
        raise AttributeError(f"the law {self._law} declares no {self._kind} {name!r} "
                             f"(its {self._kind}: {', '.join(values) or 'none'})")

    def __setattr__(self, name, value):
        raise AttributeError(f"the law's {self._kind} are inputs: they cannot be assigned")


class BoundGimbal:
    """The gimbal's generated functions with its body parameters bound:
    ``x.gimbal.mass_matrix(q=x.q)["M"]`` (the contract's names and inputs)."""

    def __init__(self, gimbal, bodies: dict[str, Any], law: str):
        self._gimbal, self._bodies, self._law = gimbal, bodies, law

    def __getattr__(self, name: str):
        if name.startswith("_"):
            raise AttributeError(name)
        try:
            function = self._gimbal.function(name)
        except Exception:
            raise AttributeError(f"the gimbal {self._gimbal.name} has no generated function "
                                 f"{name!r} (mass_matrix, generalized_forces, dynamics, "
                                 f"los_rates, kinetic_energy, kinematics)") from None

        def bound(**inputs):
            given = {k: v for k, v in self._bodies.items() if k in function.name_in()}
            for key in inputs:
                if key in given:
                    raise TypeError(f"{name}: {key} is the gimbal's body parameter, bound "
                                    f"already")
                if key not in function.name_in():
                    raise TypeError(f"{name} has no input {key!r} (its inputs: "
                                    f"{', '.join(k for k in function.name_in() if k not in given)})")
            missing = [k for k in function.name_in() if k not in given and k not in inputs]
            if missing:
                raise TypeError(f"{name} needs {', '.join(missing)} too")
            return function(**given, **inputs)

        bound.__name__ = name
        return bound


class LawInputs:
    """What a law sees (``x``): joint angles and rates, the line-of-sight reference and
    its rates, the base motion, time, its parameters and states, the gimbal.

    Attributes
    ----------
    q, dq : joint angles [rad] and rates [rad/s], n x 1, state order.
    q_ref, dq_ref, ddq_ref : the reference that keeps the line of sight inertially
        still and its first two derivatives [rad, rad/s, rad/s^2], n x 1.
    e, de : q - q_ref and dq - dq_ref.
    w, dw : the base's body rates [rad/s] and their derivatives [rad/s^2], in B, 3 x 1.
    specific_force : what an accelerometer at O reads, a_O - g, in B [m/s^2], 3 x 1.
    t : time [s] since the run's start.
    p, states : the law's parameters and states by name (``x.p.kp``), n x 1 each.
    gimbal : :class:`BoundGimbal`.
    n, joints : the number of joints and their names in state order.
    """

    def __init__(self, *, q, dq, q_ref, dq_ref, ddq_ref, w, dw, specific_force, t,
                 params: dict, states: dict, gimbal, bodies: dict, law: str):
        self.q, self.dq, self.q_ref, self.dq_ref, self.ddq_ref = q, dq, q_ref, dq_ref, ddq_ref
        self.w, self.dw, self.specific_force, self.t = w, dw, specific_force, t
        self.p = Namespace("parameter", law, params)
        self.states = Namespace("state", law, states)
        self.gimbal = BoundGimbal(gimbal, bodies, law)
        self.n, self.joints = gimbal.n, gimbal.joints

    @property
    def e(self):
        return self.q - self.q_ref

    @property
    def de(self):
        return self.dq - self.dq_ref


class _Refused(Exception):
    """Raised by the guard where a law does what a symbolic law cannot."""


def _refuse(what: str):
    def refuse(*_args, **_kwargs):
        raise _Refused(what)
    return refuse


#: The conversions the guard makes raise: (attribute, what the law did).
_GUARDED = (
    ("__float__", "float() or a math function of a CasADi symbol (use casadi's: ca.sin, "
                  "ca.sqrt, ...)"),
    ("__int__", "int() of a CasADi symbol"),
    ("__index__", "a CasADi symbol used as an index"),
    ("__array__", "a NumPy call on a CasADi symbol (use casadi's functions, and ca.DM for "
                  "constant matrices)"),
    ("__array_ufunc__", "a NumPy function of a CasADi symbol (use casadi's: ca.sin, ...)"),
    ("__array_function__", "a NumPy function of a CasADi symbol (use casadi's functions)"),
)


@contextlib.contextmanager
def symbolic_guard() -> Iterator[None]:
    """Within it, converting a CasADi SX to a number or a NumPy array raises."""
    saved = {name: ca.SX.__dict__.get(name) for name, _ in _GUARDED}
    try:
        for name, what in _GUARDED:
            setattr(ca.SX, name, _refuse(what))
        yield
    finally:
        for name, original in saved.items():
            if original is None:
                with contextlib.suppress(AttributeError):
                    delattr(ca.SX, name)
            else:
                setattr(ca.SX, name, original)


def _column(value: Any, n: int, what: str, law: Law) -> ca.SX:
    """A law's output as an n x 1 SX (a number is the same for every joint)."""
    if isinstance(value, (int, float)) and not isinstance(value, bool):
        return ca.SX(np.full((n, 1), float(value)))
    if isinstance(value, (ca.SX, ca.DM)):
        column = ca.SX(value)
    elif isinstance(value, (list, tuple, np.ndarray)):
        try:
            column = ca.vertcat(*[ca.SX(v) for v in np.asarray(value, dtype=object).ravel()])
        except Exception:
            raise LawError(f"{law.where}: the law {law.name} returned {what} that is not "
                           f"numbers or CasADi symbols") from None
    else:
        raise LawError(f"{law.where}: the law {law.name} returned {what} of type "
                       f"{type(value).__name__}; return a CasADi column of {n} (one per joint)")
    if column.numel() != n or min(column.shape) != 1 and n != 1:
        raise LawError(f"{law.where}: the law {law.name} returned {what} of shape "
                       f"{column.shape}; it needs one per joint ({n})")
    return ca.reshape(column, n, 1)


def evaluate(law: Law, inputs: LawInputs) -> tuple[ca.SX, dict[str, ca.SX]]:
    """(torque n x 1 [N m], {state: rate n x 1}) of ``law`` at ``inputs``, or LawError."""
    where = law.source or law.where.rpartition(":")[0]
    try:
        with symbolic_guard():
            out = law.function(inputs)
    except LawError:
        raise
    except _Refused as exc:
        raise LawError(f"{where}:{line_in(exc, where)}: the law {law.name} is not a pure "
                       f"function of its symbols: {exc}") from None
    except RuntimeError as exc:
        if "truth value" in str(exc):
            raise LawError(f"{where}:{line_in(exc, where)}: the law {law.name} branches on a "
                           f"symbol with Python's if/and/or/while; use ca.if_else, ca.fmin, "
                           f"ca.fmax") from None
        raise LawError(f"{where}:{line_in(exc, where)}: the law {law.name} raised "
                       f"{type(exc).__name__}: {str(exc).strip().splitlines()[-1]}") from None
    except Exception as exc:  # the user's code: whatever it raises, one line with its line
        text = str(exc).strip().splitlines()
        raise LawError(f"{where}:{line_in(exc, where)}: the law {law.name} raised "
                       f"{type(exc).__name__}: {text[-1] if text else ''}") from None
    n = inputs.n
    if law.states:
        if not (isinstance(out, tuple) and len(out) == 2 and isinstance(out[1], dict)):
            raise LawError(f"{law.where}: the law {law.name} declares states "
                           f"({', '.join(law.states)}): return tau, {{state: rate}}")
        tau, rates = out
        extra = set(rates) - set(law.states)
        missing = [name for name in law.states if name not in rates]
        if extra or missing:
            raise LawError(f"{law.where}: the law {law.name} must return one rate for each "
                           f"of its states ({', '.join(law.states)}); "
                           + (f"missing {', '.join(missing)}" if missing else
                              f"not declared: {', '.join(sorted(extra))}"))
    else:
        if isinstance(out, tuple):
            raise LawError(f"{law.where}: the law {law.name} declares no states: return tau "
                           f"alone (or declare states=...)")
        tau, rates = out, {}
    tau = _column(tau, n, "a torque", law)
    rates = {name: _column(rates[name], n, f"a rate of {name}", law) for name in law.states}
    for what, value in (("the torque", tau), *((f"the rate of {k}", v) for k, v in rates.items())):
        if _has_nan(value):
            raise LawError(f"{law.where}: {what} of the law {law.name} holds NaN: a float() or "
                           f"math function of a symbol, or 0/0 in a constant")
    return tau, rates


def _has_nan(expression: ca.SX) -> bool:
    """Whether a constant NaN sits anywhere in the expression's graph."""
    function = ca.Function("probe", ca.symvar(expression), [expression])
    return any(function.instruction_id(k) == ca.OP_CONST
               and not np.isfinite(function.instruction_constant(k))
               and np.isnan(function.instruction_constant(k))
               for k in range(function.n_instructions()))
