"""What produced a result, and the one command that reproduces it: the record.

Every JSON, CSV sidecar, .npz, figure and HTML report that ``isp simulate`` and
``isp compare`` write carries the same record (a JSON object):

- ``command`` (``"compare"`` or ``"simulate"``) and ``arguments``: every setting of
  the command line, resolved (the motion, the duration, the step, the skip, the
  controllers, the requirements, ...), and ``command_line``, the same as text;
- ``config``: the whole resolved configuration (``Config.to_dict()``: gimbal,
  friction, torque limits, controller rate and gains, motions with their seeds,
  metrics and health thresholds), and ``config_toml``, the same as a TOML file
  that ``isp ... --config`` reads back to the same numbers;
- ``motion``: the motion's own description (a log's path and SHA-256);
- ``tool`` (``isp_codegen`` and its version), ``generated`` (the stamp and banner
  of the generated code, :func:`isp_codegen.model.banner`) and ``versions``.

``isp compare --from-record FILE`` (and ``isp simulate --from-record FILE``)
reruns what FILE's record describes: FILE is a compare.json, a run's .csv.json
sidecar or .npz, a figure (.png, whose text chunk ``isp-record`` holds it) or a
report (.html). Only output flags (``--out``, ``--json``, ``--plots``,
``--report``) may be given beside it. A log whose bytes changed since is refused.
"""
from __future__ import annotations

import argparse
import hashlib
import platform
import re
import shlex
import zipfile
from pathlib import Path
from typing import Any

import numpy as np

from .. import __version__
from ..errors import UserError
from ..files import json_safe
from ..reading import MAX_RECORD_BYTES, parse_json, read_bytes, require_regular_file

#: The layout of the record; a reader refuses records of a later version.
RECORD_VERSION = 1
#: The PNG text chunk that holds a figure's record.
PNG_KEY = "isp-record"
#: The HTML element that holds a report's record.
HTML_ID = "isp-record"


def generated_stamp() -> str | None:
    """The source stamp of the generated code (its banner's ``source stamp ...``)."""
    from .. import model

    for line in model.banner():
        match = re.search(r"source stamp ([0-9a-f]+)", line)
        if match:
            return match.group(1)
    return None


def command_line(command: str, arguments: dict[str, Any]) -> str:
    """The arguments as an ``isp`` command line (the config is the record's, not a file)."""
    words = ["isp", command]
    for key, value in arguments.items():
        flag = "--" + key.replace("_", "-")
        if value is None or value is False:
            continue
        if value is True:
            words.append(flag)
        elif isinstance(value, (list, tuple)):
            if key == "require":
                for item in value:
                    words += [flag, str(item)]
            else:
                words += [flag, *(_word(v) for v in value)]
        else:
            words += [flag, _word(value)]
    return shlex.join(words)


def _word(value: Any) -> str:
    return repr(value) if isinstance(value, float) else str(value)


def build(command: str, arguments: dict[str, Any], config, motion,
          config_file: Path | None = None, reproduced_from: str | None = None,
          gimbal=None) -> dict[str, Any]:
    """The record of one command (see the module docstring); ``reproduced_from`` names the
    file whose record it reran, if any; ``gimbal`` (a ``GimbalModel``) the gimbal flown,
    whose joints the config is made for (None or the paper's: the paper's)."""
    import casadi as ca

    from .. import model
    from ..config_toml import default_toml

    describe = getattr(motion, "describe", None)
    laws = law_files(arguments)
    return {
        "record_version": RECORD_VERSION,
        "tool": {"name": "isp_codegen", "version": __version__},
        "generated": {"stamp": generated_stamp(), "banner": model.banner()},
        "command": command,
        "arguments": json_safe(arguments),
        "command_line": command_line(command, _with_law_files(arguments, laws)),
        "reproduce": f"isp {command} --from-record FILE (FILE: this JSON, a figure or the report)",
        "config_file": None if config_file is None else str(config_file),
        "reproduced_from": reproduced_from,
        "config": json_safe(config.to_dict()),
        "config_toml": default_toml(config, None if gimbal is None or gimbal.is_paper
                                    else gimbal),
        "gimbal": None if gimbal is None else json_safe(gimbal.describe()),
        "motion": describe() if callable(describe) else {"name": getattr(motion, "name", "?")},
        "laws": laws,
        "versions": {"python": platform.python_version(), "numpy": np.__version__,
                     "casadi": ca.__version__, "platform": platform.platform()},
    }


#: What each part of a record must be (a record is read back only when it is).
_RECORD_SCHEMA = {"record_version": (int,), "command": (str,), "arguments": (dict,),
                  "config_toml": (str,), "motion": (dict, type(None)),
                  "gimbal": (dict, type(None)), "config": (dict,)}
#: What a recorded argument may be: a flag's value (text, a number, a switch, a list).
_NUMBER_ARGUMENTS = {"duration", "step", "log_rate", "controller_rate", "skip", "amplitude",
                     "min_frequency", "max_frequency"}
_INTEGER_ARGUMENTS = {"log_every", "per_decade", "periods"}
_TEXT_ARGUMENTS = {"motion", "plant", "gimbal", "beside", "controllers", "config"}
_TEXT_LIST_ARGUMENTS = {"require"}


def _named_controllers(arguments: dict[str, Any]) -> list[str]:
    """The controllers a command's arguments name (``controller``: one or a list;
    ``controllers``: comma-separated)."""
    named = arguments.get("controller") or []
    named = [named] if isinstance(named, str) else list(named)
    text = arguments.get("controllers")
    return named + ([n for n in text.split(",") if n] if isinstance(text, str) else [])


def law_files(arguments: dict[str, Any]) -> dict[str, dict[str, str]]:
    """The laws loaded from files that the arguments name: law -> {"file" (absolute),
    "function", "sha256"}, what ``--from-record`` loads again (and refuses once changed)."""
    from ..controllers import WRITTEN

    out = {}
    for name in _named_controllers(arguments):
        law = WRITTEN[name].user_law if name in WRITTEN else None
        if law is not None and law.source is not None:
            out[name] = {"file": str(Path(law.source).resolve()),
                         "function": law.function.__name__, "sha256": law.sha256}
    return out


def _with_law_files(arguments: dict[str, Any], laws: dict[str, dict[str, str]]) -> dict:
    """The arguments with each law loaded from a file named as ``FILE.py:FUNCTION``, as
    a command line must name it."""
    def named(name: str) -> str:
        entry = laws.get(name)
        return f"{entry['file']}:{entry['function']}" if entry else name

    out = dict(arguments)
    if isinstance(out.get("controller"), str):
        out["controller"] = named(out["controller"])
    elif isinstance(out.get("controller"), (list, tuple)):
        out["controller"] = [named(n) for n in out["controller"]]
    if isinstance(out.get("controllers"), str):
        out["controllers"] = ",".join(named(n) for n in out["controllers"].split(","))
    return out


def load_recorded_laws(record: dict[str, Any], source: str) -> None:
    """Load the law files a record names, each refused when its bytes have changed."""
    from ..laws import LawError, load_law

    laws = record.get("laws") or {}
    if not isinstance(laws, dict):
        raise UserError(f"{source}: the record's laws must be an object")
    for name, entry in laws.items():
        if not (isinstance(entry, dict) and all(isinstance(entry.get(k), str)
                                                for k in ("file", "function", "sha256"))):
            raise UserError(f"{source}: the record's law {name!r} needs file, function and sha256")
        path = Path(entry["file"])
        check_unchanged(path, entry["sha256"], "law file", source)
        try:
            load_law(f"{path}:{entry['function']}")
        except LawError as exc:
            raise UserError(f"{source}: {exc}") from None


def read(path: Path) -> dict[str, Any]:
    """The record that ``path`` carries (.json, .csv.json, .npz, .png or .html).

    Bounded (:mod:`isp_codegen.reading`) and checked part by part against the record's
    schema; UserError naming the file and the part otherwise.
    """

    path = Path(path)
    source = str(path)
    suffix = path.suffix.lower()
    if suffix not in (".json", ".npz", ".png", ".html", ".htm"):
        raise UserError(f"{path}: --from-record reads a .json, .csv.json, .npz, .png or "
                        f".html file")
    try:
        if suffix == ".json":
            data = parse_json(read_bytes(path, "record", MAX_RECORD_BYTES), source)
            record = data.get("record") if isinstance(data, dict) else None
            if record is None and isinstance(data, dict) and "metadata" in data:
                metadata = data["metadata"]  # a CSV's sidecar
                if not isinstance(metadata, dict):
                    raise UserError(f"{path}: metadata must be a JSON object, got "
                                    f"{_kind(metadata)}")
                record = metadata.get("record")
        elif suffix == ".npz":
            require_regular_file(path, "record")
            with np.load(path, allow_pickle=False) as data:
                if "metadata" not in data.files:
                    raise UserError(f"{path}: holds no record of what produced it (no "
                                    f"metadata array)")
                metadata = data["metadata"]
                if metadata.dtype.kind != "U" or metadata.size != 1:
                    raise UserError(f"{path}: its metadata is not one text")
                metadata = parse_json(str(metadata.reshape(())), f"{path} (its metadata)")
            if not isinstance(metadata, dict):
                raise UserError(f"{path}: its metadata must be a JSON object, got "
                                f"{_kind(metadata)}")
            record = metadata.get("record")
        elif suffix == ".png":
            from PIL import Image

            require_regular_file(path, "record")
            with Image.open(path) as image:
                text = image.text.get(PNG_KEY)
            record = None if text is None else parse_json(text, f"{path} ({PNG_KEY})")
        else:
            html = read_bytes(path, "report", MAX_RECORD_BYTES).decode("utf-8", "replace")
            match = re.search(rf'<script type="application/json" id="{HTML_ID}">(.*?)</script>',
                              html, re.S)
            record = None if match is None else parse_json(match.group(1), f"{path} ({HTML_ID})")
    except FileNotFoundError:
        raise UserError(f"{path}: no such file") from None
    except UserError:
        raise
    except (OSError, ValueError, KeyError, EOFError, zipfile.BadZipFile) as exc:
        raise UserError(f"{path}: cannot read a record from it: "
                        f"{getattr(exc, 'strerror', None) or exc or type(exc).__name__}") from None
    if not isinstance(record, dict) or "config_toml" not in record:
        raise UserError(f"{path}: holds no record of what produced it")
    for key, kinds in _RECORD_SCHEMA.items():
        if key in record and (not isinstance(record[key], kinds)
                              or isinstance(record[key], bool)):
            raise UserError(f"{path}: the record's {key} must be "
                            f"{' or '.join(_kind_name(k) for k in kinds)}, got "
                            f"{_kind(record[key])}")
    if record.get("record_version", 0) > RECORD_VERSION:
        raise UserError(f"{path}: a record of version {record['record_version']}, newer than "
                        f"this isp_codegen {__version__} reads ({RECORD_VERSION})")
    for key, value in record.get("arguments", {}).items():
        problem = _argument_problem(key, value)
        if problem is not None:
            raise UserError(f"{path}: the record's arguments.{key} {problem}")
    return record


def _kind(value: Any) -> str:
    return {dict: "an object", list: "a list", str: "a string", bool: "a boolean",
            int: "an integer", float: "a number", type(None): "null"}.get(
        type(value), type(value).__name__)


def _kind_name(kind: type) -> str:
    return {dict: "an object", str: "a string", int: "an integer",
            type(None): "null"}.get(kind, kind.__name__)


def _argument_problem(key: str, value: Any) -> str | None:
    """Why a recorded argument is not what its flag gives, or None."""
    if value is None:
        return None
    if key in _NUMBER_ARGUMENTS:
        ok = isinstance(value, (int, float)) and not isinstance(value, bool)
        return None if ok else f"must be a number, got {_kind(value)}"
    if key in _INTEGER_ARGUMENTS:
        ok = isinstance(value, int) and not isinstance(value, bool)
        return None if ok else f"must be an integer, got {_kind(value)}"
    if key in _TEXT_ARGUMENTS:
        return None if isinstance(value, str) else f"must be a string, got {_kind(value)}"
    if key in _TEXT_LIST_ARGUMENTS:
        ok = isinstance(value, list) and all(isinstance(v, str) for v in value)
        return None if ok else "must be a list of strings"
    if key == "hardware":
        return None if isinstance(value, bool) else f"must be true or false, got {_kind(value)}"
    if key == "window":
        ok = (isinstance(value, list) and len(value) == 2
              and all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in value))
        return None if ok else "must be a list of two numbers"
    if key == "controller":
        ok = isinstance(value, str) or (isinstance(value, list)
                                        and all(isinstance(v, str) for v in value))
        return None if ok else f"must be a string or a list of strings, got {_kind(value)}"
    return None


def config_of(record: dict[str, Any], source: str, gimbal=None):
    """The record's configuration, read back from its TOML (for ``gimbal``'s joints)."""
    from ..config import config_from_dict
    from ..reading import parse_toml

    data = parse_toml(record["config_toml"], f"{source}: the record's config_toml")
    return config_from_dict(data, source=f"{source} (its record)", gimbal=gimbal)


#: Output flags that may be given beside --from-record; every other flag is the record's.
OUTPUT_FLAGS = ("out", "json", "plots", "report", "from_record", "against")


def apply(args: argparse.Namespace, command: str, defaults: dict[str, Any]):
    """Fill ``args`` from the record of ``args.from_record``; return its configuration.

    ``defaults``: the run-defining flags of the command and their defaults; a flag
    the user set beside ``--from-record`` is refused (the run is the record's).
    """
    source = str(args.from_record)
    record = read(args.from_record)
    if record.get("command") != command:
        # the schema checked the command is a string
        raise UserError(f"{source}: records an `isp {record.get('command')}`, not an "
                        f"`isp {command}`; run `isp {record.get('command')} --from-record "
                        f"{source}`")
    given = [key for key, default in defaults.items() if getattr(args, key, default) != default]
    if given:
        flags = ", ".join("--" + key.replace("_", "-") for key in given)
        raise UserError(f"--from-record takes the run from {source}; drop {flags} (only "
                        f"--out, --json, --plots and --report may be given beside it)")
    arguments = record.get("arguments", {})
    for key in defaults:
        if key in arguments:
            value = arguments[key]
            setattr(args, key, tuple(value) if isinstance(value, list) and key == "window"
                    else value)
    _check_log(record, source)
    load_recorded_laws(record, source)
    args.record_source = source
    gimbal = None
    if "gimbal" in defaults:
        from ..gimbal.gimbal_model import gimbal_model

        gimbal = gimbal_model(args.gimbal)
    return config_of(record, source, gimbal)


def file_sha256(path: Path) -> str:
    """The SHA-256 of the file's bytes, read in blocks (a log may be large)."""
    digest = hashlib.sha256()
    with open(path, "rb") as handle:
        for block in iter(lambda: handle.read(2**20), b""):
            digest.update(block)
    return digest.hexdigest()


def _check_log(record: dict[str, Any], source: str) -> None:
    """A recorded log must still hold the same bytes."""
    motion = record.get("motion") or {}
    if motion.get("name") != "csv" or "sha256" not in motion:
        return
    for key in ("sha256", "path"):
        if not isinstance(motion.get(key), str):
            raise UserError(f"{source}: the record's motion.{key} must be a string, got "
                            f"{_kind(motion.get(key))}")
    spec = record.get("arguments", {}).get("motion") or ""
    path = Path(spec[4:]) if spec.startswith("csv:") else Path(motion["path"])
    check_unchanged(path, motion["sha256"], "log", source)


def check_unchanged(path: Path, recorded: str, what: str, source: str) -> None:
    """A file a record names (a log, a law file) must still hold the bytes it recorded."""
    try:
        digest = file_sha256(require_regular_file(path, "log"))
    except OSError as exc:
        raise UserError(f"{source}: the recorded {what} {path} cannot be read: "
                        f"{exc.strerror or exc}") from None
    if digest != recorded:
        raise UserError(f"{source}: the {what} {path} has changed since the record (SHA-256 "
                        f"{digest[:12]}..., recorded {recorded[:12]}...)")
