"""Step 5, the report: generated/crosscheck.json for programs, crosscheck.md for people.

crosscheck.json is the contract's list of records, one per id in the contract's
order, with this project's ``summary`` beside the contract's six keys
(``isp_codegen.crosscheck_contract``). It is the one generated file without a
banner: a banner inside it would make it something other than a list. Its banner
is crosscheck.md's, written from the same run, and crosscheck.md says so.
"""
from __future__ import annotations

import json
from collections.abc import Mapping
from pathlib import Path
from typing import TYPE_CHECKING

from isp_codegen.crosscheck_contract import CROSSCHECK_IDS, PAPER_EQ

from ..stamp import banner_lines
from .findings import ROUNDOFF_RTOL, Entry
from .sampling import N_SAMPLES, SEED, WIDE_PITCH_DEG

if TYPE_CHECKING:
    from . import CrossCheck


def records(entries: Mapping[str, Entry]) -> list[dict]:
    """The JSON records, in the contract's order; ``entries`` by id."""
    out = []
    for i in CROSSCHECK_IDS:
        e = entries[i]
        out.append({"id": i, "paper_eq": PAPER_EQ[i], "verdict": e.finding.verdict,
                    "max_abs_diff": e.finding.max_abs_diff,
                    "max_rel_diff": e.finding.max_rel_diff,
                    "note": e.note, "summary": e.summary})
    return out


def _number(x: float) -> str:
    return f"<{ROUNDOFF_RTOL:g}" if abs(x) < ROUNDOFF_RTOL else f"{x:.3g}"


def _row(label: str, st: dict) -> str:
    return "| " + " | ".join([label] + [_number(st[k]) for k in ("max", "p50", "p95", "p99")]) + " |"


def markdown(check: CrossCheck) -> str:
    """crosscheck.md: the banner, the table of verdicts, the notes, Eq. (22)'s figures."""
    out = ["<!-- " + " | ".join(banner_lines()) + " -->", "",
           "# The paper's equations, cross-checked against the derivation", "",
           "Each printed formula (transcribed in `derive/paper.py`) is compared with the "
           "SymPy derivation: symbolically, by reducing the difference to its normal form "
           "modulo sin^2 + cos^2 = 1 (zero exactly when the two are identical), and "
           f"numerically at {N_SAMPLES} seeded random states, base motions, torques and "
           f"gimbals (seed {SEED}). Verdicts: **match**, **mismatch**, or **garbled** (the "
           "scanned text cannot be read as one expression; its best reading is compared). "
           "max rel = max |paper - derived| / max(|paper|, |derived|, 1e-3 RMS(derived)); "
           f"differences below {ROUNDOFF_RTOL:g} relative are round-off and shown as 0. "
           "The same records are in `crosscheck.json`, the one generated file without a "
           "banner (the contract makes it a list of records): the banner above, written in "
           "the same run, is its banner too.", "",
           "| id | paper | verdict | max abs diff | max rel diff |", "|---|---|---|---|---|"]
    for r in check.records:
        out.append(f"| {r['id']} | {r['paper_eq']} | {r['verdict']} | "
                   f"{r['max_abs_diff']:.3g} | {r['max_rel_diff']:.3g} |")
    out += ["", "## Notes", ""]
    for r in check.records:
        out += [f"### {r['id']} ({r['paper_eq']}): {r['verdict']}", "", r["note"], ""]
    a = check.approximation
    out += ["## Approximations: Eq. (22)'s F over the operating range", "",
            f"Table 2 gimbal, pitch uniform in [{a['pitch_deg'][0]:g}, {a['pitch_deg'][1]:g}] deg, "
            f"roll and yaw over the whole circle, {a['samples']} samples. Relative errors: "
            "||F - M^-1|| / ||M^-1|| in the spectral norm (which the large 1/I_Rx entry "
            "dominates), and |F_ij / (M^-1)_ij - 1| entry by entry.", "",
            "| quantity | max | median | 95 % | 99 % |", "|---|---|---|---|---|"]
    out.append(_row("F vs exact M^-1 (spectral norm)", a["F_vs_exact_inverse"]))
    out.append(_row("F vs simplified M_s^-1 (spectral norm)", a["F_vs_simplified_inverse"]))
    for name, st in a["entries_vs_exact"].items():
        out.append(_row(f"{name} vs exact", st))
    out.append(_row("Assumption 3: I_Rx sin^2(theta) / A_Ypsi", a["assumption3"]))
    out.append(_row("Eq. (14): (I_Yz+I_Pz+I_Rz) / (A_Ypsi - I_Rx sin^2) - 1", a["eq14"]))
    out.append(_row("Eq. (14) with the printed A_Ypsi", a["eq14_with_printed_a_ypsi"]))
    out.append(_row("F, worst of its entries vs exact", a["F_worst_entry"]))
    wide = f"pitch {WIDE_PITCH_DEG[0]:g}..{WIDE_PITCH_DEG[1]:g} deg"
    out.append(_row(f"for scale, {wide}: F vs exact M^-1 (spectral norm)",
                    a["F_vs_exact_inverse_wide"]))
    out.append(_row(f"for scale, {wide}: F, worst of its entries", a["F_worst_entry_wide"]))
    det_f_min = check.findings["eq23_detF"].facts["det_f_min"]
    out += ["", f"Exact and simplified inverses differ by at most "
            f"{_number(a['full_vs_simplified_inverse'])} here (Table 2 has I_Ry = I_Rz). "
            f"det F (Eq. 23) is at least {det_f_min:.4g} over the range.", ""]
    return "\n".join(out)


def write(folder: Path, check: CrossCheck) -> None:
    """Write crosscheck.json and crosscheck.md into ``folder``."""
    (folder / "crosscheck.json").write_text(json.dumps(check.records, indent=1) + "\n")
    (folder / "crosscheck.md").write_text(markdown(check))
