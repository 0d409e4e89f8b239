"""The closed loop compiled to C: CasADi's code for one RK4 step plus a driver loop.

The driver runs N steps in C, logs every k-th state and output, and stops at
the first non-finite state. It is compiled once with gcc into a shared library,
cached on disk and loaded with ctypes: ``c_library.build_library`` (imported here
too, as are ``CFLAGS``, ``cflags``, ``compiler`` and ``CompileError``, for the
hardware-in-the-loop driver, ``hardware.build``, compiled through it as well).
"""
from __future__ import annotations

import ctypes
import tempfile
import time
from collections.abc import Callable
from dataclasses import dataclass, replace
from pathlib import Path

import casadi as ca
import numpy as np

from ..c_library import (  # noqa: F401 (CFLAGS, cflags, compiler, CompileError: this module's too)
    CFLAGS,
    CompiledLibrary,
    CompileError,
    build_library,
    cflags,
    compiler,
)
from ..motion.knots import FORCE_AT, KNOT_SIZE, LEVER_AT, Knots, grid_knots, interpolate
from .closed_loop import MOTION_SIZE, ClosedLoop
from .friction_events import step_with_events

#: The driver loop, a C file of the package compiled after CasADi's functions.
DRIVER_SOURCE = Path(__file__).resolve().parent / "c" / "driver.c"
#: The per-interval torque statistics (``IntervalStats`` in C), put before the driver
#: loop of this module's and of the hardware-in-the-loop translation unit alike.
STATS_SOURCE = Path(__file__).resolve().parent / "c" / "interval_stats.c"

#: CasADi gives every function it writes the same signature, and many never touch
#: some of their parameters (the work arrays, ``mem``): under -Wextra that is a
#: warning. It is switched off for CasADi's part of the translation unit only, so
#: the driver is held to the strict flags in full.
_CASADI_PROLOGUE = ('#pragma GCC diagnostic push\n'
                    '#pragma GCC diagnostic ignored "-Wunused-parameter"\n')
_CASADI_EPILOGUE = '#pragma GCC diagnostic pop\n'


def c_source(loop: ClosedLoop, extra: tuple[ca.Function, ...] = ()) -> str:
    """C of the step and output functions and the driver loop, one translation unit;
    ``extra``: more functions for a driver that includes this one (the hardware loop's
    sensors), generated with them."""
    gen = ca.CodeGenerator("isp_cl.c", {"with_header": False, "verbose": False})
    gen.add(loop.prepare)
    gen.add(loop.step_hoisted)
    gen.add(loop.output)
    if loop.sample is not None:  # the hardware loop's driver samples the embedded C
        gen.add(loop.sample)
    events = ""
    if loop.friction is not None:  # stick-slip: the step as composed and the events
        gen.add(loop.step)
        gen.add(loop.friction)
        mask = ", ".join(str(int(m == "stick-slip")) for m in loop.friction_models)
        events = (f"#define FRICTION_EVENTS 1\n"
                  f"#define MODE_AT {loop.state.offsets['friction_mode'][0]}\n"
                  f"#define DQ_AT {loop.state.offsets['dq'][0]}\n"
                  f"#define STICK_SLIP {{{mask}}}\n")
    for function in extra:
        gen.add(function)
    with tempfile.TemporaryDirectory() as tmp:
        gen.generate(tmp + "/")
        source = (Path(tmp) / "isp_cl.c").read_text()
    defines = (f"#define NX {loop.state.size}\n#define NY {loop.outputs.size}\n"
               f"#define NQ {loop.n}\n"
               f"#define NPP {loop.prepare.numel_out(0)}\n"
               f"#define MOTION_SIZE {MOTION_SIZE}\n#define KNOT_SIZE {KNOT_SIZE}\n"
               f"#define KNOT_FORCE_AT {FORCE_AT}\n#define KNOT_LEVER_AT {LEVER_AT}\n"
               f"#define SAMPLED {int(loop.sample is not None)}\n" + events)
    return (_CASADI_PROLOGUE + source + _CASADI_EPILOGUE + defines + STATS_SOURCE.read_text()
            + DRIVER_SOURCE.read_text())


def build(loop: ClosedLoop, cc: str | None = None,
          notify: Callable[[str], None] | None = None) -> CompiledLibrary:
    """Compile the loop's C (or take it from the cache) and load it: ``build_library``.

    ``notify`` hears one message before a compile that is not in the cache. A cached
    library is loaded only when its SHA-256 matches the one recorded when it was
    built; a damaged one (truncated, emptied, overwritten) is rebuilt.
    """
    start = time.perf_counter()   # `isp bench` counts writing the C as part of the build
    mode = "sampled" if loop.sampled else "continuous"
    on = f" on the gimbal {loop.gimbal.name}"
    built = build_library(
        c_source(loop), f"isp_cl_{loop.controller}_{loop.plant}_{mode}_{loop.key}", cc=cc,
        notify=notify,
        message=f"compiling the {loop.controller} closed loop ({loop.plant} plant{on}) to C")
    handle = built.handle
    handle.isp_cl_run.restype = ctypes.c_longlong
    handle.isp_cl_run.argtypes = [
        _DOUBLE_P, _DOUBLE_P, _DOUBLE_P, ctypes.c_longlong, ctypes.c_double, _DOUBLE_P,
        ctypes.c_longlong, ctypes.c_longlong, ctypes.c_longlong, ctypes.c_longlong,
        _DOUBLE_P, _DOUBLE_P, _DOUBLE_P, _DOUBLE_P, _DOUBLE_P, ctypes.POINTER(ctypes.c_longlong)]
    return replace(built, seconds=time.perf_counter() - start)


_DOUBLE_P = np.ctypeslib.ndpointer(dtype=np.float64, flags="C_CONTIGUOUS")


def as_knots(motion, step_offset: int, h: float) -> Knots:
    """``motion`` as knots: Knots as they are, or the motion [w, dw, specific_force]
    already evaluated at every half step from ``step_offset`` (an array
    (2n + 1, MOTION_SIZE), or (2n + 1, 6) without the specific force)."""
    if isinstance(motion, Knots):
        return motion
    return grid_knots(motion, step_offset, h)


class CompiledBackend:
    """Runs chunks of steps in the compiled driver."""

    name = "compiled"

    def __init__(self, loop: ClosedLoop, library: CompiledLibrary):
        self.loop, self.library = loop, library

    def run(self, x: np.ndarray, motion, h: float, p: np.ndarray, n_steps: int,
            log_every: int, step_offset: int, sample_every: int = 1,
            tau_prev: np.ndarray | None = None) -> Chunk:
        """Advance x by n_steps from global step ``step_offset`` (which sets the steps
        that log and sample and the time t = k h of step k).

        ``motion`` is ``Knots`` covering the chunk (``motion.knots.motion_knots``),
        or the motion [w, dw, specific_force] at every half step, shape
        (2 n_steps + 1, MOTION_SIZE).
        ``tau_prev`` (one per joint) carries the last step's torque across chunks for the
        total variation and is updated in place."""
        x = np.array(x, dtype=np.float64)
        knots = as_knots(motion, step_offset, h)
        tau_prev = _tau_prev(tau_prev, self.loop.n)
        n_log_max = n_steps // log_every + 2
        x_log = np.empty((n_log_max, self.loop.state.size))
        y_log = np.empty((n_log_max, self.loop.outputs.size))
        m_log = np.empty((n_log_max, MOTION_SIZE))
        stats = np.empty((n_log_max, stats_size(self.loop.n)))
        n_logged = ctypes.c_longlong(0)
        knot_v = np.ascontiguousarray(knots.values, dtype=np.float64)
        if knot_v.ndim != 2 or knot_v.shape[1] != KNOT_SIZE or knot_v.shape[0] < 2 \
                or knots.t.shape != (knot_v.shape[0],):
            raise ValueError(f"knots must be (n >= 2, {KNOT_SIZE}) with n times")
        bad = self.library.handle.isp_cl_run(
            x, np.ascontiguousarray(knots.t, dtype=np.float64), knot_v, knot_v.shape[0], h,
            np.ascontiguousarray(p, dtype=np.float64), n_steps, log_every, step_offset,
            sample_every, x_log, y_log, m_log, stats, tau_prev, ctypes.byref(n_logged))
        n = n_logged.value
        return Chunk(x, x_log[:n], y_log[:n], stats[:n], None if bad < 0 else int(bad),
                     m_log[:n])


class CasadiBackend:
    """The same steps evaluated by CasADi's virtual machine (no C compiler needed)."""

    name = "casadi"

    def __init__(self, loop: ClosedLoop):
        self.loop = loop
        #: The stick-slip events this backend located (``friction_events``): (instant
        #: [s], the joints whose event it is), in order; a run from t = 0 starts it anew.
        self.located: list[tuple[float, tuple[int, ...]]] = []

    def run(self, x, motion, h, p, n_steps, log_every, step_offset, sample_every=1,
            tau_prev=None) -> Chunk:
        step, output, sample = self.loop.step_hoisted, self.loop.output, self.loop.sample
        pp = self.loop.prepare(h, p)
        x = np.array(x, dtype=np.float64)
        n = self.loop.n
        knots = as_knots(motion, step_offset, h)
        # The driver's instants and its interpolant, evaluated here in NumPy.
        grid = interpolate(knots, (step_offset + 0.5 * np.arange(2 * n_steps + 1)) * h)
        tau_prev = _tau_prev(tau_prev, n)
        xs, ys, ms, rows = [], [], [], []
        interval = None
        bad = None
        events = None if self.loop.friction is None else \
            self._event_stepper(knots, h, p, pp)
        if step_offset == 0:
            self.located = []
        for k in range(n_steps):
            m = grid[2 * k:2 * k + 3]
            if sample is not None and (k + step_offset) % sample_every == 0:
                x = np.array(sample(x, m[0], p)).ravel()
            if (k + step_offset) % log_every == 0:
                if interval is not None:
                    rows.append(interval.row())
                interval = IntervalStats(n)
                xs.append(x.copy())
                ms.append(m[0])
                ys.append(np.array(output(x, m[0], p)).ravel())
            if events is None:
                x_next, tau_step = step(x, m[0], m[1], m[2], pp)
            else:
                x_next, tau_step = events(x, m, k + step_offset)
            x = np.array(x_next).ravel()
            if interval is not None:
                interval.add(np.array(tau_step).ravel(), tau_prev)
            if not np.all(np.isfinite(x)):
                bad = k
                break
        if interval is not None:
            rows.append(interval.row())
        return Chunk(x, _stack(xs, self.loop.state.size), _stack(ys, self.loop.outputs.size),
                     _stack(rows, stats_size(n)), bad, _stack(ms, MOTION_SIZE))


    def _event_stepper(self, knots: Knots, h: float, p: np.ndarray, pp):
        """One step with its stick-slip events located (``friction_events``): the whole
        step as the hoisted step takes it, a piece of it through the step as composed."""
        loop = self.loop
        mode_at, dq_at = loop.state.offsets["friction_mode"][0], loop.state.offsets["dq"][0]
        stick_slip = np.array([m == "stick-slip" for m in loop.friction_models])

        def friction(x, t):
            g, hold = loop.friction(x, interpolate(knots, np.array([t]))[0], p)
            return np.array(g).ravel(), np.array(hold).ravel()

        def advance(x, m, k):
            t0 = k * h

            def step(x_start, t, dt, whole):
                if whole:
                    out = loop.step_hoisted(x_start, m[0], m[1], m[2], pp)
                else:
                    ms = interpolate(knots, np.array([t, t + 0.5 * dt, t + dt]))
                    out = loop.step(x_start, ms[0], ms[1], ms[2], dt, p)
                return np.array(out[0]).ravel(), np.array(out[1]).ravel()

            return step_with_events(x, t0, h, step, friction, stick_slip, dq_at, mode_at,
                                    loop.n, self.located)

        return advance


def stats_size(n_joints: int) -> int:
    """Per log interval: torque mean, mean square, peak |tau| and total variation, each
    one per joint."""
    return 4 * n_joints


#: The statistics of a three-joint loop (the paper's gimbal).
N_STATS = stats_size(3)


@dataclass
class Chunk:
    """What one call of a backend returns."""

    x: np.ndarray            # state after the last step (non-finite if it diverged)
    states: np.ndarray       # logged states (n, nx)
    outputs: np.ndarray      # logged outputs (n, ny)
    torque_stats: np.ndarray  # (n, 4 joints): the steps from each logged state to the next
    diverged_at: int | None  # index in this chunk of the step that went non-finite
    motion: np.ndarray | None = None  # logged base motion [w, dw, f] (n, MOTION_SIZE)


class IntervalStats:
    """Python twin of the C driver's per-interval torque statistics."""

    def __init__(self, n_joints: int = 3):
        self.sum, self.sq, self.peak, self.tv = (np.zeros(n_joints) for _ in range(4))
        self.n = 0

    def add(self, tau: np.ndarray, tau_prev: np.ndarray) -> None:
        self.sum += tau
        self.sq += tau * tau
        self.peak = np.maximum(self.peak, np.abs(tau))
        jump = np.abs(tau - tau_prev)
        self.tv += np.where(np.isfinite(jump), jump, 0.0)
        tau_prev[:] = tau
        self.n += 1

    def row(self) -> np.ndarray:
        if self.n == 0:
            return np.full(stats_size(self.sum.size), np.nan)
        return np.concatenate([self.sum / self.n, self.sq / self.n, self.peak, self.tv])


def _tau_prev(tau_prev, n_joints: int) -> np.ndarray:
    if tau_prev is None:
        return np.full(n_joints, np.nan)
    if not (isinstance(tau_prev, np.ndarray) and tau_prev.dtype == np.float64
            and tau_prev.flags.c_contiguous and tau_prev.shape == (n_joints,)):
        raise TypeError(f"tau_prev must be a float64 array of shape ({n_joints},), "
                        f"updated in place")
    return tau_prev


def _stack(rows, width):
    return np.array(rows).reshape(-1, width)
