"""What ``isp verify`` reports: :class:`VerifyReport`, its JSON (``to_dict``) and its Markdown.

The words of each check (summary, notes) are the check's own; this module only
lays them out.
"""
from __future__ import annotations

from dataclasses import asdict, dataclass, field
from typing import Any

from .. import crosscheck_report
from ..files import json_safe
from .assumption_1 import ASSUMPTION_1_TOLERANCE
from .assumption_3 import ASSUMPTION_3_TOLERANCE
from .check import Check
from .envelope import PAPER_PITCH_RANGE_DEG, Envelope
from .gimbal_checks import COUPLING_LIMIT, TORQUE_SHARE
from .sweep import ERROR_LABELS, ErrorStats


@dataclass
class VerifyReport:
    """Everything ``isp verify`` reports; ``to_dict()`` is its ``--json``."""

    inertia: dict[str, float]
    envelope: Envelope
    samples: int
    seed: int
    checks: list[Check]
    #: Relative errors over the envelope sample: keys ``ddq_simplified``,
    #: ``ddq_eq22``, ``inverse_mass_eq22`` (see :func:`.sweep.envelope_errors`).
    envelope_errors: dict[str, ErrorStats]
    motion: dict[str, Any] | None = None
    closed_loop: dict[str, Any] | None = None
    #: The paper cross-check's summary (generated/crosscheck.json), for people.
    crosscheck: list[str] = field(default_factory=list)
    #: The gimbal checked (``GimbalModel.describe`` and the figures of its checks),
    #: and its checks (:mod:`.gimbal_checks`); None and [] without a gimbal.
    gimbal: dict[str, Any] | None = None
    gimbal_checks: list[Check] = field(default_factory=list)

    @property
    def all_hold(self) -> bool:
        """True when no check failed (a check that was not run does not fail)."""
        return not any(check.failed for check in [*self.checks, *self.gimbal_checks])

    @property
    def exit_status(self) -> int:
        """0 when every check holds, 1 when one fails."""
        return 0 if self.all_hold else 1

    def check(self, key: str) -> Check:
        return next(c for c in self.checks if c.key == key)

    def to_dict(self) -> dict[str, Any]:
        """Plain nested dict (str, float, int, bool, list, None): JSON-able."""
        return json_safe({
            "all_hold": self.all_hold,
            "exit_status": self.exit_status,
            "inertia": self.inertia,
            "envelope": asdict(self.envelope),
            "samples": self.samples,
            "seed": self.seed,
            "tolerances": {
                "assumption_1_ddq_rel": ASSUMPTION_1_TOLERANCE,
                "assumption_3_rel": ASSUMPTION_3_TOLERANCE,
                "pitch_range_deg": list(PAPER_PITCH_RANGE_DEG),
            },
            "checks": {c.key: {k: v for k, v in asdict(c).items() if k != "key"}
                       for c in self.checks},
            "envelope_errors": {k: asdict(v) for k, v in self.envelope_errors.items()},
            "motion": self.motion,
            "closed_loop": self.closed_loop,
            "crosscheck": self.crosscheck,
            **({} if self.gimbal is None else {"gimbal": {
                **self.gimbal,
                "tolerances": {"coupling": COUPLING_LIMIT, "torque_share": TORQUE_SHARE},
                "checks": {c.key: {k: v for k, v in asdict(c).items() if k != "key"}
                           for c in self.gimbal_checks}}}),
        })


def crosscheck_summary() -> list[str]:
    """The paper cross-check's summary lines, or one line saying it is not available."""
    try:
        return crosscheck_report.summary_lines()
    except FileNotFoundError as exc:
        return [f"Paper cross-check: not available ({exc})"]


def _error_table(errors: dict[str, dict[str, float] | ErrorStats]) -> list[str]:
    lines = ["| relative error | p50 | p95 | p99 | max |", "|---|---:|---:|---:|---:|"]
    for key, stats in errors.items():
        s = asdict(stats) if isinstance(stats, ErrorStats) else stats
        lines.append(f"| {ERROR_LABELS.get(key, key)} | {s['p50']:.3g} | {s['p95']:.3g} | "
                     f"{s['p99']:.3g} | {s['max']:.3g} |")
    return lines


def _measured(check: Check) -> str:
    if check.value is None:
        return "-"
    if isinstance(check.value, list):
        return " .. ".join(f"{x:.3g}" for x in check.value)
    return f"{check.value:.4g}"


def to_markdown(report: VerifyReport) -> str:
    """The report for people: a verdict table, the figures, the error distributions."""
    env = report.envelope
    verdict = "every check holds" if report.all_hold else "at least one check fails"
    lines = [
        "# isp verify: the simplifying assumptions, checked numerically",
        "",
        f"**Verdict: {verdict}** (exit status {report.exit_status}).",
        "",
    ]
    if not report.checks:  # another chain: the paper's checks do not apply
        return "\n".join([*lines, *_gimbal_section(report),
                          f"The paper's checks: {report.gimbal['paper_checks']}.", ""])
    lines += [
        "Gimbal inertia [kg m^2]: "
        + ", ".join(f"{k} = {v:.4g}" for k, v in report.inertia.items()),
        "",
        f"Envelope: pitch {env.pitch_deg[0]:g}..{env.pitch_deg[1]:g} deg, roll "
        f"{env.roll_deg[0]:g}..{env.roll_deg[1]:g} deg, yaw {env.yaw_deg[0]:g}..{env.yaw_deg[1]:g}"
        f" deg; |dq| <= {env.joint_rate:g} rad/s, |w| <= {env.base_rate:g} rad/s, "
        f"|dw| <= {env.base_accel:g} rad/s^2, |tau| <= {env.torque:g} N m.",
        "",
        "| check | status | measured | needs |",
        "|---|---|---:|---|",
    ]
    lines += [f"| {c.title} | **{c.status}** | {_measured(c)} | {c.limit} |"
              for c in report.checks]
    lines.append("")
    for c in report.checks:
        lines += [f"## {c.title}: {c.status}", "", c.summary + ".", ""]
        lines += [f"- {note}" for note in c.notes]
        lines.append("")
    if report.crosscheck:
        lines += ["## The paper's equations against the derivation", "", "```",
                  *report.crosscheck, "```", ""]
    lines += [f"## Envelope sweep ({report.samples} samples, seed {report.seed})", ""]
    lines += _error_table(report.envelope_errors)
    lines.append("")
    if report.closed_loop is not None:
        lines += _closed_loop_section(report)
    if report.gimbal is not None:
        lines += _gimbal_section(report)
    return "\n".join(lines)


def _gimbal_section(report: VerifyReport) -> list[str]:
    """The checks of any gimbal: which of the paper's simplifications stay safe."""
    g = report.gimbal
    sources = g.get("joint_range_from", {})
    ranges = ", ".join(f"{j} {lo:g}..{hi:g}" + (f" ({sources[j]})" if j in sources else "")
                       for j, (lo, hi) in g["joint_range_deg"].items())
    lines = [f"## Gimbal {g['name']} ({g['chain']}): which of the paper's simplifications "
             f"stay safe", "",
             f"Joint ranges [deg]: {ranges}; {g['samples']} samples (seed {g['seed']}); base "
             f"tilt up to {g['max_tilt_deg']:g} deg, linear acceleration up to "
             f"{g['max_linear_accel']:g} m/s^2.", "",
             "| simplification | status | measured | needs | margin |", "|---|---|---:|---|---:|"]
    lines += [f"| {c.title} | **{c.status}** | {_measured(c)} | {c.limit} | "
              f"{c.margin:.3g} {c.margin_unit}".rstrip() + " |" for c in report.gimbal_checks]
    safe = ", ".join(g["safe_simplifications"]) or "none"
    lines += ["", f"Safe to keep: {safe}.", ""]
    for c in report.gimbal_checks:
        lines += [f"### {c.title}: {c.status}", "", c.summary + ".", ""]
        lines += [f"- {note}" for note in c.notes]
        lines.append("")
    return lines


def _closed_loop_section(report: VerifyReport) -> list[str]:
    cl = report.closed_loop
    name = (report.motion or {}).get("name")
    duration = (report.motion or {}).get("duration_s")
    lines = [f"## Closed loop: {cl.get('controller') or 'controller'} on motion {name}, "
             f"{duration:g} s", "",
             f"Model errors on {cl['states']} states flown on the full plant:", ""]
    lines += _error_table(cl["errors_on_flown_states"])
    lines += ["", "| MAE [rad] | roll | pitch | yaw |", "|---|---:|---:|---:|"]
    for plant in ("full", "simplified"):
        m = cl["mae"][plant]
        lines.append(f"| {plant} plant | {m['roll']:.4g} | {m['pitch']:.4g} | {m['yaw']:.4g} |")
    d = cl["mae_difference"]
    lines.append(f"| simplified - full | {d['roll']:.3g} | {d['pitch']:.3g} | {d['yaw']:.3g} |")
    lines.append("")
    return lines
