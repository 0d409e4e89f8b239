"""Closed-loop simulation: a controller against base motion, on the full or simplified plant.

``simulate(controller, motion, duration)`` integrates the closed loop of
``closed_loop.ClosedLoop`` with fixed-step RK4 (default h = 1e-4 s; see
``closed_loop`` for why 1e-3 s diverges), in the compiled C driver when a C
compiler is there and in CasADi's virtual machine otherwise (with a warning).
The run goes in chunks of about a second of simulated time, so that memory stays
bounded and progress can be reported.

``simulate(..., gimbal=G)`` flies any gimbal (a preset or a file) through its
own functions; without it, the paper's functions. The base motion the driver
receives is [w, dw, specific_force] at every half step (``closed_loop.MOTION_SIZE``),
the specific force from the motion (with the gimbal's gravity) or, for a motion
of rates only, gravity through the attitude integrated from the rates.
"""
from __future__ import annotations

import json
import platform
import warnings
from dataclasses import dataclass, field
from pathlib import Path
from typing import Callable

import casadi as ca
import numpy as np

from . import __version__
from .closed_loop import DW_SLICE, MOTION_SIZE, SPECIFIC_FORCE_SLICE, W_SLICE, ClosedLoop
from .compiled import CasadiBackend, CompiledBackend, CompileError, build, stats_size
from .errors import SimulationDiverged, UserError
from .files import atomic_write, json_safe
from .gimbal_model import GimbalModel
from .params import AXES
from .reference import initial_reference
from .run_spec import LoopOptions, RunSpec

#: Names of the per-interval torque statistics in Result.extras, in the driver's order.
TORQUE_STAT_NAMES = ("tau_step_mean", "tau_step_ms", "tau_step_peak", "tau_step_tv")
#: Per-joint arrays of a Result (CSV columns named by joint); the base's are x, y, z.
_BASE_VECTORS = ("specific_force",)
_LOOPS: dict[tuple, ClosedLoop] = {}
_BACKENDS: dict[tuple, object] = {}


def closed_loop(controller: str, plant: str, sampled: bool = False,
                gimbal: GimbalModel | None = None) -> ClosedLoop:
    """The loop of ``controller`` (built once per process): the paper's functions, or
    ``gimbal``'s."""
    key = (controller, plant, sampled, None if gimbal is None else gimbal.key)
    if key not in _LOOPS:
        _LOOPS[key] = ClosedLoop(controller, plant, sampled, gimbal)
    return _LOOPS[key]


def backend_for(controller: str, plant: str, backend: str = "auto",
                notify: Callable[[str], None] | None = None, sampled: bool = False,
                gimbal: GimbalModel | None = None):
    """The compiled backend (built or taken from the cache), else CasADi's."""
    if backend not in ("auto", "compiled", "casadi"):
        raise ValueError(f"unknown backend {backend!r}")
    key = (controller, plant, sampled, backend, None if gimbal is None else gimbal.key)
    if key in _BACKENDS:
        return _BACKENDS[key]
    loop = closed_loop(controller, plant, sampled, gimbal)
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
    """A logged closed-loop run. Arrays have time along the first axis.

    Per-joint arrays have one column per joint, in state order, named by
    ``joints`` (the paper's [roll, pitch, yaw] on its gimbal); below, J joints.
    t [s]; q, q_ref [rad]; dq, dq_ref [rad/s]; e = q - q_ref [rad]; de [rad/s];
    tau: controller torque [N m]; w, dw: base rates in B [rad/s], [rad/s^2];
    specific_force: a_O - g at O in B [m/s^2] (n, 3), None when the loop does not use
    it (the paper's functions, a balanced gimbal: none of their terms depends on it);
    states: the controller's ("sigma" (n, J), "f" (n, J, J); or "integral" (n, J));
    extras: "ddq_ref" (n, J) and, for the sliding-mode laws, "s" and "u_f" (n, J);
    and the statistics of the torque that every integration step applied (not only
    the logged ones), over the steps from each logged row to the next (NaN on the
    last row): "tau_step_mean", "tau_step_ms" (mean square), "tau_step_peak" (max
    |tau|) [N m, N^2 m^2], and "tau_step_tv" (total variation) [N m], each (n, J).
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
    specific_force: np.ndarray | None = None
    joints: tuple[str, ...] = AXES

    ARRAYS = ("t", "q", "dq", "q_ref", "dq_ref", "e", "de", "tau", "w", "dw", "specific_force")

    def arrays(self) -> dict[str, np.ndarray]:
        out = {name: getattr(self, name) for name in self.ARRAYS
               if getattr(self, name) is not None}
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
        metadata = json.dumps(json_safe(self.metadata))

        def write(tmp: Path) -> None:
            if suffix == ".npz":
                with tmp.open("wb") as handle:  # a handle: savez would append .npz to a name
                    np.savez_compressed(handle, metadata=np.array(metadata), **self.arrays())
                return
            header, columns = _csv_columns(self.arrays(), self.joints)
            with tmp.open("w", encoding="utf-8") as handle:
                handle.write("# " + metadata + "\n")
                np.savetxt(handle, np.column_stack(columns), delimiter=",", header=header,
                           comments="", fmt="%.10g")

        atomic_write(path, write)
        return path


def _csv_columns(arrays: dict[str, np.ndarray],
                 joints: tuple[str, ...] = AXES) -> tuple[str, list[np.ndarray]]:
    """Header and columns: per-joint arrays ``q_<joint>``; the base's rates keep the
    paper's labels (``w_roll``: p, the base's roll rate), its specific force x, y, z."""
    names, columns = [], []
    for name, value in arrays.items():
        if value.ndim == 1:
            names.append(name)
            columns.append(value)
        elif value.ndim == 2:
            if name in _BASE_VECTORS:
                labels = ("x", "y", "z")
            elif name in ("w", "dw"):
                labels = AXES
            else:
                labels = joints if value.shape[1] == len(joints) else range(value.shape[1])
            for k, label in enumerate(labels):
                names.append(f"{name}_{label}")
                columns.append(value[:, k])
        else:
            for i in range(value.shape[1]):
                for j in range(value.shape[2]):
                    names.append(f"{name}_{i}{j}")
                    columns.append(value[:, i, j])
    return ",".join(names), columns


def simulate(controller: str, motion, duration: float | None = None, config=None, *,
             step: float | None = None, log_every: int | None = None, plant: str | None = None,
             progress: Callable[[float, float], None] | None = None, backend: str = "auto",
             options: LoopOptions | None = None, q0=None,
             controller_rate: float | None = None,
             gimbal: str | GimbalModel | None = None) -> Result:
    """Fly ``controller`` ("afsmc", "pid", "smc") against ``motion`` for ``duration`` [s].

    Parameters
    ----------
    motion : object with ``rates(t) -> (w, dw)``, arrays (n, 3) in B [rad/s], [rad/s^2],
        optionally ``end_time`` [s], ``describe() -> dict`` and
        ``specific_force(t, gravity)`` (see ``motion.Motion``).
    duration, step, log_every, plant, controller_rate : override the config's
        [simulation] settings (None: the config's). ``controller_rate`` [Hz] samples
        the controller with zero-order hold (its period a whole number of steps); 0
        is continuous, except for smc, whose discontinuous law is then sampled at 1/step.
    config : a ``config.Config`` (gimbal, controller parameters, simulation settings),
        or None for the defaults (the paper's values, or ``gimbal``'s defaults).
    gimbal : a preset's name, a gimbal file or a ``GimbalModel``: fly its functions
        (the config made for it, see ``run_spec``); None: the paper's functions.
    progress : called as ``progress(simulated_s, total_s)`` after each chunk.
    backend : "auto" (compiled C, else CasADi with a warning), "compiled" or "casadi".
    options : torque limits and smooth friction (``LoopOptions``); None: the config's.
    q0 : relative angles [rad] that point the camera at its target at t = 0; the
        plant starts there at rest. Default: the camera level on the horizon along
        the base's heading (``reference.initial_reference``,
        ``GimbalModel.initial_reference``), zeros for a motion without attitude
        (a log of rates).

    Raises ``run_spec.SettingError`` (a ``UserError``) for settings that cannot be
    flown, ``SimulationDiverged`` when the state becomes non-finite.
    """
    spec = RunSpec.build(controller, config, duration=duration, step=step, log_every=log_every,
                         plant=plant, controller_rate=controller_rate, options=options,
                         motion=motion, gimbal=gimbal)
    return fly(spec, motion, progress=progress, backend=backend, q0=q0)


def fly(spec: RunSpec, motion, *, progress: Callable[[float, float], None] | None = None,
        backend: str = "auto", q0=None) -> Result:
    """Fly a validated run: chunks of steps through the backend, then the logged result."""
    from .motion import with_specific_force

    model = spec.gimbal_model
    loop = closed_loop(spec.controller, spec.plant, spec.sampled, model)
    runner = backend_for(spec.controller, spec.plant, backend, getattr(progress, "note", None),
                         spec.sampled, model)
    p = loop.parameter_vector(spec.gimbal, spec.law_params, spec.options, spec.sample_time)
    if q0 is None:
        q0 = initial_reference(motion) if model is None else model.initial_reference(motion)
    q0 = np.asarray(q0, dtype=float)
    if q0.shape != (loop.n,):
        raise UserError(f"q0 needs {loop.n} angles (one per joint), got {q0.size}")
    gravity = None
    if loop.uses_specific_force:
        motion = with_specific_force(motion)
        gravity = model.gravity
    x = loop.initial_state(q0, spec.law_params)
    log = _RunLog()
    tau_prev = np.full(loop.n, np.nan)  # the last step's torque, for the total variation
    for done, n in _chunks(spec):
        times = (done + 0.5 * np.arange(2 * n + 1)) * spec.step
        motion_grid = motion_grid_at(motion, times, gravity)
        chunk = runner.run(x, motion_grid, spec.step, p, n, spec.log_every, done,
                           spec.sample_every, tau_prev)
        log.add(chunk.states, chunk.outputs, chunk.torque_stats,
                motion_grid[0:2 * n:2][(np.arange(n) + done) % spec.log_every == 0])
        if chunk.diverged_at is not None:
            raise _diverged(loop, chunk.x, done + chunk.diverged_at, spec)
        x = chunk.x
        if progress is not None:
            progress((done + n) * spec.step, spec.n_steps * spec.step)
    if spec.n_steps % spec.log_every == 0:  # log the final state too
        m_end = motion_grid_at(motion, np.array([spec.n_steps * spec.step]), gravity)[0]
        if spec.sampled and spec.n_steps % spec.sample_every == 0:  # a sample falls on it
            x = np.array(loop.sample(x, m_end, p)).ravel()
        log.add(x[None, :], np.array(loop.output(x, m_end, p)).reshape(1, -1),
                np.full((1, stats_size(loop.n)), np.nan),
                m_end[None, :])  # no step follows the last state
    return _result(loop, log, spec, _metadata(loop, runner, motion, spec, q0))


#: Steps per chunk (rounded to a multiple of log_every): ~2 s of simulated time.
CHUNK_STEPS = 20000


def _chunks(spec: RunSpec):
    """(first step, number of steps) of each chunk; a chunk is a whole number of logs."""
    size = max(spec.log_every, CHUNK_STEPS // spec.log_every * spec.log_every)
    for done in range(0, spec.n_steps, size):
        yield done, min(size, spec.n_steps - done)


def motion_grid_at(motion, times: np.ndarray, gravity: float | None = None) -> np.ndarray:
    """The base motion [w, dw, specific_force] at ``times``, shape (n, MOTION_SIZE), checked
    finite. With ``gravity`` [m/s^2] the motion must give ``specific_force``
    (``motion.with_specific_force``); without it (a loop that does not use the specific
    force) those columns are 0."""
    grid = np.zeros((len(times), MOTION_SIZE))
    if gravity is not None:  # first: a boat evaluates both at once and keeps the rates
        grid[:, SPECIFIC_FORCE_SLICE] = motion.specific_force(times, gravity)
    grid[:, W_SLICE], grid[:, DW_SLICE] = motion.rates(times)
    if not np.all(np.isfinite(grid[:, :DW_SLICE.stop])):
        raise UserError("the base motion has non-finite rates")
    if not np.all(np.isfinite(grid)):
        raise UserError("the base motion has a non-finite specific force (accelerometer)")
    return grid


class _RunLog:
    """The logged rows of every chunk, stacked at the end."""

    def __init__(self):
        self.states, self.outputs, self.stats, self.motion = [], [], [], []

    def add(self, states, outputs, stats, motion) -> None:
        self.states.append(states)
        self.outputs.append(outputs)
        self.stats.append(stats)
        self.motion.append(motion)


def _diverged(loop: ClosedLoop, x_bad: np.ndarray, step_index: int,
              spec: RunSpec) -> SimulationDiverged:
    h, controller_rate = spec.step, spec.controller_rate
    bad = []
    for name, value in loop.state.split(x_bad).items():
        value = np.asarray(value)
        for k in np.flatnonzero(~np.isfinite(value)):
            bad.append(f"{name}[{loop.joints[k]}]" if value.size == loop.n else f"{name}[{k}]")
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


def _result(loop: ClosedLoop, log: _RunLog, spec: RunSpec, metadata: dict) -> Result:
    x_log, y_log = np.vstack(log.states), np.vstack(log.outputs)
    m_log, stat_log = np.vstack(log.motion), np.vstack(log.stats)
    xs = loop.state.unpack_log(x_log)
    ys = loop.outputs.unpack_log(y_log)
    n = len(x_log)
    t = np.arange(n) * spec.step * spec.log_every
    states = {k: v for k, v in xs.items() if k not in ("q", "dq", "q_ref", "tau_held")}
    extras = {k: v for k, v in ys.items() if k not in ("tau", "dq_ref")}
    n_joints = loop.n
    for k, name in enumerate(TORQUE_STAT_NAMES):
        extras[name] = stat_log[:, n_joints * k:n_joints * (k + 1)]
    return Result(
        t=t, q=xs["q"], dq=xs["dq"], q_ref=xs["q_ref"], dq_ref=ys["dq_ref"],
        e=xs["q"] - xs["q_ref"], de=xs["dq"] - ys["dq_ref"], tau=ys["tau"],
        w=m_log[:, W_SLICE], dw=m_log[:, DW_SLICE], states=states, extras=extras,
        metadata=metadata, joints=loop.joints,
        specific_force=m_log[:, SPECIFIC_FORCE_SLICE] if loop.uses_specific_force else None)


def _gimbal_metadata(loop: ClosedLoop, gimbal) -> dict:
    """The paper's inertias and friction on its functions; a gimbal's identity and bodies."""
    if loop.gimbal is None:
        return {k: json_safe(getattr(gimbal, k)) for k in ("inertia", "viscous", "coulomb")}
    bodies = loop.gimbal.body_parameters(gimbal)
    return {**loop.gimbal.describe(), **{k: json_safe(v) for k, v in bodies.items()}}


def _metadata(loop: ClosedLoop, runner, motion, spec: RunSpec, q0: np.ndarray) -> dict:
    describe = getattr(motion, "describe", None)
    gimbal, law_params, options = spec.gimbal, spec.law_params, spec.options
    return {
        "controller": loop.controller,
        "plant": loop.plant,
        "controller_rate_hz": spec.controller_rate if loop.sampled else "continuous",
        "backend": runner.name,
        "step_s": spec.step,
        "log_every": spec.log_every,
        "duration_s": spec.duration,
        "q0": q0.tolist(),
        "motion": describe() if callable(describe) else {"name": getattr(motion, "name", "?")},
        "gimbal": _gimbal_metadata(loop, gimbal),
        "joints": list(loop.joints),
        "controller_params": {k: json_safe(v) for k, v in vars(law_params).items()},
        "options": {k: json_safe(v) for k, v in vars(options).items()},
        "versions": {"isp_codegen": __version__, "casadi": ca.__version__,
                     "numpy": np.__version__, "python": platform.python_version()},
    }
