"""Loop gains per axis, broken at the torque input, and their margins (python-control).

See ``LinearModel.loop_gain`` for the loop break. ``gain_db`` is the gain
margin (how much the loop gain may grow before the loop goes unstable) in dB,
``phase_deg`` the phase margin, ``crossover_hz`` the gain-crossover frequency
where |L| = 1, and ``phase_crossover_hz`` where the phase crosses -180 deg.
A margin that does not exist (the phase never reaches -180 deg: an infinite
gain margin) is ``None`` in the JSON.
"""
from __future__ import annotations

import math
import warnings
from typing import Any

from .linearize import LinearModel


def _finite(value: float, scale: float = 1.0) -> float | None:
    value = float(value)
    return value * scale if math.isfinite(value) else None


def joint_margins(linear: LinearModel, joint: int) -> dict[str, Any]:
    """Margins of the loop broken at ``joint``'s torque input.

    Returns
    -------
    dict
        ``gain_db`` [dB], ``phase_deg`` [deg], ``crossover_hz`` [Hz],
        ``phase_crossover_hz`` [Hz]; ``None`` where a margin does not exist.
        (python-control's stability margin, the least distance to -1, comes
        from a polynomial fit that is ill-conditioned for these loops, whose
        poles span four decades, and is left out.)
    """
    import control

    with warnings.catch_warnings():
        # python-control compares NaNs while it looks for a phase crossover that
        # does not exist; the margins it returns are right, the warning is noise.
        warnings.simplefilter("ignore", RuntimeWarning)
        gm, pm, _, wpc, wgc, _ = control.stability_margins(linear.loop_gain(joint))
    return {
        "gain_db": _finite(20 * math.log10(gm)) if gm > 0 and math.isfinite(gm) else None,
        "phase_deg": _finite(pm),
        "crossover_hz": _finite(wgc, 1 / (2 * math.pi)),
        "phase_crossover_hz": _finite(wpc, 1 / (2 * math.pi)),
    }


def all_margins(linear: LinearModel) -> dict[str, dict[str, Any]]:
    """``joint_margins`` for every joint, keyed by the joint's name."""
    return {name: joint_margins(linear, k) for k, name in enumerate(linear.joints)}
