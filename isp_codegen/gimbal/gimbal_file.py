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
_JOINT_KEYS = ("name", "axis", "inertia", "mass", "com", "viscous", "coulomb")
_IDENTIFIER = re.compile(r"^[A-Za-z][A-Za-z0-9_]*$")
PRESET_DIR = Path(__file__).resolve().parent.parent / "gimbals"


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
        [N m s], [N m].
    """

    name: str
    axis: str
    inertia: tuple[float, ...]
    mass: float
    com: tuple[float, float, float]
    viscous: float
    coulomb: float

    def inertia_tensor(self) -> np.ndarray:
        """The symmetric 3x3 tensor about the centre of mass, in the body's frame [kg m^2]."""
        xx, yy, zz, xy, xz, yz = self.inertia
        return np.array([[xx, xy, xz], [xy, yy, yz], [xz, yz, zz]])

    def to_dict(self) -> dict[str, Any]:
        return {"name": self.name, "axis": self.axis, "inertia": list(self.inertia),
                "mass": self.mass, "com": list(self.com), "viscous": self.viscous,
                "coulomb": self.coulomb}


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
    friction = {}
    for key in ("viscous", "coulomb"):
        friction[key] = _number(table.get(key, 0.0), f"{where}.{key}", fail)
        if friction[key] < 0:
            fail(f"{where}.{key}", f"must not be negative, got {friction[key]}")
    return Joint(name=name, axis=axis, inertia=inertia, mass=mass, com=com, **friction)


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
