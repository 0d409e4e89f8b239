"""Every step of ``isp verify`` for one gimbal, in order, into one :class:`.VerifyReport`.

On the paper's chain (yaw -> pitch -> roll, principal bodies) the paper's
assumption checks, sign checks, envelope sweep and closed-loop comparison run on
its moments of inertia; on any other chain they do not apply and are left out.
With a ``GimbalModel`` the checks of :mod:`.gimbal_checks` run too, on any gimbal.
"""
from __future__ import annotations

from collections.abc import Callable
from typing import Any

import numpy as np

from ..errors import UserError
from ..gimbal.gimbal_model import GimbalModel
from ..gimbal.reference import initial_reference, reference_trajectory
from ..motion import Motion
from ..params import INERTIA_NAMES, Gimbal
from .assumption_1 import check_assumption_1
from .assumption_2 import check_assumption_2
from .assumption_3 import check_assumption_3
from .assumption_4 import check_assumption_4
from .closed_loop import closed_loop_comparison
from .envelope import Envelope
from .gimbal_checks import GimbalEnvelope, check_gimbal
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
           controller: str | None = None, gimbal_model: GimbalModel | None = None,
           gimbal_envelope: GimbalEnvelope | None = None,
           torque_limit: np.ndarray | None = None) -> VerifyReport:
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
    gimbal_model : GimbalModel, optional
        Check this gimbal (any preset or file) too: :mod:`.gimbal_checks`. On the
        paper's chain with principal bodies the paper's checks use its moments
        (the ``paper`` preset's from ``gimbal``); on any other chain they are left
        out, and so is the closed loop (the simplified plant is the paper's).
    gimbal_envelope : GimbalEnvelope, optional
        Joint ranges, base tilt and linear acceleration of those checks.
    torque_limit : ndarray, optional
        Each joint's torque limit [N m] (inf: the envelope's torque).
    """
    gimbal = gimbal or Gimbal()
    envelope = envelope or Envelope()
    if closed_loop is not None and motion is None:
        raise UserError("the closed-loop comparison needs a motion (--motion)")
    gimbal_checks, gimbal_figures = [], None
    if gimbal_model is not None:
        bodies = gimbal_model.body_parameters(gimbal)
        limit = np.full(gimbal_model.n, np.inf) if torque_limit is None else \
            np.asarray(torque_limit, float)
        gimbal_checks, gimbal_figures = check_gimbal(
            gimbal_model, bodies, envelope, gimbal_envelope or GimbalEnvelope(), limit,
            samples, seed)
        paper_gimbal = paper_moments(gimbal_model, bodies)
        if paper_gimbal is None:
            gimbal_figures["paper_checks"] = (
                f"not applicable: the paper's assumptions are about its chain "
                f"yaw(z) -> pitch(y) -> roll(x) with principal bodies; this one is "
                f"{gimbal_model.description.chain_text()}")
            return VerifyReport(inertia={}, envelope=envelope, samples=samples, seed=seed,
                                checks=[], envelope_errors={}, crosscheck=crosscheck_summary(),
                                gimbal=gimbal_figures, gimbal_checks=gimbal_checks)
        gimbal = paper_gimbal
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
        gimbal=gimbal_figures,
        gimbal_checks=gimbal_checks,
    )


def paper_moments(model: GimbalModel, bodies: dict[str, np.ndarray]) -> Gimbal | None:
    """The paper's ``Gimbal`` of a gimbal on the paper's chain with principal bodies (its
    moments and friction), else None: the paper's assumption checks need one."""
    inertia = np.asarray(bodies["body_inertia"], float).reshape(model.n, 6)
    if not model.paper_chain or np.any(inertia[:, 3:] != 0):
        return None
    return Gimbal(inertia=inertia[:, :3].ravel(), viscous=bodies["viscous"],
                  coulomb=bodies["coulomb"])
