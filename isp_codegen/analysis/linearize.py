"""The closed loop linearized with CasADi's Jacobians at a stated operating point.

The loop is the one ``simulate`` flies for a run (``run_spec.RunSpec``): its
gimbal (``GimbalModel``: a preset or a file, two or three joints), its bodies,
friction options and the controller's parameters. The operating point
(``OPERATING_POINT``): the reference at rest and the plant on it, q = q_ref = q0
(zeros unless given), dq = 0, a still and level base (w = dw = 0; the specific
force at O is gravity's, f = [0, 0, -g] in B, which loads an imbalanced gimbal's
joints and adds the stiffness of its pendulum to A),
the controller's states at their initial values (sigma0, f0 for the
sliding-mode laws, a zero integral for PID). There s = 0, which lies in the
fuzzy sets' linear region (see ``equivalent``), so the afsmc law acts as
a linear PD there. Coulomb friction F sign(dq) is left out: it has no
derivative at dq = 0 (CasADi's Jacobian of sign is 0, the same as leaving it
out). A loop flown with smoothed friction F tanh(dq/eps) keeps it, with its
slope F/eps at dq = 0. Viscous friction stays. The adaptation rates eta s^2 and gamma s u_f vanish to first
order at s = 0, so sigma and f are frozen in the linear model, as the
reference is on a still base.

The model, for deviations dx from the operating point::

    d(dx)/dt = A dx + B_w dw_base + B_tau d_tau
    w_cam    = C_cam dx + D_cam dw_base
    tau      = K dx

with dw_base the base rates [p, q, r] in B [rad/s] (their derivative folded in,
see ``LinearModel.base_rate_input``), d_tau a torque disturbance added at the
plant's input [N m] (one per joint), w_cam the camera's inertial rate in the
camera's frame (the gimbal's ``kinematics``, ``w_<first joint>``: w_roll in R on
the paper's gimbal) [rad/s], three components, and tau the controller's torque.
A is the Jacobian of ``ClosedLoop.rhs``; B_tau is the plant's d(ddq)/d(tau), the
Jacobian of the sampled loop's rate in its held torque (the same plant with the
torque as a state: no second model of the plant); K the Jacobian of the
controller's torque output. Every per-joint row and column is in state order
(the joints from the camera inward) and named by the gimbal's joints.
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING

import casadi as ca
import numpy as np

from ..gimbal.gimbal_file import AXES as AXIS_VECTORS
from ..gimbal.gimbal_model import GimbalModel, gimbal_model
from ..loop.closed_loop import DW_SLICE, MOTION_SIZE, SPECIFIC_FORCE_SLICE, W_SLICE, ClosedLoop
from ..loop.loops import closed_loop
from ..params import AXES

if TYPE_CHECKING:
    from ..config import Config
    from ..loop.run_spec import RunSpec

#: What ``linearize`` linearizes about, said in every report.
OPERATING_POINT = ("reference at rest, plant on it (q = q_ref = q0, dq = 0), still level base "
                   "(w = dw = 0, specific force [0, 0, -g] in B), controller states at their "
                   "initial values (s = 0, in the fuzzy sets' linear region), Coulomb friction "
                   "F sign(dq) left out (smoothed F tanh(dq/eps) kept), viscous friction kept")
#: Entries below this are structural zeros of a Jacobian (exact zeros in practice;
#: the bound only guards against a -0.0 or a 1e-300 from a product of zeros).
ZERO_ENTRY = 1e-300
#: The base's axes x, y, z of B: the components of the base rate and the camera's rate.
BASE_AXES = ("x", "y", "z")

_JACOBIANS: dict[tuple[str, str, str], ca.Function] = {}
#: The sampled twins of the loops linearized (only their rate is used: never compiled).
_HELD: dict[tuple[str, str, str], ClosedLoop] = {}


def axis_names(n: int) -> list[str]:
    """The paper's axis names for n joints (``joint<k>`` beyond three): a fallback for
    arrays that carry no gimbal; a gimbal's figures take its own ``joints``."""
    return list(AXES[:n]) if n <= len(AXES) else [f"joint{k}" for k in range(n)]


@dataclass(frozen=True)
class LinearModel:
    """The closed loop's linearization at the operating point (see the module docstring).

    Attributes
    ----------
    controller, plant : str
    state_names : list of str, length n, e.g. "q[roll]", "f[0,1]"
    joints : list of str, length m (the gimbal's joints, in state order)
    joint_axes : list of int, length m: the axis of B (0 x, 1 y, 2 z) each joint turns
        about at q = 0, its sign dropped (the base rate about it is what the joint isolates)
    A : ndarray (n, n) [1/s]; B_w : (n, 3) base rates in; B_dw : (n, 3) their derivative in
    B_f : ndarray (n, 3), the specific force at O in B in (zero for a balanced gimbal)
    specific_force : ndarray (3,), the operating point's, [0, 0, -g] in B [m/s^2]
    B_tau : ndarray (n, m), torque disturbance at the plant input [N m]
    K : ndarray (m, n), d(controller torque)/dx
    C_cam : ndarray (3, n); D_cam : (3, 3): the camera's inertial rate in its own frame
    frozen : bool ndarray (n,): states that do not move at this point (zero rows
        of A, B_w, B_dw and B_tau): the reference on a still base, the adaptive gains
    """

    controller: str
    plant: str
    state_names: list[str]
    joints: list[str]
    joint_axes: list[int]
    A: np.ndarray
    B_w: np.ndarray
    B_dw: np.ndarray
    B_f: np.ndarray
    specific_force: np.ndarray
    B_tau: np.ndarray
    K: np.ndarray
    C_cam: np.ndarray
    D_cam: np.ndarray
    frozen: np.ndarray

    @property
    def poles(self) -> np.ndarray:
        """Eigenvalues of A [rad/s], complex, shape (n,), fastest first."""
        poles = np.linalg.eigvals(self.A)
        return poles[np.argsort(-np.abs(poles), kind="stable")]

    def base_rate_input(self) -> tuple[np.ndarray, np.ndarray]:
        """B and D of the camera rate's response to the base rate alone.

        The base enters through w and dw = d/dt w. In Laplace terms
        (sI - A) X = (B_w + s B_dw) W, and s (sI - A)^-1 = I + A (sI - A)^-1, so
        the response is proper with B = B_w + A B_dw and D = D_cam + C_cam B_dw.
        """
        return self.B_w + self.A @ self.B_dw, self.D_cam + self.C_cam @ self.B_dw

    def moving(self) -> np.ndarray:
        """Indices of the states that move (not ``frozen``)."""
        return np.flatnonzero(~self.frozen)

    def isolation_ss(self):
        """``control.StateSpace``: base rates [p, q, r] in B in -> the camera's inertial rate
        [x, y, z] in its frame out (moving states).

        On an imbalanced gimbal (``B_f`` not zero) the base's turning also tilts gravity
        in B: to first order the base's small rotation phi (phi' = w) turns the specific
        force f0 = [0, 0, -g] into f0 + f0 x phi, a torque on the off-centre bodies. The
        model then carries phi as three more states, entering through B_f [f0]x.
        """
        import control

        keep = self.moving()
        b, d = self.base_rate_input()
        a, b, c = self.A[np.ix_(keep, keep)], b[keep], self.C_cam[:, keep]
        if np.any(self.B_f != 0):
            f0 = self.specific_force
            tilt = np.array([[0.0, -f0[2], f0[1]], [f0[2], 0.0, -f0[0]], [-f0[1], f0[0], 0.0]])
            n = len(keep)
            a = np.block([[a, self.B_f[keep] @ tilt], [np.zeros((3, n + 3))]])
            b = np.vstack([b, np.eye(3)])
            c = np.hstack([c, np.zeros((3, 3))])
        return control.ss(a, b, c, d, inputs=[f"w[{axis}]" for axis in BASE_AXES],
                          outputs=[f"w_cam[{axis}]" for axis in BASE_AXES])

    def loop_gain(self, joint: int):
        """``control.StateSpace`` L_j(s): the loop broken at the torque input of ``joint``.

        The other joints' loops stay closed. With u_j the torque fed to the
        plant and K_j x the controller's torque on that joint, the loop is
        closed by u_j = K_j x; python-control's margins assume negative feedback
        (closed loop L/(1 + L)), so L_j = -K_j (sI - A_j)^-1 B_tau,j with
        A_j = A - B_tau,j K_j (A without joint j's own feedback).
        """
        import control

        keep = self.moving()
        b = self.B_tau[:, [joint]]
        a_open = self.A - b @ self.K[[joint], :]
        return control.ss(a_open[np.ix_(keep, keep)], b[keep], -self.K[[joint]][:, keep],
                          np.zeros((1, 1)), inputs=[f"u[{self.joints[joint]}]"],
                          outputs=[f"-tau[{self.joints[joint]}]"])


def _state_names(loop: ClosedLoop) -> list[str]:
    names = []
    joints = list(loop.joints)
    for name, (_, block) in loop.state.offsets.items():
        shape = block.array_shape
        if len(shape) == 1 and block.size == loop.n:
            names += [f"{name}[{j}]" for j in joints]
        elif len(shape) == 2:
            names += [f"{name}[{i},{j}]" for i in range(shape[0]) for j in range(shape[1])]
        else:
            names += [f"{name}[{k}]" for k in range(block.size)]
    return names


def joint_axes(model: GimbalModel) -> list[int]:
    """The axis of B (0 x, 1 y, 2 z) each joint turns about at q = 0, state order, its
    sign dropped."""
    return [int(np.argmax(np.abs(AXIS_VECTORS[j.axis]))) for j in model.description.state_joints]


def _model_of(loop: ClosedLoop) -> GimbalModel:
    """The gimbal whose kinematics give the camera's rate (the paper preset for a loop
    of the paper's own functions: the same chain, its joints the same)."""
    return gimbal_model(loop.gimbal)


def _jacobians(loop: ClosedLoop, held: ClosedLoop) -> ca.Function:
    """One CasADi function of (x, motion, p, p_held) giving every Jacobian the model needs.

    ``held`` is the same loop sampled: its plant integrates the held torque
    ``tau_held``, so its rate's Jacobian in ``tau_held`` is the plant's d(ddq)/d(tau).
    """
    key = (loop.info.identity, loop.plant, loop.key)
    if key in _JACOBIANS:
        return _JACOBIANS[key]
    m = loop.n
    xs = ca.SX.sym("x", loop.state.size)
    ms = ca.SX.sym("motion", MOTION_SIZE)
    ps = ca.SX.sym("p", loop.params.size)
    x = loop.state.split(xs)
    w, dw = ms[W_SLICE], ms[DW_SLICE]
    rhs = loop.rhs(xs, ms, ps)[0]
    tau = loop.output(xs, ms, ps)[:m]
    # The held loop's state is this one's plus tau_held (last); its parameters this
    # one's plus the sample time (last), which its rate does not use.
    tau_in = ca.SX.sym("tau_in", m)
    held_rhs = held.rhs(ca.vertcat(xs, tau_in), ms, ca.vertcat(ps, 0.0))[0][:loop.state.size]
    model = _model_of(loop)
    kinematics = model.function("kinematics")
    w_cam = kinematics(q=x["q"], dq=x["dq"], ddq=ca.DM.zeros(m), w=w, dw=dw)[
        f"w_{model.joints[0]}"]
    fn = ca.Function(
        "isp_cl_jacobians", [xs, ms, ps, tau_in],
        [ca.jacobian(rhs, xs), ca.jacobian(rhs, w), ca.jacobian(rhs, dw),
         ca.jacobian(rhs, ms[SPECIFIC_FORCE_SLICE]), ca.jacobian(held_rhs, tau_in),
         ca.jacobian(tau, xs), ca.jacobian(w_cam, xs), ca.jacobian(w_cam, w)],
        ["x", "motion", "p", "tau_in"],
        ["A", "B_w", "B_dw", "B_f", "B_tau", "K", "C_cam", "D_cam"])
    _JACOBIANS[key] = fn
    return fn


def _held_loop(loop: ClosedLoop) -> ClosedLoop:
    """``loop`` sampled (its plant flying a held torque), built once per loop."""
    key = (loop.info.identity, loop.plant, loop.key)
    if key not in _HELD:
        _HELD[key] = ClosedLoop(loop.controller, loop.plant, True, loop.gimbal)
    return _HELD[key]


def without_coulomb(bodies: dict[str, np.ndarray]) -> dict[str, np.ndarray]:
    """The bodies (``GimbalModel.body_parameters``) with their Coulomb friction set to
    zero (viscous friction kept)."""
    return {**bodies, "coulomb": np.zeros_like(np.asarray(bodies["coulomb"], float))}


def linear_bodies(spec: RunSpec) -> dict[str, np.ndarray]:
    """The bodies the linearization uses: the run's, Coulomb friction taken out.

    Coulomb friction F sign(dq) has no derivative at dq = 0; smoothed,
    F tanh(dq / eps), it stays: its slope F / eps is a damping the flown loop
    really has.
    """
    bodies = spec.bodies
    return bodies if spec.options.friction_smoothing > 0 else without_coulomb(bodies)


def operating_motion(loop: ClosedLoop) -> np.ndarray:
    """The base motion at the operating point: still, level, f = [0, 0, -g] in B [m/s^2]."""
    motion = np.zeros(MOTION_SIZE)
    motion[SPECIFIC_FORCE_SLICE] = [0.0, 0.0, -_model_of(loop).gravity]
    return motion


def linearize(spec: RunSpec, q0=None, law_params=None) -> LinearModel:
    """The closed loop of a run linearized at ``OPERATING_POINT``.

    Parameters
    ----------
    spec : run_spec.RunSpec
        The run: controller, plant, gimbal (``gimbal_model``), bodies, loop options
        (torque limits do not act at tau = 0 unless a limit is 0; smoothing keeps
        the Coulomb friction's slope) and law parameters. The continuous law is
        linearized whatever the run's sample rate (``stability`` samples it).
    q0 : joint angles of the operating point [rad], shape (m,), state order; default zeros
    law_params : the controller's parameters in place of the run's (PidGains or
        AfsmcParams), e.g. a tuning's candidate

    Returns
    -------
    LinearModel
    """
    loop = closed_loop(spec.controller, spec.plant, False, spec.gimbal_model)
    held = _held_loop(loop)
    m = loop.n
    law_params = spec.law_params if law_params is None else law_params
    q0 = np.zeros(m) if q0 is None else np.asarray(q0, dtype=float)
    p = loop.parameter_vector(linear_bodies(spec), law_params, spec.options)
    x0 = loop.slipping(loop.initial_state(q0, law_params))  # no stick-slip joint held
    motion = operating_motion(loop)
    values = _jacobians(loop, held)(x=x0, motion=motion, p=p, tau_in=np.zeros(m))
    a, b_w, b_dw, b_f, b_tau, k, c_cam, d_cam = (
        np.array(values[name], dtype=float)
        for name in ("A", "B_w", "B_dw", "B_f", "B_tau", "K", "C_cam", "D_cam"))
    rows = np.hstack([a, b_w, b_dw, b_f, b_tau])
    frozen = np.all(np.abs(rows) <= ZERO_ENTRY, axis=1)
    axes = joint_axes(_model_of(loop))
    return LinearModel(controller=spec.controller, plant=spec.plant,
                       state_names=_state_names(loop), joints=list(loop.joints),
                       joint_axes=axes, A=a, B_w=b_w, B_dw=b_dw, B_f=b_f,
                       specific_force=motion[SPECIFIC_FORCE_SLICE].copy(), B_tau=b_tau, K=k,
                       C_cam=c_cam, D_cam=d_cam, frozen=frozen)


def run_spec(controller: str, config: Config, gimbal: GimbalModel | str | None = None,
             plant: str | None = None) -> RunSpec:
    """The run ``simulate`` would fly for ``controller`` with ``config`` on ``gimbal``
    (None: the paper preset), checked (``RunSpec.build``'s errors name the setting).

    Its controller is taken as continuous (smc at 1/step): the linearization is of
    the continuous law whatever the sample rate, and ``stability`` samples it at any
    period, a whole number of steps or not.
    """
    from ..loop.run_spec import RunSpec

    return RunSpec.build(controller, config, plant=plant, gimbal=gimbal_model(gimbal),
                         controller_rate=0.0)


def linearize_config(controller: str, config: Config, gimbal: GimbalModel | str | None = None,
                     *, plant: str | None = None, law_params=None, q0=None) -> LinearModel:
    """``linearize`` of the run of ``controller`` with ``config`` on ``gimbal``.

    ``config`` must be made for ``gimbal`` (``load_config(path, gimbal=...)``,
    ``default_config(gimbal)``); ``plant`` None is the config's; ``law_params`` in
    place of the config's.
    """
    return linearize(run_spec(controller, config, gimbal, plant), q0=q0, law_params=law_params)
