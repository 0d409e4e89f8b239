"""Assumption 2, I_Yz > I_Px (Eq. 9): what the paper's Eq. (13) needs, and the derivation does not.

The verdict is the paper's assumption as stated, so I_Px >= I_Yz fails (exit 1)
although the derived model does not need it; the check's figures say what it
means for the correct model.
"""
from __future__ import annotations

import numpy as np

from .. import crosscheck_report
from ..params import Gimbal
from . import grid
from .check import Check, verdict
from .envelope import Envelope

#: Pitch range [deg] standing for "any pitch": the grid stops 1 deg short of
#: gimbal lock, where the line-of-sight rates do not exist.
ANY_PITCH_DEG = (-89.0, 89.0)


def check_assumption_2(gimbal: Gimbal, envelope: Envelope) -> Check:
    """Assumption 2, I_Yz > I_Px (Eq. 9): the paper's margin and what the derivation needs.

    The derived A_Ypsi = I_Yz + (I_Px + I_Rx) s^2 + c^2 (I_Pz + I_Ry sphi^2 + I_Rz cphi^2),
    so A_Ypsi - I_Rx s^2 = I_Yz + I_Px s^2 + c^2 (...) > 0 for any positive inertias:
    the correct model does not need Assumption 2. The paper's printed A_Ypsi (App. A1
    Eq. 9) has -s^2 (I_Px - I_Rx), a sign error, which makes its coefficient (Eq. 13)
    I_Yz - s^2 I_Px + c^2 (...) and so needs I_Yz > I_Px at theta = +-90 deg.
    """
    inertia = gimbal.inertia
    i_yz, i_px = inertia[8], inertia[3]
    margin = i_yz - i_px
    derived, grids = {}, {}
    for label, pitch in (("pitch_range", None), ("any_pitch", ANY_PITCH_DEG)):
        points, terms = grid.grid_terms(inertia, envelope, pitch)
        coefficient = terms["A_Ypsi"] - inertia[0] * np.sin(points.theta) ** 2
        k = int(np.argmin(coefficient))
        derived[label] = {
            "coefficient_min": float(coefficient[k]),
            "coefficient_min_at": points.where(k),
            "mass_matrix_min_eigenvalue": grid.min_eigenvalue(terms["M"]),
        }
        grids[label] = points
    paper_range = grid.paper_coefficient(grids["pitch_range"].phi, grids["pitch_range"].theta,
                                         inertia)
    paper_any = grid.paper_coefficient(grids["any_pitch"].phi, grids["any_pitch"].theta, inertia)
    # At theta = +-90 deg the printed coefficient is exactly I_Yz - I_Px.
    paper_worst = float(np.min([paper_any.min(), margin]))
    crosscheck = crosscheck_report.find_entry("A_Ypsi")
    any_min = derived["any_pitch"]["coefficient_min"]
    if margin > 0:
        summary = (f"I_Yz - I_Px = {margin:.3g} kg m^2 ({margin / i_yz:.1%} of I_Yz); the derived "
                   f"model does not need it: A_Ypsi - I_Rx sin^2 >= {any_min:.3g} kg m^2 at any "
                   "pitch")
    else:
        summary = (f"I_Yz - I_Px = {margin:.3g} kg m^2: the paper's Assumption 2 fails; the "
                   f"derived model stays positive-definite and its coefficient A_Ypsi - "
                   f"I_Rx sin^2 >= {any_min:.3g} kg m^2 at any pitch; only the paper's printed "
                   f"coefficient (Eq. 13) reaches {paper_worst:.3g} kg m^2")
    notes = [
        "derived: A_Ypsi - I_Rx sin^2(theta) = I_Yz + I_Px sin^2(theta) + cos^2(theta) (I_Pz + "
        "I_Ry sin^2(phi) + I_Rz cos^2(phi)) > 0 for any positive inertias; Assumption 2 is "
        "not needed by the correct model",
        "paper: App. A1 Eq. (9) prints -sin^2(theta) (I_Px - I_Rx) where the derivation has "
        "+sin^2(theta) (I_Px + I_Rx); that sign error is what makes Eq. (13) need I_Yz > I_Px",
        "the verdict follows the paper's assumption as stated, so a gimbal with I_Px >= I_Yz "
        "fails it (exit status 1) even though the correct model does not need it",
    ]
    if crosscheck is None:
        notes.append("cross-check report entry A_Ypsi (generated/crosscheck.json): not found")
    else:
        notes.append(f"cross-check report, A_Ypsi: {crosscheck.get('verdict')}"
                     + (f" ({crosscheck['note']})" if crosscheck.get("note") else ""))
    return Check(
        key="assumption_2",
        title="Assumption 2: I_Yz > I_Px (Eq. 9)",
        status=verdict(margin > 0),
        margin=float(margin),
        margin_unit="kg m^2 (I_Yz - I_Px)",
        value=float(margin),
        limit="I_Yz - I_Px > 0 [kg m^2]",
        summary=summary,
        figures={
            "I_Yz": float(i_yz), "I_Px": float(i_px),
            "margin": float(margin), "relative_margin": float(margin / i_yz),
            "needed_by_derived_model": False,
            "derived": derived,
            "paper_coefficient_min_pitch_range": float(paper_range.min()),
            "paper_coefficient_min_any_pitch": paper_worst,
            "crosscheck_A_Ypsi": crosscheck,
        },
        notes=notes,
    )
