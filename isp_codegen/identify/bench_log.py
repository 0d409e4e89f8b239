"""Bench logs: the commanded torques and encoder angles of a gimbal on a rig, as CSV.

Format (the contract's "Bench logs"), comma-separated UTF-8:

- lines that begin with ``#`` and blank lines are skipped;
- the first other line is the header; each column a name, optionally a unit in
  brackets or parentheses (``tau_roll [N m]``, ``q_roll (deg)``); case does not
  matter, any order, other columns are ignored;
- ``t`` (or ``time``) [s] (also ``ms``, ``us``), strictly increasing, sampled
  uniformly: a step of more than :data:`GAP_FACTOR` times the median is a gap;
- per joint ``tau_<joint>`` [N m] (also ``mN m``), the commanded torque, and
  ``q_<joint>`` [rad] (also ``deg``), the encoder angle;
- optionally the payload gyro ``gyro_x``, ``gyro_y``, ``gyro_z`` [rad/s] (also
  ``deg/s``), in the camera's frame, and the base IMU ``p``, ``q``, ``r`` [rad/s]
  and ``ax``, ``ay``, ``az`` [m/s^2] (also ``g``) in B, as in the IMU log; without
  the base IMU the base is still and level.

The file is read line by line into arrays that grow by chunks, so its memory is
that of its numbers, not of its text. Every defect raises one
:class:`~isp_codegen.errors.UserError` naming the file, and the line and column
where there is one.
"""
from __future__ import annotations

import csv
import math
import re
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from ..errors import UserError

#: A step of time more than this many times the median step is a gap in the log.
GAP_FACTOR = 1.5
#: Fewest samples a log may have: a few periods of the slowest line a fit resolves.
MIN_SAMPLES = 200
#: Rows read between two growths of the arrays.
CHUNK_ROWS = 65536
STANDARD_GRAVITY = 9.80665   # [m/s^2] of the unit "g" (ISO 80000-3)

_UNITS = {
    "time": {"": 1.0, "s": 1.0, "ms": 1e-3, "us": 1e-6},
    "torque": {"": 1.0, "nm": 1.0, "n m": 1.0, "n*m": 1.0, "n.m": 1.0, "mnm": 1e-3, "mn m": 1e-3},
    "angle": {"": 1.0, "rad": 1.0, "deg": math.pi / 180},
    "rate": {"": 1.0, "rad/s": 1.0, "deg/s": math.pi / 180, "dps": math.pi / 180},
    "accel": {"": 1.0, "m/s^2": 1.0, "m/s2": 1.0, "g": STANDARD_GRAVITY},
}
_OPTIONAL = {"gyro_x": "rate", "gyro_y": "rate", "gyro_z": "rate", "p": "rate", "q": "rate",
             "r": "rate", "ax": "accel", "ay": "accel", "az": "accel"}
_GROUPS = {"gyro": ("gyro_x", "gyro_y", "gyro_z"), "base rates": ("p", "q", "r"),
           "base accelerometer": ("ax", "ay", "az")}
_CELL = re.compile(r"^\s*([A-Za-z][A-Za-z0-9_]*)\s*(?:[\[(]\s*([^\])]*?)\s*[\])])?\s*$")


@dataclass
class BenchLog:
    """A bench log, its columns in SI units.

    Attributes
    ----------
    t : ndarray, shape (m,)
        Time [s] from the log's first sample.
    tau, q : ndarray, shape (m, n)
        Commanded torque [N m] and encoder angle [rad], joints in ``joints`` order.
    joints : tuple of str
        The gimbal's joints in state order (the camera inward).
    period : float
        The median sample period [s].
    base_rates, base_accel, gyro : ndarray (m, 3) or None
        [p, q, r] of B in B [rad/s], the specific force at O in B [m/s^2], the
        payload gyro in the camera's frame [rad/s], where the log has them.
    lines : ndarray, shape (m,)
        The file's line number of each sample (for messages).
    """

    path: Path
    t: np.ndarray
    tau: np.ndarray
    q: np.ndarray
    joints: tuple[str, ...]
    period: float
    lines: np.ndarray
    base_rates: np.ndarray | None = None
    base_accel: np.ndarray | None = None
    gyro: np.ndarray | None = None
    columns: dict[str, str] = field(default_factory=dict)

    @property
    def samples(self) -> int:
        return int(self.t.size)

    @property
    def duration(self) -> float:
        return float(self.t[-1] - self.t[0])


def _parse_cell(cell: str) -> tuple[str, str] | None:
    match = _CELL.match(cell)
    if not match:
        return None
    return match.group(1).lower(), " ".join((match.group(2) or "").lower().split())


def _kind(key: str) -> str | None:
    if key == "t":
        return "time"
    if key.startswith("tau_"):
        return "torque"
    if key.startswith("q_"):
        return "angle"
    return _OPTIONAL.get(key)


def read_bench_log(path: str | Path, joints: tuple[str, ...] | list[str]) -> BenchLog:
    """Read and check a bench log of the gimbal whose joints (state order) are ``joints``.

    Raises
    ------
    UserError
        An unreadable file, a missing or repeated column, an unknown unit, a cell
        that is not a finite number, time that does not increase, a gap, too few
        samples; the message names the file and the line (and column).
    """
    path = Path(path)
    joints = tuple(joints)
    try:
        handle = path.open(newline="", encoding="utf-8")
    except FileNotFoundError:
        raise UserError(f"{path}: no such file") from None
    except OSError as exc:
        raise UserError(f"{path}: cannot read: {exc.strerror or exc}") from None
    with handle:
        try:
            return _read(path, csv.reader(handle), joints)
        except UnicodeDecodeError as exc:
            raise UserError(f"{path}: not UTF-8 text (byte {exc.start}): save it as UTF-8") from None
        except csv.Error as exc:
            raise UserError(f"{path}: not a CSV file: {exc}") from None


def _content(reader) -> tuple[int, list[str]]:
    for number, row in enumerate(reader, start=1):
        if row and any(c.strip() for c in row) and not row[0].lstrip().startswith("#"):
            yield number, row


def _read(path: Path, reader, joints: tuple[str, ...]) -> BenchLog:
    rows = _content(reader)
    try:
        header_line, header = next(rows)
    except StopIteration:
        raise UserError(f"{path}: empty log (no header line with t, tau_<joint>, q_<joint>)") from None
    where: dict[str, tuple[int, float, str]] = {}
    for index, cell in enumerate(header):
        parsed = _parse_cell(cell)
        if parsed is None:
            continue
        name, unit = parsed
        key = "t" if name in ("t", "time") else name
        kind = _kind(key)
        if kind is None:
            continue
        if unit not in _UNITS[kind]:
            known = ", ".join(u for u in _UNITS[kind] if u)
            raise UserError(f"{path}: line {header_line}, column {index + 1} ({cell.strip()!r}): "
                            f"unknown unit {unit!r} for a {kind} (use {known})")
        if key in where:
            raise UserError(f"{path}: line {header_line}: column {key} appears twice "
                            f"(columns {where[key][0] + 1} and {index + 1})")
        where[key] = (index, _UNITS[kind][unit], cell.strip())
    needed = ["t", *(f"tau_{j}" for j in joints), *(f"q_{j}" for j in joints)]
    missing = [key for key in needed if key not in where]
    if missing:
        raise UserError(f"{path}: line {header_line}: missing column{'s' if len(missing) > 1 else ''} "
                        f"{', '.join(missing)} (a bench log of joints {', '.join(joints)} needs "
                        f"{', '.join(needed)})")
    keys = list(needed)
    groups: dict[str, tuple[str, ...]] = {}
    for group, members in _GROUPS.items():
        present = [m for m in members if m in where]
        if present and len(present) < 3:
            absent = [m for m in members if m not in where]
            raise UserError(f"{path}: line {header_line}: the {group} needs all of "
                            f"{', '.join(members)}; {', '.join(absent)} missing")
        if present:
            groups[group] = members
            keys += members
    columns = [where[k][0] for k in keys]
    scales = np.array([where[k][1] for k in keys])
    labels = [where[k][2] for k in keys]

    data = np.empty((CHUNK_ROWS, len(keys)))
    numbers = np.empty(CHUNK_ROWS, dtype=np.int64)
    count = 0
    for number, row in rows:
        if count == data.shape[0]:
            data = np.resize(data, (2 * count, len(keys)))
            numbers = np.resize(numbers, 2 * count)
        for j, index in enumerate(columns):
            if index >= len(row):
                raise UserError(f"{path}: line {number}: no value in column {labels[j]!r}")
            cell = row[index]
            try:
                value = float(cell)
            except ValueError:
                raise UserError(f"{path}: line {number}, column {labels[j]!r}: "
                                f"{cell.strip()!r} is not a number") from None
            if not math.isfinite(value):
                raise UserError(f"{path}: line {number}, column {labels[j]!r}: "
                                f"{cell.strip()} is not a finite number")
            data[count, j] = value
        numbers[count] = number
        count += 1
    data, numbers = data[:count] * scales, numbers[:count]
    if count < MIN_SAMPLES:
        raise UserError(f"{path}: too short a log: {count} samples, at least {MIN_SAMPLES} needed")
    t = data[:, 0]
    steps = np.diff(t)
    if np.any(steps <= 0):
        k = int(np.flatnonzero(steps <= 0)[0])
        verb = "repeats" if steps[k] == 0 else "goes backwards"
        raise UserError(f"{path}: line {numbers[k + 1]}: time {verb} ({t[k + 1]:.9g} s after "
                        f"{t[k]:.9g} s on line {numbers[k]}); it must strictly increase")
    period = float(np.median(steps))
    gaps = np.flatnonzero(steps > GAP_FACTOR * period)
    if gaps.size:
        k = int(gaps[0])
        raise UserError(f"{path}: line {numbers[k + 1]}: a gap of {steps[k]:.6g} s after t = "
                        f"{t[k]:.9g} s (samples every {period:.6g} s; {gaps.size} gap"
                        f"{'s' if gaps.size > 1 else ''} in all): the fit needs uniform samples, "
                        f"so cut the log at the gap and fit each piece")
    n = len(joints)
    rest = data[:, 1 + 2 * n:]
    extra = {}
    for k, group in enumerate(groups):
        extra[group] = rest[:, 3 * k:3 * k + 3]
    return BenchLog(path=path, t=t - t[0], tau=data[:, 1:1 + n], q=data[:, 1 + n:1 + 2 * n],
                    joints=joints, period=period, lines=numbers,
                    base_rates=extra.get("base rates"), base_accel=extra.get("base accelerometer"),
                    gyro=extra.get("gyro"), columns=dict(zip(keys, labels)))
