"""One check's result: its verdict, headline margin, figures and notes.

Every check module builds a :class:`Check` with the text that explains its figures
written beside the computation. What no check may decide for itself is that a
figure it could not compute holds: :class:`Check` turns the verdict of any check
whose measured value or margin is not finite into "fails" and says so.
"""
from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np

HOLDS, FAILS, NOT_CHECKED = "holds", "fails", "not checked"
STATUSES = (HOLDS, FAILS, NOT_CHECKED)

#: Model error a simplification may cause and still "hold": 1 % of the exact joint
#: acceleration (or of the exact control coefficient). The controller is designed to
#: absorb model uncertainty (its adaptive and fuzzy terms exist for that), and the
#: inertias it is given are rarely known to better than a few percent (CAD or
#: identification), so an error ten times smaller than that changes nothing in the
#: design; a larger one is worth a designer's attention.
MODEL_ERROR_TOLERANCE = 0.01


def verdict(holds: bool | np.bool_) -> str:
    """HOLDS when ``holds`` else FAILS (a non-finite figure is caught by :class:`Check`)."""
    return HOLDS if bool(holds) else FAILS


def _all_finite(value: Any) -> bool:
    if value is None:
        return False
    values = np.asarray(value, dtype=float).ravel()
    return values.size > 0 and bool(np.all(np.isfinite(values)))


@dataclass
class Check:
    """One check's verdict, its headline margin and the figures behind it.

    ``margin`` is signed so that a positive value means "holds with this much to
    spare" and a negative one "fails by this much"; its unit is ``margin_unit``.
    A check that was run (status other than NOT_CHECKED) whose ``value`` or
    ``margin`` is missing or not finite fails, with a first note that says it
    could not be computed.
    """

    key: str
    title: str
    status: str
    margin: float | None
    margin_unit: str
    summary: str
    #: The measured quantity the verdict is about, and the condition it must meet.
    value: float | list[float] | None = None
    limit: str = ""
    figures: dict[str, Any] = field(default_factory=dict)
    notes: list[str] = field(default_factory=list)

    def __post_init__(self):
        if self.status not in STATUSES:
            raise ValueError(f"check {self.key}: status {self.status!r} is not one of {STATUSES}")
        if self.status == NOT_CHECKED:
            return
        if not (_all_finite(self.value) and _all_finite(self.margin)):
            self.status = FAILS
            self.notes = [f"could not be computed: the measured value came out {self.value!r} "
                          f"and the margin {self.margin!r} (needs {self.limit or 'a number'}); "
                          "a check that cannot be computed fails", *self.notes]

    @property
    def failed(self) -> bool:
        return self.status == FAILS

