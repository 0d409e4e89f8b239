"""A setting's facts beside its field: unit, description and limits, in one place.

Every field of a configuration section (``config``) and of the controllers' and the
paper gimbal's parameters (``params``) is declared with :func:`setting`, which puts
its unit, its one-line description and its :class:`Limit` in the dataclass field's
metadata. From there

- ``config`` checks every value against its limit (one ``isp: error:`` line naming the
  key, as before);
- ``config_toml`` writes each key's note in ``isp config`` and every record;
- ``isp config --reference`` writes the configuration reference
  (docs/configuration.md), so that the reference and the checks cannot disagree.

A leaf: it imports nothing of the package.
"""
from __future__ import annotations

import math
from dataclasses import MISSING, dataclass, field, fields
from typing import Any

import numpy as np

#: The metadata keys :func:`setting` fills.
UNIT, DOC, LIMIT = "unit", "doc", "limit"


@dataclass(frozen=True)
class Limit:
    """The values a setting may take: a range (each end open or closed) or a set of choices.

    ``note`` is said after the rule (``0: off``); a vector or matrix is checked entry
    by entry.
    """

    low: float | None = None
    high: float | None = None
    low_open: bool = False
    high_open: bool = False
    choices: tuple[str, ...] = ()
    note: str = ""

    def holds(self, value: Any) -> bool:
        """Whether every entry of ``value`` lies within the limit."""
        if self.choices:
            return value in self.choices
        entries = np.asarray(value, dtype=float)
        if self.low is not None:
            below = entries <= self.low if self.low_open else entries < self.low
            if np.any(below):
                return False
        if self.high is not None:
            above = entries >= self.high if self.high_open else entries > self.high
            if np.any(above):
                return False
        return True

    def words(self, unit: str = "") -> str:
        """The rule in words: "must be positive", "must be in (0, 40] s", ..."""
        if self.choices:
            rule = f"must be one of {', '.join(self.choices)}"
        elif self.low is not None and self.high is not None:
            ends = ("(" if self.low_open else "[", ")" if self.high_open else "]")
            rule = f"must be in {ends[0]}{_g(self.low)}, {_g(self.high)}{ends[1]}"
            rule += f" {unit}" if unit and unit != "-" else ""
        elif self.low == 0:
            rule = "must be positive" if self.low_open else "must not be negative"
        elif self.low is not None:
            rule = f"must be above {_g(self.low)}" if self.low_open \
                else f"must be at least {_g(self.low)}"
        elif self.high is not None:
            rule = f"must be below {_g(self.high)}" if self.high_open \
                else f"must be at most {_g(self.high)}"
        else:
            rule = "may take any value"
        return rule + (f" ({self.note})" if self.note else "")


    def rule(self, unit: str = "") -> str:
        """The rule as the reference tables print it: "> 0", "in (0, 40] s", "one of ..."."""
        if self.choices:
            text = "one of " + ", ".join(f'"{c}"' for c in self.choices)
        elif self.low is not None and self.high is not None:
            ends = ("(" if self.low_open else "[", ")" if self.high_open else "]")
            text = f"{ends[0]}{_g(self.low)}, {_g(self.high)}{ends[1]}"
        elif self.low is not None:
            text = f"{'>' if self.low_open else '>='} {_g(self.low)}"
        elif self.high is not None:
            text = f"{'<' if self.high_open else '<='} {_g(self.high)}"
        else:
            text = "any"
        return text + (f"; {self.note}" if self.note else "")


def _g(x: float) -> str:
    return "inf" if math.isinf(x) and x > 0 else "-inf" if math.isinf(x) else f"{x:g}"


#: Shorthands for the usual limits.
POSITIVE = Limit(low=0.0, low_open=True)
NON_NEGATIVE = Limit(low=0.0)
SHARE = Limit(low=0.0, high=1.0, low_open=True, high_open=True)


def setting(default: Any = MISSING, *, unit: str = "", doc: str = "",
            limit: Limit | None = None, default_factory: Any = MISSING):
    """A dataclass field with its unit, description and limit in its metadata."""
    metadata = {UNIT: unit, DOC: doc, LIMIT: limit}
    if default_factory is not MISSING:
        return field(default_factory=default_factory, metadata=metadata)
    return field(default=default, metadata=metadata)


def vector(*values: float, unit: str = "", doc: str = "", limit: Limit | None = None):
    """A setting whose default is a fresh float array of ``values``."""
    return setting(default_factory=lambda: np.array(values, dtype=float), unit=unit, doc=doc,
                   limit=limit)


def facts(section: type) -> dict[str, dict[str, Any]]:
    """Each field of a section dataclass: its unit, description and limit (None: none)."""
    return {f.name: {UNIT: f.metadata.get(UNIT, ""), DOC: f.metadata.get(DOC, ""),
                     LIMIT: f.metadata.get(LIMIT)}
            for f in fields(section)}


def note(section: type, name: str) -> str:
    """The note ``isp config`` writes beside a key: "[unit] description"."""
    fact = facts(section).get(name)
    if fact is None:
        return ""
    unit = fact[UNIT]
    return " ".join(part for part in (f"[{unit}]" if unit else "", fact[DOC]) if part)


def limit_problem(section: Any, name: str) -> str | None:
    """"must be ..., got X" when the value of ``name`` in ``section`` breaks its limit."""
    fact = facts(type(section))[name]
    limit = fact[LIMIT]
    value = getattr(section, name)
    if limit is None or limit.holds(value):
        return None
    shown = repr(value) if isinstance(value, str) else (
        _g(float(value)) if np.ndim(value) == 0 else "a value outside it")
    return f"{limit.words(fact[UNIT])}, got {shown}"
