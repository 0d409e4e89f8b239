"""Assumption 3, A_Ypsi - I_Rx sin^2(theta) ~ A_Ypsi (Eq. 10): the neglected share."""
from __future__ import annotations

import numpy as np

from ..params import Gimbal
from . import grid
from .check import MODEL_ERROR_TOLERANCE, Check, verdict
from .envelope import Envelope

#: Assumption 3 holds when the neglected I_Rx sin^2(theta) is at most this fraction of
#: A_Ypsi over the pitch range (the coefficient 1/(A_Ypsi - I_Rx sin^2) then changes by
#: at most r/(1 - r), about the same 1 %).
ASSUMPTION_3_TOLERANCE = MODEL_ERROR_TOLERANCE


def check_assumption_3(gimbal: Gimbal, envelope: Envelope) -> Check:
    """Assumption 3, A_Ypsi - I_Rx sin^2(theta) ~ A_Ypsi (Eq. 10): the neglected share.

    The figure is max over the (roll, pitch) grid of I_Rx sin^2(theta) / A_Ypsi,
    with A_Ypsi the derived one.
    """
    inertia = gimbal.inertia
    points, terms = grid.grid_terms(inertia, envelope)
    a_ypsi = terms["A_Ypsi"]
    neglected = inertia[0] * np.sin(points.theta) ** 2
    ratio = neglected / a_ypsi
    k = int(np.argmax(ratio))  # a NaN, if any, is picked and fails the check
    return Check(
        key="assumption_3",
        title="Assumption 3: A_Ypsi - I_Rx sin^2(theta) ~ A_Ypsi (Eq. 10)",
        status=verdict(ratio[k] <= ASSUMPTION_3_TOLERANCE),
        margin=float(ASSUMPTION_3_TOLERANCE - ratio[k]),
        margin_unit="share of A_Ypsi below the tolerance",
        value=float(ratio[k]),
        limit=f"I_Rx sin^2(theta) / A_Ypsi <= {ASSUMPTION_3_TOLERANCE:g}",
        summary=(f"I_Rx sin^2(theta) / A_Ypsi up to {ratio[k]:.3g} over the pitch range "
                 f"(tolerance {ASSUMPTION_3_TOLERANCE:g})"),
        figures={
            "max_ratio": float(ratio[k]),
            "max_ratio_at": points.where(k),
            "neglected_max": float(neglected.max()),
            "A_Ypsi_min": float(a_ypsi.min()),
            "A_Ypsi_max": float(a_ypsi.max()),
            "coefficient_change_max": float(ratio[k] / (1 - ratio[k])),
            "tolerance": ASSUMPTION_3_TOLERANCE,
        },
        notes=["coefficient_change_max: relative change of 1/(A_Ypsi - I_Rx sin^2) that "
               "the approximation makes, r / (1 - r)",
               f"tolerance {ASSUMPTION_3_TOLERANCE:.0%} of A_Ypsi: an order of magnitude below "
               "how well gimbal inertias are usually known"],
    )
