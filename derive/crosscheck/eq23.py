"""Eq. (23), det F in two lines, against SymPy's determinant of Eq. (22)'s F.

Line one is compared as printed. Line two, a factorization, is garbled in the scan;
its plausible reading has to equal det F too, and the literal one is reported.
"""
from __future__ import annotations

import numpy as np

from .. import paper
from .findings import Context, Entry, Finding, decide, entry, two_digits
from .sampling import differences, evaluate, rounded
from .symbolic import symbolic_difference

#: The ids this check decides.
IDS = ("eq23_detF",)

#: How the garbled second line was read (derive/paper.py, the comments that start
#: with "Reading:", has the details).
READING = ("the second line ends in x 1/(23), the equation number slid into a "
           "fraction, and reads 1/(I_Rx - sin^2/K): a 1/(kg m^2) subtracted from a "
           "kg m^2")


def check(ctx: Context) -> list[Entry]:
    """Both lines of Eq. (23) against det F; det F's sign over the operating range."""
    s = ctx.s
    det_of_f = paper.eq22_matrix_f(s).det()
    line1 = paper.eq23_det_f(s)
    literal = paper.eq23_det_f_factored_as_printed(s)
    plausible = paper.eq23_det_f_factored_plausible(s)
    det_values = evaluate(det_of_f, ctx.values)
    sym1 = symbolic_difference(line1, det_of_f, ctx.angles)
    num1 = differences(evaluate(line1, ctx.values), det_values)
    sym_plausible = symbolic_difference(plausible, det_of_f, ctx.angles)
    num_plausible = differences(evaluate(plausible, ctx.values), det_values)
    sym_literal = symbolic_difference(literal, det_of_f, ctx.angles)
    literal_rel = differences(evaluate(literal, ctx.values), det_values)[1]
    # The verdict is on the best reading: line one, and line two as the factorization.
    plausible_equal = decide("eq23_detF", sym_plausible, num_plausible).equal
    # Table 2 over the operating range, the samples of Eq. (22)'s approximation figures.
    det_f_min = float(np.min(evaluate(line1, ctx.samples.operating)[:, 0]))
    f = decide("eq23_detF", sym1, num1, also_required=plausible_equal, reading=READING,
               plausible_equal=plausible_equal,
               literal_equal=sym_literal.decided and sym_literal.zero,
               literal_rel=rounded(literal_rel), det_f_min=det_f_min)
    return [entry(f, _explanation(f))]


def _explanation(f: Finding) -> str:
    facts = f.facts
    if facts["literal_equal"]:
        line_two = "Line two as printed equals it too."
    else:
        line_two = ("Line two as printed, 1/((I_Py+I_Ry)K) x 1/(I_Rx - sin^2/K), is not: max "
                    f"relative difference {two_digits(facts['literal_rel'])}; read as "
                    "1/((I_Py+I_Ry)K) x (1/I_Rx - sin^2/K) it "
                    + ("is." if facts["plausible_equal"] else "is not either."))
    if facts["det_f_min"] > 0:
        sign = (f" det F stays positive over the operating range for Table 2 (smallest "
                f"{facts['det_f_min']:.3g} 1/(kg m^2)^3), as the paper says.")
    else:
        sign = (f" det F is not positive over the operating range for Table 2 (smallest "
                f"{facts['det_f_min']:.3g}), against the paper's claim.")
    return "Line one is det F of Eq. (22) (derived by SymPy's det). " + line_two + sign
