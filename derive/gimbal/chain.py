"""The frames of a gimbal description and the symbols its functions take.

A description lists its joints from the base B outward. Joint k turns body k
about a signed unit axis ``a_k`` fixed in its parent (B for the first) by the
angle q_k; at q = 0 every body frame coincides with B. Rotation matrices are
named ``parent_R_body``: ``v_in_parent = parent_R_body @ v_in_body``. The joint's
axis has the same coordinates in the parent and in the body, since the turn
leaves it fixed.

The state vector lists the joints in the reverse order (from the camera inward);
every per-joint input vector (q, dq, tau, body_inertia, mass, com, viscous,
coulomb) follows it.
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import sympy as sp

#: The axis names of a gimbal file and their unit vectors.
AXES = {"x": (1, 0, 0), "y": (0, 1, 0), "z": (0, 0, 1),
        "-x": (-1, 0, 0), "-y": (0, -1, 0), "-z": (0, 0, -1)}


def rotation_about(axis: sp.Matrix, angle: sp.Expr) -> sp.Matrix:
    """Right-handed turn by ``angle`` about the unit vector ``axis`` (Rodrigues).

    For the signed coordinate axes of a gimbal file this gives the textbook
    matrices exactly (e.g. about -y by q equals about y by -q).
    """
    c, s = sp.cos(angle), sp.sin(angle)
    skew = sp.Matrix([[0, -axis[2], axis[1]], [axis[2], 0, -axis[0]], [-axis[1], axis[0], 0]])
    return c * sp.eye(3) + s * skew + (1 - c) * axis * axis.T


@dataclass(frozen=True)
class ChainJoint:
    """One joint, the body it turns, and that body's symbols."""

    name: str
    axis: sp.Matrix            # unit vector, in the parent's frame and in the body's
    parent_R_body: sp.Matrix   # 3x3, in the joint angle q
    q: sp.Symbol               # [rad]
    dq: sp.Symbol              # [rad/s]
    ddq: sp.Symbol             # [rad/s^2]
    tau: sp.Symbol             # motor torque about the signed axis [N m]
    inertia: sp.Matrix         # 6: Ixx, Iyy, Izz, Ixy, Ixz, Iyz about the com [kg m^2]
    mass: sp.Symbol            # [kg]
    com: sp.Matrix             # 3: centre of mass from O, in the body's frame [m]
    viscous: sp.Symbol         # [N m s]
    coulomb: sp.Symbol         # [N m]


@dataclass(frozen=True)
class Chain:
    """The chain B -> body 0 -> ... -> body n-1 (the camera's) and the base inputs."""

    name: str
    stabilize: str             # "attitude" or "direction"
    los_axis: sp.Matrix        # unit vector in the innermost body's frame
    joints: tuple[ChainJoint, ...]   # from the base outward
    w: sp.Matrix               # base body rates [p, q, r] in B [rad/s]
    dw: sp.Matrix              # their time derivatives [rad/s^2]
    specific_force: sp.Matrix  # a_O - g in B [m/s^2]

    @property
    def state(self) -> tuple[ChainJoint, ...]:
        """The joints in state order: from the camera inward."""
        return tuple(reversed(self.joints))

    def vector(self, field: str) -> sp.Matrix:
        """A per-joint input stacked in state order, e.g. ``vector("com")`` (3 n)."""
        parts = [getattr(j, field) for j in self.state]
        return sp.Matrix([v for part in parts for v in (part if isinstance(part, sp.Matrix)
                                                         else [part])])

    def inputs(self) -> dict[str, sp.Matrix]:
        """Every input of the generated functions, by its contract name."""
        return {
            "q": self.vector("q"), "dq": self.vector("dq"), "w": self.w, "dw": self.dw,
            "specific_force": self.specific_force, "tau": self.vector("tau"),
            "body_inertia": self.vector("inertia"), "mass": self.vector("mass"),
            "com": self.vector("com"), "viscous": self.vector("viscous"),
            "coulomb": self.vector("coulomb"),
        }


def make_chain(description: dict[str, Any]) -> Chain:
    """Frames and symbols of a description (``GimbalDescription.to_dict()``).

    Symbols carry the joint's name (``q_roll``, ``I_roll_xy``, ``c_roll_x``, ...);
    the base's are p, q, r (rates), dp, dq, dr and f_x, f_y, f_z.
    """
    joints = []
    for spec in description["joints"]:
        n = spec["name"]
        axis = sp.Matrix(AXES[spec["axis"]])
        q = sp.Symbol(f"q_{n}", real=True)
        joints.append(ChainJoint(
            name=n, axis=axis, parent_R_body=rotation_about(axis, q), q=q,
            dq=sp.Symbol(f"dq_{n}", real=True), ddq=sp.Symbol(f"ddq_{n}", real=True),
            tau=sp.Symbol(f"tau_{n}", real=True),
            inertia=sp.Matrix(sp.symbols(f"I_{n}_xx I_{n}_yy I_{n}_zz I_{n}_xy I_{n}_xz I_{n}_yz",
                                         real=True)),
            mass=sp.Symbol(f"m_{n}", nonnegative=True),
            com=sp.Matrix(sp.symbols(f"c_{n}_x c_{n}_y c_{n}_z", real=True)),
            viscous=sp.Symbol(f"D_{n}", nonnegative=True),
            coulomb=sp.Symbol(f"F_{n}", nonnegative=True),
        ))
    chain = Chain(
        name=description["name"], stabilize=description["stabilize"],
        los_axis=sp.Matrix(AXES[description["los_axis"]]), joints=tuple(joints),
        w=sp.Matrix(sp.symbols("p q r", real=True)),
        dw=sp.Matrix(sp.symbols("dp dq dr", real=True)),
        specific_force=sp.Matrix(sp.symbols("f_x f_y f_z", real=True)),
    )
    names = [s.name for column in chain.inputs().values() for s in column]
    names += [j.ddq.name for j in joints]
    # Joint names are identifiers, so a clash (a joint named so that q_<name> is
    # another symbol's name) would silently merge two inputs: refuse it here.
    if len(set(names)) != len(names):
        raise ValueError(f"symbol names clash in gimbal {chain.name!r}: rename a joint")
    return chain
