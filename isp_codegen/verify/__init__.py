"""Numerical checks of the paper's simplifying assumptions (Section 2-4) and its
control-coefficient sign checks (Section 2-5), for any gimbal.

The paper designs its controller on a simplified model justified by four
assumptions, each checked by its own module:

1. I_Ry = I_Rz (Eq. 8): the roll gimbal is axisymmetric, so the pitch-yaw
   coupling A_Ppsi = A_Ytheta = (I_Ry - I_Rz) sin(phi) cos(phi) cos(theta)
   vanishes (:mod:`.assumption_1`).
2. I_Yz > I_Px (Eq. 9): what the paper's Eq. (13) needs to keep the control
   coefficient positive; the derived model does not need it (:mod:`.assumption_2`).
3. A_Ypsi - I_Rx sin^2(theta) ~ A_Ypsi (Eq. 10) (:mod:`.assumption_3`).
4. The pitch joint stays within (-10 deg, 0) (Eq. 11, 15), along the
   line-of-sight reference of a base motion (:mod:`.assumption_4`).

Then the Section 2-5 signs, A_Ypsi - I_Rx sin^2(theta) > 0 and det F > 0
(:mod:`.sign_checks`); the envelope sweep, what the simplified models cost over
seeded samples of the operating envelope (:mod:`.sweep`); and, given a motion,
the closed-loop comparison of the full and the simplified plant
(:mod:`.closed_loop`). :func:`verify` (:mod:`.run`) runs them in that order.

Verdicts. Each check "holds", "fails" or is "not checked"; the report's exit
status is 1 when any fails. Assumption 2 is judged as the paper states it, so
I_Px >= I_Yz fails (exit 1) although the derived model does not need it.
Assumption 4 is checked only when a motion is given. A check whose figure
cannot be computed (not finite) fails and says so (:class:`.check.Check`).

:func:`verify` returns a :class:`VerifyReport`, plain data; :func:`to_markdown`
renders it for people and ``VerifyReport.to_dict()`` for machines
(:mod:`.report`). Nothing here prints, reads flags or exits: ``isp verify`` does
that. Every model quantity, and the two printed formulas being judged, come from
the generated functions (:mod:`.grid`).
"""
from __future__ import annotations

from ..motion import Motion
from .assumption_1 import ASSUMPTION_1_TOLERANCE, check_assumption_1
from .assumption_2 import check_assumption_2
from .assumption_3 import ASSUMPTION_3_TOLERANCE, check_assumption_3
from .assumption_4 import PITCH_RANGE_SLACK, check_assumption_4
from .check import FAILS, HOLDS, MODEL_ERROR_TOLERANCE, NOT_CHECKED, Check
from .closed_loop import CLOSED_LOOP_MAX_STATES, closed_loop_comparison, simulation_runner
from .envelope import PAPER_PITCH_RANGE_DEG, Envelope, sample_envelope
from .grid import eq22_f_matrix, evaluate, paper_coefficient, simplified_inertia
from .report import VerifyReport, to_markdown
from .run import DEFAULT_DURATION, verify
from .sign_checks import check_control_coefficient, check_det_f
from .sweep import PERCENTILES, ErrorStats, envelope_errors, model_errors

__all__ = [
    "ASSUMPTION_1_TOLERANCE", "ASSUMPTION_3_TOLERANCE", "CLOSED_LOOP_MAX_STATES",
    "DEFAULT_DURATION", "FAILS", "HOLDS", "MODEL_ERROR_TOLERANCE", "NOT_CHECKED",
    "PAPER_PITCH_RANGE_DEG", "PERCENTILES", "PITCH_RANGE_SLACK", "Check", "Envelope",
    "ErrorStats", "Motion", "VerifyReport", "check_assumption_1", "check_assumption_2",
    "check_assumption_3", "check_assumption_4", "check_control_coefficient", "check_det_f",
    "closed_loop_comparison", "envelope_errors", "eq22_f_matrix", "evaluate", "model_errors",
    "paper_coefficient", "sample_envelope", "simplified_inertia", "simulation_runner",
    "to_markdown", "verify",
]
