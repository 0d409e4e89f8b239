"""What one closed-loop run is, built and validated once: the run specification.

``RunSpec.build(controller, config, ...)`` resolves the configuration and any
overrides (the command line's flags, a library caller's keywords) into the
numbers the simulator flies: step, number of steps, logging and sampling
periods in steps, the loop options and the controller's parameters. Every check
of those numbers lives here, and nothing that fails them reaches the C driver
(an integer period of zero steps would be a division by zero there).

A problem is a :class:`SettingError` that names the setting by its config key
(``simulation.step``); the command line maps keys to its flags
(:func:`isp_codegen.commands.flags.explain`), so the library never speaks of flags.

The gimbal: a preset's name, a gimbal file or a ``GimbalModel`` (None: the
``paper`` preset), its per-joint settings sized by its joints (the config must be
made for it: ``config.default_config(gimbal)`` or ``load_config(path, gimbal=...)``).
The simplified plant is the paper's Eq. 12: it flies on the paper's chain of
balanced, principal bodies and is refused on any other gimbal (``closed_loop``).
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from ..config import STARTS, Config, default_config
from ..controllers import BUILTIN_NAMES, controller_info, is_controller
from ..errors import UserError
from ..gimbal.gimbal_model import GimbalModel, gimbal_model
from ..motion import require_duration
from ..params import PLANTS, Gimbal

#: Largest number of steps (or of steps per log or sample) one run may have: the
#: driver counts steps in 64-bit integers, and 1e12 steps would take days anyway.
MAX_STEPS = 10 ** 12
#: A controller period may differ from a whole number of steps by this relative
#: amount (floating-point rounding of 1 / (rate * step)).
SAMPLE_PERIOD_RTOL = 1e-6


@dataclass(frozen=True)
class LoopOptions:
    """Options of the closed loop that are not gimbal or controller parameters."""

    #: |tau_i| <= torque_limit_i [N m]; inf: no limit on that axis
    torque_limit: tuple[float, float, float] = (np.inf, np.inf, np.inf)
    friction_smoothing: float = 0.0  # [rad/s]; 0 keeps F sign(dq)


class SettingError(UserError):
    """A setting that cannot be flown; ``key`` is its config key (``simulation.step``)."""

    def __init__(self, key: str, problem: str):
        super().__init__(f"{key} {problem}")
        self.key, self.problem = key, problem


@dataclass(frozen=True)
class RunSpec:
    """One closed-loop run, resolved and validated.

    Times are in seconds; ``log_every`` and ``sample_every`` are in steps.
    ``controller_rate`` is the rate the controller is flown at [Hz], 0 for
    continuous (smc is always sampled: see :meth:`build`).
    """

    controller: str
    plant: str
    step: float
    duration: float
    n_steps: int
    log_every: int
    controller_rate: float
    sample_every: int
    options: LoopOptions
    #: The config's [gimbal] section (the paper preset's bodies; see :attr:`bodies`).
    gimbal: Gimbal
    law_params: Any
    #: The gimbal flown.
    gimbal_model: GimbalModel
    #: The bodies this run flies (``GimbalModel.body_parameters``'s keys and sizes):
    #: a caller's own (a sweep's draws), else the gimbal file's (on the paper preset,
    #: the config's [gimbal]).
    bodies: dict[str, np.ndarray]
    #: "reference": the plant starts on the reference, rates too; "rest": dq = 0
    start: str = "reference"

    @property
    def joints(self) -> tuple[str, ...]:
        """Joint names in state order."""
        return self.gimbal_model.joints

    @property
    def sampled(self) -> bool:
        return self.controller_rate > 0

    @property
    def sample_time(self) -> float:
        """The controller's sample period [s] (the step for a continuous one)."""
        return self.sample_every * self.step

    @classmethod
    def build(cls, controller: str, config: Config | None = None, *,
              duration: float | None = None, step: float | None = None,
              log_every: int | None = None, plant: str | None = None,
              controller_rate: float | None = None, options: LoopOptions | None = None,
              motion=None, start: str | None = None,
              log_rate: float | None = None,
              gimbal: str | GimbalModel | None = None,
              bodies: dict[str, np.ndarray] | None = None) -> RunSpec:
        """Resolve ``config`` plus overrides (None: the config's value) and check them.

        ``motion``: when given, it must cover the duration (a log must be long enough).
        ``log_rate`` [Hz]: log this many rows a second instead of every ``log_every``-th
        step (its period a whole number of steps; the key it is checked under is
        ``simulation.log_rate``, which the command line's ``--log-rate`` sets).
        ``gimbal``: see the module docstring; None flies the ``paper`` preset.
        ``bodies``: the gimbal's body parameters for this run, in place of its file's
        (a sweep's drawn bodies, checked as a gimbal file's). Each array is sized as
        ``body_parameters()``'s.
        Raises :class:`SettingError` naming the setting, or the motion's UserError.
        """
        if not is_controller(controller):
            raise SettingError("controller", f"must be one of {', '.join(BUILTIN_NAMES)} or a "
                               f"law loaded from its file, got {controller!r}")
        model = gimbal_model(gimbal)
        config = config if config is not None else default_config(model)
        sim = config.simulation
        step_s = _positive_seconds("simulation.step", sim.step if step is None else step)
        duration_s = _positive_seconds("simulation.duration",
                                       sim.duration if duration is None else duration)
        plant = sim.plant if plant is None else plant
        if plant not in PLANTS:
            raise SettingError("simulation.plant", f"must be one of {', '.join(PLANTS)}, "
                               f"got {plant!r}")
        if plant != "full" and not model.simplified_applies:
            raise SettingError("simulation.plant", f"{plant!r} is the paper's Eq. 12, for the "
                               f"paper's chain of balanced, principal bodies, not {model.name} "
                               f"(use full)")
        _check_joints(config, controller, model)
        bodies = model.body_parameters(config.gimbal) if bodies is None else \
            _checked_bodies(bodies, model)
        if step_s > duration_s:
            if duration is not None and step is None:  # the duration is what was asked for
                raise SettingError("simulation.duration", f"({duration_s:g} s) is shorter than "
                                   f"one step ({step_s:g} s)")
            raise SettingError("simulation.step", f"({step_s:g} s) is longer than the duration "
                               f"({duration_s:g} s)")
        n_steps = int(round(duration_s / step_s))
        if n_steps > MAX_STEPS:
            raise SettingError("simulation.duration", f"({duration_s:g} s) is {n_steps:.3g} steps "
                               f"of {step_s:g} s, more than {MAX_STEPS:.0e}")
        if motion is not None:
            require_duration(motion, duration_s)
        if log_rate is not None:
            log_every = _rate_steps("simulation.log_rate", log_rate, step_s, n_steps)
        if log_every is None and sim.log_every > n_steps:  # the duration is the problem
            raise SettingError("simulation.duration", f"({duration_s:g} s) is too short to log "
                               f"twice: at least simulation.log_every x step = "
                               f"{sim.log_every * step_s:g} s")
        log_every = _steps("simulation.log_every", sim.log_every if log_every is None
                           else log_every, n_steps)
        rate = sim.controller_rate if controller_rate is None else controller_rate
        rate, sample_every = _sampling(controller, rate, step_s, n_steps)
        start = sim.start if start is None else start
        if start not in STARTS:
            raise SettingError("simulation.start", f"must be one of {', '.join(STARTS)}, "
                               f"got {start!r}")
        options = options if options is not None else loop_options(config)
        n = model.n
        if len(options.torque_limit) != n:
            raise SettingError("simulation.torque_limit", f"needs {n} values (one per joint), "
                               f"got {len(options.torque_limit)}")
        return cls(controller=controller, plant=plant, step=step_s, duration=duration_s,
                   n_steps=n_steps, log_every=log_every, controller_rate=rate,
                   sample_every=sample_every, options=options,
                   gimbal=config.gimbal, law_params=config.params_of(controller), start=start,
                   gimbal_model=model, bodies=bodies)


def _checked_bodies(bodies: dict[str, Any], model: GimbalModel) -> dict[str, np.ndarray]:
    """A run's own bodies, as float arrays shaped like the gimbal's, with its own plant
    parameters where it has them (``plant_elements.plant_parameters``: a sweep's drawn
    gimbal); a caller's mistake otherwise: ValueError."""
    from .plant_elements import plant_parameters

    body = model.description.parameters()
    wanted = {**body, **{name: np.asarray(value, float)
                         for name, value in plant_parameters(model.description).items()}}
    body_names = set(body)
    if not body_names <= set(bodies) <= set(wanted):
        raise ValueError(f"bodies needs {', '.join(body_names)} (and may have the plant's "
                         f"{', '.join(set(wanted) - body_names) or 'none'}), got "
                         f"{', '.join(bodies)}")
    wanted = {name: wanted[name] for name in bodies}
    out = {name: np.asarray(bodies[name], dtype=float).reshape(-1) for name in wanted}
    for name, value in out.items():
        if value.size != wanted[name].size:
            raise ValueError(f"bodies[{name!r}] needs {wanted[name].size} values, got {value.size}")
    return out


def _check_joints(config: Config, controller: str, model: GimbalModel) -> None:
    """The config must be made for the gimbal that flies (its joints, its defaults)."""
    wanted = "paper" if model.is_paper else model.key
    if config.defaults_for == wanted:
        return
    # A library caller's mix-up (the command line always loads the config for its gimbal).
    if model.is_paper:
        raise UserError(f"the {controller} settings were made for another gimbal's joints; the "
                        "paper's gimbal flies with the paper's (config.default_config())")
    raise UserError(f"the {controller} settings must be made for the gimbal {model.name} (its "
                    f"{model.n} joints {', '.join(model.joints)} and their default gains): "
                    f"config.default_config(gimbal) or load_config(path, gimbal=gimbal)")


def loop_options(config: Config) -> LoopOptions:
    """Torque limits and friction smoothing of the [simulation] settings."""
    sim = config.simulation
    return LoopOptions(torque_limit=tuple(float(v) for v in sim.torque_limit),
                       friction_smoothing=float(sim.friction_smoothing))


def _number(key: str, value: Any) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float, np.integer, np.floating)):
        raise SettingError(key, f"must be a number, got {value!r}")
    try:
        return float(value)
    except OverflowError:  # an integer beyond any float
        raise SettingError(key, "is too large") from None


def _positive_seconds(key: str, value: Any) -> float:
    seconds = _number(key, value)
    if not (math.isfinite(seconds) and seconds > 0):
        raise SettingError(key, f"must be a positive number of seconds, got {value!r}")
    return seconds


def _steps(key: str, value: Any, n_steps: int) -> int:
    """A whole number of steps, at least 1 and at most the run's."""
    if isinstance(value, bool) or int(value) != value:
        raise SettingError(key, f"must be a whole number of steps, got {value!r}")
    value = int(value)
    if not 1 <= value <= max(n_steps, 1):
        raise SettingError(key, f"must be between 1 and the run's {n_steps} steps, got {value}")
    return value


def _rate_steps(key: str, rate: Any, step: float, n_steps: int) -> int:
    """Steps per period of a rate [Hz] that must be a whole number of steps, >= 1."""
    rate = _number(key, rate)
    if not (math.isfinite(rate) and rate > 0):
        raise SettingError(key, f"must be a positive rate [Hz], got {rate:g}")
    return sample_steps(key, rate, step, n_steps)


def sample_steps(key: str, rate: Any, step: float, n_steps: int | None = None, *,
                 zero: str = "continuous") -> int:
    """Integrator steps per controller sample, for a controller sampled at ``rate``.

    The one place that turns a sample rate into a whole number of steps: the closed
    loop's ``simulation.controller_rate`` and the hardware loop's ``hardware.sample_rate``.

    Parameters
    ----------
    key : the setting's config key, which every error names.
    rate : the sample rate [Hz]; 0 gives a period of one step (``zero`` says what that
        means to the caller).
    step : the integrator step [s], positive.
    n_steps : the run's steps: a rate that samples less than once in them is refused;
        None: any period up to ``MAX_STEPS`` steps.
    zero : what a rate of 0 means, for the message ("continuous", "every step").

    Returns
    -------
    int
        The period in steps, >= 1: 1 / (rate step) rounded, which must be whole to
        ``SAMPLE_PERIOD_RTOL``.

    Raises
    ------
    SettingError
        Naming ``key``: not a number, negative, or a period that is not whole steps or
        is longer than the run.
    """
    rate = _number(key, rate)
    if not (math.isfinite(rate) and rate >= 0):
        raise SettingError(key, f"must be >= 0 Hz (0: {zero}), got {rate:g}")
    if rate == 0:
        return 1
    period_steps = rate * step
    ratio = 1.0 / period_steps if period_steps > 0 else math.inf  # a rate below 1e-308
    if n_steps is None:
        if not ratio <= MAX_STEPS:
            raise SettingError(key, f"({rate:g} Hz) samples less than once in {MAX_STEPS:.0e} "
                               f"steps of {step:g} s")
    elif not ratio <= n_steps:
        raise SettingError(key, f"({rate:g} Hz) samples less than once in the run "
                           f"({n_steps} steps of {step:g} s)")
    sample_every = int(round(ratio))
    if sample_every < 1 or abs(ratio - sample_every) > SAMPLE_PERIOD_RTOL * ratio:
        raise SettingError(key, f"({rate:g} Hz): its period must be a whole number of "
                           f"steps of {step:g} s")
    return sample_every


def _sampling(controller: str, rate: Any, step: float, n_steps: int) -> tuple[float, int]:
    """(rate flown [Hz], steps per sample) from the requested controller rate."""
    sample_every = sample_steps("simulation.controller_rate", rate, step, n_steps)
    rate = float(rate)
    if rate == 0:
        if not controller_info(controller).sampled_by_default:
            return 0.0, 1
        # sign(s) is discontinuous: inside one RK4 step the four stages see torques
        # of opposite signs, and the torque the plant integrates is none of them. A
        # digital switching law holds its torque over a sample: hold it over a step.
        return 1.0 / step, 1
    return rate, sample_every
