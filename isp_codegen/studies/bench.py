"""Speed of the closed loop, measured side by side in one process (`isp bench`).

The same work, RK4 steps of h = 1e-4 s of the afsmc law on the full plant with
the paper's parameters, over the boat motion (the interpolant of the same
knots for every approach, see ``baselines``), done these ways:

- ``compiled``: the generated C step in the C driver (what ``simulate`` runs),
  the knots given (the bare loop); ``compiled_composed`` is the same with the
  step as composed, before ``rewrite.split_step`` (the rewrite's gain);
- ``casadi``: CasADi at its best without C, the horizon as one ``mapaccum``
  evaluated by its virtual machine;
- ``python``: RK4 in Python over SymPy-lambdify'd NumPy of the same model;
- ``scipy``: SciPy's adaptive ``solve_ivp`` (RK45) on that right-hand side,
  bounded in wall time and reported as not finished when it runs out;
- ``batch``: ``batch_lanes`` runs with their own gains in one call of the batched
  driver (``loop.batch``, the step across SIMD lanes) against the same runs one at a
  time (``batch_steps_per_s``, ``batch_vs_single``: per core, side by side), on the
  paper's gimbal and, under ``batch_by_gimbal``, the pan-tilt;
- ``end_to_end``: a whole ``simulate`` (motion sampled, interpolated in C, logged
  at 1 kHz, the Result built), for the boat, the sine and an IMU log of rates only,
  on the paper's gimbal, its imbalanced twin and the pan-tilt (whose loops use the
  specific force, also interpolated in C); its ratio to the bare loop on the same
  gimbal and motion is the cost of everything but the steps.

Each time is the median of ``repeats``, in CPU time of the calling thread
(``time.thread_time``; the memory runs' wall times are wall clock).
Also: the operation count of one step (CasADi's ``n_instructions``) and the
nanoseconds per operation; the compile time cold (an empty cache) and cached;
and, each run in a fresh process that reports its own peak RSS, a 100 s and a
1000 s run logged at 1 kHz, with the size of their logs. Tests never assert on
any time (tests/test_bench.py checks that the approaches agree).
"""
from __future__ import annotations

import json
import os
import resource
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

from ..gimbal.gimbal_model import gimbal_model
from ..loop import baselines
from ..loop.closed_loop import ClosedLoop
from ..loop.compiled import CompiledBackend, build
from ..loop.loops import backend_for, closed_loop
from ..loop.run_spec import LoopOptions, RunSpec
from ..loop.simulate import simulate
from ..motion import CsvMotion, motion_from_spec, with_specific_force
from ..motion.knots import motion_knots
from ..params import AfsmcParams, Gimbal

STEP = 1e-4          # [s]
LOG_EVERY = 10       # 1 kHz logging at STEP
#: Simulated time of each in-process end-to-end run [s].
END_TO_END_S = 10.0
#: The gimbals and motions of the end-to-end runs (``end_to_end.GIMBAL.MOTION``).
END_TO_END_GIMBALS = ("paper", "paper-imbalanced", "pan-tilt")
END_TO_END_MOTIONS = ("boat", "sine", "csv")
#: The memory runs [s], each in a fresh process.
MEMORY_RUNS_S = (100.0, 1000.0)


def _median_time(fn, repeats: int) -> float:
    """Median CPU time [s] of this thread over ``repeats`` calls of ``fn``.

    CPU time, not wall time: on a machine shared with other jobs the wall clock
    also counts the time they hold the core. Every approach here runs in this
    thread (NumPy's small operations start no threads of their own).
    """
    times = []
    for _ in range(repeats):
        start = time.thread_time()
        fn()
        times.append(time.thread_time() - start)
    return float(np.median(times))


class _Setup:
    """The loop, its parameters, the boat motion's knots and the initial state."""

    def __init__(self, n_steps: int):
        self.loop = closed_loop("afsmc", "full")
        self.params = AfsmcParams()
        self.p = self.loop.parameter_vector(Gimbal(), self.params, LoopOptions())
        self.motion = motion_from_spec("boat")
        self.x0 = self.loop.initial_state(self.loop.gimbal.initial_reference(self.motion), self.params)
        self.knots = motion_knots(self.motion, 0, n_steps, STEP)


def agreement(n_steps: int = 200, scipy_budget_s: float = 60.0,
              python: baselines.PythonLoop | None = None) -> dict:
    """Max differences between the approaches after ``n_steps`` from the same state.

    RK4 ways (compiled, CasADi mapaccum, Python) against the compiled state,
    relative to its largest component; SciPy (when it finishes) per block of
    the state (q, dq, q_ref) against the compiled one, relative to the block's
    largest value.
    """
    s = _Setup(n_steps)
    backend = CompiledBackend(s.loop, build(s.loop))
    grid = baselines.half_step_motion(s.knots, 0, n_steps, STEP)
    x_c = backend.run(s.x0, s.knots, STEP, s.p, n_steps, LOG_EVERY, 0).x
    x_ca = baselines.casadi_run(s.loop, baselines.casadi_horizon(s.loop, n_steps), s.x0,
                                grid, STEP, s.p)
    python = python or baselines.PythonLoop(s.loop)
    x_py = python.rk4(s.x0, grid, STEP, s.p, n_steps)
    scale = np.max(np.abs(x_c))
    out = {"steps": n_steps,
           "casadi_vs_compiled": float(np.max(np.abs(x_ca - x_c)) / scale),
           "python_vs_compiled": float(np.max(np.abs(x_py - x_c)) / scale)}
    ivp = baselines.solve_ivp_run(python, s.knots, s.x0, s.p, n_steps * STEP, scipy_budget_s)
    out["scipy_finished"] = ivp.finished
    if ivp.finished:
        got, ref = s.loop.state.split(ivp.x), s.loop.state.split(x_c)
        out["scipy_vs_compiled"] = {
            name: float(np.max(np.abs(got[name] - ref[name])) / np.max(np.abs(ref[name])))
            for name in ("q", "dq", "q_ref")}
    return out


def _imu_log(folder: Path, motion, duration: float) -> CsvMotion:
    """The boat's rates sampled at 200 Hz as a CSV log, read back as a log."""
    t = np.arange(0.0, duration + 0.5, 1 / 200)
    w, _ = motion.rates(t)
    path = folder / "imu.csv"
    np.savetxt(path, np.column_stack([t, w]), delimiter=",", header="t,p,q,r", comments="",
               fmt="%.17g")
    return CsvMotion(path)


def _paired_median_times(first, second, repeats: int) -> tuple[float, float]:
    """Median CPU times [s] of ``first`` and ``second``, called in turn ``repeats`` times,
    so that a machine that slows down or speeds up meanwhile slows both alike."""
    a, b = [], []
    for _ in range(repeats):
        a.append(_median_time(first, 1))
        b.append(_median_time(second, 1))
    return float(np.median(a)), float(np.median(b))


def _end_to_end(repeats: int, seconds: float = END_TO_END_S) -> dict:
    """Whole simulate runs against the bare loop on the same motion and log rate, for
    every gimbal of END_TO_END_GIMBALS and motion of END_TO_END_MOTIONS.

    The bare loop is the compiled driver alone on the run's knots (with the specific
    force, on a gimbal whose loop uses it); a whole run adds sampling the motion, its
    knots, the log and the Result. Each gimbal's and motion's first run is not timed
    (it loads the library and fills the motion's tables).
    """
    n = int(round(seconds / STEP))
    out: dict[str, dict] = {}
    with tempfile.TemporaryDirectory() as tmp:
        boat = motion_from_spec("boat")
        motions = {"boat": boat, "sine": motion_from_spec("sine"),
                   "csv": _imu_log(Path(tmp), boat, seconds)}
        for gimbal in END_TO_END_GIMBALS:
            model = gimbal_model(gimbal)
            spec = RunSpec.build("afsmc", duration=seconds, log_every=LOG_EVERY, gimbal=model)
            loop = closed_loop("afsmc", spec.plant, spec.sampled, model)
            backend = backend_for("afsmc", spec.plant, "compiled", sampled=spec.sampled,
                                  gimbal=model)
            p = loop.parameter_vector(spec.bodies, spec.law_params, spec.options,
                                      spec.sample_time)
            gravity = model.gravity if loop.uses_specific_force else None
            out[gimbal] = {}
            for name in END_TO_END_MOTIONS:
                motion = motions[name]
                knots = motion_knots(with_specific_force(motion), 0, n, STEP, gravity)
                x0 = loop.initial_state(model.initial_reference(motion), spec.law_params)
                bare_loop = lambda x0=x0, knots=knots, p=p, backend=backend: backend.run(
                    x0, knots, STEP, p, n, LOG_EVERY, 0)
                whole_run = lambda motion=motion, model=model: simulate(
                    "afsmc", motion, seconds, log_every=LOG_EVERY, gimbal=model)
                whole_run()
                bare, whole = _paired_median_times(bare_loop, whole_run, repeats)
                out[gimbal][name] = {"steps_per_s": n / whole, "bare_loop_steps_per_s": n / bare,
                                     "vs_bare_loop": whole / bare}
    return out


#: The gimbals of the batched figures (``batch_by_gimbal``); the first is the top level's.
BATCH_GIMBALS = ("paper", "pan-tilt")


def batch_figures(n_steps: int, repeats: int, lanes: int | None = None,
                  gimbal: str = "paper") -> dict:
    """Batched runs against one run at a time, same model, same thread, side by side.

    ``lanes`` runs of afsmc on the full plant of ``gimbal`` (its default gains and
    bodies), each with its own gains (the fixed gain a scaled by 1 + 0.01 k for run k,
    within the range a sweep draws) over the boat's knots, n_steps each: in one call of
    the batched driver (``loop.batch``: its fast lanes, and its exact ones, which call
    libm's sin, cos and tanh lane by lane), and run after run in the single driver,
    the three in turn. Steps per second count every run's steps, on this thread's CPU
    clock (one core).
    """
    from dataclasses import replace

    from ..loop.batch import LANES, BatchBackend, build_batch

    lanes = LANES if lanes is None else lanes
    model = gimbal_model(gimbal)
    spec = RunSpec.build("afsmc", duration=n_steps * STEP, gimbal=model)
    loop = closed_loop("afsmc", spec.plant, spec.sampled, model)
    single = backend_for("afsmc", spec.plant, "compiled", sampled=spec.sampled, gimbal=model)
    fast_library = build_batch(loop, lanes)
    fast = BatchBackend(loop, fast_library, lanes)
    exact = BatchBackend(loop, build_batch(loop, lanes, exact=True), lanes, exact=True)
    params = spec.law_params
    ps = np.array([loop.parameter_vector(spec.bodies, replace(params, a=np.asarray(params.a)
                                                                * (1 + 0.01 * k)),
                                         spec.options, spec.sample_time)
                   for k in range(lanes)])
    motion = motion_from_spec("boat")
    gravity = model.gravity if loop.uses_specific_force else None
    knots = motion_knots(with_specific_force(motion), 0, n_steps, STEP, gravity)
    x0 = loop.initial_state(model.initial_reference(motion), params)
    xs = np.array([x0] * lanes)

    def one_at_a_time():
        for k in range(lanes):
            single.run(xs[k], knots, STEP, ps[k], n_steps, LOG_EVERY, 0)

    def batched(backend):
        return lambda: backend.run(xs, [knots] * lanes, STEP, ps, n_steps, LOG_EVERY, 0, 1,
                                   np.full((lanes, loop.n), np.nan),
                                   np.ones(lanes, dtype=np.int64))

    batched(fast)()   # loads the libraries and touches their pages before timing
    batched(exact)()
    times: dict[str, list[float]] = {"single": [], "fast": [], "exact": []}
    for _ in range(repeats):
        times["single"].append(_median_time(one_at_a_time, 1))
        times["fast"].append(_median_time(batched(fast), 1))
        times["exact"].append(_median_time(batched(exact), 1))
    t = {name: float(np.median(values)) for name, values in times.items()}
    return {"batch_lanes": lanes, "batch_steps_per_s": lanes * n_steps / t["fast"],
            "batch_single_steps_per_s": lanes * n_steps / t["single"],
            "batch_vs_single": t["single"] / t["fast"],
            "batch_exact_steps_per_s": lanes * n_steps / t["exact"],
            "batch_exact_vs_single": t["single"] / t["exact"],
            "batch_compile_s": fast_library.seconds}


def memory_run(duration: float, log_every: int = LOG_EVERY) -> dict:
    """One boat run of ``duration`` [s] in this process: its peak RSS and its log's size."""
    start = time.perf_counter()
    result = simulate("afsmc", motion_from_spec("boat"), duration, log_every=log_every)
    wall = time.perf_counter() - start
    log_bytes = sum(a.nbytes for a in result.arrays().values())
    # ru_maxrss is in kilobytes on Linux.
    peak_kb = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
    return {"duration_s": duration, "peak_rss_mb": peak_kb / 1024.0,
            "log_mb": log_bytes / 2 ** 20, "wall_s": wall}


def _memory_in_a_fresh_process(duration: float) -> dict:
    code = ("import json, sys\nfrom isp_codegen.studies.bench import memory_run\n"
            f"print(json.dumps(memory_run({duration!r})))\n")
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                          check=True)
    return json.loads(proc.stdout.strip().splitlines()[-1])


def run_bench(compiled_steps: int = 200_000, casadi_steps: int = 5_000,
              python_steps: int = 300, repeats: int = 5, with_memory: bool = True,
              scipy_horizon_s: float = 0.5, scipy_budget_s: float = 20.0,
              with_end_to_end: bool = True, with_agreement: bool = True,
              end_to_end_s: float = END_TO_END_S, with_batch: bool = True,
              batch_steps: int = 50_000) -> dict:
    """Measure every figure of `isp bench`; returns a JSON-able dict (keys in the contract)."""
    s = _Setup(compiled_steps)
    loop = s.loop
    with tempfile.TemporaryDirectory() as cache:
        saved = os.environ.get("ISP_CODEGEN_CACHE")
        os.environ["ISP_CODEGEN_CACHE"] = cache
        try:
            cold = build(loop)
            cached = build(loop)
        finally:
            if saved is None:
                os.environ.pop("ISP_CODEGEN_CACHE", None)
            else:
                os.environ["ISP_CODEGEN_CACHE"] = saved
    backend = CompiledBackend(loop, build(loop))
    composed_loop = ClosedLoop("afsmc", "full", hoist=False)
    composed = CompiledBackend(composed_loop, build(composed_loop))

    run_c = lambda b: b.run(s.x0, s.knots, STEP, s.p, compiled_steps, LOG_EVERY, 0)
    t_compiled = _median_time(lambda: run_c(backend), repeats)
    t_composed = _median_time(lambda: run_c(composed), repeats)

    grid = baselines.half_step_motion(s.knots, 0, casadi_steps, STEP)
    horizon = baselines.casadi_horizon(loop, casadi_steps)
    t_casadi = _median_time(lambda: baselines.casadi_run(loop, horizon, s.x0, grid, STEP, s.p),
                            repeats)

    python = baselines.PythonLoop(loop)
    grid_py = baselines.half_step_motion(s.knots, 0, python_steps, STEP)
    t_python = _median_time(lambda: python.rk4(s.x0, grid_py, STEP, s.p, python_steps),
                            max(1, min(repeats, 3)))
    ivp = baselines.solve_ivp_run(python, s.knots, s.x0, s.p, scipy_horizon_s, scipy_budget_s)

    ops = loop.step_hoisted.n_instructions()
    out = {
        "controller": "afsmc", "plant": "full", "step_s": STEP, "motion": "boat",
        "repeats": repeats,
        "compiled_steps_per_s": compiled_steps / t_compiled,
        "compiled_composed_steps_per_s": compiled_steps / t_composed,
        "casadi_steps_per_s": casadi_steps / t_casadi,
        "python_steps_per_s": python_steps / t_python,
        "python_setup_s": python.setup_s,
        "scipy": {"finished": ivp.finished, "horizon_s": scipy_horizon_s,
                  "budget_s": scipy_budget_s, "simulated_s": ivp.t_reached,
                  "wall_s": ivp.wall_s, "cpu_s": ivp.cpu_s,
                  "rhs_evaluations": ivp.rhs_evaluations,
                  # RK4 steps of h that would cover the same simulated time, per CPU second
                  "equivalent_steps_per_s": ivp.t_reached / STEP / ivp.cpu_s},
        "compile_s_cold": cold.seconds,
        "compile_s_cached": cached.seconds,
        "step_ops": ops,
        "step_ops_composed": composed_loop.step.n_instructions(),
        "prepare_ops": loop.prepare.n_instructions(),
    }
    out["ns_per_op"] = 1e9 / (out["compiled_steps_per_s"] * ops)
    out["compiled_vs_python"] = out["compiled_steps_per_s"] / out["python_steps_per_s"]
    out["compiled_vs_casadi"] = out["compiled_steps_per_s"] / out["casadi_steps_per_s"]
    out["compiled_vs_scipy"] = out["compiled_steps_per_s"] / out["scipy"]["equivalent_steps_per_s"]
    out["rewrite_speedup"] = out["compiled_steps_per_s"] / out["compiled_composed_steps_per_s"]
    out["seconds_per_100s_simulated_compiled"] = 1e6 / out["compiled_steps_per_s"]
    if with_end_to_end:
        e2e = _end_to_end(repeats, end_to_end_s)
        out["end_to_end"] = e2e
        out["end_to_end_steps_per_s"] = e2e["paper"]["boat"]["steps_per_s"]
        out["end_to_end_vs_bare_loop"] = e2e["paper"]["boat"]["vs_bare_loop"]
        out["end_to_end_worst_vs_bare_loop"] = max(
            figures["vs_bare_loop"] for by_motion in e2e.values() for figures in by_motion.values())
    if with_batch:
        by_gimbal = {gimbal: batch_figures(min(batch_steps, compiled_steps), repeats,
                                           gimbal=gimbal) for gimbal in BATCH_GIMBALS}
        out.update(by_gimbal[BATCH_GIMBALS[0]])
        out["batch_by_gimbal"] = by_gimbal
    if with_agreement:
        out["agreement"] = agreement(python=python)
    if with_memory:
        runs = {f"{d:g}s": _memory_in_a_fresh_process(d) for d in MEMORY_RUNS_S}
        out["memory"] = runs
        out["peak_rss_mb_100s"] = runs["100s"]["peak_rss_mb"]
        out["peak_rss_mb_1000s"] = runs["1000s"]["peak_rss_mb"]
        # Above the 100 s run, per MB of the extra log: 1 means only the log grew.
        grown = runs["1000s"]["log_mb"] - runs["100s"]["log_mb"]
        out["rss_growth_per_log_mb"] = (runs["1000s"]["peak_rss_mb"]
                                        - runs["100s"]["peak_rss_mb"]) / grown
    return out
