"""Line-of-sight rates: the joint motion that holds the camera still in space.

The camera is fixed to the innermost body. Its inertial angular velocity is
affine in the joint rates, w_cam = J(q) dq + b(q, w), and its derivative is
J ddq + c(q, dq, w, dw). What is held picks rows of these (a selection S):

- "attitude": all three components (the camera does not turn at all);
- "direction": the two across the line-of-sight axis (it may turn about its line
  of sight, which does not move it), so a two-joint gimbal solves a 2 x 2 system.

Then dq = -(S J)^-1 S b, and holding it for all time also zeroes the derivative:
ddq = -(S J)^-1 S c at those rates. The solves are left to CasADi (``functions``):
SymPy only provides S J, S b and S c.
"""
from __future__ import annotations

from dataclasses import dataclass

import sympy as sp

from .chain import Chain
from .kinematics import BodyMotion


@dataclass(frozen=True)
class LineOfSight:
    """The held components of the camera's rates, in the chain's symbols."""

    rows: tuple[int, ...]     # components of w_cam (in the camera's frame) that are held
    jacobian: sp.Matrix       # S J: n x n, in q
    rate_offset: sp.Matrix    # S b: in q, w [rad/s]
    accel_offset: sp.Matrix   # S c: in q, dq, w, dw [rad/s^2]


def held_components(chain: Chain) -> tuple[int, ...]:
    """Indices of the camera-frame components of its angular velocity that are held."""
    if chain.stabilize == "attitude":
        return (0, 1, 2)
    along = [k for k in range(3) if chain.los_axis[k] != 0]
    return tuple(k for k in range(3) if k not in along)


def derive_line_of_sight(chain: Chain, bodies: tuple[BodyMotion, ...]) -> LineOfSight:
    camera = bodies[-1]
    rows = held_components(chain)
    no_rates = {d: 0 for d in chain.vector("dq")}
    no_accels = {a: 0 for a in chain.vector("ddq")}
    select = lambda m: m.extract(list(rows), list(range(m.cols)))
    return LineOfSight(
        rows=rows,
        jacobian=select(camera.jacobian),
        rate_offset=select(camera.w.xreplace(no_rates)),
        accel_offset=select(camera.dw.xreplace(no_accels)),
    )
