"""The same closed loop integrated the other ways, for `isp bench` to set beside the compiled one.

- :func:`casadi_horizon`: CasADi at its best without C, the whole horizon as one
  ``mapaccum`` of the step the driver runs, evaluated by CasADi's virtual machine
  in one call.
- :class:`PythonLoop`: the way a designer would write it without this tool: the
  model's SymPy expressions (the very ones the generated functions come from,
  ``isp_codegen.derive``) turned into NumPy by ``sympy.lambdify``, the closed
  loop composed in Python as :class:`~isp_codegen.loop.closed_loop.ClosedLoop`
  composes it, and RK4 written out in Python; or that right-hand side handed to
  SciPy's ``solve_ivp`` (:func:`solve_ivp_run`, bounded in wall time).

Every approach flies the afsmc law on the full plant with the same parameters
and the same base motion: the interpolant of the same knots
(``motion.knots.interpolate``) at the same instants, so that they integrate one
model and can be compared to rounding (RK4) or to the adaptive solver's tolerance.
Importing this module imports neither SymPy nor SciPy; building a PythonLoop
runs the derivation (several seconds).
"""
from __future__ import annotations

import time
from dataclasses import dataclass

import casadi as ca
import numpy as np

from ..motion.knots import Knots, interpolate
from .closed_loop import DW_SLICE, MOTION_SIZE, W_SLICE, ClosedLoop
from .integrate import rk4_step


def half_step_motion(knots: Knots, first_step: int, n_steps: int, h: float) -> np.ndarray:
    """The motion [w, dw, specific_force] the driver sees at every half step, shape
    (2 n + 1, MOTION_SIZE)."""
    return interpolate(knots, (first_step + 0.5 * np.arange(2 * n_steps + 1)) * h)


# --- CasADi without C ----------------------------------------------------------------------

def casadi_horizon(loop: ClosedLoop, n_steps: int) -> ca.Function:
    """``F(x0, motion (3 MOTION_SIZE, n), pp) -> x (nx, n)``: n steps as one ``mapaccum``.

    Column k of ``motion`` stacks the motion at the start, middle and end of
    step k; ``pp`` is ``loop.prepare(h, p)``; column k of the result is the
    state after step k.
    """
    step = loop.step_hoisted
    x = ca.SX.sym("x", loop.state.size)
    size = MOTION_SIZE
    m = ca.SX.sym("m", 3 * size)
    pp = ca.SX.sym("pp", loop.prepare.numel_out(0))
    one = ca.Function("one_step", [x, m, pp], [step(x, m[0:size], m[size:2 * size],
                                                     m[2 * size:3 * size], pp)[0]])
    horizon = one.mapaccum("horizon", n_steps)
    return horizon


def casadi_motion_columns(grid: np.ndarray) -> np.ndarray:
    """The half-step motion grid (2 n + 1, MOTION_SIZE) as mapaccum's columns
    (3 MOTION_SIZE, n)."""
    return np.vstack([grid[0:-1:2].T, grid[1::2].T, grid[2::2].T])


def casadi_run(loop: ClosedLoop, horizon: ca.Function, x0: np.ndarray, grid: np.ndarray,
               h: float, p: np.ndarray) -> np.ndarray:
    """The state after the horizon's steps, from CasADi's virtual machine."""
    n = horizon.size2_in(1)
    pp = np.repeat(np.array(loop.prepare(h, p)), n, axis=1)
    out = horizon(x0, casadi_motion_columns(grid), pp)
    return np.array(out[:, -1]).ravel()


# --- Python over lambdify'd SymPy ----------------------------------------------------------

class PythonLoop:
    """The afsmc closed loop on the full plant, in NumPy from lambdify'd SymPy.

    Built from the derivation's ``dynamics_full``, ``los_rates`` and ``afsmc_law``
    expressions (the paper's gimbal, whose preset the loop must fly: its bodies'
    principal moments are the paper's ``inertia``); ``setup_s`` is how long the
    derivation and lambdify took [s].
    """

    def __init__(self, loop: ClosedLoop):
        if loop.controller != "afsmc" or loop.plant != "full" or loop.sampled:
            raise ValueError("PythonLoop flies the continuous afsmc loop on the full plant")
        if not loop.gimbal.is_paper:
            raise ValueError("PythonLoop flies the paper's gimbal (its derivation's functions)")
        import sympy as sp

        from ..derive.functions import derive_all

        start = time.perf_counter()
        specs = derive_all().functions
        self._f = {}
        for name in ("dynamics_full", "los_rates", "afsmc_law"):
            spec = specs[name]
            self._f[name] = sp.lambdify([symbols for _, symbols in spec.inputs],
                                        spec.explicit_outputs(), "numpy", cse=True)
        self.loop = loop
        self.setup_s = time.perf_counter() - start

    def rhs(self, x: np.ndarray, motion: np.ndarray, p: np.ndarray) -> np.ndarray:
        """dx/dt at state x, motion [w, dw, ...] (MOTION_SIZE,), parameters p: ClosedLoop's
        rhs (the paper's balanced gimbal, which the specific force does not enter)."""
        xs, ps = self.loop.state.split(x), self.loop.params.split(p)
        w, dw = motion[W_SLICE], motion[DW_SLICE]
        dq_ref, ddq_ref = self._f["los_rates"](xs["q_ref"], w, dw)
        dq_ref = np.ravel(dq_ref)
        e, de = xs["q"] - xs["q_ref"], xs["dq"] - dq_ref
        tau, dsigma, df, _, _ = self._f["afsmc_law"](
            e, de, xs["sigma"], xs["f"], ps["c"], ps["a"], ps["gamma"], ps["eta"], ps["leak"],
            ps["breakpoints"], ps["outputs"], ps["f0"], ps["f_leak"], ps["e_mod"],
            ps["f_bound"], ps["sigma_max"])
        limit = ps["torque_limit"]
        tau = np.clip(np.ravel(tau), -limit, limit)
        if ps["friction_smoothing"][0] > 0:
            raise ValueError("PythonLoop flies the plant's own Coulomb friction only")
        moments = np.asarray(ps["body_inertia"]).reshape(3, 6)[:, :3].ravel()  # I_Rx .. I_Yz
        (ddq,) = self._f["dynamics_full"](xs["q"], xs["dq"], w, dw, tau, moments,
                                           ps["viscous"], ps["coulomb"])
        return np.concatenate([xs["dq"], np.ravel(ddq), dq_ref, np.ravel(dsigma), np.ravel(df)])

    def rk4(self, x: np.ndarray, grid: np.ndarray, h: float, p: np.ndarray,
            n_steps: int) -> np.ndarray:
        """n_steps of RK4 from x over the half-step motion grid (2 n + 1, MOTION_SIZE)."""
        def rhs(state, motion):
            return self.rhs(state, motion, p)

        for k in range(n_steps):
            x = rk4_step(rhs, x, grid[2 * k], grid[2 * k + 1], grid[2 * k + 2], h)[0]
        return x


@dataclass(frozen=True)
class IvpResult:
    """What :func:`solve_ivp_run` reached."""

    finished: bool          # it covered the whole horizon within the time bound
    t_reached: float        # [s] of simulated time
    x: np.ndarray | None    # state at the horizon (None when not finished)
    rhs_evaluations: int
    wall_s: float
    cpu_s: float            # CPU time of the calling thread


class _OutOfTime(Exception):
    pass


def solve_ivp_run(python: PythonLoop, knots: Knots, x0: np.ndarray, p: np.ndarray,
                  duration: float, budget_s: float, rtol: float = 1e-10,
                  atol: float = 1e-12) -> IvpResult:
    """SciPy's RK45 on the same right-hand side, stopped after ``budget_s`` of wall time.

    The motion is the same interpolant the driver uses, evaluated at whatever
    instants the adaptive solver asks for.
    """
    from scipy.integrate import solve_ivp

    start, cpu_start = time.perf_counter(), time.thread_time()
    reached = [0.0]
    count = [0]

    def fun(t, x):
        count[0] += 1
        if count[0] % 64 == 0 and time.perf_counter() - start > budget_s:
            raise _OutOfTime
        reached[0] = max(reached[0], t)
        return python.rhs(x, interpolate(knots, np.array([t]))[0], p)

    try:
        sol = solve_ivp(fun, (0.0, duration), x0, method="RK45", rtol=rtol, atol=atol)
    except _OutOfTime:
        return IvpResult(False, reached[0], None, count[0], time.perf_counter() - start,
                         time.thread_time() - cpu_start)
    wall, cpu = time.perf_counter() - start, time.thread_time() - cpu_start
    if not sol.success:
        return IvpResult(False, float(sol.t[-1]), None, count[0], wall, cpu)
    return IvpResult(True, duration, sol.y[:, -1], count[0], wall, cpu)
