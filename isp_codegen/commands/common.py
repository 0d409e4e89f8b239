"""What `isp simulate` and `isp compare` share: run health warnings, output paths checked
before a run, and the record's footer line (the tables are the library's: ``tables``)."""
from __future__ import annotations

import warnings
from pathlib import Path
from typing import Any

import numpy as np

from ..errors import UserError
from ..results.tables import base_motion, base_motion_lines, grid, health_lines

__all__ = ["RunHealthWarning", "warn_problems", "motion_argument", "base_motion",
           "base_motion_lines", "health_lines", "grid", "check_report_path", "check_window",
           "footer"]


class RunHealthWarning(UserWarning):
    """A problem the run health check found (printed as ``isp: warning: ...``)."""


def warn_problems(messages: list[str]) -> None:
    """Each problem as one warning; the command line prints them when the command ends."""
    for message in messages:
        warnings.warn(message, RunHealthWarning, stacklevel=2)


def motion_argument(spec: str) -> str:
    """The motion as the record keeps it: a log's path made absolute, so the record
    reproduces from any folder."""
    if spec.startswith("csv:") and len(spec) > 4:
        return "csv:" + str(Path(spec[4:]).resolve())
    return spec


def check_report_path(path: Path | None, out_dir: Path | None = None) -> None:
    """Refuse a --report that cannot be written, before any run (its folder must exist,
    or be the --out folder the command creates)."""
    if path is None:
        return
    if path.suffix.lower() not in (".html", ".htm"):
        raise UserError(f"{path}: --report must end in .html")
    in_out = out_dir is not None and path.parent.resolve() == Path(out_dir).resolve()
    if path.is_dir() or not (path.parent.is_dir() or in_out):
        raise UserError(f"{path}: --report must be a file in an existing folder")


def check_window(window, duration: float) -> tuple[float, float] | None:
    """--window T0 T1 [s]: 0 <= T0 < T1 <= duration."""
    if window is None:
        return None
    t0, t1 = (float(v) for v in window)
    if not (np.isfinite(t0) and np.isfinite(t1) and 0 <= t0 < t1 <= duration * (1 + 1e-12)):
        raise UserError(f"--window {t0:g} {t1:g}: needs 0 <= T0 < T1 <= the duration "
                        f"({duration:g} s)")
    return t0, t1


def footer(record: dict[str, Any]) -> str:
    """One line of what produced a figure: tool, generated-code stamp, command line."""
    return (f"{record['tool']['name']} {record['tool']['version']}, generated code "
            f"{record['generated']['stamp']}: {record['command_line']} (the whole record is in "
            f"this PNG's text chunk isp-record: isp {record['command']} --from-record THIS.png "
            f"reruns it)")
