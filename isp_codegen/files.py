"""Writing output files: whole or not at all, with the user's umask, errors as one line.

Every file the tool writes goes through :func:`atomic_write`: the content goes to a
hidden temporary file beside the target, which is moved into place only when it is
complete, so an interrupted or failed write leaves the previous file (or none) and
no temporary behind. Operating-system errors (a missing or read-only folder, a
directory in the way, a full disk) become a :class:`UserError` that names the file.
"""
from __future__ import annotations

import math
import os
import signal
import tempfile
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np

from .errors import UserError


def _umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask


#: Signals held back while a temporary is created and named, so that an interruption
#: never falls between the two (the temporary would be left behind, unnamed).
_DEFERRED_SIGNALS = {getattr(signal, name) for name in ("SIGINT", "SIGTERM", "SIGHUP")
                     if hasattr(signal, name)}


def check_target(path: Path) -> Path:
    """``path`` itself when a file may be written there; UserError naming it otherwise:
    a folder, a FIFO, a device or a socket in the way (a write would not make it a
    file), or a missing folder."""
    path = Path(path)
    if path.is_dir():
        raise UserError(f"{path}: is a directory, not a file to write")
    if path.exists() and not path.is_file():
        raise UserError(f"{path}: not a regular file (a FIFO, device or socket): give a "
                        f"file's path")
    if not path.parent.is_dir():
        raise UserError(f"{path}: folder {path.parent} does not exist")
    return path


def atomic_write(path: Path, write: Callable[[Path], None]) -> Path:
    """Call ``write(tmp)`` to fill a temporary file, then move it onto ``path``.

    The temporary is created in ``path``'s folder (so the move is atomic) with the
    mode a plain ``open`` would give (0666 less the umask), not mkstemp's 0600. It
    is created, filled and moved inside one guarded region: whatever stops the write
    (an error, Ctrl-C, SIGTERM, SIGHUP) removes it. An operating-system error names
    ``path``, never the temporary.
    """
    path = check_target(path)
    tmp: Path | None = None
    try:
        held = _hold_signals()
        try:
            fd, tmp_name = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.",
                                            suffix=".tmp")
            tmp = Path(tmp_name)
        finally:
            _release_signals(held)
        os.close(fd)
        os.chmod(tmp, 0o666 & ~_umask())
        write(tmp)
        os.replace(tmp, path)
        tmp = None
    except OSError as exc:
        raise UserError(f"{path}: cannot write: {exc.strerror or exc}") from None
    finally:
        if tmp is not None:
            tmp.unlink(missing_ok=True)
    return path


def _hold_signals():
    if not hasattr(signal, "pthread_sigmask"):  # pragma: no cover - not POSIX
        return None
    return signal.pthread_sigmask(signal.SIG_BLOCK, _DEFERRED_SIGNALS)


def _release_signals(held) -> None:
    if held is not None:
        signal.pthread_sigmask(signal.SIG_SETMASK, held)


def write_bytes_atomic(path: Path, data: bytes) -> Path:
    """Write ``data`` to ``path`` through :func:`atomic_write`."""
    return atomic_write(path, lambda tmp: tmp.write_bytes(data))


def write_text_atomic(path: Path, text: str) -> Path:
    """Write ``text`` (UTF-8) to ``path`` through :func:`atomic_write`."""
    return atomic_write(path, lambda tmp: tmp.write_text(text, encoding="utf-8"))


def json_safe(value: Any) -> Any:
    """``value`` as plain JSON: arrays and tuples to lists, NumPy scalars to Python.

    JSON has no infinity or NaN: +-inf become the strings "inf" and "-inf" (a torque
    limit of inf is "no limit"), NaN becomes null (a figure that is undefined).
    Dataclasses become dicts of their fields.
    """
    if hasattr(value, "__dataclass_fields__"):
        return {name: json_safe(getattr(value, name)) for name in value.__dataclass_fields__}
    if isinstance(value, dict):
        return {str(k): json_safe(v) for k, v in value.items()}
    if isinstance(value, np.ndarray):
        return [json_safe(v) for v in value.tolist()]
    if isinstance(value, (list, tuple)):
        return [json_safe(v) for v in value]
    if isinstance(value, (bool, np.bool_)):
        return bool(value)
    if isinstance(value, (int, np.integer)):
        return int(value)
    if isinstance(value, (float, np.floating)):
        value = float(value)
        if math.isnan(value):
            return None
        if math.isinf(value):
            return "inf" if value > 0 else "-inf"
        return value
    return value


def ensure_folder(path: Path) -> Path:
    """Create the output folder ``path`` (and its parents); one-line error when it cannot be."""
    path = Path(path)
    if path.exists() and not path.is_dir():
        raise UserError(f"{path}: is a file, not a folder to write into")
    try:
        path.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise UserError(f"{path}: cannot create the folder: {exc.strerror or exc}") from None
    return path
