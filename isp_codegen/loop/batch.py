"""Batched runs: up to ``LANES`` runs of one closed loop stepped together across SIMD lanes.

A sweep flies many runs of one loop (the same controller, plant, gimbal structure and
step) that differ in their parameters (bodies, gains), their base motion (a sea's seed)
or their start. :func:`vector_step_source` writes the rewritten RK4 step
(``ClosedLoop.step_hoisted``) in lane-major form: each of CasADi's scalar work values
becomes one vector of ``LANES`` doubles (GCC's and Clang's vector extension; lane l of
input or output element i at ``[i * LANES + l]``), each of its statements one vector
operation of the same kind: comparisons as masks turned into CasADi's 1.0 or 0.0, the
rewrite's selects as bitwise ands. The step is compiled once per instruction set of
the x86-64 family (``target_clones``: the baseline, x86-64-v3 with AVX2 and x86-64-v4
with AVX-512, the one the CPU has chosen when the library loads), so a cache folder
stays portable across machines. Four lanes, one 256-bit register a value: eight
(one AVX-512 register) measure slower, the step's live values no longer fitting the
registers (``isp bench``, README).

Arithmetic: each lane computes each value with the same operation on the same
operands in the same order as CasADi's scalar C, compiled with ``-ffp-contract=off``
(no fused multiply-adds, as the scalar build under ``-std=c99``): vector additions,
multiplications, divisions and comparisons round as their scalar forms do. Only sin,
cos and tanh differ, and only in the default, fast mode: computed in vector arithmetic
(fdlibm's and Cephes' kernels, within 1 and 2 ulp of glibc's), where glibc's, one lane
at a time, took half of a batch's time. A batched run then differs from the run
flown alone by rounding in those functions, which the loop carries forward: the
states of the runs in tests/test_batch.py agree to ``BATCH_RTOL``. With
``exact=True`` the lanes call glibc's sin, cos (one sincos a lane, as gcc pairs them
in the scalar step) and tanh, and each run is the single run's to the last bit.

The batched driver (c/batch_driver.c) interpolates each lane's own knots with the
single run's ``motion_at`` and logs and takes its statistics with the same C. A lane
whose state goes non-finite stops there (its log ends as a single run's would) and
the others go on. :func:`fly_batch` flies runs that share a :func:`batch_key`;
:func:`fly_many` groups any runs by it and flies each group in batches (a group of
one, a loop this driver cannot batch, or no compiler: one at a time, ``simulate.fly``).
Not batched: the hardware loop (its driver samples the embedded C).
"""
from __future__ import annotations

import ctypes
import re
import time
from collections.abc import Sequence
from dataclasses import replace
from pathlib import Path

import numpy as np

from ..c_library import CompiledLibrary, CompileError, build_library
from ..errors import SimulationDiverged, UserError
from .closed_loop import MOTION_SIZE, ClosedLoop
from .compiled import Chunk, c_source, stats_size

#: Lanes of a batch: four doubles fill one AVX2 register (see the module docstring).
LANES = 4
#: A batched run's state against the same run flown alone, relative to the state's
#: largest component, in the fast mode: rounding of sin, cos and tanh (1 to 2 ulp,
#: some 1e-16 relative) carried through the loop's steps, measured at about 1e-15 on
#: the runs of tests/test_batch.py over 2.1 s and 1e-14 over 20 s; the bound leaves room
#: for a loop that amplifies it more.
BATCH_RTOL = 1e-9
#: What the batched library adds to the project's flags: no contraction of a * b + c
#: into one fused multiply-add (which rounds once where the scalar step rounds twice).
BATCH_FLAGS = ("-ffp-contract=off", "-fschedule-insns", "-fsched-pressure", "-fno-trapping-math")
#: The instruction sets the lane step is compiled for (gcc's function multi-versioning).
_CLONES = '__attribute__((target_clones("default", "arch=x86-64-v3", "arch=x86-64-v4")))'


class BatchUnsupported(Exception):
    """A loop the batched driver does not fly: its runs fly one at a time."""


_DECL = re.compile(r"^\s*casadi_real (a\d+(?:, a\d+)*);$")
_INPUT = re.compile(r"^\s*(a\d+)=arg\[(\d+)\]\? arg\[\2\]\[(\d+)\] : 0;$")
_ASSIGN = re.compile(r"^\s*(a\d+)=(.*);$")
_OUTPUT = re.compile(r"^\s*if \(res\[(\d+)\]!=0\) res\[\1\]\[(\d+)\]=(.*);$")
_TRIG = re.compile(r"^(sin|cos)\((a\d+)\)$")


def _function_body(source: str, exported: str) -> list[str]:
    """The lines of the CasADi function that ``exported`` calls, between its braces."""
    call = re.search(rf"int {exported}\(const casadi_real\*\* arg.*?\{{\s*return (\w+)\(",
                     source, re.S)
    if call is None:
        raise BatchUnsupported(f"{exported} not found in the generated C")
    start = re.search(rf"^static int {call.group(1)}\(.*?\{{\n", source, re.M)
    if start is None:
        raise BatchUnsupported(f"{call.group(1)} not found in the generated C")
    end = source.index("\n}\n", start.end())
    return source[start.end():end].splitlines()


_OPERAND = r"(a\d+|-?\d+\.?\d*(?:e[-+]?\d+)?)"
_VECTOR_FORMS = [
    (re.compile(rf"^\({_OPERAND}([*+/-]){_OPERAND}\)$"), "({0}{1}{2})"),
    (re.compile(rf"^\({_OPERAND}(<=|<|==|!=){_OPERAND}\)$"), "isp_bool({0}{1}{2})"),
    (re.compile(rf"^\({_OPERAND}&&{_OPERAND}\)$"), "isp_bool(({0}!=0)&({1}!=0))"),
    (re.compile(rf"^\({_OPERAND}\|\|{_OPERAND}\)$"), "isp_bool(({0}!=0)|({1}!=0))"),
    (re.compile(rf"^\(!{_OPERAND}\)$"), "isp_bool({0}==0)"),
    (re.compile(rf"^\(-{_OPERAND}\)$"), "(-{0})"),
    (re.compile(rf"^\({_OPERAND}\?{_OPERAND}:0\)$"), "isp_and({0}!=0,{1})"),
    (re.compile(rf"^casadi_sq\({_OPERAND}\)$"), "({0}*{0})"),
    (re.compile(rf"^(?:casadi_fabs|fabs)\({_OPERAND}\)$"), "isp_fabs({0})"),
    (re.compile(rf"^casadi_sign\({_OPERAND}\)$"), "isp_sign({0})"),
    (re.compile(rf"^(sqrt|sin|cos|tanh|exp|log|atan2|atan|asin|acos)\({_OPERAND}\)$"),
     "isp_{0}({1})"),
    (re.compile(r"^(a\d+)$"), "{0}"),
    (re.compile(rf"^{_OPERAND}$"), "isp_splat({0})"),
]


_VECTOR_HELPERS = r"""
typedef double isp_v __attribute__((vector_size(8 * BL)));
typedef __typeof__((isp_v){0} < (isp_v){0}) isp_m;
/* The lane blocks as the driver allocates them: aligned to a double only. */
typedef double isp_vu __attribute__((vector_size(8 * BL), aligned(8)));
/* Macros, not functions: each expands inside isp_cl_lanes, compiled for the
 * instruction set of its clone (a helper function would be the baseline's, and the
 * compiler splits a baseline's 8-wide vectors into scalars). */
#define isp_splat(c) ({ isp_v s_; int k_; for (k_ = 0; k_ < BL; ++k_) s_[k_] = (c); s_; })
/* A comparison's mask as CasADi's 1.0 or 0.0; x where m holds, else +0.0. */
#define isp_bool(m) ((isp_v)((m) & (isp_m)isp_splat(1.0)))
#define isp_and(m, x) ((isp_v)((m) & (isp_m)(x)))
#define isp_sel(m, a, b) ((isp_v)(((m) & (isp_m)(a)) | (~(m) & (isp_m)(b))))
#define isp_fabs(x) ((isp_v)((isp_m)(x) & ~(isp_m)isp_splat(-0.0)))
/* p op q ? a : b, lane by lane: written so, the compiler makes it one max, min or blend. */
#define isp_select(p, op, q, a, b) ({ const isp_v p_ = (p), q_ = (q), a_ = (a), b_ = (b); \
  isp_v r_; int l_; for (l_ = 0; l_ < BL; ++l_) r_[l_] = p_[l_] op q_[l_] ? a_[l_] : b_[l_]; \
  r_; })
/* casadi_sign: x<0 ? -1 : x>0 ? 1 : x */
#define isp_sign(x) isp_sel((x) < 0, isp_splat(-1.0), isp_sel((x) > 0, isp_splat(1.0), (x)))
/* libm, lane by lane (GNU statement expressions). */
#define ISP_LANEWISE(f, x) ({ isp_v r_ = (x); int l_; \
  for (l_ = 0; l_ < BL; ++l_) r_[l_] = f(r_[l_]); r_; })
#define isp_sqrt(x) ISP_LANEWISE(sqrt, x)
#define isp_sin(x) ISP_LANEWISE(sin, x)
#define isp_cos(x) ISP_LANEWISE(cos, x)
#define isp_tanh(x) ISP_LANEWISE(tanh, x)
#define isp_exp(x) ISP_LANEWISE(exp, x)
#define isp_log(x) ISP_LANEWISE(log, x)
#define isp_atan(x) ISP_LANEWISE(atan, x)
#define isp_asin(x) ISP_LANEWISE(asin, x)
#define isp_acos(x) ISP_LANEWISE(acos, x)
/* Below this |x| (under pi/4 = 0.785398...) the reduction by pi/2 is the identity. */
#define ISP_NO_REDUCTION 0.78
/* sin and cos of every lane in vector arithmetic (ISP_FAST_SINCOS): the argument
 * reduced by pi/2 in three parts (Cody and Waite, as fdlibm's __ieee754_rem_pio2 for
 * |x| < 2^20 pi/2), then fdlibm's kernels __kernel_sin and __kernel_cos (errors below
 * one ulp, not always libm's rounding); a lane beyond that range, or not finite, takes
 * libm's sin and cos. Where every lane is below ISP_NO_REDUCTION (a gimbal's and a
 * sea's angles mostly are) the reduction and the quadrant's selects are skipped: they
 * are the identity there, to the bit. */
#define isp_vsincos(x, s, c) do { \
  const isp_v x_ = (x); \
  const isp_m near_ = isp_fabs(x_) < ISP_NO_REDUCTION; \
  isp_v fn_, r_, w_, t_, y0_, y1_, z_, v_, rs_, ww_, rc_, hz_, one_, ks_, kc_, so_, co_; \
  isp_m q_, big_; \
  int l_, near_all_ = 1; \
  for (l_ = 0; l_ < BL; ++l_) near_all_ &= near_[l_] != 0; \
  if (near_all_) { \
    /* every lane below pi/4: the reduction's n is 0, and it gives y0 = x, y1 = +0 \
     * to the bit (x - 0 n, and the corrections are +0): skip it */ \
    y0_ = x_; y1_ = isp_splat(0.0); \
  } else { \
    fn_ = (x_ * 6.36619772367581382433e-01 + 0x1.8p52) - 0x1.8p52; \
    r_ = x_ - fn_ * 1.57079632673412561417e+00; \
    t_ = r_; w_ = fn_ * 6.07710050630396597660e-11; r_ = t_ - w_; \
    w_ = fn_ * 2.02226624879595063154e-21 - ((t_ - r_) - w_); \
    t_ = r_; w_ = fn_ * 2.02226624871116645580e-21; r_ = t_ - w_; \
    w_ = fn_ * 8.47842766036889956997e-32 - ((t_ - r_) - w_); \
    y0_ = r_ - w_; y1_ = (r_ - y0_) - w_; \
  } \
  z_ = y0_ * y0_; v_ = z_ * y0_; \
  rs_ = 8.33333333332248946124e-03 + z_ * (-1.98412698298579493134e-04 + z_ * \
        (2.75573137070700676789e-06 + z_ * (-2.50507602534068634195e-08 + z_ * \
        1.58969099521155010221e-10))); \
  ks_ = y0_ - ((z_ * (0.5 * y1_ - v_ * rs_) - y1_) - v_ * -1.66666666666666324348e-01); \
  ww_ = z_ * z_; \
  rc_ = z_ * (4.16666666666666019037e-02 + z_ * (-1.38888888888741095749e-03 + z_ * \
        2.48015872894767294178e-05)) + ww_ * ww_ * (-2.75573143513906633035e-07 + z_ * \
        (2.08757232129817482790e-09 + z_ * -1.13596475577881948265e-11)); \
  hz_ = 0.5 * z_; one_ = isp_splat(1.0); ww_ = one_ - hz_; \
  kc_ = ww_ + (((one_ - ww_) - hz_) + (z_ * rc_ - y0_ * y1_)); \
  if (near_all_) { \
    so_ = ks_; co_ = kc_;   /* quadrant 0: no swap, no sign */ \
  } else { \
    q_ = __builtin_convertvector(fn_, isp_m); \
    so_ = isp_sel((q_ & 1) != 0, kc_, ks_); \
    co_ = isp_sel((q_ & 1) != 0, ks_, kc_); \
    so_ = (isp_v)((isp_m)so_ ^ ((q_ & 2) << 62)); \
    co_ = (isp_v)((isp_m)co_ ^ (((q_ + 1) & 2) << 62)); \
    big_ = ~(isp_fabs(x_) < 0x1p20); \
    for (l_ = 0; l_ < BL; ++l_) { \
      if (big_[l_]) { so_[l_] = sin(x_[l_]); co_[l_] = cos(x_[l_]); } \
    } \
  } \
  *(s) = so_; *(c) = co_; \
  } while (0)
/* tanh of every lane in vector arithmetic (Cephes' tanh: a rational in x^2 below
 * |x| = 0.625, else 1 - 2 / (exp(2|x|) + 1) with Cephes' exp, 2^n put into the
 * exponent's bits; +-1 beyond |x| = 22, where tanh rounds to it), a few ulp from
 * libm's; a lane not finite takes libm's. Where every lane is on one branch (the
 * rational, or +-1) only that branch is computed: the same bits as the selects of
 * both. */
#define isp_vtanh(x) ({ \
  const isp_v x_ = (x), a_ = isp_fabs(x_); \
  const isp_m below_ = a_ < 0.625, beyond_ = (a_ >= 22.0) & (a_ < INFINITY); \
  isp_v t_; \
  int l_, below_all_ = 1, beyond_all_ = 1; \
  for (l_ = 0; l_ < BL; ++l_) { below_all_ &= below_[l_] != 0; beyond_all_ &= beyond_[l_] != 0; } \
  if (beyond_all_) {   /* every lane rounds to +-1: the sign of x on 1.0 */ \
    t_ = (isp_v)((isp_m)isp_splat(1.0) | ((isp_m)x_ & (isp_m)isp_splat(-0.0))); \
  } else { \
    const isp_v z_ = x_ * x_; \
    const isp_v small_ = x_ + x_ * z_ * (((-9.64399179425052238628e-1 * z_ \
        - 9.92877231001918586564e1) * z_ - 1.61468768441708447952e3) \
        / (((z_ + 1.12811678491632931402e2) * z_ + 2.23548839060100448583e3) * z_ \
           + 4.84406305325125486048e3)); \
    if (below_all_) {   /* every lane on the rational: the exponential is not needed */ \
      t_ = small_; \
    } else { \
      const isp_v e_ = isp_sel(a_ < 22.0, 2.0 * a_, isp_splat(0.0)); \
      const isp_v n_ = (e_ * 1.4426950408889634073599 + 0x1.8p52) - 0x1.8p52; \
      const isp_v r_ = (e_ - n_ * 6.93145751953125e-1) - n_ * 1.42860682030941723212e-6; \
      const isp_v rr_ = r_ * r_; \
      const isp_v p_ = r_ * ((1.26177193074810590878e-4 * rr_ + 3.02994407707441961300e-2) \
          * rr_ + 9.99999999999999999910e-1); \
      const isp_v q_ = ((3.00198505138664455042e-6 * rr_ + 2.52448340349684104192e-3) * rr_ \
          + 2.27265548208155028766e-1) * rr_ + 2.00000000000000000009e0; \
      const isp_v m_ = 1.0 + 2.0 * (p_ / (q_ - p_)); \
      const isp_v s_ = m_ * (isp_v)((__builtin_convertvector(n_, isp_m) + 1023) << 52); \
      const isp_v big_ = isp_sel(a_ < 22.0, 1.0 - 2.0 / (s_ + 1.0), isp_splat(1.0)); \
      const isp_v signed_ = (isp_v)((isp_m)big_ | ((isp_m)x_ & (isp_m)isp_splat(-0.0))); \
      const isp_m odd_ = ~(a_ < INFINITY); \
      t_ = isp_sel(below_, small_, signed_); \
      for (l_ = 0; l_ < BL; ++l_) if (odd_[l_]) t_[l_] = tanh(x_[l_]); \
    } \
    t_ = isp_sel(x_ == 0.0, x_, t_);   /* tanh(-0) = -0 */ \
  } \
  t_; })
#define isp_sincos(x, s, c) do { isp_v x_ = (x); int l_; \
  for (l_ = 0; l_ < BL; ++l_) { (*(s))[l_] = sin(x_[l_]); (*(c))[l_] = cos(x_[l_]); } \
  } while (0)
"""


def vector_step_source(casadi_source: str, n_in: int, n_out: int, exact: bool = False) -> str:
    """``isp_cl_lanes`` as :func:`lane_step_source`, each work value one vector of BL
    doubles (GCC's vector extension) that the compiler keeps in registers: each of
    CasADi's statements one vector operation of the same kind (comparisons as masks
    turned into CasADi's 1.0/0.0, selects as bitwise ands), libm's calls lane by lane,
    sin and cos of one angle in one loop.

    ``exact``: sin, cos and tanh are libm's, lane by lane (sin and cos of one angle one
    sincos call, as gcc pairs them in the scalar step; glibc's sincos gives sin's and
    cos's own values): each run's result is then the single run's to the last bit.
    Otherwise they are computed in vector arithmetic, ``isp_vsincos`` and ``isp_vtanh``
    (fdlibm's and Cephes' kernels, within 1 and 2 ulp of glibc's, not always its
    rounding).
    """
    sincos = "isp_sincos" if exact else "isp_vsincos"
    lines = _function_body(casadi_source, "isp_cl_hoisted")
    decls: list[str] = []
    body: list[str] = []
    pairs: list[str] = []
    partner: dict[tuple[str, str], str] = {}
    masks: dict[str, str] = {}       # work value -> the mask it was made from
    selects = _Selects()
    mask_names: list[str] = []
    for line in lines:
        text = line.strip()
        if not text or text.startswith("/*"):
            continue
        if text == "return 0;":
            break
        if m := _DECL.match(line):
            decls.extend(m.group(1).split(", "))
            continue
        if m := _INPUT.match(line):
            index = int(m.group(2))
            if index >= n_in:
                raise BatchUnsupported(f"input {index} of the step is not a lane block")
            body.append(f"{m.group(1)}=*(const isp_vu*)(in[{index}]+{int(m.group(3))}*BL);")
            masks.pop(m.group(1), None)
            selects.assigned(m.group(1), None)
            continue
        if m := _OUTPUT.match(line):
            index = int(m.group(1))
            value = _vector_expr(m.group(3), text)
            body.append(f"*(isp_vu*)(out[{index}]+{int(m.group(2))}*BL)={value};")
            continue
        if m := _ASSIGN.match(line):
            target, expr = m.groups()
            trig = _TRIG.match(expr)
            if trig and (trig.group(2), trig.group(1)) in partner:
                # The other half of a sin/cos pair already computed (the angle unchanged).
                body.append(f"{target}={partner.pop((trig.group(2), trig.group(1)))};")
                masks.pop(target, None)
                selects.assigned(target, None)
            elif trig and trig.group(2) != target:
                # sin and cos of one angle together: one sincos call a lane, as gcc
                # pairs them in the scalar step (glibc's sincos gives sin's and cos's
                # own values).
                kind, angle = trig.groups()
                other = "sin" if kind == "cos" else "cos"
                held = f"pair{len(pairs)}"
                pairs.append(held)
                sin, cos = (target, held) if kind == "sin" else (held, target)
                body.append(f"{sincos}({angle}, &{sin}, &{cos});")
                masks.pop(target, None)
                selects.assigned(target, None)
                partner[(angle, other)] = held
            else:
                mask = _mask_expr(expr, masks)
                piece = None
                if mask is not None:
                    # A comparison, kept as its mask too: a select or a logical
                    # operation on it later takes the mask (one instruction less).
                    name = f"mask{len(mask_names)}"
                    mask_names.append(name)
                    body.append(f"const isp_m {name}={mask};")
                    selects.define_mask(name, expr, masks)
                    value = f"isp_bool({name})"
                else:
                    select = _SELECT.match(expr)
                    fused = selects.fused(expr)
                    if select and select.group(1) in masks:
                        value = f"isp_and({masks[select.group(1)]},{select.group(2)})"
                        piece = (masks[select.group(1)], select.group(2))
                    elif fused is not None:
                        value = fused
                    else:
                        value = _vector_expr(expr, text)
                if not exact:
                    value = value.replace("isp_tanh(", "isp_vtanh(")
                if piece is not None and piece[1] == target:
                    selects.before_assign(target, body, decls)
                body.append(f"{target}={value};")
                masks.pop(target, None)
                selects.assigned(target, piece)
                if mask is not None:
                    masks[target] = name
            for key in [key for key in partner if key[0] == target]:
                del partner[key]   # the angle changed: its pair no longer holds
            continue
        raise BatchUnsupported(f"a statement the lanes do not translate: {text}")
    decls += pairs
    out = [_VECTOR_HELPERS,
           f"static {_CLONES_GUARD}void isp_cl_lanes(const double* const* in, "
           f"double* const* out) {{"]
    for k in range(0, len(decls), 8):
        out.append("  isp_v " + ", ".join(decls[k:k + 8]) + ";")
    out.extend(f"  {s}" for s in body)
    out.append("}")
    return _CLONES_PROLOGUE + "\n".join(out) + "\n"


class _Selects:
    """The rewrite's selects, fused: ``fmax``/``fmin`` and every ``c ? a : b`` come out of
    the rewrite (rewrite.py) as ``m = (p<q); y = (m?a:0); m = (!m); m = (m?b:0);
    y = (y+m)``, a comparison and two masked halves added. Their sum is
    ``(p<q ? a : b) + 0.0`` exactly (the other half is +0.0; the sum of +0.0 and x is
    x + 0.0, -0.0 turned +0.0 as the scalar sum turns it), which the compiler emits as
    one max, min or blend and one addition, where the halves take four instructions.
    This tracks, for each work value, the mask and operand of the half it holds and the
    comparison each mask was made from, with the versions of the values they read, so
    that a sum is fused only when every value it reads is still the one the halves read.
    """

    def __init__(self):
        self.version: dict[str, int] = {}
        self.compare: dict[str, tuple] = {}    # mask -> (p, its version, op, q, its version)
        self.negation: dict[str, str] = {}     # mask -> the mask it negates
        self.half: dict[str, tuple] = {}       # value -> (mask, operand, its version)
        self.keeps = 0
        self.kept: dict[str, str] = {}         # value -> the copy its last value is kept in

    def before_assign(self, target: str, body: list[str], decls: list[str]) -> None:
        """Before ``target`` is overwritten: when a comparison or a half still reads its
        value (the rewrite's ``y = (m?y:0)`` overwrites its own operand), keep the value
        in a fresh copy and read that instead (the compiler drops an unused copy)."""
        now = self._now(target)
        read_by = [mask for mask, (p, pv, _, q, qv) in self.compare.items()
                   if (p == target and pv == now) or (q == target and qv == now)]
        halves = [value for value, (_, operand, version) in self.half.items()
                  if operand == target and version == now and value != target]
        keep = f"keep{self.keeps}"
        self.keeps += 1
        decls.append(keep)
        body.append(f"{keep}={target};")
        self.kept[target] = keep
        for mask in read_by:
            p, pv, op, q, qv = self.compare[mask]
            self.compare[mask] = ((keep, 0) if p == target else (p, pv)) + (op,) + \
                ((keep, 0) if q == target else (q, qv))
        for value in halves:
            self.half[value] = (self.half[value][0], keep, 0)

    def _now(self, operand: str) -> int:
        return self.version.get(operand, 0)

    def define_mask(self, name: str, expr: str, masks: dict[str, str]) -> None:
        if m := _COMPARE.match(expr):
            p, op, q = m.groups()
            self.compare[name] = (p, self._now(p), op, q, self._now(q))
        elif (m := _NOT.match(expr)) and m.group(1) in masks:
            self.negation[name] = masks[m.group(1)]

    def assigned(self, target: str, half: tuple[str, str] | None) -> None:
        self.version[target] = self._now(target) + 1
        self.half.pop(target, None)
        if half is not None:
            mask, operand = half
            if operand == target:   # it read the value before this assignment
                operand = self.kept[target]
            self.half[target] = (mask, operand, self._now(operand))

    def fused(self, expr: str) -> str | None:
        """The fused select for ``(y+m)`` of two halves, or None."""
        m = _SUM.match(expr)
        if m is None or m.group(1) not in self.half or m.group(2) not in self.half:
            return None
        first, second = self.half[m.group(1)], self.half[m.group(2)]
        if self.negation.get(second[0]) == first[0]:
            taken, other = first, second
        elif self.negation.get(first[0]) == second[0]:
            taken, other = second, first
        else:
            return None
        compare = self.compare.get(taken[0])
        if compare is None:
            return None
        p, p_version, op, q, q_version = compare
        if (self._now(p), self._now(q)) != (p_version, q_version) or \
                self._now(taken[1]) != taken[2] or self._now(other[1]) != other[2]:
            return None
        return (f"(isp_select({_vector_operand(p)},{op},{_vector_operand(q)},"
                f"{_vector_operand(taken[1])},{_vector_operand(other[1])})+0.0)")


def _vector_operand(operand: str) -> str:
    return f"isp_splat({operand})" if _NUMBER.match(operand) else operand


_NUMBER = re.compile(r"^-?\d")
_SUM = re.compile(r"^\((a\d+)\+(a\d+)\)$")
_COMPARE = re.compile(rf"^\({_OPERAND}(<=|<|==|!=){_OPERAND}\)$")
_LOGIC = re.compile(rf"^\({_OPERAND}(&&|\|\|){_OPERAND}\)$")
_NOT = re.compile(rf"^\(!{_OPERAND}\)$")
_SELECT = re.compile(rf"^\({_OPERAND}\?{_OPERAND}:0\)$")


def _mask_expr(expr: str, masks: dict[str, str]) -> str | None:
    """The mask (``isp_m``) of a comparison or logical operation, from the masks of its
    operands where they are known; None for any other statement."""
    def truth(operand: str) -> str:
        return masks.get(operand, f"({operand}!=0)")

    if m := _COMPARE.match(expr):
        return f"({m.group(1)}{m.group(2)}{m.group(3)})"
    if m := _LOGIC.match(expr):
        op = "&" if m.group(2) == "&&" else "|"
        return f"({truth(m.group(1))}{op}{truth(m.group(3))})"
    if m := _NOT.match(expr):
        return f"(~{truth(m.group(1))})"
    return None


def _vector_expr(expr: str, text: str) -> str:
    for pattern, form in _VECTOR_FORMS:
        if m := pattern.match(expr.strip()):
            return form.format(*m.groups())
    raise BatchUnsupported(f"a statement the lanes do not translate: {text}")


#: target_clones where gcc or clang on x86-64 ELF can dispatch them (an ifunc resolved
#: when the library loads); elsewhere the baseline build alone.
_CLONES_PROLOGUE = (
    "#if defined(__x86_64__) && defined(__ELF__) && defined(__GNUC__) "
    "&& !defined(ISP_NO_CLONES)\n"
    f"#define ISP_LANE_CLONES {_CLONES}\n"
    "#else\n#define ISP_LANE_CLONES\n#endif\n")
_CLONES_GUARD = "ISP_LANE_CLONES "

BATCH_SOURCE = Path(__file__).resolve().parent / "c" / "batch_driver.c"


def batch_source(loop: ClosedLoop, lanes: int = LANES, exact: bool = False) -> str:
    """The batched translation unit: the single run's (``compiled.c_source``), the
    lane-major step, the batched driver."""
    if loop.hardware:
        raise BatchUnsupported("the hardware loop samples embedded C in its own driver")
    source = c_source(loop)
    n_in, n_out = loop.step_hoisted.n_in(), loop.step_hoisted.n_out()
    if (n_in, n_out) != (5, 2):
        raise BatchUnsupported(f"a step of {n_in} inputs and {n_out} outputs (the batched "
                               f"driver steps x, the motion thrice and pp to x and tau)")
    return (source + f"#define BL {int(lanes)}\n" + vector_step_source(source, n_in, n_out, exact)
            + BATCH_SOURCE.read_text())


_DOUBLE_P = np.ctypeslib.ndpointer(dtype=np.float64, flags="C_CONTIGUOUS")
_LONG_P = np.ctypeslib.ndpointer(dtype=np.int64, flags="C_CONTIGUOUS")
_LIBRARIES: dict[tuple, CompiledLibrary] = {}


def build_batch(loop: ClosedLoop, lanes: int = LANES, exact: bool = False,
                notify=None) -> CompiledLibrary:
    """Compile the loop's batched library (or load it from the cache), once per process."""
    key = (loop.controller, loop.plant, loop.sampled, loop.key, lanes, exact)
    if key in _LIBRARIES:
        return _LIBRARIES[key]
    start = time.perf_counter()
    mode = "sampled" if loop.sampled else "continuous"
    built = build_library(
        batch_source(loop, lanes, exact),
        f"isp_batch{lanes}{'_exact' if exact else ''}_{loop.controller}_{loop.plant}_{mode}_"
        f"{loop.key}",
        flags=BATCH_FLAGS, notify=notify,
        message=f"compiling the {loop.controller} closed loop ({loop.plant} plant on the "
                f"gimbal {loop.gimbal.name}) to C, {lanes} runs at a time")
    handle = built.handle
    handle.isp_cl_batch_run.restype = ctypes.c_longlong
    handle.isp_cl_batch_run.argtypes = [
        ctypes.c_longlong, _DOUBLE_P, ctypes.c_void_p, ctypes.c_void_p, _LONG_P,
        ctypes.c_void_p, ctypes.c_double, _DOUBLE_P, ctypes.c_longlong, ctypes.c_longlong, ctypes.c_longlong,
        ctypes.c_longlong, ctypes.c_longlong, ctypes.c_void_p, ctypes.c_void_p,
        ctypes.c_void_p, ctypes.c_void_p, _DOUBLE_P, _LONG_P, _LONG_P, _LONG_P]
    built = replace(built, seconds=time.perf_counter() - start)
    _LIBRARIES[key] = built
    return built


class BatchBackend:
    """Runs chunks of steps of up to ``lanes`` runs in the batched driver."""

    name = "compiled"

    def __init__(self, loop: ClosedLoop, library: CompiledLibrary, lanes: int = LANES,
                 exact: bool = False):
        self.loop, self.library, self.lanes, self.exact = loop, library, lanes, exact

    def run(self, xs: np.ndarray, knots: Sequence, h: float, ps: np.ndarray, n_steps: int,
            log_every: int, step_offset: int, sample_every: int, tau_prev: np.ndarray,
            alive: np.ndarray, logs: Sequence | None = None) -> list[Chunk | None]:
        """Advance each live lane's state by n_steps from global step ``step_offset``.

        ``xs`` (n, nx) the states, ``knots`` one ``Knots`` per lane covering the chunk,
        ``ps`` (n, np) the parameter vectors, ``tau_prev`` (n, joints) float64 updated in
        place, ``alive`` (n,) int64: lanes to step, cleared for a lane that diverges;
        ``logs``: per lane its run's ``simulate.RunLog`` (or None), whose next rows the
        lane's rows are written into, in place (then :meth:`RunLog.take` only counts them).
        Returns one Chunk per lane (None for a lane not alive at the start); a lane with a
        log has its Chunk's arrays as views of that log's new rows."""
        loop = self.loop
        n = len(xs)
        if not 1 <= n <= self.lanes:
            raise ValueError(f"a batch holds 1 to {self.lanes} runs, not {n}")
        x = np.ascontiguousarray(xs, dtype=np.float64).copy()
        p = np.ascontiguousarray(ps, dtype=np.float64)
        started = alive.copy()
        # The rows a lane logs: the global steps k with k % log_every == 0 in this chunk.
        rows = -(-(step_offset + n_steps) // log_every) - -(-step_offset // log_every)
        widths = (loop.state.size, loop.outputs.size, MOTION_SIZE, stats_size(loop.n))
        blocks = []   # per lane: (states, outputs, motion, stats), each (rows or more, width)
        for j in range(n):
            log = None if logs is None else logs[j]
            if log is not None and log.n + rows <= len(log.states):
                blocks.append(log.next_rows())
            else:
                blocks.append(tuple(np.empty((rows + 1, width)) for width in widths))
        pointers = [(ctypes.c_void_p * n)(*[b[k].ctypes.data for b in blocks])
                    for k in range(4)]
        t_arrays = [np.ascontiguousarray(k.t, dtype=np.float64) for k in knots]
        v_arrays = [np.ascontiguousarray(k.values, dtype=np.float64) for k in knots]
        t_ptr = (ctypes.c_void_p * n)(*[a.ctypes.data for a in t_arrays])
        v_ptr = (ctypes.c_void_p * n)(*[a.ctypes.data for a in v_arrays])
        n_knots = np.array([len(a) for a in t_arrays], dtype=np.int64)
        lane_knots = shared_knot_lanes(t_arrays, v_arrays, self.lanes)
        bad = np.empty(n, dtype=np.int64)
        logged = np.empty(n, dtype=np.int64)
        self.library.handle.isp_cl_batch_run(
            n, x, t_ptr, v_ptr, n_knots, None if lane_knots is None else lane_knots.ctypes.data,
            h, p, p.shape[1], n_steps, log_every, step_offset, sample_every, pointers[0],
            pointers[1], pointers[2], pointers[3], tau_prev, alive, bad, logged)
        return [Chunk(x[j], blocks[j][0][:logged[j]], blocks[j][1][:logged[j]],
                      blocks[j][3][:logged[j]], None if bad[j] < 0 else int(bad[j]),
                      blocks[j][2][:logged[j]]) if started[j] else None for j in range(n)]


def shared_knot_lanes(times: Sequence[np.ndarray], values: Sequence[np.ndarray],
                      lanes: int) -> np.ndarray | None:
    """The lanes' knot values lane-major, shape (knots, KNOT_SIZE, lanes), when every
    lane's knots lie at the same times (runs of one step on one kind of motion: the
    driver then interpolates all lanes at once); lanes past ``len(values)`` repeat the
    first's. None when the times differ."""
    first = times[0]
    if any(t.shape != first.shape or not np.array_equal(t, first) for t in times[1:]):
        return None
    padded = list(values) + [values[0]] * (lanes - len(values))
    return np.ascontiguousarray(np.stack(padded, axis=-1))


def batch_key(spec) -> tuple:
    """Runs with equal keys fly in one batch: one loop (controller, plant, sampling, the
    gimbal's structure) and one schedule (step, steps, log and sample periods)."""
    from ..controllers import controller_info

    return (controller_info(spec.controller).identity, spec.plant, spec.sampled,
            spec.gimbal_model.loop_key, spec.step, spec.n_steps, spec.log_every,
            spec.sample_every)


def batch_backend(spec, lanes: int = LANES, exact: bool = False) -> BatchBackend:
    """The batched backend of ``spec``'s loop (compiled, or loaded from the cache).

    Raises BatchUnsupported for a loop this driver does not fly, CompileError when
    there is no compiler."""
    from .loops import closed_loop

    loop = closed_loop(spec.controller, spec.plant, spec.sampled, spec.gimbal_model)
    return BatchBackend(loop, build_batch(loop, lanes, exact), lanes, exact)


def fly_batch(specs: Sequence, motions: Sequence, lanes: int = LANES,
              exact: bool = False) -> list:
    """Fly runs that share one :func:`batch_key`, up to ``lanes`` at a time.

    Returns, per run in order, its ``simulate.Result`` or the exception a single
    ``simulate.fly`` would raise for it (``SimulationDiverged``, a ``UserError`` of its
    start): a run that fails does not stop the others.
    """
    if len({batch_key(spec) for spec in specs}) > 1:
        raise ValueError("the runs of one batch must share their batch_key")
    backend = batch_backend(specs[0], lanes, exact)
    out: list = []
    for first in range(0, len(specs), lanes):
        out.extend(_fly_lanes(backend, specs[first:first + lanes],
                              motions[first:first + lanes]))
    return out


def _fly_lanes(backend: BatchBackend, specs, motions) -> list:
    """One batch of runs: :func:`simulate.fly`, lane by lane where it is the run's own."""
    from ..analysis.stability import check_step
    from ..motion.knots import interpolate, motion_knots
    from . import simulate as sim

    loop = backend.loop
    out: list = [None] * len(specs)
    lanes = []   # per live run: (index, spec, motion, gravity, q0, x0, p, limits, log)
    for i, (spec, motion) in enumerate(zip(specs, motions)):
        try:
            p = loop.parameter_vector(spec.bodies, spec.law_params, spec.options,
                                      spec.sample_time)
            motion, gravity, q0, x = sim.start_of_run(loop, motion, spec.start, None,
                                                      spec.law_params)
            limits = check_step(spec, q0)
        except UserError as exc:
            out[i] = exc
            continue
        lanes.append([i, spec, motion, gravity, q0, x, p, limits, sim.RunLog(spec, loop)])
    if not lanes:
        return out
    spec0 = lanes[0][1]
    n = len(lanes)
    tau_prev = np.full((n, loop.n), np.nan)
    alive = np.ones(n, dtype=np.int64)
    knots = [None] * n
    for done, steps in sim.chunks(spec0):
        for j in range(n):
            if alive[j]:
                try:
                    knots[j] = motion_knots(lanes[j][2], done, steps, spec0.step, lanes[j][3])
                except UserError as exc:   # a motion that cannot be sampled there
                    out[lanes[j][0]] = exc
                    alive[j] = 0
        live = [j for j in range(n) if alive[j]]
        if not live:
            break
        # A lane not stepped takes a live lane's knots (the driver does not read them).
        chunks = backend.run(np.array([lane[5] for lane in lanes]),
                             [knots[j] if alive[j] else knots[live[0]] for j in range(n)],
                             spec0.step, np.array([lane[6] for lane in lanes]), steps,
                             spec0.log_every, done, spec0.sample_every, tau_prev, alive,
                             [lane[8] for lane in lanes])
        for j in live:
            lane, chunk = lanes[j], chunks[j]
            lane[8].take(chunk.states, chunk.outputs, chunk.torque_stats, chunk.motion)
            if chunk.diverged_at is not None:
                out[lane[0]] = sim._diverged(loop, chunk.x, done + chunk.diverged_at, lane[1],
                                             lane[5], lane[7], chunk.motion)
            else:
                lane[5] = chunk.x
    for j in range(n):
        if not alive[j]:
            continue
        i, spec, motion, gravity, q0, x, p, limits, log = lanes[j]
        if spec.n_steps % spec.log_every == 0:  # the final state, as simulate.fly logs it
            m_end = interpolate(knots[j], np.array([spec.n_steps * spec.step]))[0]
            if spec.sampled and spec.n_steps % spec.sample_every == 0:
                x = np.array(loop.sample(x, m_end, p)).ravel()
            log.add(x[None, :], np.array(loop.output(x, m_end, p)).reshape(1, -1),
                    np.full((1, stats_size(loop.n)), np.nan), m_end[None, :])
        metadata = sim._metadata(loop, backend, motion, spec, q0)
        metadata["batch_lanes"] = backend.lanes
        metadata["batch_exact"] = backend.exact
        out[i] = sim._result(loop, log, spec, metadata)
    return out


def fly_many(specs: Sequence, motions: Sequence, lanes: int = LANES,
             exact: bool = False) -> list:
    """Fly any runs: those that share a :func:`batch_key` in batches of ``lanes``, the
    rest (a group of one, a loop the batched driver does not fly, no C compiler) one at
    a time through ``simulate.fly``. Returns each run's Result or exception, in order
    (as :func:`fly_batch`)."""
    from .simulate import fly

    out: list = [None] * len(specs)
    groups: dict[tuple, list[int]] = {}
    for i, spec in enumerate(specs):
        groups.setdefault(batch_key(spec), []).append(i)
    for indices in groups.values():
        flown = None
        if len(indices) > 1 and lanes > 1:
            try:
                flown = fly_batch([specs[i] for i in indices], [motions[i] for i in indices],
                                  lanes, exact)
            except (BatchUnsupported, CompileError):
                flown = None
        if flown is None:
            flown = []
            for i in indices:
                try:
                    flown.append(fly(specs[i], motions[i]))
                except (SimulationDiverged, UserError) as exc:
                    flown.append(exc)
        for i, result in zip(indices, flown):
            out[i] = result
    return out
