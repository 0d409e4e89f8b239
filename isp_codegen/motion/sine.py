"""The ``sine`` motion: per-axis sinusoids of the base attitude."""
from __future__ import annotations

from dataclasses import asdict
from typing import TYPE_CHECKING, Any

import numpy as np

from ..files import json_safe
from .attitude import _AttitudeMotion

if TYPE_CHECKING:
    from ..config import SineSettings


class SineMotion(_AttitudeMotion):
    """Each base Euler angle a sinusoid: angle_i = A_i sin(2 pi f_i t + phase_i).

    Parameters
    ----------
    settings : SineSettings
        ``amplitude_deg`` [deg], ``frequency`` [Hz], ``phase_deg`` [deg], per axis
        [roll, pitch, yaw]. Defaults: 5 deg at 0.2 Hz, 3 deg at 0.15 Hz, 2 deg at 0.1 Hz.
    """

    name = "sine"

    def __init__(self, settings: SineSettings | None = None):
        if settings is None:
            from ..config import SineSettings
            settings = SineSettings()
        self.settings = settings
        self._amplitude = np.radians(settings.amplitude_deg)
        self._omega = 2 * np.pi * np.asarray(settings.frequency, dtype=float)
        self._phase = np.radians(settings.phase_deg)
        #: The highest frequency of the angles [rad/s] (of an axis that moves).
        self.bandwidth = float(np.max(np.where(self._amplitude != 0, np.abs(self._omega), 0.0)))

    def _euler(self, t, order=2):
        arg = np.outer(t, self._omega) + self._phase
        s, c = np.sin(arg), np.cos(arg)
        a, w = self._amplitude, self._omega
        out = (a * s, a * w * c, -a * w ** 2 * s, -a * w ** 3 * c)
        return out[:order + 1]

    def describe(self) -> dict[str, Any]:
        return {"name": self.name, **json_safe(asdict(self.settings))}
