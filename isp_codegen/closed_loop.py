"""The closed loop, composed in CasADi from the generated functions.

State x = [q, dq, q_ref, z] with z the controller's states (sigma and f for the
sliding-mode laws, the error integral for PID). The reference q_ref is the
line of sight held inertially still: it is integrated from the generated
``los_rates`` along with the plant, from the angles that point the camera at
its target at t = 0.

One RK4 step is a CasADi function of (x, the base motion at t, t + h/2, t + h,
h, p), where p packs every parameter (gimbal, friction options, controller) so
that changing a parameter never needs a new compile. What the driver runs is
that step split by ``rewrite.split_step``: ``prepare(h, p) -> pp`` once per run
and ``step_hoisted(x, motions, pp)`` once per step (``hoist=False`` keeps the step
as composed, split trivially, pp = [h, p]: the baseline ``isp bench`` compares
against). The C of these and of the logged outputs is what ``compiled`` turns
into a driver loop.

A sampled controller (``sampled=True``) runs at its own period T_s, a whole
number of steps: at each sample it computes the torque from the current errors,
holds it (zero-order hold, state ``tau_held``) and advances its adaptive states
by forward Euler over T_s, the way a digital implementation does; between
samples the plant and the reference are integrated with the held torque.

Why the default step is 1e-4 s: the paper's gains put the fastest closed-loop
poles at -15015 rad/s for afsmc (roll: (a + f0 k)/I_Rx with the fuzzy term's
slope k = 5 N m s/rad beside a = 1), -5022 rad/s for pid (kd/I_Rx) and -2515
rad/s for smc (a/I_Rx, its sign term having no slope). RK4 is stable for
h |lambda| < 2.785 on the negative real axis, so afsmc diverges above
1.855e-4 s and pid above 5.55e-4 s; smc, sampled at 1/step, above 8.0e-4 s (the
zero-order-hold limit). ``isp analyze`` computes these from the linearized
loop and ``simulate`` warns before a step beyond them.
"""
from __future__ import annotations

from dataclasses import dataclass

import casadi as ca
import numpy as np

from . import model
from .params import CONTROLLERS, PLANTS, AfsmcParams, Gimbal, PidGains
from .rewrite import SplitStep, split_step
from .run_spec import LoopOptions

#: Base motion at one instant: [p, q, r, dp, dq, dr].
MOTION_SIZE = 6


@dataclass(frozen=True)
class Block:
    name: str
    size: int
    shape: tuple[int, ...] = ()

    @property
    def array_shape(self) -> tuple[int, ...]:
        return self.shape or (self.size,)


class Layout:
    """Named blocks packed into one flat vector (state, parameters, outputs)."""

    def __init__(self, blocks: list[Block]):
        self.blocks = blocks
        self.offsets = {}
        offset = 0
        for block in blocks:
            self.offsets[block.name] = (offset, block)
            offset += block.size
        self.size = offset

    def split(self, flat):
        """Symbolic or numeric views of each block; along the last axis for arrays."""
        out = {}
        for name, (offset, block) in self.offsets.items():
            out[name] = flat[..., offset:offset + block.size] if isinstance(flat, np.ndarray) \
                else flat[offset:offset + block.size]
        return out

    def pack(self, values: dict[str, np.ndarray]) -> np.ndarray:
        flat = np.zeros(self.size)
        for name, (offset, block) in self.offsets.items():
            value = np.asarray(values[name], dtype=float).reshape(-1)
            if value.size != block.size:
                raise ValueError(f"{name} needs {block.size} values, got {value.size}")
            flat[offset:offset + block.size] = value
        return flat

    def unpack_log(self, flat: np.ndarray) -> dict[str, np.ndarray]:
        """Split a log of shape (n, size) into arrays of shape (n, *block shape)."""
        return {name: flat[:, offset:offset + block.size].reshape(len(flat), *block.array_shape)
                for name, (offset, block) in self.offsets.items()}


_SLIDING_PARAMS = [Block("c", 3), Block("a", 3), Block("gamma", 9), Block("eta", 3),
                   Block("leak", 3), Block("breakpoints", 21), Block("outputs", 15)]
_PID_PARAMS = [Block("kp", 3), Block("ki", 3), Block("kd", 3)]
_COMMON_PARAMS = [Block("inertia", 9), Block("viscous", 3), Block("coulomb", 3),
                  # > 0: Coulomb friction F tanh(dq / eps) instead of F sign(dq) [rad/s]
                  Block("friction_smoothing", 1),
                  Block("torque_limit", 3)]      # |tau_i| <= limit_i [N m]; inf: none


class ClosedLoop:
    """The closed loop of one controller on one plant, as CasADi functions."""

    def __init__(self, controller: str, plant: str = "full", sampled: bool = False,
                 hoist: bool = True):
        if controller not in CONTROLLERS:
            raise ValueError(f"unknown controller {controller!r}; choose from {CONTROLLERS}")
        if plant not in PLANTS:
            raise ValueError(f"unknown plant {plant!r}; choose from {PLANTS}")
        self.controller, self.plant, self.sampled = controller, plant, sampled
        self.hoist = hoist
        sliding = controller != "pid"
        self.law = model.load("pid_law" if controller == "pid" else f"{controller}_law")
        law_states = [Block("sigma", 3), Block("f", 9, (3, 3))] if sliding \
            else [Block("integral", 3)]
        held = [Block("tau_held", 3)] if sampled else []
        self.state = Layout([Block("q", 3), Block("dq", 3), Block("q_ref", 3), *law_states,
                             *held])
        self.law_state_names = [b.name for b in law_states]
        sample = [Block("sample_time", 1)] if sampled else []   # [s]
        self.params = Layout(_COMMON_PARAMS + (_SLIDING_PARAMS if sliding else _PID_PARAMS)
                             + sample)
        extras = [Block("s", 3), Block("u_f", 3)] if sliding else []
        self.outputs = Layout([Block("tau", 3), Block("dq_ref", 3), Block("ddq_ref", 3),
                               *extras])
        self._build()

    # -- composition --------------------------------------------------------------
    def _law(self, e, de, x, p):
        law_in = {"e": e, "de": de}
        for name in self.law.name_in():
            if name in law_in:
                continue
            law_in[name] = x[name] if name in x else p[name]
        return self.law(**law_in)

    def _controller(self, x, p, los):
        """The law at state x: (limited torque, controller state rates, logged extras)."""
        e, de = x["q"] - x["q_ref"], x["dq"] - los["dq"]
        law = self._law(e, de, x, p)
        limit = p["torque_limit"]
        tau = ca.fmin(ca.fmax(law["tau"], -limit), limit)
        if self.controller == "pid":
            return tau, [law["dintegral"]], []
        return tau, [law["dsigma"], law["df"]], [law["s"], law["u_f"]]

    def _rhs_and_outputs(self, xs, motion, ps):
        x, p = self.state.split(xs), self.params.split(ps)
        w, dw = motion[:3], motion[3:]
        los = model.load("los_rates")(q=x["q_ref"], w=w, dw=dw)
        tau, dz, extras = self._controller(x, p, los)
        if self.sampled:  # held between samples: the controller's states do not move
            tau = x["tau_held"]
            dz = [ca.SX.zeros(v.shape) for v in dz] + [ca.SX.zeros(3)]
        smooth = p["friction_smoothing"]
        # Smooth Coulomb friction is added as a torque with the plant's own Coulomb
        # term switched off: -F tanh(dq/eps) in place of -F sign(dq).
        smoothing_on = smooth > 0
        smooth_friction = -p["coulomb"] * ca.tanh(x["dq"] / ca.fmax(smooth, 1e-300))
        plant_tau = tau + ca.if_else(smoothing_on, smooth_friction, ca.DM.zeros(3))
        plant_coulomb = ca.if_else(smoothing_on, ca.DM.zeros(3), p["coulomb"])
        ddq = model.load(f"dynamics_{self.plant}")(
            q=x["q"], dq=x["dq"], w=w, dw=dw, tau=plant_tau, inertia=p["inertia"],
            viscous=p["viscous"], coulomb=plant_coulomb)["ddq"]
        rhs = ca.vertcat(x["dq"], ddq, los["dq"], *dz)
        outputs = ca.vertcat(tau, los["dq"], los["ddq"], *extras)
        return rhs, outputs

    def _build(self):
        xs = ca.SX.sym("x", self.state.size)
        ps = ca.SX.sym("p", self.params.size)
        m0, m_half, m1 = (ca.SX.sym(n, MOTION_SIZE) for n in ("motion0", "motion_half", "motion1"))
        h = ca.SX.sym("h")
        f = ca.Function("rhs", [xs, m0, ps], list(self._rhs_and_outputs(xs, m0, ps)))
        k1, y1 = f(xs, m0, ps)
        k2, y2 = f(xs + h / 2 * k1, m_half, ps)
        k3, y3 = f(xs + h / 2 * k2, m_half, ps)
        k4, y4 = f(xs + h * k3, m1, ps)
        x_next = xs + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
        # The torque this step integrates, weighted as RK4 weights the stages (the
        # held torque itself for a sampled controller): what the torque statistics use.
        tau_step = (y1[:3] + 2 * y2[:3] + 2 * y3[:3] + y4[:3]) / 6
        self.rhs = f
        self.step = ca.Function("isp_cl_step", [xs, m0, m_half, m1, h, ps], [x_next, tau_step],
                                ["x", "motion0", "motion_half", "motion1", "h", "p"],
                                ["x_next", "tau_step"])
        self.output = ca.Function("isp_cl_output", [xs, m0, ps], [f(xs, m0, ps)[1]],
                                  ["x", "motion", "p"], ["y"])
        self.sample = self._sample_function(xs, m0, ps) if self.sampled else None
        # What the driver runs: the step split into once per run and once per step.
        split = split_step(self.step, ("h", "p"), "isp_cl") if self.hoist \
            else _unsplit(self.step, xs, (m0, m_half, m1), h, ps)
        self.prepare, self.step_hoisted = split.prepare, split.step

    def _sample_function(self, xs, motion, ps) -> ca.Function:
        """x at a sample instant: new held torque, states advanced by forward Euler over T_s."""
        x, p = self.state.split(xs), self.params.split(ps)
        los = model.load("los_rates")(q=x["q_ref"], w=motion[:3], dw=motion[3:])
        tau, dz, _ = self._controller(x, p, los)
        sample_time = p["sample_time"]
        new_states = [x[name] + sample_time * rate
                      for name, rate in zip(self.law_state_names, dz)]
        x_new = ca.vertcat(x["q"], x["dq"], x["q_ref"], *new_states, tau)
        return ca.Function("isp_cl_sample", [xs, motion, ps], [x_new],
                           ["x", "motion", "p"], ["x_sampled"])

    # -- numbers ------------------------------------------------------------------
    def parameter_vector(self, gimbal: Gimbal, law_params, options: LoopOptions,
                         sample_time: float | None = None) -> np.ndarray:
        values = {"inertia": gimbal.inertia, "viscous": gimbal.viscous,
                  "coulomb": gimbal.coulomb,
                  "friction_smoothing": [options.friction_smoothing],
                  "torque_limit": options.torque_limit}
        if self.sampled:
            values["sample_time"] = [sample_time]
        if self.controller == "pid":
            if not isinstance(law_params, PidGains):
                raise TypeError("pid needs PidGains")
            values.update(kp=law_params.kp, ki=law_params.ki, kd=law_params.kd)
        else:
            if not isinstance(law_params, AfsmcParams):
                raise TypeError(f"{self.controller} needs AfsmcParams")
            values.update(c=law_params.c, a=law_params.a, gamma=law_params.gamma,
                          eta=law_params.eta, leak=law_params.sigma_leak,
                          breakpoints=law_params.breakpoints, outputs=law_params.outputs)
        return self.params.pack(values)

    def initial_state(self, q0: np.ndarray, law_params, dq0=None) -> np.ndarray:
        """Plant on the reference angles q0 [rad], moving at dq0 [rad/s] (default: at rest).

        ``simulate`` passes the reference's own rates as dq0 by default, so that the
        plant starts exactly on the reference; at rest is the paper's zero initial
        conditions (``[simulation] start = "rest"``).
        """
        dq0 = np.zeros(3) if dq0 is None else dq0
        values = {"q": q0, "dq": dq0, "q_ref": q0}
        if self.controller == "pid":
            values["integral"] = np.zeros(3)
        else:
            values.update(sigma=law_params.sigma0, f=law_params.f0)
        if self.sampled:
            values["tau_held"] = np.zeros(3)  # the first sample, at t = 0, sets it
        return self.state.pack(values)


def _unsplit(step: ca.Function, xs, motions, h, ps) -> SplitStep:
    """The step in the split form without hoisting anything: pp = [h, p]."""
    pp = ca.SX.sym("pp", 1 + ps.numel())
    prepare = ca.Function("isp_cl_prepare", [h, ps], [ca.vertcat(h, ps)], ["h", "p"], ["pp"])
    out = step(xs, *motions, pp[0], pp[1:])
    hoisted = ca.Function("isp_cl_hoisted", [xs, *motions, pp], out,
                          ["x", "motion0", "motion_half", "motion1", "pp"], step.name_out())
    return SplitStep(prepare, hoisted, 0)
