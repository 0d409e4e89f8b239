"""Speed of the closed loop, measured side by side (`isp bench`).

Three ways of doing the same work, one RK4 step of the afsmc loop on the full
plant with the same parameters and base motion:

- compiled: the generated C step inside the C driver loop (what `simulate` uses);
- casadi: the same CasADi step function, called once per step from Python and
  evaluated by CasADi's virtual machine (the fallback without a compiler);
- python: RK4 written in Python/NumPy that calls the generated closed-loop
  right-hand side (``ClosedLoop.rhs``) at each of the four stages, the way one
  would first write it by hand.

Each is timed best-of-``repeats``; figures are ratios, and a 100 s run in a fresh
process gives the peak memory. Tests never assert on any of these times.
"""
from __future__ import annotations

import os
import resource
import subprocess
import sys
import tempfile
import time

import numpy as np

from .compiled import CasadiBackend, CompiledBackend, build
from .motion import motion_from_spec
from .params import AfsmcParams, Gimbal
from .run_spec import LoopOptions
from .simulate import closed_loop, motion_grid_at

STEP = 1e-4  # [s]


def _motion_grid(n_steps: int, h: float) -> np.ndarray:
    """The default sine motion's [w, dw, specific force] at the half-step grid of n_steps."""
    return motion_grid_at(motion_from_spec("sine"), 0.5 * h * np.arange(2 * n_steps + 1))


def _best_time(fn, repeats: int) -> float:
    best = np.inf
    for _ in range(repeats):
        start = time.perf_counter()
        fn()
        best = min(best, time.perf_counter() - start)
    return best


def _python_rk4(loop, x, motion, h, p, n_steps):
    rhs = loop.rhs
    for k in range(n_steps):
        m0, mh, m1 = motion[2 * k], motion[2 * k + 1], motion[2 * k + 2]
        k1 = np.asarray(rhs(x, m0, p)[0]).ravel()
        k2 = np.asarray(rhs(x + h / 2 * k1, mh, p)[0]).ravel()
        k3 = np.asarray(rhs(x + h / 2 * k2, mh, p)[0]).ravel()
        k4 = np.asarray(rhs(x + h * k3, m1, p)[0]).ravel()
        x = x + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
    return x


def _peak_rss_of_100s_run() -> tuple[float, float]:
    """Peak resident memory [MB] and wall time [s] of `simulate` over 100 s, in a fresh process."""
    code = (
        "import time, numpy as np\n"
        "from isp_codegen.motion import motion_from_spec\n"
        "from isp_codegen.simulate import simulate\n"
        "start = time.perf_counter()\n"
        "simulate('afsmc', motion_from_spec('sine'), 100.0)\n"
        "print(time.perf_counter() - start)\n")
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    # ru_maxrss of the children is in kilobytes on Linux.
    peak_kb = resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss
    return peak_kb / 1024.0, float(proc.stdout.strip().splitlines()[-1])


def run_bench(compiled_steps: int = 200_000, casadi_steps: int = 5_000,
              python_steps: int = 1_000, repeats: int = 3, with_memory: bool = True) -> dict:
    """Measure every figure of `isp bench`; returns a JSON-able dict."""
    loop = closed_loop("afsmc", "full")
    params = AfsmcParams()
    p = loop.parameter_vector(Gimbal(), params, LoopOptions())
    x0 = loop.initial_state(np.zeros(3), params)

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
        compiled_backend = CompiledBackend(loop, cached)
        casadi_backend = CasadiBackend(loop)
        motion = _motion_grid(compiled_steps, STEP)

        t_compiled = _best_time(lambda: compiled_backend.run(
            x0, motion, STEP, p, compiled_steps, 10, 0), repeats)
        t_casadi = _best_time(lambda: casadi_backend.run(
            x0, motion[:2 * casadi_steps + 1], STEP, p, casadi_steps, 10, 0), repeats)
        t_python = _best_time(lambda: _python_rk4(loop, x0, motion, STEP, p, python_steps),
                              repeats)
        # The three agree: the same step, evaluated three ways.
        x_c = compiled_backend.run(x0, motion[:2 * python_steps + 1], STEP, p, python_steps,
                                   10, 0).x
        x_p = _python_rk4(loop, x0, motion, STEP, p, python_steps)
        agreement = float(np.max(np.abs(x_c - x_p)) / np.max(np.abs(x_p)))

    out = {
        "controller": "afsmc", "plant": "full", "step_s": STEP,
        "compiled_steps_per_s": compiled_steps / t_compiled,
        "casadi_steps_per_s": casadi_steps / t_casadi,
        "python_steps_per_s": python_steps / t_python,
        "compile_s_cold": cold.seconds,
        "compile_s_cached": cached.seconds,
        "compiled_vs_python_max_rel_diff": agreement,
    }
    out["compiled_vs_python"] = out["compiled_steps_per_s"] / out["python_steps_per_s"]
    out["compiled_vs_casadi"] = out["compiled_steps_per_s"] / out["casadi_steps_per_s"]
    out["seconds_per_100s_simulated_compiled"] = 1e6 / out["compiled_steps_per_s"]
    if with_memory:
        out["peak_rss_mb_100s"], out["wall_s_100s"] = _peak_rss_of_100s_run()
    return out
