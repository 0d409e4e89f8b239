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
import json
import platform
import re
import shlex
from pathlib import Path
from typing import Any

import numpy as np

from .. import __version__
from ..errors import UserError
from ..files import json_safe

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
    """The record that ``path`` carries (.json, .csv.json, .npz, .png or .html)."""
    path = Path(path)
    suffix = path.suffix.lower()
    try:
        if suffix == ".json":
            data = json.loads(path.read_text(encoding="utf-8"))
            record = data.get("record") if isinstance(data, dict) else None
            if record is None and isinstance(data, dict):
                record = data.get("metadata", {}).get("record")  # a CSV's sidecar
        elif suffix == ".npz":
            with np.load(path) as data:
                record = json.loads(str(data["metadata"])).get("record")
        elif suffix == ".png":
            from PIL import Image

            with Image.open(path) as image:
                text = image.text.get(PNG_KEY)
            record = None if text is None else json.loads(text)
        elif suffix in (".html", ".htm"):
            html = path.read_text(encoding="utf-8")
            match = re.search(rf'<script type="application/json" id="{HTML_ID}">(.*?)</script>',
                              html, re.S)
            record = None if match is None else json.loads(match.group(1))
        else:
            raise UserError(f"{path}: --from-record reads a .json, .csv.json, .npz, .png or "
                            f".html file")
    except FileNotFoundError:
        raise UserError(f"{path}: no such file") from None
    except UserError:
        raise
    except (OSError, ValueError, KeyError) as exc:
        raise UserError(f"{path}: cannot read a record from it: {exc}") from None
    if not isinstance(record, dict) or "config_toml" not in record:
        raise UserError(f"{path}: holds no record of what produced it")
    if record.get("record_version", 0) > RECORD_VERSION:
        raise UserError(f"{path}: a record of version {record['record_version']}, newer than "
                        f"this isp_codegen {__version__} reads ({RECORD_VERSION})")
    return record


def config_of(record: dict[str, Any], source: str, gimbal=None):
    """The record's configuration, read back from its TOML (for ``gimbal``'s joints)."""
    from ..config import config_from_dict, tomllib

    try:
        data = tomllib.loads(record["config_toml"])
    except tomllib.TOMLDecodeError as exc:
        raise UserError(f"{source}: the record's config_toml is not valid TOML: {exc}") from None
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


def _check_log(record: dict[str, Any], source: str) -> None:
    """A recorded log must still hold the same bytes."""
    motion = record.get("motion") or {}
    if motion.get("name") != "csv" or "sha256" not in motion:
        return
    spec = record.get("arguments", {}).get("motion", "")
    path = Path(spec[4:]) if spec.startswith("csv:") else Path(motion["path"])
    check_unchanged(path, motion["sha256"], "log", source)


def check_unchanged(path: Path, recorded: str, what: str, source: str) -> None:
    """A file a record names (a log, a law file) must still hold the bytes it recorded."""
    try:
        digest = hashlib.sha256(path.read_bytes()).hexdigest()
    except OSError as exc:
        raise UserError(f"{source}: the recorded {what} {path} cannot be read: "
                        f"{exc.strerror or exc}") from None
    if digest != recorded:
        raise UserError(f"{source}: the {what} {path} has changed since the record (SHA-256 "
                        f"{digest[:12]}..., recorded {recorded[:12]}...)")
