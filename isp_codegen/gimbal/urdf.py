"""A gimbal from a CAD tool's URDF, and a gimbal file as URDF.

URDF (the Robot Description Format that SolidWorks' and Onshape's exporters write and
Pinocchio, MuJoCo and Gazebo read) gives each link a frame, an inertial (the centre of
mass's pose ``origin xyz rpy`` in the link's frame, the mass and the tensor
``ixx ixy ixz iyy iyz izz`` about the centre of mass in that pose's axes) and each joint
the pose of its child's frame in its parent's (``origin``) and an axis in the child's
frame. A gimbal file (the contract's "Your own gimbal") has one frame per body that
coincides with the base's B at q = 0, every axis one of B's, all meeting at the centre
O, and each body's centre of mass from O and its tensor in that frame.

:func:`gimbal_from_urdf` turns the one into the other. At q = 0 each link's frame is
placed in the base link's frame by composing the joint origins; each revolute axis,
through its joint's origin, is carried into the base frame; the axes must meet in one
point (:data:`AXIS_MEET_TOL`), which is O, and lie along a coordinate axis of the base
(:data:`AXIS_ALIGN_TOL`). Each body (the child link of a revolute joint with every
link hanging from it by fixed joints, merged by the parallel-axis theorem) is then
expressed in B's axes at O: com = R (origin of its inertial) + p - O and
I = R R_rpy I_urdf R_rpy^T R^T. The products of inertia are the tensor's own entries
(I_xy = -integral of x y dm), which is URDF's convention and the gimbal file's: no sign
changes; a CAD tool's "products of inertia" may carry the opposite sign (its exporter
has already turned them into URDF's). Joint ``<dynamics damping friction>`` become the
joint's viscous and Coulomb friction.

Up and down: the gimbal file's B has z down (at rest its specific force is [0, 0, -g]),
and a URDF's base, by ROS's REP 103 and Pinocchio's default gravity, has z up. By
default (``up="+z"``) B is the URDF's base turned half a turn about its x axis
(x forward, y and z flipped: :data:`Z_UP_TO_B`), so that its z points down; a URDF
whose base already has z down is taken as B with ``up="-z"``. The joint angles are
the URDF's either way (an axis flips with the frame, and a turn about it is the same
turn), and :func:`urdf_from_gimbal` turns B back the same way, so that a gimbal file
written as URDF and read back is the same file.

:func:`urdf_from_gimbal` writes a gimbal file back as URDF: a base link ``base`` (B,
z down as the gimbal's), one link per body with its inertial at its centre of mass,
every joint at O with its signed axis, so that other tools fly the same gimbal.

Refused with one line: a joint type the gimbal model does not have (prismatic,
planar, floating), axes that do not meet in one point, an axis not along one of the
base's, a chain that branches without ``--chain``, a link without an inertial, fewer
than 2 or more than 3 revolute joints, XML with a DOCTYPE (entities are not expanded).
"""
from __future__ import annotations

import math
import xml.etree.ElementTree as ET
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ..errors import UserError
from .gimbal_file import GimbalDescription, gimbal_from_tables, gimbal_toml

#: Two joint axes meet when the distance between their lines is below this [m]: far
#: below any machining tolerance, far above a CAD export's rounding of positions.
AXIS_MEET_TOL = 1e-6
#: An axis lies along a base axis when its other components are below this (unit vector).
AXIS_ALIGN_TOL = 1e-9
#: Largest URDF accepted [bytes]: a gimbal's is a few kB; a mesh-laden export, a few MB.
MAX_URDF_BYTES = 50 * 2 ** 20
#: Joint types of URDF that a gimbal's chain may hold (fixed ones are merged away).
REVOLUTE = ("revolute", "continuous")
#: Coordinates in a z-up URDF base -> in B (z down): half a turn about x, exactly.
Z_UP_TO_B = np.diag([1.0, -1.0, -1.0])
#: Which way the URDF base's z points: "+z" up (ROS, Pinocchio), "-z" down (B as it is).
UP_CHOICES = ("+z", "-z")


def _floats(text: str | None, size: int, where: str, default: float | None = 0.0) -> np.ndarray:
    if text is None:
        if default is None:
            raise UserError(f"{where} is missing")
        return np.full(size, default)
    parts = text.split()
    try:
        values = np.array([float(p) for p in parts])
    except ValueError:
        raise UserError(f"{where} must be {size} numbers, got {text!r}") from None
    if values.size != size or not np.all(np.isfinite(values)):
        raise UserError(f"{where} must be {size} finite numbers, got {text!r}")
    return values


def rpy_matrix(rpy: np.ndarray) -> np.ndarray:
    """URDF's fixed-axis roll, pitch, yaw: R = Rz(yaw) Ry(pitch) Rx(roll)."""
    r, p, y = rpy
    cr, sr, cp, sp, cy, sy = math.cos(r), math.sin(r), math.cos(p), math.sin(p), math.cos(y), \
        math.sin(y)
    return np.array([[cy * cp, cy * sp * sr - sy * cr, cy * sp * cr + sy * sr],
                     [sy * cp, sy * sp * sr + cy * cr, sy * sp * cr - cy * sr],
                     [-sp, cp * sr, cp * cr]])


@dataclass
class _Body:
    """Mass, centre of mass and tensor about it, in one frame [kg, m, kg m^2]."""

    mass: float
    com: np.ndarray
    tensor: np.ndarray

    def moved(self, rotation: np.ndarray, offset: np.ndarray) -> _Body:
        """The same body in a frame where a point x of this one is R x + offset."""
        return _Body(self.mass, rotation @ self.com + offset, rotation @ self.tensor @ rotation.T)

    def plus(self, other: _Body) -> _Body:
        """Two bodies in one frame merged (the parallel-axis theorem)."""
        mass = self.mass + other.mass
        if mass <= 0:
            return _Body(0.0, np.zeros(3), self.tensor + other.tensor)
        com = (self.mass * self.com + other.mass * other.com) / mass

        def shifted(body: _Body) -> np.ndarray:
            d = body.com - com
            return body.tensor + body.mass * (d @ d * np.eye(3) - np.outer(d, d))

        return _Body(mass, com, shifted(self) + shifted(other))


def _inertial(link: ET.Element, source: str) -> _Body:
    name = link.get("name")
    inertial = link.find("inertial")
    if inertial is None:
        return _Body(0.0, np.zeros(3), np.zeros((3, 3)))
    where = f"{source}: link {name!r}"
    origin = inertial.find("origin")
    xyz = _floats(None if origin is None else origin.get("xyz"), 3, f"{where} inertial xyz")
    rpy = _floats(None if origin is None else origin.get("rpy"), 3, f"{where} inertial rpy")
    mass_el = inertial.find("mass")
    mass = float(_floats(None if mass_el is None else mass_el.get("value"), 1,
                         f"{where} mass", default=None)[0])
    tensor_el = inertial.find("inertia")
    if tensor_el is None:
        raise UserError(f"{where}: its inertial has no <inertia>")
    entries = {key: float(_floats(tensor_el.get(key), 1, f"{where} inertia {key}", None)[0])
               for key in ("ixx", "ixy", "ixz", "iyy", "iyz", "izz")}
    tensor = np.array([[entries["ixx"], entries["ixy"], entries["ixz"]],
                       [entries["ixy"], entries["iyy"], entries["iyz"]],
                       [entries["ixz"], entries["iyz"], entries["izz"]]])
    rotation = rpy_matrix(rpy)
    return _Body(mass, xyz, rotation @ tensor @ rotation.T)


def _parse(path: Path) -> ET.Element:
    try:
        raw = path.read_bytes()
    except FileNotFoundError:
        raise UserError(f"{path}: no such URDF file") from None
    except OSError as exc:
        raise UserError(f"{path}: cannot read: {exc.strerror or exc}") from None
    if len(raw) > MAX_URDF_BYTES:
        raise UserError(f"{path}: {len(raw)} bytes, more than a URDF of a gimbal "
                        f"({MAX_URDF_BYTES} at most)")
    if b"<!DOCTYPE" in raw or b"<!ENTITY" in raw:
        raise UserError(f"{path}: holds a DOCTYPE or ENTITY declaration, which a URDF has "
                        f"no use for (not expanded)")
    try:
        root = ET.fromstring(raw)
    except ET.ParseError as exc:
        raise UserError(f"{path}: not valid XML: {exc}") from None
    if root.tag != "robot":
        raise UserError(f"{path}: not a URDF (its root element is <{root.tag}>, not <robot>)")
    return root


def gimbal_from_urdf(path: str | Path, chain: list[str] | None = None,
                     name: str | None = None, stabilize: str | None = None,
                     los_axis: str = "x", gravity: float = 9.81,
                     up: str = "+z") -> GimbalDescription:
    """The gimbal a URDF describes (see the module docstring).

    Parameters
    ----------
    path : the URDF file.
    chain : the links from the base outward (the base link first); None: the URDF's one
        chain from its root link (refused when it branches into more than one).
    name : the gimbal's name (default: the robot's).
    stabilize : "attitude" or "direction" (default: attitude for 3 joints, direction
        for 2).
    los_axis, gravity : as in a gimbal file.
    up : which way the URDF base's z points (module docstring): "+z" (default) or "-z".
    """
    if up not in UP_CHOICES:
        raise UserError(f"up must be one of {', '.join(UP_CHOICES)}, got {up!r}")
    flip = Z_UP_TO_B if up == "+z" else np.eye(3)
    path = Path(path)
    source = str(path)
    root = _parse(path)
    links = {link.get("name"): link for link in root.findall("link")}
    joints = root.findall("joint")
    by_child: dict[str, ET.Element] = {}
    children: dict[str, list[ET.Element]] = {name: [] for name in links}
    for joint in joints:
        parent_el, child_el = joint.find("parent"), joint.find("child")
        if parent_el is None or child_el is None:
            raise UserError(f"{source}: joint {joint.get('name')!r} needs a parent and a child")
        parent, child = parent_el.get("link"), child_el.get("link")
        if parent not in links or child not in links:
            raise UserError(f"{source}: joint {joint.get('name')!r} joins a link that is not "
                            f"defined ({parent!r} -> {child!r})")
        by_child[child] = joint
        children[parent].append(joint)
    roots = [name for name in links if name not in by_child]
    if len(roots) != 1:
        raise UserError(f"{source}: needs one root link, found {', '.join(roots) or 'none'}")
    moving = _moving_chain(root, links, children, by_child, roots[0], chain, source)

    # Every link's frame at q = 0 in the base link's frame (rotation, position).
    poses = {roots[0]: (flip, np.zeros(3))}   # in B's axes
    order = [roots[0]]
    for link_name in order:
        rotation, position = poses[link_name]
        for joint in children[link_name]:
            origin = joint.find("origin")
            where = f"{source}: joint {joint.get('name')!r} origin"
            xyz = _floats(None if origin is None else origin.get("xyz"), 3, f"{where} xyz")
            rpy = _floats(None if origin is None else origin.get("rpy"), 3, f"{where} rpy")
            child = joint.find("child").get("link")
            poses[child] = (rotation @ rpy_matrix(rpy), rotation @ xyz + position)
            order.append(child)

    axes, points = [], []
    for joint in moving:
        child = joint.find("child").get("link")
        rotation, position = poses[child]
        axis_el = joint.find("axis")
        axis = _floats(None if axis_el is None else axis_el.get("xyz"), 3,
                       f"{source}: joint {joint.get('name')!r} axis", default=None) \
            if axis_el is not None else np.array([1.0, 0.0, 0.0])
        norm = np.linalg.norm(axis)
        if norm == 0:
            raise UserError(f"{source}: joint {joint.get('name')!r} has a zero axis")
        axes.append(rotation @ (axis / norm))
        points.append(position)
    centre = _meeting_point(axes, points, moving, source)

    tables = []
    for joint, axis in zip(moving, axes):
        body = _merged_body(joint.find("child").get("link"), links, children, poses, source)
        body = body.moved(np.eye(3), -centre)  # about O
        dynamics = joint.find("dynamics")
        viscous = float(_floats(None if dynamics is None else dynamics.get("damping"), 1,
                                f"{source}: joint {joint.get('name')!r} damping")[0])
        coulomb = float(_floats(None if dynamics is None else dynamics.get("friction"), 1,
                                f"{source}: joint {joint.get('name')!r} friction")[0])
        t = body.tensor
        tables.append({
            "name": joint.get("name"), "axis": _axis_name(axis, joint, source),
            "inertia": [t[0, 0], t[1, 1], t[2, 2], t[0, 1], t[0, 2], t[1, 2]],
            "mass": body.mass, "com": list(body.com) if body.mass > 0 else [0.0, 0.0, 0.0],
            "viscous": viscous, "coulomb": coulomb})
    n = len(tables)
    data = {"name": name or root.get("name") or path.stem,
            "description": f"from the URDF {path.name} (links {', '.join(_link_names(moving))}; "
                           f"O at {', '.join(f'{v:.6g}' for v in flip @ centre)} m in its base "
                           f"link, whose z points {'up' if up == '+z' else 'down'})",
            "stabilize": stabilize or ("attitude" if n == 3 else "direction"),
            "los_axis": los_axis, "gravity": gravity, "joint": tables}
    return gimbal_from_tables(data, source=source)


def _link_names(moving: list[ET.Element]) -> list[str]:
    return [joint.find("child").get("link") for joint in moving]


def _moving_chain(root: ET.Element, links, children, by_child, base: str, chain, source: str):
    """The revolute joints of the chain from the base outward."""
    if chain:
        unknown = [name for name in chain if name not in links]
        if unknown:
            raise UserError(f"{source}: --chain names links it does not have: "
                            f"{', '.join(unknown)} (its links: {', '.join(links)})")
        path = list(chain)
    else:
        path, link = [base], base
        while True:
            moving_below = [j for j in children[link] if _has_revolute_below(j, children)]
            if not moving_below:
                break
            if len(moving_below) > 1:
                raise UserError(f"{source}: the chain branches at link {link!r} (joints "
                                f"{', '.join(j.get('name') for j in moving_below)}): name the "
                                f"gimbal's links with --chain BASE,LINK,...")
            link = moving_below[0].find("child").get("link")
            path.append(link)
    joints = []
    for parent, child in zip(path, path[1:]):
        joint = by_child.get(child)
        if joint is None or joint.find("parent").get("link") != parent:
            raise UserError(f"{source}: --chain: no joint from {parent!r} to {child!r}")
        kind = joint.get("type")
        if kind in REVOLUTE:
            joints.append(joint)
        elif kind != "fixed":
            raise UserError(f"{source}: joint {joint.get('name')!r} is {kind}; a gimbal's joints "
                            f"are revolute (or continuous), and fixed ones are merged")
    if not 2 <= len(joints) <= 3:
        raise UserError(f"{source}: the chain {' -> '.join(path)} has {len(joints)} revolute "
                        f"joints; a gimbal has 2 or 3")
    return joints


def _has_revolute_below(joint: ET.Element, children) -> bool:
    if joint.get("type") not in ("fixed",):
        return True
    return any(_has_revolute_below(j, children) for j in children[joint.find("child").get("link")])


def _merged_body(link: str, links, children, poses, source: str) -> _Body:
    """The link's body with every link fixed to it, in the base's axes (origin: the base)."""
    rotation, position = poses[link]
    body = _inertial(links[link], source).moved(rotation, position)
    for joint in children[link]:
        if joint.get("type") == "fixed":
            body = body.plus(_merged_body(joint.find("child").get("link"), links, children,
                                          poses, source))
    return body


def _meeting_point(axes, points, joints, source: str) -> np.ndarray:
    """The point the axis lines meet at (least squares), or one line saying they do not."""
    a = np.zeros((3, 3))
    b = np.zeros(3)
    for axis, point in zip(axes, points):
        projector = np.eye(3) - np.outer(axis, axis)
        a += projector
        b += projector @ point
    centre = np.linalg.lstsq(a, b, rcond=None)[0]
    for axis, point, joint in zip(axes, points, joints):
        d = (np.eye(3) - np.outer(axis, axis)) @ (centre - point)
        if np.linalg.norm(d) > AXIS_MEET_TOL:
            raise UserError(f"{source}: the joint axes do not meet in one point: joint "
                            f"{joint.get('name')!r}'s passes {np.linalg.norm(d):.3g} m from where "
                            f"the others meet (a gimbal's axes meet at its centre O)")
    return centre


def _axis_name(axis: np.ndarray, joint: ET.Element, source: str) -> str:
    k = int(np.argmax(np.abs(axis)))
    others = np.delete(axis, k)
    if np.max(np.abs(others)) > AXIS_ALIGN_TOL:
        raise UserError(f"{source}: joint {joint.get('name')!r}'s axis is "
                        f"[{', '.join(f'{v:.6g}' for v in axis)}] in the base link's frame at "
                        f"q = 0, not along x, y or z of it (a gimbal file's axes are)")
    return ("-" if axis[k] < 0 else "") + "xyz"[k]


_AXIS_ARRAYS = {name: sign * np.eye(3)[k] for k, letter in enumerate("xyz")
                for name, sign in ((letter, 1.0), (f"-{letter}", -1.0))}


def urdf_from_gimbal(gimbal: GimbalDescription, up: str = "+z") -> str:
    """The gimbal as URDF (see the module docstring): the base link ``base`` (its z up by
    default, ``up="-z"``: B as it is) and one link per body, every joint at O."""
    if up not in UP_CHOICES:
        raise UserError(f"up must be one of {', '.join(UP_CHOICES)}, got {up!r}")
    flip = Z_UP_TO_B if up == "+z" else np.eye(3)   # its own inverse
    way = "up (the gimbal file's B turned half a turn about x)" if up == "+z" else \
        "down, as the gimbal file's B"

    def number(value: float) -> str:
        return repr(float(value)) if value != 0 else "0"

    def comment(text: str) -> str:   # "--" may not appear in an XML comment
        return attribute(text).replace("--", "- -")

    def attribute(text: str) -> str:
        return (text.replace("&", "&amp;").replace('"', "&quot;").replace("<", "&lt;")
                .replace(">", "&gt;"))

    lines = ['<?xml version="1.0"?>',
             f'<!-- The gimbal {comment(gimbal.name)} written by isp gimbal (to URDF). '
             'Frames: every body frame coincides with the base link at q = 0, whose z points '
             f'{way}. -->',
             f'<robot name="{attribute(gimbal.name)}">', '  <link name="base"/>']
    parent = "base"
    for joint in gimbal.joints:
        link = f"{joint.name}_body"
        t = flip @ joint.inertia_tensor() @ flip.T
        xx, yy, zz, xy, xz, yz = t[0, 0], t[1, 1], t[2, 2], t[0, 1], t[0, 2], t[1, 2]
        cx, cy, cz = flip @ np.asarray(joint.com, dtype=float)
        axis = flip @ _AXIS_ARRAYS[joint.axis]
        lines += [f'  <link name="{attribute(link)}">', "    <inertial>",
                  f'      <origin xyz="{number(cx)} {number(cy)} {number(cz)}" rpy="0 0 0"/>',
                  f'      <mass value="{number(joint.mass)}"/>',
                  f'      <inertia ixx="{number(xx)}" ixy="{number(xy)}" ixz="{number(xz)}" '
                  f'iyy="{number(yy)}" iyz="{number(yz)}" izz="{number(zz)}"/>',
                  "    </inertial>", "  </link>",
                  f'  <joint name="{attribute(joint.name)}" type="continuous">',
                  f'    <parent link="{attribute(parent)}"/>', f'    <child link="{attribute(link)}"/>',
                  '    <origin xyz="0 0 0" rpy="0 0 0"/>',
                  f'    <axis xyz="{" ".join(number(v) for v in axis)}"/>',
                  f'    <dynamics damping="{number(joint.viscous)}" '
                  f'friction="{number(joint.coulomb)}"/>', "  </joint>"]
        parent = link
    lines.append("</robot>")
    return "\n".join(lines) + "\n"


def gimbal_file_text(gimbal: GimbalDescription, urdf: Path) -> str:
    """The gimbal file of a gimbal read from ``urdf``, with a header saying whence."""
    header = [f"# Made by `isp gimbal --from-urdf {urdf}`: the URDF's revolute chain in the",
              "# gimbal file's frames (every body frame = the base's at q = 0, the axes meeting",
              "# at O, each body's centre of mass from O and its tensor about that centre in",
              "# the base's axes). Products of inertia are the tensor's own entries, URDF's",
              "# convention (Ixy = -integral of x y dm). URDF's z may point up: the gimbal",
              "# file's B has z down, so check gravity's sign against your base (`isp verify`).",
              ""]
    return "\n".join(header) + gimbal_toml(gimbal)
