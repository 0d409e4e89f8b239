"""Requirements on a run's figures: ``--require NAME=VALUE``, each an upper bound.

``NAME`` is one of

- ``pointing_max``, ``pointing_mean``, ``pointing_rms``: the largest, the mean and
  the root mean square of the line-of-sight pointing error [rad];
- ``<figure>_<joint>`` with figure one of ``mae``, ``rmse``, ``max_abs`` [rad],
  ``torque_rms``, ``torque_peak`` [N m], ``chattering`` [N m/s] and joint one of
  the gimbal's joints (roll, pitch, yaw on the paper's: ``mae_roll``);
- ``<figure>_max``: the same figure's largest value over the joints.

It holds when the run's figure is <= VALUE (see :mod:`isp_codegen.results.metrics` for the
definitions). ``CONTROLLER:NAME=VALUE`` (``afsmc:mae_roll=2e-4``) applies it to one
controller of a comparison (or one row, ``afsmc@hardware:``); without a prefix it applies
to every controller. A
controller that diverged fails every requirement that applies to it.
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

from ..errors import UserError
from ..params import AXES, CONTROLLERS

#: Per-joint figures of compute_metrics that a requirement may bound, and their units.
PER_JOINT = {"mae": "rad", "rmse": "rad", "max_abs": "rad", "torque_rms": "N m",
             "torque_peak": "N m", "chattering": "N m/s"}
#: Scalar figures, by their requirement name.
SCALAR = {"pointing_max": ("pointing_error_max", "rad"),
          "pointing_mean": ("pointing_error_mean", "rad"),
          "pointing_rms": ("pointing_error_rms", "rad")}


def names(joints: tuple[str, ...] = AXES) -> list[str]:
    """Every requirement name, for a gimbal of these joints (the paper's axes by default)."""
    out = list(SCALAR)
    for figure in PER_JOINT:
        out += [f"{figure}_{joint}" for joint in (*joints, "max")]
    return out


@dataclass(frozen=True)
class Requirement:
    """``figure <= limit`` for ``controller`` (None: every controller)."""

    name: str
    limit: float
    controller: str | None = None

    @property
    def text(self) -> str:
        prefix = f"{self.controller}:" if self.controller else ""
        return f"{prefix}{self.name}={self.limit:g}"

    @property
    def unit(self) -> str:
        if self.name in SCALAR:
            return SCALAR[self.name][1]
        return PER_JOINT[self.name.rsplit("_", 1)[0]]

    def value(self, figures: dict[str, Any]) -> float:
        """This requirement's figure in a run's metrics."""
        if self.name in SCALAR:
            return float(figures[SCALAR[self.name][0]])
        figure, joint = self.name.rsplit("_", 1)
        per_joint = figures[figure]
        if joint == "max":
            return float(max(per_joint.values()))
        return float(per_joint[joint])


def parse(text: str, joints: tuple[str, ...] = AXES) -> Requirement:
    """One ``[CONTROLLER:]NAME=VALUE``; UserError naming the flag when it cannot be read."""
    head, sep, raw = text.partition("=")
    if not sep:
        raise UserError(f"--require {text!r}: expected NAME=VALUE (e.g. pointing_max=1e-3)")
    controller, _, name = head.strip().rpartition(":")
    controller, name = controller.strip() or None, name.strip()
    if controller is not None and controller.partition("@")[0] not in CONTROLLERS:
        raise UserError(f"--require {text!r}: unknown controller {controller!r} "
                        f"(one of {', '.join(CONTROLLERS)})")
    if name not in names(joints):
        ends = ", ".join(f"_{j}" for j in joints)
        raise UserError(f"--require {text!r}: unknown name {name!r} (one of "
                        f"{', '.join(SCALAR)}, or {', '.join(PER_JOINT)} followed by "
                        f"{ends} or _max)")
    try:
        limit = float(raw)
    except ValueError:
        raise UserError(f"--require {text!r}: {raw.strip()!r} is not a number") from None
    if not (math.isfinite(limit) and limit > 0):
        raise UserError(f"--require {text!r}: the bound must be a positive number")
    return Requirement(name, limit, controller)


def parse_all(texts: list[str] | None, controllers=CONTROLLERS,
              joints: tuple[str, ...] = AXES) -> list[Requirement]:
    """Every ``--require``; a controller prefix must name one that is flown, a joint one
    of the gimbal's ``joints``."""
    requirements = [parse(text, joints) for text in texts or []]
    for r in requirements:
        if r.controller is not None and r.controller not in controllers:
            raise UserError(f"--require {r.text}: {r.controller} is not among the controllers "
                            f"flown ({', '.join(controllers)})")
    return requirements


def check(requirements: list[Requirement], figures: dict[str, dict | None],
          diverged: dict[str, str] | None = None) -> list[dict[str, Any]]:
    """Each requirement against each controller it applies to.

    ``figures``: controller -> its metrics (None for one that did not complete);
    ``diverged``: controller -> why. Returns one entry per (requirement,
    controller): ``requirement``, ``name``, ``controller``, ``limit``, ``value``
    (None when it did not run), ``unit``, ``met`` and, when not met, ``why``.
    """
    diverged = diverged or {}
    out = []
    for r in requirements:
        for controller, f in figures.items():
            if r.controller is not None and r.controller != controller:
                continue
            entry: dict[str, Any] = {"requirement": r.text, "name": r.name,
                                     "controller": controller, "limit": r.limit, "unit": r.unit}
            if f is None or controller in diverged:
                entry.update(value=None, met=False,
                             why=f"diverged: {diverged.get(controller, 'no result')}")
            else:
                value = r.value(f)
                entry.update(value=value, met=bool(value <= r.limit))
                if not entry["met"]:
                    entry["why"] = f"{value:.3g} {r.unit} > {r.limit:g} {r.unit}"
            out.append(entry)
    return out


def summary_lines(results: list[dict[str, Any]]) -> list[str]:
    """One line per checked requirement, for the text output."""
    lines = []
    for entry in results:
        value = "-" if entry["value"] is None else f"{entry['value']:.3g}"
        state = "met" if entry["met"] else f"NOT MET ({entry['why']})"
        lines.append(f"{entry['controller']}: {entry['name']} = {value} {entry['unit']} "
                     f"<= {entry['limit']:g}: {state}")
    return lines
