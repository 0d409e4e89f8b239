"""Figures of the analysis: isolation against frequency, fuzzy-set usage, tuning history.

Drawn with the project's figure helpers (Agg backend, written to a temporary
file and moved into place).
"""
from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from ..results.plots import COLORS, _pyplot, _save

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


def plot_tune_history(payload: dict[str, Any], path: Path) -> Path:
    """J of every run of a tuning (dots) and the best so far (line), log scale.

    Parameters
    ----------
    payload : ``tune.tune_payload``'s dict
    path : the PNG to write
    """
    plt = _pyplot()
    history = np.asarray(payload["history"], dtype=float)
    runs = np.arange(1, history.size + 1)
    fig, ax = plt.subplots(figsize=(7.0, 4.0))
    ax.semilogy(runs, history, ".", color="0.6", label="each run")
    ax.semilogy(runs, np.minimum.accumulate(history), "-", color=COLORS.get(
        payload["controller"], "tab:blue"), label="best so far")
    ax.axhline(payload["start"]["score"], color="k", lw=0.8, ls="--", label="starting gains")
    ax.set_xlabel("closed-loop run")
    ax.set_ylabel("objective J [-]")
    ax.set_title(f"isp tune {payload['controller']}: {payload['motion']}, "
                 f"{payload['duration_s']:g} s, {payload['method']}", fontsize=10)
    ax.grid(True, which="both", alpha=0.3)
    ax.legend(fontsize=8)
    fig.tight_layout()
    return _save(fig, Path(path))


def plot_fuzzy_usage(results: dict, usages: dict[str, dict[str, Any]], path: Path) -> Path:
    """Per afsmc run: time share in each fuzzy set per joint (bars) and sigma(t) (lines).

    Parameters
    ----------
    results : controller name -> simulate.Result (those with a usage are drawn)
    usages : controller name -> ``fuzzy_usage.fuzzy_usage``'s dict
    path : the PNG to write
    """
    plt = _pyplot()
    names = list(usages)
    fig, axes = plt.subplots(len(names), 2, figsize=(11.0, 3.6 * len(names)), squeeze=False)
    for row, name in enumerate(names):
        usage, result = usages[name], results[name]
        joints = list(usage["joints"])
        sets = usage["sets"]
        width = 0.8 / len(joints)
        x = np.arange(len(sets) + 1)
        ax = axes[row][0]
        for k, joint in enumerate(joints):
            u = usage["joints"][joint]
            shares = [u["set_share"][s] for s in sets] + [u["linear_share"]]
            ax.bar(x + (k - (len(joints) - 1) / 2) * width, 100 * np.asarray(shares), width,
                   label=joint)
        ax.set_xticks(x, [*sets, "linear\nregion"])
        ax.set_ylabel("time share [%]")
        ax.set_title(f"{name}: where s spent the run", fontsize=10)
        ax.legend(fontsize=8)
        ax = axes[row][1]
        sigma = np.asarray(result.states["sigma"])
        for k, joint in enumerate(joints):
            ax.plot(result.t, sigma[:, k], label=joint, lw=1)
        ax.set_xlabel("t [s]")
        ax.set_ylabel("sigma [N m s/rad]")
        ax.set_title(f"{name}: adaptive gain sigma (f: largest change "
                     f"{usage['f_max_change']:.2g})", fontsize=10)
        ax.grid(True, alpha=0.3)
        ax.legend(fontsize=8)
    fig.tight_layout()
    return _save(fig, Path(path))
