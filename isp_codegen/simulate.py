"""Closed-loop simulation: a controller against base motion, on the full or simplified plant.

``simulate(controller, motion, duration)`` integrates the closed loop of
``closed_loop.ClosedLoop`` with fixed-step RK4 (default h = 1e-4 s; see
``closed_loop`` for why 1e-3 s diverges), in the compiled C driver when a C
compiler is there and in CasADi's virtual machine otherwise (with a warning).
The run goes in chunks of about a second of simulated time, so that memory stays
bounded and progress can be reported.
"""
from __future__ import annotations

import json
import os
import platform
import tempfile
import warnings
from dataclasses import dataclass, field
from pathlib import Path
from typing import Callable

import casadi as ca
import numpy as np

from . import __version__, model
from .analysis.stability import check_step
from .closed_loop import CONTROLLERS, MOTION_SIZE, PLANTS, ClosedLoop, LoopOptions
from .compiled import N_STATS, CasadiBackend, CompiledBackend, CompileError, build
from .errors import SimulationDiverged, UserError
from .config import STARTS, Config, SimulationSettings
from .params import AXES
from .reference import initial_reference

#: Names of the per-interval torque statistics in Result.extras, in the driver's order.
TORQUE_STAT_NAMES = ("tau_step_mean", "tau_step_ms", "tau_step_peak", "tau_step_tv")
#: Steps per chunk (rounded to a multiple of log_every): ~2 s of simulated time.
CHUNK_STEPS = 20000

_LOOPS: dict[tuple[str, str, bool], ClosedLoop] = {}
_BACKENDS: dict[tuple[str, str, bool, str], object] = {}


def closed_loop(controller: str, plant: str, sampled: bool = False) -> ClosedLoop:
    key = (controller, plant, sampled)
    if key not in _LOOPS:
        _LOOPS[key] = ClosedLoop(controller, plant, sampled)
    return _LOOPS[key]


def backend_for(controller: str, plant: str, backend: str = "auto",
                notify: Callable[[str], None] | None = None, sampled: bool = False):
    """The compiled backend (built or taken from the cache), else CasADi's."""
    if backend not in ("auto", "compiled", "casadi"):
        raise ValueError(f"unknown backend {backend!r}")
    key = (controller, plant, sampled, backend)
    if key in _BACKENDS:
        return _BACKENDS[key]
    loop = closed_loop(controller, plant, sampled)
    if backend == "casadi":
        chosen = CasadiBackend(loop)
    else:
        try:
            chosen = CompiledBackend(loop, build(loop, notify=notify))
        except CompileError as exc:
            if backend == "compiled":
                raise
            warnings.warn(f"{exc}; falling back to CasADi's evaluation, which is much slower",
                          RuntimeWarning, stacklevel=2)
            chosen = CasadiBackend(loop)
    _BACKENDS[key] = chosen
    return chosen


@dataclass
class Result:
    """A logged closed-loop run. Arrays have time along the first axis; axes [roll, pitch, yaw].

    t [s]; q, q_ref [rad]; dq, dq_ref [rad/s]; e = q - q_ref [rad]; de [rad/s];
    tau: controller torque [N m]; w, dw: base rates in B [rad/s], [rad/s^2];
    states: the controller's ("sigma" (n, 3), "f" (n, 3, 3); or "integral" (n, 3));
    extras: "ddq_ref" (n, 3) and, for the sliding-mode laws, "s" and "u_f" (n, 3);
    and the statistics of the torque that every integration step applied (not only
    the logged ones), over the steps from each logged row to the next (NaN on the
    last row): "tau_step_mean", "tau_step_ms" (mean square), "tau_step_peak" (max
    |tau|) [N m, N^2 m^2], and "tau_step_tv" (total variation) [N m], each (n, 3).
    Chattering at the step rate would alias in a decimated log; these do not.
    """

    t: np.ndarray
    q: np.ndarray
    dq: np.ndarray
    q_ref: np.ndarray
    dq_ref: np.ndarray
    e: np.ndarray
    de: np.ndarray
    tau: np.ndarray
    w: np.ndarray
    dw: np.ndarray
    states: dict[str, np.ndarray]
    extras: dict[str, np.ndarray]
    metadata: dict = field(default_factory=dict)

    ARRAYS = ("t", "q", "dq", "q_ref", "dq_ref", "e", "de", "tau", "w", "dw")

    def arrays(self) -> dict[str, np.ndarray]:
        out = {name: getattr(self, name) for name in self.ARRAYS}
        out.update(self.states)
        out.update(self.extras)
        return out

    def save(self, path: Path) -> Path:
        """Write .npz (arrays + metadata as JSON) or .csv (one column per component).

        The file is written to a temporary name and moved into place, so a failed
        write never leaves a partial file.
        """
        path = Path(path)
        suffix = path.suffix.lower()
        if suffix not in (".npz", ".csv"):
            raise UserError(f"{path}: output must end in .npz or .csv")
        if not path.parent.exists():
            raise UserError(f"{path}: folder {path.parent} does not exist")
        fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=suffix)
        os.close(fd)
        try:
            if suffix == ".npz":
                np.savez_compressed(tmp, metadata=np.array(json.dumps(self.metadata)),
                                    **self.arrays())
            else:
                header, columns = _csv_columns(self.arrays())
                comment = "# " + json.dumps(self.metadata)
                np.savetxt(tmp, np.column_stack(columns), delimiter=",", header=header,
                           comments="", fmt="%.10g")
                text = Path(tmp).read_text()
                Path(tmp).write_text(comment + "\n" + text)
            os.replace(tmp, path)
        except BaseException:
            Path(tmp).unlink(missing_ok=True)
            raise
        return path


def _csv_columns(arrays: dict[str, np.ndarray]) -> tuple[str, list[np.ndarray]]:
    names, columns = [], []
    for name, value in arrays.items():
        if value.ndim == 1:
            names.append(name)
            columns.append(value)
        elif value.ndim == 2:
            for k in range(value.shape[1]):
                names.append(f"{name}_{AXES[k]}" if value.shape[1] == 3 else f"{name}_{k}")
                columns.append(value[:, k])
        else:
            for i in range(value.shape[1]):
                for j in range(value.shape[2]):
                    names.append(f"{name}_{i}{j}")
                    columns.append(value[:, i, j])
    return ",".join(names), columns


def _loop_options(sim: SimulationSettings) -> LoopOptions:
    """Torque limits and friction smoothing from the [simulation] settings (0: off)."""
    limit = np.asarray(sim.torque_limit, dtype=float)
    return LoopOptions(torque_limit=tuple(np.where(limit > 0, limit, np.inf)),
                       friction_smoothing=float(sim.friction_smoothing))


def simulate(controller: str, motion, duration: float, config=None, *,
             step: float | None = None, log_every: int | None = None, plant: str | None = None,
             progress: Callable[[float, float], None] | None = None, backend: str = "auto",
             options: LoopOptions | None = None, q0=None,
             controller_rate: float | None = None, start: str | None = None) -> Result:
    """Fly ``controller`` ("afsmc", "pid", "smc") against ``motion`` for ``duration`` [s].

    Parameters
    ----------
    motion : object with ``rates(t) -> (w, dw)``, arrays (n, 3) in B [rad/s], [rad/s^2],
        optionally ``end_time`` [s] and ``describe() -> dict``.
    config : a ``config.Config`` (gimbal, controller parameters, simulation settings),
        or None for the paper's values.
    step, log_every, plant : override the config's simulation settings.
    progress : called as ``progress(simulated_s, total_s)`` after each chunk.
    backend : "auto" (compiled C, else CasADi with a warning), "compiled" or "casadi".
    options : torque limits and smooth friction (``LoopOptions``).
    q0 : relative angles [rad] that point the camera at its target at t = 0; the
        plant starts there. Default: the camera level on the horizon along
        the base's heading (``reference.initial_reference``), zeros for a motion
        without attitude (a log of rates).
    start : "reference" (the plant's rates start on the reference's, dq = dq_ref,
        so no start-up kick) or "rest" (dq = 0); None: the config's
        ``[simulation] start``.
    controller_rate : sample the controller at this rate [Hz] with zero-order hold
        (its period must be a whole number of steps); None: the config's; 0:
        continuous, except for smc, whose discontinuous law is then sampled at 1/step.
    """
    if controller not in CONTROLLERS:
        raise UserError(f"unknown controller {controller!r}; choose from {', '.join(CONTROLLERS)}")
    config = config if config is not None else Config()
    gimbal, law_params, sim = config.gimbal, getattr(config, controller), config.simulation
    step = step if step is not None else sim.step
    log_every = log_every if log_every is not None else sim.log_every
    plant = plant or sim.plant
    if plant not in PLANTS:
        raise UserError(f"unknown plant {plant!r}; choose from {', '.join(PLANTS)}")
    if not (np.isfinite(step) and step > 0):
        raise UserError(f"step must be a positive number of seconds, got {step}")
    if not (np.isfinite(duration) and duration > 0):
        raise UserError(f"duration must be a positive number of seconds, got {duration}")
    if int(log_every) != log_every or log_every < 1:
        raise UserError(f"log_every must be a positive integer, got {log_every}")
    log_every = int(log_every)
    end_time = getattr(motion, "end_time", None)
    if end_time is not None and duration > end_time + 1e-9:
        raise UserError(f"duration {duration} s is longer than the motion ({end_time:g} s)")
    n_steps = int(round(duration / step))
    if n_steps < 1:
        raise UserError(f"duration {duration} s is shorter than one step ({step} s)")

    if controller_rate is None:
        controller_rate = sim.controller_rate
    if controller == "smc" and controller_rate == 0:
        # sign(s) is discontinuous: inside one RK4 step the four stages see torques
        # of opposite signs, and the torque the plant integrates is none of them.
        # A digital switching law holds its torque over a sample; hold it over a step.
        controller_rate = 1.0 / step
    sampled = controller_rate > 0
    sample_every = 1
    if sampled:
        ratio = 1.0 / (controller_rate * step)
        sample_every = int(round(ratio))
        if sample_every < 1 or abs(ratio - sample_every) > 1e-6 * ratio:
            raise UserError(f"controller_rate {controller_rate:g} Hz: its period must be a whole "
                            f"number of steps of {step:g} s")
    elif controller_rate < 0 or not np.isfinite(controller_rate):
        raise UserError(f"controller_rate must be >= 0 Hz (0: continuous), got {controller_rate}")

    options = options or _loop_options(sim)
    loop = closed_loop(controller, plant, sampled)
    runner = backend_for(controller, plant, backend, getattr(progress, "note", None), sampled)
    p = loop.parameter_vector(gimbal, law_params, options, sample_every * step)
    q0 = initial_reference(motion) if q0 is None else np.asarray(q0, dtype=float)
    start = start or sim.start
    x = loop.initial_state(q0, law_params, initial_rates(motion, q0, start))
    check_step(controller, plant, gimbal, law_params, options, q0, step,
               sample_every * step if sampled else None)

    chunk = max(log_every, CHUNK_STEPS // log_every * log_every)
    x_logs, y_logs, m_logs, stat_logs = [], [], [], []
    tau_prev = np.full(3, np.nan)  # the last step's torque, for the total variation
    done = 0
    while done < n_steps:
        n = min(chunk, n_steps - done)
        times = (done + 0.5 * np.arange(2 * n + 1)) * step
        w, dw = motion.rates(times)
        motion_grid = np.ascontiguousarray(np.hstack([w, dw]), dtype=np.float64)
        if not np.all(np.isfinite(motion_grid)):
            raise UserError("the base motion has non-finite rates")
        chunk_log = runner.run(x, motion_grid, step, p, n, log_every, done, sample_every,
                               tau_prev)
        x_logs.append(chunk_log.states)
        y_logs.append(chunk_log.outputs)
        stat_logs.append(chunk_log.torque_stats)
        m_logs.append(motion_grid[0:2 * n:2][(np.arange(n) + done) % log_every == 0])
        if chunk_log.diverged_at is not None:
            raise _diverged(loop, chunk_log.x, done + chunk_log.diverged_at, step,
                            controller_rate)
        x = chunk_log.x
        done += n
        if progress is not None:
            progress(done * step, n_steps * step)
    if n_steps % log_every == 0:  # log the final state too
        w, dw = motion.rates(np.array([n_steps * step]))
        m_end = np.hstack([w, dw])[0]
        if sampled and n_steps % sample_every == 0:  # a sample falls on the last instant
            x = np.array(loop.sample(x, m_end, p)).ravel()
        x_logs.append(x[None, :])
        y_logs.append(np.array(loop.output(x, m_end, p)).reshape(1, -1))
        m_logs.append(m_end[None, :])
        stat_logs.append(np.full((1, N_STATS), np.nan))  # no step follows the last state
    return _result(loop, np.vstack(x_logs), np.vstack(y_logs), np.vstack(m_logs),
                   np.vstack(stat_logs), step,
                   log_every, _metadata(loop, runner, motion, gimbal, law_params, options,
                                        step, log_every, duration, q0, controller_rate,
                                        start))


def initial_rates(motion, q0: np.ndarray, start: str) -> np.ndarray:
    """The plant's joint rates at t = 0 [rad/s]: the reference's for "reference", else zero.

    The reference's rates are the generated ``los_rates`` at q0 and the base
    motion at t = 0: those that keep the camera inertially still.
    """
    if start == "rest":
        return np.zeros_like(q0)
    if start != "reference":
        raise UserError(f"start must be one of {', '.join(STARTS)}, got {start!r}")
    w, dw = motion.rates(np.zeros(1))
    return np.array(model.load("los_rates")(q=q0, w=w[0], dw=dw[0])["dq"], dtype=float).ravel()


def _diverged(loop: ClosedLoop, x_bad: np.ndarray, step_index: int, h: float,
              controller_rate: float) -> SimulationDiverged:
    bad = []
    for name, value in loop.state.split(x_bad).items():
        value = np.asarray(value)
        for k in np.flatnonzero(~np.isfinite(value)):
            bad.append(f"{name}[{AXES[k]}]" if value.size == 3 else f"{name}[{k}]")
    t = (step_index + 1) * h
    where = (f"the simulation diverged at t = {t:.6g} s (step {step_index + 1}): "
             f"{', '.join(bad[:6])} became non-finite; ")
    if loop.sampled:
        return SimulationDiverged(
            where + f"the controller sampled at {controller_rate:g} Hz is too slow for this "
            f"loop (its fast poles need a period well below I/kd), raise the controller rate")
    return SimulationDiverged(
        where + f"the step h = {h:g} s is too large for this closed loop, use a smaller one "
        f"(e.g. --step {h / 10:g})")


def _result(loop, x_log, y_log, m_log, stat_log, step, log_every, metadata) -> Result:
    xs = loop.state.unpack_log(x_log)
    ys = loop.outputs.unpack_log(y_log)
    n = len(x_log)
    t = np.arange(n) * step * log_every
    states = {k: v for k, v in xs.items() if k not in ("q", "dq", "q_ref", "tau_held")}
    extras = {k: v for k, v in ys.items() if k not in ("tau", "dq_ref")}
    for k, name in enumerate(TORQUE_STAT_NAMES):
        extras[name] = stat_log[:, 3 * k:3 * k + 3]
    return Result(
        t=t, q=xs["q"], dq=xs["dq"], q_ref=xs["q_ref"], dq_ref=ys["dq_ref"],
        e=xs["q"] - xs["q_ref"], de=xs["dq"] - ys["dq_ref"], tau=ys["tau"],
        w=m_log[:, :3], dw=m_log[:, 3:], states=states, extras=extras, metadata=metadata)


def _plain(value):
    """JSON-able: arrays to lists, and inf (no torque limit) to the string "inf"."""
    if isinstance(value, (np.ndarray, tuple, list)):
        return [_plain(v) for v in np.asarray(value, dtype=float).ravel()] \
            if np.asarray(value).dtype.kind == "f" else np.asarray(value).tolist()
    if isinstance(value, (float, np.floating)):
        return float(value) if np.isfinite(value) else str(float(value))
    if isinstance(value, np.integer):
        return int(value)
    return value


def _metadata(loop, runner, motion, gimbal, law_params, options, step, log_every, duration, q0,
              controller_rate, start):
    describe = getattr(motion, "describe", None)
    return {
        "controller": loop.controller,
        "plant": loop.plant,
        "controller_rate_hz": controller_rate if loop.sampled else "continuous",
        "backend": runner.name,
        "step_s": step,
        "log_every": log_every,
        "duration_s": duration,
        "q0": q0.tolist(),
        "start": start,
        "motion": describe() if callable(describe) else {"name": getattr(motion, "name", "?")},
        "gimbal": {k: _plain(getattr(gimbal, k)) for k in ("inertia", "viscous", "coulomb")},
        "controller_params": {k: _plain(v) for k, v in vars(law_params).items()},
        "options": {k: _plain(v) for k, v in vars(options).items()},
        "versions": {"isp_codegen": __version__, "casadi": ca.__version__,
                     "numpy": np.__version__, "python": platform.python_version()},
    }
