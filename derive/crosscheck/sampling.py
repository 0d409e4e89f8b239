"""Step 2, numeric: seeded random inputs, evaluation at them, and the differences.

Every comparison is also made at ``N_SAMPLES`` seeded random states, base motions,
torques and gimbals (angles over the whole circle, inertias 1e-4 to 1e-2 kg m^2).

The differences in the report: ``max_abs_diff`` is the largest |paper - derived|
over the samples and entries; ``max_rel_diff`` the largest
|paper - derived| / max(|paper|, |derived|, 1e-3 RMS(derived)), the floor keeping
a sample where the value happens to cross zero from calling round-off a relative
difference.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import sympy as sp

from ..functions import Derivation, FunctionSpec

#: Every random input of the cross-check comes from this seed.
SEED = 20260303
#: Random states per comparison: enough that a difference confined to a corner of
#: the state space (a sign on a term that needs base motion and a pitch angle) shows.
N_SAMPLES = 2000
#: The paper's operating range, Eq. (11) and (15): pitch between -10 and 0 degrees.
OPERATING_PITCH_DEG = (-10.0, 0.0)
#: Beyond the operating range, for scale only: pitch within 80 degrees of level.
WIDE_PITCH_DEG = (-80.0, 80.0)
#: The paper's gimbal, Table 2 [kg m^2] (the same values as isp_codegen.params,
#: repeated because the derivation does not depend on the run time's parameters;
#: a test keeps the two equal).
PAPER_INERTIA = (4e-4, 2.53e-4, 2.53e-4, 4.98e-3, 2.02e-3, 3.46e-3, 6.55e-3, 1.46e-3, 5.46e-3)

#: Inputs at each sample: symbol -> values, shape (n,) each.
Values = dict[sp.Symbol, np.ndarray]


def random_values(rng: np.random.Generator, d: Derivation, n: int, *,
                  inertia=None, pitch_deg=None, still_base: bool = False,
                  no_torque: bool = False, axisymmetric_roll: bool = False) -> Values:
    """Seeded random inputs for every symbol of the derivation, shape (n,) each.

    Angles over the whole circle (pitch in ``pitch_deg`` if given) [rad]; joint rates
    +-3 rad/s and accelerations +-10 rad/s^2; base rates +-2 rad/s and their
    derivatives +-5 rad/s^2; torques +-0.5 N m; friction 0-0.05. Inertias log-uniform
    1e-4 to 1e-2 kg m^2 unless given; ``axisymmetric_roll`` sets I_Rz = I_Ry
    (Assumption 1).
    """
    s = d.chain.syms
    values: Values = {}

    def put(symbols, array):
        for k, sym in enumerate(symbols):
            values[sym] = np.ascontiguousarray(array[:, k])

    angles = rng.uniform(-np.pi, np.pi, (n, 3))
    if pitch_deg is not None:
        angles[:, 1] = np.deg2rad(rng.uniform(*pitch_deg, n))
    put(s.q, angles)
    put(s.dq, rng.uniform(-3, 3, (n, 3)))
    put(s.ddq, rng.uniform(-10, 10, (n, 3)))
    base_scale = 0.0 if still_base else 1.0
    put(s.w, base_scale * rng.uniform(-2, 2, (n, 3)))
    put(s.dw, base_scale * rng.uniform(-5, 5, (n, 3)))
    drive_scale = 0.0 if no_torque else 1.0
    put(s.tau, drive_scale * rng.uniform(-0.5, 0.5, (n, 3)))
    put(s.viscous, drive_scale * rng.uniform(0, 0.05, (n, 3)))
    put(s.coulomb, drive_scale * rng.uniform(0, 0.05, (n, 3)))
    inertias = (np.tile(np.asarray(inertia, float), (n, 1)) if inertia is not None
                else 10 ** rng.uniform(-4, -2, (n, 9)))
    if axisymmetric_roll:
        inertias[:, 2] = inertias[:, 1]
    put(s.inertia, inertias)
    return values


@dataclass(frozen=True)
class Samples:
    """The cross-check's random samples, ``N_SAMPLES`` each, one draw per purpose.

    They are drawn from one generator seeded with ``SEED``, in the order of the
    fields below: the order is part of every figure of the report, so a new sample
    goes at the end. "Table 2" is ``PAPER_INERTIA``; "operating" is pitch in
    ``OPERATING_PITCH_DEG``.
    """

    #: Any gimbal, state, base motion and torque: every comparison.
    general: Values
    #: Gimbals with I_Ry = I_Rz (Assumption 1): Eq. (12) against the full model.
    axisymmetric: Values
    #: Table 2, operating: Eq. (12) with the printed A_Ypsi.
    operating_eq12: Values
    #: I_Ry = I_Rz and theta = 0, where Eq. (22)'s approximations are exact.
    level: Values
    #: Table 2, operating: Eq. (22)'s approximation and det F (Eq. 23).
    operating: Values
    #: Table 2, pitch in ``WIDE_PITCH_DEG``: Eq. (22)'s approximation, for scale.
    wide: Values
    #: Table 2, base still, no torque or friction: kinetic energy is conserved.
    still: Values
    #: Table 2, operating: the printed A_Ypsi's error.
    operating_a_ypsi: Values


def draw_samples(d: Derivation, seed: int = SEED, n: int = N_SAMPLES) -> Samples:
    """Every random input of the cross-check, drawn in ``Samples``' order."""
    rng = np.random.default_rng(seed)
    general = random_values(rng, d, n)
    axisymmetric = random_values(rng, d, n, axisymmetric_roll=True)
    operating_eq12 = random_values(rng, d, n, inertia=PAPER_INERTIA, pitch_deg=OPERATING_PITCH_DEG)
    level = random_values(rng, d, n, axisymmetric_roll=True)
    level[d.chain.syms.q[1]] = np.zeros(n)
    operating = random_values(rng, d, n, inertia=PAPER_INERTIA, pitch_deg=OPERATING_PITCH_DEG)
    wide = random_values(rng, d, n, inertia=PAPER_INERTIA, pitch_deg=WIDE_PITCH_DEG)
    still = random_values(rng, d, n, inertia=PAPER_INERTIA, still_base=True, no_torque=True)
    operating_a_ypsi = random_values(rng, d, n, inertia=PAPER_INERTIA,
                                     pitch_deg=OPERATING_PITCH_DEG)
    return Samples(general, axisymmetric, operating_eq12, level, operating, wide, still,
                   operating_a_ypsi)


def evaluate(expr, values: Values) -> np.ndarray:
    """Evaluate a scalar or matrix expression at every sample: shape (n, entries).

    A matrix's entries are taken row by row.
    """
    entries = list(expr) if isinstance(expr, sp.MatrixBase) else [expr]
    n = len(next(iter(values.values())))
    columns = []
    for entry in entries:
        symbols = sorted(entry.free_symbols, key=str)
        f = sp.lambdify(symbols, entry, "numpy")
        out = f(*(values[sym] for sym in symbols))
        columns.append(np.broadcast_to(np.asarray(out, float), (n,)))
    return np.column_stack(columns)


def evaluate_spec(spec: FunctionSpec, output: str, values: Values) -> np.ndarray:
    """A generated function's output at every sample, through its intermediates."""
    scope = dict(values)
    for symbol, expr in spec.intermediates:
        scope[symbol] = evaluate(expr, scope)[:, 0]
    return evaluate(dict(spec.outputs)[output], scope)


def with_torques(values: Values, placeholders, torques: np.ndarray) -> Values:
    """``values`` with the placeholders of [MXR, MYP, MZY] set to ``torques`` (n, 3) [N m]."""
    scope = dict(values)
    scope.update({p: torques[:, k] for k, p in enumerate(placeholders)})
    return scope


def differences(paper_values: np.ndarray, derived_values: np.ndarray) -> tuple[float, float]:
    """(max |paper - derived|, max relative difference) as the module docstring defines.

    Both arguments have shape (n, entries).
    """
    diff = np.abs(paper_values - derived_values)
    rms = np.sqrt(np.mean(derived_values ** 2, axis=0))
    scale = np.maximum(np.maximum(np.abs(paper_values), np.abs(derived_values)), 1e-3 * rms)
    with np.errstate(invalid="ignore", divide="ignore"):
        rel = np.where(diff == 0, 0.0, diff / scale)
    return float(np.max(diff)), float(np.max(rel))


def rounded(x: float) -> float:
    """Three significant digits: what the report gives of a difference."""
    return float(f"{x:.3g}")
