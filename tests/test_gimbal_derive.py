"""The generated functions of every gimbal preset.

Energy balances along simulated motions, a symmetric positive-definite mass
matrix, the line-of-sight rates, a hand-worked static case, the paper preset's
identity with the paper's functions, and freshness of generated/gimbals/.
"""
from __future__ import annotations

import casadi as ca
import numpy as np
import pytest
from gimbal_helpers import call, random_parameters, random_state, relative_error

from isp_codegen import model
from isp_codegen.gimbal.gimbal_file import read_preset
from isp_codegen.params import PAPER_INERTIA

PRESETS = ("paper", "paper-imbalanced", "pan-tilt", "yaw-roll-pitch")
CONTRACT_IO = {
    "mass_matrix": (["q", "body_inertia", "mass", "com"], ["M"]),
    "generalized_forces": (["q", "dq", "w", "dw", "specific_force", "tau", "body_inertia", "mass",
                            "com", "viscous", "coulomb"], ["h"]),
    "dynamics": (["q", "dq", "w", "dw", "specific_force", "tau", "body_inertia", "mass", "com",
                  "viscous", "coulomb"], ["ddq"]),
    "los_rates": (["q", "w", "dw"], ["dq", "ddq"]),
    "kinetic_energy": (["q", "dq", "w", "body_inertia", "mass", "com"], ["T"]),
    "potential_energy": (["q", "specific_force", "mass", "com"], ["V"]),
}
#: Same expressions evaluated along two routes in double precision: rounding only.
IDENTITY_RTOL = 1e-12
N_SAMPLES = 100


def load(name: str, gimbal: str) -> ca.Function:
    return model.load(name, gimbal=gimbal)


@pytest.mark.parametrize("gimbal", PRESETS)
def test_contract_names_and_sizes(gimbal):
    n = read_preset(gimbal).n_joints
    sizes = {"q": n, "dq": n, "w": 3, "dw": 3, "specific_force": 3, "tau": n,
             "body_inertia": 6 * n, "mass": n, "com": 3 * n, "viscous": n, "coulomb": n}
    for name, (inputs, outputs) in CONTRACT_IO.items():
        f = load(name, gimbal)
        assert list(f.name_in()) == inputs
        assert list(f.name_out()) == outputs
        assert [f.size1_in(k) for k in range(f.n_in())] == [sizes[i] for i in inputs]
    assert load("mass_matrix", gimbal).size_out(0) == (n, n)


# --- Energy ----------------------------------------------------------------------------

#: RK4 at h = 1e-3 s over 1 s: the balance's error is O(h^4) (halving h divides it by
#: 16), about 1e-10 of the energies here; the margin covers other motions.
ENERGY_RTOL = 1e-8
ENERGY_STEP = 1e-3   # [s]
ENERGY_DURATION = 1.0  # [s]
#: Speed loop of the motors [N m s]: with inertias of 1e-4 to 1e-2 kg m^2 it settles
#: within 0.5 to 0.005 s, far slower than the step (h K / I <= 0.2).
SPEED_GAIN = 0.02


def _energy_run(gimbal_name: str, base, rng):
    """Integrate the generated dynamics with RK4; return the balance along the way.

    ``base(t)`` gives (w, dw, f, df) as CasADi expressions of t. The state carries,
    beside q and dq, the work W of the joint torques (motor minus friction) and the
    work P of the base's motion on the gimbal:

        dW/dt = Q . dq,   Q = tau - D dq - F sign(dq)
        dP/dt = -dT/dw . dw + dV/df . df

    With L = T - V and the base's w(t), f(t) prescribed, the Jacobi integral
    E = T2 - T0 + V (T2 the part of T quadratic in dq, T0 the part without dq)
    changes by dE/dt = Q . dq - dL/dt|explicit, which is what W and P add up, so
    E - W - P stays constant. With the base still, E = T + V and P = 0.

    The motors hold each joint near a few rad/s against its friction (a speed loop,
    tau = D dq0 + F sign(dq0) + K (dq0 - dq); any tau will do, W integrates it), so
    no joint rate crosses zero: there Coulomb friction's sign would switch inside a
    step and RK4 drop to first order, which says nothing about the model. The test
    checks that premise.
    """
    gimbal = read_preset(gimbal_name)
    n, p = gimbal.n_joints, gimbal.parameters()
    body = [p["body_inertia"], p["mass"], p["com"]]
    dyn = load("dynamics", gimbal_name)
    kinetic, potential = load("kinetic_energy", gimbal_name), load("potential_energy", gimbal_name)

    q, dq, w, f = (ca.MX.sym(s, k) for s, k in (("q", n), ("dq", n), ("w", 3), ("f", 3)))
    energy = kinetic(q, dq, w, *body)
    field = potential(q, f, p["mass"], p["com"])
    d_energy_dw = ca.Function("dT_dw", [q, dq, w], [ca.gradient(energy, w)])
    d_field_df = ca.Function("dV_df", [q, f], [ca.gradient(field, f)])

    dq0 = rng.uniform(2, 4, n) * rng.choice([-1, 1], n)
    feed_forward = p["viscous"] * dq0 + p["coulomb"] * np.sign(dq0)

    def rhs(t, x):
        q_, dq_ = x[:n], x[n:2 * n]
        w_, dw_, f_, df_ = base(t)
        tau = feed_forward + SPEED_GAIN * (dq0 - dq_)
        ddq = dyn(q_, dq_, w_, dw_, f_, tau, *body, p["viscous"], p["coulomb"])
        joint = tau - p["viscous"] * dq_ - p["coulomb"] * ca.sign(dq_)
        base_power = -ca.dot(d_energy_dw(q_, dq_, w_), dw_) + ca.dot(d_field_df(q_, f_), df_)
        return ca.vertcat(dq_, ddq, ca.dot(joint, dq_), base_power)

    t, x, h = ca.MX.sym("t"), ca.MX.sym("x", 2 * n + 2), ENERGY_STEP
    k1 = rhs(t, x)
    k2 = rhs(t + h / 2, x + h / 2 * k1)
    k3 = rhs(t + h / 2, x + h / 2 * k2)
    k4 = rhs(t + h, x + h * k3)
    step = ca.Function("step", [t, x], [x + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)])
    w_t, _, f_t, _ = base(t)
    zero_n, zero_3 = np.zeros(n), np.zeros(3)
    t2 = kinetic(x[:n], x[n:2 * n], zero_3, *body)
    t0 = kinetic(x[:n], zero_n, w_t, *body)
    v = potential(x[:n], f_t, p["mass"], p["com"])
    w_work, p_work = x[2 * n], x[2 * n + 1]
    balance = ca.Function("balance", [t, x], [t2 - t0 + v - w_work - p_work,
                                              ca.vertcat(t2, t0, v, w_work, p_work)])

    state = np.concatenate([rng.uniform(-1, 1, n), dq0, [0.0, 0.0]])
    rows = []
    for k in range(round(ENERGY_DURATION / h)):
        e, parts = balance(k * h, state)
        rows.append([float(e), *np.array(parts).ravel(), *state[n:2 * n]])
        state = np.array(step(k * h, state)).ravel()
    rows = np.array(rows)
    return rows[:, 0], rows[:, 1:6], rows[:, 6:], dq0


def _assert_balance(balance, parts, rates, dq0):
    assert np.all(np.sign(rates) == np.sign(dq0)), "a joint rate crossed zero: see _energy_run"
    scale = np.max(np.abs(parts))
    drift = np.max(np.abs(balance - balance[0]))
    assert drift < ENERGY_RTOL * scale, (drift, scale)
    # It really exchanged energy: the motors' and friction's work is not small.
    assert np.ptp(parts[:, 3]) > 1e-3 * scale


@pytest.mark.parametrize("gimbal", PRESETS)
def test_energy_balance_with_the_base_still(gimbal, rng):
    """Base tilted (0.3 rad roll, -0.2 rad pitch) and still: T + V - W is constant."""
    g = read_preset(gimbal).gravity
    f = -g * np.array([-np.sin(-0.2), np.sin(0.3) * np.cos(-0.2), np.cos(0.3) * np.cos(-0.2)])
    zero = ca.DM.zeros(3)
    balance, parts, rates, dq0 = _energy_run(gimbal, lambda t: (zero, zero, ca.DM(f), zero), rng)
    _assert_balance(balance, parts, rates, dq0)
    np.testing.assert_array_equal(parts[:, 1], 0.0)   # T0 = 0: no base rates
    np.testing.assert_array_equal(parts[:, 4], 0.0)   # P = 0: the base does no work
    if read_preset(gimbal).parameters()["mass"].any():
        assert np.ptp(parts[:, 2]) > 0  # the imbalance's potential took part


@pytest.mark.parametrize("gimbal", PRESETS)
def test_energy_balance_with_the_base_moving(gimbal, rng):
    """Base turning and accelerating: Jacobi integral minus joint and base work is constant."""
    aw, om, ph = rng.uniform(-1, 1, 3), rng.uniform(1, 4, 3), rng.uniform(0, 2 * np.pi, 3)
    f0, af, omf = np.array([1.0, -2.0, -9.81]), rng.uniform(-3, 3, 3), rng.uniform(1, 5, 3)

    def base(t):
        return (ca.DM(aw) * ca.sin(ca.DM(om) * t + ca.DM(ph)),
                ca.DM(aw * om) * ca.cos(ca.DM(om) * t + ca.DM(ph)),
                ca.DM(f0) + ca.DM(af) * ca.sin(ca.DM(omf) * t),
                ca.DM(af * omf) * ca.cos(ca.DM(omf) * t))

    balance, parts, rates, dq0 = _energy_run(gimbal, base, rng)
    _assert_balance(balance, parts, rates, dq0)
    assert np.ptp(parts[:, 4]) > 1e-4 * np.max(np.abs(parts))  # the base did work


def test_kinetic_energy_is_half_dq_m_dq_on_a_still_base(rng):
    for gimbal in PRESETS:
        g = read_preset(gimbal)
        for _ in range(20):
            x = random_state(rng, g)
            m = call(load("mass_matrix", gimbal), x)["M"]
            x["w"] = np.zeros(3)
            t = float(call(load("kinetic_energy", gimbal), x)["T"])
            assert t == pytest.approx(0.5 * x["dq"] @ m @ x["dq"], rel=IDENTITY_RTOL)


# --- Mass matrix -----------------------------------------------------------------------

#: M's mirrored entries are separate expressions: equal up to rounding only.
SYMMETRY_RTOL = 1e-14


@pytest.mark.parametrize("gimbal", PRESETS)
def test_mass_matrix_symmetric_positive_definite_over_all_angles(gimbal, rng):
    g = read_preset(gimbal)
    f = load("mass_matrix", gimbal)
    bodies = [g.parameters()] + [random_parameters(rng, g.n_joints) for _ in range(10)]
    for body in bodies:
        for q in rng.uniform(-np.pi, np.pi, (100, g.n_joints)):
            m = np.array(f(q=q, body_inertia=body["body_inertia"], mass=body["mass"],
                           com=body["com"])["M"])
            np.testing.assert_allclose(m, m.T, rtol=0, atol=SYMMETRY_RTOL * np.abs(m).max())
            assert np.linalg.eigvalsh(m).min() > 0


# --- Line of sight ---------------------------------------------------------------------

#: The held rates are zero up to rounding of terms of order |w| (|dw| for the
#: accelerations): observed 2e-15 of them.
LOS_ATOL = 1e-12


@pytest.mark.parametrize("gimbal", PRESETS)
def test_los_rates_hold_the_camera(gimbal, rng):
    g = read_preset(gimbal)
    camera = g.joints[-1].name
    los = load("los_rates", gimbal)
    kin = load("kinematics", gimbal)
    held = [0, 1, 2] if g.stabilize == "attitude" else \
        [k for k in range(3) if g.los_axis.lstrip("-") != "xyz"[k]]
    for _ in range(N_SAMPLES):
        # Within 1.2 rad of q = 0: away from the chains' singular angles (+-90 deg).
        x = random_state(rng, g, angle=1.2)
        out = call(los, x)
        moved = call(kin, {**x, "dq": out["dq"], "ddq": out["ddq"]})
        w_cam, dw_cam = moved[f"w_{camera}"], moved[f"dw_{camera}"]
        assert np.linalg.norm(w_cam[held]) < LOS_ATOL * max(1.0, np.linalg.norm(x["w"]))
        assert np.linalg.norm(dw_cam[held]) < LOS_ATOL * max(1.0, np.linalg.norm(x["dw"]))
        # The base really moved the camera: without the rates it would turn.
        still = call(kin, {**x, "dq": np.zeros(g.n_joints), "ddq": np.zeros(g.n_joints)})
        assert np.linalg.norm(still[f"w_{camera}"][held]) > 1e-3


def test_direction_gimbal_may_turn_about_its_line_of_sight(rng):
    g = read_preset("pan-tilt")
    x = random_state(rng, g, angle=1.0)
    out = call(load("los_rates", "pan-tilt"), x)
    w_cam = call(load("kinematics", "pan-tilt"), {**x, "dq": out["dq"], "ddq": out["ddq"]})["w_tilt"]
    assert abs(w_cam[0]) > 1e-3  # only y and z are held for a line of sight along x


# --- Hand-worked static case -------------------------------------------------------------

#: A handful of products of exact inputs.
STATIC_RTOL = 1e-13


def _static_forces(gimbal: str, parameters: dict, roll_of_base: float) -> np.ndarray:
    """h with everything at rest (q = 0, no rates, no torque) on a base rolled by beta."""
    g = 9.81
    n = read_preset(gimbal).n_joints
    # Rolled right side down by beta about its x: gravity [0, 0, g] of the level frame is
    # [0, g sin beta, g cos beta] in B, and the accelerometer reads f = -that.
    gravity_in_base = g * np.array([0.0, np.sin(roll_of_base), np.cos(roll_of_base)])
    x = {"q": np.zeros(n), "dq": np.zeros(n), "w": np.zeros(3), "dw": np.zeros(3),
         "specific_force": -gravity_in_base, "tau": np.zeros(n), **parameters}
    return call(load("generalized_forces", gimbal), x)["h"]


def test_static_imbalance_torque_on_the_right_joints_with_the_right_sign():
    """At q = 0 all frames are B's; the field's torque about O is m c x g_B = m c x (-f).

    Paper chain (state [roll, pitch, yaw]), camera nose-heavy by c = [1 cm, 0, 0],
    m = 0.5 kg, base rolled by beta: m c x g_B = [0, -m g c cos beta, m g c sin beta].
    The pitch joint holds the nose up (gravity turns it nose down, about -y) and,
    with the base rolled, the yaw joint feels the sideways pull (about +z).
    """
    beta, m, c, g = 0.4, 0.5, 0.01, 9.81
    p = read_preset("paper").parameters()
    p["mass"] = np.array([m, 0.0, 0.0])
    p["com"] = np.array([c, 0, 0, 0, 0, 0, 0, 0, 0], dtype=float)
    h = _static_forces("paper", p, beta)
    expected = np.array([0.0, -m * g * c * np.cos(beta), m * g * c * np.sin(beta)])
    np.testing.assert_allclose(h, expected, rtol=STATIC_RTOL, atol=1e-16)


def test_static_imbalance_loads_only_the_joints_inboard_of_the_body():
    """Handheld chain yaw -> roll -> pitch (state [pitch, roll, yaw]).

    The roll arm's centre of mass 2 cm below O (z down) on a base rolled by beta: its
    torque m c x g_B = [-m g c sin beta, 0, 0] is about x, so only the roll joint holds
    it; the pitch joint, outboard of the roll arm, carries none of it. The camera's
    nose-heaviness loads the pitch and yaw joints as on the paper's chain.
    """
    beta, g = 0.4, 9.81
    p = read_preset("yaw-roll-pitch").parameters()
    m_cam, c_cam, m_arm, c_arm = 0.9, 0.01, 0.25, 0.02
    p["mass"] = np.array([m_cam, m_arm, 0.0])
    p["com"] = np.array([c_cam, 0, 0, 0, 0, c_arm, 0, 0, 0], dtype=float)
    h = _static_forces("yaw-roll-pitch", p, beta)
    expected = np.array([-m_cam * g * c_cam * np.cos(beta),
                         -m_arm * g * c_arm * np.sin(beta),
                         m_cam * g * c_cam * np.sin(beta)])
    np.testing.assert_allclose(h, expected, rtol=STATIC_RTOL, atol=1e-16)


def test_static_balanced_gimbal_feels_no_field():
    h = _static_forces("paper", read_preset("paper").parameters(), 0.4)
    np.testing.assert_array_equal(h, 0.0)


# --- The paper preset is the paper's model -----------------------------------------------

def _paper_inputs(rng):
    """A random state and a random Table-2-shaped gimbal, in both functions' inputs."""
    x = random_state(rng, read_preset("paper"))
    inertia = np.array(PAPER_INERTIA) * rng.uniform(0.5, 2.0, 9)
    body = np.zeros((3, 6))
    body[:, :3] = inertia.reshape(3, 3)   # [I_Rx, I_Ry, I_Rz | I_P.. | I_Y..], state order
    x.update(inertia=inertia, body_inertia=body.ravel(), mass=np.zeros(3), com=np.zeros(9),
             viscous=rng.uniform(0, 0.05, 3), coulomb=rng.uniform(0, 0.05, 3))
    return x


def test_paper_preset_equals_the_paper_functions(rng):
    """M = mass_matrix, h = [MXR, MYP, MZY], ddq = dynamics_full (Eq. 7), T = kinetic_energy."""
    for _ in range(N_SAMPLES):
        x = _paper_inputs(rng)
        assert relative_error(call(load("mass_matrix", "paper"), x)["M"],
                              call(model.load("mass_matrix"), x)["M"]) < IDENTITY_RTOL
        paper_h = call(model.load("generalized_torques"), x)
        assert relative_error(call(load("generalized_forces", "paper"), x)["h"],
                              [paper_h["MXR"], paper_h["MYP"], paper_h["MZY"]]) < IDENTITY_RTOL
        assert relative_error(call(load("dynamics", "paper"), x)["ddq"],
                              call(model.load("dynamics_full"), x)["ddq"]) < IDENTITY_RTOL
        assert relative_error(call(load("kinetic_energy", "paper"), x)["T"],
                              call(model.load("kinetic_energy"), x)["T"]) < IDENTITY_RTOL
        # A balanced gimbal does not feel the specific force at all.
        assert float(call(load("potential_energy", "paper"), x)["V"]) == 0.0


def test_paper_preset_los_rates_equal_the_paper_ones(rng):
    for _ in range(N_SAMPLES):
        x = _paper_inputs(rng)
        x["q"][1] = rng.uniform(-1.3, 1.3)  # away from gimbal lock, theta = +-90 deg
        ours, paper = call(load("los_rates", "paper"), x), call(model.load("los_rates"), x)
        assert relative_error(ours["dq"], paper["dq"]) < IDENTITY_RTOL
        assert relative_error(ours["ddq"], paper["ddq"]) < IDENTITY_RTOL


def test_paper_preset_under_assumption_1_equals_eq_12(rng):
    """With I_Ry = I_Rz (Eq. 8) the general dynamics is the paper's simplified Eq. 12."""
    for _ in range(N_SAMPLES):
        x = _paper_inputs(rng)
        x["inertia"][2] = x["inertia"][1]
        x["body_inertia"][2] = x["body_inertia"][1]
        assert relative_error(call(load("dynamics", "paper"), x)["ddq"],
                              call(model.load("dynamics_simplified"), x)["ddq"]) < IDENTITY_RTOL


def test_paper_imbalanced_without_its_imbalance_is_the_paper(rng):
    for _ in range(20):
        x = _paper_inputs(rng)
        assert relative_error(call(load("dynamics", "paper-imbalanced"), x)["ddq"],
                              call(load("dynamics", "paper"), x)["ddq"]) < IDENTITY_RTOL
