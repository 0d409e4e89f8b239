"""Plain-text tables of a run's results: the grid every table is drawn in, the base
motion's statistics and the run health, per controller and joint.

Library code (the commands print what these return; ``comparison`` and
``simulate``'s reports build their tables from them).
"""
from __future__ import annotations

import math
from typing import Any

from ..params import AXES


def base_motion(result, motion, config) -> dict[str, Any]:
    """The base motion's statistics over the run's logged samples (and the sea's steepness)."""
    from ..motion.boat import sea_steepness
    from .metrics import base_motion_statistics

    stats = base_motion_statistics(result.t, result.w, result.dw, motion.attitude(result.t))
    stats["motion"] = motion.name
    if motion.name == "boat":
        stats["sea"] = sea_steepness(config.motion.boat.hs, config.motion.boat.tp)
    return stats


def base_motion_lines(stats: dict[str, Any]) -> list[str]:
    """The base motion's RMS and peak per axis, in degrees, as a small table."""
    head = ["Base motion", "roll/p", "pitch/q", "yaw/r"]
    rows = []
    attitude = stats.get("attitude_rad")
    if attitude is not None:
        for what in ("rms", "peak"):
            rows.append([f"attitude {what} [deg]",
                         *(f"{math.degrees(attitude[what][a]):.3g}" for a in AXES)])
    for what in ("rms", "peak"):
        rows.append([f"rate {what} [deg/s]",
                     *(f"{math.degrees(stats['rate_rad_s'][what][c]):.3g}" for c in "pqr")])
    for what in ("rms", "peak"):
        rows.append([f"acceleration {what} [deg/s^2]",
                     *(f"{math.degrees(stats['accel_rad_s2'][what][c]):.3g}" for c in "pqr")])
    lines = grid(head, rows)
    sea = stats.get("sea")
    note = f"{stats['motion']}, over {stats['samples']} logged samples ({stats['span_s']:g} s)"
    if sea is not None:
        note += (f"; sea Hs {sea['hs_m']:g} m, Tp {sea['tp_s']:g} s: steepness Hs/L_p = "
                 f"1/{1 / sea['steepness']:.3g} (L_p = g Tp^2/(2 pi) = "
                 f"{sea['peak_wavelength_m']:.3g} m); the hull follows the wave slope, so "
                 f"equally steep seas move it alike") if sea["steepness"] > 0 else "; a calm sea"
    if attitude is None:
        note += "; a log of rates has no attitude"
    return [*lines, note]


def health_lines(health_by_controller: dict[str, dict | None]) -> list[str]:
    """Per controller and joint: time at the limit, HF share, swings, angles against range."""
    head = ["Run health", "at limit [%]", "power > cutoff [%]", "swings [1/s]",
            "oscillation", "q_ref span [deg]", "range [deg]"]
    rows = []
    for name, health in health_by_controller.items():
        if health is None:
            continue
        for axis, j in health["joints"].items():
            share = "-" if j["at_limit_share"] is None else f"{100 * j['at_limit_share']:.3g}"
            hf = "-" if j["torque_hf_share"] is None else f"{100 * j['torque_hf_share']:.3g}"
            span = f"{math.degrees(j['q_ref_min_rad']):.3g}..{math.degrees(j['q_ref_max_rad']):.3g}"
            lo, hi = j["range_rad"]
            rows.append([f"{name} {axis}", share, hf, f"{j['switching_rate_hz']:.3g}",
                         j["oscillation"] or "-", span,
                         f"{math.degrees(lo):.3g}..{math.degrees(hi):.3g}"])
    lines = grid(head, rows) if rows else []
    for name, health in health_by_controller.items():
        if health is None:
            continue
        gains = health["gains"]
        growing = [f"{g} {v['start']:.3g} -> {v['end']:.3g} (+{100 * v['growth_share']:.2g}% "
                   f"over the last {v['window_s']:.3g} s)" for g, v in gains.items() if v["growing"]]
        if growing:
            lines.append(f"{name}: adaptive gains still growing: " + "; ".join(growing))
        elif gains:
            joints = tuple(health["joints"])
            sigma = "/".join(f"{gains[f'sigma[{a}]']['end']:.3g}" for a in joints)
            initials = "/".join(a[0] for a in joints) \
                if len({a[0] for a in joints}) == len(joints) else "/".join(joints)
            window = next(iter(gains.values()))["window_s"]
            share = health["thresholds"]["growth_share"]
            lines.append(f"{name}: no adaptive gain grows by more than {100 * share:.3g}% of "
                         f"itself over the last {window:.3g} s (sigma {initials} ends at {sigma})")
        lines.append(f"{name}: " + ("healthy" if health["healthy"] else
                                    f"{len(health['problems'])} problem(s), listed as warnings"))
        lines += [n["message"] for n in health.get("notes", [])]   # by design, said once
    return lines


def grid(head: list[str], rows: list[list[str]]) -> list[str]:
    """A plain-text table: the first column left-aligned, the others right-aligned."""
    widths = [max(len(r[i]) for r in [head, *rows]) for i in range(len(head))]

    def fmt(cells):
        return "  ".join(c.ljust(w) if i == 0 else c.rjust(w)
                         for i, (c, w) in enumerate(zip(cells, widths))).rstrip()

    return [fmt(head), "  ".join("-" * w for w in widths), *(fmt(r) for r in rows)]
