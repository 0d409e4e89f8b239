"""How an afsmc run used its nonlinear parts: the fuzzy sets, the linear region, the adaptation.

From a logged run (``simulate.Result``) with its parameters:

- per joint (the run's, by name in state order: ``Result.joints``), the share of
  the logged time that s spent in each fuzzy set (the set of largest membership at
  s, s clamped to [a2, a6] as the law does: NB, NM, ZO, PM, PB), in the linear
  region around s = 0 (``equivalent``) and saturated (beyond a2 or a6), and the
  largest |s|;
- the growth of sigma (start, end) per joint and of f (start, end, the largest
  change of an entry).

A run that stays in the linear region flew, in effect, the PD of
``equivalent.equivalent_gains``; the adaptation's growth says how far sigma and
f moved that PD during the run.
"""
from __future__ import annotations

from typing import Any

import numpy as np

from ..params import AXES
from .equivalent import fuzzy_linear_region

SETS = ("NB", "NM", "ZO", "PM", "PB")


def dominant_set(s: np.ndarray, breakpoints: np.ndarray) -> np.ndarray:
    """Index (0..4, NB..PB) of the set of largest membership at each s [rad/s].

    With set k peaking at a_(k+1) and its neighbours meeting it at their peaks,
    the largest membership changes hands halfway between two peaks.
    """
    peaks = np.asarray(breakpoints, dtype=float)[1:6]
    clamped = np.clip(s, peaks[0], peaks[-1])
    return np.searchsorted(0.5 * (peaks[:-1] + peaks[1:]), clamped, side="right")


def fuzzy_usage(result, params) -> dict[str, Any]:
    """The usage figures of one afsmc run (see the module docstring).

    Parameters
    ----------
    result : simulate.Result of an afsmc run (extras "s"; states "sigma", "f"; ``joints``,
        the gimbal's joint names in state order)
    params : the run's AfsmcParams (breakpoints, outputs), a row per joint

    Returns
    -------
    dict
        ``sets``; ``joints``: per joint, by its name, ``set_share`` {set: share}, ``linear_share``,
        ``saturated_share``, ``max_abs_s`` [rad/s], ``linear_region_s`` [rad/s],
        ``sigma_start``, ``sigma_end``; ``f_start``, ``f_end`` (m x m) and
        ``f_max_change``.
    """
    s = np.asarray(result.extras["s"], dtype=float)
    sigma = np.asarray(result.states["sigma"], dtype=float)
    f = np.asarray(result.states["f"], dtype=float)
    names = tuple(getattr(result, "joints", AXES))   # a bare log: the paper's joints
    if len(names) != s.shape[1]:
        raise ValueError(f"fuzzy usage: {s.shape[1]} sliding variables for the joints "
                         f"{', '.join(names)}")
    joints: dict[str, Any] = {}
    for i, name in enumerate(names):
        breakpoints = np.asarray(params.breakpoints)[i]
        region = fuzzy_linear_region(breakpoints, np.asarray(params.outputs)[i])
        dominant = dominant_set(s[:, i], breakpoints)
        counts = np.bincount(dominant, minlength=len(SETS)) / len(dominant)
        lo, hi = region["region"] if region["region"] is not None else (np.nan, np.nan)
        a2, a6 = region["saturation"]
        joints[name] = {
            "set_share": {k: float(v) for k, v in zip(SETS, counts)},
            "linear_share": float(np.mean((s[:, i] >= lo) & (s[:, i] <= hi))),
            "saturated_share": float(np.mean((s[:, i] < a2) | (s[:, i] > a6))),
            "max_abs_s": float(np.max(np.abs(s[:, i]))),
            "linear_region_s": region["region"],
            "sigma_start": float(sigma[0, i]),
            "sigma_end": float(sigma[-1, i]),
        }
    return {"sets": list(SETS), "joints": joints, "f_start": f[0].tolist(),
            "f_end": f[-1].tolist(), "f_max_change": float(np.max(np.abs(f[-1] - f[0])))}


def format_usage(name: str, usage: dict[str, Any]) -> list[str]:
    """Lines of a table: per joint, the shares of time and sigma's growth."""
    head = f"{name}: time share of s in each fuzzy set [%]"
    lines = [head + "  " + " ".join(f"{k:>5s}" for k in usage["sets"])
             + "  linear  saturated   max|s| [rad/s]  sigma start -> end"]
    for joint, u in usage["joints"].items():
        lines.append(f"  {joint:<{len(head) - 2}s}"
                     + " ".join(f"{100 * u['set_share'][k]:5.1f}" for k in usage["sets"])
                     + f"  {100 * u['linear_share']:6.1f}  {100 * u['saturated_share']:9.1f}"
                     + f"   {u['max_abs_s']:14.3g}  {u['sigma_start']:.3g} -> {u['sigma_end']:.3g}")
    lines.append(f"  f (the adaptive matrix that weights each joint's fuzzy output, "
                 f"[-]): its largest entry moved by {usage['f_max_change']:.3g} over the run "
                 f"(diagonal at the end: "
                 + ", ".join(f"{joint} {usage['f_end'][i][i]:.4g}"
                             for i, joint in enumerate(usage["joints"]))
                 + ")")
    return lines
