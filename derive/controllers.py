"""The paper's controller laws as SymPy expressions (Eq. 16-29, 42; Table 3).

All vectors are per axis [roll, pitch, yaw]; the error is e = q - q_ref.

- ``afsmc``, adaptive fuzzy sliding mode:
      s = de + c e                                   (Eq. 17, c diagonal)
      tau = -((a + sigma) s + f u_f)                 (Eq. 25-27)
      df_ij/dt = gamma_ij s_i u_f,j                  (Eq. 28)
      dsigma_i/dt = eta_i s_i^2 - leak_i sigma_i     (Eq. 29, leak = 0 in the paper)
  u_f,i is the weighted mean (Eq. 42) of five triangular fuzzy sets on s_i.
- ``smc``: the same law with u_f,i = Phi_i,PB sign(s_i), the chattering baseline.
- ``pid``: tau = -(kp e + ki integral(e) + kd de).

How the ambiguities of the paper are settled (see also the README):

- Sign: Eq. (32) writes dV1/dt = s^T (B - u_o - u_c) with tau = -(u_o + u_c); a
  positive s (angle ahead of the reference) must give a negative torque, so the
  law enters with a minus.
- Index of u_f in the adaptation law: Eq. (28) prints u_f,i, but then all f_ij
  of a row would adapt alike and the cross-axis gains f_ij (i != j) of Table 3's
  gamma could never differ from the diagonal ones; u_c,i = sum_j f_ij u_f,j
  (Eq. 27) makes d/dt f_ij = gamma_ij s_i u_f,j the gradient law that cancels
  the s_i f~_ij u_f,j term of dV/dt. We use u_f,j.
- Membership functions: Table 3 gives seven breakpoints [a1..a7] per axis for
  five sets. Set k (NB, NM, ZO, PM, PB) has its feet at a_k and a_(k+2) and
  its peak at a_(k+1); s is clamped to [a2, a6] so that the outer sets
  saturate. Neighbouring sets then sum to one, and u_f is the piecewise-linear
  interpolation of Phi over the peaks a2..a6. The breakpoints and the outputs
  are inputs of the generated function, so any such set can be flown.
"""
from __future__ import annotations

from dataclasses import dataclass

import sympy as sp

N_SETS = 5
N_BREAKPOINTS = N_SETS + 2


def _vec(name: str, n: int) -> sp.Matrix:
    return sp.Matrix(sp.symbols(f"{name}_0:{n}", real=True))


def triangle(x: sp.Expr, left: sp.Expr, peak: sp.Expr, right: sp.Expr) -> sp.Expr:
    """Triangular membership: 0 at the feet ``left``, ``right``; 1 at ``peak``."""
    rising = (x - left) / (peak - left)
    falling = (right - x) / (right - peak)
    return sp.Max(0, sp.Min(rising, falling))


def fuzzy_output(s: sp.Expr, breakpoints: list, outputs: list) -> sp.Expr:
    """Weighted mean of the five sets' outputs (Eq. 42) at s clamped to [a2, a6]."""
    clamped = sp.Min(sp.Max(s, breakpoints[1]), breakpoints[5])
    weights = [triangle(clamped, *breakpoints[k:k + 3]) for k in range(N_SETS)]
    total = sp.Add(*weights)
    # Inside [a2, a6] at least one set is active (they sum to one), so the floor
    # only guards a user's degenerate breakpoints against 0/0.
    return sp.Add(*(phi * mu for phi, mu in zip(outputs, weights))) / sp.Max(total, 1e-12)


@dataclass(frozen=True)
class LawSpec:
    """A controller law: named inputs (columns of symbols), named outputs."""

    name: str
    doc: str
    inputs: tuple[tuple[str, sp.Matrix], ...]
    outputs: tuple[tuple[str, sp.Matrix], ...]


def sliding_mode_law(fuzzy: bool) -> LawSpec:
    """The adaptive sliding-mode law, with fuzzy (afsmc) or sign (smc) switching term."""
    e, de = _vec("e", 3), _vec("de", 3)
    sigma, f = _vec("sigma", 3), _vec("f", 9)          # f row-major: f[3 i + j] = f_ij
    c, a, eta, leak = _vec("c", 3), _vec("a", 3), _vec("eta", 3), _vec("leak", 3)
    gamma = _vec("gamma", 9)
    breakpoints = _vec("breakpoints", 3 * N_BREAKPOINTS)   # row-major per axis
    outputs = _vec("outputs", 3 * N_SETS)
    s = sp.Matrix([de[i] + c[i] * e[i] for i in range(3)])
    if fuzzy:
        u_f = sp.Matrix([
            fuzzy_output(s[i], list(breakpoints[N_BREAKPOINTS * i:N_BREAKPOINTS * (i + 1)]),
                         list(outputs[N_SETS * i:N_SETS * (i + 1)]))
            for i in range(3)])
    else:
        u_f = sp.Matrix([outputs[N_SETS * i + N_SETS - 1] * sp.sign(s[i]) for i in range(3)])
    f_mat = sp.Matrix(3, 3, list(f))
    tau = -(sp.Matrix([(a[i] + sigma[i]) * s[i] for i in range(3)]) + f_mat * u_f)
    df = sp.Matrix([gamma[3 * i + j] * s[i] * u_f[j] for i in range(3) for j in range(3)])
    dsigma = sp.Matrix([eta[i] * s[i] ** 2 - leak[i] * sigma[i] for i in range(3)])
    inputs = (("e", e), ("de", de), ("sigma", sigma), ("f", f), ("c", c), ("a", a),
              ("gamma", gamma), ("eta", eta), ("leak", leak))
    inputs += (("breakpoints", breakpoints), ("outputs", outputs))
    name = "afsmc_law" if fuzzy else "smc_law"
    what = "fuzzy weighted mean (Eq. 42)" if fuzzy else "Phi_PB sign(s)"
    return LawSpec(
        name,
        f"Adaptive sliding-mode law with u_f = {what}: torque [N m] and the adaptation "
        "rates (Eq. 17, 25-29). f is 3x3 row-major.",
        inputs,
        (("tau", tau), ("dsigma", dsigma), ("df", df), ("s", s), ("u_f", u_f)),
    )


def pid_law() -> LawSpec:
    e, de, integral = _vec("e", 3), _vec("de", 3), _vec("integral", 3)
    kp, ki, kd = _vec("kp", 3), _vec("ki", 3), _vec("kd", 3)
    tau = -sp.Matrix([kp[i] * e[i] + ki[i] * integral[i] + kd[i] * de[i] for i in range(3)])
    return LawSpec(
        "pid_law",
        "PID law tau = -(kp e + ki integral(e) + kd de) [N m]; dintegral = e.",
        (("e", e), ("de", de), ("integral", integral), ("kp", kp), ("ki", ki), ("kd", kd)),
        (("tau", tau), ("dintegral", e)),
    )


def controller_laws() -> list[LawSpec]:
    return [sliding_mode_law(fuzzy=True), sliding_mode_law(fuzzy=False), pid_law()]
