"""The paper's reported figures, in one place, for comparison only.

Table 1 of the paper ("Comparison of the stabilization error of the adaptive
fuzzy control algorithm with PID. A MAE criterion was employed.") prints its
columns as Yaw, Pitch, Roll; here every entry is keyed by axis name. The text
around it calls the table "Table 3" and the MAE equation "Eq. (44)"; the table
is Table 1 and the equation is printed as (43).

Section 4 states the reductions of the stabilization error, adaptive fuzzy vs
PID, as 86%, 90%, 94% for roll, pitch, yaw in simulation, and 66%, 85%, 88% in
the experiments. They follow from the table: 1 - 3.1e-3/2.2e-2 = 86%, and the
experimental ones divide the experimental fuzzy-adaptive MAE by the PID MAE of
the simulation row (the table has no experimental PID row).

The paper's simulation is driven by a measured boat motion (its Fig. 4) that is
not published, so our ``boat`` motion is a synthetic stand-in: the figures are
of the same kind, not of the same run.
"""
from __future__ import annotations

#: Table 1, MAE [rad] per axis. Keys: the row, as the paper labels it.
TABLE1_MAE: dict[str, dict[str, float]] = {
    "PID": {"roll": 2.2e-2, "pitch": 1.2e-2, "yaw": 4.8e-2},
    "Fuzzy-adaptive (simulation)": {"roll": 3.1e-3, "pitch": 1.2e-3, "yaw": 2.7e-3},
    "Fuzzy-adaptive (experiments)": {"roll": 7.5e-3, "pitch": 1.8e-3, "yaw": 5.8e-3},
    "Fuzzy-adaptive (simulation), sinusoidal carrier motion":
        {"roll": 2.3e-4, "pitch": 8e-4, "yaw": 5e-4},
}

#: The rows of Table 1 that correspond to our controllers in a boat-motion simulation.
PAPER_ROW_FOR = {"pid": "PID", "afsmc": "Fuzzy-adaptive (simulation)"}
#: The row for a sinusoidal base motion.
PAPER_ROW_FOR_SINE = {"afsmc": "Fuzzy-adaptive (simulation), sinusoidal carrier motion"}

#: Section 4: error reduction of the adaptive fuzzy controller vs PID [%].
REDUCTION_PERCENT_SIMULATION: dict[str, float] = {"roll": 86.0, "pitch": 90.0, "yaw": 94.0}
REDUCTION_PERCENT_EXPERIMENT: dict[str, float] = {"roll": 66.0, "pitch": 85.0, "yaw": 88.0}


def paper_row(controller: str, motion_name: str) -> str | None:
    """The Table 1 row to print beside ``controller`` on ``motion_name``, if any."""
    if motion_name == "sine":
        return PAPER_ROW_FOR_SINE.get(controller)
    return PAPER_ROW_FOR.get(controller)
