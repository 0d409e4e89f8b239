"""The closed loop linearized with CasADi's Jacobians at a stated operating point.

The operating point (``OPERATING_POINT``): the reference at rest and the plant
on it, q = q_ref = q0 (zeros unless given), dq = 0, a still base (w = dw = 0),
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
plant's input [N m], w_cam the camera's inertial rate w_roll in R [rad/s] and
tau the controller's torque. A is the Jacobian of ``ClosedLoop.rhs``; B_tau is
the plant's d(ddq)/d(tau), K the Jacobian of the controller's torque output.
"""
from __future__ import annotations

from dataclasses import dataclass, replace

import casadi as ca
import numpy as np

from ..closed_loop import DW_SLICE, MOTION_SIZE, W_SLICE, ClosedLoop
from ..params import AXES, Gimbal
from ..run_spec import LoopOptions

#: What ``linearize`` linearizes about, said in every report.
OPERATING_POINT = ("reference at rest, plant on it (q = q_ref = q0, dq = 0), still base "
                   "(w = dw = 0), controller states at their initial values (s = 0, in the "
                   "fuzzy sets' linear region), Coulomb friction F sign(dq) left out (smoothed "
                   "F tanh(dq/eps) kept), viscous friction kept")
#: Entries below this are structural zeros of a Jacobian (exact zeros in practice;
#: the bound only guards against a -0.0 or a 1e-300 from a product of zeros).
ZERO_ENTRY = 1e-300

_JACOBIANS: dict[tuple[str, str], ca.Function] = {}


def axis_names(n: int) -> list[str]:
    """Names of the n joints, in state order (the contract's axis names)."""
    return list(AXES[:n]) if n <= len(AXES) else [f"joint{k}" for k in range(n)]


@dataclass(frozen=True)
class LinearModel:
    """The closed loop's linearization at the operating point (see the module docstring).

    Attributes
    ----------
    controller, plant : str
    state_names : list of str, length n, e.g. "q[roll]", "f[0,1]"
    joints : list of str, length m (the axes, in state order)
    A : ndarray (n, n) [1/s]; B_w : (n, m) base rates in; B_dw : (n, m) their derivative in
    B_tau : ndarray (n, m), torque disturbance at the plant input [N m]
    K : ndarray (m, n), d(controller torque)/dx
    C_cam : ndarray (m, n); D_cam : (m, m): the camera's inertial rate w_roll in R
    frozen : bool ndarray (n,): states that do not move at this point (zero rows
        of A, B_w, B_dw and B_tau): the reference on a still base, the adaptive gains
    """

    controller: str
    plant: str
    state_names: list[str]
    joints: list[str]
    A: np.ndarray
    B_w: np.ndarray
    B_dw: np.ndarray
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
        """``control.StateSpace``: base rates [p, q, r] in -> w_roll in R out (moving states)."""
        import control

        keep = self.moving()
        b, d = self.base_rate_input()
        return control.ss(self.A[np.ix_(keep, keep)], b[keep], self.C_cam[:, keep], d,
                          inputs=[f"w[{j}]" for j in range(len(self.joints))],
                          outputs=[f"w_cam[{j}]" for j in self.joints])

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
    for name, (_, block) in loop.state.offsets.items():
        shape = block.array_shape
        if len(shape) == 1 and block.size == loop.state.offsets["q"][1].size:
            names += [f"{name}[{j}]" for j in axis_names(block.size)]
        elif len(shape) == 2:
            names += [f"{name}[{i},{j}]" for i in range(shape[0]) for j in range(shape[1])]
        else:
            names += [f"{name}[{k}]" for k in range(block.size)]
    return names


def _jacobians(loop: ClosedLoop) -> ca.Function:
    """One CasADi function of (x, motion, p) giving every Jacobian the model needs."""
    key = (loop.controller, loop.plant, loop.key)
    if key in _JACOBIANS:
        return _JACOBIANS[key]
    m = loop.state.offsets["q"][1].size
    xs = ca.SX.sym("x", loop.state.size)
    ms = ca.SX.sym("motion", MOTION_SIZE)
    ps = ca.SX.sym("p", loop.params.size)
    x, p = loop.state.split(xs), loop.params.split(ps)
    w, dw = ms[W_SLICE], ms[DW_SLICE]
    rhs = loop.rhs(xs, ms, ps)[0]
    tau = loop.output(xs, ms, ps)[:m]
    # The plant's own response to a torque added at its input (the same plant the
    # loop flies); friction smoothing adds a torque and does not change it.
    v = ca.SX.sym("tau_in", m)
    ddq = loop._plant(x, p, ms, v, ca.DM.zeros(m))
    camera = loop.gimbal.function("kinematics")
    w_cam = camera(q=x["q"], dq=x["dq"], ddq=ca.DM.zeros(m), w=w,
                   dw=ca.DM.zeros(3))[f"w_{loop.joints[0]}"]
    fn = ca.Function(
        "isp_cl_jacobians", [xs, ms, ps, v],
        [ca.jacobian(rhs, xs), ca.jacobian(rhs, w), ca.jacobian(rhs, dw),
         ca.jacobian(ddq, v), ca.jacobian(tau, xs), ca.jacobian(w_cam, xs),
         ca.jacobian(w_cam, w)],
        ["x", "motion", "p", "tau_in"], ["A", "B_w", "B_dw", "ddq_tau", "K", "C_cam", "D_cam"])
    _JACOBIANS[key] = fn
    return fn


def linear_point(gimbal: Gimbal, options: LoopOptions | None = None) -> tuple[Gimbal, LoopOptions]:
    """The gimbal and loop options the linearization uses.

    Coulomb friction F sign(dq) is taken out (it has no derivative at dq = 0);
    smoothed, F tanh(dq / eps), it stays: its slope F / eps is a damping the
    flown loop really has.
    """
    options = options or LoopOptions()
    if options.friction_smoothing > 0:
        return gimbal, options
    return replace(gimbal, coulomb=np.zeros_like(gimbal.coulomb)), options


def linearize(controller: str, gimbal: Gimbal, law_params, *, plant: str = "full",
              options: LoopOptions | None = None, q0=None) -> LinearModel:
    """The closed loop of ``controller`` linearized at ``OPERATING_POINT``.

    Parameters
    ----------
    controller : "afsmc", "pid" or "smc"
    gimbal : Gimbal (its Coulomb friction is left out, see the module docstring)
    law_params : the controller's parameters (PidGains or AfsmcParams)
    plant : "full" or "simplified"
    options : torque limits (they do not act at tau = 0 unless a limit is 0)
    q0 : joint angles of the operating point [rad], shape (m,); default zeros

    Returns
    -------
    LinearModel
    """
    from ..simulate import closed_loop

    loop = closed_loop(controller, plant, False)
    m = loop.state.offsets["q"][1].size
    q0 = np.zeros(m) if q0 is None else np.asarray(q0, dtype=float)
    gimbal, options = linear_point(gimbal, options)
    p = loop.parameter_vector(gimbal, law_params, options)
    x0 = loop.initial_state(q0, law_params)
    values = _jacobians(loop)(x=x0, motion=np.zeros(MOTION_SIZE), p=p, tau_in=np.zeros(m))
    a, b_w, b_dw, ddq_tau, k, c_cam, d_cam = (
        np.array(values[name], dtype=float)
        for name in ("A", "B_w", "B_dw", "ddq_tau", "K", "C_cam", "D_cam"))
    b_tau = np.zeros((loop.state.size, m))
    offset = loop.state.offsets["dq"][0]
    b_tau[offset:offset + m] = ddq_tau
    rows = np.hstack([a, b_w, b_dw, b_tau])
    frozen = np.all(np.abs(rows) <= ZERO_ENTRY, axis=1)
    return LinearModel(controller=controller, plant=plant, state_names=_state_names(loop),
                       joints=axis_names(m), A=a, B_w=b_w, B_dw=b_dw, B_tau=b_tau, K=k,
                       C_cam=c_cam, D_cam=d_cam, frozen=frozen)
