"""The generated functions (run time, no SymPy) against an independent NumPy model."""
from __future__ import annotations

import numpy as np
import pytest
import reference_gimbal as ref
from conftest import random_inputs, random_rigid_inertia

from isp_codegen import model
from isp_codegen.params import Gimbal

#: Agreement with the independent model: both are exact, so only rounding differs;
#: the states span several orders of magnitude in inertia, hence relative to the norm.
MODEL_RTOL = 1e-9
N_SAMPLES = 200

CONTRACT_IO = {
    "kinematics": (["q", "dq", "w"], ["w_yaw", "w_pitch", "w_roll"]),
    "a_terms": (["q", "inertia"],
                ["A_Rphi", "A_Rpsi", "A_Ptheta", "A_Ppsi", "A_Yphi", "A_Ypsi", "A_Ytheta"]),
    "mass_matrix": (["q", "inertia"], ["M"]),
    "generalized_torques": (["q", "dq", "w", "dw", "tau", "inertia", "viscous", "coulomb"],
                            ["MXR", "MYP", "MZY"]),
    "dynamics_full": (["q", "dq", "w", "dw", "tau", "inertia", "viscous", "coulomb"], ["ddq"]),
    "dynamics_simplified": (["q", "dq", "w", "dw", "tau", "inertia", "viscous", "coulomb"],
                            ["ddq"]),
    "los_rates": (["q", "w", "dw"], ["dq", "ddq"]),
}


def call(name, inputs):
    f = model.load(name)
    out = f(**{k: inputs[k] for k in f.name_in()})
    return {k: np.array(v.full()).squeeze() for k, v in out.items()}


def assert_close(actual, expected, rtol=MODEL_RTOL):
    scale = max(np.linalg.norm(expected), 1e-300)
    np.testing.assert_allclose(actual, expected, rtol=0, atol=rtol * scale)


@pytest.mark.parametrize("name", sorted(CONTRACT_IO))
def test_contract_names(name):
    f = model.load(name)
    assert list(f.name_in()) == CONTRACT_IO[name][0]
    assert list(f.name_out()) == CONTRACT_IO[name][1]


def test_unknown_function_names_the_known_ones():
    with pytest.raises(KeyError, match="dynamics_full"):
        model.load("no_such_function")


def test_kinematics_matches_reference(rng):
    for _ in range(N_SAMPLES):
        x = random_inputs(rng)
        out = call("kinematics", x)
        rates = ref.chain_rates(x["q"], x["dq"], np.zeros(3), x["w"], np.zeros(3))
        for key, (w_ref, _) in zip(("w_yaw", "w_pitch", "w_roll"), rates):
            assert_close(out[key], w_ref)


def test_mass_matrix_and_a_terms_match_reference(rng):
    for _ in range(N_SAMPLES):
        x = random_inputs(rng)
        m = call("mass_matrix", x)["M"]
        assert_close(m, ref.mass_matrix(x["q"], x["inertia"]))
        a = call("a_terms", x)
        # App. A1 Eq. (1)-(3): where each A-term sits in M (rows/cols [phi, theta, psi]).
        placement = {"A_Rphi": (0, 0), "A_Rpsi": (0, 2), "A_Ptheta": (1, 1), "A_Ppsi": (1, 2),
                     "A_Yphi": (2, 0), "A_Ytheta": (2, 1), "A_Ypsi": (2, 2)}
        for name, (i, j) in placement.items():
            assert a[name] == pytest.approx(m[i, j], rel=1e-14, abs=1e-18)
        assert m[0, 1] == 0 and m[1, 0] == 0


def test_generalized_torques_and_dynamics_match_reference(rng):
    for _ in range(N_SAMPLES):
        x = random_inputs(rng)
        gen = call("generalized_torques", x)
        expected = ref.generalized_torques(**x)
        assert_close(np.array([gen["MXR"], gen["MYP"], gen["MZY"]]), expected)
        assert_close(call("dynamics_full", x)["ddq"], ref.dynamics_full(**x))


def test_mass_matrix_symmetric_positive_definite_over_all_angles(rng, paper_gimbal):
    gimbals = [paper_gimbal] + [Gimbal(inertia=random_rigid_inertia(rng)) for _ in range(20)]
    f = model.load("mass_matrix")
    for gimbal in gimbals:
        for q in rng.uniform(-np.pi, np.pi, (100, 3)):
            m = np.array(f(q=q, inertia=gimbal.inertia)["M"])
            np.testing.assert_array_equal(m, m.T)
            assert np.linalg.eigvalsh(m).min() > 0
    # Gimbal lock (theta = 90 deg) is singular for the kinematics, not for M.
    m = np.array(f(q=[0.3, np.pi / 2, -1.0], inertia=paper_gimbal.inertia)["M"])
    assert np.linalg.eigvalsh(m).min() > 0


def rk4(f, x, h):
    k1 = f(x)
    k2 = f(x + h / 2 * k1)
    k3 = f(x + h / 2 * k2)
    k4 = f(x + h * k3)
    return x + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)


#: RK4 at h = 1e-3 s over 2 s: the energy error is O(h^4) per unit time, ~1e-10 here.
ENERGY_RTOL = 1e-8


def test_energy_conserved_without_friction_torque_or_base_motion(rng, paper_gimbal):
    dynamics = model.load("dynamics_full")
    energy = model.load("kinetic_energy")
    zero = np.zeros(3)
    gimbal = paper_gimbal.frictionless()

    def rhs(x):
        ddq = dynamics(x[:3], x[3:], zero, zero, zero, gimbal.inertia, zero, zero)
        return np.concatenate([x[3:], np.array(ddq).ravel()])

    x = np.concatenate([rng.uniform(-1, 1, 3), rng.uniform(-2, 2, 3)])
    e0 = float(energy(x[:3], x[3:], zero, gimbal.inertia))
    energies = []
    for _ in range(2000):
        x = rk4(rhs, x, 1e-3)
        energies.append(float(energy(x[:3], x[3:], zero, gimbal.inertia)))
    assert np.ptp(x[:3]) > 0.1  # it really moved
    assert np.max(np.abs(np.array(energies) - e0)) < ENERGY_RTOL * e0


def test_kinetic_energy_is_half_dq_m_dq_on_still_base(rng):
    for _ in range(50):
        x = random_inputs(rng)
        m = call("mass_matrix", x)["M"]
        t = float(model.load("kinetic_energy")(x["q"], x["dq"], np.zeros(3), x["inertia"]))
        assert t == pytest.approx(0.5 * x["dq"] @ m @ x["dq"], rel=1e-12)


def test_simplified_equals_full_when_roll_gimbal_is_axisymmetric(rng):
    for _ in range(N_SAMPLES):
        x = random_inputs(rng)
        x["inertia"][2] = x["inertia"][1]  # Assumption 1 (Eq. 8): I_Rz = I_Ry
        assert_close(call("dynamics_simplified", x)["ddq"], call("dynamics_full", x)["ddq"])


def test_simplified_differs_from_full_when_roll_gimbal_is_not_axisymmetric(rng):
    x = random_inputs(rng)
    x["inertia"][1:3] = [1e-3, 3e-3]
    x["q"] = np.array([0.7, 0.3, 0.1])  # sin(2 phi) cos(theta) far from 0: coupling active
    full, simple = call("dynamics_full", x)["ddq"], call("dynamics_simplified", x)["ddq"]
    assert np.linalg.norm(full - simple) > 1e-3 * np.linalg.norm(full)


def test_los_rates_keep_the_camera_inertially_still(rng):
    los = model.load("los_rates")
    kin = model.load("kinematics")
    for _ in range(N_SAMPLES):
        x = random_inputs(rng)
        x["q"][1] = rng.uniform(-1.2, 1.2)  # away from gimbal lock at +-90 deg
        out = los(q=x["q"], w=x["w"], dw=x["dw"])
        dq, ddq = np.array(out["dq"]).ravel(), np.array(out["ddq"]).ravel()
        w_roll = np.array(kin(q=x["q"], dq=dq, w=x["w"])["w_roll"]).ravel()
        assert np.linalg.norm(w_roll) < 1e-12 * max(1.0, np.linalg.norm(x["w"]))
        # The camera's angular acceleration vanishes too (reference model, not generated).
        _, _, (w_r, dw_r) = ref.chain_rates(x["q"], dq, ddq, x["w"], x["dw"])
        assert np.linalg.norm(dw_r) < 1e-10 * max(1.0, np.linalg.norm(x["dw"]))


def test_one_axis_locked_is_a_single_rotor(rng, paper_gimbal):
    """Only the roll joint moves, base still: I_Rx ddphi = tau_R - D dphi - F sign(dphi)."""
    x = random_inputs(rng, paper_gimbal)
    x.update(q=np.array([0.4, 0.0, 0.0]), dq=np.array([1.5, 0.0, 0.0]), w=np.zeros(3),
             dw=np.zeros(3), tau=np.array([0.02, 0.0, 0.0]))
    ddq = call("dynamics_full", x)["ddq"]
    i_rx, d, f = paper_gimbal.inertia[0], paper_gimbal.viscous[0], paper_gimbal.coulomb[0]
    assert ddq[0] == pytest.approx((0.02 - d * 1.5 - f) / i_rx, rel=1e-12)
