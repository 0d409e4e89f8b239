"""Closed-loop simulation: a controller against base motion, on the full or simplified plant.

``simulate(controller, motion, duration)`` integrates the closed loop of
``closed_loop.ClosedLoop`` with fixed-step RK4 (default h = 1e-4 s; see
``closed_loop`` for why 1e-3 s diverges), in the compiled C driver when a C
compiler is there and in CasADi's virtual machine otherwise (with a warning).
The run goes in chunks of about two seconds of simulated time, so that memory
stays bounded and progress can be reported. The base motion is sampled once per
chunk at its own bandwidth and interpolated where the loop runs
(``motion.knots``): the motion costs a small part of a step, whatever it is.

``simulate(..., gimbal=G)`` flies any gimbal (a preset or a file) through its
own functions; without it, the ``paper`` preset. The base motion at one instant
is [w, dw, specific_force] (``closed_loop.MOTION_SIZE``); a loop that uses the
specific force (an unbalanced gimbal's) gets it from the motion (with the
gimbal's gravity) or, for a motion of rates only, as gravity through the
attitude integrated from the rates, in knots at every half step.
"""
from __future__ import annotations

import json
import platform
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

import casadi as ca
import numpy as np

from .. import __version__
from ..analysis.stability import check_step, limit_note
from ..errors import SimulationDiverged, UserError, handling
from ..files import atomic_write, json_safe, write_text_atomic
from ..folders import cache_dir
from ..gimbal.gimbal_model import GimbalModel, gimbal_model
from ..motion.knots import describe_knots, interpolate, motion_knots
from ..params import AXES
from ..results.record import generated_stamp
from .closed_loop import DW_SLICE, MOTION_SIZE, SPECIFIC_FORCE_SLICE, W_SLICE, ClosedLoop
from .compiled import stats_size
from .loops import backend_for, closed_loop
from .run_spec import LoopOptions, RunSpec

#: Names of the per-interval torque statistics in Result.extras, in the driver's order.
TORQUE_STAT_NAMES = ("tau_step_mean", "tau_step_ms", "tau_step_peak", "tau_step_tv")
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

    def decimated(self, every: int) -> Result:
        """Every ``every``-th logged row, the per-step torque statistics re-aggregated.

        Row j of the result is row j * every of this one; its ``tau_step_*`` cover
        the steps up to row (j + 1) * every, as if the run had logged that often:
        the mean and mean square are averaged over the rows' equal intervals, the
        peak is their largest and the total variation their sum.
        """
        every = int(every)
        if every <= 1:
            return self
        rows = np.arange(0, len(self.t), every)
        take = {name: (None if getattr(self, name) is None else getattr(self, name)[rows])
                for name in self.ARRAYS}
        extras = {name: (_aggregate(value, every, name) if name in TORQUE_STAT_NAMES
                         else value[rows]) for name, value in self.extras.items()}
        return Result(**take, states={k: v[rows] for k, v in self.states.items()},
                      extras=extras, metadata=dict(self.metadata), joints=self.joints)

    def save(self, path: Path, log_rate: float | None = None) -> Path:
        """Write .npz (arrays + metadata as JSON) or .csv (one column per component).

        A .csv holds one header line of column names that say what each is and its
        unit (``joint_angle_roll_rad``, ``base_rate_p_rad_s``, ``torque_roll_Nm``),
        then numbers only; its metadata and the meaning of every column go to the
        sidecar ``FILE.csv.json`` (:func:`sidecar_path`). ``log_rate`` [Hz]: keep
        about that many rows a second, at least that many (the log's rows thinned
        by a whole factor, the torque statistics re-aggregated: :meth:`decimated`);
        None keeps every row of a .npz and :data:`DEFAULT_CSV_LOG_RATE` rows a
        second of a .csv.

        Every file is written to a temporary name and moved into place, so a failed
        write never leaves a partial file (nor a CSV without its sidecar).
        """
        path = Path(path)
        suffix = path.suffix.lower()
        if suffix not in (".npz", ".csv"):
            raise UserError(f"{path}: output must end in .npz or .csv")
        if log_rate is None and suffix == ".csv":
            log_rate = DEFAULT_CSV_LOG_RATE
        interval = float(self.t[1] - self.t[0]) if len(self.t) > 1 else 0.0
        every = 1
        if log_rate is not None and interval > 0:
            every = max(1, int(np.floor(1.0 / (log_rate * interval) + 1e-9)))
        result = self.decimated(every)
        metadata = {**self.metadata, "file_row_interval_s": interval * every}
        if suffix == ".npz":
            text = json.dumps(json_safe(metadata))

            def write_npz(tmp: Path) -> None:
                with tmp.open("wb") as handle:  # a handle: savez would append .npz to a name
                    np.savez_compressed(handle, metadata=np.array(text), **result.arrays())

            return atomic_write(path, write_npz)
        columns = csv_columns(result.arrays(), result.joints)
        side = {"file": path.name, "rows": len(result.t), "row_interval_s": interval * every,
                "columns": [{"name": c.name, "unit": c.unit, "description": c.description}
                            for c in columns],
                "metadata": json_safe(metadata)}

        def write_csv(tmp: Path) -> None:
            with tmp.open("w", encoding="utf-8", newline="") as handle:
                np.savetxt(handle, np.column_stack([c.values for c in columns]), delimiter=",",
                           header=",".join(c.name for c in columns), comments="",
                           fmt=CSV_FORMAT)

        atomic_write(path, write_csv)
        try:
            write_text_atomic(sidecar_path(path), json.dumps(side, indent=1, allow_nan=False) + "\n")
        except BaseException:
            path.unlink(missing_ok=True)  # no CSV without its description
            raise
        return path


#: Rows a second of a run's CSV unless asked otherwise [Hz]: well above the sea's
#: band (below 2 Hz); a 10-minute run of afsmc (61 columns) is then 60001 rows of
#: about 725 bytes, some 44 MB (the torque statistics still cover every step).
DEFAULT_CSV_LOG_RATE = 100.0
#: Eight significant digits: a relative 1e-8, finer than the integrator's own error;
#: each further digit would add 61 bytes a row.
CSV_FORMAT = "%.8g"


def sidecar_path(path: Path) -> Path:
    """Where a CSV's metadata goes: ``run.csv`` -> ``run.csv.json``."""
    path = Path(path)
    return path.with_name(path.name + ".json")


def _aggregate(stat: np.ndarray, every: int, name: str) -> np.ndarray:
    """Per-interval torque statistics (n, 3) over groups of ``every`` rows (see decimated)."""
    n, width = stat.shape
    groups = -(-n // every)
    blocks = np.full((groups * every, width), np.nan)
    blocks[:n] = stat
    blocks = blocks.reshape(groups, every, width)
    missing = np.isnan(blocks)   # the last row has no interval after it
    filled = np.where(missing, 0.0, blocks)
    if name == "tau_step_peak":
        out = np.max(np.where(missing, -np.inf, blocks), axis=1)
    elif name == "tau_step_tv":
        out = np.sum(filled, axis=1)
    else:  # mean, mean square: equal intervals, so the mean of the rows' values
        out = np.sum(filled, axis=1) / np.maximum(np.sum(~missing, axis=1), 1)
    out[np.all(missing, axis=1)] = np.nan
    return out


@dataclass(frozen=True)
class CsvColumn:
    """One column of a run's CSV: its name, unit, meaning and values."""

    name: str
    unit: str
    description: str
    values: np.ndarray


#: Result arrays -> (column stem, unit as the name spells it, unit, what it is).
_CSV_MEANING = {
    "t": ("t", "s", "s", "simulated time"),
    "q": ("joint_angle", "rad", "rad", "gimbal joint angle (phi, theta, psi), relative to its parent"),
    "dq": ("joint_rate", "rad_s", "rad/s", "joint angle rate"),
    "q_ref": ("ref_angle", "rad", "rad", "reference joint angle: the line of sight held still"),
    "dq_ref": ("ref_rate", "rad_s", "rad/s", "reference joint rate"),
    "ddq_ref": ("ref_accel", "rad_s2", "rad/s^2", "reference joint acceleration"),
    "e": ("error", "rad", "rad", "tracking error e = q - q_ref"),
    "de": ("error_rate", "rad_s", "rad/s", "tracking error rate de = dq - dq_ref"),
    "tau": ("torque", "Nm", "N m", "control torque on the joint (after its limit)"),
    "w": ("base_rate", "rad_s", "rad/s", "base (boat) body rate about x, y, z of B, in B"),
    "dw": ("base_accel", "rad_s2", "rad/s^2", "base body angular acceleration, in B"),
    "specific_force": ("specific_force", "m_s2", "m/s^2",
                       "specific force a_O - g at the centre O, in B (an accelerometer's reading)"),
    "sigma": ("sigma", "Nms_rad", "N m s/rad", "adaptive gain sigma of the sliding-mode law"),
    "f": ("f", "", "-", "adaptive fuzzy gain matrix f (row joint, column joint)"),
    "integral": ("error_integral", "rad_s", "rad s", "PID integral of the error"),
    "s": ("s", "rad_s", "rad/s", "sliding variable s = de + c e"),
    "u_f": ("u_f", "Nm", "N m", "fuzzy (afsmc) or switching (smc) output"),
    "friction": ("friction_torque", "Nm", "N m",
                 "joint friction torque beside the viscous one (stuck: the holding torque)"),
    "friction_mode": ("friction_mode", "", "-",
                      "stick-slip mode: -1 slipping backward, 0 stuck, +1 slipping forward"),
    "friction_event_t": ("friction_event_time", "s", "s",
                         "instant of the stick-slip joint's last stop, breakaway or reversal"),
    "bristle": ("lugre_bristle", "rad", "rad", "LuGre bristle deflection z"),
    "tau_step_mean": ("torque_step_mean", "Nm", "N m",
                      "mean of every integration step's torque from this row to the next"),
    "tau_step_ms": ("torque_step_ms", "Nm2", "N^2 m^2", "mean square of those steps' torque"),
    "tau_step_peak": ("torque_step_peak", "Nm", "N m", "largest |torque| over those steps"),
    "tau_step_tv": ("torque_step_tv", "Nm", "N m", "total variation of the torque over those steps"),
    # The joints' plant (loop.plant_elements), logged when a joint of the gimbal has one.
    "tau_electric": ("motor_torque", "Nm", "N m", "the motor's torque k_t i (the command, "
                     "through the drive's notch, at a joint without electrics)"),
    "tau_cogging": ("cogging_torque", "Nm", "N m", "cogging torque between rotor and stator"),
    "tau_cable": ("cable_torque", "Nm", "N m", "the cable harness's torque on the body"),
    "tau_joint": ("joint_torque", "Nm", "N m", "what the body receives at its joint from the "
                  "motor side and the harness (its friction apart)"),
    "voltage": ("winding_voltage", "V", "V", "the motor winding's voltage (0 without electrics)"),
}
#: Components that are not joints: the base rates p, q, r about x, y, z of B,
#: and the specific force's x, y, z of B.
_COMPONENTS = {"w": ("p", "q", "r"), "dw": ("p", "q", "r"), "specific_force": ("x", "y", "z")}


def csv_columns(arrays: dict[str, np.ndarray],
                joints: tuple[str, ...] = AXES) -> list[CsvColumn]:
    """The CSV columns of a Result's arrays, named ``<stem>_<component>_<unit>``:
    per-joint arrays by joint (``joint_angle_roll_rad``), the base's rates p, q, r,
    its specific force x, y, z."""
    columns = []
    for name, value in arrays.items():
        stem, unit, unit_text, meaning = _CSV_MEANING.get(name, (name, "", "-", name))
        tail = f"_{unit}" if unit else ""
        if value.ndim == 1:
            columns.append(CsvColumn(f"{stem}{tail}", unit_text, meaning, value))
        elif value.ndim == 2:
            parts = _COMPONENTS.get(name, joints if value.shape[1] == len(joints) else
                                    tuple(str(k) for k in range(value.shape[1])))
            for k, part in enumerate(parts):
                columns.append(CsvColumn(f"{stem}_{part}{tail}", unit_text,
                                         f"{meaning} ({part})", value[:, k]))
        else:
            for i in range(value.shape[1]):
                for j in range(value.shape[2]):
                    a, b = (joints[i], joints[j]) \
                        if value.shape[1:] == (len(joints), len(joints)) else (i, j)
                    columns.append(CsvColumn(f"{stem}_{a}_{b}{tail}", unit_text,
                                             f"{meaning} ({a}, {b})", value[:, i, j]))
    return columns


def simulate(controller: str, motion, duration: float | None = None, config=None, *,
             step: float | None = None, log_every: int | None = None, plant: str | None = None,
             progress: Callable[[float, float], None] | None = None, backend: str = "auto",
             options: LoopOptions | None = None, q0=None,
             controller_rate: float | None = None, start: str | None = None,
             gimbal: str | GimbalModel | None = None, dq0=None) -> Result:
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
        (the config made for it, see ``run_spec``); None: the ``paper`` preset.
    progress : called as ``progress(simulated_s, total_s)`` after each chunk.
    backend : "auto" (compiled C, else CasADi with a warning), "compiled" or "casadi".
    options : torque limits and smooth friction (``LoopOptions``); None: the config's.
    q0 : relative angles [rad] that point the camera at its target at t = 0; the
        plant starts there. Default: the camera level on the horizon along
        the base's heading (``reference.initial_reference``,
        ``GimbalModel.initial_reference``), zeros for a motion without attitude
        (a log of rates).
    start : "reference" (the plant's rates start on the reference's, dq = dq_ref,
        so no start-up kick) or "rest" (dq = 0); None: the config's
        ``[simulation] start``.
    dq0 : the plant's joint rates at t = 0 [rad/s], in place of ``start``'s (a joint
        thrown into a swing, for the friction models' tests).

    Raises ``run_spec.SettingError`` (a ``UserError``) for settings that cannot be
    flown, ``SimulationDiverged`` when the state becomes non-finite.
    """
    spec = RunSpec.build(controller, config, duration=duration, step=step, log_every=log_every,
                         plant=plant, controller_rate=controller_rate, options=options,
                         motion=motion, start=start, gimbal=gimbal)
    return fly(spec, motion, progress=progress, backend=backend, q0=q0, dq0=dq0)


def fly(spec: RunSpec, motion, *, progress: Callable[[float, float], None] | None = None,
        backend: str = "auto", q0=None, dq0=None) -> Result:
    """Fly a validated run: chunks of steps through the backend, then the logged result."""
    model = spec.gimbal_model
    loop = closed_loop(spec.controller, spec.plant, spec.sampled, model)
    with handling(f"building the {spec.controller} closed loop in the compile cache "
                  f"{cache_dir()}"):
        runner = backend_for(spec.controller, spec.plant, backend,
                             getattr(progress, "note", None), spec.sampled, model)
    p = loop.parameter_vector(spec.bodies, spec.law_params, spec.options, spec.sample_time)
    motion, gravity, q0, x = start_of_run(loop, motion, spec.start, q0, spec.law_params, dq0)
    # Warn before a step or sample period the linearized loop says will diverge.
    limits = check_step(spec, q0)
    log = RunLog(spec, loop)
    tau_prev = np.full(loop.n, np.nan)  # the last step's torque, for the total variation
    for done, n in chunks(spec):
        # The motion sampled at its own bandwidth; the driver interpolates it.
        knots = motion_knots(motion, done, n, spec.step, gravity)
        chunk = runner.run(x, knots, spec.step, p, n, spec.log_every, done,
                           spec.sample_every, tau_prev)
        log.add(chunk.states, chunk.outputs, chunk.torque_stats, chunk.motion)
        if chunk.diverged_at is not None:
            raise _diverged(loop, chunk.x, done + chunk.diverged_at, spec, x, limits,
                            chunk.motion)
        x = chunk.x
        if progress is not None:
            progress((done + n) * spec.step, spec.n_steps * spec.step)
    if spec.n_steps % spec.log_every == 0:  # log the final state too
        m_end = interpolate(knots, np.array([spec.n_steps * spec.step]))[0]
        if spec.sampled and spec.n_steps % spec.sample_every == 0:  # a sample falls on it
            x = np.array(loop.sample(x, m_end, p)).ravel()
        log.add(x[None, :], np.array(loop.output(x, m_end, p)).reshape(1, -1),
                np.full((1, stats_size(loop.n)), np.nan),
                m_end[None, :])  # no step follows the last state
    return _result(loop, log, spec, _metadata(loop, runner, motion, spec, q0))


def start_of_run(loop: ClosedLoop, motion, start: str, q0=None, law_params=None, dq0=None):
    """Where a run of ``loop`` starts: (motion, gravity, q0, x0).

    ``motion`` comes back with its specific force when the loop uses it (and
    ``gravity`` [m/s^2] is the gimbal's; else None); ``q0`` [rad] is the given angles
    or the gimbal's initial reference (``GimbalModel.initial_reference``), checked;
    x0 the loop's state there, its rates the reference's or zero (``start``,
    :func:`initial_rates`). The hardware loop starts the same way (``law_params``
    None: its law's states are the embedded C's).
    """
    from ..motion import with_specific_force

    model = loop.gimbal
    q0 = model.initial_reference(motion) if q0 is None else q0
    q0 = np.asarray(q0, dtype=float)
    if q0.shape != (loop.n,):
        raise UserError(f"q0 needs {loop.n} angles (one per joint), got {q0.size}")
    gravity = None
    if loop.uses_specific_force:
        motion = with_specific_force(motion)
        gravity = model.gravity
    rates = initial_rates(motion, q0, start, loop) if dq0 is None \
        else np.asarray(dq0, dtype=float).reshape(loop.n)
    x = loop.initial_state(q0, law_params, rates)
    return motion, gravity, q0, x


def initial_rates(motion, q0: np.ndarray, start: str,
                  loop: ClosedLoop | None = None) -> np.ndarray:
    """The plant's joint rates at t = 0 [rad/s]: the reference's for "reference", else zero.

    The reference's rates are the generated ``los_rates`` of ``loop``'s gimbal (the
    paper preset's without a loop) at q0 and the base motion at t = 0: those that keep the
    camera inertially still.
    """
    if start == "rest":
        return np.zeros_like(q0)
    w, dw = motion.rates(np.zeros(1))
    los_rates = (gimbal_model(None) if loop is None else loop.gimbal).function("los_rates")
    return np.array(los_rates(q=q0, w=w[0], dw=dw[0])["dq"], dtype=float).ravel()


#: Steps per chunk (rounded to a multiple of log_every): ~2 s of simulated time.
CHUNK_STEPS = 20000


def chunks(spec: RunSpec):
    """(first step, number of steps) of each chunk; a chunk is a whole number of logs."""
    size = max(spec.log_every, CHUNK_STEPS // spec.log_every * spec.log_every)
    for done in range(0, spec.n_steps, size):
        yield done, min(size, spec.n_steps - done)


def motion_grid_at(motion, times: np.ndarray, gravity: float | None = None) -> np.ndarray:
    """The base motion [w, dw, specific_force] at ``times``, shape (n, MOTION_SIZE), checked
    finite. With ``gravity`` [m/s^2] the motion must give ``specific_force``
    (``motion.with_specific_force``); without it (a loop that does not use the specific
    force) those columns are 0. A backend takes it as the motion at every half step."""
    grid = np.zeros((len(times), MOTION_SIZE))
    if gravity is not None:  # first: a boat evaluates both at once and keeps the rates
        grid[:, SPECIFIC_FORCE_SLICE] = motion.specific_force(times, gravity)
    grid[:, W_SLICE], grid[:, DW_SLICE] = motion.rates(times)
    if not np.all(np.isfinite(grid[:, :DW_SLICE.stop])):
        raise UserError("the base motion has non-finite rates")
    if not np.all(np.isfinite(grid)):
        raise UserError("the base motion has a non-finite specific force (accelerometer)")
    return grid


class RunLog:
    """The logged rows of the whole run, allocated once: each chunk's rows are copied
    into place, so a run's memory is its log plus one chunk's, never two logs."""

    def __init__(self, spec: RunSpec, loop: ClosedLoop):
        rows = -(-spec.n_steps // spec.log_every) + (spec.n_steps % spec.log_every == 0)
        self.states = np.empty((rows, loop.state.size))
        self.outputs = np.empty((rows, loop.outputs.size))
        self.stats = np.empty((rows, stats_size(loop.n)))
        self.motion = np.empty((rows, MOTION_SIZE))
        self.n = 0

    def add(self, states, outputs, stats, motion) -> None:
        end = self.n + len(states)
        self.states[self.n:end] = states
        self.outputs[self.n:end] = outputs
        self.stats[self.n:end] = stats
        self.motion[self.n:end] = motion
        self.n = end

    def next_rows(self) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """Views of the rows after the last added, (states, outputs, motion, stats), for a
        driver to write into in place; then :meth:`take`."""
        return (self.states[self.n:], self.outputs[self.n:], self.motion[self.n:],
                self.stats[self.n:])

    def take(self, states, outputs, stats, motion) -> None:
        """:meth:`add`, unless the rows were written in place through :meth:`next_rows`
        (``states`` a view of the log's next rows): then only counted."""
        if len(states) and np.shares_memory(states[:1], self.states[self.n:self.n + 1]):
            self.n += len(states)
        else:
            self.add(states, outputs, stats, motion)

    def unpacked(self, loop: ClosedLoop) -> tuple[dict[str, np.ndarray], dict[str, np.ndarray]]:
        """The logged states and outputs, by block, each of shape ``(rows, *block_shape)``."""
        return (loop.state.unpack_log(self.states[:self.n]),
                loop.outputs.unpack_log(self.outputs[:self.n]))

    def result(self, loop: ClosedLoop, spec: RunSpec, metadata: dict,
               xs: dict[str, np.ndarray], ys: dict[str, np.ndarray],
               states: dict[str, np.ndarray], extras: dict[str, np.ndarray]) -> Result:
        """The logged run as a Result: ``xs``, ``ys`` (:meth:`unpacked`), the controller's
        ``states`` and the ``extras`` the caller keeps, the per-step torque statistics
        added to them."""
        m_log, stat_log = self.motion[:self.n], self.stats[:self.n]
        n = loop.n
        extras = {**extras, **{name: stat_log[:, n * k:n * (k + 1)]
                               for k, name in enumerate(TORQUE_STAT_NAMES)}}
        return Result(
            t=np.arange(self.n) * spec.step * spec.log_every, q=xs["q"], dq=xs["dq"],
            q_ref=xs["q_ref"], dq_ref=ys["dq_ref"], e=xs["q"] - xs["q_ref"],
            de=xs["dq"] - ys["dq_ref"], tau=ys["tau"], w=m_log[:, W_SLICE],
            dw=m_log[:, DW_SLICE], states=states, extras=extras, metadata=metadata,
            joints=loop.joints,
            specific_force=m_log[:, SPECIFIC_FORCE_SLICE] if loop.uses_specific_force else None)


#: RK4 is stable on a real pole lambda for h |lambda| below this (its stability interval).
RK4_STABLE_H_LAMBDA = 2.785
#: A zero-order-held derivative feedback K de on an inertia I is stable (to first
#: order) for K T_s / I below this: the discrete pole 1 - K T_s / I inside the unit circle.
ZOH_STABLE_POLE_T = 2.0


def _nice_below(x: float) -> float:
    """The largest of 1, 2, 5 times a power of ten at or below ``x`` (a step to suggest)."""
    power = 10.0 ** np.floor(np.log10(x))
    return float(max(m * power for m in (1.0, 2.0, 5.0) if m * power <= x * (1 + 1e-12)))


def _fastest_pole(loop: ClosedLoop, spec: RunSpec, x_last: np.ndarray):
    """(axis, derivative gain, its name, inertia, pole [rad/s], sigma grown or None) of the
    axis whose derivative feedback over its inertia is fastest, at the state ``x_last``."""
    state = loop.state.split(np.asarray(x_last, dtype=float))
    n = loop.n
    mass = loop.gimbal.mass_matrix(np.asarray(state["q"], dtype=float).ravel(), spec.bodies)
    inertia = np.diag(mass)
    params = spec.law_params
    if loop.written:  # no gain to read: the fastest pole of the loop linearized at x_last
        pole, k = _linearized_pole(loop, spec, x_last)
        return loop.joints[k], pole * inertia[k], "effective rate gain", float(inertia[k]), \
            pole, None
    if not loop.info.sliding:
        gain, name, sigma = np.asarray(params.kd, dtype=float), "kd", None
    else:
        sigma = np.asarray(state["sigma"], dtype=float)
        gain, name = np.asarray(params.a, dtype=float) + sigma, "a + sigma"
        if loop.info.fuzzy:
            # The fuzzy output is linear in s near s = 0 (between a4 and a5): its slope,
            # through f's diagonal, adds to the gain on s. (smc's sign(s) has no slope.)
            bp, out = np.asarray(params.breakpoints), np.asarray(params.outputs)
            slope = (out[:, 3] - out[:, 2]) / (bp[:, 4] - bp[:, 3])
            gain = gain + np.diag(np.asarray(state["f"]).reshape(n, n)) * slope
            name = "a + sigma + f dPhi/ds"
    pole = gain / inertia
    k = int(np.argmax(pole))
    grown = None
    if sigma is not None and sigma[k] > np.asarray(params.sigma0, dtype=float)[k] + 0.1 * params.a[k]:
        grown = float(sigma[k])
    return loop.joints[k], float(gain[k]), name, float(inertia[k]), float(pole[k]), grown


def _linearized_pole(loop: ClosedLoop, spec: RunSpec, x: np.ndarray) -> tuple[float, int]:
    """(|lambda| [rad/s], the joint it moves most) of the fastest eigenvalue of the loop's
    rate linearized at the state x, on a still, level base."""
    xs = ca.SX.sym("x", loop.state.size)
    motion = ca.DM([0.0] * 6 + [0.0, 0.0, -loop.gimbal.gravity])
    p = loop.parameter_vector(spec.bodies, spec.law_params, spec.options, spec.sample_time)
    rate = loop.rhs(xs, motion, p, *([0.0] if loop.hardware else []))[0]
    jacobian = np.array(ca.Function("a", [xs], [ca.jacobian(rate, xs)])(x))
    values, vectors = np.linalg.eig(jacobian)
    k = int(np.argmax(np.abs(values)))
    start, _ = loop.state.offsets["dq"]
    joint = int(np.argmax(np.abs(vectors[start:start + loop.n, k])))
    return float(np.abs(values[k])), joint


def _diverged(loop: ClosedLoop, x_bad: np.ndarray, step_index: int, spec: RunSpec,
              x_before: np.ndarray, limits=None, motion_log: np.ndarray | None = None
              ) -> SimulationDiverged:
    """The error for a run whose state went non-finite, with advice for its controller.

    The advice estimates the loop's fastest pole as the gain on de over the joint's
    inertia (the mass matrix's diagonal), at ``x_before``, the state at the start of
    the chunk that diverged (up to a chunk before the blow-up, whose own states are
    its effect rather than its cause): kd / M_ii for PID, (a + sigma) / M_ii for
    smc, (a + sigma + f_ii dPhi_i/ds) / M_ii for afsmc, whose fuzzy output adds its
    slope at s = 0; sigma is what the adaptation made of it by then. RK4 needs
    h |lambda| < 2.785, a zero-order hold lambda T_s < 2. ``limits``: the largest stable
    step and sample period from the linearized loop (``analysis.stability``), quoted.

    The step is blamed only when that estimate says so (h |lambda| at or above RK4's
    limit); otherwise the message says the step is inside the limit and names what the
    run's own figures show instead (:func:`_inputs_note`): the base motion's peak rate
    and acceleration in the chunk that diverged (``motion_log``, its logged rows), the
    time scale of the motion against the step, the gravity, the smallest inertia.
    """
    h, controller = spec.step, loop.controller
    bad = []
    for name, value in loop.state.split(x_bad).items():
        value = np.asarray(value)
        for k in np.flatnonzero(~np.isfinite(value)):
            bad.append(f"{name}[{loop.joints[k]}]" if value.size == loop.n else f"{name}[{k}]")
    t = (step_index + 1) * h
    where = (f"the simulation diverged at t = {t:.6g} s (step {step_index + 1}): "
             f"{', '.join(bad[:6])} became non-finite; ")
    axis, gain, gain_name, inertia, pole, grown = _fastest_pole(loop, spec, x_before)
    why = (f"{controller}'s {gain_name} = {gain:.3g} N m s/rad on {axis} over its inertia "
           f"{inertia:.3g} kg m^2 puts a pole near {pole:.3g} rad/s")
    adapted = ""
    if grown is not None:
        adapted = (f"; the adaptation had raised sigma[{axis}] to {grown:.3g} (bound it with "
                   f"{controller}.sigma_leak > 0 or a lower {controller}.eta)")
    held_every_step = spec.sample_every == 1
    if loop.sampled and not held_every_step:
        period = spec.sample_time
        fix = "raise the controller rate"
        if pole * period >= ZOH_STABLE_POLE_T:
            lower = {"pid": "pid.kd", "afsmc": "afsmc.a or the slope of afsmc.outputs at s = 0"}
            fallback = f"{controller}.a" if loop.info.sliding else f"the gains of {controller}"
            fix += (f" above {pole / ZOH_STABLE_POLE_T:.3g} Hz or lower "
                    f"{lower.get(controller, fallback)}")
        message = (where + f"the controller sampled at {spec.controller_rate:g} Hz is too slow "
                   f"for this loop: {why}, and a zero-order hold is stable only for pole x "
                   f"T_s < {ZOH_STABLE_POLE_T:g} (here {pole * period:.3g}); {fix}{adapted}"
                   + limit_note(limits, sampled=True))
    elif np.isfinite(pole) and h * pole >= RK4_STABLE_H_LAMBDA:
        suggest = _nice_below(min(h / 10, 0.5 * RK4_STABLE_H_LAMBDA / pole))
        message = (where + f"the step h = {h:g} s is too large for this closed loop: {why} "
                   f"(h |lambda| = {h * pole:.3g}; RK4 is stable below {RK4_STABLE_H_LAMBDA:g}); "
                   f"use a smaller one (e.g. --step {suggest:g}){adapted}"
                   + limit_note(limits, sampled=False))
    else:
        message = (where + f"not the step's stability: {why}, and h |lambda| = "
                   f"{h * pole:.3g} is inside RK4's stable range (below "
                   f"{RK4_STABLE_H_LAMBDA:g}); " + _inputs_note(loop, spec, motion_log)
                   + adapted + limit_note(limits, sampled=False))
    return SimulationDiverged(message, t=t, step=step_index + 1, states=tuple(bad),
                              controller=controller)


#: Beyond these the run's inputs leave any real gimbal's range (and a double's headroom
#: through the dynamics' products): base rates [rad/s] (a gyro's full scale is some 35),
#: base accelerations [rad/s^2], gravity [m/s^2] (Jupiter's is 25).
PLAUSIBLE_BASE_RATE = 1e3
PLAUSIBLE_BASE_ACCELERATION = 1e6
PLAUSIBLE_GRAVITY = 1e3
#: A motion whose rate changes by more than this share of itself within one step is not
#: resolved by it (h times its time scale dw/w).
RESOLVED_SHARE = 0.1


def _inputs_note(loop: ClosedLoop, spec: RunSpec, motion_log: np.ndarray | None) -> str:
    """What in the run's own figures makes it diverge when the step is not the cause."""
    h = spec.step
    w_peak = dw_peak = 0.0
    if motion_log is not None and motion_log.size:
        w = np.abs(np.asarray(motion_log)[:, W_SLICE])
        dw = np.abs(np.asarray(motion_log)[:, DW_SLICE])
        w_peak = float(np.max(np.where(np.isfinite(w), w, np.inf)))
        dw_peak = float(np.max(np.where(np.isfinite(dw), dw, np.inf)))
    gravity = float(loop.gimbal.gravity) if loop.uses_specific_force else 0.0
    moments = [float(v) for key, value in spec.bodies.items() if "inertia" in key
               for v in np.ravel(np.asarray(value, dtype=float))]
    smallest = min((v for v in moments if v > 0), default=None)
    largest = max(moments, default=None)
    figures = (f"base rates up to {w_peak:.3g} rad/s, accelerations up to {dw_peak:.3g} "
               f"rad/s^2" + (f", gravity {gravity:.3g} m/s^2" if gravity else "")
               + ("" if smallest is None else f", inertias {smallest:.3g} to {largest:.3g} "
                  f"kg m^2"))
    if w_peak > PLAUSIBLE_BASE_RATE or dw_peak > PLAUSIBLE_BASE_ACCELERATION:
        cause = "the base motion is beyond any real base's (check the motion or the log)"
    elif gravity > PLAUSIBLE_GRAVITY:
        cause = "the gravity is beyond any real one (check the gimbal's gravity)"
    elif largest is not None and largest > 1e6:
        cause = "an inertia is beyond any real gimbal's (check the gimbal's bodies)"
    elif w_peak > 0 and h * dw_peak / w_peak > RESOLVED_SHARE:
        scale = w_peak / dw_peak
        cause = (f"the motion changes within {scale:.3g} s, which the step h = {h:g} s does "
                 f"not resolve (use --step {_nice_below(RESOLVED_SHARE * scale):g} or a "
                 f"slower motion)")
    else:
        cause = ("a state left the range the loop's linear estimate covers (`isp analyze` "
                 "gives the linearized limits)")
    return f"the run's figures: {figures}: {cause}"


def _result(loop: ClosedLoop, log: RunLog, spec: RunSpec, metadata: dict) -> Result:
    xs, ys = log.unpacked(loop)
    states = {k: v for k, v in xs.items() if k not in ("q", "dq", "q_ref", "tau_held")}
    extras = {k: v for k, v in ys.items() if k not in ("tau", "dq_ref")}
    return log.result(loop, spec, metadata, xs, ys, states, extras)


def _gimbal_metadata(loop: ClosedLoop, spec: RunSpec) -> dict:
    """The gimbal's identity and the bodies flown (on the paper preset, also the
    [gimbal] section's inertias and friction, as the paper lists them)."""
    meta = {**loop.gimbal.describe(), **{k: json_safe(v) for k, v in spec.bodies.items()}}
    if loop.gimbal.is_paper:
        meta.update({k: json_safe(getattr(spec.gimbal, k))
                     for k in ("inertia", "viscous", "coulomb")})
    return meta


def _metadata(loop: ClosedLoop, runner, motion, spec: RunSpec, q0: np.ndarray) -> dict:
    describe = getattr(motion, "describe", None)
    law_params, options = spec.law_params, spec.options
    return {
        "controller": loop.controller,
        "plant": loop.plant,
        "controller_rate_hz": spec.controller_rate if loop.sampled else "continuous",
        "backend": runner.name,
        "step_s": spec.step,
        "log_every": spec.log_every,
        "duration_s": spec.duration,
        "q0": q0.tolist(),
        "start": spec.start,
        "motion": describe() if callable(describe) else {"name": getattr(motion, "name", "?")},
        "motion_in_the_loop": describe_knots(motion, spec.step,
                                             loop.gimbal.gravity if loop.uses_specific_force else None),
        "gimbal": _gimbal_metadata(loop, spec),
        "joints": list(loop.joints),
        "controller_params": {k: json_safe(v) for k, v in vars(law_params).items()},
        "options": {k: json_safe(v) for k, v in vars(options).items()},
        "versions": {"isp_codegen": __version__, "casadi": ca.__version__,
                     "numpy": np.__version__, "python": platform.python_version(),
                     "generated_stamp": generated_stamp()},
    }
