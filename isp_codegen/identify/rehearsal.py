"""A rehearsal of the bench: a plan flown on a gimbal of known parameters, logged as a rig would.

The rig modelled: a digital loop at the plan's rate reads absolute encoders of
``encoder_bits`` (the angle rounded to a count, plus white noise of ``angle_noise``
[rad] if given), commands ``tau = plan - kp (q_enc - q_enc(0)) - kd dq_enc`` (dq_enc
the encoder's difference over a sample; the plan's holding gains), clamped to the
torque limit, and the motor applies each command ``delay`` [s] later, held for a
sample. The gimbal moves by its generated dynamics (the same step as the output-error
fit's, :func:`.output_error.step_function`, RK4) on a still, level base. What it
logs is a bench log: ``t``, the commanded ``tau_<joint>`` and the encoder's ``q_<joint>``.

This is how to try `isp identify` before a rig exists, and what the README's story
runs on; the tests judge the fit on logs of an independent simulator instead.
"""
from __future__ import annotations

import casadi as ca
import numpy as np

from .experiment import Plan
from .output_error import body_vector, compiled, step_function


def rehearse(plan: Plan, gimbal, delay: float = 2e-3, encoder_bits: int = 16,
             angle_noise: float = 0.0, seed: int = 0) -> dict[str, np.ndarray]:
    """Fly ``plan`` on ``gimbal`` (a GimbalModel, its file's bodies).

    Returns
    -------
    dict
        ``t`` (m,) [s], ``tau`` (m, n) [N m] the commands, ``q`` (m, n) [rad] the
        encoder's angles, joints in state order (the plan's).
    """
    n = gimbal.n
    period = 1.0 / plan.rate
    bodies = gimbal.body_parameters()
    step = compiled(step_function(gimbal, [], bodies, period)[1])
    body = body_vector(bodies)
    lag = int(np.floor(delay / period + 1e-12))
    phi = delay / period - lag
    resolution = 2 * np.pi / 2 ** encoder_bits
    rng = np.random.default_rng(seed)
    m = plan.t.size
    tau = np.zeros((m, n))
    q_log = np.zeros((m, n))
    x = np.zeros(2 * n)
    previous = None
    zero3 = np.zeros(3)
    rest = gimbal.description.specific_force_at_rest()
    no_motion = np.zeros(4 * n)
    for k in range(m):
        q_enc = np.round(x[:n] / resolution) * resolution
        if angle_noise > 0:
            q_enc = q_enc + angle_noise * rng.standard_normal(n)
        if previous is None:
            zero, previous = q_enc, q_enc
        rate = (q_enc - previous) / period
        previous = q_enc
        command = plan.tau[k] - plan.kp * (q_enc - zero) - plan.kd * rate
        tau[k] = np.clip(command, -plan.torque_limit, plan.torque_limit)
        q_log[k] = q_enc
        before = tau[k - lag - 1] if k - lag - 1 >= 0 else np.zeros(n)
        after = tau[k - lag] if k - lag >= 0 else np.zeros(n)
        x = np.asarray(step(x, before, after, phi, zero3, zero3, rest, ca.DM.zeros(0),
                            no_motion, body, np.ones(n))).ravel()
        if not np.all(np.isfinite(x)):
            break
    return {"t": plan.t.copy(), "tau": tau, "q": q_log}


def log_csv(log: dict[str, np.ndarray], joints, header: list[str]) -> str:
    """The rehearsal's bench log as CSV (``#`` lines of ``header`` first)."""
    columns = ["t [s]", *(f"tau_{j} [N m]" for j in joints), *(f"q_{j} [rad]" for j in joints)]
    data = np.column_stack([log["t"], log["tau"], log["q"]])
    rows = [",".join(f"{v:.10g}" for v in row) for row in data]
    return "\n".join([*(f"# {line}" for line in header), ",".join(columns), *rows]) + "\n"
