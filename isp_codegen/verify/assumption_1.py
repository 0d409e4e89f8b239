"""Assumption 1, I_Ry = I_Rz (Eq. 8): the roll gimbal is axisymmetric.

Under it the pitch-yaw coupling A_Ppsi = A_Ytheta = (I_Ry - I_Rz) sin(phi) cos(phi)
cos(theta) vanishes, and the paper's Eq. (12) follows.
"""
from __future__ import annotations

import numpy as np

from ..params import Gimbal
from . import grid
from .check import MODEL_ERROR_TOLERANCE, Check, verdict
from .envelope import Envelope

#: Assumption 1 holds when the worst-case relative ddq error of dropping the
#: I_Ry - I_Rz terms, max over the angles of ||M_s^-1 (M - M_s)||_2, is at most this.
ASSUMPTION_1_TOLERANCE = MODEL_ERROR_TOLERANCE


def check_assumption_1(gimbal: Gimbal, envelope: Envelope) -> Check:
    """Assumption 1, I_Ry = I_Rz (Eq. 8): how different they are, and what that costs.

    The simplified model drops A_Ppsi = A_Ytheta = (I_Ry - I_Rz) sin(phi) cos(phi)
    cos(theta) and sets I_Rz = I_Ry in A_Ptheta and A_Ypsi. Its ddq error is
    ddq_s - ddq = M_s^-1 (M - M_s) ddq for whatever torques and base motion, so
    ||M_s^-1 (M - M_s)||_2 is the exact worst-case relative ddq error at that angle;
    the check takes its maximum over the (roll, pitch) grid.
    """
    inertia = gimbal.inertia
    i_ry, i_rz = inertia[1], inertia[2]
    rel_diff = abs(i_ry - i_rz) / max(i_ry, i_rz)
    points, terms = grid.grid_terms(inertia, envelope)
    coupling = np.abs(terms["A_Ppsi"])
    diagonal = np.sqrt(terms["A_Ptheta"] * terms["A_Ypsi"])
    coupling_rel = coupling / diagonal
    mass = terms["M"]
    mass_s = grid.grid_terms(grid.simplified_inertia(inertia), envelope)[1]["M"]
    bound = grid.spectral_norms(np.linalg.solve(mass_s, mass - mass_s))
    # argmax picks a NaN if there is one: a point that could not be computed is
    # reported (and fails the check), never skipped.
    worst = int(np.argmax(bound))
    k_coupling = int(np.argmax(coupling_rel))
    return Check(
        key="assumption_1",
        title="Assumption 1: I_Ry = I_Rz (Eq. 8)",
        status=verdict(bound[worst] <= ASSUMPTION_1_TOLERANCE),
        margin=float(ASSUMPTION_1_TOLERANCE - bound[worst]),
        margin_unit="relative ddq error below the tolerance",
        value=float(bound[worst]),
        limit=f"worst-case relative ddq error <= {ASSUMPTION_1_TOLERANCE:g}",
        summary=(f"|I_Ry - I_Rz| / max = {rel_diff:.3g}; dropped coupling A_Ppsi = A_Ytheta up to "
                 f"{coupling_rel[k_coupling]:.3g} of sqrt(A_Ptheta A_Ypsi); worst-case relative "
                 f"ddq error of the simplified model {bound[worst]:.3g} "
                 f"(tolerance {ASSUMPTION_1_TOLERANCE:g})"),
        figures={
            "I_Ry": float(i_ry), "I_Rz": float(i_rz),
            "relative_difference": float(rel_diff),
            "coupling_max_abs": float(coupling[k_coupling]),
            "coupling_max_relative_to_diagonal": float(coupling_rel[k_coupling]),
            "coupling_max_at": points.where(k_coupling),
            "ddq_worst_case_relative_error": float(bound[worst]),
            "ddq_worst_case_at": points.where(worst),
            "tolerance": ASSUMPTION_1_TOLERANCE,
        },
        notes=[
            "coupling relative to the diagonal: |A_Ppsi| / sqrt(A_Ptheta A_Ypsi), the "
            "normalized off-diagonal term of the mass matrix",
            "worst-case ddq error: max over angles of ||M_s^-1 (M - M_s)||_2, which bounds "
            "||ddq_simplified - ddq_full|| / ||ddq_full|| for every torque and base motion "
            "and is reached for some",
            f"tolerance {ASSUMPTION_1_TOLERANCE:.0%} of the exact joint acceleration: an order "
            "of magnitude below how well gimbal inertias are usually known",
        ],
    )
