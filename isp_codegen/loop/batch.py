"""Batched runs: up to ``LANES`` runs of one closed loop stepped together across SIMD lanes.

A sweep flies many runs of one loop (the same controller, plant, gimbal structure and
step) that differ in their parameters (bodies, gains), their base motion (a sea's seed)
or their start. :func:`lane_step_source` writes the rewritten RK4 step
(``ClosedLoop.step_hoisted``) in lane-major form: each of CasADi's scalar work values
becomes a column of ``LANES`` doubles (lane l of value i at ``[i * LANES + l]``) and
each run of consecutive instructions a loop across the lanes, which the compiler
turns into vector instructions (two doubles in SSE2, four in AVX2, eight in
AVX-512). The step is compiled once per instruction set of the x86-64 family
(``target_clones``: the baseline, AVX2 and AVX-512, the one the CPU has chosen when
the library loads), so a cache folder stays portable across machines.

The lane loops compute each value with the same operation on the same operands in the
same order as CasADi's scalar C, and the library is compiled with
``-ffp-contract=off`` (no fused multiply-adds, as the scalar build under ``-std=c99``):
vector additions, multiplications, divisions and square roots round as their scalar
forms do, comparisons and selects are exact, and the calls into libm (sin, cos, tanh)
run one lane at a time, as in a single run. A run's result is therefore the same to
the last bit whether it flew alone or in a batch (tests/test_batch.py checks it);
the batched driver (c/batch_driver.c) interpolates each lane's own knots with the
single run's ``motion_at`` and logs and takes its statistics with the same C.

A lane whose state goes non-finite stops there (its log ends as a single run's would)
and the others go on. :func:`fly_batch` flies runs that share a :func:`batch_key`;
:func:`fly_many` groups any runs by it and flies each group in batches (a group of
one, or a loop this driver cannot batch, flies alone through ``simulate.fly``).
"""
from __future__ import annotations

import ctypes
import re
import time
from collections.abc import Sequence
from dataclasses import replace

import numpy as np

from ..c_library import CompiledLibrary, CompileError, build_library
from ..errors import SimulationDiverged, UserError
from .closed_loop import MOTION_SIZE, ClosedLoop
from .compiled import Chunk, c_source, stats_size

#: Lanes of a batch: eight doubles fill one AVX-512 register, two AVX2 ones.
LANES = 8
#: What the batched library adds to the project's flags: no contraction of a * b + c
#: into one fused multiply-add (which rounds once where the scalar step rounds twice).
BATCH_FLAGS = ("-ffp-contract=off",)
#: Functions whose calls vectorize inline (CasADi's helpers and what they call):
#: their lane loops fuse with the arithmetic around them.
_INLINE_CALLS = {"casadi_sq", "casadi_sign", "casadi_fabs", "fabs", "sqrt"}
#: The instruction sets the lane step is compiled for (gcc's function multi-versioning).
_CLONES = '__attribute__((target_clones("default", "avx2", "avx512f")))'


class BatchUnsupported(Exception):
    """A loop the batched driver does not fly: its runs fly one at a time."""


_DECL = re.compile(r"^\s*casadi_real (a\d+(?:, a\d+)*);$")
_INPUT = re.compile(r"^\s*(a\d+)=arg\[(\d+)\]\? arg\[\2\]\[(\d+)\] : 0;$")
_ASSIGN = re.compile(r"^\s*(a\d+)=(.*);$")
_OUTPUT = re.compile(r"^\s*if \(res\[(\d+)\]!=0\) res\[\1\]\[(\d+)\]=(.*);$")
_WORK = re.compile(r"\b(a\d+)\b")
_TRIG = re.compile(r"^(sin|cos)\((a\d+)\)$")
_CALL = re.compile(r"\b([A-Za-z_]\w*)\(")


def _function_body(source: str, exported: str) -> list[str]:
    """The lines of the CasADi function that ``exported`` calls, between its braces."""
    call = re.search(rf"int {exported}\(const casadi_real\*\* arg.*?\{{\s*return (\w+)\(",
                     source, re.S)
    if call is None:
        raise BatchUnsupported(f"{exported} not found in the generated C")
    start = re.search(rf"^static int {call.group(1)}\(.*?\{{\n", source, re.M)
    if start is None:
        raise BatchUnsupported(f"{call.group(1)} not found in the generated C")
    end = source.index("\n}\n", start.end())
    return source[start.end():end].splitlines()


def lane_step_source(casadi_source: str, n_in: int, n_out: int) -> str:
    """``isp_cl_lanes(in, out)``: CasADi's C of ``isp_cl_hoisted`` across BL lanes.

    ``in[i]``/``out[j]`` hold the step's input i / output j lane-major (element e of
    lane l at ``[e * BL + l]``). Every statement of CasADi's function is kept, its work
    values indexed by lane; consecutive statements go in one loop across the lanes,
    except that a statement calling libm (sin, cos, tanh) goes in a loop of such
    statements, so the arithmetic loops hold no call and vectorize.

    Raises
    ------
    BatchUnsupported
        A statement of a form this translation does not know (it then keeps away from
        a step it might get wrong).
    """
    lines = _function_body(casadi_source, "isp_cl_hoisted")
    decls: list[str] = []
    groups: list[tuple[bool, list[str]]] = []   # (vectorizes, statements)
    pairs: list[str] = []                        # the held halves of sin/cos pairs
    partner: dict[tuple[str, str], str] = {}     # (angle, sin or cos) -> where it is held

    def add(statement: str, vector: bool) -> None:
        if groups and groups[-1][0] == vector:
            groups[-1][1].append(statement)
        else:
            groups.append((vector, [statement]))

    for line in lines:
        text = line.strip()
        if not text or text.startswith("/*"):
            continue
        if text == "return 0;":
            break
        if m := _DECL.match(line):
            decls.extend(m.group(1).split(", "))
            continue
        if m := _INPUT.match(line):
            index = int(m.group(2))
            if index >= n_in:
                raise BatchUnsupported(f"input {index} of the step is not a lane block")
            add(f"{m.group(1)}[l]=in[{index}][{int(m.group(3))}*BL+l];", True)
            continue
        if m := _OUTPUT.match(line):
            index = int(m.group(1))
            if index >= n_out:
                raise BatchUnsupported(f"output {index} of the step is not a lane block")
            value = _WORK.sub(r"\1[l]", m.group(3))
            add(f"out[{index}][{int(m.group(2))}*BL+l]={value};", True)
            continue
        if m := _ASSIGN.match(line):
            target, expr = m.groups()
            if "arg" in expr or "res" in expr or "[" in expr:
                raise BatchUnsupported(f"a statement the lanes do not translate: {text}")
            trig = _TRIG.match(expr)
            if trig and (trig.group(2), trig.group(1)) in partner:
                # The other half of a sin/cos pair already computed (the angle unchanged).
                add(f"{target}[l]={partner.pop((trig.group(2), trig.group(1)))}[l];", True)
            elif trig and trig.group(2) != target:
                # sin and cos of one angle in one loop: gcc pairs them into one sincos
                # call, as it does in the scalar step (glibc's sincos gives sin's and
                # cos's own values).
                other = "sin" if trig.group(1) == "cos" else "cos"
                held = f"pair{len(pairs)}"
                pairs.append(held)
                add(f"{held}[l]={other}({trig.group(2)}[l]);", False)
                add(f"{target}[l]={trig.group(1)}({trig.group(2)}[l]);", False)
                partner[(trig.group(2), other)] = held
            else:
                calls = set(_CALL.findall(expr))
                value = _WORK.sub(r"\1[l]", expr)
                add(f"{target}[l]={value};", calls <= _INLINE_CALLS)
            for key in [key for key in partner if key[0] == target]:
                del partner[key]   # the angle changed: its pair no longer holds
            continue
        raise BatchUnsupported(f"a statement the lanes do not translate: {text}")
    out = [f"static {_CLONES_GUARD}void isp_cl_lanes(const double* const* in, "
           f"double* const* out) {{",
           "  int l;"]
    names = decls + pairs
    for k in range(0, len(names), 8):
        out.append("  double " + ", ".join(f"{d}[BL]" for d in names[k:k + 8]) + ";")
    for _, statements in groups:
        out.append("  for (l = 0; l < BL; ++l) {")
        out.extend(f"    {s}" for s in statements)
        out.append("  }")
    out.append("}")
    return _CLONES_PROLOGUE + "\n".join(out) + "\n"


#: target_clones where gcc or clang on x86-64 ELF can dispatch them (an ifunc resolved
#: when the library loads); elsewhere the baseline build alone.
_CLONES_PROLOGUE = (
    "#if defined(__x86_64__) && defined(__ELF__) && defined(__GNUC__) "
    "&& !defined(ISP_NO_CLONES)\n"
    f"#define ISP_LANE_CLONES {_CLONES}\n"
    "#else\n#define ISP_LANE_CLONES\n#endif\n")
_CLONES_GUARD = "ISP_LANE_CLONES "

BATCH_SOURCE = __import__("pathlib").Path(__file__).resolve().parent / "c" / "batch_driver.c"


def batch_source(loop: ClosedLoop, lanes: int = LANES) -> str:
    """The batched translation unit: the single run's (``compiled.c_source``), the
    lane-major step, the batched driver."""
    if loop.hardware:
        raise BatchUnsupported("the hardware loop samples embedded C in its own driver")
    source = c_source(loop)
    n_in, n_out = loop.step_hoisted.n_in(), loop.step_hoisted.n_out()
    if (n_in, n_out) != (5, 2):
        raise BatchUnsupported(f"a step of {n_in} inputs and {n_out} outputs (the batched "
                               f"driver steps x, the motion thrice and pp to x and tau)")
    return (source + f"#define BL {int(lanes)}\n" + lane_step_source(source, n_in, n_out)
            + BATCH_SOURCE.read_text())


_DOUBLE_P = np.ctypeslib.ndpointer(dtype=np.float64, flags="C_CONTIGUOUS")
_LONG_P = np.ctypeslib.ndpointer(dtype=np.int64, flags="C_CONTIGUOUS")
_LIBRARIES: dict[tuple, CompiledLibrary] = {}


def build_batch(loop: ClosedLoop, lanes: int = LANES, notify=None) -> CompiledLibrary:
    """Compile the loop's batched library (or load it from the cache), once per process."""
    key = (loop.controller, loop.plant, loop.sampled, loop.key, lanes)
    if key in _LIBRARIES:
        return _LIBRARIES[key]
    start = time.perf_counter()
    mode = "sampled" if loop.sampled else "continuous"
    built = build_library(
        batch_source(loop, lanes),
        f"isp_batch{lanes}_{loop.controller}_{loop.plant}_{mode}_{loop.key}",
        flags=BATCH_FLAGS, notify=notify,
        message=f"compiling the {loop.controller} closed loop ({loop.plant} plant on the "
                f"gimbal {loop.gimbal.name}) to C, {lanes} runs at a time")
    handle = built.handle
    handle.isp_cl_batch_run.restype = ctypes.c_longlong
    handle.isp_cl_batch_run.argtypes = [
        ctypes.c_longlong, _DOUBLE_P, ctypes.c_void_p, ctypes.c_void_p, _LONG_P,
        ctypes.c_double, _DOUBLE_P, ctypes.c_longlong, ctypes.c_longlong, ctypes.c_longlong,
        ctypes.c_longlong, ctypes.c_longlong, _DOUBLE_P, _DOUBLE_P, _DOUBLE_P, _DOUBLE_P,
        ctypes.c_longlong, _DOUBLE_P, _LONG_P, _LONG_P, _LONG_P]
    built = replace(built, seconds=time.perf_counter() - start)
    _LIBRARIES[key] = built
    return built


class BatchBackend:
    """Runs chunks of steps of up to ``lanes`` runs in the batched driver."""

    name = "compiled"

    def __init__(self, loop: ClosedLoop, library: CompiledLibrary, lanes: int = LANES):
        self.loop, self.library, self.lanes = loop, library, lanes

    def run(self, xs: np.ndarray, knots: Sequence, h: float, ps: np.ndarray, n_steps: int,
            log_every: int, step_offset: int, sample_every: int, tau_prev: np.ndarray,
            alive: np.ndarray) -> list[Chunk | None]:
        """Advance each live lane's state by n_steps from global step ``step_offset``.

        ``xs`` (n, nx) the states, ``knots`` one ``Knots`` per lane covering the chunk,
        ``ps`` (n, np) the parameter vectors, ``tau_prev`` (n, joints) float64 updated in
        place, ``alive`` (n,) int64: lanes to step, cleared for a lane that diverges.
        Returns one Chunk per lane (None for a lane not alive at the start)."""
        loop = self.loop
        n = len(xs)
        if not 1 <= n <= self.lanes:
            raise ValueError(f"a batch holds 1 to {self.lanes} runs, not {n}")
        x = np.ascontiguousarray(xs, dtype=np.float64).copy()
        p = np.ascontiguousarray(ps, dtype=np.float64)
        started = alive.copy()
        rows = n_steps // log_every + 2
        x_log = np.empty((n, rows, loop.state.size))
        y_log = np.empty((n, rows, loop.outputs.size))
        m_log = np.empty((n, rows, MOTION_SIZE))
        stats = np.empty((n, rows, stats_size(loop.n)))
        t_arrays = [np.ascontiguousarray(k.t, dtype=np.float64) for k in knots]
        v_arrays = [np.ascontiguousarray(k.values, dtype=np.float64) for k in knots]
        t_ptr = (ctypes.c_void_p * n)(*[a.ctypes.data for a in t_arrays])
        v_ptr = (ctypes.c_void_p * n)(*[a.ctypes.data for a in v_arrays])
        n_knots = np.array([len(a) for a in t_arrays], dtype=np.int64)
        bad = np.empty(n, dtype=np.int64)
        logged = np.empty(n, dtype=np.int64)
        self.library.handle.isp_cl_batch_run(
            n, x, t_ptr, v_ptr, n_knots, h, p, p.shape[1], n_steps, log_every, step_offset,
            sample_every, x_log, y_log, m_log, stats, rows, tau_prev, alive, bad, logged)
        return [Chunk(x[j], x_log[j, :logged[j]], y_log[j, :logged[j]],
                      stats[j, :logged[j]], None if bad[j] < 0 else int(bad[j]),
                      m_log[j, :logged[j]]) if started[j] else None for j in range(n)]


def batch_key(spec) -> tuple:
    """Runs with equal keys fly in one batch: one loop (controller, plant, sampling, the
    gimbal's structure) and one schedule (step, steps, log and sample periods)."""
    from ..controllers import controller_info

    return (controller_info(spec.controller).identity, spec.plant, spec.sampled,
            spec.gimbal_model.loop_key, spec.step, spec.n_steps, spec.log_every,
            spec.sample_every)


def batch_backend(spec, lanes: int = LANES) -> BatchBackend:
    """The batched backend of ``spec``'s loop (compiled, or loaded from the cache).

    Raises BatchUnsupported for a loop this driver does not fly, CompileError when
    there is no compiler."""
    from .loops import closed_loop

    loop = closed_loop(spec.controller, spec.plant, spec.sampled, spec.gimbal_model)
    return BatchBackend(loop, build_batch(loop, lanes), lanes)


def fly_batch(specs: Sequence, motions: Sequence, lanes: int = LANES) -> list:
    """Fly runs that share one :func:`batch_key`, up to ``lanes`` at a time.

    Returns, per run in order, its ``simulate.Result`` or the exception a single
    ``simulate.fly`` would raise for it (``SimulationDiverged``, a ``UserError`` of its
    start): a run that fails does not stop the others.
    """
    if len({batch_key(spec) for spec in specs}) > 1:
        raise ValueError("the runs of one batch must share their batch_key")
    backend = batch_backend(specs[0], lanes)
    out: list = []
    for first in range(0, len(specs), lanes):
        out.extend(_fly_lanes(backend, specs[first:first + lanes],
                              motions[first:first + lanes]))
    return out


def _fly_lanes(backend: BatchBackend, specs, motions) -> list:
    """One batch of runs: :func:`simulate.fly`, lane by lane where it is the run's own."""
    from ..analysis.stability import check_step
    from ..motion.knots import interpolate, motion_knots
    from . import simulate as sim

    loop = backend.loop
    out: list = [None] * len(specs)
    lanes = []   # per live run: (index, spec, motion, gravity, q0, x0, p, limits, log)
    for i, (spec, motion) in enumerate(zip(specs, motions)):
        try:
            p = loop.parameter_vector(spec.bodies, spec.law_params, spec.options,
                                      spec.sample_time)
            motion, gravity, q0, x = sim.start_of_run(loop, motion, spec.start, None,
                                                      spec.law_params)
            limits = check_step(spec, q0)
        except UserError as exc:
            out[i] = exc
            continue
        lanes.append([i, spec, motion, gravity, q0, x, p, limits, sim.RunLog(spec, loop)])
    if not lanes:
        return out
    spec0 = lanes[0][1]
    n = len(lanes)
    tau_prev = np.full((n, loop.n), np.nan)
    alive = np.ones(n, dtype=np.int64)
    knots = [None] * n
    for done, steps in sim.chunks(spec0):
        for j in range(n):
            if alive[j]:
                try:
                    knots[j] = motion_knots(lanes[j][2], done, steps, spec0.step, lanes[j][3])
                except UserError as exc:   # a motion that cannot be sampled there
                    out[lanes[j][0]] = exc
                    alive[j] = 0
        live = [j for j in range(n) if alive[j]]
        if not live:
            break
        # A lane not stepped takes a live lane's knots (the driver does not read them).
        chunks = backend.run(np.array([lane[5] for lane in lanes]),
                             [knots[j] if alive[j] else knots[live[0]] for j in range(n)],
                             spec0.step, np.array([lane[6] for lane in lanes]), steps,
                             spec0.log_every, done, spec0.sample_every, tau_prev, alive)
        for j in live:
            lane, chunk = lanes[j], chunks[j]
            lane[8].add(chunk.states, chunk.outputs, chunk.torque_stats, chunk.motion)
            if chunk.diverged_at is not None:
                out[lane[0]] = sim._diverged(loop, chunk.x, done + chunk.diverged_at, lane[1],
                                             lane[5], lane[7], chunk.motion)
            else:
                lane[5] = chunk.x
    for j in range(n):
        if not alive[j]:
            continue
        i, spec, motion, gravity, q0, x, p, limits, log = lanes[j]
        if spec.n_steps % spec.log_every == 0:  # the final state, as simulate.fly logs it
            m_end = interpolate(knots[j], np.array([spec.n_steps * spec.step]))[0]
            if spec.sampled and spec.n_steps % spec.sample_every == 0:
                x = np.array(loop.sample(x, m_end, p)).ravel()
            log.add(x[None, :], np.array(loop.output(x, m_end, p)).reshape(1, -1),
                    np.full((1, stats_size(loop.n)), np.nan), m_end[None, :])
        metadata = sim._metadata(loop, backend, motion, spec, q0)
        metadata["batch_lanes"] = backend.lanes
        out[i] = sim._result(loop, log, spec, metadata)
    return out


def fly_many(specs: Sequence, motions: Sequence, lanes: int = LANES) -> list:
    """Fly any runs: those that share a :func:`batch_key` in batches of ``lanes``, the
    rest (a group of one, a loop the batched driver does not fly, no C compiler) one at
    a time through ``simulate.fly``. Returns each run's Result or exception, in order
    (as :func:`fly_batch`)."""
    from .simulate import fly

    out: list = [None] * len(specs)
    groups: dict[tuple, list[int]] = {}
    for i, spec in enumerate(specs):
        groups.setdefault(batch_key(spec), []).append(i)
    for indices in groups.values():
        flown = None
        if len(indices) > 1 and lanes > 1:
            try:
                flown = fly_batch([specs[i] for i in indices], [motions[i] for i in indices],
                                  lanes)
            except (BatchUnsupported, CompileError):
                flown = None
        if flown is None:
            flown = []
            for i in indices:
                try:
                    flown.append(fly(specs[i], motions[i]))
                except (SimulationDiverged, UserError) as exc:
                    flown.append(exc)
        for i, result in zip(indices, flown):
            out[i] = result
    return out
