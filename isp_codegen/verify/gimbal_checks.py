"""Checks of any gimbal (a preset or a file): which of the paper's simplifications stay safe.

The paper designs one controller per axis for a balanced gimbal on a base whose
linear motion it leaves out. For any gimbal, over seeded samples of its joint
angles (each joint within its range, by its name: ``--joint-range``, else the
config's ``[health] joint_range_deg`` entry where the file sets one, else the
envelope's for joints named roll, pitch and yaw, else a full turn), these checks say
whether that design still fits, each with its margin:

- ``coupling``: the joints are nearly independent rotors. The coupling of joints
  i and j is |M_ij| / sqrt(M_ii M_jj) (0: independent, 1: one rigid body); the
  largest over the envelope must stay below :data:`COUPLING_LIMIT`.
- ``gravity_torque``: the bodies are balanced enough to leave gravity out. The
  largest torque gravity puts on each joint, for base tilts up to ``max_tilt``,
  must stay below the joint's Coulomb friction (a disturbance of the size the
  paper's design already rejects).
- ``acceleration_torque``: the base's linear acceleration (heave, sway, surge, and
  the swing of O about the boat's centre of motion), up to ``max_linear_accel``
  in any direction, must load each joint less than its friction, likewise.
- ``torque_headroom``: gravity and acceleration together take at most
  :data:`TORQUE_SHARE` of each joint's torque limit, so that the motors keep the
  rest for stabilizing.

Both torques are the generalized force of the specific force f on the off-centre
masses, tau_k = G_k(q) . f (linear in f; G from the gimbal's generated
``generalized_forces``), so their largest values over a set of f are exact: over
|a| <= A it is A |G_k|, over gravity within a cone of half-angle beta around B's
z it is g |G_k| cos(max(0, alpha_k - beta)), alpha_k the angle of G_k from the
z axis (either way).
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from ..errors import UserError
from ..gimbal.gimbal_model import GimbalModel
from .check import HOLDS, MODEL_ERROR_TOLERANCE, Check, verdict
from .envelope import Envelope

#: Largest coupling of two joints for a per-joint design: joint i's effective inertia
#: with joint j free is M_ii (1 - coupling^2) (the Schur complement), so a coupling of
#: 0.1 changes it by 1 %, the model error the paper's other checks allow.
COUPLING_LIMIT = math.sqrt(MODEL_ERROR_TOLERANCE)
#: Share of each joint's torque limit the imbalance may take (our assumption): half
#: leaves the motors the other half for stabilizing, above the paper's control torques.
TORQUE_SHARE = 0.5
#: Largest tilt of the base from level [deg]: small craft roll to 20-30 deg in a rough sea.
DEFAULT_MAX_TILT_DEG = 30.0
#: Largest linear acceleration of O [m/s^2], about 0.3 g: the vertical accelerations of
#: small craft in a rough sea, plus the swing of a mast-top O about the centre of motion.
DEFAULT_MAX_LINEAR_ACCEL = 3.0
#: Joint range of a joint named neither roll, pitch nor yaw [deg]: a full turn.
FULL_TURN_DEG = (-180.0, 180.0)


@dataclass(frozen=True)
class GimbalEnvelope:
    """The operating envelope of a gimbal's checks (angles in degrees, the rest SI)."""

    #: Joint ranges by joint name [deg]; a joint not named takes :meth:`range_of`'s default.
    joint_deg: dict[str, tuple[float, float]] = field(default_factory=dict)
    #: Where each of ``joint_deg`` comes from (e.g. "--joint-range"), by joint name.
    joint_source: dict[str, str] = field(default_factory=dict)
    max_tilt_deg: float = DEFAULT_MAX_TILT_DEG
    max_linear_accel: float = DEFAULT_MAX_LINEAR_ACCEL

    def __post_init__(self):
        for name, (low, high) in self.joint_deg.items():
            if not (math.isfinite(low) and math.isfinite(high)) or low > high:
                raise UserError(f"--joint-range {name}: need finite LOW <= HIGH, got {low}, {high}")
        if not (math.isfinite(self.max_tilt_deg) and 0 <= self.max_tilt_deg <= 180):
            raise UserError(f"--max-tilt must be in [0, 180] deg, got {self.max_tilt_deg}")
        if not (math.isfinite(self.max_linear_accel) and self.max_linear_accel >= 0):
            raise UserError(f"--max-linear-accel must be >= 0 m/s^2, got {self.max_linear_accel}")

    def source_of(self, joint: str) -> str:
        """Where :meth:`range_of`'s range of ``joint`` comes from, in words."""
        if joint in self.joint_deg:
            return self.joint_source.get(joint, "given")
        return f"--{joint}-range" if joint in ("roll", "pitch", "yaw") else "a full turn"

    def range_of(self, joint: str, envelope: Envelope) -> tuple[float, float]:
        """[deg]: given, else the paper's envelope for roll, pitch, yaw, else a full turn."""
        if joint in self.joint_deg:
            return self.joint_deg[joint]
        return {"roll": envelope.roll_deg, "pitch": envelope.pitch_deg,
                "yaw": envelope.yaw_deg}.get(joint, FULL_TURN_DEG)


def sample_angles(model: GimbalModel, envelope: Envelope, limits: GimbalEnvelope,
                  samples: int, seed: int) -> np.ndarray:
    """Seeded uniform joint angles within each joint's range [rad], shape (samples, n)."""
    rng = np.random.default_rng(seed)
    ranges = np.deg2rad([limits.range_of(j, envelope) for j in model.joints])
    return rng.uniform(ranges[:, 0], ranges[:, 1], (samples, model.n))


def _field_gains(model: GimbalModel, q: np.ndarray, bodies: dict) -> np.ndarray:
    """G (samples, n, 3): the joint torques to hold each sample against f = e_x, e_y, e_z."""
    return np.stack([model.load_torque(q, np.tile(axis, (q.shape[0], 1)), bodies)
                     for axis in np.eye(3)], axis=-1)


def check_gimbal(model: GimbalModel, bodies: dict[str, np.ndarray], envelope: Envelope,
                 limits: GimbalEnvelope, torque_limit: np.ndarray, samples: int,
                 seed: int) -> tuple[list[Check], dict[str, Any]]:
    """Every check of the module docstring for one gimbal.

    Parameters
    ----------
    model : GimbalModel
    bodies : dict
        Its body parameters (``GimbalModel.body_parameters``).
    envelope, limits : the paper's envelope (ranges of roll, pitch, yaw joints, the torque
        used when there is no limit) and this gimbal's.
    torque_limit : ndarray, shape (n,)
        Each joint's torque limit [N m] (inf: none; the envelope's torque is used then).
    samples, seed : size and seed of the joint-angle sample.

    Returns
    -------
    checks, figures
        The four checks, and the gimbal's description with the figures behind them.
    """
    q = sample_angles(model, envelope, limits, samples, seed)
    joints, n = model.joints, model.n
    mass = np.array(model.function("mass_matrix").map(q.shape[0])(
        q=q.T, body_inertia=bodies["body_inertia"], mass=bodies["mass"],
        com=bodies["com"])["M"]).reshape(n, q.shape[0], n).transpose(1, 0, 2)
    diagonal = np.einsum("sii->si", mass)
    coupling = np.abs(mass) / np.sqrt(diagonal[:, :, None] * diagonal[:, None, :])
    pairs = {}
    for i in range(n):
        for j in range(i + 1, n):
            k = int(np.argmax(coupling[:, i, j]))
            pairs[f"{joints[i]}-{joints[j]}"] = {
                "max": float(coupling[k, i, j]), "at_deg": np.rad2deg(q[k]).tolist()}
    worst = max(pairs.values(), key=lambda p: p["max"])["max"]
    worst_pair = max(pairs, key=lambda p: pairs[p]["max"])
    effective = {j: {"min": float(diagonal[:, k].min()), "max": float(diagonal[:, k].max()),
                     "at_zero": float(model.effective_inertia(bodies)[k])}
                 for k, j in enumerate(joints)}
    checks = [Check(
        key="coupling", title="Decoupled joints (a controller per joint)",
        status=verdict(worst <= COUPLING_LIMIT), margin=COUPLING_LIMIT - worst, margin_unit="",
        value=worst, limit=f"<= {COUPLING_LIMIT:g}",
        summary=(f"largest coupling |M_ij| / sqrt(M_ii M_jj) = {worst:.3g} ({worst_pair}) over "
                 f"{samples} samples of the joint angles"),
        figures={"pairs": pairs, "effective_inertia": effective},
        notes=[f"a coupling c leaves joint i an effective inertia M_ii (1 - c^2) with joint j "
               f"free: {COUPLING_LIMIT:g} is the {MODEL_ERROR_TOLERANCE:.0%} model error the "
               f"paper's other checks allow",
               "effective inertia M_kk over the envelope [kg m^2]: " + ", ".join(
                   f"{j} {v['min']:.3g}..{v['max']:.3g}" for j, v in effective.items())])]

    gains = _field_gains(model, q, bodies)                        # (samples, n, 3)
    size = np.linalg.norm(gains, axis=-1)
    from_z = np.arccos(np.clip(np.abs(gains[..., 2]) / np.where(size > 0, size, 1.0), 0, 1))
    tilt = math.radians(limits.max_tilt_deg)
    gravity = (model.gravity * size * np.cos(np.maximum(0.0, from_z - tilt))).max(axis=0)
    acceleration = (limits.max_linear_accel * size).max(axis=0)
    friction = np.asarray(bodies["coulomb"], float)
    limit = np.where(np.isfinite(torque_limit), torque_limit, envelope.torque)

    def per_joint(values):
        return {j: float(v) for j, v in zip(joints, values)}

    for key, title, torque, what in (
            ("gravity_torque", "Balanced bodies (gravity left out)", gravity,
             f"gravity ({model.gravity:g} m/s^2, base tilted up to {limits.max_tilt_deg:g} deg)"),
            ("acceleration_torque", "Still base (its linear acceleration left out)", acceleration,
             f"a linear acceleration of O up to {limits.max_linear_accel:g} m/s^2, any direction")):
        spare = friction - torque
        k = int(np.argmin(spare))
        checks.append(Check(
            key=key, title=title, status=verdict(np.all(torque <= friction)),
            margin=float(spare[k]), margin_unit="N m", value=float(torque[k]),
            limit=f"<= the joint's Coulomb friction ({joints[k]}: {friction[k]:.3g} N m)",
            summary=(f"largest torque of {what}: " + ", ".join(
                f"{j} {t:.3g} N m" for j, t in zip(joints, torque))
                + " against friction " + ", ".join(f"{f:.3g}" for f in friction) + " N m"),
            figures={"torque": per_joint(torque), "coulomb": per_joint(friction),
                     "share_of_torque_limit": per_joint(torque / limit)},
            notes=[f"measured: the tightest joint's, {joints[k]}, {spare[k]:+.3g} N m to spare",
                   "below the friction the paper's design already rejects, the imbalance can be "
                   "left out of the model; above it, the controller must carry it (integral or "
                   "adaptive action), and its error grows with it"]))
    share = (gravity + acceleration) / limit
    k = int(np.argmax(share))
    checks.append(Check(
        key="torque_headroom", title="Torque headroom (the motors hold the imbalance)",
        status=verdict(np.all(share <= TORQUE_SHARE)), margin=float(TORQUE_SHARE - share[k]),
        margin_unit="of the torque limit", value=float(share[k]),
        limit=f"<= {TORQUE_SHARE:g} of each joint's torque limit",
        summary=("gravity and acceleration take " + ", ".join(
            f"{j} {s:.3g}" for j, s in zip(joints, share)) + " of the torque limits "
            + ", ".join(f"{v:g}" for v in limit) + " N m"),
        figures={"torque_limit": per_joint(limit), "share": per_joint(share)},
        notes=[f"measured: the largest share, {joints[k]}'s",
               f"the torque limit is the config's simulation.torque_limit where finite, else "
               f"--max-torque ({envelope.torque:g} N m); {TORQUE_SHARE:g} leaves the motors the "
               f"rest for stabilizing (our assumption)"]))
    figures = {**model.describe(), "samples": int(samples), "seed": int(seed),
               "joint_range_deg": {j: list(limits.range_of(j, envelope)) for j in joints},
               "joint_range_from": {j: limits.source_of(j) for j in joints},
               "max_tilt_deg": limits.max_tilt_deg, "max_linear_accel": limits.max_linear_accel,
               "imbalanced": model.imbalanced() or bool(np.any(
                   np.repeat(bodies["mass"], 3) * bodies["com"] != 0)),
               "safe_simplifications": [c.key for c in checks if c.status == HOLDS]}
    return checks, figures
