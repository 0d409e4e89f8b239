"""Section 2-5: the signs the controller design needs, the control coefficient and det F."""
from __future__ import annotations

import numpy as np

from ..params import Gimbal
from . import grid
from .check import Check, verdict
from .envelope import Envelope


def check_control_coefficient(gimbal: Gimbal, envelope: Envelope) -> Check:
    """A_Ypsi - I_Rx sin^2(theta) > 0 over the range (Eq. 13-14), with the derived A_Ypsi."""
    inertia = gimbal.inertia
    points, terms = grid.grid_terms(inertia, envelope)
    coefficient = terms["A_Ypsi"] - inertia[0] * np.sin(points.theta) ** 2
    k = int(np.argmin(coefficient))  # a NaN, if any, is picked and fails the check
    return Check(
        key="control_coefficient",
        title="Section 2-5: A_Ypsi - I_Rx sin^2(theta) > 0 (Eq. 13-14)",
        status=verdict(coefficient[k] > 0),
        margin=float(coefficient[k]),
        margin_unit="kg m^2 (smallest value)",
        value=float(coefficient[k]),
        limit="smallest value > 0 [kg m^2]",
        summary=f"smallest value {coefficient[k]:.4g} kg m^2 over the range",
        figures={"min": float(coefficient[k]), "min_at": points.where(k)},
        notes=["over the pitch range, every roll angle; the mass matrix does not depend on yaw"],
    )


def check_det_f(gimbal: Gimbal, envelope: Envelope) -> Check:
    """det F > 0 over the pitch range, F the paper's Eq. (22) (its Eq. 23 is det F)."""
    points, terms = grid.grid_terms(gimbal.inertia, envelope)
    theta = np.unique(points.theta)
    det = np.linalg.det(grid.eq22_f_matrix(theta, gimbal.inertia))
    k = int(np.argmin(det))
    # F ddq-model error: F b - M^-1 b = (F M - I) ddq, so ||F M - I||_2 is its worst case.
    f_error = grid.spectral_norms(grid.eq22_f_matrix(points.theta, gimbal.inertia) @ terms["M"]
                                  - np.eye(3))
    worst = int(np.argmax(f_error))
    return Check(
        key="det_f",
        title="Section 2-5: det F > 0 (Eq. 22-23)",
        status=verdict(det[k] > 0),
        margin=float(det[k]),
        margin_unit="1/(kg m^2)^3 (smallest value)",
        value=float(det[k]),
        limit="smallest value > 0 [(kg m^2)^-3]",
        summary=f"smallest det F {det[k]:.4g} (kg m^2)^-3 at pitch {np.rad2deg(theta[k]):.3g} deg",
        figures={"min": float(det[k]), "min_at_pitch_deg": float(np.rad2deg(theta[k])),
                 "max": float(det.max()),
                 "ddq_worst_case_relative_error": float(f_error[worst]),
                 "ddq_worst_case_at": points.where(worst)},
        notes=["F depends on the pitch only; det F = (K - I_Rx sin^2) / (I_Rx (I_Py + I_Ry) "
               "K^2), K = I_Yz + I_Pz + I_Rz, positive while K > I_Rx sin^2(theta)",
               f"as a model, F [MXR, MYP, MZY] is within {f_error[worst]:.3g} (relative) of the "
               "exact ddq for every torque and base motion: max over angles of ||F M - I||_2"],
    )
