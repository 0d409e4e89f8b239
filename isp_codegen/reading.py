"""Reading input files: bounded in size and depth, every failure one line naming the file.

Every TOML and JSON document the tool reads (a gimbal file, a config, a sweep file, a
record in a ``.json``, ``.csv.json``, ``.npz`` or ``.html``) goes through
:func:`read_bytes` and :func:`parse_toml` / :func:`parse_json`:

- a file is read once, at most ``limit`` bytes (a larger one is refused before it
  fills memory): a character device such as ``/dev/zero`` or a folder is refused, a
  pipe is read once;
- a document nested deeper than :data:`MAX_DEPTH` tables or lists is refused (no
  real input nests more than a few levels; the parsers would otherwise recurse until
  Python's ``RecursionError``);
- a UTF-8 byte-order mark is skipped (some editors write one), other non-UTF-8 text
  is refused with the byte's position.

The callers then check the keys and types against what they expect (a schema) and
name the key at fault.
"""
from __future__ import annotations

import json
import os
import stat
import sys
from pathlib import Path
from typing import Any

from .errors import UserError

if sys.version_info >= (3, 11):
    import tomllib
else:  # pragma: no cover - exercised on Python 3.10 only
    import tomli as tomllib

#: Deepest nesting of tables and lists a document may have. Records nest 6 deep, gimbal
#: files and configs 3; 64 leaves room for any hand-written document.
MAX_DEPTH = 64
#: Largest TOML file read [bytes]: a config or gimbal file is a few kB, a sweep with
#: long value lists some 100 kB.
MAX_TOML_BYTES = 8 * 2**20
#: Largest document a record is read from [bytes]: a report's HTML holds its figures.
MAX_RECORD_BYTES = 256 * 2**20
_BOM = b"\xef\xbb\xbf"


def read_bytes(path: Path, what: str, limit: int) -> bytes:
    """The bytes of ``path`` (a regular file or a pipe), at most ``limit`` of them.

    ``what`` names the kind of file in the messages ("gimbal file", "configuration").
    """
    path = Path(path)
    try:
        with open(path, "rb") as handle:
            mode = os.fstat(handle.fileno()).st_mode
            if stat.S_ISDIR(mode):
                raise UserError(f"{path}: is a folder, not a {what}")
            if not (stat.S_ISREG(mode) or stat.S_ISFIFO(mode)):
                raise UserError(f"{path}: not a regular file (a device or socket), not a {what}")
            raw = handle.read(limit + 1)
    except FileNotFoundError:
        raise UserError(f"{path}: no such {what}") from None
    except IsADirectoryError:
        raise UserError(f"{path}: is a folder, not a {what}") from None
    except OSError as exc:
        raise UserError(f"{path}: cannot read: {exc.strerror or exc}") from None
    if len(raw) > limit:
        raise UserError(f"{path}: larger than {limit / 2**20:g} MiB, too large for a {what}")
    return raw


def require_regular_file(path: Path, what: str) -> Path:
    """``path`` itself when it is a regular file; UserError naming it otherwise (a folder,
    a missing file, a device, a pipe: what a reader that seeks cannot read)."""
    path = Path(path)
    try:
        mode = os.stat(path).st_mode
    except FileNotFoundError:
        raise UserError(f"{path}: no such {what}") from None
    except OSError as exc:
        raise UserError(f"{path}: cannot read: {exc.strerror or exc}") from None
    if stat.S_ISDIR(mode):
        raise UserError(f"{path}: is a folder, not a {what}")
    if not stat.S_ISREG(mode):
        raise UserError(f"{path}: not a regular file (a device, pipe or socket), not a {what}")
    return path


def decode_utf8(raw: bytes, source: str) -> str:
    """``raw`` as UTF-8 text, a leading byte-order mark skipped."""
    if raw.startswith(_BOM):
        raw = raw[len(_BOM):]
    try:
        return raw.decode("utf-8")
    except UnicodeDecodeError as exc:
        raise UserError(f"{source}: not UTF-8 text (byte {exc.start}): save it as UTF-8") from None


def check_depth(value: Any, source: str, limit: int = MAX_DEPTH) -> Any:
    """``value`` itself; UserError when its tables and lists nest deeper than ``limit``.

    Iterative, so a document of any depth is measured without recursing.
    """
    stack = [(value, 1)]
    while stack:
        item, depth = stack.pop()
        if isinstance(item, dict):
            children = item.values()
        elif isinstance(item, (list, tuple)):
            children = item
        else:
            continue
        if depth > limit:
            raise UserError(f"{source}: nested deeper than {limit} tables or lists")
        stack.extend((child, depth + 1) for child in children)
    return value


def parse_toml(text: str, source: str) -> dict[str, Any]:
    """A TOML document, depth-checked; UserError naming ``source`` otherwise."""
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise UserError(f"{source}: not valid TOML: {exc}") from None
    except RecursionError:
        raise UserError(f"{source}: nested deeper than {MAX_DEPTH} tables or lists") from None
    return check_depth(data, source)


def parse_json(text: str | bytes, source: str) -> Any:
    """A JSON document, depth-checked; UserError naming ``source`` otherwise."""
    if isinstance(text, bytes):
        text = decode_utf8(text, source)
    try:
        data = json.loads(text)
    except RecursionError:
        raise UserError(f"{source}: nested deeper than {MAX_DEPTH} tables or lists") from None
    except ValueError as exc:  # JSONDecodeError, and an integer of more than 4300 digits
        raise UserError(f"{source}: not valid JSON: {exc}") from None
    return check_depth(data, source)


def read_toml(path: Path, what: str, limit: int = MAX_TOML_BYTES) -> tuple[dict[str, Any], bytes]:
    """The parsed TOML file ``path`` and its bytes (for a hash of what was read)."""
    raw = read_bytes(path, what, limit)
    return parse_toml(decode_utf8(raw, str(path)), str(path)), raw


def read_json(path: Path, what: str, limit: int = MAX_RECORD_BYTES) -> Any:
    """The parsed JSON file ``path``."""
    return parse_json(read_bytes(path, what, limit), str(path))
