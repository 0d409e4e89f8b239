"""Figures of the analysis: isolation against frequency, fuzzy-set usage, tuning history.

Drawn with the project's figure helpers (Agg backend, written to a temporary
file and moved into place).
"""
from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from ..plots import COLORS, _pyplot, _save

#: Ratios below this are drawn at it on the log axis (an exactly isolated axis is 0).
FLOOR = 1e-7


def plot_isolation(payload: dict[str, Any], path: Path) -> Path:
    """One panel per joint, every controller: nonlinear (markers) beside linear (lines).

    Parameters
    ----------
    payload : the JSON of `isp isolation` (``isolation.isolation_payload``)
    path : the PNG to write
    """
    plt = _pyplot()
    f = np.asarray(payload["frequencies_hz"])
    controllers = payload["controllers"]
    joints = list(next(iter(controllers.values())))
    fig, axes = plt.subplots(1, len(joints), figsize=(4.6 * len(joints), 4.4), sharey=True,
                             squeeze=False)
    for ax, joint in zip(axes[0], joints):
        for name, curves in controllers.items():
            color = COLORS.get(name, None)
            c = curves[joint]
            ax.loglog(f, np.maximum(c["linear"], FLOOR), "-", color=color, lw=1.2,
                      label=f"{name} linear")
            ax.loglog(f, np.maximum(c["nonlinear"], FLOOR), "o", color=color, ms=5,
                      label=f"{name} nonlinear")
            if "nonlinear_viscous_only" in c:
                ax.loglog(f, np.maximum(c["nonlinear_viscous_only"], FLOOR), "x", color=color,
                          ms=6, label=f"{name} nonlinear, no Coulomb")
        ax.set_title(f"base turning in {joint}")
        ax.set_xlabel("frequency [Hz]")
        ax.grid(True, which="both", alpha=0.3)
    axes[0][0].set_ylabel("|camera rate| / |base rate| [-]")
    axes[0][-1].legend(fontsize=7, loc="lower right")
    amplitude = payload.get("base_rate_amplitude_rad_s")
    fig.suptitle("Disturbance rejection: camera inertial rate over base rate "
                 f"(base rate amplitude {amplitude:g} rad/s; lines: linear model, "
                 "o: compiled loop with friction, x: without Coulomb friction)", fontsize=9)
    fig.tight_layout()
    return _save(fig, Path(path))
