"""The slowest sample rate at which an embedded controller still holds the line of sight.

Criterion: flown through the given sensors and motor (``hardware``, its sample rate
replaced) on the base motion for ``duration`` seconds, the run stays finite and the
camera's largest pointing error (the angle between its line of sight and the
inertially fixed one, ``metrics.pointing_error``) is at most ``FACTOR`` times the
same controller's with the same sensors sampled at ``1 / BASE_STEP``, the fastest
rate tried. The rate is searched over whole multiples of the plant step
``BASE_STEP`` (the sample period k BASE_STEP, k = 1, 2, 4, ... until the criterion
fails, then bisection on k), assuming that a controller that holds at a rate holds
at every faster one (a rate at or below twice the controller's notch frequency,
``[hardware] controller_notch_frequency``, does not hold: the board cannot sample
that notch). Each probe is one run of the compiled hardware loop, on any
gimbal (``gimbal``, its config made for its joints); the per-joint figures are keyed
by its joints' names.
"""
from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, replace

import numpy as np

from ..config import Config, HardwareSettings, default_config
from ..errors import SimulationDiverged
from ..gimbal.gimbal_model import GimbalModel, gimbal_model
from ..results.metrics import compute_metrics
from .embedded import notch_settings
from .hardware import simulate_hardware

#: Plant step of the search [s]: 100 kHz is the fastest rate tried.
BASE_STEP = 1e-5
#: "Holds": the largest pointing error at most doubled against the fastest rate's.
FACTOR = 2.0
#: The slowest rate tried: periods up to this many plant steps (100 Hz).
MAX_PERIOD_STEPS = 1000
#: Log every so many plant steps (1 kHz): the metrics need no more.
LOG_EVERY = 100


@dataclass(frozen=True)
class Probe:
    """One run at one sample rate."""

    rate_hz: float
    holds: bool
    pointing_max: float | None   # [rad]; None when the run diverged
    mae: dict | None             # [rad] per joint, keyed by the gimbal's joint names
    note: str = ""


@dataclass(frozen=True)
class SlowestRate:
    controller: str
    sensors: str
    slowest_hz: float | None     # None: not even the fastest rate holds
    threshold: float | None      # [rad] the pointing error the criterion allows
    probes: tuple[Probe, ...]


def _probe(controller: str, every: int, hardware: HardwareSettings, motion, duration: float,
           config: Config, threshold: float | None, gimbal: GimbalModel | None = None) -> Probe:
    rate = 1.0 / (every * BASE_STEP)
    n = gimbal_model(gimbal).n
    if np.any(notch_settings(hardware, n, BASE_STEP)[0] >= 0.5 * rate):
        # The controller's notch cannot be sampled at this rate: the board would refuse it.
        return Probe(rate, False, None, None, "notch above Nyquist")
    try:
        run = simulate_hardware(controller, motion, duration, config, step=BASE_STEP,
                                log_every=LOG_EVERY, hardware=replace(hardware, sample_rate=rate),
                                gimbal=gimbal)
    except SimulationDiverged:
        return Probe(rate, False, None, None, "diverged")
    figures = compute_metrics(run, hf_cutoff=config.metrics.hf_cutoff, gimbal=gimbal)
    pointing = figures["pointing_error_max"]
    holds = bool(np.isfinite(pointing)) and (threshold is None or pointing <= threshold)
    return Probe(rate, holds, pointing, figures["mae"])


def slowest_sample_rate(controller: str, hardware: HardwareSettings, motion, duration: float,
                        config: Config | None = None, sensors: str = "",
                        report: Callable[[Probe], None] | None = None,
                        gimbal: str | GimbalModel | None = None) -> SlowestRate:
    """Search the slowest rate that satisfies the module's criterion (see there).

    Parameters
    ----------
    controller : "afsmc", "pid" or "smc", with the parameters of ``config``.
    hardware : the sensors and motor; its ``sample_rate`` is what is searched.
    motion : base motion, as for ``simulate``.
    duration : length of each run [s].
    sensors : a name for the report.
    report : called with each probe as it completes.
    gimbal : a preset's name, a gimbal file or a ``GimbalModel``; None: the paper's.
        ``config`` must be made for its joints (None: ``default_config(gimbal)``).

    Returns
    -------
    SlowestRate
        The slowest rate that holds [Hz] and every probe, fastest first.
    """
    model = gimbal_model(gimbal)
    config = config if config is not None else default_config(model)
    probes = []

    def probe(every: int, threshold: float | None) -> Probe:
        result = _probe(controller, every, hardware, motion, duration, config, threshold, model)
        probes.append(result)
        if report is not None:
            report(result)
        return result

    fastest = probe(1, None)
    if not fastest.holds:
        return SlowestRate(controller, sensors, None, None, tuple(probes))
    threshold = FACTOR * fastest.pointing_max
    good, bad = 1, None
    every = 2
    while every <= MAX_PERIOD_STEPS:
        if probe(every, threshold).holds:
            good, every = every, every * 2
        else:
            bad = every
            break
    while bad is not None and bad - good > 1:
        middle = (good + bad) // 2
        if probe(middle, threshold).holds:
            good = middle
        else:
            bad = middle
    ordered = tuple(sorted(probes, key=lambda p: -p.rate_hz))
    return SlowestRate(controller, sensors, 1.0 / (good * BASE_STEP), threshold, ordered)
