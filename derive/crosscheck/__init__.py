"""Cross-check of the paper's printed equations (``derive.paper``) against the derivation.

Each contract id (``isp_codegen.crosscheck_contract.CROSSCHECK_IDS``) is compared
two ways, one module per step:

- ``symbolic``: the difference reduced to its normal form modulo
  sin^2 + cos^2 = 1, zero exactly when the two are identical;
- ``sampling``: the same at seeded random states, base motions, torques and gimbals;
- ``findings``: the two answers combined into a verdict (``match``, ``mismatch``,
  ``garbled``) and worded as a one-line summary and a note;
- ``evidence``: where a printed formula differs, which side is right;
- the checks, one module per group of equations (``CHECKS``): each has ``IDS``, the
  ids it decides, and ``check(ctx)``, which returns an ``Entry`` per id: the
  finding with the summary and the note it writes from the facts it computed;
- ``report``: crosscheck.json (the contract's list of records) and crosscheck.md.

crosscheck.json is the one generated file without a banner: the contract makes it
a list of records, and a banner inside would break that. crosscheck.md, written in
the same run, carries the banner (sources, versions, source stamp) for both.

``write_crosscheck(folder)`` writes the two files; ``derive.export`` calls it.
"""
from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache
from pathlib import Path

from isp_codegen.crosscheck_contract import CROSSCHECK_IDS

from ..functions import derive_all
from . import a_terms, eq3, eq7, eq12, eq22, eq23, evidence, report, torques
from .findings import Context, Entry, Finding
from .sampling import draw_samples, evaluate

#: The checks, each a module with ``IDS`` and ``check(ctx) -> list[Entry]``.
CHECKS = (a_terms, torques, eq3, eq7, eq12, eq22, eq23)


@dataclass(frozen=True)
class CrossCheck:
    """Everything one run computed.

    Attributes
    ----------
    records : list of dict
        The JSON records, in the contract's order.
    entries : dict
        id -> ``Entry`` (the finding, its summary and note).
    evidence : dict
        ``evidence.gather``'s results by name.
    """

    records: list
    entries: dict
    evidence: dict

    @property
    def findings(self) -> dict[str, Finding]:
        """id -> ``Finding``."""
        return {i: e.finding for i, e in self.entries.items()}

    @property
    def approximation(self) -> dict:
        """Eq. (22)'s F against the exact inverse mass matrix (``eq22.approximation_figures``)."""
        return self.entries["eq22_F"].finding.facts["approximation"]


def run_checks(ctx: Context) -> dict[str, Entry]:
    """Run every check of ``CHECKS``; id -> entry. Each id must come from one check."""
    entries: dict[str, Entry] = {}
    for group in CHECKS:
        produced = group.check(ctx)
        ids = tuple(e.finding.id for e in produced)
        if ids != group.IDS:
            raise AssertionError(f"{group.__name__} decided {ids}, declares {group.IDS}")
        repeated = sorted(set(ids) & set(entries))
        if repeated:
            raise AssertionError(f"{group.__name__} decides {repeated} again")
        entries.update((e.finding.id, e) for e in produced)
    if set(entries) != set(CROSSCHECK_IDS):
        raise AssertionError(f"ids without a check or not in the contract: "
                             f"{sorted(set(entries) ^ set(CROSSCHECK_IDS))}")
    return entries


@lru_cache(maxsize=1)
def run_crosscheck() -> CrossCheck:
    """Compare every contract id; deterministic (seeded), cached per process."""
    d = derive_all()
    samples = draw_samples(d)
    gen_values = evaluate(d.dynamics.generalized_torques, samples.general)
    ctx = Context(d, samples, gen_values, evidence.gather(d, samples, gen_values))
    entries = run_checks(ctx)
    return CrossCheck(report.records(entries), entries, ctx.evidence)


def write_crosscheck(folder: Path) -> None:
    """Write crosscheck.json (the contract's list of records) and crosscheck.md into ``folder``."""
    report.write(folder, run_crosscheck())
