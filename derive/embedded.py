"""Standalone C of the controllers, for a gimbal's motor-control processor.

For each controller (``afsmc``, ``pid``, ``smc``) this writes ``isp_<ctrl>.h`` and
``isp_<ctrl>.c`` (the contract's "Embedded controllers") and one manifest,
``embedded.json``, that lists every field of the structs for the tools that fill
them (the simulator's hardware-in-the-loop runner), for one gimbal of n = 2 or 3
joints: every per-joint array has n entries in the gimbal's state order (from the
camera inward), and the header names the joints (``ISP_<CTRL>_JOINT_<NAME>``, the
index of each, and ``ISP_<CTRL>_N_JOINTS``).

Two routes write the same files:

- :func:`write_gimbal_embedded`, for any gimbal description (a preset, into
  ``generated/gimbals/<preset>/embedded/`` at ``make derive``; a user's gimbal
  file, into the cache on first use): the line-of-sight rates of that gimbal's
  own chain and stabilize mode (``gimbal.los``: dq = -(S J)^-1 S b by Cramer's
  rule, the formula of its generated ``los_rates``), and the default gains the
  run time passes in (``GimbalModel.law_defaults()``: derive/ does not import the
  run time, so they come as plain numbers, with a stamp of their own);
- :func:`write_embedded` with the paper's derivation (``los.derive_los_rates``)
  and Table 3: ``generated/embedded/``, the paper's files as they have always
  been written; the tests hold the paper preset's files of the first route to
  them numerically.

The C is printed from the same SymPy expressions as the simulated controllers:
the laws of ``controllers.controller_laws()`` (on two joints, with the third axis
idle, exactly as the closed loop embeds two joints in the three-axis law: see
:func:`joint_law`) and the line-of-sight rates, through SymPy's C99 printer after
common-subexpression elimination. Only ``<math.h>``; no heap, no globals
(nothing but ``static`` functions and macros); ``isp_real`` is double, or float
with ``-DISP_REAL_FLOAT`` (every literal is cast to it and the math functions take
their ``f`` variants, so a float build does no double arithmetic). The body of
``isp_<ctrl>_default_params`` is one comment and one line per value
(:func:`default_lines`), so that the run time can write a config's values in
its place (``isp embed --config``) without SymPy.

One call of ``isp_<ctrl>_step`` per sample period T_s (``p.sample_time``), at
sample k (time t_k = k T_s):

1. Reference. At the first call the reference is the measured angles (with
   ``hold_initial``: the camera holds the line of sight it has when the loop
   starts) or ``q_ref0``. After that it is advanced over T_s by Heun's rule
   (the explicit trapezoid) on the line-of-sight rates f(q_ref, w), which
   keep the camera inertially still::

       q_pred    = q_ref[k-1] + T_s f(q_ref[k-1], w[k-1])
       q_ref[k]  = q_ref[k-1] + T_s / 2 (f(q_ref[k-1], w[k-1]) + f(q_pred, w[k]))
       dq_ref[k] = f(q_ref[k], w[k])

   It is second order in T_s (forward Euler would leave the reference half a
   sample behind the base, an error of T_s/2 times the base rate) and uses
   only samples already taken. The sum is compensated (Kahan) so that a float
   build does not lose the small increments T_s dq_ref against |q_ref|; do not
   compile with ``-ffast-math``, which removes the compensation. Angles are
   kept in [-pi, pi] (f is 2 pi periodic), and so is the error e.
2. Errors e = wrap(q[k] - q_ref[k]), de = dq[k] - dq_ref[k]; then the
   controller's own filter where its corner f [Hz] is > 0 (0, the default,
   leaves de as it is): PID's ``derivative_filter`` on de, the sliding laws'
   ``s_filter`` on s = de + c e, each first-order, y' = w_c (x - y) with
   w_c = 2 pi f, by backward Euler over T_s (y += a (x - y),
   a = w_c T_s / (1 + w_c T_s)), started on x at the first call; the law gets
   de = y (PID) or de = y - c e (its s is then y).
3. Law (Eq. 16-29, 42 or the PID): the torque and the rates of the adaptive
   states. Where ``notch_frequency`` f_n [Hz] is > 0 (0, the default, leaves the
   torque as it is) the torque passes the controller's notch, a biquad: the analog
   (s^2 + 2 d z w_n s + w_n^2) / (s^2 + 2 z w_n s + w_n^2) (z ``notch_width``, d
   ``notch_depth``) by the bilinear transform with w_n prewarped at T_s, so that
   its gain at f_n is d; init() computes its coefficients (call it again after
   changing them), and it starts in steady state on the first torque. Then the
   torque is limited to +-torque_limit.
4. Adaptive states by forward Euler over T_s, as the simulator's sampled
   controller does: sigma += T_s dsigma, f += T_s df (integral += T_s e).

The laws need the reference's rate only, which depends on q_ref and w; its
acceleration (which needs dw, the derivative of the base rates) enters neither
law, so the board needs no derivative of its gyro.
"""
from __future__ import annotations

import hashlib
import json
import os
import tempfile
import textwrap
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import casadi as ca
import sympy as sp
from sympy.printing.c import C99CodePrinter

from isp_codegen.board.filters import c_init_lines, c_step_lines
from isp_codegen.controllers import SMC_DEFAULTS, TABLE3_PID, TABLE3_SLIDING

from .controllers import N_BREAKPOINTS, N_SETS, LawSpec, controller_laws
from .stamp import DERIVE_DIR, banner_lines, source_name, source_stamp

#: Subfolder of generated/ (and of each gimbal's folder) that holds the files, and the
#: manifest's name.
EMBEDDED_DIR = "embedded"
MANIFEST = "embedded.json"
#: Axes of the generated laws (controllers.py); a gimbal of fewer joints idles the last.
LAW_AXES = 3
#: Breakpoints of an idle axis, the closed loop's: any strictly increasing seven (its s
#: is 0 and its outputs 0, so they only keep the fuzzy weights defined).
IDLE_BREAKPOINTS = (-3, -2, -1, 0, 1, 2, 3)

# The paper's Table 3 and the project's other defaults: the controller registry's, a
# dependency-free leaf of the run-time package that the derivation shares (as it
# shares crosscheck_contract), so that they live in one place.
#: 10 kHz: the simulator's step. The paper gives no sample rate; its gains put
#: closed-loop poles near 5000 rad/s, which need a period well below 1/5000 s
#: (see the README for the slowest rate at which each controller still holds).
DEFAULT_SAMPLE_TIME = 1e-4
#: What default_params says of the paper's defaults.
PAPER_DEFAULTS_NOTE = (f"the paper's Table 3, T_s = {DEFAULT_SAMPLE_TIME:g} s, no torque limit, "
                       "hold_initial = 1")


def paper_defaults() -> dict[str, dict[str, Any]]:
    """The law fields' defaults of each controller on the paper's gimbal (Table 3)."""
    return {"afsmc": TABLE3_SLIDING, "smc": SMC_DEFAULTS, "pid": TABLE3_PID}


@dataclass(frozen=True)
class EmbeddedGimbal:
    """What the files say of their gimbal: its joints, in state order, and what it holds."""

    name: str
    joints: tuple[str, ...]     # joint names, state order: from the camera inward
    axes: tuple[str, ...]       # each joint's signed axis ("x", "-y", ...), fixed in its parent
    parents: tuple[str, ...]    # the body each joint's axis is fixed in ("base": the base B)
    stabilize: str              # "attitude" (3 joints) or "direction" (2 joints)
    los_axis: str               # the camera's line of sight, an axis of the innermost body

    @property
    def n(self) -> int:
        return len(self.joints)

    @classmethod
    def from_description(cls, description: dict[str, Any]) -> EmbeddedGimbal:
        """From a gimbal description (``GimbalDescription.to_dict()``: joints base outward)."""
        names = [j["name"] for j in description["joints"]]
        parents = ["base", *names[:-1]]
        return cls(description["name"], tuple(reversed(names)),
                   tuple(reversed([j["axis"] for j in description["joints"]])),
                   tuple(reversed(parents)), description["stabilize"], description["los_axis"])

    def __post_init__(self):
        upper = [name.upper() for name in self.joints]
        if len(set(upper)) != len(upper):
            raise ValueError(f"gimbal {self.name!r}: joints {', '.join(self.joints)} name the "
                             f"same macro ISP_<CTRL>_JOINT_<NAME>: rename one")

    def to_dict(self) -> dict[str, Any]:
        return {"name": self.name, "joints": list(self.joints), "axes": list(self.axes),
                "parents": list(self.parents), "stabilize": self.stabilize,
                "los_axis": self.los_axis}


#: The paper's chain yaw (z of B) -> pitch (y) -> roll (x), the camera on the roll gimbal
#: looking along its x (the ``paper`` preset; a test compares them).
PAPER_GIMBAL = EmbeddedGimbal("paper", ("roll", "pitch", "yaw"), ("x", "y", "z"),
                              ("pitch", "yaw", "base"), "attitude", "x")


@dataclass(frozen=True)
class Field:
    """One member of a parameter or state struct."""

    name: str
    shape: tuple[int, ...]     # () scalar, (n,), (n, n), ...
    unit: str
    doc: str
    ctype: str = "isp_real"    # or "int"
    default: object = None     # nested tuples of numbers, for parameters

    def declaration(self) -> str:
        dims = "".join(f"[{n}]" for n in self.shape)
        return f"{self.ctype} {self.name}{dims};"

    def size(self) -> int:
        n = 1
        for d in self.shape:
            n *= d
        return n


@dataclass(frozen=True)
class Controller:
    """What one embedded controller is made of, for n joints."""

    name: str
    title: str
    law: LawSpec
    params: tuple[Field, ...]
    state: tuple[Field, ...]
    #: (law output, state field) pairs advanced by forward Euler over T_s
    integrated: tuple[tuple[str, str], ...]
    n: int = LAW_AXES


def _common_params_head() -> tuple[Field, ...]:
    return (Field("sample_time", (), "s", "T_s, the period at which step() is called",
                  default=DEFAULT_SAMPLE_TIME),)


def _common_params_tail(n: int) -> tuple[Field, ...]:
    return (
        Field("torque_limit", (n,), "N m", "|tau_i| <= torque_limit_i; 0: no limit on that axis",
              default=(0.0,) * n),
        Field("q_ref0", (n,), "rad", "the reference at the first call when hold_initial is 0",
              default=(0.0,) * n),
        Field("hold_initial", (), "-", "1: the first call takes the measured angles as the "
              "reference (hold the line of sight the camera has when the loop starts); "
              "0: start from q_ref0", ctype="int", default=1),
        # The controller's notch on its torque command (_notch_lines); init() computes its
        # coefficients from these.
        Field("notch_frequency", (n,), "Hz", "centre of a notch on the torque command "
              "(bilinear, prewarped at 1/T_s; below 1/(2 T_s)); 0: none", default=(0.0,) * n),
        Field("notch_width", (n,), "-", "the notch's damping z (-3 dB at about f (1 +- z)), > 0",
              default=(0.5,) * n),
        Field("notch_depth", (n,), "-", "the notch's gain at its centre, 0 (full) to below 1",
              default=(0.1,) * n),
    )


def _notch_state(n: int) -> tuple[Field, ...]:
    return (
        Field("notch_b", (n, 3), "-", "the notch's numerator [b0, b1, b2] (init() from "
              "notch_frequency, notch_width, notch_depth and sample_time)"),
        Field("notch_a", (n, 2), "-", "its denominator [a1, a2] (a0 = 1)"),
        Field("notch_z", (n, 2), "N m", "its memory (transposed direct form II)"),
    )


def _reference_state(n: int) -> tuple[Field, ...]:
    return (
        Field("q_ref", (n,), "rad", "line-of-sight reference at the last sample, in [-pi, pi]"),
        Field("q_ref_carry", (n,), "rad", "compensation of the reference's sum (Kahan)"),
        Field("dq_ref", (n,), "rad/s", "reference rate at the last sample"),
        Field("started", (), "-", "0 until the first call of step()", ctype="int"),
    )


def _sliding_fields(n: int, defaults: dict, fuzzy: bool) -> tuple[Field, ...]:
    d = defaults
    v, m = (n,), (n, n)
    fields = [
        Field("c", v, "1/s", "sliding surface s = de + c e (Eq. 17)", default=d["c"]),
        Field("a", v, "N m s/rad", "linear gain of tau = -((a + sigma) s + f u_f) (Eq. 26)",
              default=d["a"]),
        Field("gamma", m, "1/(rad N m)", "adaptation df_ij/dt = gamma_ij s_i u_f,j "
              "(Eq. 28); 0: f stays at f0", default=d["gamma"]),
        Field("eta", v, "N m s^2/rad^3", "adaptation dsigma_i/dt = eta_i s_i^2 - leak_i "
              "sigma_i (Eq. 29); 0: sigma stays at sigma0", default=d["eta"]),
        Field("leak", v, "1/s", "leakage of sigma (0 in the paper)", default=d["leak"]),
    ]
    if fuzzy:
        fields.append(Field(
            "breakpoints", (n, N_BREAKPOINTS), "rad/s", "fuzzy sets on s, [a1..a7] per axis "
            "(Table 3): set k has feet a_k, a_(k+2) and peak a_(k+1); s is clamped to [a2, a6]",
            default=d["breakpoints"]))
        fields.append(Field("outputs", (n, N_SETS), "N m", "Phi of the five sets NB, NM, ZO, "
                            "PM, PB per axis (Table 3)", default=d["outputs"]))
    else:
        fields.append(Field("outputs", (n, N_SETS), "N m", "Phi per axis as in afsmc; only "
                            "the PB column is used: u_f = Phi_PB sign(s)", default=d["outputs"]))
    fields += [
        Field("f0", m, "-", "f at init (the paper gives none: identity), and where f leaks to",
              default=d["f0"]),
        Field("sigma0", v, "N m s/rad", "sigma at init", default=d["sigma0"]),
        # The robust modifications of the adaptation (derive.controllers.robust_rates).
        Field("f_leak", v, "1/s", "leakage of f towards f0: df_ij/dt -= f_leak_i (f_ij - f0_ij) "
              "(0: none, the paper)", default=d["f_leak"]),
        Field("e_mod", v, "1/rad", "e-modification: f_leak_i and leak_i each get "
              "e_mod_i |s_i| added (0: none)", default=d["e_mod"]),
        Field("f_bound", v, "-", "projection: |f_ij - f0_ij| <= f_bound_i (0: no bound)",
              default=d["f_bound"]),
        Field("sigma_max", v, "N m s/rad", "projection: sigma_i <= sigma_max_i (0: no bound)",
              default=d["sigma_max"]),
        Field("s_filter", v, "Hz", "corner of a first-order low-pass on s before the law "
              "(backward Euler over T_s); 0: none", default=(0.0,) * n),
    ]
    return tuple(fields)


def joint_law(law: LawSpec, n: int) -> LawSpec:
    """The three-axis ``law`` on n joints: the closed loop's embedding, in SymPy.

    For n < 3 the last axes are idle, as ``isp_codegen.closed_loop`` flies them (zero
    error, states and gains; f and gamma zero in their rows and columns; the idle
    breakpoints): their symbols are replaced by those values, which removes every
    term of the idle axes from the joints' rows exactly, and the inputs and outputs
    keep the joints' entries only (f, gamma and df as n x n row-major).
    """
    if n == LAW_AXES:
        return law
    if not 1 <= n < LAW_AXES:
        raise ValueError(f"a law on {n} joints: the laws have {LAW_AXES} axes")

    def kept(name: str, size: int) -> list[int]:
        if name in ("f", "f0", "gamma", "df"):       # 3 x 3 row-major
            return [LAW_AXES * i + j for i in range(n) for j in range(n)]
        width = size // LAW_AXES               # 1, or the rows of breakpoints and outputs
        return [width * i + k for i in range(n) for k in range(width)]

    idle: dict[sp.Symbol, sp.Expr] = {}
    inputs = []
    for name, symbols in law.inputs:
        keep = kept(name, len(symbols))
        for k, sym in enumerate(symbols):
            if k not in keep:
                idle[sym] = (sp.Integer(IDLE_BREAKPOINTS[k % N_BREAKPOINTS])
                             if name == "breakpoints" else sp.Integer(0))
        inputs.append((name, sp.Matrix([symbols[k] for k in keep])))
    outputs = [(name, sp.Matrix([expr[k].xreplace(idle) for k in kept(name, len(expr))]))
               for name, expr in law.outputs]
    return LawSpec(law.name, law.doc, tuple(inputs), tuple(outputs))


def embedded_controllers(n: int = LAW_AXES,
                         defaults: dict[str, dict[str, Any]] | None = None) -> list[Controller]:
    """The three controllers, their structs and their laws, for n joints.

    Parameters
    ----------
    n : the number of joints (2 or 3).
    defaults : per controller, the default of each law field (nested lists of
        numbers of the field's shape, joints in state order); None: the paper's
        (:func:`paper_defaults`, three joints).
    """
    defaults = paper_defaults() if defaults is None else defaults
    laws = {law.name: joint_law(law, n) for law in controller_laws()}
    v = (n,)
    sliding_state = (Field("sigma", v, "N m s/rad", "adaptive gain sigma (Eq. 29)"),
                     Field("f", (n, n), "-", "adaptive gains f_ij (Eq. 28)"),
                     Field("s_filtered", v, "rad/s", "s through s_filter at the last sample"),
                     *_notch_state(n))
    pid = defaults["pid"]
    return [
        Controller(
            "afsmc", "adaptive fuzzy sliding-mode controller (paper Eq. 16-29, 42; Table 3)",
            laws["afsmc_law"],
            _common_params_head() + _sliding_fields(n, defaults["afsmc"], True)
            + _common_params_tail(n),
            _reference_state(n) + sliding_state, (("dsigma", "sigma"), ("df", "f")), n),
        Controller(
            "pid", "PID controller tau = -(kp e + ki integral(e) dt + kd de) (paper Table 3)",
            laws["pid_law"],
            _common_params_head() + (
                Field("kp", v, "N m/rad", "proportional gain", default=pid["kp"]),
                Field("ki", v, "N m/(rad s)", "integral gain", default=pid["ki"]),
                Field("kd", v, "N m s/rad", "derivative gain", default=pid["kd"]),
                Field("derivative_filter", v, "Hz", "corner of a first-order low-pass on de "
                      "before kd (backward Euler over T_s); 0: none", default=(0.0,) * n),
            ) + _common_params_tail(n),
            _reference_state(n) + (Field("integral", v, "rad s", "integral of e"),
                                   Field("de_filtered", v, "rad/s",
                                         "de through derivative_filter at the last sample"),
                                   *_notch_state(n)),
            (("dintegral", "integral"),), n),
        Controller(
            "smc", "switching sliding-mode baseline, u_f = Phi_PB sign(s), adaptation off "
            "by default", laws["smc_law"],
            _common_params_head() + _sliding_fields(n, defaults["smc"], False)
            + _common_params_tail(n),
            _reference_state(n) + sliding_state, (("dsigma", "sigma"), ("df", "f")), n),
    ]


# --- Printing -----------------------------------------------------------------------

#: SymPy function -> the macro of the .c file (double or float variant).
_MATH_MACROS = {"sin": "ISP_SIN", "cos": "ISP_COS", "tan": "ISP_TAN", "Abs": "ISP_FABS",
                "sqrt": "ISP_SQRT", "exp": "ISP_EXP", "log": "ISP_LOG"}


class _Printer(C99CodePrinter):
    """C99 in ``isp_real``: symbols as struct members, literals cast, no ``pow``."""

    def __init__(self, names: dict[sp.Symbol, str]):
        super().__init__({"user_functions": dict(_MATH_MACROS, Min="isp_min", Max="isp_max")})
        self.names = names
        self.used: set[str] = set()

    def _print_Symbol(self, expr):
        return self.names.get(expr, expr.name)

    def _print_Float(self, flt):
        return f"ISP_R({float(flt)!r})"

    def _print_Rational(self, expr):
        return f"(ISP_R({int(expr.p)}) / ISP_R({int(expr.q)}))"

    def _print_Integer(self, expr):
        return str(int(expr))

    def _print_Pow(self, expr):
        base, exp = expr.base, expr.exp
        b = self.parenthesize(base, 60)  # above Mul: products need their parentheses
        if exp.is_Integer and 0 < int(exp) <= 4:
            return "(" + " * ".join([b] * int(exp)) + ")"
        if exp.is_Integer and -4 <= int(exp) < 0:
            return "(ISP_R(1) / (" + " * ".join([b] * -int(exp)) + "))"
        if exp == sp.Rational(1, 2):
            return f"ISP_SQRT({self._print(base)})"
        return f"ISP_POW({self._print(base)}, {self._print(exp)})"

    def _print_math_func(self, expr, nest=False, known=None):
        name = self.known_functions.get(expr.__class__.__name__)
        if name in ("isp_min", "isp_max"):
            self.used.add(name)
            args = [self._print(a) for a in expr.args]
            out = args[-1]
            for arg in reversed(args[:-1]):
                out = f"{name}({arg}, {out})"
            return out
        return super()._print_math_func(expr, nest=nest, known=known)

    _print_Min = _print_math_func
    _print_Max = _print_math_func

    def _print_sign(self, func):
        self.used.add("isp_sign")
        return f"isp_sign({self._print(func.args[0])})"


def _element(prefix: str, field_name: str, shape: tuple[int, ...], k: int) -> str:
    if len(shape) == 1:
        return f"{prefix}{field_name}[{k}]"
    cols = shape[1]
    return f"{prefix}{field_name}[{k // cols}][{k % cols}]"


def _cse_block(printer: _Printer, targets: list[tuple[str, sp.Expr]], indent: str = "  ") -> list[str]:
    """``const isp_real tN = ...;`` then ``target = ...;`` for each target."""
    exprs = [expr for _, expr in targets]
    replacements, reduced = sp.cse(exprs, symbols=sp.numbered_symbols("t"))
    lines = [f"{indent}const isp_real {printer._print(sym)} = {printer.doprint(value)};"
             for sym, value in replacements]
    lines += [f"{indent}{name} = {printer.doprint(value)};"
              for (name, _), value in zip(targets, reduced)]
    return lines


def _law_names(ctrl: Controller) -> dict[sp.Symbol, str]:
    """Each input symbol of the law -> its C expression."""
    state = {f.name: f for f in ctrl.state}
    params = {f.name: f for f in ctrl.params}
    names = {}
    for input_name, symbols in ctrl.law.inputs:
        if input_name in ("e", "de"):
            prefix, shape = "", (ctrl.n,)
        elif input_name in state:
            prefix, shape = "s->", state[input_name].shape
        elif input_name in params:
            prefix, shape = "p->", params[input_name].shape
        else:  # an input the law does not use (smc has no fuzzy sets): _law_function checks
            continue
        for k, sym in enumerate(symbols):
            names[sym] = _element(prefix, input_name, shape, k)
    return names


def _law_function(ctrl: Controller, printer: _Printer) -> list[str]:
    n = ctrl.n
    outputs = dict(ctrl.law.outputs)
    state = {f.name: f for f in ctrl.state}
    used_inputs = set()
    for name, _ in ctrl.integrated:
        used_inputs |= outputs[name].free_symbols
    used_inputs |= outputs["tau"].free_symbols
    missing = [name for name, syms in ctrl.law.inputs
               if name not in ("e", "de") and name not in {f.name for f in ctrl.params + ctrl.state}
               and any(s in used_inputs for s in syms)]
    if missing:
        raise KeyError(f"{ctrl.name}: law inputs without a field: {missing}")
    targets = [(f"tau[{i}]", outputs["tau"][i]) for i in range(n)]
    rate_args = []
    for rate, field_name in ctrl.integrated:
        shape = state[field_name].shape
        dims = "".join(f"[{d}]" for d in shape)
        rate_args.append(f"isp_real {rate}{dims}")
        targets += [(_element("", rate, shape, k), outputs[rate][k])
                    for k in range(state[field_name].size())]
    signature = (f"static void isp_{ctrl.name}_law(const isp_{ctrl.name}_params *p, "
                 f"const isp_{ctrl.name}_state *s,\n    const isp_real e[{n}], "
                 f"const isp_real de[{n}], isp_real tau[{n}], {', '.join(rate_args)})")
    body = _cse_block(printer, targets)
    uses_p = any("p->" in line for line in body)
    uses_s = any("s->" in line for line in body)
    unused = [f"(void){name};" for name, used in (("p", uses_p), ("s", uses_s)) if not used]
    doc = (f"/* {ctrl.law.name} of the derivation: the torque tau [N m] and the rates of the "
           f"adaptive states,\n * at the errors e [rad] and de [rad/s]. */")
    return [doc, signature + " {", *(["  " + " ".join(unused)] if unused else []), *body, "}"]


def _held(gimbal: EmbeddedGimbal) -> str:
    """What the line-of-sight rates keep inertially still, in words."""
    camera = gimbal.joints[0]
    if gimbal.stabilize == "attitude":
        return f"the camera's attitude (the {camera} body)"
    return f"the line of sight, {gimbal.los_axis} of the {camera} body (the camera may turn about it)"


def _reference_rate_function(ctrl: Controller, gimbal: EmbeddedGimbal, los_dq: sp.Matrix,
                             q_syms, w_syms, printer: _Printer) -> list[str]:
    n = ctrl.n
    names = {sym: f"q_ref[{k}]" for k, sym in enumerate(q_syms)}
    names.update({sym: f"w[{k}]" for k, sym in enumerate(w_syms)})
    printer.names = names
    body = _cse_block(printer, [(f"dq_ref[{i}]", los_dq[i]) for i in range(n)])
    return [
        "/* Joint rates [rad/s] that keep, inertially still,",
        f" * {_held(gimbal)},",
        " * at the reference q_ref [rad] on a base turning at w = [p, q, r] in B [rad/s]: the dq",
        " * output of the gimbal's generated los_rates. Defined away from gimbal lock (where the",
        " * joints cannot turn the camera about some held axis). */",
        f"static void isp_{ctrl.name}_reference_rate(const isp_real q_ref[{n}], "
        f"const isp_real w[3], isp_real dq_ref[{n}]) {{",
        *body, "}"]


# --- The files ----------------------------------------------------------------------

def _struct(ctrl: Controller, kind: str, fields: tuple[Field, ...]) -> list[str]:
    width = max(len(f.declaration()) for f in fields)
    lines = ["typedef struct {"]
    for f in fields:
        lines.append(f"  {f.declaration():<{width}}  /* [{f.unit}] {f.doc} */")
    lines.append(f"}} isp_{ctrl.name}_{kind};")
    return lines


_SIGNATURES = {
    "default_params": "void isp_{c}_default_params(isp_{c}_params *p)",
    "init": "void isp_{c}_init(isp_{c}_state *s, const isp_{c}_params *p)",
    "set_reference": "void isp_{c}_set_reference(isp_{c}_state *s, const isp_real q_ref[{n}])",
    "step": ("void isp_{c}_step(isp_{c}_state *s, const isp_{c}_params *p, const isp_real q[{n}],\n"
             "    const isp_real dq[{n}], const isp_real w[3], isp_real tau[{n}])"),
}


def default_params_line(controller: str) -> str:
    """The line that opens ``isp_<ctrl>_default_params`` in the .c (the run time rewrites
    the function's body, up to the next line ``}``, to write a config's values)."""
    return _SIGNATURES["default_params"].format(c=controller) + " {"


_USAGE = """\
 * Usage, once per sample period T_s = p.sample_time (a timer interrupt, say):
 *
 *   isp_{c}_params p;
 *   isp_{c}_state s;
 *   isp_{c}_default_params(&p);          (the defaults of isp_{c}.c; change fields after it)
 *   p.sample_time = 1e-4;                 [s]
 *   isp_{c}_init(&s, &p);
 *   every T_s:  isp_{c}_step(&s, &p, q, dq, w, tau);
 *
 * Inputs, every per-joint vector of {n} in the gimbal's state order [{order}]
 * (from the camera inward; index ISP_{C}_JOINT_<NAME> below):
 *   q   joint angles from the encoders [rad]: 0 where every gimbal frame coincides with the
 *       base's, positive as right-handed turns about the joint axes:
{axes}
 *   dq  joint rates [rad/s], same order and signs (a motor speed estimate, or the
 *       difference of the encoder angles over T_s);
 *   w   base rates [p, q, r] [rad/s] from a rate gyro fixed to the base, in the base frame B
 *       (x forward, y to starboard, z down).
 * Output:
 *   tau motor torques [N m]: tau[i] acts on joint i about its axis, positive in the
 *       direction of positive q[i]; limited to +-p.torque_limit[i] when that is > 0.
 * The controller holds the line-of-sight reference itself (integrating the base rates), so
 * nothing else is needed; isp_{c}_set_reference re-points it.
 * Held inertially still: {held}.
 * No heap, no globals, only <math.h>; isp_real is double, or float with -DISP_REAL_FLOAT.
 * Do not compile with -ffast-math (it removes the compensated sum of the reference)."""


def _banner(lines: list[str]) -> str:
    return "/*\n" + "".join(f" * {line}\n" for line in lines) + " */\n"


def _joint_lines(gimbal: EmbeddedGimbal) -> list[str]:
    width = max(len(name) for name in gimbal.joints)
    out = []
    for k, (name, axis, parent) in enumerate(zip(gimbal.joints, gimbal.axes, gimbal.parents)):
        where = "the base B" if parent == "base" else f"the {parent} body"
        out.append(f" *         q[{k}] {name:<{width}}  about {axis} of {where}")
    return out


def header_text(ctrl: Controller, gimbal: EmbeddedGimbal = PAPER_GIMBAL,
                banner: list[str] | None = None) -> str:
    """``isp_<ctrl>.h`` for this gimbal."""
    c, guard = ctrl.name, f"ISP_{ctrl.name.upper()}_H"
    if gimbal.n != ctrl.n:
        raise ValueError(f"{gimbal.name} has {gimbal.n} joints, the controller {ctrl.n}")
    chain = " -> ".join(reversed(gimbal.joints))
    kind = {2: "two", 3: "three"}.get(gimbal.n, str(gimbal.n))
    macro = f"ISP_{c.upper()}"
    joint_macros = [f"#define {macro}_N_JOINTS {gimbal.n}"]
    width = max(len(name) for name in gimbal.joints)
    for k, (name, axis) in enumerate(zip(gimbal.joints, gimbal.axes)):
        joint_macros.append(f"#define {macro}_JOINT_{name.upper():<{width}} {k}  "
                            f"/* q[{k}], tau[{k}]: {name}, about {axis} */")
    lines = [
        f"/* isp_{c}: the {ctrl.title},",
        f" * for the {kind}-axis gimbal {gimbal.name!r}: {chain} from the base outward,",
        f" * the camera on the {gimbal.joints[0]} body.",
        " *",
        _USAGE.format(c=c, C=c.upper(), n=gimbal.n, order=", ".join(gimbal.joints),
                      axes="\n".join(_joint_lines(gimbal)), held=_held(gimbal)),
        " */",
        f"#ifndef {guard}", f"#define {guard}", "",
        "/* One definition for every controller's header. */",
        "#ifndef ISP_REAL_DEFINED", "#define ISP_REAL_DEFINED", "#ifdef ISP_REAL_FLOAT",
        "typedef float isp_real;", "#else", "typedef double isp_real;", "#endif", "#endif", "",
        "/* The joints: their number, and each one's index in q, dq, tau and every per-joint",
        " * field of the structs (state order, from the camera inward). */",
        *joint_macros, "",
        "#ifdef __cplusplus", 'extern "C" {', "#endif", "",
        "/* Parameters: set once, read by step(). */",
        *_struct(ctrl, "params", ctrl.params), "",
        "/* State: written by init() and step() only. */",
        *_struct(ctrl, "state", ctrl.state), "",
        f"/* Fill p with the defaults written in isp_{c}.c (the gains, T_s, no torque limit,",
        " * hold_initial = 1; the comment there says where they come from). */",
        _SIGNATURES["default_params"].format(c=c) + ";",
        "/* Reset s: adaptive states to their initial values; the next step() starts the reference. */",
        _SIGNATURES["init"].format(c=c) + ";",
        "/* Re-point: hold the line of sight of these angles q_ref [rad] from now on. */",
        _SIGNATURES["set_reference"].format(c=c, n=gimbal.n) + ";",
        "/* One sample: measurements in, torques tau [N m] out (see above). */",
        _SIGNATURES["step"].format(c=c, n=gimbal.n) + ";", "",
        "#ifdef __cplusplus", "}", "#endif", "", f"#endif /* {guard} */", ""]
    return _banner(banner if banner is not None else banner_lines()) + "\n".join(lines)


_MACROS = r"""#include <math.h>

/* Literals and math functions in the precision of isp_real: a float build never
 * promotes to double (no soft-float double on a single-precision FPU). */
#define ISP_R(x) ((isp_real)(x))
#ifdef ISP_REAL_FLOAT
#define ISP_SIN sinf
#define ISP_COS cosf
#define ISP_TAN tanf
#define ISP_FABS fabsf
#define ISP_SQRT sqrtf
#define ISP_FLOOR floorf
#else
#define ISP_SIN sin
#define ISP_COS cos
#define ISP_TAN tan
#define ISP_FABS fabs
#define ISP_SQRT sqrt
#define ISP_FLOOR floor
#endif
#define ISP_PI ISP_R(3.14159265358979323846)
#define ISP_TWO_PI ISP_R(6.28318530717958647692)
"""

_HELPERS = {
    "isp_min": "static isp_real isp_min(isp_real a, isp_real b) { return a < b ? a : b; }",
    "isp_max": "static isp_real isp_max(isp_real a, isp_real b) { return a > b ? a : b; }",
    "isp_sign": "static isp_real isp_sign(isp_real x) { return ISP_R((x > 0) - (x < 0)); }",
}


def default_lines(params: list[tuple[str, tuple[int, ...], str, Any]], note: str) -> list[str]:
    """The body of ``isp_<ctrl>_default_params``: a comment, then one line per value.

    Parameters
    ----------
    params : (name, shape, ctype, value) of each parameter field, in declaration order;
        value nested lists of numbers of that shape.
    note : where the values come from (one line).

    The run time writes the same lines for a config's values (``isp embed --config``):
    it formats them as this function does.
    """
    lines = note_lines(note)
    for name, shape, ctype, value in params:
        if not shape:
            lines.append(f"  p->{name} = {int(value)!r};" if ctype == "int"
                         else f"  p->{name} = ISP_R({float(value)!r});")
            continue
        flat = _flatten(value)
        size = 1
        for d in shape:
            size *= d
        if len(flat) != size:
            raise ValueError(f"default of {name}: {len(flat)} values for the shape {shape}")
        for k, v in enumerate(flat):
            lines.append(f"  {_element('p->', name, shape, k)} = ISP_R({float(v)!r});")
    return lines


def note_lines(note: str) -> list[str]:
    """The comment that opens ``default_params``: where its values come from, wrapped."""
    text = textwrap.wrap(f"Defaults: {note.replace('*/', '* /')}.", 88)
    lines = [f"  /* {text[0]}", *(f"   * {line}" for line in text[1:])]
    lines[-1] += " */"
    return lines


def _flatten(value) -> list:
    if isinstance(value, (tuple, list)):
        return [x for v in value for x in _flatten(v)]
    return [value]


def source_text(ctrl: Controller, los_dq: sp.Matrix, q_syms, w_syms,
                gimbal: EmbeddedGimbal = PAPER_GIMBAL, banner: list[str] | None = None,
                defaults_note: str = PAPER_DEFAULTS_NOTE) -> str:
    """``isp_<ctrl>.c``: the law, the reference rates ``los_dq`` (in ``q_syms``, state order,
    and ``w_syms``, the base rates), the defaults and the discrete rules."""
    c, n = ctrl.name, ctrl.n
    printer = _Printer(_law_names(ctrl))
    law = _law_function(ctrl, printer)
    reference = _reference_rate_function(ctrl, gimbal, los_dq, q_syms, w_syms, printer)
    helpers = [_HELPERS[name] for name in ("isp_min", "isp_max", "isp_sign") if name in printer.used]
    state = {f.name: f for f in ctrl.state}
    init_states = []
    for _rate, field_name in ctrl.integrated:
        f = state[field_name]
        initial = {"sigma": "sigma0", "f": "f0"}.get(field_name)  # the integral starts at 0
        for k in range(f.size()):
            source = _element("p->", initial, f.shape, k) if initial else "ISP_R(0)"
            init_states.append(f"  {_element('s->', field_name, f.shape, k)} = {source};")
    updates = []
    for rate, field_name in ctrl.integrated:
        f = state[field_name]
        for k in range(f.size()):
            updates.append(f"  {_element('s->', field_name, f.shape, k)} += "
                           f"p->sample_time * {_element('', rate, f.shape, k)};")
    # The controller's filters (off at 0): PID's on de, the sliding laws' on s.
    filtered = next(((field, name) for field, name in (("derivative_filter", "de_filtered"),
                                                        ("s_filter", "s_filtered"))
                     if any(f.name == field for f in ctrl.params)), None)
    if filtered is not None:
        init_states.append(f"  for (i = 0; i < {n}; ++i) s->{filtered[1]}[i] = ISP_R(0);")
    filter_lines = [] if filtered is None else _filter_lines(filtered[0], filtered[1], n)
    notched = any(f.name == "notch_frequency" for f in ctrl.params)
    if notched:
        init_states += _notch_init_lines(n)
    rate_decls = " ".join(f"isp_real {rate}{''.join(f'[{d}]' for d in state[fn].shape)};"
                          for rate, fn in ctrl.integrated)
    rate_args = ", ".join(rate for rate, _ in ctrl.integrated)
    defaults = default_lines([(f.name, f.shape, f.ctype, f.default) for f in ctrl.params],
                             defaults_note)
    lines = [
        f'#include "isp_{c}.h"', "", _MACROS,
        *helpers, "",
        "/* x wrapped into [-pi, pi]; an angle already there is returned unchanged, bit for bit. */",
        f"static isp_real isp_{c}_wrap(isp_real x) {{",
        "  if (x > ISP_PI || x < -ISP_PI) x -= ISP_TWO_PI * ISP_FLOOR(x / ISP_TWO_PI + ISP_R(0.5));",
        "  return x;", "}", "",
        *reference, "", *law, "",
        default_params_line(c), *defaults, "}", "",
        _SIGNATURES["init"].format(c=c) + " {", "  int i;",
        f"  for (i = 0; i < {n}; ++i) {{",
        "    s->q_ref[i] = p->q_ref0[i];", "    s->q_ref_carry[i] = ISP_R(0);",
        "    s->dq_ref[i] = ISP_R(0);", "  }",
        "  s->started = 0;", *init_states, "}", "",
        _SIGNATURES["set_reference"].format(c=c, n=n) + " {", "  int i;",
        f"  for (i = 0; i < {n}; ++i) {{",
        f"    s->q_ref[i] = isp_{c}_wrap(q_ref[i]);", "    s->q_ref_carry[i] = ISP_R(0);", "  }",
        "}", "",
        "/* The reference at this sample: the measured angles or q_ref0 at the first call, then",
        " * Heun's rule over T_s on the line-of-sight rates (see the module's documentation). */",
        f"static void isp_{c}_advance_reference(isp_{c}_state *s, const isp_{c}_params *p,",
        f"    const isp_real q[{n}], const isp_real w[3]) {{",
        f"  isp_real q_pred[{n}], dq_pred[{n}];",
        "  int i;",
        "  if (!s->started) {",
        f"    for (i = 0; i < {n}; ++i) {{",
        f"      if (p->hold_initial) s->q_ref[i] = isp_{c}_wrap(q[i]);",
        "    }",
        "    s->started = 1;",
        "  } else {",
        f"    for (i = 0; i < {n}; ++i) q_pred[i] = s->q_ref[i] + p->sample_time * s->dq_ref[i];",
        f"    isp_{c}_reference_rate(q_pred, w, dq_pred);",
        f"    for (i = 0; i < {n}; ++i) {{",
        "      /* Kahan: carry what q_ref + increment loses to rounding into the next sample. */",
        "      const isp_real increment = ISP_R(0.5) * p->sample_time * (s->dq_ref[i] + dq_pred[i]);",
        "      const isp_real y = increment - s->q_ref_carry[i];",
        "      const isp_real sum = s->q_ref[i] + y;",
        "      s->q_ref_carry[i] = (sum - s->q_ref[i]) - y;",
        f"      s->q_ref[i] = isp_{c}_wrap(sum);",
        "    }",
        "  }",
        f"  isp_{c}_reference_rate(s->q_ref, w, s->dq_ref);",
        "}", "",
        _SIGNATURES["step"].format(c=c, n=n) + " {",
        f"  isp_real e[{n}], de[{n}]; {rate_decls}",
        *(["  const int first = !s->started;"] if filtered is not None or notched else []),
        "  int i;",
        f"  isp_{c}_advance_reference(s, p, q, w);",
        f"  for (i = 0; i < {n}; ++i) {{",
        f"    e[i] = isp_{c}_wrap(q[i] - s->q_ref[i]);",
        "    de[i] = dq[i] - s->dq_ref[i];",
        *filter_lines,
        "  }",
        f"  isp_{c}_law(p, s, e, de, tau, {rate_args});",
        *(_notch_lines(n) if notched else []),
        f"  for (i = 0; i < {n}; ++i) {{",
        "    const isp_real limit = p->torque_limit[i];",
        "    if (limit > 0) tau[i] = tau[i] > limit ? limit : (tau[i] < -limit ? -limit : tau[i]);",
        "  }",
        "  /* Forward Euler over T_s, as the simulator's sampled controller. */",
        *updates,
        "}", ""]
    return _banner(banner if banner is not None else banner_lines()) + "\n".join(lines)


def _filter_lines(field: str, state: str, n: int) -> list[str]:
    """The step's first-order low-pass, inside its loop over the joints: y' = w_c (x - y),
    w_c = 2 pi f, by backward Euler over T_s (y += a (x - y), a = w_c T_s / (1 + w_c T_s):
    stable and unity at DC for any T_s), started on x at the first call. PID's filters de
    (x = de); the sliding laws' filter s = de + c e, handed to the law as
    de = s_filtered - c e (the law reads de only through s). Off at f = 0: de as it was."""
    x = "de[i]" if field == "derivative_filter" else "de[i] + p->c[i] * e[i]"
    back = "s->de_filtered[i]" if field == "derivative_filter" \
        else "s->s_filtered[i] - p->c[i] * e[i]"
    return [
        f"    if (p->{field}[i] > 0) {{",
        f"      const isp_real x = {x};",
        "      if (first) {",
        f"        s->{state}[i] = x;",
        "      } else {",
        f"        const isp_real wt = ISP_TWO_PI * p->{field}[i] * p->sample_time;",
        f"        s->{state}[i] += wt / (ISP_R(1) + wt) * (x - s->{state}[i]);",
        "      }",
        f"      de[i] = {back};",
        "    }"]


def _notch_init_lines(n: int) -> list[str]:
    """init()'s coefficients of the notch on the torque command: the analog notch
    (s^2 + 2 d z w_n s + w_n^2) / (s^2 + 2 z w_n s + w_n^2) by the bilinear transform,
    w_n prewarped at T_s (W = tan(pi f T_s)), so that its gain at f is d exactly. The
    lines are ``isp_codegen/board/filters.py``'s, which the laws written in Python share
    (a leaf of the run time, as ``isp_codegen.controllers`` is). Off (f = 0): the
    identity, never used."""
    return c_init_lines(n)


def _notch_lines(n: int) -> list[str]:
    """The step's notch on the law's torque, before the limit (``filters.c_step_lines``):
    on each joint the biquad in transposed direct form II, started in steady state on
    the first command. Off at notch_frequency = 0: tau as it was."""
    return c_step_lines(n)


def manifest(controllers: list[Controller]) -> dict:
    """Every field of every struct, in declaration order, for the tools that fill them."""
    def describe(f: Field) -> dict:
        out = {"name": f.name, "shape": list(f.shape), "ctype": f.ctype, "unit": f.unit,
               "doc": f.doc}
        if f.default is not None:
            out["default"] = f.default if not f.shape else _nested(f.default)
        return out

    return {c.name: {"title": c.title, "law": c.law.name,
                     "params": [describe(f) for f in c.params],
                     "state": [describe(f) for f in c.state]} for c in controllers}


def _nested(value):
    return [_nested(v) for v in value] if isinstance(value, (tuple, list)) else value


def write_embedded(folder: Path, los_dq: sp.Matrix, q_syms, w_syms,
                   gimbal: EmbeddedGimbal = PAPER_GIMBAL,
                   defaults: dict[str, dict[str, Any]] | None = None,
                   banner: list[str] | None = None, stamp: str | None = None,
                   defaults_note: str = PAPER_DEFAULTS_NOTE) -> list[Path]:
    """Write isp_<ctrl>.h/.c for every controller and the manifest into ``folder``.

    Parameters
    ----------
    folder : created if needed.
    los_dq : the line-of-sight joint rates [rad/s], n rows, state order.
    q_syms, w_syms : their joint-angle symbols (state order) and base-rate symbols [p, q, r].
    gimbal : the joints the header names (default: the paper's).
    defaults : per controller, its law fields' defaults (default: the paper's Table 3).
    banner, stamp : the files' banner lines and the manifest's stamp (default: derive/'s).
    defaults_note : where the defaults come from, for the comment of default_params.
    """
    folder.mkdir(parents=True, exist_ok=True)
    controllers = embedded_controllers(gimbal.n, defaults)
    banner = banner if banner is not None else banner_lines()
    written = []
    for ctrl in controllers:
        for suffix, text in ((".h", header_text(ctrl, gimbal, banner)),
                             (".c", source_text(ctrl, los_dq, q_syms, w_syms, gimbal, banner,
                                                defaults_note))):
            path = folder / f"isp_{ctrl.name}{suffix}"
            path.write_text(text)
            written.append(path)
    doc = {"banner": banner, "stamp": stamp if stamp is not None else source_stamp(),
           "gimbal": gimbal.to_dict(), "controllers": manifest(controllers)}
    path = folder / MANIFEST
    path.write_text(json.dumps(doc, indent=1) + "\n")
    return written + [path]


# --- Any gimbal ---------------------------------------------------------------------

def _cramer(a: sp.Matrix, b: sp.Matrix) -> sp.Matrix:
    """a^-1 b for a 2 x 2 or 3 x 3 matrix by Cramer's rule, the formula of
    ``gimbal.functions.solve_small`` (what the gimbal's generated los_rates evaluates)."""
    n = a.rows
    if n == 2:
        det = a[0, 0] * a[1, 1] - a[0, 1] * a[1, 0]
        return sp.Matrix([b[0] * a[1, 1] - a[0, 1] * b[1], a[0, 0] * b[1] - b[0] * a[1, 0]]) / det
    if n == 3:
        def det3(c0, c1, c2):
            return c0.dot(c1.cross(c2))
        cols = [a[:, k] for k in range(3)]
        det = det3(*cols)
        return sp.Matrix([det3(*[b if j == k else cols[j] for j in range(3)])
                          for k in range(3)]) / det
    raise ValueError(f"Cramer's rule here takes 2 x 2 or 3 x 3, got {n} x {n}")


def gimbal_reference_rates(description: dict[str, Any]) -> tuple[sp.Matrix, list, list]:
    """The line-of-sight joint rates of a gimbal: dq = -(S J)^-1 S b (``gimbal.los``).

    Returns
    -------
    (dq, q, w)
        dq [rad/s], n rows in state order; the joint-angle symbols (state order) and the
        base rates [p, q, r] in B it is written in.
    """
    from .gimbal.chain import make_chain
    from .gimbal.kinematics import derive_kinematics
    from .gimbal.los import derive_line_of_sight

    chain = make_chain(description)
    los = derive_line_of_sight(chain, derive_kinematics(chain))
    return -_cramer(los.jacobian, los.rate_offset), list(chain.vector("q")), list(chain.w)


def gimbal_embedded_sources() -> list[Path]:
    """The modules a gimbal's embedded files are written from."""
    gimbal_dir = DERIVE_DIR / "gimbal"
    names = {"embedded.py", "controllers.py", "stamp.py"}
    return sorted([*gimbal_dir.glob("*.py"), *(DERIVE_DIR / name for name in names)],
                  key=source_name)


def gimbal_embedded_stamp(description: dict[str, Any], defaults: dict[str, Any]) -> str:
    """SHA-256 of the description, the defaults, the sources and the SymPy/CasADi versions."""
    digest = hashlib.sha256(f"sympy {sp.__version__} casadi {ca.__version__}\n".encode())
    digest.update(json.dumps(description, sort_keys=True).encode() + b"\0")
    digest.update(json.dumps(defaults, sort_keys=True).encode() + b"\0")
    for path in gimbal_embedded_sources():
        digest.update(source_name(path).encode() + b"\0" + path.read_bytes() + b"\0")
    return digest.hexdigest()


def gimbal_banner_lines(description: dict[str, Any], defaults: dict[str, Any], source: str,
                        regenerate: str) -> list[str]:
    """What wrote a gimbal's embedded files, from what, and how to regenerate them."""
    sources = ", ".join(f"derive/{source_name(p)}" for p in gimbal_embedded_sources())
    return [
        f"Generated by `isp derive` (isp_codegen derive/embedded.py) for the gimbal "
        f"{description['name']!r} from {source}. Do not edit: run `{regenerate}`.",
        f"Sources: {source}, {sources}; the default gains of the run time's "
        f"GimbalModel.law_defaults()",
        f"SymPy {sp.__version__}, CasADi {ca.__version__}; "
        f"stamp {gimbal_embedded_stamp(description, defaults)[:16]}",
    ]


def gimbal_defaults_note(description: dict[str, Any]) -> str:
    return (f"the gimbal's default gains (GimbalModel.law_defaults(): `isp config --gimbal "
            f"{description['name']}` prints them), T_s = {DEFAULT_SAMPLE_TIME:g} s, no torque "
            "limit, hold_initial = 1")


def write_gimbal_embedded_files(description: dict[str, Any], defaults: dict[str, Any],
                                folder: Path, source: str,
                                regenerate: str = "make derive") -> list[Path]:
    """Derive a gimbal's embedded controllers and write them into ``folder``.

    Parameters
    ----------
    description : ``GimbalDescription.to_dict()``.
    defaults : per controller (``afsmc``, ``pid``, ``smc``), the default of each law
        field of the C (``c``, ``a``, ``gamma``, ``eta``, ``leak``, ``breakpoints``,
        ``outputs``, ``f0``, ``sigma0``; ``kp``, ``ki``, ``kd``) as nested lists for
        the gimbal's joints in state order (the run time's law_defaults()).
    source : the gimbal file, as the banner names it.
    regenerate : the command the banner tells a reader to run instead of editing.
    """
    dq, q, w = gimbal_reference_rates(description)
    return write_embedded(
        folder, dq, q, w, EmbeddedGimbal.from_description(description), defaults,
        gimbal_banner_lines(description, defaults, source, regenerate),
        gimbal_embedded_stamp(description, defaults), gimbal_defaults_note(description))


def write_gimbal_embedded(description: dict[str, Any], defaults: dict[str, Any], folder: Path,
                          source: str, regenerate: str = "make derive") -> list[Path]:
    """As :func:`write_gimbal_embedded_files`, all at once into ``folder`` (created).

    Written into a temporary sibling folder first and moved into place only when all
    of it succeeded, so a failure leaves ``folder`` as it was.
    """
    folder.mkdir(parents=True, exist_ok=True)
    with tempfile.TemporaryDirectory(dir=folder.parent, prefix=f".{folder.name}-") as tmp:
        written = []
        for path in write_gimbal_embedded_files(description, defaults, Path(tmp), source,
                                                regenerate):
            os.replace(path, folder / path.name)
            written.append(folder / path.name)
    return written


def is_fresh_gimbal_embedded(description: dict[str, Any], defaults: dict[str, Any],
                             folder: Path) -> bool:
    """True when ``folder`` holds these files for the current sources and defaults."""
    try:
        doc = json.loads((folder / MANIFEST).read_text())
    except (OSError, ValueError):
        return False
    return doc.get("stamp") == gimbal_embedded_stamp(description, defaults)


def diff_gimbal_embedded(description: dict[str, Any], defaults: dict[str, Any],
                         committed: Path, source: str, regenerate: str = "make derive") -> str:
    """Regenerate into a temporary folder; a unified diff against ``committed`` ('' if equal)."""
    from .gimbal.export import folder_diff

    with tempfile.TemporaryDirectory() as tmp:
        fresh = Path(tmp)
        write_gimbal_embedded_files(description, defaults, fresh, source, regenerate)
        return folder_diff(committed, fresh)
