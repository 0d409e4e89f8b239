"""Your own controller: a law written in Python, flown, analyzed, tuned and embedded
like the built-in ones (the contract's "Your own controller").

A law is a Python function of one argument ``x`` (the law's inputs as CasADi
symbols, :class:`isp_codegen.loop.law_inputs.LawInputs`) that returns the joint
torques [N m], one per joint in state order, decorated with :func:`law`::

    from isp_codegen import law

    @law(params={"kp": 300.0, "kd": 40.0})   # a scalar is per joint; or one per joint
    def computed_torque(x):
        M = x.gimbal.mass_matrix(q=x.q)["M"]
        h0 = x.gimbal.generalized_forces(q=x.q, dq=x.dq, w=x.w, dw=x.dw,
                                         specific_force=x.specific_force, tau=0 * x.q)["h"]
        return M @ (x.ddq_ref + x.p.kd * (x.dq_ref - x.dq) + x.p.kp * (x.q_ref - x.q)) - h0

A law with states declares them with their initial values (``states={"integral":
0.0}``), reads them as ``x.states.NAME`` and returns ``tau, {"integral": rate}``
(each rate [state unit/s] one per joint); the loop integrates them with the plant
(or by forward Euler over the sample period, for a sampled law, as the board does).

The law is evaluated once on symbols when its loop is composed, so it must be a pure
function of its inputs written with CasADi's operations (``casadi.sin``,
``casadi.if_else``, ``casadi.fmax``, ``@``, ...): Python control flow on a symbol
(``if x.q[0] > 0``), ``math`` functions and NumPy calls on symbols are refused with
the line of the law that did it (``law_inputs.evaluate``).

``--controller PATH.py:FUNCTION`` names a law in a file (:func:`load_law`); the
law's name (the function's) names it in every table, JSON object and config section
(``[computed_torque] kp = [...]``). Its parameters are config keys and the tuner's
parameters. The record of a run holds the law file's SHA-256, and ``--from-record``
refuses a file that has changed since.

This module imports no CasADi (a law file imports it through ``isp_codegen.law``,
which must stay quick): the symbolic side is ``loop/law_inputs.py``.
"""
from __future__ import annotations

import hashlib
import importlib.util
import keyword
import math
import sys
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from .controllers import register_law
from .errors import UserError
from .reading import read_bytes

#: Names a law's parameters and states may not take: the namespaces' own attributes.
RESERVED = frozenset({"names", "values"})


class LawError(UserError):
    """A law that cannot be flown: the message names the file and line, or the law."""


@dataclass(frozen=True, eq=False)
class Law:
    """A controller law written in Python (see the module docstring).

    ``params`` and ``states``: name -> default (a number for every joint, or a list
    with one number per joint), in declaration order. ``sampled``: flown sampled with
    zero-order hold by default (a discontinuous law should be, as smc is). ``source``:
    the file it was loaded from and its ``sha256`` (None for a law defined in a
    running program, such as a test's).
    """

    name: str
    function: Callable[[Any], Any]
    params: dict[str, Any]
    states: dict[str, Any]
    sampled: bool = False
    title: str = ""
    source: Path | None = None
    sha256: str | None = None
    #: Where the function is defined, for messages: "FILE:LINE".
    where: str = ""
    #: A name beside the function's: a built-in law's.
    builtin: bool = field(default=False)

    def __call__(self, x):
        return self.function(x)

    @property
    def reference(self) -> str:
        """How to name it on the command line: ``PATH.py:FUNCTION``, or its name."""
        return f"{self.source}:{self.function.__name__}" if self.source else self.name

    def per_joint(self, kind: str, n: int) -> dict[str, np.ndarray]:
        """The defaults of ``kind`` ("params" or "states") for n joints, name -> (n,)."""
        return {name: per_joint_values(value, n, f"{self.name}.{name}")
                for name, value in getattr(self, kind).items()}


def per_joint_values(value: Any, n: int, where: str) -> np.ndarray:
    """A law's number for every joint, or its list of one per joint, as a float (n,)."""
    array = np.asarray(value, dtype=float)
    if array.ndim == 0:
        array = np.full(n, float(array))
    if array.shape != (n,):
        raise LawError(f"{where} must be a number or a list of {n} (one per joint), "
                       f"got {np.shape(value)}")
    if not np.all(np.isfinite(array)):
        raise LawError(f"{where} must be finite")
    return array


def _checked_defaults(kind: str, table: Any, where: str) -> dict[str, Any]:
    if table is None:
        return {}
    if not isinstance(table, dict):
        raise LawError(f"{where}: {kind} must be a dict of name -> default, got "
                       f"{type(table).__name__}")
    for name, value in table.items():
        if not (isinstance(name, str) and name.isidentifier() and not keyword.iskeyword(name)
                and not name.startswith("_") and name not in RESERVED):
            raise LawError(f"{where}: {kind} name {name!r} must be a Python identifier "
                           f"not starting with _ (and not {', '.join(sorted(RESERVED))})")
        values = value if isinstance(value, (list, tuple)) else [value]
        if not values or not all(isinstance(v, (int, float)) and not isinstance(v, bool)
                                 and math.isfinite(v) for v in values):
            raise LawError(f"{where}: {kind} {name!r} must be a finite number or a list of "
                           f"them (one per joint), got {value!r}")
    return dict(table)


def law(params: dict[str, Any] | None = None, states: dict[str, Any] | None = None, *,
        sampled: bool = False, title: str = "") -> Callable[[Callable], Law]:
    """Decorate a law function (see the module docstring).

    Parameters
    ----------
    params : name -> default value: a number (the same for every joint) or a list
        of one number per joint, in the law's units. Each is a config key
        ``[<law>] name`` and one of the tuner's parameters.
    states : name -> initial value, as ``params``: the law's own states (an integral,
        an observer's estimate), whose rates the law returns.
    sampled : fly it sampled with zero-order hold by default (at 1/step unless a
        controller rate is set), as a discontinuous law should be.
    title : a line that says what it is (tables and reports); default: its docstring's
        first line.
    """
    def decorate(function: Callable) -> Law:
        if isinstance(function, Law):
            raise LawError(f"{function.where}: {function.name} is decorated twice")
        if not callable(function) or not hasattr(function, "__code__"):
            raise LawError(f"@law decorates a function, got {type(function).__name__}")
        code = function.__code__
        where = f"{code.co_filename}:{code.co_firstlineno}"
        if code.co_argcount != 1:
            raise LawError(f"{where}: the law {function.__name__} must take one argument "
                           f"(x, its inputs), it takes {code.co_argcount}")
        declared_params = _checked_defaults("params", params, where)
        declared_states = _checked_defaults("states", states, where)
        both = set(declared_params) & set(declared_states)
        if both:
            raise LawError(f"{where}: {', '.join(sorted(both))} is both a parameter and a state")
        doc = (function.__doc__ or "").strip().splitlines()
        return Law(name=function.__name__, function=function, params=declared_params,
                   states=declared_states, sampled=bool(sampled),
                   title=title or (doc[0] if doc else f"user law {function.__name__}"),
                   where=where)

    return decorate


def looks_like_law_file(text: str) -> bool:
    """Whether ``--controller`` text names a law in a file (``PATH.py:FUNCTION``)."""
    path, sep, name = text.rpartition(":")
    return bool(sep) and path.endswith(".py") and bool(name)


#: Largest law file read [bytes]: a law is a page of Python, not a data file.
MAX_LAW_BYTES = 8 * 2**20
#: Laws loaded from files in this process, by (resolved path, function name).
_LOADED: dict[tuple[str, str], Law] = {}


def load_law(text: str) -> Law:
    """The law ``PATH.py:FUNCTION`` names, imported from its file (once per process and
    file content) and registered as a controller under its name.

    Raises
    ------
    LawError
        One line: a missing or unreadable file, an error while importing it (with its
        line), no such function, a function not decorated with ``isp_codegen.law``, or
        a name that another controller already has.
    """
    path_text, _, name = text.rpartition(":")
    if not (path_text.endswith(".py") and name):
        raise LawError(f"--controller {text!r}: a law in a file is PATH.py:FUNCTION")
    path = Path(path_text)
    data = read_bytes(path, "law file", MAX_LAW_BYTES)
    sha = hashlib.sha256(data).hexdigest()
    key = (str(path.resolve()), name)
    cached = _LOADED.get(key)
    if cached is not None and cached.sha256 == sha:
        register_law(cached)   # the name flies this file's law again
        return cached
    module = _import_file(path, sha)
    found = getattr(module, name, None)
    if found is None:
        laws = [n for n, v in vars(module).items() if isinstance(v, Law)]
        raise LawError(f"{path}: no {name!r} in it (its laws: {', '.join(laws) or 'none'})")
    if not isinstance(found, Law):
        raise LawError(f"{path}: {name} is not decorated with @isp_codegen.law")
    loaded = Law(name=found.name, function=found.function, params=found.params,
                 states=found.states, sampled=found.sampled, title=found.title,
                 source=path, sha256=sha, where=found.where)
    try:
        register_law(loaded)
    except ValueError as exc:
        raise LawError(str(exc)) from None
    _LOADED[key] = loaded
    return loaded


def _import_file(path: Path, sha: str):
    """The module of a law file, imported under a name of its own (its content's hash),
    so that two files, or two versions of one, never share a module."""
    module_name = f"isp_user_law_{sha[:16]}"
    spec = importlib.util.spec_from_file_location(module_name, path)
    if spec is None or spec.loader is None:
        raise LawError(f"{path}: cannot be imported as Python")
    module = importlib.util.module_from_spec(spec)
    sys.modules[module_name] = module
    try:
        spec.loader.exec_module(module)
    except LawError:
        sys.modules.pop(module_name, None)
        raise
    except SyntaxError as exc:
        sys.modules.pop(module_name, None)
        raise LawError(f"{path}:{exc.lineno}: not valid Python: {exc.msg}") from None
    except Exception as exc:  # the user's code: whatever it raises, one line with its line
        sys.modules.pop(module_name, None)
        raise LawError(f"{path}:{line_in(exc, path)}: importing it raised "
                       f"{type(exc).__name__}: {exc}") from None
    return module


def line_in(exc: BaseException, path: Path | str) -> str:
    """The line of ``path`` deepest in ``exc``'s traceback ("?" when it is not in it)."""
    target = str(Path(path).resolve())
    line = "?"
    tb = exc.__traceback__
    while tb is not None:
        if str(Path(tb.tb_frame.f_code.co_filename).resolve()) == target:
            line = str(tb.tb_lineno)
        tb = tb.tb_next
    return line


class LawParams:
    """A law's parameters (or states' initial values), name -> float array (n,), as
    attributes in declaration order (``vars()`` gives them, as a dataclass's)."""

    def __init__(self, **values: np.ndarray):
        for name, value in values.items():
            object.__setattr__(self, name, np.asarray(value, dtype=float))

    def __setattr__(self, name, value):
        raise AttributeError("LawParams is frozen: use replaced()")

    def replaced(self, **values) -> LawParams:
        """A copy with these values in place."""
        return LawParams(**{**vars(self), **values})

    def __eq__(self, other) -> bool:
        return (isinstance(other, LawParams) and vars(self).keys() == vars(other).keys()
                and all(np.array_equal(v, vars(other)[k]) for k, v in vars(self).items()))

    def __repr__(self) -> str:
        body = ", ".join(f"{k}={v.tolist()}" for k, v in vars(self).items())
        return f"LawParams({body})"


def passive(x):
    """No control torque: the passive gimbal (friction and imbalance alone)."""
    return 0 * x.q


#: The built-in laws written with :func:`law`, by name.
BUILTIN_LAWS: dict[str, Law] = {
    "none": Law(name="none", function=passive, params={}, states={},
                title="no control torque (the passive gimbal)",
                where=f"{__file__}:{passive.__code__.co_firstlineno}", builtin=True),
}
for _builtin in BUILTIN_LAWS.values():
    register_law(_builtin)
