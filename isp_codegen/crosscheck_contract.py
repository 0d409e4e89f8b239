"""What generated/crosscheck.json holds, defined once for its writer and its reader.

The writer is the paper cross-check (``isp_codegen.derive.crosscheck``, build time,
SymPy); the reader is ``isp_codegen.crosscheck_report`` (run time, no SymPy). Both
import the names below, so this module imports nothing.
"""
from __future__ import annotations

#: The contract's ids, in the contract's order (the order of the records in the file).
CROSSCHECK_IDS = ("A_Rphi", "A_Rpsi", "A_Ptheta", "A_Ppsi", "A_Yphi", "A_Ypsi", "A_Ytheta",
                  "MXR", "MYP", "MZY", "eq3_yaw_accel", "eq7_phi", "eq7_theta", "eq7_psi",
                  "eq12a", "eq12b", "eq12c", "eq22_F", "eq23_detF")

#: Where each id is printed in the paper (the record's ``paper_eq``).
PAPER_EQ = {
    "A_Rphi": "App. A1 Eq. (4)", "A_Rpsi": "App. A1 Eq. (5) (printed as A_Rth)",
    "A_Ptheta": "App. A1 Eq. (6)", "A_Ppsi": "App. A1 Eq. (7)", "A_Yphi": "App. A1 Eq. (8)",
    "A_Ypsi": "App. A1 Eq. (9)", "A_Ytheta": "App. A1 Eq. (10)",
    "MXR": "App. A1 Eq. (11), (14)", "MYP": "App. A1 Eq. (12), (15)",
    "MZY": "App. A1 Eq. (13) (printed as ZY), (16)", "eq3_yaw_accel": "Eq. (3)",
    "eq7_phi": "Eq. (7c)", "eq7_theta": "Eq. (7b)", "eq7_psi": "Eq. (7a)",
    "eq12a": "Eq. (12a)", "eq12b": "Eq. (12b)", "eq12c": "Eq. (12c)",
    "eq22_F": "Eq. (22)", "eq23_detF": "Eq. (23)",
}

VERDICTS = ("match", "mismatch", "garbled")

#: The keys of a record, the contract's six first. ``summary`` is this project's
#: own: one line without a lead-in that says what the verdict rests on (for a
#: mismatch, what differs); the note opens with it.
RECORD_KEYS = ("id", "paper_eq", "verdict", "max_abs_diff", "max_rel_diff", "note", "summary")
