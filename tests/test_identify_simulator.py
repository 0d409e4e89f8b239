"""An independent bench simulator for the identification tests, and its own checks.

It shares nothing with the tool's derivation or closed loop but the gimbal file's
numbers: the Newton-Euler equations of the chain about O are written here from
the frame definitions (each body's moment of momentum about O and the moment of
its weight), built in CasADi SX only to be fast, and integrated with RK4.

The rig it models is what a bench log records: a digital loop at ``rate`` [Hz]
that reads 16-bit absolute encoders, commands ``tau = excitation - kp q_enc - kd
dq_enc`` (dq_enc the encoder difference over a sample), and the motor applies
each command ``delay`` [s] later, held for a sample (zero-order hold). The base is
still and level (specific force [0, 0, -g] in B).
"""
from __future__ import annotations

from dataclasses import dataclass

import casadi as ca
import numpy as np

from isp_codegen.gimbal.gimbal_file import AXES, GimbalDescription

#: A 16-bit absolute encoder: counts per turn.
ENCODER_COUNTS = 65536


def _rotation(axis, angle):
    """parent_R_child for a turn by ``angle`` about the unit ``axis`` (SX or float)."""
    x, y, z = axis
    k = ca.DM([[0, -z, y], [z, 0, -x], [-y, x, 0]])
    return ca.DM.eye(3) + ca.sin(angle) * k + (1 - ca.cos(angle)) * (k @ k)


def required_torques(gimbal: GimbalDescription, q, dq, ddq, gravity_field):
    """Joint torques (file order) that give the motion q, dq, ddq (file order) [N m],
    friction left out: e_j . sum over bodies i >= j of (dL_i/dt - moment of weight_i), in B."""
    n = gimbal.n_joints
    base_R = ca.DM.eye(3)
    w = ca.SX.zeros(3)
    dw = ca.SX.zeros(3)
    moments, axes_in_base = [], []
    for j, joint in enumerate(gimbal.joints):
        e = ca.DM(AXES[joint.axis])
        rot = _rotation(AXES[joint.axis], q[j])
        axes_in_base.append(base_R @ e)
        base_R = base_R @ rot
        w_parent = rot.T @ w
        w = w_parent + e * dq[j]
        dw = rot.T @ dw + ca.cross(w_parent, e * dq[j]) + e * ddq[j]
        c = ca.DM(joint.com)
        inertia_o = ca.DM(joint.inertia_tensor()) + joint.mass * (
            float(c.T @ c) * ca.DM.eye(3) - c @ c.T)
        momentum_rate = inertia_o @ dw + ca.cross(w, inertia_o @ w)
        weight_moment = ca.cross(c, joint.mass * (base_R.T @ gravity_field))
        moments.append(base_R @ (momentum_rate - weight_moment))
    return ca.vertcat(*[ca.dot(axes_in_base[j], sum(moments[j:], ca.SX.zeros(3)))
                        for j in range(n)])


@dataclass(frozen=True)
class Rig:
    """The bench: loop rate [Hz], holding gains (file order) and the torque's delay [s]."""

    rate: float = 1000.0
    kp: tuple[float, ...] = (0.0, 0.0, 0.0)
    kd: tuple[float, ...] = (0.0, 0.0, 0.0)
    delay: float = 2e-3
    substeps: int = 4
    #: |command| <= limit, one for all joints or one per joint (file order) [N m]
    torque_limit: float | tuple[float, ...] = np.inf


def simulate_bench(gimbal: GimbalDescription, rig: Rig, excitation: np.ndarray) -> dict:
    """Fly ``excitation`` (samples x joints, file order) [N m] on the rig.

    Returns the log's columns: ``t`` [s], ``tau`` (the commanded torques) [N m] and
    ``q`` (the encoder angles) [rad], each (samples, joints) in file order.
    """
    n = gimbal.n_joints
    period = 1.0 / rig.rate
    lag = int(round(rig.delay * rig.rate))
    if abs(lag - rig.delay * rig.rate) > 1e-9:
        raise ValueError("this rig delays by whole samples")
    q, dq, ddq = ca.SX.sym("q", n), ca.SX.sym("dq", n), ca.SX.sym("ddq", n)
    field = ca.DM([0.0, 0.0, gimbal.gravity])   # -specific force of a still, level base
    torque = required_torques(gimbal, q, dq, ddq, field)
    mass = ca.jacobian(torque, ddq)
    bias = ca.substitute(torque, ddq, ca.DM.zeros(n))
    tau = ca.SX.sym("tau", n)
    viscous = ca.DM([j.viscous for j in gimbal.joints])
    coulomb = ca.DM([j.coulomb for j in gimbal.joints])
    accel = ca.solve(mass, tau - viscous * dq - coulomb * ca.sign(dq) - bias)
    f = ca.Function("f", [q, dq, tau], [accel])

    # One loop period: encoder, holding law, delay line, RK4 over the held torque.
    x = ca.SX.sym("x", 2 * n)
    q_prev = ca.SX.sym("q_prev", n)
    line = ca.SX.sym("line", n * max(lag, 1))
    ff = ca.SX.sym("ff", n)
    resolution = 2 * np.pi / ENCODER_COUNTS
    q_enc = ca.floor(x[:n] / resolution + 0.5) * resolution
    command = ff - ca.DM(rig.kp) * q_enc - ca.DM(rig.kd) * (q_enc - q_prev) / period
    limit = ca.DM(np.broadcast_to(np.asarray(rig.torque_limit, float), (n,)).copy())
    command = ca.fmin(ca.fmax(command, -limit), limit)
    if lag:
        applied, new_line = line[:n], ca.vertcat(line[n:], command)
    else:
        applied, new_line = command, line
    h = period / rig.substeps
    state = x
    for _ in range(rig.substeps):
        def rate(s):
            return ca.vertcat(s[n:], f(s[:n], s[n:], applied))
        k1 = rate(state)
        k2 = rate(state + h / 2 * k1)
        k3 = rate(state + h / 2 * k2)
        k4 = rate(state + h * k3)
        state = state + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
    carry = ca.vertcat(state, q_enc, new_line)
    step = ca.Function("step", [ca.vertcat(x, q_prev, line), ff],
                       [carry, ca.vertcat(command, q_enc)])
    samples = excitation.shape[0]
    roll = step.mapaccum(samples)
    start = np.zeros(2 * n + n + n * max(lag, 1))
    _, logged = roll(start, np.asarray(excitation, float).T)
    logged = np.array(logged).T
    return {"t": np.arange(samples) * period, "tau": logged[:, :n], "q": logged[:, n:]}


def multisine(rate: float, duration: float, amplitude: np.ndarray, band: tuple[float, float],
              seed: int) -> np.ndarray:
    """Random-phase multisines, one per joint on interleaved harmonics of 1/duration
    within ``band`` [Hz], each scaled to its joint's ``amplitude`` peak [N m]."""
    rng = np.random.default_rng(seed)
    t = np.arange(int(round(rate * duration))) / rate
    n = len(amplitude)
    lines = np.arange(int(np.ceil(band[0] * duration)), int(band[1] * duration) + 1)
    out = np.zeros((t.size, n))
    for j in range(n):
        own = lines[j::n]
        phases = rng.uniform(0, 2 * np.pi, own.size)
        signal = np.sin(2 * np.pi * np.outer(t, own / duration) + phases).sum(axis=1)
        out[:, j] = amplitude[j] * signal / np.max(np.abs(signal))
    return out


def write_log(path, gimbal: GimbalDescription, log: dict) -> None:
    """The bench log as CSV: t [s], tau_<joint> [N m], q_<joint> [rad] (file order)."""
    names = [j.name for j in gimbal.joints]
    header = ["t [s]", *(f"tau_{n} [N m]" for n in names), *(f"q_{n} [rad]" for n in names)]
    data = np.column_stack([log["t"], log["tau"], log["q"]])
    with open(path, "w", encoding="utf-8") as handle:
        handle.write("# a bench log of the independent test simulator\n")
        handle.write(",".join(header) + "\n")
        np.savetxt(handle, data, delimiter=",", fmt="%.9g")


# --- the simulator's own checks ---------------------------------------------------------

def test_the_newton_euler_torques_match_the_independent_reference_on_the_paper_gimbal(rng):
    """tests/reference_gimbal.py (another derivation) gives the same torques, balanced bodies."""
    import reference_gimbal

    from isp_codegen.gimbal.gimbal_file import read_preset

    gimbal = read_preset("paper")
    q, dq, ddq = (rng.uniform(-1, 1, 3) for _ in range(3))
    inertia = np.concatenate([j.inertia[:3] for j in reversed(gimbal.joints)])
    expected = reference_gimbal.euler_side(q, dq, ddq, np.zeros(3), np.zeros(3), inertia)
    got = required_torques(gimbal, ca.DM(q[::-1]), ca.DM(dq[::-1]), ca.DM(ddq[::-1]),
                           ca.DM([0, 0, 9.81]))
    np.testing.assert_allclose(np.array(ca.evalf(got)).ravel()[::-1], expected, rtol=1e-12,
                               atol=1e-15)


def test_a_single_free_rotor_accelerates_as_torque_over_inertia():
    """One joint driven, no friction, no holding: q = tau t^2 / (2 I) between samples
    (the other joints at rest stay at rest on a balanced, principal gimbal)."""
    from isp_codegen.gimbal.gimbal_file import read_preset

    gimbal = read_preset("paper")
    frictionless = GimbalDescription(**{**gimbal.__dict__, "joints": tuple(
        type(j)(**{**j.__dict__, "viscous": 0.0, "coulomb": 0.0}) for j in gimbal.joints)})
    torque = 1e-3
    excitation = np.zeros((200, 3))
    excitation[:, 2] = torque          # roll, the innermost joint
    log = simulate_bench(frictionless, Rig(delay=0.0), excitation)
    t_end = 0.2                        # the last logged angle is read at t = 0.199 s
    expected = torque * (t_end - 1e-3) ** 2 / (2 * gimbal.joints[2].inertia[0])
    resolution = 2 * np.pi / ENCODER_COUNTS
    assert abs(log["q"][-1, 2] - expected) <= resolution
    assert np.all(log["q"][:, :2] == 0.0)
