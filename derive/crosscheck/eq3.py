"""Eq. (3), the yaw gimbal's angular acceleration, against the derived kinematics."""
from __future__ import annotations

from .. import paper
from .findings import Context, Entry, decide, entry
from .sampling import differences, evaluate
from .symbolic import symbolic_difference

#: The ids this check decides.
IDS = ("eq3_yaw_accel",)


def check(ctx: Context) -> list[Entry]:
    """Eq. (3) against ``derive_all().kinematics.dw_yaw``."""
    printed = paper.eq3_yaw_angular_acceleration(ctx.s)
    derived = ctx.d.kinematics.dw_yaw
    sym = symbolic_difference(printed, derived, ctx.angles)
    num = differences(evaluate(printed, ctx.values), evaluate(derived, ctx.values))
    f = decide("eq3_yaw_accel", sym, num)
    return [entry(f, "Derived: derive_all().kinematics.dw_yaw. The left-hand side is printed "
                     "dot(phi)^Y_IY; read as dot(omega)^Y_IY.")]
