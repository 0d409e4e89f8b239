"""Base motions: the boat's body rates w = [p, q, r] in B, their derivatives dw, and the
specific force at O.

A motion is any object with

- ``name: str``
- ``rates(t) -> (w, dw)``: body rates of B, in B [rad/s] and their time
  derivatives [rad/s^2], each shape (n, 3), at the times ``t`` [s], shape (n,);
  vectorized, any times in [0, end_time] in any order.
- ``attitude(t) -> ndarray (n, 3) | None``: the base's ZYX Euler angles
  [roll, pitch, yaw] = [phi, theta, psi] [rad] relative to the inertial frame,
  where known (``None`` for a log of rates only).
- ``end_time: float | None``: the last time the motion is defined at [s]
  (``None``: forever).
- ``describe() -> dict``: JSON-able parameters, for the run's metadata.
- optionally ``specific_force(t, gravity) -> ndarray (n, 3)``: what an
  accelerometer at O reads, a_O - g, in B [m/s^2], for |g| = ``gravity``
  [m/s^2] (at rest and level [0, 0, -g]): it loads an imbalanced gimbal. The
  sine motion gives gravity through its attitude; the boat adds its heave, sway
  and surge and the swing of O about the centre of motion; an IMU log its
  accelerometer, or gravity through the attitude integrated from its rates.
  A motion without it gets the latter (:func:`with_specific_force`).
- optionally ``knot_values(t, gravity) -> ndarray (n, 18)`` and ``lever_arm``
  (shape (3,) in B [m], or None): the rates with two derivatives and the specific
  force at the centre of motion with two, which the loop interpolates in C
  between the motion's knots, adding the lever arm's swing (``motion.knots``);
  every motion here has them. A motion without them is flown with its
  ``specific_force`` at every half step.

The motions live in ``sine``, ``boat`` and ``imu_log``;
:func:`motion_from_spec` turns ``"sine"``, ``"boat"`` or ``"csv:PATH"`` into one.

The attitude motions (sine, boat) give angles and their first two time
derivatives analytically; body rates follow from the ZYX kinematic relation
(:func:`body_rates_from_euler`), so that w integrates back to the attitude
exactly, and dw is the exact derivative of w.
"""
from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING, Any, Protocol, runtime_checkable

import numpy as np

from ..errors import UserError
from .attitude import body_rates_from_euler
from .boat import GRAVITY, BoatMotion, wave_spectrum
from .gravity import GravityFromRates, specific_force_from_attitude
from .imu_log import MIN_LOG_SAMPLES, CsvMotion, NaturalCubicSpline
from .sine import SineMotion

if TYPE_CHECKING:
    from ..config import Config

__all__ = ["GRAVITY", "MIN_LOG_SAMPLES", "BoatMotion", "CsvMotion", "GravityFromRates", "Motion",
           "NaturalCubicSpline", "RatesMemo", "SineMotion", "body_rates_from_euler",
           "motion_from_spec", "require_duration", "specific_force_from_attitude",
           "wave_spectrum", "with_specific_force"]


@runtime_checkable
class Motion(Protocol):
    """What the simulator needs from a base motion (see the module docstring)."""

    name: str
    end_time: float | None

    def rates(self, t: np.ndarray) -> tuple[np.ndarray, np.ndarray]: ...

    def attitude(self, t: np.ndarray) -> np.ndarray | None: ...

    def describe(self) -> dict[str, Any]: ...


# --- from the command line -------------------------------------------------------------

MOTION_SPECS = ("sine", "boat", "csv:PATH")


def motion_from_spec(spec: str, config: Config | None = None) -> Motion:
    """The motion a ``--motion`` value names.

    Parameters
    ----------
    spec : str
        ``"sine"``, ``"boat"`` or ``"csv:PATH"``.
    config : Config or None
        Its ``motion.sine`` / ``motion.boat`` settings are used; None = defaults.

    Raises
    ------
    UserError
        Any other spec, or a log that cannot be used.
    """
    if config is None:
        from ..config import Config
        config = Config()
    if spec == "sine":
        return SineMotion(config.motion.sine)
    if spec == "boat":
        return BoatMotion(config.motion.boat)
    if spec.startswith("csv:") and len(spec) > 4:
        return CsvMotion(Path(spec[4:]))
    raise UserError(f"unknown motion {spec!r} (use {', '.join(MOTION_SPECS)})")


def require_duration(motion: Motion, duration: float) -> None:
    """UserError when ``motion`` ends before ``duration`` [s] (a log that is too short)."""
    if isinstance(motion, CsvMotion):
        motion.require(duration)
    elif getattr(motion, "end_time", None) is not None and duration > motion.end_time:
        raise UserError(f"motion {motion.name} ends at {motion.end_time:g} s, "
                        f"before the requested duration {duration:g} s")


class _WithGravity:
    """A motion of rates only, given the specific force of gravity through the
    attitude integrated from its rates (the base level at t = 0)."""

    def __init__(self, motion: Motion):
        self.motion = motion
        self._gravity: dict[float, GravityFromRates] = {}

    def __getattr__(self, name: str):
        return getattr(self.motion, name)

    def _from_rates(self, gravity: float) -> GravityFromRates:
        if gravity not in self._gravity:
            self._gravity[gravity] = GravityFromRates(self.motion.rates, gravity)
        return self._gravity[gravity]

    def specific_force(self, t: np.ndarray, gravity: float) -> np.ndarray:
        return self._from_rates(gravity)(np.asarray(t, dtype=float).reshape(-1))

    def knot_values(self, t: np.ndarray, gravity: float) -> np.ndarray:
        """[w, dw, ddw, f, df, ddf] at t, shape (n, 18) (``motion.knots``); ddw is zero
        for a motion without ``rates_with_jerk``, whose knots are every half step."""
        t = np.asarray(t, dtype=float).reshape(-1)
        if hasattr(self.motion, "rates_with_jerk"):
            w, dw, ddw = self.motion.rates_with_jerk(t)
        else:
            (w, dw), ddw = self.motion.rates(t), np.zeros((t.size, 3))
        return np.hstack([w, dw, ddw, self._from_rates(gravity).with_derivatives(t, w, dw)])


def with_specific_force(motion: Motion) -> Motion:
    """``motion`` itself when it gives ``specific_force``; else it, with gravity through the
    attitude integrated from its rates (level at t = 0) as its specific force."""
    return motion if callable(getattr(motion, "specific_force", None)) else _WithGravity(motion)


class RatesMemo:
    """A motion that remembers the rates and specific forces it computed, up to ``limit_bytes``.

    ``isp compare`` flies every controller over the same time grid: evaluating a
    boat's hundred harmonics once instead of once per controller. Everything
    else is the wrapped motion's.
    """

    def __init__(self, motion: Motion, limit_bytes: int = 256 * 2 ** 20):
        self.motion = motion
        self.limit_bytes = limit_bytes
        self._memo: dict[tuple, Any] = {}
        self._bytes = 0
        if callable(getattr(motion, "specific_force", None)):
            self.specific_force = self._specific_force

    def __getattr__(self, name: str):
        return getattr(self.motion, name)

    @staticmethod
    def _key(t: np.ndarray) -> tuple[int, float, float]:
        return (t.size, float(t[0]), float(t[-1])) if t.size else (0, 0.0, 0.0)

    def _remember(self, key: tuple, value: Any, size: int) -> None:
        if self._bytes + size <= self.limit_bytes:
            self._memo[key] = value
            self._bytes += size

    def rates(self, t: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        t = np.asarray(t, dtype=float)
        key = ("rates", *self._key(t))
        if key in self._memo:
            return self._memo[key]
        w, dw = self.motion.rates(t)
        self._remember(key, (w, dw), w.nbytes + dw.nbytes)
        return w, dw

    def _specific_force(self, t: np.ndarray, gravity: float) -> np.ndarray:
        t = np.asarray(t, dtype=float)
        key = ("specific_force", float(gravity), *self._key(t))
        if key in self._memo:
            return self._memo[key]
        f = self.motion.specific_force(t, gravity)
        self._remember(key, f, f.nbytes)
        return f
