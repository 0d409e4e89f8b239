"""A law written in Python (``isp_codegen.laws``) as standalone C99 for a board, and its twin.

``isp embed --controller PATH.py:FUNCTION --gimbal G`` writes ``isp_<law>.h`` and
``isp_<law>.c``, the contract's embedded-controller API for that law on that gimbal,
with the same discrete rules as the built-in controllers (``derive/embedded.py``):

1. the reference: the measured angles (``hold_initial``) or ``q_ref0`` at the first
   call, then Heun's rule over T_s on the gimbal's line-of-sight rates, summed with
   Kahan's compensation and kept in [-pi, pi]; its rate and acceleration dq_ref,
   ddq_ref at the new reference;
2. the law, given the reference nearest the measured angles (q - wrap(q - q_ref):
   the same angles up to whole turns, where the line-of-sight rates are the same, so
   that the law's error q - q_ref is the wrapped one);
3. the controller's notch on the torque where ``notch_frequency`` > 0 (the built-ins'
   biquad, ``filters``), then the torque limited to +-torque_limit (0: none);
4. the law's states by forward Euler over T_s, and t += T_s, as the simulator's
   sampled controller advances them.

The C is printed here, at run time, from the CasADi expressions the closed loop
flies (the law on the gimbal's generated functions, and its ``los_rates``), one line
per operation of the expression graph (:func:`c_function`): the gimbal's mass matrix
and forces are inlined where the law uses them, with the gimbal file's body
parameters as constants (the C is per gimbal, as the built-ins' are). Only
``<math.h>``; no heap and no mutable globals (the work array is on the stack);
``isp_real`` is double, or float with ``-DISP_REAL_FLOAT``: every literal is cast to
it and every math function takes its ``f`` variant, so a float build does no double
arithmetic.

A written law's step takes the base motion a law may read beside the gyro's rates:
``isp_<law>_step(&s, &p, q, dq, w, dw, specific_force, tau)``, ``dw`` the base's
angular acceleration in B [rad/s^2] (zeros if the law reads neither dw nor
ddq_ref) and ``specific_force`` an accelerometer's reading at O in B [m/s^2] (zeros
if the law does not read it). The header says which of them the law reads.

:class:`LawTwin` is ``isp_<law>_step`` in Python (the same CasADi functions, in
double), which the tests replay the C against.
"""
from __future__ import annotations

import re
import textwrap
from dataclasses import dataclass

import casadi as ca
import numpy as np

from ..controllers import controller_info
from ..errors import UserError
from ..gimbal.gimbal_model import GimbalModel
from ..laws import Law, LawParams
from ..loop.law_inputs import LawInputs, evaluate
from .embedded import NOTCH_FIELDS, NOTCH_OFF, wrap_angle
from .filters import c_init_lines, c_step_lines, notch_coefficients, twin_step

#: The C of each unary operation of CasADi's expression graphs, on its argument {0}.
_UNARY = {
    ca.OP_ASSIGN: "{0}", ca.OP_NEG: "-{0}", ca.OP_SQ: "{0}*{0}", ca.OP_TWICE: "ISP_R(2)*{0}",
    ca.OP_INV: "ISP_R(1)/{0}", ca.OP_SQRT: "ISP_SQRT({0})", ca.OP_EXP: "ISP_EXP({0})",
    ca.OP_LOG: "ISP_LOG({0})", ca.OP_SIN: "ISP_SIN({0})", ca.OP_COS: "ISP_COS({0})",
    ca.OP_TAN: "ISP_TAN({0})", ca.OP_ASIN: "ISP_ASIN({0})", ca.OP_ACOS: "ISP_ACOS({0})",
    ca.OP_ATAN: "ISP_ATAN({0})", ca.OP_SINH: "ISP_SINH({0})", ca.OP_COSH: "ISP_COSH({0})",
    ca.OP_TANH: "ISP_TANH({0})", ca.OP_ASINH: "ISP_ASINH({0})", ca.OP_ACOSH: "ISP_ACOSH({0})",
    ca.OP_ATANH: "ISP_ATANH({0})", ca.OP_FABS: "ISP_FABS({0})", ca.OP_FLOOR: "ISP_FLOOR({0})",
    ca.OP_CEIL: "ISP_CEIL({0})", ca.OP_ERF: "ISP_ERF({0})", ca.OP_LOG1P: "ISP_LOG1P({0})",
    ca.OP_EXPM1: "ISP_EXPM1({0})",
    ca.OP_SIGN: "({0} < ISP_R(0) ? ISP_R(-1) : ({0} > ISP_R(0) ? ISP_R(1) : {0}))",
    ca.OP_NOT: "({0} == ISP_R(0) ? ISP_R(1) : ISP_R(0))",
}
#: The C of each binary operation, on its arguments {0} and {1}.
_BINARY = {
    ca.OP_ADD: "{0}+{1}", ca.OP_SUB: "{0}-{1}", ca.OP_MUL: "{0}*{1}", ca.OP_DIV: "{0}/{1}",
    ca.OP_POW: "ISP_POW({0}, {1})", ca.OP_CONSTPOW: "ISP_POW({0}, {1})",
    ca.OP_FMIN: "ISP_FMIN({0}, {1})", ca.OP_FMAX: "ISP_FMAX({0}, {1})",
    ca.OP_ATAN2: "ISP_ATAN2({0}, {1})", ca.OP_FMOD: "ISP_FMOD({0}, {1})",
    ca.OP_COPYSIGN: "ISP_COPYSIGN({0}, {1})", ca.OP_HYPOT: "ISP_HYPOT({0}, {1})",
    ca.OP_LT: "({0} < {1} ? ISP_R(1) : ISP_R(0))", ca.OP_LE: "({0} <= {1} ? ISP_R(1) : ISP_R(0))",
    ca.OP_EQ: "({0} == {1} ? ISP_R(1) : ISP_R(0))", ca.OP_NE: "({0} != {1} ? ISP_R(1) : ISP_R(0))",
    ca.OP_AND: "(({0} != ISP_R(0)) && ({1} != ISP_R(0)) ? ISP_R(1) : ISP_R(0))",
    ca.OP_OR: "(({0} != ISP_R(0)) || ({1} != ISP_R(0)) ? ISP_R(1) : ISP_R(0))",
    ca.OP_IF_ELSE_ZERO: "({0} != ISP_R(0) ? {1} : ISP_R(0))",
}
#: <math.h>'s functions the printed C may call: ISP_<NAME> is name, or namef in float.
_MATH = ("sin", "cos", "tan", "asin", "acos", "atan", "atan2", "sinh", "cosh", "tanh",
         "asinh", "acosh", "atanh", "exp", "log", "log1p", "expm1", "sqrt", "pow", "fabs",
         "floor", "ceil", "fmin", "fmax", "fmod", "copysign", "hypot", "erf")


def _literal(value: float) -> str:
    if not np.isfinite(value):
        raise UserError(f"a constant {value} in the law cannot be written as C")
    return f"ISP_R({float(value)!r})"


def c_function(function: ca.Function, name: str, arguments: list[str],
               inputs: list, outputs: list) -> str:
    """The C of an SX function, one statement per operation of its graph.

    ``arguments``: the C function's parameter list, as text. ``inputs[i]`` and
    ``outputs[i]``: for the function's input (output) i, the C lvalue of each of its
    entries in CasADi's column-major order (a list of strings).
    """
    if not function.is_a("SXFunction"):
        function = function.expand()
    work = function.sz_w()
    # Every parameter is marked used: a law need not read every input.
    names = [re.findall(r"[A-Za-z_][A-Za-z0-9_]*", a.split("[")[0])[-1] for a in arguments]
    body = [f"static void {name}({', '.join(arguments)}) {{", f"  isp_real w_[{max(work, 1)}];",
            "  " + " ".join(f"(void){a};" for a in names)]
    for i, lvalues in enumerate(outputs):   # structural zeros of an output are zeros
        written = set(function.sparsity_out(i).find())
        body += [f"  {lvalues[k]} = ISP_R(0);" for k in range(len(lvalues)) if k not in written]
    out_positions = [function.sparsity_out(i).find() for i in range(function.n_out())]
    in_positions = [function.sparsity_in(i).find() for i in range(function.n_in())]
    for k in range(function.n_instructions()):
        op = function.instruction_id(k)
        args, results = function.instruction_input(k), function.instruction_output(k)
        if op == ca.OP_CONST:
            body.append(f"  w_[{results[0]}] = {_literal(function.instruction_constant(k))};")
        elif op == ca.OP_INPUT:
            arg, nz = args
            body.append(f"  w_[{results[0]}] = {inputs[arg][in_positions[arg][nz]]};")
        elif op == ca.OP_OUTPUT:
            res, nz = results
            body.append(f"  {outputs[res][out_positions[res][nz]]} = w_[{args[0]}];")
        elif op in _UNARY:
            body.append(f"  w_[{results[0]}] = {_UNARY[op].format(f'w_[{args[0]}]')};")
        elif op in _BINARY:
            body.append(f"  w_[{results[0]}] = "
                        f"{_BINARY[op].format(f'w_[{args[0]}]', f'w_[{args[1]}]')};")
        else:
            raise UserError(f"{name}: CasADi operation {op} has no C here (use arithmetic, "
                            f"casadi's math functions, if_else, fmin and fmax)")
    body.append("}")
    return "\n".join(body)


@dataclass(frozen=True)
class LawFunctions:
    """A written law on one gimbal as two CasADi SX functions, the gimbal's bodies folded in:

    - ``reference(q_ref, w, dw) -> (dq_ref, ddq_ref)``, the gimbal's los_rates;
    - ``law(q, dq, q_ref, dq_ref, ddq_ref, w, dw, specific_force, t, states, params)
      -> (tau, rates)``, states and rates packed state after state, params parameter
      after parameter, each n entries.
    """

    reference: ca.Function
    law: ca.Function
    reads: dict[str, bool]


def law_functions(law: Law, gimbal: GimbalModel) -> LawFunctions:
    """The CasADi functions of ``law`` on ``gimbal`` (see :class:`LawFunctions`)."""
    n = gimbal.n
    sym = ca.SX.sym
    q, dq, q_ref, dq_ref, ddq_ref = (sym(k, n) for k in ("q", "dq", "q_ref", "dq_ref", "ddq_ref"))
    w, dw, force, t = sym("w", 3), sym("dw", 3), sym("specific_force", 3), sym("t")
    states = sym("states", n * len(law.states))
    params = sym("params", n * len(law.params))
    bodies = {name: ca.DM(np.asarray(value, dtype=float))
              for name, value in gimbal.body_parameters().items()}
    inputs = LawInputs(q=q, dq=dq, q_ref=q_ref, dq_ref=dq_ref, ddq_ref=ddq_ref, w=w, dw=dw,
                       specific_force=force, t=t,
                       params={name: params[n * k:n * (k + 1)] for k, name in enumerate(law.params)},
                       states={name: states[n * k:n * (k + 1)] for k, name in enumerate(law.states)},
                       gimbal=gimbal, bodies=bodies, law=law.name)
    tau, rates = evaluate(law, inputs)
    rate = ca.vertcat(*rates.values()) if rates else ca.SX(0, 1)
    law_function = ca.Function(
        f"{law.name}_law", [q, dq, q_ref, dq_ref, ddq_ref, w, dw, force, t, states, params],
        [tau, rate], ["q", "dq", "q_ref", "dq_ref", "ddq_ref", "w", "dw", "specific_force", "t",
                      "states", "params"], ["tau", "rates"])
    los = gimbal.function("los_rates")
    out = los(q=q_ref, w=w, dw=dw)
    reference = ca.Function("reference", [q_ref, w, dw], [out["dq"], out["ddq"]],
                            ["q_ref", "w", "dw"], ["dq_ref", "ddq_ref"])
    outputs = ca.vertcat(tau, rate)
    reads = {name: bool(ca.depends_on(outputs, symbol)) for name, symbol in
             (("dw", dw), ("specific_force", force), ("t", t), ("ddq_ref", ddq_ref))}
    return LawFunctions(reference, law_function, reads)


def parameter_values(law: Law, law_params: LawParams, n: int, sample_time: float,
                     torque_limit=None, q_ref0=None, hold_initial: bool = True,
                     notch=None) -> dict:
    """Every field of ``isp_<law>_params``: the law's parameters, T_s [s], the torque
    limit [N m] (inf or 0: none), q_ref0 [rad], hold_initial and the notch on the torque
    command (frequency [Hz], width, depth), each a number or (n,), as
    ``embedded.parameter_values`` takes it (None: off)."""
    values = {"sample_time": np.array(float(sample_time))}
    values.update({name: np.asarray(getattr(law_params, name), dtype=float).reshape(n)
                   for name in law.params})
    limit = np.zeros(n) if torque_limit is None else np.asarray(torque_limit, dtype=float)
    values["torque_limit"] = np.where(np.isfinite(limit), limit, 0.0)
    values["q_ref0"] = np.zeros(n) if q_ref0 is None else np.asarray(q_ref0, dtype=float)
    values["hold_initial"] = np.array(1.0 if hold_initial else 0.0)
    for name, value in zip(NOTCH_FIELDS, NOTCH_OFF if notch is None else notch):
        values[name] = np.broadcast_to(np.asarray(value, dtype=float), (n,)).copy()
    return values


def sources(controller: str, gimbal: GimbalModel, law_params: LawParams,
            sample_time: float, torque_limit=None, note: str = "",
            notch=None) -> dict[str, str]:
    """``{isp_<law>.h: text, isp_<law>.c: text}`` for the written law ``controller`` on
    ``gimbal``, its ``default_params`` filled with these values (``note`` says whence)."""
    law = controller_info(controller).user_law
    if law is None:
        raise UserError(f"{controller} is not a law written in Python")
    n = gimbal.n
    if len({name.upper() for name in gimbal.joints}) != n:
        raise UserError(f"the joints {', '.join(gimbal.joints)} differ only in case, and the "
                        f"C's macros are upper case: rename one")
    functions = law_functions(law, gimbal)
    prefix = f"isp_{law.name}"
    values = parameter_values(law, law_params, n, sample_time, torque_limit, notch=notch)
    header = _header(law, gimbal, prefix, functions.reads)
    source = _source(law, gimbal, prefix, functions, values, note)
    return {f"{prefix}.h": header, f"{prefix}.c": source}


def _comment(text: str) -> str:
    """Text safe inside a C comment."""
    return text.replace("*/", "* /").replace("/*", "/ *")


def _header(law: Law, gimbal: GimbalModel, prefix: str, reads: dict[str, bool]) -> str:
    n, upper = gimbal.n, prefix.upper()
    joints = "\n".join(f"#define {upper}_JOINT_{name.upper()} {k}  /* q[{k}], tau[{k}] */"
                       for k, name in enumerate(gimbal.joints))
    params = "\n".join(f"  isp_real {name}[{n}];  /* the law's parameter {name} */"
                       for name in law.params)
    states = "\n".join(f"  isp_real {name}[{n}];  /* the law's state {name} */"
                       for name in law.states)
    source = f" of {law.source.name}" if law.source else ""
    reads_text = ", ".join(k for k, v in reads.items() if v) or \
        "none of dw, specific_force, t, ddq_ref"
    return f"""/*
 * Written by `isp embed` (isp_codegen board/law_c.py) for the law {_comment(law.name)}{_comment(source)}
 * ({_comment(law.title)}) on the gimbal {_comment(gimbal.name)!r}. Do not edit: run `isp embed` again.
 *
 * Usage, once per sample period T_s = p.sample_time:
 *   {prefix}_params p; {prefix}_state s;
 *   {prefix}_default_params(&p); {prefix}_init(&s, &p);
 *   every T_s:  {prefix}_step(&s, &p, q, dq, w, dw, specific_force, tau);
 * q, dq, tau: per joint in the gimbal's state order [{', '.join(gimbal.joints)}] [rad, rad/s, N m];
 * w: base rates in B [rad/s]; dw: their derivative [rad/s^2]; specific_force: an
 * accelerometer's reading at O in B [m/s^2]. This law reads: {reads_text}
 * (an input it does not read may be zeros).
 * No heap, no globals, only <math.h>; isp_real is double, or float with -DISP_REAL_FLOAT.
 * Do not compile with -ffast-math (it removes the compensated sum of the reference).
 */
#ifndef {upper}_H
#define {upper}_H

#ifndef ISP_REAL_DEFINED
#define ISP_REAL_DEFINED
#ifdef ISP_REAL_FLOAT
typedef float isp_real;
#else
typedef double isp_real;
#endif
#endif

#define {upper}_N_JOINTS {n}
{joints}

#ifdef __cplusplus
extern "C" {{
#endif

typedef struct {{
  isp_real sample_time;  /* [s] T_s, the period at which step() is called */
{params}
  isp_real torque_limit[{n}];  /* [N m] |tau_i| <= torque_limit_i; 0: no limit on that axis */
  isp_real q_ref0[{n}];  /* [rad] the reference at the first call when hold_initial is 0 */
  int hold_initial;  /* 1: the first call takes the measured angles as the reference */
  isp_real notch_frequency[{n}];  /* [Hz] a notch on the torque command (filters.py); 0: none */
  isp_real notch_width[{n}];  /* [-] its damping z */
  isp_real notch_depth[{n}];  /* [-] its gain at notch_frequency */
}} {prefix}_params;

typedef struct {{
  isp_real q_ref[{n}];  /* [rad] line-of-sight reference at the last sample, in [-pi, pi] */
  isp_real q_ref_carry[{n}];  /* [rad] compensation of the reference's sum (Kahan) */
  isp_real dq_ref[{n}];  /* [rad/s] reference rate at the last sample */
  isp_real ddq_ref[{n}];  /* [rad/s^2] reference acceleration at the last sample */
  int started;  /* 0 until the first call of step() */
  isp_real t;  /* [s] time since the first call */
{states}
  isp_real notch_b[{n}][3];  /* the notch's numerator (init() from notch_*, sample_time) */
  isp_real notch_a[{n}][2];  /* its denominator [a1, a2] */
  isp_real notch_z[{n}][2];  /* [N m] its memory (transposed direct form II) */
}} {prefix}_state;

void {prefix}_default_params({prefix}_params *p);
void {prefix}_init({prefix}_state *s, const {prefix}_params *p);
void {prefix}_set_reference({prefix}_state *s, const isp_real q_ref[{n}]);
void {prefix}_step({prefix}_state *s, const {prefix}_params *p, const isp_real q[{n}],
    const isp_real dq[{n}], const isp_real w[3], const isp_real dw[3],
    const isp_real specific_force[3], isp_real tau[{n}]);

#ifdef __cplusplus
}}
#endif

#endif /* {upper}_H */
"""


def _source(law: Law, gimbal: GimbalModel, prefix: str, functions: LawFunctions,
            values: dict, note: str) -> str:
    n = gimbal.n
    macros = "\n".join(f"#define ISP_{name.upper()} {name}f" for name in _MATH)
    macros_double = "\n".join(f"#define ISP_{name.upper()} {name}" for name in _MATH)
    vector = lambda name, size=n: [f"{name}[{k}]" for k in range(size)]
    reference = c_function(
        functions.reference, f"{prefix}_reference",
        [f"const isp_real q_ref[{n}]", "const isp_real w[3]", "const isp_real dw[3]",
         f"isp_real dq_ref[{n}]", f"isp_real ddq_ref[{n}]"],
        [vector("q_ref"), vector("w", 3), vector("dw", 3)],
        [vector("dq_ref"), vector("ddq_ref")])
    states = [f"s->{name}[{k}]" for name in law.states for k in range(n)]
    params = [f"p->{name}[{k}]" for name in law.params for k in range(n)]
    rates = [f"rates[{k}]" for k in range(len(states))]
    law_c = c_function(
        functions.law, f"{prefix}_law",
        [f"const {prefix}_params *p", f"const {prefix}_state *s", f"const isp_real q[{n}]",
         f"const isp_real dq[{n}]", f"const isp_real q_ref[{n}]", "const isp_real w[3]",
         "const isp_real dw[3]", "const isp_real specific_force[3]", f"isp_real tau[{n}]",
         f"isp_real rates[{max(len(states), 1)}]"],
        [vector("q"), vector("dq"), vector("q_ref"), vector("s->dq_ref"), vector("s->ddq_ref"),
         vector("w", 3), vector("dw", 3), vector("specific_force", 3), ["s->t"], states, params],
        [vector("tau"), rates])
    defaults = [f"  p->sample_time = {_literal(values['sample_time'])};"]
    for name in (*law.params, "torque_limit", "q_ref0"):
        defaults += [f"  p->{name}[{k}] = {_literal(v)};" for k, v in enumerate(values[name])]
    defaults.append(f"  p->hold_initial = {int(values['hold_initial'])};")
    for name in NOTCH_FIELDS:
        defaults += [f"  p->{name}[{k}] = {_literal(v)};" for k, v in enumerate(values[name])]
    notch_init, notch_step = "\n".join(c_init_lines(n)), "\n".join(c_step_lines(n))
    wrapped = textwrap.wrap(_comment(f"Defaults: {note or 'the law declared defaults'}."), 84)
    init_states = "\n".join(f"  s->{name}[{k}] = {_literal(v)};"
                            for name, value in law.per_joint("states", n).items()
                            for k, v in enumerate(value))
    euler = "\n".join(f"  s->{name}[{k}] += p->sample_time * rates[{j * n + k}];"
                      for j, name in enumerate(law.states) for k in range(n))
    return f"""/* Written by `isp embed` (isp_codegen board/law_c.py): the law {_comment(law.name)}
 * on the gimbal {_comment(gimbal.name)!r}. Do not edit: run `isp embed` again. */
#include "{prefix}.h"

#include <math.h>

#define ISP_R(x) ((isp_real)(x))
#ifdef ISP_REAL_FLOAT
{macros}
#else
{macros_double}
#endif
#define ISP_PI ISP_R(3.14159265358979323846)
#define ISP_TWO_PI ISP_R(6.28318530717958647692)

/* x wrapped into [-pi, pi]; an angle already there is returned unchanged, bit for bit. */
static isp_real {prefix}_wrap(isp_real x) {{
  if (x > ISP_PI || x < -ISP_PI) x -= ISP_TWO_PI * ISP_FLOOR(x / ISP_TWO_PI + ISP_R(0.5));
  return x;
}}

/* The gimbal's line-of-sight rates: dq_ref [rad/s] and ddq_ref [rad/s^2] at q_ref [rad]
 * on a base turning at w [rad/s] with dw [rad/s^2], in B. */
{reference}

/* The law: tau [N m] and the rates of its states at the sample. */
{law_c}

void {prefix}_default_params({prefix}_params *p) {{
""" + "\n".join(f"  /* {line} */" for line in wrapped) + "\n" + "\n".join(defaults) + f"""
}}

void {prefix}_init({prefix}_state *s, const {prefix}_params *p) {{
  int i;
  for (i = 0; i < {n}; ++i) {{
    s->q_ref[i] = p->q_ref0[i];
    s->q_ref_carry[i] = ISP_R(0);
    s->dq_ref[i] = ISP_R(0);
    s->ddq_ref[i] = ISP_R(0);
  }}
  s->started = 0;
  s->t = ISP_R(0);
{init_states}
{notch_init}
}}

void {prefix}_set_reference({prefix}_state *s, const isp_real q_ref[{n}]) {{
  int i;
  for (i = 0; i < {n}; ++i) {{
    s->q_ref[i] = {prefix}_wrap(q_ref[i]);
    s->q_ref_carry[i] = ISP_R(0);
  }}
}}

void {prefix}_step({prefix}_state *s, const {prefix}_params *p, const isp_real q[{n}],
    const isp_real dq[{n}], const isp_real w[3], const isp_real dw[3],
    const isp_real specific_force[3], isp_real tau[{n}]) {{
  isp_real q_pred[{n}], dq_pred[{n}], ddq_pred[{n}], q_near[{n}];
  isp_real rates[{max(len(states), 1)}];
  const int first = !s->started;
  int i;
  if (!s->started) {{
    for (i = 0; i < {n}; ++i) {{
      if (p->hold_initial) s->q_ref[i] = {prefix}_wrap(q[i]);
    }}
    s->started = 1;
  }} else {{
    for (i = 0; i < {n}; ++i) q_pred[i] = s->q_ref[i] + p->sample_time * s->dq_ref[i];
    {prefix}_reference(q_pred, w, dw, dq_pred, ddq_pred);
    for (i = 0; i < {n}; ++i) {{
      /* Kahan: carry what q_ref + increment loses to rounding into the next sample. */
      const isp_real increment = ISP_R(0.5) * p->sample_time * (s->dq_ref[i] + dq_pred[i]);
      const isp_real y = increment - s->q_ref_carry[i];
      const isp_real sum = s->q_ref[i] + y;
      s->q_ref_carry[i] = (sum - s->q_ref[i]) - y;
      s->q_ref[i] = {prefix}_wrap(sum);
    }}
    s->t += p->sample_time;
  }}
  {prefix}_reference(s->q_ref, w, dw, s->dq_ref, s->ddq_ref);
  /* The reference nearest the measured angles: the law's error is the wrapped one. */
  for (i = 0; i < {n}; ++i) q_near[i] = q[i] - {prefix}_wrap(q[i] - s->q_ref[i]);
  {prefix}_law(p, s, q, dq, q_near, w, dw, specific_force, tau, rates);
{notch_step}
  for (i = 0; i < {n}; ++i) {{
    const isp_real limit = p->torque_limit[i];
    if (limit > 0) tau[i] = tau[i] > limit ? limit : (tau[i] < -limit ? -limit : tau[i]);
  }}
  /* Forward Euler over T_s, as the simulator's sampled controller. */
{euler}
  (void)rates;
}}
"""


class LawTwin:
    """``isp_<law>_step`` in Python, in double, with the same CasADi functions and the
    C's discrete rules (module docstring), for the replay tests.

    Parameters
    ----------
    controller : the written law's name (loaded in this process).
    gimbal : the gimbal (a GimbalModel).
    law_params : its LawParams for the gimbal's joints.
    sample_time, torque_limit, q_ref0, hold_initial : as the C's parameter struct.
    """

    def __init__(self, controller: str, gimbal: GimbalModel, law_params: LawParams,
                 sample_time: float, torque_limit=None, q_ref0=None, hold_initial: bool = True,
                 notch=None):
        self.law = controller_info(controller).user_law
        self.n = gimbal.n
        self.functions = law_functions(self.law, gimbal)
        self.values = parameter_values(self.law, law_params, self.n, sample_time, torque_limit,
                                       q_ref0, hold_initial, notch)
        self.notch = [None if f <= 0 else notch_coefficients(f, z, d, 1.0 / sample_time)
                      for f, z, d in zip(*(self.values[name] for name in NOTCH_FIELDS))]
        self.params = np.concatenate([self.values[name] for name in self.law.params]) \
            if self.law.params else np.zeros(0)
        self.reset()

    def reset(self) -> None:
        n = self.n
        self.q_ref, self.carry = self.values["q_ref0"].copy(), np.zeros(n)
        self.dq_ref, self.ddq_ref = np.zeros(n), np.zeros(n)
        self.started, self.t = False, 0.0
        self.notch_z = np.zeros((n, 2))
        initial = self.law.per_joint("states", n)
        self.states = np.concatenate(list(initial.values())) if initial else np.zeros(0)

    def _reference(self, q_ref, w, dw):
        out = self.functions.reference(q_ref, w, dw)
        return np.array(out[0]).ravel(), np.array(out[1]).ravel()

    def step(self, q, dq, w, dw, specific_force) -> np.ndarray:
        """One sample (see the C's step); returns tau [N m], shape (n,)."""
        q, dq, w, dw, force = (np.asarray(v, dtype=float) for v in (q, dq, w, dw, specific_force))
        T = float(self.values["sample_time"])
        first = not self.started
        if not self.started:
            if self.values["hold_initial"] != 0:
                self.q_ref = wrap_angle(q)
            self.started = True
        else:
            dq_pred, _ = self._reference(self.q_ref + T * self.dq_ref, w, dw)
            y = 0.5 * T * (self.dq_ref + dq_pred) - self.carry
            total = self.q_ref + y
            self.carry = (total - self.q_ref) - y
            self.q_ref = wrap_angle(total)
            self.t += T
        self.dq_ref, self.ddq_ref = self._reference(self.q_ref, w, dw)
        q_near = q - wrap_angle(q - self.q_ref)
        tau, rates = self.functions.law(q, dq, q_near, self.dq_ref, self.ddq_ref, w, dw, force,
                                        self.t, self.states, self.params)
        tau = twin_step(np.array(tau).ravel(), self.notch_z, self.notch, first)
        limit = self.values["torque_limit"]
        tau = np.where(limit > 0, np.clip(tau, -limit, limit), tau)
        self.states = self.states + T * np.array(rates).ravel()
        return tau


def copy_law_sources(controller: str, out_dir, gimbal: GimbalModel,
                     config=None, config_source: str = "the config") -> list:
    """What ``isp embed --controller PATH.py:FUNCTION`` writes: the law's .h and .c for
    ``gimbal`` into ``out_dir``, ``default_params`` filled from ``config`` (its
    ``[<law>]`` parameters, sample period and torque limit; None: the law's declared
    defaults at the default step, no limit)."""
    from ..config import default_config
    from .embedded import check_out_dir, config_sample_time, notch_settings, write_sources

    check_out_dir(out_dir)
    given = config is not None
    config = config if given else default_config(gimbal)
    sample_time, origin = config_sample_time(config)
    note = (f"{config_source}: [{controller}] for the gimbal {gimbal.name!r}, T_s = "
            f"{sample_time:g} s ({origin}), [simulation] torque_limit (0: none), [hardware]'s "
            f"controller notch, hold_initial = 1"
            if given else f"the law's declared parameters, T_s = {sample_time:g} s ({origin}), "
                          f"no torque limit, no notch, hold_initial = 1")
    notch = notch_settings(config.hardware, gimbal.n, sample_time) if given else None
    texts = sources(controller, gimbal, config.params_of(controller), sample_time,
                    config.simulation.torque_limit if given else None, note, notch)
    return write_sources(texts, out_dir)


def manifest(law: Law, n: int) -> dict[str, list[dict]]:
    """Every field of ``isp_<law>_params`` and ``isp_<law>_state`` in declaration order,
    as ``embedded.manifest`` lists a built-in's: ``{"name", "shape", "ctype"}``."""
    real = lambda name, shape=(n,): {"name": name, "shape": list(shape), "ctype": "isp_real"}
    integer = lambda name: {"name": name, "shape": [], "ctype": "int"}
    params = [real("sample_time", ()), *(real(name) for name in law.params), real("torque_limit"),
              real("q_ref0"), integer("hold_initial"), *(real(name) for name in NOTCH_FIELDS)]
    state = [real("q_ref"), real("q_ref_carry"), real("dq_ref"), real("ddq_ref"),
             integer("started"), real("t", ()), *(real(name) for name in law.states),
             real("notch_b", (n, 3)), real("notch_a", (n, 2)), real("notch_z", (n, 2))]
    return {"params": params, "state": state}


def cached_sources(controller: str, gimbal: GimbalModel) -> list:
    """The law's .h and .c for ``gimbal`` in the cache (written once per content, each
    file moved into place whole), for the hardware loop to compile: its parameters are
    the loop's to fill, so the defaults are the law's declared ones."""
    import hashlib

    from ..config import default_config
    from ..folders import usable_cache_dir
    from .embedded import write_sources

    law = controller_info(controller).user_law
    config = default_config(gimbal)
    texts = sources(controller, gimbal, config.params_of(controller), config.simulation.step,
                    note="the law's declared parameters (the hardware loop sets its own)")
    digest = hashlib.sha256("\0".join(texts.values()).encode()).hexdigest()[:16]
    folder = usable_cache_dir() / "laws" / f"{law.name}-{digest}"
    paths = [folder / name for name in texts]
    if not all(path.exists() for path in paths):
        folder.parent.mkdir(parents=True, exist_ok=True)
        write_sources(texts, folder)
    return paths
