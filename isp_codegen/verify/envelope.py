"""The operating envelope the checks grid and the sweep samples, and the base-motion protocol."""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ..errors import UserError

#: The paper's pitch range, Eq. (11) and (15): -10 deg < theta < 0 [deg].
PAPER_PITCH_RANGE_DEG = (-10.0, 0.0)


@dataclass(frozen=True)
class Envelope:
    """The operating envelope sampled by the sweep and gridded by the checks.

    Angles in degrees (as the field names say), the rest in SI. Each sample draws
    every component uniformly: angles within their ranges, the others within
    [-limit, +limit] on each axis.
    """

    pitch_deg: tuple[float, float] = PAPER_PITCH_RANGE_DEG   #: pitch joint theta [deg]
    roll_deg: tuple[float, float] = (-180.0, 180.0)          #: roll joint phi [deg]
    yaw_deg: tuple[float, float] = (-180.0, 180.0)           #: yaw joint psi [deg]
    #: Joint rates |dq_i| [rad/s]: line-of-sight tracking on a small boat needs
    #: well under 1 rad/s; 2 leaves room for transients.
    joint_rate: float = 2.0
    #: Base body rates |w_i| [rad/s] in B: boat roll of 10 deg at 0.3 Hz peaks
    #: near 0.3 rad/s; 1 covers rough seas.
    base_rate: float = 1.0
    #: Base angular accelerations |dw_i| [rad/s^2] in B.
    base_accel: float = 5.0
    #: Motor torques |tau_i| [N m]: the size of the paper's control actions.
    torque: float = 0.5

    def __post_init__(self):
        for name in ("pitch_deg", "roll_deg", "yaw_deg"):
            low, high = (float(v) for v in getattr(self, name))
            if not (math.isfinite(low) and math.isfinite(high)) or low > high:
                raise UserError(f"envelope {name}: need finite low <= high, got {low}, {high}")
            object.__setattr__(self, name, (low, high))
        low, high = self.pitch_deg
        if low <= -90.0 or high >= 90.0:
            # cos(theta) = 0 is gimbal lock: the line-of-sight rates do not exist there.
            raise UserError(f"envelope pitch_deg: must stay within (-90, 90), got {low}, {high}")
        for name in ("joint_rate", "base_rate", "base_accel", "torque"):
            value = float(getattr(self, name))
            if not math.isfinite(value) or value < 0:
                raise UserError(f"envelope {name}: must be finite and >= 0, got {value}")
            object.__setattr__(self, name, value)


def sample_envelope(envelope: Envelope, samples: int, seed: int) -> dict[str, np.ndarray]:
    """Seeded uniform samples of the envelope, in the contract's input names.

    Returns q, dq, w, dw, tau, each shape (samples, 3) [rad, rad/s, rad/s, rad/s^2, N m].
    """
    if samples < 1:
        raise UserError(f"--samples must be at least 1, got {samples}")
    rng = np.random.default_rng(seed)
    lows = np.deg2rad([envelope.roll_deg[0], envelope.pitch_deg[0], envelope.yaw_deg[0]])
    highs = np.deg2rad([envelope.roll_deg[1], envelope.pitch_deg[1], envelope.yaw_deg[1]])

    def box(limit):
        return rng.uniform(-limit, limit, (samples, 3))

    return {"q": rng.uniform(lows, highs, (samples, 3)), "dq": box(envelope.joint_rate),
            "w": box(envelope.base_rate), "dw": box(envelope.base_accel),
            "tau": box(envelope.torque)}
