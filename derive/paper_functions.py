"""The paper's printed formulas that ``isp verify`` judges, as generated functions.

These are not our derivation: they are the paper's formulas as printed, taken
from :mod:`.paper` (the one transcription), and exported beside the derived
functions only so that the run time can evaluate what it judges without a
second, hand-typed copy in NumPy. Nothing is built from them.

- ``paper_eq22_F``: Eq. (22)'s matrix F, so that ddq ~ F [MXR, MYP, MZY] (Eq. 19).
- ``paper_a_ypsi``: App. A1 Eq. (9)'s A_Ypsi, with its sign error on the
  sin^2(theta) (I_Px - I_Rx) term (see ``derive/crosscheck.py``).
"""
from __future__ import annotations

from dataclasses import dataclass

import sympy as sp

from . import paper
from .frames import GimbalSymbols

#: Said in every one of these functions' docs, so that no reader takes them for the model.
NOT_DERIVED = "The paper's printed formula, not our derivation; used only to judge it."


@dataclass(frozen=True)
class PrintedFormula:
    """One printed formula as a function: ordered, named inputs and outputs."""

    name: str
    doc: str
    inputs: tuple[tuple[str, sp.Matrix], ...]
    outputs: tuple[tuple[str, sp.Matrix], ...]


def printed_formulas(s: GimbalSymbols) -> list[PrintedFormula]:
    """The printed formulas run time evaluates, with inputs q [rad] (3) and inertia [kg m^2] (9)."""
    inputs = (("q", s.q), ("inertia", s.inertia))
    return [
        PrintedFormula(
            "paper_eq22_F",
            "Eq. (22): F [1/(kg m^2)], 3x3, rows and columns [phi, theta, psi], with ddq ~ "
            f"F [MXR, MYP, MZY] (Eq. 19). {NOT_DERIVED}",
            inputs,
            (("F", paper.eq22_matrix_f(s)),),
        ),
        PrintedFormula(
            "paper_a_ypsi",
            f"App. A1 Eq. (9): A_Ypsi [kg m^2] as printed. {NOT_DERIVED}",
            inputs,
            (("A_Ypsi", sp.Matrix([paper.a_terms(s)["A_Ypsi"]])),),
        ),
    ]
