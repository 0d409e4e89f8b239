"""Standalone C of the controllers, for a gimbal's motor-control processor.

For each controller (``afsmc``, ``pid``, ``smc``) this writes ``isp_<ctrl>.h`` and
``isp_<ctrl>.c`` (the contract's "Embedded controllers") and one manifest,
``embedded.json``, that lists every field of the structs for the tools that fill
them (the simulator's hardware-in-the-loop runner).

The C is printed from the same SymPy expressions as the simulated controllers:
the laws of ``controllers.controller_laws()`` and the line-of-sight rates of
``los.derive_los_rates`` (the ``dq`` output of the generated ``los_rates``),
through SymPy's C99 printer after common-subexpression elimination. Only
``<math.h>``; no heap, no globals (nothing but ``static`` functions and
macros); ``isp_real`` is double, or float with ``-DISP_REAL_FLOAT`` (every
literal is cast to it and the math functions take their ``f`` variants, so a
float build does no double arithmetic).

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
2. Errors e = wrap(q[k] - q_ref[k]), de = dq[k] - dq_ref[k].
3. Law (Eq. 16-29, 42 or the PID): the torque, limited to +-torque_limit, and
   the rates of the adaptive states.
4. Adaptive states by forward Euler over T_s, as the simulator's sampled
   controller does: sigma += T_s dsigma, f += T_s df (integral += T_s e).

The laws need the reference's rate only, which depends on q_ref and w; its
acceleration (which needs dw, the derivative of the base rates) enters neither
law, so the board needs no derivative of its gyro.
"""
from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path

import sympy as sp
from sympy.printing.c import C99CodePrinter

from .controllers import N_BREAKPOINTS, N_SETS, LawSpec, controller_laws
from .stamp import banner_lines, source_stamp

CONTROLLERS = ("afsmc", "pid", "smc")
#: Subfolder of generated/ that holds the files, and the manifest's name.
EMBEDDED_DIR = "embedded"
MANIFEST = "embedded.json"

# The paper's Table 3 and the project's other defaults, repeated because derive/
# does not import the run-time package (isp_codegen.params holds the same values;
# a test compares them).
TABLE3_SLIDING = {
    "c": (10.0, 30.0, 10.0),
    "a": (1.0, 3.0, 1.0),
    "gamma": ((10.0, 0.0, 1.0), (0.0, 10.0, 0.0), (1.0, 0.0, 10.0)),
    "eta": (16.0, 16.0, 16.0),
    "leak": (0.0, 0.0, 0.0),
    "breakpoints": ((-0.5, -0.2, -0.1, 0.0, 0.1, 0.2, 0.5),
                    (-1.0, -0.6, -0.5, 0.0, 0.5, 0.6, 1.0),
                    (-7.0, -3.0, -1.0, 0.0, 1.0, 3.0, 7.0)),
    "outputs": ((-1.0, -0.5, 0.0, 0.5, 1.0),
                (-3.0, -1.5, 0.0, 1.5, 3.0),
                (-1.0, -0.5, 0.0, 0.5, 1.0)),
    "f0": ((1.0, 0.0, 0.0), (0.0, 1.0, 0.0), (0.0, 0.0, 1.0)),
    "sigma0": (0.0, 0.0, 0.0),
}
#: The smc baseline: the same law with adaptation off (see isp_codegen.params).
SMC_DEFAULTS = dict(TABLE3_SLIDING, gamma=((0.0,) * 3,) * 3, eta=(0.0, 0.0, 0.0))
TABLE3_PID = {"kp": (6.0, 6.0, 8.0), "ki": (20.0, 6.0, 20.0), "kd": (2.0, 2.0, 2.0)}
#: 10 kHz: the simulator's step. The paper gives no sample rate; its gains put
#: closed-loop poles near 5000 rad/s, which need a period well below 1/5000 s
#: (see the README for the slowest rate at which each controller still holds).
DEFAULT_SAMPLE_TIME = 1e-4


@dataclass(frozen=True)
class Field:
    """One member of a parameter or state struct."""

    name: str
    shape: tuple[int, ...]     # () scalar, (3,), (3, 3), ...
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
    """What one embedded controller is made of."""

    name: str
    title: str
    law: LawSpec
    params: tuple[Field, ...]
    state: tuple[Field, ...]
    #: (law output, state field) pairs advanced by forward Euler over T_s
    integrated: tuple[tuple[str, str], ...]


_V3 = (3,)
_M33 = (3, 3)


def _common_params_head() -> tuple[Field, ...]:
    return (Field("sample_time", (), "s", "T_s, the period at which step() is called",
                  default=DEFAULT_SAMPLE_TIME),)


def _common_params_tail() -> tuple[Field, ...]:
    return (
        Field("torque_limit", _V3, "N m", "|tau_i| <= torque_limit_i; 0: no limit on that axis",
              default=(0.0, 0.0, 0.0)),
        Field("q_ref0", _V3, "rad", "the reference at the first call when hold_initial is 0",
              default=(0.0, 0.0, 0.0)),
        Field("hold_initial", (), "-", "1: the first call takes the measured angles as the "
              "reference (hold the line of sight the camera has when the loop starts); "
              "0: start from q_ref0", ctype="int", default=1),
    )


def _reference_state() -> tuple[Field, ...]:
    return (
        Field("q_ref", _V3, "rad", "line-of-sight reference at the last sample, in [-pi, pi]"),
        Field("q_ref_carry", _V3, "rad", "compensation of the reference's sum (Kahan)"),
        Field("dq_ref", _V3, "rad/s", "reference rate at the last sample"),
        Field("started", (), "-", "0 until the first call of step()", ctype="int"),
    )


def _sliding_fields(defaults: dict, fuzzy: bool) -> tuple[Field, ...]:
    d = defaults
    fields = [
        Field("c", _V3, "1/s", "sliding surface s = de + c e (Eq. 17)", default=d["c"]),
        Field("a", _V3, "N m s/rad", "linear gain of tau = -((a + sigma) s + f u_f) (Eq. 26)",
              default=d["a"]),
        Field("gamma", _M33, "1/(rad N m)", "adaptation df_ij/dt = gamma_ij s_i u_f,j "
              "(Eq. 28); 0: f stays at f0", default=d["gamma"]),
        Field("eta", _V3, "N m s^2/rad^3", "adaptation dsigma_i/dt = eta_i s_i^2 - leak_i "
              "sigma_i (Eq. 29); 0: sigma stays at sigma0", default=d["eta"]),
        Field("leak", _V3, "1/s", "leakage of sigma (0 in the paper)", default=d["leak"]),
    ]
    if fuzzy:
        fields.append(Field(
            "breakpoints", (3, N_BREAKPOINTS), "rad/s", "fuzzy sets on s, [a1..a7] per axis "
            "(Table 3): set k has feet a_k, a_(k+2) and peak a_(k+1); s is clamped to [a2, a6]",
            default=d["breakpoints"]))
        fields.append(Field("outputs", (3, N_SETS), "N m", "Phi of the five sets NB, NM, ZO, "
                            "PM, PB per axis (Table 3)", default=d["outputs"]))
    else:
        fields.append(Field("outputs", (3, N_SETS), "N m", "Phi per axis as in afsmc; only "
                            "the PB column is used: u_f = Phi_PB sign(s)", default=d["outputs"]))
    fields += [
        Field("f0", _M33, "-", "f at init (the paper gives none: identity)", default=d["f0"]),
        Field("sigma0", _V3, "N m s/rad", "sigma at init", default=d["sigma0"]),
    ]
    return tuple(fields)


def embedded_controllers() -> list[Controller]:
    """The three controllers, their structs and their laws."""
    laws = {law.name: law for law in controller_laws()}
    sliding_state = (Field("sigma", _V3, "N m s/rad", "adaptive gain sigma (Eq. 29)"),
                     Field("f", _M33, "-", "adaptive gains f_ij (Eq. 28)"))
    return [
        Controller(
            "afsmc", "adaptive fuzzy sliding-mode controller (paper Eq. 16-29, 42; Table 3)",
            laws["afsmc_law"],
            _common_params_head() + _sliding_fields(TABLE3_SLIDING, True) + _common_params_tail(),
            _reference_state() + sliding_state, (("dsigma", "sigma"), ("df", "f"))),
        Controller(
            "pid", "PID controller tau = -(kp e + ki integral(e) dt + kd de) (paper Table 3)",
            laws["pid_law"],
            _common_params_head() + (
                Field("kp", _V3, "N m/rad", "proportional gain", default=TABLE3_PID["kp"]),
                Field("ki", _V3, "N m/(rad s)", "integral gain", default=TABLE3_PID["ki"]),
                Field("kd", _V3, "N m s/rad", "derivative gain", default=TABLE3_PID["kd"]),
            ) + _common_params_tail(),
            _reference_state() + (Field("integral", _V3, "rad s", "integral of e"),),
            (("dintegral", "integral"),)),
        Controller(
            "smc", "switching sliding-mode baseline, u_f = Phi_PB sign(s), adaptation off "
            "by default", laws["smc_law"],
            _common_params_head() + _sliding_fields(SMC_DEFAULTS, False) + _common_params_tail(),
            _reference_state() + sliding_state, (("dsigma", "sigma"), ("df", "f"))),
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
            prefix, shape = "", (3,)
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
    outputs = dict(ctrl.law.outputs)
    state = {f.name: f for f in ctrl.state}
    used_inputs = set()
    for name, _ in ctrl.integrated:
        used_inputs |= outputs[name].free_symbols
    used_inputs |= outputs["tau"].free_symbols
    missing = [n for n, syms in ctrl.law.inputs
               if n not in ("e", "de") and n not in {f.name for f in ctrl.params + ctrl.state}
               and any(s in used_inputs for s in syms)]
    if missing:
        raise KeyError(f"{ctrl.name}: law inputs without a field: {missing}")
    targets = [(f"tau[{i}]", outputs["tau"][i]) for i in range(3)]
    rate_args = []
    for rate, field_name in ctrl.integrated:
        shape = state[field_name].shape
        dims = "".join(f"[{n}]" for n in shape)
        rate_args.append(f"isp_real {rate}{dims}")
        targets += [(_element("", rate, shape, k), outputs[rate][k])
                    for k in range(state[field_name].size())]
    signature = (f"static void isp_{ctrl.name}_law(const isp_{ctrl.name}_params *p, "
                 f"const isp_{ctrl.name}_state *s,\n    const isp_real e[3], const isp_real de[3], "
                 f"isp_real tau[3], {', '.join(rate_args)})")
    body = _cse_block(printer, targets)
    uses_p = any("p->" in line for line in body)
    uses_s = any("s->" in line for line in body)
    unused = [f"(void){n};" for n, used in (("p", uses_p), ("s", uses_s)) if not used]
    doc = (f"/* {ctrl.law.name} of the derivation: the torque tau [N m] and the rates of the "
           f"adaptive states,\n * at the errors e [rad] and de [rad/s]. */")
    return [doc, signature + " {", *(["  " + " ".join(unused)] if unused else []), *body, "}"]


def _reference_rate_function(ctrl: Controller, los_dq: sp.Matrix, q_syms, w_syms,
                             printer: _Printer) -> list[str]:
    names = {sym: f"q_ref[{k}]" for k, sym in enumerate(q_syms)}
    names.update({sym: f"w[{k}]" for k, sym in enumerate(w_syms)})
    printer.names = names
    body = _cse_block(printer, [(f"dq_ref[{i}]", los_dq[i]) for i in range(3)])
    return [
        "/* Joint rates [rad/s] that keep the camera (the roll gimbal) inertially still at the",
        " * reference q_ref [rad] on a base turning at w = [p, q, r] in B [rad/s]: the dq output",
        " * of the generated los_rates. Defined away from gimbal lock (cos(theta) = 0). */",
        f"static void isp_{ctrl.name}_reference_rate(const isp_real q_ref[3], const isp_real w[3], "
        "isp_real dq_ref[3]) {",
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
    "set_reference": "void isp_{c}_set_reference(isp_{c}_state *s, const isp_real q_ref[3])",
    "step": ("void isp_{c}_step(isp_{c}_state *s, const isp_{c}_params *p, const isp_real q[3],\n"
             "    const isp_real dq[3], const isp_real w[3], isp_real tau[3])"),
}

_USAGE = """\
 * Usage, once per sample period T_s = p.sample_time (a timer interrupt, say):
 *
 *   isp_{c}_params p;
 *   isp_{c}_state s;
 *   isp_{c}_default_params(&p);          (the paper's Table 3; change fields after it)
 *   p.sample_time = 1e-4;                 [s]
 *   isp_{c}_init(&s, &p);
 *   every T_s:  isp_{c}_step(&s, &p, q, dq, w, tau);
 *
 * Inputs, every vector in the order [roll, pitch, yaw] = [phi, theta, psi]:
 *   q   joint angles from the encoders [rad]: 0 where every gimbal frame coincides with the
 *       base's, positive as right-handed turns about the joint axes (roll about x of the
 *       pitch gimbal, pitch about y of the yaw gimbal, yaw about z of the base);
 *   dq  joint rates [rad/s], same order and signs (a motor speed estimate, or the
 *       difference of the encoder angles over T_s);
 *   w   base rates [p, q, r] [rad/s] from a rate gyro fixed to the base, in the base frame B
 *       (x forward, y to starboard, z down).
 * Output:
 *   tau motor torques [N m]: tau[i] acts on joint i about its axis, positive in the
 *       direction of positive q[i]; limited to +-p.torque_limit[i] when that is > 0.
 * The controller holds the line-of-sight reference itself (integrating the base rates), so
 * nothing else is needed; isp_{c}_set_reference re-points it.
 * No heap, no globals, only <math.h>; isp_real is double, or float with -DISP_REAL_FLOAT.
 * Do not compile with -ffast-math (it removes the compensated sum of the reference)."""


def _banner() -> str:
    # export imports this module: keep the import out of the module's top
    return "/*\n" + "".join(f" * {line}\n" for line in banner_lines()) + " */\n"


def header_text(ctrl: Controller) -> str:
    c, guard = ctrl.name, f"ISP_{ctrl.name.upper()}_H"
    lines = [
        f"/* isp_{c}: the {ctrl.title},",
        " * for a three-axis gimbal (yaw -> pitch -> roll, the camera on the roll gimbal).",
        " *",
        _USAGE.format(c=c),
        " */",
        f"#ifndef {guard}", f"#define {guard}", "",
        "/* One definition for every controller's header. */",
        "#ifndef ISP_REAL_DEFINED", "#define ISP_REAL_DEFINED", "#ifdef ISP_REAL_FLOAT",
        "typedef float isp_real;", "#else", "typedef double isp_real;", "#endif", "#endif", "",
        "#ifdef __cplusplus", 'extern "C" {', "#endif", "",
        "/* Parameters: set once, read by step(). */",
        *_struct(ctrl, "params", ctrl.params), "",
        "/* State: written by init() and step() only. */",
        *_struct(ctrl, "state", ctrl.state), "",
        "/* Fill p with the defaults (the paper's Table 3, T_s = "
        f"{DEFAULT_SAMPLE_TIME:g} s, no torque limit, hold_initial = 1). */",
        _SIGNATURES["default_params"].format(c=c) + ";",
        "/* Reset s: adaptive states to their initial values; the next step() starts the reference. */",
        _SIGNATURES["init"].format(c=c) + ";",
        "/* Re-point: hold the line of sight of these angles q_ref [rad] from now on. */",
        _SIGNATURES["set_reference"].format(c=c) + ";",
        "/* One sample: measurements in, torques tau [N m] out (see above). */",
        _SIGNATURES["step"].format(c=c) + ";", "",
        "#ifdef __cplusplus", "}", "#endif", "", f"#endif /* {guard} */", ""]
    return _banner() + "\n".join(lines)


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


def _default_lines(ctrl: Controller) -> list[str]:
    lines = []
    for f in ctrl.params:
        if not f.shape:
            value = f.default
            lines.append(f"  p->{f.name} = {value!r};" if f.ctype == "int"
                         else f"  p->{f.name} = ISP_R({float(value)!r});")
            continue
        flat = _flatten(f.default)
        for k, value in enumerate(flat):
            lines.append(f"  {_element('p->', f.name, f.shape, k)} = ISP_R({float(value)!r});")
    return lines


def _flatten(value) -> list:
    if isinstance(value, (tuple, list)):
        return [x for v in value for x in _flatten(v)]
    return [value]


def source_text(ctrl: Controller, los_dq: sp.Matrix, q_syms, w_syms) -> str:
    c = ctrl.name
    printer = _Printer(_law_names(ctrl))
    law = _law_function(ctrl, printer)
    reference = _reference_rate_function(ctrl, los_dq, q_syms, w_syms, printer)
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
    rate_decls = " ".join(f"isp_real {rate}{''.join(f'[{n}]' for n in state[fn].shape)};"
                          for rate, fn in ctrl.integrated)
    rate_args = ", ".join(rate for rate, _ in ctrl.integrated)
    lines = [
        f'#include "isp_{c}.h"', "", _MACROS,
        *helpers, "",
        "/* x wrapped into [-pi, pi]; an angle already there is returned unchanged, bit for bit. */",
        f"static isp_real isp_{c}_wrap(isp_real x) {{",
        "  if (x > ISP_PI || x < -ISP_PI) x -= ISP_TWO_PI * ISP_FLOOR(x / ISP_TWO_PI + ISP_R(0.5));",
        "  return x;", "}", "",
        *reference, "", *law, "",
        _SIGNATURES["default_params"].format(c=c) + " {", *_default_lines(ctrl), "}", "",
        _SIGNATURES["init"].format(c=c) + " {", "  int i;",
        "  for (i = 0; i < 3; ++i) {",
        "    s->q_ref[i] = p->q_ref0[i];", "    s->q_ref_carry[i] = ISP_R(0);",
        "    s->dq_ref[i] = ISP_R(0);", "  }",
        "  s->started = 0;", *init_states, "}", "",
        _SIGNATURES["set_reference"].format(c=c) + " {", "  int i;",
        "  for (i = 0; i < 3; ++i) {",
        f"    s->q_ref[i] = isp_{c}_wrap(q_ref[i]);", "    s->q_ref_carry[i] = ISP_R(0);", "  }",
        "}", "",
        "/* The reference at this sample: the measured angles or q_ref0 at the first call, then",
        " * Heun's rule over T_s on the line-of-sight rates (see the module's documentation). */",
        f"static void isp_{c}_advance_reference(isp_{c}_state *s, const isp_{c}_params *p,",
        "    const isp_real q[3], const isp_real w[3]) {",
        "  isp_real q_pred[3], dq_pred[3];",
        "  int i;",
        "  if (!s->started) {",
        "    for (i = 0; i < 3; ++i) {",
        f"      if (p->hold_initial) s->q_ref[i] = isp_{c}_wrap(q[i]);",
        "    }",
        "    s->started = 1;",
        "  } else {",
        "    for (i = 0; i < 3; ++i) q_pred[i] = s->q_ref[i] + p->sample_time * s->dq_ref[i];",
        f"    isp_{c}_reference_rate(q_pred, w, dq_pred);",
        "    for (i = 0; i < 3; ++i) {",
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
        _SIGNATURES["step"].format(c=c) + " {",
        f"  isp_real e[3], de[3]; {rate_decls}",
        "  int i;",
        f"  isp_{c}_advance_reference(s, p, q, w);",
        "  for (i = 0; i < 3; ++i) {",
        f"    e[i] = isp_{c}_wrap(q[i] - s->q_ref[i]);",
        "    de[i] = dq[i] - s->dq_ref[i];",
        "  }",
        f"  isp_{c}_law(p, s, e, de, tau, {rate_args});",
        "  for (i = 0; i < 3; ++i) {",
        "    const isp_real limit = p->torque_limit[i];",
        "    if (limit > 0) tau[i] = tau[i] > limit ? limit : (tau[i] < -limit ? -limit : tau[i]);",
        "  }",
        "  /* Forward Euler over T_s, as the simulator's sampled controller. */",
        *updates,
        "}", ""]
    return _banner() + "\n".join(lines)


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


def write_embedded(folder: Path, los_dq: sp.Matrix, q_syms, w_syms) -> list[Path]:
    """Write isp_<ctrl>.h/.c for every controller and the manifest into ``folder``."""

    folder.mkdir(parents=True, exist_ok=True)
    controllers = embedded_controllers()
    written = []
    for ctrl in controllers:
        for suffix, text in ((".h", header_text(ctrl)),
                             (".c", source_text(ctrl, los_dq, q_syms, w_syms))):
            path = folder / f"isp_{ctrl.name}{suffix}"
            path.write_text(text)
            written.append(path)
    doc = {"banner": banner_lines(), "stamp": source_stamp(), "controllers": manifest(controllers)}
    path = folder / MANIFEST
    path.write_text(json.dumps(doc, indent=1) + "\n")
    return written + [path]
