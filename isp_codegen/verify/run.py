"""Every step of ``isp verify`` for one gimbal, in order, into one :class:`.VerifyReport`."""
from __future__ import annotations

from collections.abc import Callable
from typing import Any

import numpy as np

from ..errors import UserError
from ..motion import Motion
from ..params import INERTIA_NAMES, Gimbal
from ..reference import initial_reference, reference_trajectory
from .assumption_1 import check_assumption_1
from .assumption_2 import check_assumption_2
from .assumption_3 import check_assumption_3
from .assumption_4 import check_assumption_4
from .closed_loop import closed_loop_comparison
from .envelope import Envelope
from .report import VerifyReport, crosscheck_summary
from .sign_checks import check_control_coefficient, check_det_f
from .sweep import envelope_errors

#: Default time span of the line-of-sight reference and the closed-loop runs [s]:
#: several periods of the boat and sine motions (0.1-0.3 Hz).
DEFAULT_DURATION = 10.0


def verify(gimbal: Gimbal | None = None, envelope: Envelope | None = None, samples: int = 20000,
           seed: int = 0, motion: Motion | None = None, motion_name: str | None = None,
           duration: float = DEFAULT_DURATION,
           closed_loop: Callable[[str, np.ndarray], Any] | None = None,
           controller: str | None = None) -> VerifyReport:
    """Run every check for one gimbal.

    Parameters
    ----------
    gimbal : Gimbal, optional
        The paper's (Table 2) when not given.
    envelope : Envelope, optional
        The operating envelope; :class:`Envelope`'s defaults when not given.
    samples, seed : int
        Size and seed of the envelope sample.
    motion : Motion, optional
        Base motion for Assumption 4; without one it is "not checked".
    motion_name : str, optional
        The motion's name, for the report.
    duration : float
        Time span of the line-of-sight reference and of the closed-loop runs [s].
    closed_loop : callable, optional
        ``closed_loop(plant, q0)`` -> simulation result (see
        :func:`.closed_loop.simulation_runner` and
        :func:`.closed_loop.closed_loop_comparison`); needs ``motion``. Left out
        without it.
    controller : str, optional
        The controller ``closed_loop`` flies, for the report.
    """
    gimbal = gimbal or Gimbal()
    envelope = envelope or Envelope()
    if closed_loop is not None and motion is None:
        raise UserError("the closed-loop comparison needs a motion (--motion)")
    motion_info = q_ref = q0 = None
    if motion is not None:
        q0 = initial_reference(motion)
        t, q_ref = reference_trajectory(motion, duration, q0=q0)
        motion_info = {"name": motion_name, "duration_s": float(duration),
                       "reference_step_s": float(t[1] - t[0]),
                       "initial_reference_deg": np.rad2deg(q0).tolist()}
    checks = [
        check_assumption_1(gimbal, envelope),
        check_assumption_2(gimbal, envelope),
        check_assumption_3(gimbal, envelope),
        check_assumption_4(q_ref, motion_name, envelope=envelope),
        check_control_coefficient(gimbal, envelope),
        check_det_f(gimbal, envelope),
    ]
    comparison = None
    if closed_loop is not None:
        comparison = closed_loop_comparison(lambda plant: closed_loop(plant, q0), gimbal)
        comparison["controller"] = controller
    return VerifyReport(
        inertia=dict(zip(INERTIA_NAMES, gimbal.inertia.tolist())),
        envelope=envelope,
        samples=samples,
        seed=seed,
        checks=checks,
        envelope_errors=envelope_errors(gimbal, envelope, samples, seed),
        motion=motion_info,
        closed_loop=comparison,
        crosscheck=crosscheck_summary(),
    )
