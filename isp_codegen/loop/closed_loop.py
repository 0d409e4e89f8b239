"""The closed loop, composed in CasADi from the generated functions.

State x = [q, dq, q_ref, z] with z the controller's states (sigma and f for the
sliding-mode laws, the error integral for PID). The reference q_ref is the
line of sight held inertially still: it is integrated from the generated
``los_rates`` along with the plant, from the angles that point the camera at
its target at t = 0.

Every loop flies one gimbal (``gimbal=GimbalModel``, any preset or file, 2 or 3
joints; None is the ``paper`` preset): its generated ``dynamics`` and
``los_rates``, with its body parameters (``body_inertia``, ``mass``, ``com``,
``viscous``, ``coulomb``) in p and the base's specific force in the motion. On
the ``paper`` preset it flies the paper's own functions' loop to rounding (the
tests hold the two together at about 1e-14).

The ``simplified`` plant is the paper's Eq. 12 (``dynamics_simplified``, the
paper's generated function), flown on the same layout. Eq. 12 and the
assumptions behind it are statements about the paper's chain (yaw(z) -> pitch(y)
-> roll(x)) of balanced bodies with principal inertias: its terms are that
chain's A-terms with some dropped. Another chain has no such terms to drop, so
the simplified plant is not generated for other gimbals: it flies only on a
gimbal of the paper's chain whose bodies are balanced and principal (the
``paper`` preset, or a file like it), and ``isp verify`` measures what the
simplification costs on any gimbal.

The body parameters that the gimbal's file sets to exactly zero (products of
inertia of principal bodies, the mass and centre of mass of balanced ones) are
structural zeros of the loop: they enter its expressions as 0, so CasADi drops
their terms (a balanced, principal gimbal's dynamics shrink from 522 to 229
operations, fewer than the paper's own 269). The others stay parameters in p:
the paper preset's nine moments and friction, set by [gimbal], change without
a new compile. :meth:`ClosedLoop.parameter_vector` refuses bodies that are not
zero where the loop's structure is. A model with free bodies
(``GimbalModel.with_free_bodies``, what a sweep that varies them flies) keeps
those components in p even where its file has zeros.

Every block of the state, the parameters and the outputs has one entry per
joint, in state order (from the camera inward). The controller laws are
generated for three axes (``afsmc_law``, ``smc_law``, ``pid_law``); on a
two-joint gimbal the joints' errors, states and parameters are embedded in the
first rows of the three-axis law, the third row idle (zero error, no gains, no
cross gains, f and gamma zero in its row and column), so the two joints get
exactly the law's two-axis form (:func:`law_on_joints`).

A law written in Python (``isp_codegen.laws``: the built-in ``none``, a user's
``PATH.py:FUNCTION``) is composed the same way: evaluated on this loop's symbols
(``law_inputs.LawInputs``: the joints, the reference and its rates from
``los_rates``, the base motion, its parameters and states, the gimbal's generated
functions with the bodies of p bound), its torque limited as the built-ins' is and
its states integrated with the plant. Its parameters are blocks ``law.<name>`` of p,
one entry per joint; a law that reads the time gets it as a state ``t`` (dt/dt = 1,
which RK4 integrates exactly).

Joint friction follows each joint's model in the gimbal file (``friction``:
``gimbal_file.FRICTION_MODELS``). A gimbal of "sign" joints only (every preset) flies
the loop described above, unchanged: -D dq - F sign(dq) inside the generated
dynamics (or F tanh(dq / eps) with ``friction_smoothing``). A "lugre" joint adds its
bristle deflection z [rad] to the state (block ``bristle``) and its torque
-(sigma0 z + sigma1 dz/dt) to the plant's (sigma2 dq is the joint's viscous term). A
"stick-slip" joint adds its mode to the state (block ``friction_mode``: -1 slipping
backward, 0 stuck, +1 slipping forward), constant within a step: slipping, its
friction is -mode F(dq), F the Stribeck curve; stuck, its rate and acceleration are
exactly zero, the other joints' accelerations solve M ddq = h with that constraint
(the stuck rows of M ddq = h replaced by ddq_k = 0), and the constraint torque
(M ddq - h)_k is the friction that holds it. ``friction`` (x, motion, p -> g, hold)
gives each joint's event function g (slipping: mode dq; stuck: F_s - |hold|; other
joints: 1) and holding torque: the driver (``friction_events``) locates the instant
inside a step where a g crosses zero, switches the modes there and integrates the
rest of the step. The outputs then carry ``friction`` too, each joint's friction
torque beside its viscous one [N m].

The plant at each joint beyond its rigid body (``plant_elements``: a two-mass rotor and
shaft, the motor's electrics with its current loop and bus voltage, cogging, the cable
harness, the drive's notch) comes from the gimbal file's per-joint keys: the joints that
set them get their states after ``q_ref`` and their parameters after the bodies, the
controller's torque passes through them to the dynamics' tau, and their torques are
logged after the other outputs. A gimbal whose joints set none composes nothing of it:
its loop is the same graph as before.

One RK4 step is a CasADi function of (x, the base motion at t, t + h/2, t + h,
h, p), where p packs every parameter (gimbal, friction options, controller) so
that changing a parameter never needs a new compile. The base motion at one
instant is [w, dw, specific_force] (:data:`MOTION_SIZE`). What the driver runs is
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

The hardware loop (``hardware=True``, :mod:`isp_codegen.board.hardware`) is this loop with
the law taken out: the embedded C controller, sampled by the hardware driver through
its sensor models, writes the held command ``tau_held``; the step integrates the
plant and the reference under it, through the motor's first-order lag of rate
``motor_rate`` [rad/s] (state ``tau_motor``, the motor's torque at the step's start;
0: no lag, the motor applies the command). The lag is integrated exactly over each
step, the command being constant within it: tau(t0 + s) = u + (tau(t0) - u)
exp(-motor_rate s), so each RK4 stage gets the torque at its own instant, and
``tau_motor`` after the step is tau(t0 + h). It has no law states, no law
parameters and no ``sample`` function (the driver samples the C).

Why the default step is 1e-4 s: the paper's gains put the fastest closed-loop
poles at -15015 rad/s for afsmc (roll: (a + f0 k)/I_Rx with the fuzzy term's
slope k = 5 N m s/rad beside a = 1), -5022 rad/s for pid (kd/I_Rx) and -2515
rad/s for smc (a/I_Rx, its sign term having no slope). RK4 is stable for
h |lambda| < 2.785 on the negative real axis, so afsmc diverges above
1.855e-4 s and pid above 5.55e-4 s; smc, sampled at 1/step, above 8.0e-4 s (the
zero-order-hold limit). ``isp analyze`` computes these from the linearized
loop and ``simulate`` warns before a step beyond them.
A gimbal's default gains keep those poles (see ``gimbal_model``).
"""
from __future__ import annotations

from dataclasses import dataclass

import casadi as ca
import numpy as np

from .. import model
from ..controllers import controller_info
from ..gimbal.gimbal_model import GimbalModel, gimbal_model
from ..laws import Law, LawParams
from ..params import PLANTS, AfsmcParams, PidGains
from .integrate import rk4_average, rk4_step
from .law_inputs import LawInputs, evaluate
from .plant_elements import PlantElements
from .rewrite import SplitStep, split_step
from .run_spec import LoopOptions

#: Base motion at one instant: [p, q, r, dp, dq, dr, f_x, f_y, f_z]: the body rates w
#: of B in B [rad/s], their derivatives dw [rad/s^2] and the specific force at O in B
#: [m/s^2] (what an accelerometer at O reads, a_O - g).
MOTION_SIZE = 9
#: Where each part of a motion row starts and ends.
W_SLICE, DW_SLICE, SPECIFIC_FORCE_SLICE = slice(0, 3), slice(3, 6), slice(6, 9)
#: Axes of the generated controller laws: a gimbal of fewer joints idles the last rows.
LAW_AXES = 3
#: Breakpoints of an idle row of the sliding-mode laws: any strictly increasing seven
#: (its s is 0 and its outputs 0, so they only keep the fuzzy weights defined).
_IDLE_BREAKPOINTS = (-3.0, -2.0, -1.0, 0.0, 1.0, 2.0, 3.0)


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


def _sliding_params(n: int) -> list[Block]:
    return [Block("c", n), Block("a", n), Block("gamma", n * n), Block("eta", n),
            Block("leak", n), Block("breakpoints", 7 * n), Block("outputs", 5 * n),
            Block("f0", n * n), Block("f_leak", n), Block("e_mod", n), Block("f_bound", n),
            Block("sigma_max", n)]


def _pid_params(n: int) -> list[Block]:
    return [Block("kp", n), Block("ki", n), Block("kd", n)]


def _body_params(n: int) -> list[Block]:
    return [Block("body_inertia", 6 * n), Block("mass", n), Block("com", 3 * n),
            Block("viscous", n), Block("coulomb", n)]


#: Of each joint's six ``body_inertia`` components [Ixx, Iyy, Izz, Ixy, Ixz, Iyz], the
#: principal moments: what the paper's ``inertia`` (9) lists per body, roll to yaw.
_MOMENTS = (0, 1, 2)


#: Body parameters whose zeros in a gimbal's file are structural zeros of its loop.
_STRUCTURAL = ("body_inertia", "mass", "com")


def _friction_params(n: int) -> list[Block]:
    """The non-"sign" friction models' parameters (``GimbalDescription.friction_parameters``):
    breakaway F_s [N m], Stribeck velocity v_s [rad/s], LuGre's sigma0 [N m/rad] and
    sigma1 [N m s/rad]."""
    return [Block("breakaway", n), Block("stribeck_velocity", n), Block("sigma0", n),
            Block("sigma1", n)]


def _common_params(n: int) -> list[Block]:
    # > 0: Coulomb friction F tanh(dq / eps) instead of F sign(dq) [rad/s]
    return [Block("friction_smoothing", 1),
            Block("torque_limit", n)]      # |tau_i| <= limit_i [N m]; inf: none


def idle_padded(name: str, value, n: int):
    """A law input for n joints, padded to the law's three axes with an idle last row
    (no error, no gain, no cross gain): the three-axis law is then the n-axis law.

    ``value``: the input for n joints (n, n x n row-major for ``f`` and ``gamma``,
    7 n for ``breakpoints``, 5 n for ``outputs``), CasADi or NumPy.
    """
    idle = LAW_AXES - n
    if idle == 0:
        return value
    if name in ("f", "f0", "gamma"):  # n x n row-major -> 3 x 3, zero rows and columns
        rows = [ca.vertcat(value[n * i:n * (i + 1)], ca.DM.zeros(idle)) for i in range(n)]
        return ca.vertcat(*rows, ca.DM.zeros(LAW_AXES * idle))
    if name == "breakpoints":
        return ca.vertcat(value, ca.DM(list(_IDLE_BREAKPOINTS) * idle))
    if name == "outputs":
        return ca.vertcat(value, ca.DM.zeros(5 * idle))
    return ca.vertcat(value, ca.DM.zeros(idle))


def law_on_joints(law: ca.Function, inputs: dict, n: int) -> dict:
    """A generated three-axis law evaluated on n joints: its inputs padded with idle rows
    (:func:`idle_padded`), its outputs cut to the joints' rows (``df``: the n x n block
    of the row-major 3 x 3)."""
    if n == LAW_AXES:
        return law(**inputs)
    out = law(**{name: idle_padded(name, value, n) for name, value in inputs.items()})
    return {name: ca.vertcat(*[value[LAW_AXES * i:LAW_AXES * i + n] for i in range(n)])
            if name == "df" else value[:n] for name, value in out.items()}


class ClosedLoop:
    """The closed loop of one controller on one plant, as CasADi functions.

    Parameters
    ----------
    controller : "afsmc", "pid", "smc", or a law written in Python by its name ("none",
        a user's loaded law: see the module docstring).
    plant : "full", or "simplified" (the paper's Eq. 12: on the paper's chain of balanced,
        principal bodies only; see the module docstring).
    sampled : the controller sampled with zero-order hold (see the module docstring).
    gimbal : GimbalModel, optional
        The gimbal flown; None: the ``paper`` preset.
    hoist : split the step with what depends on h and p alone hoisted out (False: the
        step as composed, the baseline ``isp bench`` compares against).
    hardware : the hardware loop's mode (see the module docstring): the law is the
        embedded C's, outside the loop; implies ``sampled``.
    """

    def __init__(self, controller: str, plant: str = "full", sampled: bool = False,
                 gimbal: GimbalModel | None = None, hoist: bool = True, hardware: bool = False):
        info = controller_info(controller)
        if plant not in PLANTS:
            raise ValueError(f"unknown plant {plant!r}; choose from {PLANTS}")
        gimbal = gimbal_model(gimbal)
        sampled = sampled or hardware
        self.controller, self.plant, self.sampled = controller, plant, sampled
        self.hardware = hardware
        self.gimbal = gimbal
        self.n = n = gimbal.n
        self.hoist = hoist
        self.info = info
        #: Each joint's friction model (state order), ``gimbal_file.FRICTION_MODELS``.
        self.friction_models = gimbal.description.friction_models()
        #: Whether a joint's friction is stick-slip, its events located by the driver.
        self.friction_events = "stick-slip" in self.friction_models
        friction_plain = self.friction_models == ("sign",) * n
        friction_states = ([Block("friction_mode", n), Block("friction_event_t", n)]
                           if self.friction_events else []) + \
            ([Block("bristle", n)] if "lugre" in self.friction_models else [])
        #: A law written in Python (``laws.Law``: ``none`` or a user's), else None.
        self.written = info.user_law
        self.law = None if self.written else model.load(info.law)
        law_states = [Block(name, n, ()) if shape == "n" else Block(name, n * n, (n, n))
                      for name, shape in info.states]
        if hardware:  # the embedded C holds the law's states; the motor's torque [N m]
            law_states = []
        held = ([Block("tau_held", n)] + ([Block("tau_motor", n)] if hardware else [])) \
            if sampled else []
        #: Time [s] as a state (dt/dt = 1, exact under RK4), for a written law that reads t.
        self.uses_time = bool(self.written) and not hardware and \
            law_reads_time(self.written, gimbal)
        clock = [Block("t", 1)] if self.uses_time else []
        # The friction states before the held torque: the linearization's held loop is
        # this loop's state with tau_held appended.
        #: The motor, shaft, cogging and cable of the joints whose file sets them
        #: (``plant_elements``); inactive on today's ideal joints, which it leaves alone.
        self.elements = PlantElements(gimbal)
        plant_states = [Block(name, 1) for name in self.elements.state_names()]
        self.state = Layout([Block("q", n), Block("dq", n), Block("q_ref", n), *plant_states,
                             *law_states, *friction_states, *held, *clock])
        self.law_state_names = [b.name for b in law_states]
        sample = [Block("sample_time", 1)] if sampled else []   # [s]
        if self.written:
            law_params = [Block(WRITTEN_PARAM + name, n) for name in self.written.params]
        else:
            law_params = _sliding_params(n) if info.sliding else _pid_params(n)
        common = _common_params(n)
        if hardware:  # the law's parameters and torque limit are the C's; the motor
            # lag's rate [rad/s]
            law_params, sample, common = [], [Block("motor_rate", 1)], common[:1]
        friction_params = [] if friction_plain else _friction_params(n)
        plant_params = [Block(name, 1) for name in self.elements.param_names()]
        self.params = Layout(_body_params(n) + friction_params + plant_params + common
                             + law_params + sample)
        extras = [Block("s", n), Block("u_f", n)] if info.sliding and not hardware else []
        extras += [] if friction_plain else [Block("friction", n)]
        plant_outputs = [Block(name, n) for name in self.elements.output_names()]
        self.outputs = Layout([Block("tau", n), Block("dq_ref", n), Block("ddq_ref", n),
                               *extras, *plant_outputs])
        self.los_rates = gimbal.function("los_rates")
        if self.friction_models != ("sign",) * n and plant == "simplified":
            raise ValueError(f"the simplified plant (Eq. 12) has sign() friction only; the "
                             f"gimbal {gimbal.name} has {', '.join(self.friction_models)}")
        #: Which body parameters are not structural zeros (see the module docstring):
        #: the file's non-zeros and what the model frees (``with_free_bodies``).
        free = gimbal.free_bodies
        self.structure = {name: (value != 0) | free.get(name, np.zeros(value.size, bool))
                          for name, value in gimbal.body_parameters().items()
                          if name in _STRUCTURAL}
        if plant == "simplified":
            _check_simplified(gimbal, self.structure)
            self.dynamics = model.load("dynamics_simplified")
        else:
            self.dynamics = gimbal.function("dynamics")
        self._build()

    @property
    def joints(self) -> tuple[str, ...]:
        """Joint names in state order."""
        return self.gimbal.joints

    @property
    def key(self) -> str:
        """Identifies the loop's functions: the gimbal's (and the plant's, when simplified)."""
        return self.gimbal.loop_key + ("-simplified" if self.plant == "simplified" else "")

    # -- composition --------------------------------------------------------------
    def _law(self, e, de, x, p):
        """The three-axis law on this loop's n joints, its outputs cut to n rows."""
        given = {"e": e, "de": de}
        for name in self.law.name_in():
            if name not in given:
                given[name] = x[name] if name in x else p[name]
        return law_on_joints(self.law, given, self.n)

    def _controller(self, x, p, los, motion):
        """The law at state x: (limited torque, controller state rates, logged extras)."""
        limit = p["torque_limit"]
        if self.written:
            raw, rates = evaluate(self.written, self._law_inputs(x, p, los, motion))
            tau = ca.fmin(ca.fmax(raw, -limit), limit)
            return tau, [rates[name] for name in self.law_state_names], []
        e, de = x["q"] - x["q_ref"], x["dq"] - los["dq"]
        law = self._law(e, de, x, p)
        tau = ca.fmin(ca.fmax(law["tau"], -limit), limit)
        rates = [law[f"d{name}"] for name in self.law_state_names]
        return tau, rates, ([law["s"], law["u_f"]] if self.info.sliding else [])

    def _law_inputs(self, x, p, los, motion) -> LawInputs:
        """What a written law sees at state x (``law_inputs.LawInputs``)."""
        return LawInputs(
            q=x["q"], dq=x["dq"], q_ref=x["q_ref"], dq_ref=los["dq"], ddq_ref=los["ddq"],
            w=motion[W_SLICE], dw=motion[DW_SLICE], specific_force=motion[SPECIFIC_FORCE_SLICE],
            t=x["t"] if self.uses_time else ca.SX(0.0),
            params={name: p[WRITTEN_PARAM + name] for name in self.written.params},
            states={name: x[name] for name in self.law_state_names},
            gimbal=self.gimbal, bodies=self._bodies(p), law=self.written.name)

    def _bodies(self, p) -> dict:
        """The body parameters in p, with the loop's structural zeros as zeros."""
        bodies = {name: ca.vertcat(*[p[name][i] if keep else 0.0 for i, keep in enumerate(mask)])
                  for name, mask in self.structure.items()}
        return {**bodies, "viscous": p["viscous"], "coulomb": p["coulomb"]}

    def _plant(self, x, p, motion, tau, coulomb):
        """ddq of the plant at state x under torque tau, with this Coulomb friction."""
        w, dw = motion[W_SLICE], motion[DW_SLICE]
        if self.plant == "simplified":  # the paper's Eq. 12 takes each body's three moments
            moments = ca.vertcat(*[p["body_inertia"][6 * k + c] for k in range(self.n)
                                   for c in _MOMENTS])
            return self.dynamics(q=x["q"], dq=x["dq"], w=w, dw=dw, tau=tau, inertia=moments,
                                 viscous=p["viscous"], coulomb=coulomb)["ddq"]
        bodies = {**self._bodies(p), "coulomb": coulomb}
        return self.dynamics(q=x["q"], dq=x["dq"], w=w, dw=dw,
                             specific_force=motion[SPECIFIC_FORCE_SLICE], tau=tau, **bodies)["ddq"]

    def _motor_torque(self, x, p, offset):
        """The hardware loop's motor torque ``offset`` [s] into a step (module docstring)."""
        rate, command = p["motor_rate"], x["tau_held"]
        lagged = command + (x["tau_motor"] - command) * ca.exp(-rate * offset)
        return ca.if_else(rate > 0, lagged, command)

    def _rhs_and_outputs(self, xs, motion, ps, offset=None):
        x, p = self.state.split(xs), self.params.split(ps)
        n = self.n
        los = self.los_rates(q=x["q_ref"], w=motion[W_SLICE], dw=motion[DW_SLICE])
        if self.hardware:  # the held command through the motor; tau_held, tau_motor stay
            tau, dz, extras = self._motor_torque(x, p, offset), [ca.SX.zeros(2 * n)], []
        else:
            tau, dz, extras = self._controller(x, p, los, motion)
        if self.sampled and not self.hardware:  # held between samples: the states stay
            tau = x["tau_held"]
            dz = [ca.SX.zeros(v.shape) for v in dz] + [ca.SX.zeros(n)]
        if self.uses_time:
            dz = [*dz, ca.SX(1.0)]
        # The command through the joints' motors, shafts, cogging and cables (none: tau).
        elements = self.elements.torques(x, p, tau, motion[W_SLICE], motion[DW_SLICE]) \
            if self.elements.active else None
        joint_tau = tau if elements is None else elements.joint
        plant_extras = [] if elements is None else elements.outputs

        def plant_rates(ddq):
            return [] if elements is None else \
                self.elements.rates(elements, x, p, ddq, motion[W_SLICE], motion[DW_SLICE])

        if "friction" not in self.outputs.offsets:  # every joint "sign": the loop as it was
            smooth = p["friction_smoothing"]
            # Smooth Coulomb friction is added as a torque with the plant's own Coulomb
            # term switched off: -F tanh(dq/eps) in place of -F sign(dq).
            smoothing_on = smooth > 0
            smooth_friction = -p["coulomb"] * ca.tanh(x["dq"] / ca.fmax(smooth, 1e-300))
            plant_tau = joint_tau + ca.if_else(smoothing_on, smooth_friction, ca.DM.zeros(n))
            plant_coulomb = ca.if_else(smoothing_on, ca.DM.zeros(n), p["coulomb"])
            ddq = self._plant(x, p, motion, plant_tau, plant_coulomb)
            rhs = ca.vertcat(x["dq"], ddq, los["dq"], *plant_rates(ddq), *dz)
            outputs = ca.vertcat(tau, los["dq"], los["ddq"], *extras, *plant_extras)
            return rhs, outputs, ca.DM.ones(n), ca.DM.zeros(n)
        dq_rate, ddq, friction, dfriction, g, hold = self._friction_plant(x, p, motion,
                                                                          joint_tau)
        laws = len(self.law_state_names)   # the friction states follow the law's
        rhs = ca.vertcat(dq_rate, ddq, los["dq"], *plant_rates(ddq), *dz[:laws], *dfriction,
                         *dz[laws:])
        outputs = ca.vertcat(tau, los["dq"], los["ddq"], *extras, friction, *plant_extras)
        return rhs, outputs, g, hold

    def _friction_plant(self, x, p, motion, tau):
        """The plant with each joint's friction model (module docstring).

        Returns (dq rate, ddq, friction torque, [rates of the friction states], event
        functions g, holding torques), every one per joint; the rate of a stuck joint's
        angle and its acceleration are exact zeros.
        """
        n = self.n
        dq = x["dq"]
        fc, fs, vs = p["coulomb"], p["breakaway"], p["stribeck_velocity"]
        smooth = p["friction_smoothing"]
        mode = x["friction_mode"] if self.friction_events else ca.DM.zeros(n)
        torque, coulomb, friction, bristle_rate = [], [], [], []
        stuck = []
        for k, kind in enumerate(self.friction_models):
            # The Stribeck curve F(v) = F_c + (F_s - F_c) exp(-(v/v_s)^2); v_s = 0: F_c.
            curve = ca.if_else(vs[k] > 0, fc[k] + (fs[k] - fc[k]) * ca.exp(
                -(dq[k] / ca.fmax(vs[k], 1e-300)) ** 2), fc[k])
            if kind == "sign":
                smooth_k = -fc[k] * ca.tanh(dq[k] / ca.fmax(smooth, 1e-300))
                own = ca.if_else(smooth > 0, smooth_k, 0.0)
                coulomb.append(ca.if_else(smooth > 0, 0.0, fc[k]))
                friction.append(ca.if_else(smooth > 0, smooth_k, -fc[k] * ca.sign(dq[k])))
                stuck.append(None)
            elif kind == "lugre":
                # A run without Coulomb friction (curve 0): no bristle force, z stays.
                z, on = x["bristle"][k], curve > 0
                dz = ca.if_else(on, dq[k] - p["sigma0"][k] * ca.fabs(dq[k]) * z
                                / ca.fmax(curve, 1e-300), 0.0)
                own = ca.if_else(on, -(p["sigma0"][k] * z + p["sigma1"][k] * dz), 0.0)
                coulomb.append(0.0)
                friction.append(own)
                bristle_rate.append(dz)
                stuck.append(None)
            else:  # stick-slip: slipping, -mode F(dq); stuck, the constraint (below)
                own = -mode[k] * curve
                coulomb.append(0.0)
                friction.append(own)
                stuck.append(mode[k] == 0)
            torque.append(own)
        if "lugre" in self.friction_models:  # a "sign" or stick-slip joint's z stays 0
            rates = iter(bristle_rate)
            bristle_rate = [next(rates) if m == "lugre" else 0.0 for m in self.friction_models]
        dfriction = ([ca.DM.zeros(2 * n)] if self.friction_events else []) + \
            ([ca.vertcat(*bristle_rate)] if bristle_rate else [])   # modes, instants: constant
        plant_tau, plant_coulomb = tau + ca.vertcat(*torque), ca.vertcat(*coulomb)
        if not self.friction_events:
            ddq = self._plant(x, p, motion, plant_tau, plant_coulomb)
            return dq, ddq, ca.vertcat(*friction), dfriction, ca.DM.ones(n), ca.DM.zeros(n)
        # Stuck joints: the rows of M ddq = h replaced by ddq_k = 0.
        bodies = {**self._bodies(p), "coulomb": plant_coulomb}
        M = self.gimbal.function("mass_matrix")(
            q=x["q"], body_inertia=bodies["body_inertia"], mass=bodies["mass"],
            com=bodies["com"])["M"]
        h = self.gimbal.function("generalized_forces")(
            q=x["q"], dq=dq, w=motion[W_SLICE], dw=motion[DW_SLICE],
            specific_force=motion[SPECIFIC_FORCE_SLICE], tau=plant_tau, **bodies)["h"]
        rows, rhs = [], []
        for k in range(n):
            if stuck[k] is None:
                rows.append(M[k, :])
                rhs.append(h[k])
            else:
                unit = ca.DM.zeros(1, n)
                unit[k] = 1.0
                rows.append(ca.if_else(stuck[k], unit, M[k, :]))
                rhs.append(ca.if_else(stuck[k], 0.0, h[k]))
        solved = ca.solve(ca.vertcat(*rows), ca.vertcat(*rhs))
        ddq, dq_rate, g, hold = [], [], [], []
        residual = M @ solved - h   # on a stuck row: the friction torque that holds it
        for k in range(n):
            if stuck[k] is None:
                ddq.append(solved[k])
                dq_rate.append(dq[k])
                g.append(ca.SX(1.0))
                hold.append(ca.SX(0.0))
                continue
            ddq.append(ca.if_else(stuck[k], 0.0, solved[k]))
            dq_rate.append(ca.if_else(stuck[k], 0.0, dq[k]))
            hold.append(ca.if_else(stuck[k], residual[k], 0.0))
            g.append(ca.if_else(stuck[k], fs[k] - ca.fabs(residual[k]), mode[k] * dq[k]))
            friction[k] = ca.if_else(stuck[k], residual[k], friction[k])
        return (ca.vertcat(*dq_rate), ca.vertcat(*ddq), ca.vertcat(*friction), dfriction,
                ca.vertcat(*g), ca.vertcat(*hold))

    def _build(self):
        n = self.n
        xs = ca.SX.sym("x", self.state.size)
        ps = ca.SX.sym("p", self.params.size)
        m0, m_half, m1 = (ca.SX.sym(name, MOTION_SIZE)
                          for name in ("motion0", "motion_half", "motion1"))
        h = ca.SX.sym("h")
        if self.hardware:  # a stage's motor torque depends on its instant in the step
            offset = ca.SX.sym("offset")
            rhs, outputs, g, hold = self._rhs_and_outputs(xs, m0, ps, offset)
            f = ca.Function("rhs", [xs, m0, ps, offset], [rhs, outputs])
        else:
            rhs, outputs, g, hold = self._rhs_and_outputs(xs, m0, ps)
            f = ca.Function("rhs", [xs, m0, ps], [rhs, outputs])
        #: The stick-slip event functions and holding torques at a state (module
        #: docstring; the hardware loop's at the instant of the state, its motor torque
        #: ``tau_motor``); None without a stick-slip joint.
        self.friction = ca.Function(
            "isp_cl_friction", [xs, m0, ps],
            list(ca.substitute([g, hold], [offset], [ca.SX(0.0)])) if self.hardware
            else [g, hold], ["x", "motion", "p"], ["g", "hold"]) \
            if self.friction_events else None

        def stage(x_stage, at):
            """The rhs and outputs at a stage: ``at`` is (its motion, its fraction of h)."""
            motion, fraction = at
            return f(x_stage, motion, ps, fraction * h) if self.hardware \
                else f(x_stage, motion, ps)

        x_next, stages = rk4_step(stage, xs, (m0, 0.0), (m_half, 0.5), (m1, 1.0), h)
        if self.hardware:  # the motor's torque at the step's end, exact (not RK4's)
            start, _ = self.state.offsets["tau_motor"]
            x_next = ca.vertcat(x_next[:start], stages[3][0][:n], x_next[start + n:])
        # The torque this step integrates, weighted as RK4 weights the stages (the
        # held torque itself for a sampled controller): what the torque statistics use.
        tau_step = rk4_average([y[0][:n] for y in stages])
        self.rhs = f
        #: Whether any term depends on the specific force (an imbalanced gimbal's do;
        #: the paper's functions and a balanced gimbal's structural zeros do not).
        self.uses_specific_force = bool(ca.depends_on(
            x_next, ca.vertcat(*(m[SPECIFIC_FORCE_SLICE] for m in (m0, m_half, m1)))))
        self.step = ca.Function("isp_cl_step", [xs, m0, m_half, m1, h, ps], [x_next, tau_step],
                                ["x", "motion0", "motion_half", "motion1", "h", "p"],
                                ["x_next", "tau_step"])
        self.output = ca.Function("isp_cl_output", [xs, m0, ps], [stage(xs, (m0, 0.0))[1]],
                                  ["x", "motion", "p"], ["y"])
        self.sample = self._sample_function(xs, m0, ps) \
            if self.sampled and not self.hardware else None
        # What the driver runs: the step split into once per run and once per step.
        split = split_step(self.step, ("h", "p"), "isp_cl") if self.hoist \
            else _unsplit(self.step, xs, (m0, m_half, m1), h, ps)
        self.prepare, self.step_hoisted = split.prepare, split.step

    def _sample_function(self, xs, motion, ps) -> ca.Function:
        """x at a sample instant: new held torque, states advanced by forward Euler over T_s."""
        x, p = self.state.split(xs), self.params.split(ps)
        los = self.los_rates(q=x["q_ref"], w=motion[W_SLICE], dw=motion[DW_SLICE])
        tau, dz, _ = self._controller(x, p, los, motion)
        sample_time = p["sample_time"]
        new = {name: x[name] + sample_time * rate for name, rate in zip(self.law_state_names, dz)}
        new["tau_held"] = tau
        x_new = ca.vertcat(*[new.get(name, x[name]) for name in self.state.offsets])
        return ca.Function("isp_cl_sample", [xs, motion, ps], [x_new],
                           ["x", "motion", "p"], ["x_sampled"])

    # -- numbers ------------------------------------------------------------------
    def parameter_vector(self, bodies, law_params, options: LoopOptions,
                         sample_time: float | None = None, *,
                         motor_rate: float = 0.0) -> np.ndarray:
        """p for these parameters.

        ``bodies``: the gimbal's body parameters (``GimbalModel.body_parameters``), or
        the paper preset's ``[gimbal]`` section (a ``params.Gimbal``), which that turns
        into them; with its plant parameters too (``<key>_<joint>``) where they are not
        the file's. Vectors of the law and the options have one entry per joint
        (matrices n x n, n x 7, n x 5). The hardware loop takes no law parameters
        (``law_params`` is not read) and ``motor_rate`` [rad/s], its motor lag's
        2 pi f (0: none).
        """
        values = dict(bodies) if isinstance(bodies, dict) else \
            self.gimbal.body_parameters(bodies)
        for name, mask in self.structure.items():
            if np.any(np.asarray(values[name], float).reshape(-1)[~mask] != 0):
                raise ValueError(f"{name}: this loop of the gimbal {self.gimbal.name} has "
                                 f"structural zeros where these bodies are not zero")
        values.update(friction_smoothing=[options.friction_smoothing],
                      torque_limit=options.torque_limit)
        if "breakaway" in self.params.offsets:
            values.update(self.friction_parameters(values["coulomb"]))
        # The file's plant parameters, unless the bodies carry their own (a sweep's drawn
        # gimbal: ``plant_elements.plant_parameters``).
        for name, value in self.elements.parameter_values().items():
            values.setdefault(name, value)
        if self.hardware:
            values["motor_rate"] = [motor_rate]
            return self.params.pack(values)
        if self.sampled:
            values["sample_time"] = [sample_time]
        if self.written:
            if not isinstance(law_params, LawParams):
                raise TypeError(f"{self.controller} needs LawParams")
            values.update({WRITTEN_PARAM + name: getattr(law_params, name)
                           for name in self.written.params})
        elif not self.info.sliding:
            if not isinstance(law_params, PidGains):
                raise TypeError(f"{self.controller} needs PidGains")
            values.update(kp=law_params.kp, ki=law_params.ki, kd=law_params.kd)
        else:
            if not isinstance(law_params, AfsmcParams):
                raise TypeError(f"{self.controller} needs AfsmcParams")
            values.update(c=law_params.c, a=law_params.a, gamma=law_params.gamma,
                          eta=law_params.eta, leak=law_params.sigma_leak,
                          breakpoints=law_params.breakpoints, outputs=law_params.outputs,
                          **law_params.robust_modifications())
        return self.params.pack(values)

    def friction_parameters(self, coulomb) -> dict[str, np.ndarray]:
        """The friction models' parameters (``_friction_params``) of the gimbal's file for
        a run whose Coulomb torques are ``coulomb`` [N m] (state order).

        A joint whose file gives no breakaway breaks away at its coulomb; one that gives
        it keeps its ratio to the coulomb when a run changes that (a sweep of coulomb,
        the isolation's curve without Coulomb friction, which so has no stiction
        either); with a file's coulomb of 0 its breakaway is the file's.
        """
        desc = self.gimbal.description
        values = desc.friction_parameters()
        coulomb = np.asarray(coulomb, float).reshape(-1)
        file_coulomb = desc.parameters()["coulomb"]
        given = np.array([j.breakaway is not None for j in desc.state_joints])
        ratio = np.divide(values["breakaway"], file_coulomb, out=np.ones(self.n),
                          where=file_coulomb > 0)
        values["breakaway"] = np.where(~given, coulomb, np.where(
            file_coulomb > 0, ratio * coulomb, values["breakaway"]))
        return values

    def slipping(self, x: np.ndarray) -> np.ndarray:
        """x with every stick-slip joint slipping forward (no joint held): the state a
        linearization takes, its Coulomb friction taken out (``linearize``)."""
        if not self.friction_events:
            return x
        x = np.array(x, dtype=float)
        start, _ = self.state.offsets["friction_mode"]
        x[start:start + self.n] = [1.0 if m == "stick-slip" else 0.0 for m in self.friction_models]
        return x

    def initial_state(self, q0: np.ndarray, law_params, dq0=None) -> np.ndarray:
        """Plant on the reference angles q0 [rad], moving at dq0 [rad/s] (default: at rest).

        ``simulate`` passes the reference's own rates as dq0 by default, so that the
        plant starts exactly on the reference; at rest is the paper's zero initial
        conditions (``[simulation] start = "rest"``).
        """
        n = self.n
        dq0 = np.zeros(n) if dq0 is None else dq0
        values = {"q": q0, "dq": dq0, "q_ref": q0,
                  **self.elements.initial_values(np.asarray(q0, float), np.asarray(dq0, float))}
        if self.friction_events:  # slipping the way each joint moves; at rest, stuck (the
            # driver releases at once a joint whose holding torque exceeds F_s)
            values["friction_mode"] = np.where(
                [m == "stick-slip" for m in self.friction_models], np.sign(dq0), 0.0)
            values["friction_event_t"] = np.zeros(n)
        if "bristle" in self.state.offsets:
            values["bristle"] = np.zeros(n)
        if self.hardware:  # the motor at rest; the first sample, at t = 0, sets the command
            return self.state.pack({**values, "tau_held": np.zeros(n), "tau_motor": np.zeros(n)})
        if self.written:
            values.update(self.written.per_joint("states", n))
        elif self.info.sliding:
            values.update(sigma=law_params.sigma0, f=law_params.f0)
        else:
            values["integral"] = np.zeros(n)
        if self.uses_time:
            values["t"] = [0.0]
        if self.sampled:
            values["tau_held"] = np.zeros(n)  # the first sample, at t = 0, sets it
        return self.state.pack(values)


#: The prefix of a written law's parameter blocks in p (so that no name of the user's
#: can clash with the loop's own blocks).
WRITTEN_PARAM = "law."


def law_reads_time(law: Law, gimbal: GimbalModel) -> bool:
    """Whether a written law's torque or rates depend on t (then the loop carries t as a
    state); evaluating it here also refuses a law that cannot be flown, before any
    composition (``law_inputs.evaluate``)."""
    n = gimbal.n
    column = lambda name, size=n: ca.SX.sym(name, size)
    t = ca.SX.sym("t")
    bodies = {name: ca.SX.sym(name, value.size)
              for name, value in gimbal.body_parameters().items()}
    inputs = LawInputs(q=column("q"), dq=column("dq"), q_ref=column("q_ref"),
                       dq_ref=column("dq_ref"), ddq_ref=column("ddq_ref"), w=column("w", 3),
                       dw=column("dw", 3), specific_force=column("specific_force", 3), t=t,
                       params={name: column(name) for name in law.params},
                       states={name: column(name) for name in law.states},
                       gimbal=gimbal, bodies=bodies, law=law.name)
    tau, rates = evaluate(law, inputs)
    return bool(ca.depends_on(ca.vertcat(tau, *rates.values()), t))


def _check_simplified(gimbal: GimbalModel, structure: dict[str, np.ndarray]) -> None:
    """The simplified plant (Eq. 12) flies the paper's chain of balanced, principal bodies."""
    principal = not any(structure["body_inertia"][6 * k + 3:6 * k + 6].any()
                        for k in range(gimbal.n))
    if not (gimbal.paper_chain and principal and not structure["mass"].any()
            and not structure["com"].any()):
        raise ValueError(f"the simplified plant is the paper's Eq. 12, for the paper's chain "
                         f"yaw(z) -> pitch(y) -> roll(x) of balanced bodies with principal "
                         f"inertias; {gimbal.name} is not one (use the full plant)")


def _unsplit(step: ca.Function, xs, motions, h, ps) -> SplitStep:
    """The step in the split form without hoisting anything: pp = [h, p]."""
    pp = ca.SX.sym("pp", 1 + ps.numel())
    prepare = ca.Function("isp_cl_prepare", [h, ps], [ca.vertcat(h, ps)], ["h", "p"], ["pp"])
    out = step(xs, *motions, pp[0], pp[1:])
    hoisted = ca.Function("isp_cl_hoisted", [xs, *motions, pp], out,
                          ["x", "motion0", "motion_half", "motion1", "pp"], step.name_out())
    return SplitStep(prepare, hoisted, 0)
