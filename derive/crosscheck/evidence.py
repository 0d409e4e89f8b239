"""Step 4, evidence: where a printed formula differs, which side is right.

Re-runnable checks that do not depend on either side being right: the kinetic
energy's Hessian (A_Ypsi), the independent Lagrange route (derive/lagrange.py),
conservation of kinetic energy with the base still and no torque or friction, and
the mass matrix's eigenvalues for a gimbal that Assumption 2 excludes. The notes of
A_Ypsi (``a_terms``) and MZY (``torques``) quote them.
"""
from __future__ import annotations

from functools import lru_cache

import numpy as np
import sympy as sp

from .. import paper
from ..dynamics import kinetic_energy
from ..functions import Derivation, derive_all
from ..lagrange import derive_dynamics_lagrange
from .sampling import Samples, Values, differences, evaluate
from .symbolic import symbolic_difference
from .torques import printed_torques

#: A valid gimbal (each body's inertias satisfy the triangle inequality) whose pitch
#: gimbal is larger than its yaw gimbal, I_Px > I_Yz: what Assumption 2 excludes
#: [kg m^2], in the order of ``isp_codegen.params.PAPER_INERTIA``.
LARGE_PITCH_GIMBAL = (4e-4, 2.53e-4, 2.53e-4, 8e-3, 5e-3, 5e-3, 1.5e-3, 1.5e-3, 2e-3)
#: The pitch angle at which that gimbal is looked at [deg].
LARGE_PITCH_ANGLE_DEG = -80.0


@lru_cache(maxsize=1)
def lagrange_route():
    """The Lagrange route of ``derive_all()``'s chain (about a second; once per process)."""
    d = derive_all()
    return derive_dynamics_lagrange(d.chain, d.kinematics)


def power_residual(d: Derivation, values: Values, mass: sp.Matrix, gen: sp.Matrix) -> float:
    """max |dT/dt| / max(|dT/dq . dq| + |dT/d dq . ddq|) with ddq = mass^-1 gen.

    With the base still and no torque or friction the kinetic energy T of the
    gimbals is conserved; the ratio says how far a model is from that, against the
    size of the two terms that have to cancel. ``mass`` is 3 x 3 [kg m^2], ``gen``
    3 x 1 [N m], both in [phi, theta, psi].
    """
    s = d.chain.syms
    energy = kinetic_energy(d.chain, d.kinematics)
    m = evaluate(mass, values).reshape(-1, 3, 3)
    b = evaluate(gen, values)
    ddq = np.linalg.solve(m, b[:, :, None])[:, :, 0]
    dq = np.column_stack([values[x] for x in s.dq])
    by_angle = evaluate(sp.Matrix([sp.diff(energy, a) for a in s.q]), values)
    by_rate = evaluate(sp.Matrix([sp.diff(energy, r) for r in s.dq]), values)
    first, second = np.sum(by_angle * dq, axis=1), np.sum(by_rate * ddq, axis=1)
    return float(np.max(np.abs(first + second)) / np.max(np.abs(first) + np.abs(second)))


def gather(d: Derivation, samples: Samples, gen_values: np.ndarray) -> dict:
    """Every piece of evidence, by name; the tests and the notes read them.

    Parameters
    ----------
    d : Derivation
        ``derive_all()``.
    samples : Samples
        The cross-check's samples (``general``, ``still`` and ``operating_a_ypsi``).
    gen_values : numpy.ndarray
        The derived generalized torques at ``samples.general`` [N m], shape (n, 3).
    """
    s = d.chain.syms
    angles = tuple(s.q)
    values = samples.general
    lag = lagrange_route()
    printed_a = paper.a_terms(s)
    derived_a_ypsi = d.dynamics.a_terms["A_Ypsi"]
    ev = {}
    # A_Ypsi: the kinetic energy's Hessian, and the Lagrange route.
    energy = kinetic_energy(d.chain, d.kinematics)
    hessian_psi = sp.diff(energy, s.dq[2], 2)
    ev["hessian_minus_derived"] = symbolic_difference(hessian_psi, derived_a_ypsi, angles).remainder
    ev["hessian_minus_printed"] = symbolic_difference(printed_a["A_Ypsi"], hessian_psi,
                                                      angles).remainder
    lag_a = evaluate(lag.mass_matrix[2, 2], values)
    ev["lagrange_a_ypsi_vs_derived"] = differences(evaluate(derived_a_ypsi, values), lag_a)[1]
    ev["lagrange_a_ypsi_vs_printed"] = differences(evaluate(printed_a["A_Ypsi"], values), lag_a)[1]
    # Assumption 2 is not needed with the derived A_Ypsi.
    phi, theta = s.q[0], s.q[1]
    i_rx, i_ry, i_rz, i_px, _, i_pz, _, _, i_yz = s.inertia
    sum_of_positives = (i_yz + i_px * sp.sin(theta) ** 2 + sp.cos(theta) ** 2
                        * (i_pz + i_ry * sp.sin(phi) ** 2 + i_rz * sp.cos(phi) ** 2))
    ev["reduced_is_sum_of_positives"] = symbolic_difference(
        derived_a_ypsi - i_rx * sp.sin(theta) ** 2, sum_of_positives, angles).zero
    # A gimbal with I_Px > I_Yz: eigenvalues of M with the printed and the derived A_Ypsi.
    big = {sym: np.array([v]) for sym, v in zip(s.inertia, LARGE_PITCH_GIMBAL)}
    big.update({s.q[0]: np.array([0.3]), s.q[1]: np.array([np.deg2rad(LARGE_PITCH_ANGLE_DEG)]),
                s.q[2]: np.array([0.0])})
    m_derived = evaluate(d.dynamics.mass_matrix, big).reshape(3, 3)
    m_printed = m_derived.copy()
    m_printed[2, 2] = evaluate(printed_a["A_Ypsi"], big)[0, 0]
    ev["large_pitch_min_eig_derived"] = float(np.min(np.linalg.eigvalsh(m_derived)))
    ev["large_pitch_min_eig_printed"] = float(np.min(np.linalg.eigvalsh(m_printed)))
    ev["large_pitch_a_ypsi_printed"] = float(m_printed[2, 2])
    # Power balance, still base, no torque or friction: d/dt T = 0 along the motion.
    # Table 2's gimbal: with random gimbals the printed A_Ypsi can make M singular,
    # and the residual would then measure that rather than the energy balance.
    still = samples.still
    mass, gen = d.dynamics.mass_matrix, d.dynamics.generalized_torques
    ev["power_derived"] = power_residual(d, still, mass, gen)
    m_with_printed_a = mass.copy()
    m_with_printed_a[2, 2] = printed_a["A_Ypsi"]
    ev["power_printed_a_ypsi"] = power_residual(d, still, m_with_printed_a, gen)
    printed_m = printed_torques(s, d.kinematics)
    gen_printed_mzy = gen.copy()
    gen_printed_mzy[2] = printed_m["MZY"]
    ev["power_printed_mzy"] = power_residual(d, still, mass, gen_printed_mzy)
    k = d.kinematics
    terms = paper.mzy_terms(s, k.w_yaw, k.w_pitch, k.w_roll)
    terms["s_theta_roll"] = -terms["s_theta_roll"]
    gen_roll_fixed = gen.copy()
    gen_roll_fixed[2] = sp.Add(*terms.values())
    ev["power_mzy_roll_sign_fixed"] = power_residual(d, still, mass, gen_roll_fixed)
    # The printed A_Ypsi on Table 2's gimbal over the operating range.
    op = samples.operating_a_ypsi
    ev["printed_a_ypsi_operating"] = differences(evaluate(printed_a["A_Ypsi"], op),
                                                 evaluate(derived_a_ypsi, op))[1]
    # MZY against the Lagrange route, everywhere.
    lag_mzy = evaluate(lag.generalized_torques[2], values)
    ev["lagrange_mzy_vs_derived"] = differences(gen_values[:, [2]], lag_mzy)[1]
    ev["lagrange_mzy_vs_printed"] = differences(evaluate(printed_m["MZY"], values), lag_mzy)[1]
    return ev
