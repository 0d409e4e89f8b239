"""Gimbal files: a gimbal described as data (the contract's "Your own gimbal").

A gimbal file is TOML::

    name = "yaw-roll-pitch"
    description = "..."           # optional, one line: what `isp gimbals` prints
    stabilize = "attitude"        # "attitude" (3 joints) or "direction" (2 joints)
    los_axis = "x"                # the camera's line of sight, an axis of the innermost body
    gravity = 9.81                # [m/s^2], optional (9.81)

    [[joint]]                     # from the base outward; all axes meet at the centre O
    name = "yaw"                  # an identifier: letters, digits, _
    axis = "z"                    # axis of the parent's frame: x, y, z, -x, -y, -z
    inertia = [Ixx, Iyy, Izz, Ixy, Ixz, Iyz]   # [kg m^2] about the body's centre of mass
    mass = 0.0                    # [kg], optional (0)
    com = [0.0, 0.0, 0.0]         # [m] centre of mass from O, in the body's frame, optional
    viscous = 0.01                # [N m s], optional (0)
    coulomb = 0.01                # [N m], optional (0)
    friction = "sign"             # optional: "sign", "stick-slip" or "lugre" (below)
    breakaway = 0.015             # [N m] >= coulomb: stick-slip and lugre only (coulomb)
    stribeck_velocity = 0.0       # [rad/s] >= 0: stick-slip and lugre only (0: none)
    sigma0 = 1e3                  # [N m/rad] > 0: lugre only (required)
    sigma1 = 0.0                  # [N m s/rad] >= 0: lugre only (0)

    # The real plant at this joint, all optional; each element is there only when
    # its first key is set non-zero (every default: today's rigid joint, torque
    # applied directly). See ``isp_codegen.loop.plant_elements``.
    motor_inertia = 2e-5          # J_motor, the rotor's inertia about the axis [kg m^2]
    shaft_stiffness = 50.0        # k between the rotor and the body [N m/rad]
    shaft_damping = 0.0           # c between the rotor and the body [N m s/rad]
    winding_resistance = 2.0      # R [ohm]: the motor's electrics
    winding_inductance = 1e-3     # L [H] (0: the current follows at once)
    torque_constant = 0.1         # k_t [N m/A]
    back_emf_constant = 0.1       # k_e [V s/rad], optional (k_t)
    bus_voltage = 24.0            # V [V], |winding voltage| <= V
    current_bandwidth = 1000.0    # [Hz] of the PI current loop (needed when L > 0)
    cogging_amplitude = 0.002     # [N m]: -A sin(N theta + phase), theta the rotor's angle
    cogging_harmonic = 12         # N, periods per revolution (an integer >= 1)
    cogging_phase = 0.0           # [rad]
    cable_stiffness = 0.01        # the harness as a spring about the joint [N m/rad]
    cable_neutral = 0.0           # the joint angle where it is relaxed [rad]
    cable_hysteresis = 0.001      # its Dahl friction's limit [N m]
    cable_hysteresis_stiffness = 1.0  # its Dahl friction's initial stiffness [N m/rad]
    notch_frequency = 200.0       # [Hz] the drive's notch filter on the torque command
    notch_width = 0.3             # its damping z (width)
    notch_depth = 0.0             # its gain at notch_frequency (0: a full notch)

Friction models (:data:`FRICTION_MODELS`), each about the joint's signed axis, with
viscous D = ``viscous``, Coulomb F_c = ``coulomb``, breakaway F_s = ``breakaway`` and
Stribeck velocity v_s = ``stribeck_velocity``:

- ``"sign"`` (the default): -D dq - F_c sign(dq), sign(0) = 0.
- ``"stick-slip"``: exact stick and slip (Modelica's BearingFriction). Stuck, the
  joint does not move at all (dq = 0, ddq = 0) and the friction is the constraint
  torque that holds it; it breaks away when that torque would exceed F_s. Slipping
  forward or backward, the friction is -D dq - F(dq) direction with the Stribeck
  curve F(v) = F_c + (F_s - F_c) exp(-(v / v_s)^2) (v_s = 0: F = F_c, F_s then only
  the breakaway level); it sticks again when dq reaches zero with the holding torque
  at most F_s. The loop locates these instants inside its steps.
- ``"lugre"``: the LuGre model (Canudas de Wit et al., 1995) with a bristle state z:
  dz/dt = dq - sigma0 |dq| z / g(dq), g(v) = F_c + (F_s - F_c) exp(-(v / v_s)^2),
  friction -(sigma0 z + sigma1 dz/dt + sigma2 dq), its parameters (sigma0, sigma1,
  sigma2, Fc, Fs, vs) being (``sigma0``, ``sigma1``, ``viscous``, ``coulomb``,
  ``breakaway``, ``stribeck_velocity``); needs coulomb > 0.

The plant keys (``motor_inertia`` to ``notch_depth``, described in
:data:`PLANT_KEYS`) make a :class:`JointPlant`; they are not the derivation's (a
joint's bodies are): :meth:`Joint.to_dict` leaves them out, so a file's generated
functions do not depend on them, and the closed loop composes them
(``isp_codegen.loop.plant_elements``).

At q = 0 every body frame coincides with the base frame B. Ixy, Ixz, Iyz are the
tensor's own off-diagonal entries (Ixy = -integral of x y dm, as in URDF and
``sympy.physics.mechanics.inertia``); a CAD tool's "products of inertia" often
carry the opposite sign.

The state vector lists the joints from the camera inward, the reverse of the
file's order, so that the paper's chain yaw -> pitch -> roll keeps
q = [roll, pitch, yaw]; :meth:`GimbalDescription.parameters` returns every
per-joint parameter flat, in that order.

Every mistake in a file raises :class:`~isp_codegen.errors.UserError` naming the
file and the key. This module is run time: no SymPy.
"""
from __future__ import annotations

import hashlib
import math
import re
import sys
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from ..errors import UserError
from ..plausibility import MAX_COM_DISTANCE, MAX_GRAVITY, MAX_MASS, MIN_MOMENT, moment_problem
from ..reading import MAX_TOML_BYTES, decode_utf8, parse_toml, read_bytes

#: The axes a joint may turn about, and the camera may look along: unit vectors.
AXES: dict[str, tuple[int, int, int]] = {
    "x": (1, 0, 0), "y": (0, 1, 0), "z": (0, 0, 1),
    "-x": (-1, 0, 0), "-y": (0, -1, 0), "-z": (0, 0, -1),
}
#: What is stabilized, and the number of joints that takes.
JOINTS_TO_STABILIZE = {"attitude": 3, "direction": 2}
#: Order of the six inertia components in a file and in ``body_inertia``.
INERTIA_COMPONENTS = ("Ixx", "Iyy", "Izz", "Ixy", "Ixz", "Iyz")
DEFAULT_GRAVITY = 9.81  # [m/s^2]

#: A principal moment may exceed the sum of the other two by this fraction of the
#: trace: a flat plate sits exactly on the bound, and its printed moments are rounded.
TRIANGLE_RTOL = 1e-9

#: The largest integer a double holds (beyond it float() overflows).
_LARGEST_INTEGER = int(sys.float_info.max)
_TOP_KEYS = ("name", "description", "stabilize", "los_axis", "gravity", "joint")
#: The joint friction models (see the module docstring); "sign" is the default.
FRICTION_MODELS = ("sign", "stick-slip", "lugre")
#: The keys each model beyond "sign" takes (what else a joint's table may not give).
_MODEL_KEYS = {"sign": (), "stick-slip": ("breakaway", "stribeck_velocity"),
               "lugre": ("breakaway", "stribeck_velocity", "sigma0", "sigma1")}
#: The plant keys of a joint: name -> (unit, what it is). Every one defaults to 0
#: (``back_emf_constant``: to ``torque_constant``, the same constant in SI units).
PLANT_KEYS: dict[str, tuple[str, str]] = {
    "motor_inertia": ("kg m^2", "J_motor, the motor rotor's inertia about the joint's axis; "
                      "> 0 makes the joint two masses: rotor, shaft, body"),
    "shaft_stiffness": ("N m/rad", "k of the shaft between the rotor and the body"),
    "shaft_damping": ("N m s/rad", "c of the shaft between the rotor and the body"),
    "winding_resistance": ("ohm", "R of the motor's winding; > 0 gives the motor electrics"),
    "winding_inductance": ("H", "L of the winding; 0: the current follows its reference at "
                           "once within the voltage"),
    "torque_constant": ("N m/A", "k_t: torque per winding current"),
    "back_emf_constant": ("V s/rad", "k_e: voltage per rotor speed (default k_t)"),
    "bus_voltage": ("V", "the largest winding voltage the drive gives"),
    "current_bandwidth": ("Hz", "the PI current loop's bandwidth (kp = 2 pi f L, "
                          "ki = 2 pi f R); needed when L > 0"),
    "cogging_amplitude": ("N m", "A of the cogging torque -A sin(N theta + phase) between the "
                          "rotor and the stator"),
    "cogging_harmonic": ("per revolution", "N, the cogging's periods per revolution "
                         "(an integer >= 1)"),
    "cogging_phase": ("rad", "the cogging's phase at theta = 0"),
    "cable_stiffness": ("N m/rad", "the cable harness as a spring about the joint"),
    "cable_neutral": ("rad", "the joint angle at which the harness is relaxed"),
    "cable_hysteresis": ("N m", "the limit of the harness's Dahl friction (its hysteresis)"),
    "cable_hysteresis_stiffness": ("N m/rad", "the Dahl friction's stiffness at a reversal"),
    "notch_frequency": ("Hz", "f_n of the drive's notch filter on the torque command "
                        "(s^2 + 2 d z w s + w^2) / (s^2 + 2 z w s + w^2), w = 2 pi f_n"),
    "notch_width": ("-", "z, the notch's damping (its width: -3 dB at about f_n (1 +- z))"),
    "notch_depth": ("-", "d, the notch's gain at f_n, 0 (a full notch) to below 1"),
}
_JOINT_KEYS = ("name", "axis", "inertia", "mass", "com", "viscous", "coulomb", "friction",
               "breakaway", "stribeck_velocity", "sigma0", "sigma1", *PLANT_KEYS)
#: The largest cogging harmonic a file may ask for (a motor's slots times poles is far below).
MAX_COGGING_HARMONIC = 10000
_IDENTIFIER = re.compile(r"^[A-Za-z][A-Za-z0-9_]*$")
PRESET_DIR = Path(__file__).resolve().parent.parent / "gimbals"


@dataclass(frozen=True)
class JointPlant:
    """What a real joint has beyond a rigid body and its friction (:data:`PLANT_KEYS`).

    All zero is today's ideal joint: the controller's torque applied directly to a
    rigid body. Each element is present when its first key is non-zero:
    :attr:`two_mass`, :attr:`electrics`, :attr:`cogging`, :attr:`cable`,
    :attr:`cable_hysteresis_on`. Units are those of :data:`PLANT_KEYS`.
    """

    motor_inertia: float = 0.0
    shaft_stiffness: float = 0.0
    shaft_damping: float = 0.0
    winding_resistance: float = 0.0
    winding_inductance: float = 0.0
    torque_constant: float = 0.0
    back_emf_constant: float = 0.0
    bus_voltage: float = 0.0
    current_bandwidth: float = 0.0
    cogging_amplitude: float = 0.0
    cogging_harmonic: float = 0.0
    cogging_phase: float = 0.0
    cable_stiffness: float = 0.0
    cable_neutral: float = 0.0
    cable_hysteresis: float = 0.0
    cable_hysteresis_stiffness: float = 0.0
    notch_frequency: float = 0.0
    notch_width: float = 0.0
    notch_depth: float = 0.0

    @property
    def two_mass(self) -> bool:
        """Rotor and body joined by a shaft of stiffness k (states: the rotor's angle, rate)."""
        return self.motor_inertia > 0

    @property
    def electrics(self) -> bool:
        """Winding, back-EMF and bus voltage between the command and the torque."""
        return self.winding_resistance > 0

    @property
    def inductive(self) -> bool:
        """Electrics with an inductance (states: the current and its PI's integral)."""
        return self.electrics and self.winding_inductance > 0

    @property
    def cogging(self) -> bool:
        return self.cogging_amplitude > 0

    @property
    def cable(self) -> bool:
        return self.cable_stiffness > 0 or self.cable_hysteresis > 0

    @property
    def cable_hysteresis_on(self) -> bool:
        """The harness's Dahl friction (state: its torque)."""
        return self.cable_hysteresis > 0

    @property
    def notch(self) -> bool:
        """The drive's notch filter on the command (states: the filter's two)."""
        return self.notch_frequency > 0

    @property
    def ideal(self) -> bool:
        """No element: the rigid joint, the torque applied directly."""
        return not (self.two_mass or self.electrics or self.cogging or self.cable or self.notch)

    def to_dict(self) -> dict[str, float]:
        """The keys a file sets (those not at their defaults), in :data:`PLANT_KEYS` order."""
        out = {}
        for key in PLANT_KEYS:
            value = getattr(self, key)
            default = self.torque_constant if key == "back_emf_constant" else 0.0
            if value != default:
                out[key] = value
        return out


@dataclass(frozen=True)
class Joint:
    """One joint and the body it turns.

    Attributes
    ----------
    name : str
        Labels tables, plots and the generated functions' outputs.
    axis : str
        Axis of the parent's frame it turns about: one of :data:`AXES`.
    inertia : tuple of 6 float
        [Ixx, Iyy, Izz, Ixy, Ixz, Iyz] of the body about its centre of mass, in
        its own frame [kg m^2].
    mass : float
        [kg].
    com : tuple of 3 float
        Centre of mass from O, in the body's frame [m].
    viscous, coulomb : float
        Joint friction -viscous dq - coulomb sign(dq) about the signed axis
        [N m s], [N m] (the "sign" model; the others' D and F_c).
    friction : str
        The friction model, one of :data:`FRICTION_MODELS` (module docstring).
    breakaway : float
        F_s [N m], at least ``coulomb`` (stick-slip, lugre; ``coulomb`` otherwise).
    stribeck_velocity : float
        v_s [rad/s] of the Stribeck curve; 0: none.
    sigma0, sigma1 : float
        LuGre's bristle stiffness [N m/rad] and damping [N m s/rad] (0 for the others).
    plant : JointPlant
        The motor, shaft, cogging and cable at the joint (all zero: the ideal joint).
        Not in :meth:`to_dict`, which is what the derivation takes.
    """

    name: str
    axis: str
    inertia: tuple[float, ...]
    mass: float
    com: tuple[float, float, float]
    viscous: float
    coulomb: float
    friction: str = "sign"
    breakaway: float | None = None
    stribeck_velocity: float = 0.0
    sigma0: float = 0.0
    sigma1: float = 0.0
    plant: JointPlant = JointPlant()

    @property
    def breakaway_torque(self) -> float:
        """F_s [N m]: ``breakaway``, or ``coulomb`` when not given."""
        return self.coulomb if self.breakaway is None else self.breakaway

    def inertia_tensor(self) -> np.ndarray:
        """The symmetric 3x3 tensor about the centre of mass, in the body's frame [kg m^2]."""
        xx, yy, zz, xy, xz, yz = self.inertia
        return np.array([[xx, xy, xz], [xy, yy, yz], [xz, yz, zz]])

    def to_dict(self) -> dict[str, Any]:
        return {"name": self.name, "axis": self.axis, "inertia": list(self.inertia),
                "mass": self.mass, "com": list(self.com), "viscous": self.viscous,
                "coulomb": self.coulomb, **self.friction_dict()}

    def friction_dict(self) -> dict[str, Any]:
        """The friction model's keys as a file gives them (none for "sign")."""
        if self.friction == "sign":
            return {}
        out: dict[str, Any] = {"friction": self.friction}
        for key in _MODEL_KEYS[self.friction]:
            value = getattr(self, key)
            if value is not None:
                out[key] = value
        return out


@dataclass(frozen=True)
class GimbalDescription:
    """A validated gimbal file.

    Attributes
    ----------
    joints : tuple of Joint
        From the base outward (the file's order); ``state_joints`` is the
        reverse, the order of the state vector.
    source : str
        The file it was read from (for messages).
    content_hash : str
        SHA-256 of the file's bytes (hex).
    """

    name: str
    stabilize: str
    los_axis: str
    gravity: float
    joints: tuple[Joint, ...]
    description: str = ""
    source: str = "<gimbal>"
    content_hash: str = ""

    @property
    def state_joints(self) -> tuple[Joint, ...]:
        """The joints from the camera inward: the state vector's order."""
        return tuple(reversed(self.joints))

    @property
    def state_names(self) -> tuple[str, ...]:
        return tuple(j.name for j in self.state_joints)

    @property
    def n_joints(self) -> int:
        return len(self.joints)

    def chain_text(self) -> str:
        """The chain from the base outward, e.g. ``yaw(z) -> pitch(y) -> roll(x)``."""
        return " -> ".join(f"{j.name}({j.axis})" for j in self.joints)

    def parameters(self) -> dict[str, np.ndarray]:
        """The body parameters as the generated functions take them, in state order.

        Returns
        -------
        dict
            ``body_inertia`` (6 n) [kg m^2], ``mass`` (n) [kg], ``com`` (3 n) [m],
            ``viscous`` (n) [N m s], ``coulomb`` (n) [N m].
        """
        joints = self.state_joints
        return {
            "body_inertia": np.array([v for j in joints for v in j.inertia], dtype=float),
            "mass": np.array([j.mass for j in joints], dtype=float),
            "com": np.array([v for j in joints for v in j.com], dtype=float),
            "viscous": np.array([j.viscous for j in joints], dtype=float),
            "coulomb": np.array([j.coulomb for j in joints], dtype=float),
        }

    def friction_models(self) -> tuple[str, ...]:
        """Each joint's friction model, in state order."""
        return tuple(j.friction for j in self.state_joints)

    def friction_parameters(self) -> dict[str, np.ndarray]:
        """The friction models' parameters in state order: ``breakaway`` (n) [N m],
        ``stribeck_velocity`` (n) [rad/s], ``sigma0`` (n) [N m/rad], ``sigma1`` (n)
        [N m s/rad]; a "sign" joint's breakaway is its coulomb, the rest 0."""
        joints = self.state_joints
        return {"breakaway": np.array([j.breakaway_torque for j in joints], dtype=float),
                "stribeck_velocity": np.array([j.stribeck_velocity for j in joints], float),
                "sigma0": np.array([j.sigma0 for j in joints], dtype=float),
                "sigma1": np.array([j.sigma1 for j in joints], dtype=float)}

    def plants(self) -> tuple[JointPlant, ...]:
        """Each joint's :class:`JointPlant`, in state order."""
        return tuple(j.plant for j in self.state_joints)

    def specific_force_at_rest(self) -> np.ndarray:
        """What an accelerometer at O reads with the base at rest and level [m/s^2], in B.

        B's z axis points down, so a_O - g = [0, 0, -gravity].
        """
        return np.array([0.0, 0.0, -self.gravity])

    def for_c(self) -> dict[str, Any]:
        """:meth:`to_dict` with the texts that the derivation writes into C comments
        (the name, the description) made safe there (:func:`c_comment_safe`)."""
        data = self.to_dict()
        data["name"], data["description"] = (c_comment_safe(data["name"]),
                                             c_comment_safe(data["description"]))
        return data

    def to_dict(self) -> dict[str, Any]:
        """Plain data (what the derivation takes): joints from the base outward."""
        return {"name": self.name, "description": self.description,
                "stabilize": self.stabilize, "los_axis": self.los_axis,
                "gravity": self.gravity, "joints": [j.to_dict() for j in self.joints]}


def c_comment_safe(text: str) -> str:
    """``text`` as it may stand inside a C block comment: no ``*/`` to end it early, no
    ``/*`` (``-Wcomment``), no line break or other control character, no trigraph."""
    text = "".join(c if c.isprintable() else " " for c in text)
    return text.replace("*/", "* /").replace("/*", "/ *").replace("??", "? ?")


# --- Reading -----------------------------------------------------------------------

def read_gimbal_file(path: str | Path) -> GimbalDescription:
    """Read and validate a gimbal file.

    Raises
    ------
    UserError
        Missing or unreadable file, not UTF-8, not TOML, or any invalid key; the
        message names the file and the key.
    """
    path = Path(path)
    raw = read_bytes(path, "gimbal file", MAX_TOML_BYTES)
    return parse_gimbal(raw, source=str(path))


def parse_gimbal(raw: bytes, source: str = "<gimbal>") -> GimbalDescription:
    """Validate the bytes of a gimbal file (see the module's docstring for the format)."""
    data = parse_toml(decode_utf8(raw, source), source)
    return _description(data, source, hashlib.sha256(raw).hexdigest(), default_name=_stem(source))


def gimbal_from_tables(data: dict[str, Any], source: str = "<gimbal>") -> GimbalDescription:
    """Validate a gimbal given as the parsed tables of a file (``joint`` a list of tables).

    What :func:`parse_gimbal` checks, for a gimbal made in code (a sweep's drawn
    bodies); its ``content_hash`` is that of :func:`gimbal_toml`'s text of it, the
    file that describes it.
    """
    checked = _description(data, source, "", default_name=_stem(source))
    text = gimbal_toml(checked)
    return _description(data, source, hashlib.sha256(text.encode()).hexdigest(),
                        default_name=_stem(source))


def gimbal_toml(gimbal: GimbalDescription) -> str:
    """The gimbal as a gimbal file that reads back to the same description (every float
    written as the shortest text of the same double)."""
    def text(value: Any) -> str:
        if isinstance(value, str):
            return '"' + value.replace("\\", "\\\\").replace('"', '\\"') + '"'
        if isinstance(value, (tuple, list)):
            return "[" + ", ".join(text(v) for v in value) + "]"
        return repr(float(value))

    lines = [f"{key} = {text(getattr(gimbal, key))}"
             for key in ("name", "description", "stabilize", "los_axis", "gravity")]
    for joint in gimbal.joints:
        lines += ["", "[[joint]]"]
        lines += [f"{key} = {text(value)}" for key, value in joint.to_dict().items()]
        lines += [f"{key} = {text(value)}" for key, value in joint.plant.to_dict().items()]
    return "\n".join(lines) + "\n"


def _stem(source: str) -> str:
    return Path(source).stem if source and not source.startswith("<") else "gimbal"


def _description(data: dict[str, Any], source: str, content_hash: str,
                 default_name: str) -> GimbalDescription:
    def fail(key: str, problem: str):
        raise UserError(f"{source}: {key}: {problem}")

    _unknown_keys(data, _TOP_KEYS, "", fail)
    name = _string(data.get("name", default_name), "name", fail)
    if not name.strip():
        fail("name", "must not be empty")
    description = _string(data.get("description", ""), "description", fail)
    if "\n" in description:
        fail("description", "must be one line")
    if "joint" not in data:
        fail("joint", "missing: list the joints as [[joint]] tables, from the base outward")
    tables = data["joint"]
    if not isinstance(tables, list) or not all(isinstance(t, dict) for t in tables):
        fail("joint", "must be [[joint]] tables, one per joint")
    if not 2 <= len(tables) <= 3:
        fail("joint", f"a gimbal has 2 or 3 joints, this one has {len(tables)}")
    joints = tuple(_joint(t, k, fail) for k, t in enumerate(tables))

    names = [j.name for j in joints]
    for k, joint in enumerate(joints):
        if names.index(joint.name) != k:
            fail(f"joint[{k}].name", f"{joint.name!r} is already joint[{names.index(joint.name)}]'s")
    for k in range(1, len(joints)):
        if _parallel(joints[k].axis, joints[k - 1].axis):
            fail(f"{_joint_key(k, joints[k].name)}.axis",
                 f"{joints[k].axis!r} is parallel to joint[{k - 1}] ({joints[k - 1].name})'s axis "
                 f"{joints[k - 1].axis!r}: two joints in a row on one axis are one joint")

    default_stabilize = "attitude" if len(joints) == 3 else "direction"
    stabilize = _string(data.get("stabilize", default_stabilize), "stabilize", fail)
    if stabilize not in JOINTS_TO_STABILIZE:
        fail("stabilize", f"must be one of {', '.join(JOINTS_TO_STABILIZE)}, got {stabilize!r}")
    if JOINTS_TO_STABILIZE[stabilize] != len(joints):
        fail("stabilize", f"{stabilize!r} takes {JOINTS_TO_STABILIZE[stabilize]} joints, "
             f"this gimbal has {len(joints)} (\"attitude\": 3, \"direction\": 2)")
    los_axis = _axis(data.get("los_axis", "x"), "los_axis", fail)
    inner = joints[-1]
    if stabilize == "direction" and _parallel(los_axis, inner.axis):
        fail("los_axis", f"{los_axis!r} is the innermost joint's axis ({inner.name}: "
             f"{inner.axis!r}): turning it cannot move the line of sight")
    gravity = _number(data.get("gravity", DEFAULT_GRAVITY), "gravity", fail)
    if gravity < 0:
        fail("gravity", f"must not be negative, got {gravity} m/s^2")
    if gravity > MAX_GRAVITY:
        fail("gravity", f"{gravity:.3g} m/s^2 is above any real gravity's (at most "
             f"{MAX_GRAVITY:g} m/s^2; the Earth's is 9.81)")
    return GimbalDescription(name=name, stabilize=stabilize, los_axis=los_axis, gravity=gravity,
                             joints=joints, description=description, source=source,
                             content_hash=content_hash)


def _joint(table: dict[str, Any], k: int, fail) -> Joint:
    where = f"joint[{k}]"
    _unknown_keys(table, _JOINT_KEYS, where + ".", fail)
    if "name" not in table:
        fail(f"{where}.name", "missing")
    name = _string(table["name"], f"{where}.name", fail)
    if not _IDENTIFIER.match(name):
        fail(f"{where}.name", f"{name!r} must start with a letter and hold only letters, "
             "digits and _ (it names the generated functions' outputs)")
    where = _joint_key(k, name)
    for key in ("axis", "inertia"):
        if key not in table:
            fail(f"{where}.{key}", "missing")
    axis = _axis(table["axis"], f"{where}.axis", fail)
    inertia = _numbers(table["inertia"], 6, f"{where}.inertia", fail)
    _check_inertia(inertia, f"{where}.inertia", fail)
    mass = _number(table.get("mass", 0.0), f"{where}.mass", fail)
    if mass < 0:
        fail(f"{where}.mass", f"must not be negative, got {mass} kg")
    if mass > MAX_MASS:
        fail(f"{where}.mass", f"{mass:.3g} kg is above any gimbal body's ({MAX_MASS:g} kg)")
    com = _numbers(table.get("com", [0.0, 0.0, 0.0]), 3, f"{where}.com", fail)
    distance = math.hypot(*com)
    if distance > MAX_COM_DISTANCE:
        fail(f"{where}.com", f"{distance:.3g} m from the centre O, far outside any gimbal "
             f"(at most {MAX_COM_DISTANCE:g} m); millimetres written as metres?")
    friction: dict[str, Any] = {}
    for key in ("viscous", "coulomb"):
        friction[key] = _number(table.get(key, 0.0), f"{where}.{key}", fail)
        if friction[key] < 0:
            fail(f"{where}.{key}", f"must not be negative, got {friction[key]}")
    friction.update(_friction_model(table, where, friction["coulomb"], fail))
    return Joint(name=name, axis=axis, inertia=inertia, mass=mass, com=com, **friction,
                 plant=_joint_plant(table, where, fail))


def _joint_plant(table: dict[str, Any], where: str, fail) -> JointPlant:
    """The plant keys of one joint's table, checked (:data:`PLANT_KEYS`)."""
    values = {key: _number(table[key], f"{where}.{key}", fail)
              for key in PLANT_KEYS if key in table}
    signed = ("cogging_phase", "cable_neutral")
    for key, value in values.items():
        if key not in signed and value < 0:
            fail(f"{where}.{key}", f"must not be negative, got {value} {PLANT_KEYS[key][0]}")
    values.setdefault("back_emf_constant", values.get("torque_constant", 0.0))
    plant = JointPlant(**values)

    def need(key: str, because: str) -> None:
        if not getattr(plant, key) > 0:
            fail(f"{where}.{key}", f"missing or zero: {because} needs it > 0 "
                 f"[{PLANT_KEYS[key][0]}]")

    def unused(keys: tuple[str, ...], element: str, first: str) -> None:
        for key in keys:
            if key in values and values[key] != 0 and not (
                    key == "back_emf_constant" and values[key] == plant.torque_constant):
                fail(f"{where}.{key}", f"set without {element} ({first} = 0): it would "
                     "do nothing")

    if plant.two_mass:
        need("shaft_stiffness", "a two-mass joint (motor_inertia > 0)")
    else:
        unused(("shaft_stiffness", "shaft_damping"), "a rotor", "motor_inertia")
    if plant.electrics:
        need("torque_constant", "the motor electrics (winding_resistance > 0)")
        need("bus_voltage", "the motor electrics (winding_resistance > 0)")
        if plant.winding_inductance > 0:
            need("current_bandwidth", "a winding with inductance")
    else:
        unused(("winding_inductance", "torque_constant", "back_emf_constant", "bus_voltage",
                "current_bandwidth"), "the motor electrics", "winding_resistance")
    if plant.cogging:
        harmonic = plant.cogging_harmonic
        if harmonic != int(harmonic) or not 1 <= harmonic <= MAX_COGGING_HARMONIC:
            fail(f"{where}.cogging_harmonic", f"must be a whole number of periods per "
                 f"revolution, 1 to {MAX_COGGING_HARMONIC}, got {harmonic:g}")
    else:
        unused(("cogging_harmonic", "cogging_phase"), "cogging", "cogging_amplitude")
    if plant.cable_hysteresis_on:
        need("cable_hysteresis_stiffness", "the harness's hysteresis (cable_hysteresis > 0)")
    else:
        unused(("cable_hysteresis_stiffness",), "the harness's hysteresis", "cable_hysteresis")
    if not plant.cable:
        unused(("cable_neutral",), "a harness", "cable_stiffness")
    if plant.notch:
        need("notch_width", "a notch filter (notch_frequency > 0)")
        if not plant.notch_depth < 1:
            fail(f"{where}.notch_depth", f"must be below 1 (the gain at the notch), got "
                 f"{plant.notch_depth:g}")
    else:
        unused(("notch_width", "notch_depth"), "a notch filter", "notch_frequency")
    return plant


def _friction_model(table: dict[str, Any], where: str, coulomb: float, fail) -> dict[str, Any]:
    """The ``friction`` key and its model's keys (module docstring), checked."""
    model = _string(table.get("friction", "sign"), f"{where}.friction", fail)
    if model not in FRICTION_MODELS:
        fail(f"{where}.friction", f"unknown model {model!r} (one of "
             f"{', '.join(repr(m) for m in FRICTION_MODELS)})")
    for key in ("breakaway", "stribeck_velocity", "sigma0", "sigma1"):
        if key in table and key not in _MODEL_KEYS[model]:
            takes = [m for m, keys in _MODEL_KEYS.items() if key in keys]
            fail(f"{where}.{key}", f"the friction model {model!r} takes no {key} (it is "
                 f"for {' and '.join(repr(m) for m in takes)})")
    out: dict[str, Any] = {"friction": model}
    for key in ("stribeck_velocity", "sigma0", "sigma1"):
        if key in table:
            out[key] = _number(table[key], f"{where}.{key}", fail)
            if out[key] < 0:
                fail(f"{where}.{key}", f"must not be negative, got {out[key]}")
    if "breakaway" in table:
        out["breakaway"] = _number(table["breakaway"], f"{where}.breakaway", fail)
        if out["breakaway"] < coulomb:
            fail(f"{where}.breakaway", f"{out['breakaway']} N m is below the joint's coulomb "
                 f"{coulomb} N m: the breakaway torque is at least the Coulomb torque")
    if model == "lugre":
        if "sigma0" not in table or out["sigma0"] <= 0:
            fail(f"{where}.sigma0", "lugre needs the bristle stiffness sigma0 > 0 [N m/rad]")
        if coulomb <= 0:
            fail(f"{where}.coulomb", "lugre needs a Coulomb torque > 0 (g(v) >= coulomb "
                 "divides its bristle law)")
    if model == "lugre" and out.get("breakaway", coulomb) > coulomb \
            and out.get("stribeck_velocity", 0.0) == 0:
        fail(f"{where}.stribeck_velocity", "lugre with breakaway > coulomb needs a "
             "Stribeck velocity > 0 [rad/s]")
    return out


def _joint_key(k: int, name: str) -> str:
    return f"joint[{k}] ({name})"


def _parallel(a: str, b: str) -> bool:
    return a.lstrip("-") == b.lstrip("-")


def _check_inertia(inertia: tuple[float, ...], key: str, fail) -> None:
    xx, yy, zz, xy, xz, yz = inertia
    moments = np.linalg.eigvalsh(np.array([[xx, xy, xz], [xy, yy, yz], [xz, yz, zz]]))
    if moments[0] <= 0:
        fail(key, "is not positive definite (principal moments "
             f"{', '.join(f'{m:.4g}' for m in moments)} kg m^2): a rigid body needs all three > 0")
    # A real mass distribution has each principal moment at most the sum of the
    # other two (I1 + I2 - I3 = 2 * integral of the third coordinate squared dm).
    # The smallest moment against the lower bound, the largest against the upper one.
    problem = moment_problem(float(moments[0])) if moments[0] < MIN_MOMENT \
        else moment_problem(float(moments[2]))
    if problem is not None:
        fail(key, problem)
    largest, others = moments[2], moments[0] + moments[1]
    if largest - others > TRIANGLE_RTOL * float(np.sum(moments)):
        fail(key, f"breaks the triangle inequality: principal moment {largest:.4g} exceeds "
             f"the sum of the other two, {others:.4g} kg m^2 (no body has such a tensor)")


def _unknown_keys(table: dict[str, Any], known: tuple[str, ...], prefix: str, fail) -> None:
    for key in table:
        if key not in known:
            fail(f"{prefix}{key}", f"unknown key (known: {', '.join(known)})")


def _kind(value: Any) -> str:
    return {dict: "a table", list: "a list", str: "a string", bool: "a boolean",
            int: "an integer", float: "a number"}.get(type(value), type(value).__name__)


def _string(value: Any, key: str, fail) -> str:
    if not isinstance(value, str):
        fail(key, f"must be a string, got {_kind(value)}")
    return value


def _axis(value: Any, key: str, fail) -> str:
    text = _string(value, key, fail)
    if text not in AXES:
        fail(key, f"unknown axis {text!r} (one of {', '.join(AXES)})")
    return text


def _number(value: Any, key: str, fail) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        fail(key, f"must be a number, got {_kind(value)}")
    if isinstance(value, int) and abs(value) > _LARGEST_INTEGER:
        fail(key, "an integer beyond the range of a double (1.8e308)")
    if not math.isfinite(value):
        fail(key, f"must be finite, got {value}")
    return float(value)


def _numbers(value: Any, size: int, key: str, fail) -> tuple[float, ...]:
    if not isinstance(value, list):
        fail(key, f"must be a list of {size} numbers, got {_kind(value)}")
    if len(value) != size:
        fail(key, f"must be a list of {size} numbers, got {len(value)}")
    return tuple(_number(v, f"{key}[{i}]", fail) for i, v in enumerate(value))


# --- Presets -----------------------------------------------------------------------

def preset_names() -> list[str]:
    """Names of the gimbals shipped with the package, ``paper`` first."""
    names = sorted(p.stem for p in PRESET_DIR.glob("*.toml"))
    return sorted(names, key=lambda n: n != "paper")


def read_preset(name: str) -> GimbalDescription:
    """A shipped gimbal by name (see ``isp gimbals``)."""
    if name not in preset_names():
        raise UserError(f"no gimbal preset {name!r} (presets: {', '.join(preset_names())})")
    return read_gimbal_file(PRESET_DIR / f"{name}.toml")


def load_gimbal(gimbal: str | Path) -> GimbalDescription:
    """A preset by name, else a gimbal file by path."""
    if isinstance(gimbal, str) and gimbal in preset_names():
        return read_preset(gimbal)
    path = Path(gimbal)
    if not path.exists() and isinstance(gimbal, str) and path.suffix != ".toml":
        raise UserError(f"{gimbal}: neither a gimbal preset ({', '.join(preset_names())}) "
                        "nor a gimbal file")
    return read_gimbal_file(path)


def is_preset(gimbal: str | Path) -> bool:
    return isinstance(gimbal, str) and gimbal in preset_names()
