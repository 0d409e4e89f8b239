"""The paper cross-check, as generated into generated/crosscheck.json: read it at run time.

``make derive`` compares each of the paper's printed equations with the SymPy
derivation (derive/crosscheck/) and writes one record per equation:
``{"id", "paper_eq", "verdict", "max_abs_diff", "max_rel_diff", "note"}`` with
verdict ``match``, ``mismatch`` or ``garbled``, and beside them ``summary``, one
line that says what the verdict rests on (``crosscheck_contract``, which the
writer imports too). This module only reads that file; it never imports SymPy,
so `isp verify` can show the summary anywhere.
"""
from __future__ import annotations

import json

from .crosscheck_contract import CROSSCHECK_IDS, RECORD_KEYS, VERDICTS
from .folders import generated_dir


def load_crosscheck() -> list[dict]:
    """The records of generated/crosscheck.json, in the file's order.

    Raises
    ------
    FileNotFoundError
        When the file is missing (run `make derive`).
    ValueError
        When it is not the contract's list of records (an id missing or repeated,
        an unknown verdict, a key missing).
    """
    path = generated_dir() / "crosscheck.json"
    if not path.exists():
        raise FileNotFoundError(f"{path} is missing: run `make derive` to generate it")
    try:
        records = json.loads(path.read_text())
    except ValueError as exc:
        raise ValueError(f"{path} is not valid JSON ({exc}): run `make derive`") from exc
    if not isinstance(records, list):
        raise ValueError(f"{path}: expected a list of records")
    for record in records:
        missing = [k for k in RECORD_KEYS if not isinstance(record, dict) or k not in record]
        if missing:
            raise ValueError(f"{path}: a record lacks {', '.join(missing)}")
        if record["verdict"] not in VERDICTS:
            raise ValueError(f"{path}: {record['id']} has verdict {record['verdict']!r}")
    ids = [r["id"] for r in records]
    if sorted(ids) != sorted(CROSSCHECK_IDS):
        missing = sorted(set(CROSSCHECK_IDS) - set(ids))
        extra = sorted({i for i in ids if ids.count(i) > 1 or i not in CROSSCHECK_IDS})
        raise ValueError(f"{path}: ids missing {missing or '-'}, repeated or unknown {extra or '-'}")
    return records


def find_entry(entry_id: str) -> dict | None:
    """The record of ``entry_id``, or None when the report has not been generated."""
    try:
        records = load_crosscheck()
    except FileNotFoundError:
        return None
    return next((r for r in records if r["id"] == entry_id), None)


def _first_sentence(text: str, limit: int = 240) -> str:
    sentence = text.split(". ")[0].rstrip(".") + "."
    return sentence if len(sentence) <= limit else sentence[:limit - 3] + "..."


def summary_lines() -> list[str]:
    """A few lines for people: the counts, then one line per id that is not a plain match.

    A mismatch line gives the id, its equation, its largest relative difference and
    its summary (what differs); crosscheck.md beside the JSON has everything.
    """
    records = load_crosscheck()
    counts = {v: sum(r["verdict"] == v for r in records) for v in VERDICTS}
    lines = [f"Paper cross-check ({len(records)} equations vs the derivation): "
             + ", ".join(f"{counts[v]} {v}" for v in VERDICTS)]
    for r in records:
        if r["verdict"] == "mismatch":
            lines.append(f"  mismatch {r['id']} ({r['paper_eq']}), max rel diff "
                         f"{r['max_rel_diff']:.3g}: {_first_sentence(r['summary'])}")
        elif r["verdict"] == "garbled":
            lines.append(f"  garbled  {r['id']} ({r['paper_eq']}): the best reading matches")
    lines.append(f"  details: {generated_dir() / 'crosscheck.md'}")
    return lines
