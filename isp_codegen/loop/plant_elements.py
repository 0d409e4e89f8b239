"""The plant a real joint has, between the controller's torque and the body: composed
in CasADi into the closed loop (so into its compiled C, ``isp analyze``'s
linearization and ``isp isolation``), for any gimbal file.

A joint's file keys (``gimbal_file.PLANT_KEYS``) give it any of five elements; a
joint that sets none is today's ideal joint, the command applied to the rigid body
directly, and a gimbal none of whose joints sets any has exactly today's loop (the
same CasADi graph: :attr:`PlantElements.active` is False and the loop composes
nothing of this module). An element adds states and parameters only at the joints
that have it: states ``<quantity>_<joint>`` after the reference in the loop's state,
parameters ``<key>_<joint>`` after the bodies in p (so they change without a new
compile), each of one value.

Angles are about the joint's signed axis a (a unit vector of the parent's frame),
in the joint's sense: the same as the joint angle q and its torque.

The motor (``winding_resistance`` > 0)
    A DC or BLDC torque motor (BLDC in its dq frame: the same equations) driven by a
    current loop. The command tau [N m] asks for the current i_ref = tau / k_t; the
    winding obeys L di/dt = v - R i - k_e w_m, w_m the rotor's speed relative to its
    stator, with |v| <= V (the bus). A PI current loop sets
    v = clamp(kp (i_ref - i) + ki z, -V, V), kp = 2 pi f_c L, ki = 2 pi f_c R (its zero
    cancels the winding's pole: the current follows i_ref at the bandwidth f_c while
    the voltage lasts), z' = (i_ref - i) + (v - v_unclamped) / kp (back-calculation:
    the integral does not wind up at the limit). States ``current_<joint>`` [A] and
    ``current_integral_<joint>`` [A s]. With L = 0 the current is
    clamp(i_ref, (-V - k_e w_m) / R, (V - k_e w_m) / R), no state. Either way the
    torque k_t i is bounded at speed w_m by k_t (V - k_e w_m) / R in steady state:
    the torque saturates by voltage at speed. The current loop is continuous (far
    faster than the controller), and its pole -2 pi f_c is one of the loop's, which
    the RK4 step must resolve (``isp analyze`` says the largest stable step).
Cogging (``cogging_amplitude`` > 0)
    -A sin(N theta + phase) between the rotor and the stator, theta the rotor's angle
    relative to the stator (the joint angle q on a rigid joint), N its periods per
    revolution: at a rotor speed w it is a torque at N w / (2 pi) Hz.
The cable harness (``cable_stiffness`` or ``cable_hysteresis`` > 0)
    Between the body and its parent: -k_c (q - q_neutral) - F_h, with F_h a Dahl
    friction of limit F_c and stiffness sigma at reversal,
    F_h' = sigma (dq - |dq| F_h / F_c) (state ``cable_friction_<joint>`` [N m]): a
    hysteresis loop of half-width F_c against the joint angle.
A structural mode: the two-mass joint (``motor_inertia`` > 0)
    The motor's rotor (inertia J_m about a) turns in its stator, fixed to the parent
    body, and drives the body through a shaft of stiffness k and damping c:
    tau_s = k (theta - q) + c (theta' - q'). States ``rotor_angle_<joint>`` theta and
    ``rotor_rate_<joint>`` theta' [rad, rad/s], relative to the stator, as q is.
    The rotor's axial rate in inertial space is a . w_P + theta' (w_P the parent's
    inertial angular velocity in its frame, the base's for the outermost joint), so

        J_m (a . dw_P + theta'') = tau_m + tau_cog - tau_s

    with dw_P from the gimbal's generated ``kinematics`` at this step's ddq (explicit:
    tau_s depends on states only). The body gets tau_s at its joint; the parent gets
    the rotor's reaction, the torque -(tau_m + tau_cog - tau_s) a - J_m (a . w_P +
    theta') w_P x a (the rotor's axial momentum turning with the parent), as the
    generalized force J_P^T of it (J_P = d w_P / d dq; none on the base, which is
    moved). The rotor's transverse inertia and its mass are the parent body's, in its
    file's inertia. Joint friction stays where it is, on the body's bearing
    (-viscous dq - coulomb sign(dq)). The controller measures the body's angle
    (the load-side encoder): q and dq are the body's, as on a rigid joint.
    Without a motor torque (``--controller none``) the rotor and the body are a free
    pair of inertias on the shaft: their mode is at
    sqrt(k (1 / J_m + 1 / J_load)) rad/s, J_load the inertia the body presents about
    a with the other joints free, 1 / (a^T J M^-1 J^T a) with J = d w_body / d dq:
    the effective inertia M_kk where M is diagonal (principal bodies on orthogonal
    axes at q = 0, as on the presets).

The drive's notch filter (``notch_frequency`` > 0)
    The command passes a notch (s^2 + 2 d z w s + w^2) / (s^2 + 2 z w s + w^2),
    w = 2 pi f_n, z its damping (width), d its gain at f_n (0: a full notch), before
    the current loop: what a servo drive puts on its torque command against a
    structural mode. Unity gain at 0 and at high frequency; states ``notch_<joint>``,
    ``notch_rate_<joint>`` (its controllable canonical form). It is the drive's, so
    the hardware loop has it too; the embedded controller's C does not.

Outputs, when any joint has an element (n each, state order; an ideal joint's
are its command and zeros): ``tau_electric`` the motor's torque k_t i (at a joint
without electrics, the command through the notch if any), ``tau_cogging``,
``tau_cable``, and ``tau_joint``,
what the body receives at its joint from the motor side and the harness
(tau_s + cable on a two-mass joint; motor + cogging + cable on a rigid one) [N m];
``voltage``, the winding's voltage v [V] (0 at a joint without electrics), +-V when the
drive is at its bus (what the run health reports, :func:`bus_voltages`).
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import casadi as ca
import numpy as np

from ..gimbal.gimbal_file import JointPlant

#: The keys each element reads from p, by the element's test on a ``JointPlant``.
_ELEMENT_KEYS = (
    ("two_mass", ("motor_inertia", "shaft_stiffness", "shaft_damping")),
    ("electrics", ("winding_resistance", "torque_constant", "back_emf_constant",
                   "bus_voltage")),
    ("inductive", ("winding_inductance", "current_bandwidth")),
    ("cogging", ("cogging_amplitude", "cogging_harmonic", "cogging_phase")),
    ("cable", ("cable_stiffness", "cable_neutral")),
    ("cable_hysteresis_on", ("cable_hysteresis", "cable_hysteresis_stiffness")),
    ("notch", ("notch_frequency", "notch_width", "notch_depth")),
)
#: The states each element adds at its joint, in this order.
_ELEMENT_STATES = (("notch", ("notch", "notch_rate")),
                   ("two_mass", ("rotor_angle", "rotor_rate")),
                   ("inductive", ("current", "current_integral")),
                   ("cable_hysteresis_on", ("cable_friction",)))
#: The loop's outputs when any joint has an element (module docstring).
OUTPUTS = ("tau_electric", "tau_cogging", "tau_cable", "tau_joint", "voltage")


def parameter_keys(plant: JointPlant) -> list[str]:
    """The plant keys of the elements ``plant`` has, those the loop takes in p."""
    return [key for test, keys in _ELEMENT_KEYS if getattr(plant, test) for key in keys]


def element_of(key: str) -> tuple[str, str] | None:
    """(element, the key that turns it on: its first) of a plant key, e.g. ("two_mass",
    "motor_inertia") for "shaft_stiffness"; None for a key that is not a plant
    parameter."""
    for test, keys in _ELEMENT_KEYS:
        if key in keys:
            return test, keys[0]
    return None


def elements_present(gimbal_description) -> tuple[tuple[bool, ...], ...]:
    """Which elements each joint has (the loop's structure), in _ELEMENT_KEYS order."""
    return tuple(tuple(bool(getattr(plant, test)) for test, _ in _ELEMENT_KEYS)
                 for plant in gimbal_description.plants())


def plant_parameters(gimbal_description) -> dict[str, list[float]]:
    """The plant parameters of a gimbal description as p holds them (``<key>_<joint>``, in
    state order): what a drawn gimbal of a sweep passes beside its bodies."""
    return {f"{key}_{joint}": [float(getattr(plant, key))]
            for joint, plant in zip(gimbal_description.state_names, gimbal_description.plants())
            for key in parameter_keys(plant)}


@dataclass
class _Torques:
    """One evaluation's torques (SX, n each) and what the rates need after the dynamics."""

    joint: ca.SX            # into the dynamics' tau: the joints' and the rotors' reactions
    outputs: list           # OUTPUTS, in order
    rates: dict             # state name -> rate, for the states that do not need ddq
    rotor_net: dict         # joint index -> the rotor's net torque [N m] (two-mass joints)


def bus_voltages(gimbal) -> np.ndarray:
    """Each joint's bus voltage V [V], state order; inf at a joint without electrics."""
    return np.array([plant.bus_voltage if plant.electrics else math.inf
                     for plant in gimbal.description.plants()])


def shaft_modes(gimbal, bodies: dict | None = None, q=None) -> dict[str, float]:
    """Each two-mass joint's passive shaft mode sqrt(k (1/J_m + 1/J_load)) / (2 pi) [Hz].

    J_load = 1 / (a^T J M^-1 J^T a): the inertia the body presents to a torque about
    its axis a with the other joints free (J = d w_body / d dq, M the mass matrix at
    joint angles ``q``, default 0; ``bodies``: the body parameters, default the file's).
    Where M is diagonal it is M_kk.
    """
    n = gimbal.n
    q = np.zeros(n) if q is None else np.asarray(q, float)
    bodies = bodies or gimbal.body_parameters()
    inverse = np.linalg.inv(gimbal.mass_matrix(q, bodies))
    kinematics = gimbal.function("kinematics")
    zero = np.zeros(3)
    modes = {}
    for k, (joint, plant) in enumerate(zip(gimbal.joints, gimbal.description.plants())):
        if not plant.two_mass:
            continue
        jacobian = np.column_stack([
            np.array(kinematics(q=q, dq=np.eye(n)[:, j], ddq=np.zeros(n), w=zero,
                                dw=zero)[f"w_{joint}"]).ravel() for j in range(n)])
        # a in the body's frame: the axis is fixed in the parent and the body turns about it
        torque = jacobian.T @ gimbal.axes()[k]
        load = 1.0 / float(torque @ inverse @ torque)
        modes[joint] = math.sqrt(plant.shaft_stiffness * (1 / plant.motor_inertia + 1 / load)) \
            / (2 * math.pi)
    return modes


class PlantElements:
    """The plant elements of one gimbal's joints (see the module docstring).

    Parameters
    ----------
    gimbal : GimbalModel
    """

    def __init__(self, gimbal):
        self.gimbal = gimbal
        self.n = gimbal.n
        self.joints: tuple[str, ...] = gimbal.joints
        self.plants: tuple[JointPlant, ...] = gimbal.description.plants()
        #: Whether any joint has an element; False: the loop is today's, untouched.
        self.active = any(not plant.ideal for plant in self.plants)
        self.axes = gimbal.axes()

    # -- layout ---------------------------------------------------------------------
    def state_names(self) -> list[str]:
        """The states the elements add, joint by joint in state order."""
        return [f"{quantity}_{joint}" for joint, plant in zip(self.joints, self.plants)
                for test, quantities in _ELEMENT_STATES if getattr(plant, test)
                for quantity in quantities]

    def param_names(self) -> list[str]:
        """The parameters the elements read, joint by joint in state order."""
        return list(self.parameter_values())

    def output_names(self) -> tuple[str, ...]:
        return OUTPUTS if self.active else ()

    # -- numbers --------------------------------------------------------------------
    def parameter_values(self) -> dict[str, list[float]]:
        """The values of :meth:`param_names` from the gimbal's file."""
        return plant_parameters(self.gimbal.description)

    def initial_values(self, q0: np.ndarray, dq0: np.ndarray) -> dict[str, list[float]]:
        """The elements' states at the start: each rotor on its body (the shaft relaxed)
        and at its rate, no current, no integral, the harness's friction zero."""
        values = {}
        for k, (joint, plant) in enumerate(zip(self.joints, self.plants)):
            if plant.two_mass:
                values[f"rotor_angle_{joint}"] = [float(q0[k])]
                values[f"rotor_rate_{joint}"] = [float(dq0[k])]
            if plant.inductive:
                values[f"current_{joint}"] = [0.0]
                values[f"current_integral_{joint}"] = [0.0]
            if plant.cable_hysteresis_on:
                values[f"cable_friction_{joint}"] = [0.0]
            if plant.notch:   # at rest with no command
                values[f"notch_{joint}"] = [0.0]
                values[f"notch_rate_{joint}"] = [0.0]
        return values

    # -- composition ----------------------------------------------------------------
    def _parent(self, k: int, q, dq, ddq, w, dw):
        """(w_P, dw_P): joint k's parent's inertial angular velocity and acceleration, in
        the parent's frame (the base's in B for the outermost joint)."""
        if k == self.n - 1:
            return w, dw
        parent = self.joints[k + 1]
        out = self.gimbal.function("kinematics")(q=q, dq=dq, ddq=ddq, w=w, dw=dw)
        return out[f"w_{parent}"], out[f"dw_{parent}"]

    def torques(self, x: dict, p: dict, tau, w, dw) -> _Torques:
        """The torques at state ``x`` under the command ``tau`` (n) [N m].

        ``x`` and ``p``: the loop's state and parameters split by name; ``w``, ``dw``
        the base's rates in B [rad/s, rad/s^2].
        """
        q, dq = x["q"], x["dq"]
        outputs = {name: [] for name in OUTPUTS}
        voltages = {}
        rates, rotor_net = {}, {}
        reaction = ca.SX.zeros(self.n)
        for k, (joint, plant) in enumerate(zip(self.joints, self.plants)):
            def value(key, joint=joint):
                return p[f"{key}_{joint}"]

            if plant.two_mass:
                theta, speed = x[f"rotor_angle_{joint}"], x[f"rotor_rate_{joint}"]
            else:
                theta, speed = q[k], dq[k]
            command = self._notch(joint, value, x, tau[k], rates) if plant.notch else tau[k]
            electric = self._motor(plant, joint, value, x, command, speed, rates, voltages) \
                if plant.electrics else command
            cogging = -value("cogging_amplitude") * ca.sin(
                value("cogging_harmonic") * theta + value("cogging_phase")) \
                if plant.cogging else ca.SX(0.0)
            cable = ca.SX(0.0)
            if plant.cable:
                cable = -value("cable_stiffness") * (q[k] - value("cable_neutral"))
            if plant.cable_hysteresis_on:
                friction = x[f"cable_friction_{joint}"]
                cable = cable - friction
                rates[f"cable_friction_{joint}"] = value("cable_hysteresis_stiffness") * (
                    dq[k] - ca.fabs(dq[k]) * friction / value("cable_hysteresis"))
            if plant.two_mass:
                shaft = value("shaft_stiffness") * (theta - q[k]) \
                    + value("shaft_damping") * (speed - dq[k])
                net = electric + cogging - shaft
                rotor_net[k] = net
                into_body = shaft + cable
                if k < self.n - 1:   # the rotor's reaction on its parent body
                    w_parent, _ = self._parent(k, q, dq, ca.SX.zeros(self.n), w, dw)
                    axis = ca.DM(self.axes[k])
                    spin = value("motor_inertia") * (ca.dot(axis, w_parent) + speed)
                    on_parent = -net * axis - spin * ca.cross(w_parent, axis)
                    reaction += ca.jacobian(w_parent, dq).T @ on_parent
            else:
                into_body = electric + cogging + cable
            for name, torque in zip(OUTPUTS, (electric, cogging, cable, into_body,
                                              voltages.get(joint, ca.SX(0.0)))):
                outputs[name].append(torque)
        joint_torque = ca.vertcat(*outputs["tau_joint"]) + reaction
        return _Torques(joint=joint_torque,
                        outputs=[ca.vertcat(*outputs[name]) for name in OUTPUTS],
                        rates=rates, rotor_net=rotor_net)

    @staticmethod
    def _notch(joint: str, value, x, command, rates):
        """The command through the drive's notch filter [N m]; its rates into ``rates``.

        (s^2 + 2 d z w s + w^2) / (s^2 + 2 z w s + w^2) as x1' = x2,
        x2' = u - w^2 x1 - 2 z w x2, y = u + 2 (d - 1) z w x2 (module docstring).
        """
        omega = 2 * math.pi * value("notch_frequency")
        width, depth = value("notch_width"), value("notch_depth")
        level, rate = x[f"notch_{joint}"], x[f"notch_rate_{joint}"]
        rates[f"notch_{joint}"] = rate
        rates[f"notch_rate_{joint}"] = command - omega ** 2 * level - 2 * width * omega * rate
        return command + 2 * (depth - 1) * width * omega * rate

    @staticmethod
    def _motor(plant: JointPlant, joint: str, value, x, command, speed, rates, voltages):
        """The motor's torque k_t i for the command [N m]; the current loop's rates into
        ``rates``, the winding's voltage [V] into ``voltages`` (module docstring)."""
        resistance, kt = value("winding_resistance"), value("torque_constant")
        emf, bus = value("back_emf_constant") * speed, value("bus_voltage")
        wanted = command / kt
        if not plant.inductive:
            current = ca.fmin(ca.fmax(wanted, (-bus - emf) / resistance),
                              (bus - emf) / resistance)
            voltages[joint] = resistance * current + emf
            return kt * current
        inductance = value("winding_inductance")
        bandwidth = 2 * math.pi * value("current_bandwidth")
        kp, ki = bandwidth * inductance, bandwidth * resistance
        current, integral = x[f"current_{joint}"], x[f"current_integral_{joint}"]
        error = wanted - current
        free = kp * error + ki * integral
        voltage = ca.fmin(ca.fmax(free, -bus), bus)
        rates[f"current_{joint}"] = (voltage - resistance * current - emf) / inductance
        rates[f"current_integral_{joint}"] = error + (voltage - free) / kp
        voltages[joint] = voltage
        return kt * current

    def rates(self, torques: _Torques, x: dict, p: dict, ddq, w, dw) -> list:
        """The rates of :meth:`state_names`, in order, given the bodies' ddq."""
        q, dq = x["q"], x["dq"]
        rates = dict(torques.rates)
        for k, net in torques.rotor_net.items():
            joint = self.joints[k]
            _, dw_parent = self._parent(k, q, dq, ddq, w, dw)
            stator = ca.dot(ca.DM(self.axes[k]), dw_parent)
            rates[f"rotor_angle_{joint}"] = x[f"rotor_rate_{joint}"]
            rates[f"rotor_rate_{joint}"] = net / p[f"motor_inertia_{joint}"] - stator
        return [rates[name] for name in self.state_names()]
