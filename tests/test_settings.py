"""Each setting's facts live beside its field: the checks, `isp config` and the reference
all read them (settings.setting)."""
from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from isp_codegen.config import Config, config_from_dict
from isp_codegen.config_toml import REFERENCE_PATH, _section_classes, reference_markdown
from isp_codegen.errors import UserError
from isp_codegen.settings import Limit, facts

ROOT = Path(__file__).resolve().parents[1]
#: Keys whose limit the paper gimbal's own dataclass checks (its messages name the
#: moment, I_Rx, ...), or that tie several keys together: tested in test_config.
CHECKED_ELSEWHERE = {"gimbal.inertia", "gimbal.viscous", "gimbal.coulomb"}


def _leaves():
    """(section name, key, limit, default) of every key that declares a range."""
    plain = Config().to_dict()
    for name, section in _section_classes().items():
        table = plain["motion"][name.split(".")[1]] if name.startswith("motion.") else plain[name]
        for key, fact in facts(section).items():
            limit = fact["limit"]
            if key in table and limit is not None and f"{name}.{key}" not in CHECKED_ELSEWHERE:
                yield name, key, limit, table[key]


def _outside(limit: Limit, default):
    """A value of the default's shape just outside the limit."""
    if limit.choices:
        return "no-such-choice"
    bad = limit.low - 1.0 if limit.low is not None else limit.high + 1.0
    if limit.low_open and limit.low is not None:
        bad = limit.low
    if isinstance(default, bool) or isinstance(default, int):
        return int(bad)
    if isinstance(default, list):
        return np.full(np.shape(default), bad).tolist()
    return float(bad)


def _nested(name: str, key: str, value) -> dict:
    if name.startswith("motion."):
        return {"motion": {name.split(".")[1]: {key: value}}}
    return {name: {key: value}}


@pytest.mark.parametrize("name, key, limit, default", list(_leaves()),
                         ids=[f"{n}.{k}" for n, k, _, _ in _leaves()])
def test_every_declared_limit_refuses_a_value_outside_it_naming_the_key(name, key, limit,
                                                                         default):
    config_from_dict(_nested(name, key, default))        # the default lies within its limit
    with pytest.raises(UserError) as caught:
        config_from_dict(_nested(name, key, _outside(limit, default)), source="f.toml")
    message = str(caught.value)
    assert message.startswith(f"f.toml: {name}.{key} ") and "\n" not in message


def test_every_key_says_what_it_is():
    plain = Config().to_dict()
    for name, section in _section_classes().items():
        assert section.NOTE, name
        table = plain["motion"][name.split(".")[1]] if name.startswith("motion.") else plain[name]
        for key in table:
            fact = facts(section)[key]
            assert fact["unit"] or fact["doc"], f"{name}.{key} has neither unit nor description"


def test_the_reference_in_docs_is_what_isp_config_reference_writes():
    written = (ROOT / REFERENCE_PATH).read_text()
    assert written == reference_markdown(), \
        f"{REFERENCE_PATH} is stale: run `isp config --reference --out {REFERENCE_PATH}`"


def test_the_rules_in_words_and_in_the_reference():
    assert Limit(low=0.0, low_open=True).words() == "must be positive"
    assert Limit(low=0.0).words() == "must not be negative"
    assert Limit(0.0, 40.0, low_open=True).words("s") == "must be in (0, 40] s"
    assert Limit(low=1.0).rule() == ">= 1"
    assert Limit(choices=("a", "b"), note="x").rule() == 'one of "a", "b"; x'
    assert Limit(0.0, 1.0, low_open=True, high_open=True).holds(np.array([0.5, 0.9]))
    assert not Limit(0.0, 1.0, low_open=True, high_open=True).holds(np.array([0.5, 1.0]))
