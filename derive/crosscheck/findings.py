"""Step 3, the verdict: combine the two answers into a finding, and word it.

A check (one module per group of equations) compares each of its ids symbolically
(``symbolic``) and numerically (``sampling``); ``decide`` turns the two answers into
a ``Finding``, and the check words it as an ``Entry``: the finding, a one-line
summary and the note, whose explanations the check writes only when the computed
facts they rest on hold.

Verdicts: ``match`` when both answers agree that the formula equals the derivation,
``mismatch`` when they agree that it does not, ``garbled`` when the printed text
could not be read as one expression and its best reading (see ``derive.paper``)
matches. Should the two answers disagree, ``decide`` raises: that is a bug of the
cross-check, not a finding.
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
import sympy as sp

from ..frames import GimbalSymbols
from ..functions import Derivation
from .sampling import N_SAMPLES, Samples, Values, rounded
from .symbolic import SymbolicResult

#: Largest relative difference still called equal. Both sides are evaluated in
#: double precision in different orders; Eq. (7) divides by det M, which for the
#: random gimbals can be small against its terms, so round-off reaches ~1e-12.
MATCH_RTOL = 1e-9
#: Differences below this relative size are round-off: reported as 0 so that the
#: report does not change with the order NumPy happens to add terms in.
ROUNDOFF_RTOL = 1e-11


@dataclass(frozen=True)
class Context:
    """What every check reads: the derivation, the samples, and the evidence.

    Attributes
    ----------
    d : Derivation
        ``derive_all()``.
    samples : Samples
        The seeded random inputs.
    gen_values : numpy.ndarray
        The derived generalized torques [MXR, MYP, MZY] at ``samples.general`` [N m],
        shape (n, 3).
    evidence : dict
        ``evidence.gather``: the checks that decide which side is right.
    """

    d: Derivation
    samples: Samples
    gen_values: np.ndarray
    evidence: dict

    @property
    def s(self) -> GimbalSymbols:
        """The derivation's symbols."""
        return self.d.chain.syms

    @property
    def angles(self) -> tuple[sp.Symbol, ...]:
        """[phi, theta, psi] [rad]."""
        return tuple(self.s.q)

    @property
    def values(self) -> Values:
        """The general sample, which every comparison uses."""
        return self.samples.general


@dataclass(frozen=True)
class Finding:
    """One id compared.

    Attributes
    ----------
    id : str
        The contract's id.
    equal : bool
        The printed formula (its best reading) equals the derivation.
    symbolic : SymbolicResult or None
        The symbolic answer of the main comparison, None when there is none.
    max_abs_diff, max_rel_diff : float
        Of the main comparison, three significant digits, 0 below ``ROUNDOFF_RTOL``.
    facts : dict
        What the check computed beside the comparison; its note rests on them.
    reading : str or None
        How text that cannot be read as one expression was read (``derive/paper.py``
        has the details in the comments that start with "Reading:"); None when it
        reads as printed.
    """

    id: str
    equal: bool
    symbolic: SymbolicResult | None
    max_abs_diff: float
    max_rel_diff: float
    facts: dict = field(default_factory=dict)
    reading: str | None = None

    @property
    def verdict(self) -> str:
        if not self.equal:
            return "mismatch"
        return "garbled" if self.reading is not None else "match"


def decide(id_: str, symbolic: SymbolicResult | None, abs_rel: tuple[float, float], *,
           also_required: bool = True, reading: str | None = None, **facts) -> Finding:
    """Combine the symbolic and the numeric answer; they must agree.

    ``also_required`` is a further condition for equality that the id needs (a second
    line of the same equation, a second route to it); the differences reported stay
    those of the main comparison, ``abs_rel`` = (max abs, max rel) of ``differences``.
    """
    max_abs, max_rel = abs_rel
    numeric_equal = max_rel <= MATCH_RTOL
    if symbolic is not None and symbolic.decided and symbolic.zero != numeric_equal:
        raise AssertionError(f"{id_}: symbolic ({symbolic.zero}) and numeric "
                             f"(max rel {max_rel:.3g}) comparisons disagree")
    if max_rel < ROUNDOFF_RTOL:
        max_abs = max_rel = 0.0
    return Finding(id_, numeric_equal and also_required, symbolic, rounded(max_abs),
                   rounded(max_rel), facts, reading)


@dataclass(frozen=True)
class Entry:
    """A finding as the report gives it.

    Attributes
    ----------
    finding : Finding
    summary : str
        One line, no lead-in, no ". " inside: what the verdict rests on; for a
        mismatch, what differs.
    note : str
        The summary as a sentence, then the check's explanations.
    """

    finding: Finding
    summary: str
    note: str


def two_digits(x: float) -> str:
    """Two significant digits; round-off as a bound, so that notes do not flicker with it."""
    return f"<{ROUNDOFF_RTOL:g} (round-off)" if abs(x) < ROUNDOFF_RTOL else f"{x:.2g}"


def how(f: Finding) -> str:
    """How equality was shown: symbolically when decided, else numerically only."""
    if f.symbolic and f.symbolic.decided and f.symbolic.zero:
        return "symbolically (normal form modulo sin^2+cos^2=1 is 0)"
    return "numerically"


def remainder_summary(f: Finding) -> str:
    """What differs, when the normal form of the difference is short enough to read."""
    rem = f.symbolic.remainder if f.symbolic and f.symbolic.decided else None
    if rem is not None and len(str(rem)) <= 120:
        return f"derived - printed = {rem}"
    return "see below"


def default_summary(f: Finding) -> str:
    """The summary a check gives unless it knows better, chosen by the verdict."""
    if f.verdict == "mismatch":
        return remainder_summary(f)
    if f.verdict == "garbled":
        return f"the best reading equals the derivation, {how(f)}, and at {N_SAMPLES} random states"
    return f"equal to the derivation, {how(f)}, and at {N_SAMPLES} random states"


def entry(f: Finding, *explanations: str, summary: str | None = None) -> Entry:
    """Word a finding: its summary as the note's first sentence, then ``explanations``.

    Empty explanations are left out: a check passes "" for one whose facts do not hold.
    """
    summary = summary if summary is not None else default_summary(f)
    if f.verdict == "mismatch":
        head = f"Differs from the derivation: {summary}."
    else:
        head = summary[0].upper() + summary[1:] + "."
        if f.verdict == "garbled":
            head += f" Read as: {f.reading}."
    return Entry(f, summary, " ".join([head, *(e for e in explanations if e)]))
