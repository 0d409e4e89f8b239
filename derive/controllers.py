"""The paper's controller laws as SymPy expressions (Eq. 16-29, 42; Table 3).

All vectors are per axis [roll, pitch, yaw]; the error is e = q - q_ref.

- ``afsmc``, adaptive fuzzy sliding mode:
      s = de + c e                                   (Eq. 17, c diagonal)
      tau = -((a + sigma) s + f u_f)                 (Eq. 25-27)
      df_ij/dt = gamma_ij s_i u_f,j                  (Eq. 28)
                 - (f_leak_i + e_mod_i |s_i|) (f_ij - f0_ij)
      dsigma_i/dt = eta_i s_i^2                      (Eq. 29)
                 - (leak_i + e_mod_i |s_i|) sigma_i
  u_f,i is the weighted mean (Eq. 42) of five triangular fuzzy sets on s_i. The
  second lines are the standard robust modifications of adaptive control, all off
  (0) by default and in the paper: leakage (sigma modification) and
  e-modification, and projection of the rates onto stated bounds
  (|f_ij - f0_ij| <= f_bound_i, sigma_i <= sigma_max_i; 0: no bound). See
  :func:`robust_rates` for why they bound the gains.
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


def projected(rate: sp.Expr, offset: sp.Expr, bound: sp.Expr, lower: bool = True) -> sp.Expr:
    """``rate`` projected onto ``-bound <= offset <= bound`` (``lower=False``: ``offset <=
    bound`` only); ``bound`` <= 0 is no bound. At the bound the outward part of the rate
    is dropped, the inward part kept: the standard projection of adaptive laws."""
    pieces = [(sp.Min(rate, 0), sp.And(bound > 0, offset >= bound))]
    if lower:
        pieces.append((sp.Max(rate, 0), sp.And(bound > 0, offset <= -bound)))
    return sp.Piecewise(*pieces, (rate, True))


def robust_rates(s, u_f, f, sigma, gamma, eta, leak, f0, f_leak, e_mod, f_bound, sigma_max):
    """The adaptation rates (df row-major, dsigma) with the robust modifications.

    Why they bound the gains. Write g = f_ij - f0_ij and the pump p = gamma_ij s_i u_f,j;
    |u_f,j| <= Phi_j (the largest |output| of row j), so |p| <= gamma_ij Phi_j |s_i|.

    - Leakage, f_leak_i = lambda > 0: dg/dt = p - lambda g, so
      |g(t)| <= |g(0)| exp(-lambda t) + gamma_ij Phi_j sup|s_i| / lambda: f stays within
      that distance of f0 whatever the sign of the pump, as long as s stays bounded.
      With gyro noise of density N [rad/s/sqrt(Hz)] sampled at f_s, s carries noise of
      rms N sqrt(f_s / 2) whose square the diagonal pump averages
      (s u_f ~ k s^2 near s = 0, k the fuzzy slope): without leakage g grows at
      gamma k N^2 f_s / 2 per second, without bound; with it g settles near that rate over
      lambda. The same holds for sigma with leak_i (it leaks towards 0, its start).
      f leaks towards f0, not 0: f0 carries the fuzzy term's gain (the paper's fastest
      pole), which a leak to 0 would take away.
    - e-modification, e_mod_i = nu > 0 [1/rad]: dg/dt = p - nu |s_i| g; since
      |p| <= gamma_ij Phi_j |s_i|, dg/dt < 0 whenever g > gamma_ij Phi_j / nu, so
      |g| <= max(|g(0)|, gamma_ij Phi_j / nu) for every s: a bound that needs no bound on
      s, and leakage that fades as the loop converges (s -> 0).
    - Projection, f_bound_i > 0: the outward rate is dropped at the bound, so
      |g| <= f_bound_i exactly in continuous time; a sampled update (forward Euler over
      T_s) overshoots by at most one sample's increment T_s |df/dt|. sigma_max_i bounds
      sigma likewise (sigma >= 0 needs no projection: its rates are >= 0 at sigma = 0).
    """
    n = len(s)
    df, dsigma = [], []
    for i in range(n):
        damping = f_leak[i] + e_mod[i] * sp.Abs(s[i])
        for j in range(n):
            k = n * i + j
            offset = f[k] - f0[k]
            df.append(projected(gamma[k] * s[i] * u_f[j] - damping * offset, offset, f_bound[i]))
        rate = eta[i] * s[i] ** 2 - (leak[i] + e_mod[i] * sp.Abs(s[i])) * sigma[i]
        dsigma.append(projected(rate, sigma[i], sigma_max[i], lower=False))
    return sp.Matrix(df), sp.Matrix(dsigma)


def sliding_mode_law(fuzzy: bool) -> LawSpec:
    """The adaptive sliding-mode law, with fuzzy (afsmc) or sign (smc) switching term."""
    e, de = _vec("e", 3), _vec("de", 3)
    sigma, f = _vec("sigma", 3), _vec("f", 9)          # f row-major: f[3 i + j] = f_ij
    c, a, eta, leak = _vec("c", 3), _vec("a", 3), _vec("eta", 3), _vec("leak", 3)
    gamma = _vec("gamma", 9)
    f0, f_leak, e_mod = _vec("f0", 9), _vec("f_leak", 3), _vec("e_mod", 3)
    f_bound, sigma_max = _vec("f_bound", 3), _vec("sigma_max", 3)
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
    df, dsigma = robust_rates(s, u_f, f, sigma, gamma, eta, leak, f0, f_leak, e_mod, f_bound,
                              sigma_max)
    inputs = (("e", e), ("de", de), ("sigma", sigma), ("f", f), ("c", c), ("a", a),
              ("gamma", gamma), ("eta", eta), ("leak", leak))
    inputs += (("breakpoints", breakpoints), ("outputs", outputs))
    # The robust modifications (see robust_rates), after the paper's inputs.
    inputs += (("f0", f0), ("f_leak", f_leak), ("e_mod", e_mod), ("f_bound", f_bound),
               ("sigma_max", sigma_max))
    name = "afsmc_law" if fuzzy else "smc_law"
    what = "fuzzy weighted mean (Eq. 42)" if fuzzy else "Phi_PB sign(s)"
    return LawSpec(
        name,
        f"Adaptive sliding-mode law with u_f = {what}: torque [N m] and the adaptation "
        "rates (Eq. 17, 25-29) with optional leakage, e-modification and projection. "
        "f and f0 are 3x3 row-major.",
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
