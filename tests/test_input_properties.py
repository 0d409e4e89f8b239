"""Property-based tests of the readers: any document either loads or gets one clear line.

Random TOML documents and random mutations of valid configuration files and IMU
logs go to the readers; each must return a value or raise ``UserError`` with a
one-line message, never another exception. Through the command line, the same
inputs give exit status 2 and one ``isp: error:`` line. Seeded (``derandomize``),
so a failure reproduces.
"""
from __future__ import annotations

from pathlib import Path

import pytest

hypothesis = pytest.importorskip("hypothesis")
from hypothesis import HealthCheck, given, settings  # noqa: E402
from hypothesis import strategies as st  # noqa: E402

from isp_codegen import cli  # noqa: E402
from isp_codegen.config import load_config  # noqa: E402
from isp_codegen.config_toml import default_toml  # noqa: E402
from isp_codegen.errors import UserError  # noqa: E402
from isp_codegen.motion import CsvMotion  # noqa: E402

#: Examples per property: enough to meet each kind of damage many times, in seconds.
EXAMPLES = 150
PROPERTY_SETTINGS = settings(max_examples=EXAMPLES, derandomize=True, deadline=None,
                             suppress_health_check=[HealthCheck.function_scoped_fixture])

VALID_CONFIG = default_toml()
VALID_LOG = "t,p,q,r\n" + "".join(f"{0.01 * k:.2f},{0.001 * k},{-0.002 * k},0.0\n"
                                  for k in range(12))


def _loads_or_user_error(read, path: Path) -> None:
    try:
        read(path)
    except UserError as exc:
        message = str(exc)
        assert message and "\n" not in message, f"not one line: {message!r}"


def _mutations():
    """Byte-level damage: flip, delete, insert, truncate, duplicate a span."""
    position = st.floats(0, 1)
    flip = st.tuples(st.just("flip"), position, st.integers(0, 255))
    delete = st.tuples(st.just("delete"), position, st.integers(1, 40))
    insert = st.tuples(st.just("insert"), position,
                       st.sampled_from([b"[", b"]", b"=", b'"', b",", b"\n", b"nan", b"inf",
                                        b"-1e999", b"1" + b"0" * 400, b"\xff", b"[[x]]",
                                        b"#", b"0x", b"true", b"-"]))
    truncate = st.tuples(st.just("truncate"), position, st.just(0))
    return st.lists(st.one_of(flip, delete, insert, truncate), min_size=1, max_size=4)


def _apply(data: bytes, edits) -> bytes:
    for kind, where, arg in edits:
        k = int(where * len(data)) if data else 0
        if kind == "flip" and data:
            k = min(k, len(data) - 1)
            data = data[:k] + bytes([arg]) + data[k + 1:]
        elif kind == "delete":
            data = data[:k] + data[k + arg:]
        elif kind == "insert":
            data = data[:k] + arg + data[k:]
        elif kind == "truncate":
            data = data[:k]
    return data


@PROPERTY_SETTINGS
@given(edits=_mutations())
def test_damaged_config_loads_or_is_one_line(edits, tmp_path):
    path = tmp_path / "config.toml"
    path.write_bytes(_apply(VALID_CONFIG.encode(), edits))
    _loads_or_user_error(load_config, path)


_KEYS = st.sampled_from(["gimbal", "simulation", "pid", "afsmc", "smc", "motion", "metrics",
                         "inertia", "step", "duration", "kp", "c", "gamma", "boat", "sine",
                         "hs", "seed", "torque_limit", "unknown"])
_LEAVES = st.one_of(st.integers(-10 ** 30, 10 ** 30), st.floats(allow_nan=True),
                    st.booleans(), st.text(max_size=5), st.just([]),
                    st.lists(st.floats(-1e3, 1e3), max_size=10))
_DOCUMENTS = st.recursive(_LEAVES, lambda inner: st.dictionaries(_KEYS, inner, max_size=4),
                          max_leaves=12)


def _toml(table: dict, prefix: str = "") -> str:
    """A TOML text of nested tables (values that TOML cannot hold are skipped)."""
    scalars, tables = [], []
    for key, value in table.items():
        if isinstance(value, dict):
            tables.append(_toml(value, f"{prefix}{key}."))
            continue
        if isinstance(value, float) and value != value:
            text = "nan"
        elif isinstance(value, float) and value in (float("inf"), float("-inf")):
            text = "inf" if value > 0 else "-inf"
        elif isinstance(value, bool):
            text = "true" if value else "false"
        elif isinstance(value, str):
            text = '"' + value.encode("unicode_escape").decode().replace('"', '\\"') + '"'
        elif isinstance(value, list):
            text = "[" + ", ".join(repr(float(v)) for v in value) + "]"
        else:
            text = repr(value)
        scalars.append(f"{key} = {text}")
    head = f"[{prefix.rstrip('.')}]\n" if prefix and scalars else ""
    return head + "".join(f"{line}\n" for line in scalars) + "".join(tables)


@PROPERTY_SETTINGS
@given(document=st.dictionaries(_KEYS, _DOCUMENTS, max_size=4))
def test_random_config_document_loads_or_is_one_line(document, tmp_path):
    path = tmp_path / "config.toml"
    path.write_text(_toml(document))
    _loads_or_user_error(load_config, path)


@PROPERTY_SETTINGS
@given(edits=_mutations())
def test_damaged_imu_log_loads_or_is_one_line(edits, tmp_path):
    path = tmp_path / "imu.csv"
    path.write_bytes(_apply(VALID_LOG.encode(), edits))

    def read(p):
        motion = CsvMotion(p)
        motion.require(0.05)
    try:
        read(path)
    except UserError as exc:
        assert "\n" not in str(exc) and "imu.csv" in str(exc), str(exc)


@settings(max_examples=25, derandomize=True, deadline=None,
          suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(edits=_mutations())
def test_damaged_config_through_the_command_line(edits, tmp_path, capsys):
    """The command line's promise: exit 0 or 2, and on 2 a single error line."""
    path = tmp_path / "config.toml"
    path.write_bytes(_apply(VALID_CONFIG.encode(), edits))
    status = cli.main(["config", "--config", str(path)])
    out, err = capsys.readouterr()
    assert status in (0, 2)
    if status == 2:
        assert err.startswith("isp: error:") and err.count("\n") == 1 and out == ""
