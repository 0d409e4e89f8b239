"""Assumption 4, the pitch joint within (-10 deg, 0) (Eq. 11, 15) along the line of sight.

It is about the base motion: the reference (``reference.reference_trajectory``,
from the camera level on the horizon) says which pitch angles the motion needs.
Without a motion the check is "not checked" and does not count.
"""
from __future__ import annotations

import math

import numpy as np

from .check import NOT_CHECKED, Check, verdict
from .envelope import PAPER_PITCH_RANGE_DEG, Envelope

#: Slack on the ends of the pitch range when judging a reference trajectory [rad]:
#: a reference that starts exactly at theta = 0 (the paper's zero initial
#: conditions) is within the range to integration accuracy, not outside it.
PITCH_RANGE_SLACK = 1e-9

TITLE = "Assumption 4: pitch within (-10 deg, 0) (Eq. 11)"


def check_assumption_4(q_ref: np.ndarray | None, motion_name: str | None = None,
                       pitch_range_deg: tuple[float, float] = PAPER_PITCH_RANGE_DEG,
                       envelope: Envelope | None = None) -> Check:
    """Assumption 4, pitch within (-10 deg, 0) (Eq. 11, 15), along a reference trajectory.

    Parameters
    ----------
    q_ref : ndarray or None
        Reference joint angles [rad], shape (n, 3); None when no motion was given
        (the check is then "not checked").
    motion_name : str, optional
        For the report.
    pitch_range_deg : (float, float)
        The range to judge against [deg]; the paper's by default. Its ends count as
        inside (to ``PITCH_RANGE_SLACK``): at theta = 0 sin(theta) = 0 and nothing the
        range protects (Eq. 13-15) breaks.
    envelope : Envelope, optional
        The envelope the other checks used; the report says when the motion needs
        pitch angles outside it.
    """
    low, high = pitch_range_deg
    limit = f"reference pitch within [{low:g}, {high:g}] deg"
    if q_ref is None:
        return Check(
            key="assumption_4", title=TITLE, status=NOT_CHECKED, margin=None, margin_unit="deg",
            limit=limit,
            summary="not checked: it is about the base motion; give one with --motion",
            notes=["the sign and size checks below use the paper's pitch range itself"])
    q_ref = np.asarray(q_ref, float)
    pitch = np.rad2deg(q_ref[:, 1])
    p_min, p_max = float(pitch.min()), float(pitch.max())
    slack = np.rad2deg(PITCH_RANGE_SLACK)
    # np.min, not min(): a NaN end must make the margin NaN, not lose to the other end.
    margin = float(np.min([p_min - low, high - p_max]))
    notes = ["reference: dq_ref from the generated los_rates, integrated along the base "
             "motion from the camera level on the horizon at t = 0 (from zero when the "
             "motion has no attitude, i.e. a log of rates)",
             "a reference pitch of both signs means the base pitches both ways through the "
             "horizon; the paper's range assumes it pitches bow-up by 0-10 deg (a trim)"]
    if envelope is not None and math.isfinite(margin):
        e_low, e_high = envelope.pitch_deg
        if p_min < e_low - slack or p_max > e_high + slack:
            notes.append(f"the other checks used pitch {e_low:g}..{e_high:g} deg; to check the "
                         f"models where this motion flies, add --pitch-range "
                         f"{math.floor(min(p_min, e_low) + 1e-6)} "
                         f"{math.ceil(max(p_max, e_high) - 1e-6)}")
    return Check(
        key="assumption_4",
        title=TITLE,
        status=verdict(margin >= -slack),
        margin=margin,
        margin_unit="deg (distance of the reference pitch from the nearer end of the range)",
        value=[p_min, p_max],
        limit=limit,
        summary=(f"motion {motion_name or '?'}: the line-of-sight reference needs pitch from "
                 f"{p_min:.3g} to {p_max:.3g} deg; the paper assumes {low:g} to {high:g} deg"),
        figures={
            "motion": motion_name,
            "reference_pitch_min_deg": p_min,
            "reference_pitch_max_deg": p_max,
            "reference_roll_range_deg": [float(v) for v in np.rad2deg(
                [q_ref[:, 0].min(), q_ref[:, 0].max()])],
            "reference_yaw_range_deg": [float(v) for v in np.rad2deg(
                [q_ref[:, 2].min(), q_ref[:, 2].max()])],
            "range_deg": [low, high],
        },
        notes=notes,
    )
