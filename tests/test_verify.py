"""`isp verify`: each check with a gimbal that passes and one that fails, the envelope
figures against an independent NumPy evaluation, and the exit statuses 0/1/2."""
from __future__ import annotations

import json
from dataclasses import dataclass

import numpy as np
import pytest
import reference_gimbal as ref
from conftest import SEED, random_rigid_inertia

from isp_codegen import crosscheck_report, model
from isp_codegen import verify as v
from isp_codegen.cli import main
from isp_codegen.gimbal.reference import initial_reference, reference_trajectory
from isp_codegen.params import Gimbal
from isp_codegen.verify import grid
from isp_codegen.verify.report import crosscheck_summary

#: Agreement of two exact evaluations of the same quantity (generated CasADi vs the
#: NumPy Newton-Euler model): only rounding differs.
EXACT_RTOL = 1e-9
#: A relative error that is pure rounding: the paper's gimbal has I_Ry = I_Rz, so the
#: simplified and full models are the same function written two ways.
ROUNDING = 1e-12
#: RK4 at 1 ms on base motions of a few tenths of a hertz: the error is ~(h f)^4, far
#: below this; used for the line-of-sight reference against its closed form.
REFERENCE_ATOL = 1e-8   # [rad]
#: The generated printed formula (paper_eq22_F) and a NumPy transcription of it evaluate
#: the same expression in different orders: a few units in the last place.
PRINTED_FORMULA_RTOL = 1e-14
#: Envelope samples in the fast tests: enough for stable percentiles of these smooth
#: errors, few enough that the NumPy model reproduces them in well under a second.
N_SAMPLES = 300

PAPER = Gimbal()
#: Assumption 1 fails: the roll gimbal is 50 % stiffer about z than about y.
UNEQUAL_ROLL = PAPER.with_inertia(I_Rz=1.5 * PAPER.inertia_of("I_Ry"))
#: Assumption 1 holds: 0.01 % difference, a machining tolerance.
NEARLY_EQUAL_ROLL = PAPER.with_inertia(I_Rz=1.0001 * PAPER.inertia_of("I_Ry"))
#: Assumption 2 fails: I_Px above I_Yz.
# I_Py raised with I_Px so that the pitch body stays a rigid body (I_Px <= I_Py + I_Pz).
HEAVY_PITCH_X = PAPER.with_inertia(I_Px=6.0e-3, I_Py=2.6e-3)


def write_config(tmp_path, gimbal: Gimbal) -> str:
    path = tmp_path / "gimbal.toml"
    path.write_text("[gimbal]\ninertia = [" + ", ".join(repr(float(x)) for x in gimbal.inertia)
                    + "]\n")
    return str(path)


# --- Assumption 1 ------------------------------------------------------------------------

def test_assumption_1_holds_for_the_paper(paper_gimbal):
    check = v.check_assumption_1(paper_gimbal, v.Envelope())
    assert check.status == v.HOLDS
    assert check.figures["relative_difference"] == 0.0
    assert check.figures["coupling_max_abs"] == 0.0
    assert check.figures["ddq_worst_case_relative_error"] < ROUNDING


def test_assumption_1_holds_within_its_tolerance():
    check = v.check_assumption_1(NEARLY_EQUAL_ROLL, v.Envelope())
    assert check.status == v.HOLDS
    assert 0 < check.figures["ddq_worst_case_relative_error"] < v.ASSUMPTION_1_TOLERANCE


def test_assumption_1_fails_for_an_unequal_roll_gimbal():
    check = v.check_assumption_1(UNEQUAL_ROLL, v.Envelope())
    assert check.status == v.FAILS and check.margin < 0
    i_ry, i_rz = UNEQUAL_ROLL.inertia[1:3]
    assert check.figures["relative_difference"] == pytest.approx(1 / 3)
    # Eq. (7)/(10): |A_Ppsi| = |I_Ry - I_Rz| |sin(phi) cos(phi)| cos(theta), largest at
    # phi = 45 deg (mod 90) and theta = 0, where it is |I_Ry - I_Rz| / 2.
    assert check.figures["coupling_max_abs"] == pytest.approx(abs(i_ry - i_rz) / 2, rel=1e-12)


def test_assumption_1_worst_case_bounds_the_sampled_error_independently(rng):
    """The worst case ||M_s^-1 (M - M_s)||_2 is reproduced with the NumPy model at its
    angle, and no sampled state of the envelope exceeds it."""
    check = v.check_assumption_1(UNEQUAL_ROLL, v.Envelope())
    at = check.figures["ddq_worst_case_at"]
    q = np.deg2rad([at["roll_deg"], at["pitch_deg"], 0.0])
    mass = ref.mass_matrix(q, UNEQUAL_ROLL.inertia)
    mass_s = ref.mass_matrix(q, v.simplified_inertia(UNEQUAL_ROLL.inertia))
    bound = np.linalg.norm(np.linalg.solve(mass_s, mass - mass_s), 2)
    assert check.figures["ddq_worst_case_relative_error"] == pytest.approx(bound, rel=EXACT_RTOL)
    states = v.sample_envelope(v.Envelope(), N_SAMPLES, SEED)
    errors = v.model_errors(UNEQUAL_ROLL, states)["ddq_simplified"]
    assert errors.max() <= bound * (1 + EXACT_RTOL)


# --- Assumption 2 ------------------------------------------------------------------------

def test_assumption_2_holds_for_the_paper_with_its_margin(paper_gimbal):
    check = v.check_assumption_2(paper_gimbal, v.Envelope())
    assert check.status == v.HOLDS
    assert check.margin == pytest.approx(5.46e-3 - 4.98e-3)
    assert check.figures["relative_margin"] == pytest.approx((5.46e-3 - 4.98e-3) / 5.46e-3)
    assert "I_Yz - I_Px = 0.00048 kg m^2 (8.8% of I_Yz)" in check.summary
    assert check.figures["needed_by_derived_model"] is False


def test_assumption_2_fails_but_the_derived_model_does_not_need_it():
    check = v.check_assumption_2(HEAVY_PITCH_X, v.Envelope())
    assert check.status == v.FAILS
    assert check.margin == pytest.approx(5.46e-3 - 6.0e-3)
    derived = check.figures["derived"]["any_pitch"]
    assert derived["coefficient_min"] > 0
    assert derived["mass_matrix_min_eigenvalue"] > 0
    # The paper's printed coefficient (Eq. 13) reaches I_Yz - I_Px < 0 at theta = +-90 deg.
    assert check.figures["paper_coefficient_min_any_pitch"] == pytest.approx(check.margin)
    assert "derived model stays positive-definite" in check.summary
    assert any("not needed by the correct model" in note for note in check.notes)


#: A gimbal whose derived coefficient I_Yz + I_Px s^2 + c^2 (...) falls with s^2 (small
#: I_Px): its minimum is at the wide end of the pitch range, where I_Rx sin^2 does not vanish.
WIDE_END_MINIMUM = PAPER.with_inertia(I_Rx=3.0e-3, I_Ry=1.515e-3, I_Rz=1.515e-3, I_Px=1.0e-3,
                                      I_Py=2.5e-3)


@pytest.mark.parametrize("gimbal", [HEAVY_PITCH_X, WIDE_END_MINIMUM], ids=["heavy", "wide_end"])
def test_assumption_2_derived_coefficient_independently(gimbal):
    """The smallest A_Ypsi - I_Rx sin^2(theta), from the NumPy model's mass matrix
    (its [psi, psi] entry is A_Ypsi) at the reported angle, and in closed form on the
    check's grid."""
    check = v.check_assumption_2(gimbal, v.Envelope())
    for label, pitch in (("pitch_range", None), ("any_pitch", (-89.0, 89.0))):
        figures = check.figures["derived"][label]
        at = figures["coefficient_min_at"]
        q = np.deg2rad([at["roll_deg"], at["pitch_deg"], 0.0])
        expected = (ref.mass_matrix(q, gimbal.inertia)[2, 2]
                    - gimbal.inertia[0] * np.sin(q[1]) ** 2)
        assert figures["coefficient_min"] == pytest.approx(expected, rel=EXACT_RTOL)
        points, _ = grid.grid_terms(gimbal.inertia, v.Envelope(), pitch)
        smallest = _derived_coefficient(points.phi, points.theta, gimbal.inertia).min()
        assert figures["coefficient_min"] == pytest.approx(smallest, rel=EXACT_RTOL)
    if gimbal is WIDE_END_MINIMUM:
        assert abs(check.figures["derived"]["any_pitch"]["coefficient_min_at"]["pitch_deg"]) \
            == pytest.approx(89.0)


def test_assumption_2_quotes_the_crosscheck_entry(paper_gimbal):
    check = v.check_assumption_2(paper_gimbal, v.Envelope())
    entry = crosscheck_report.find_entry("A_Ypsi")
    assert entry is not None and entry["verdict"] == "mismatch"
    assert any(note.startswith("cross-check report, A_Ypsi: mismatch") for note in check.notes)


def test_verify_runs_without_a_crosscheck_report(tmp_path, monkeypatch, paper_gimbal):
    for name in ("functions.json",):  # the model itself must still load
        (tmp_path / name).write_bytes((model.generated_dir() / name).read_bytes())
    monkeypatch.setenv("ISP_CODEGEN_GENERATED", str(tmp_path))
    assert crosscheck_report.find_entry("A_Ypsi") is None
    check = v.check_assumption_2(paper_gimbal, v.Envelope())
    assert any("not found" in note for note in check.notes)
    assert crosscheck_summary()[0].startswith("Paper cross-check: not available")


def test_report_includes_the_crosscheck_summary():
    report = v.verify(samples=200)
    assert report.crosscheck[0].startswith("Paper cross-check (19 equations")
    assert "The paper's equations against the derivation" in v.to_markdown(report)
    assert report.to_dict()["crosscheck"] == report.crosscheck


# --- Assumption 3 ------------------------------------------------------------------------

def test_assumption_3_holds_for_the_paper(paper_gimbal):
    check = v.check_assumption_3(paper_gimbal, v.Envelope())
    assert check.status == v.HOLDS
    at = check.figures["max_ratio_at"]
    q = np.deg2rad([at["roll_deg"], at["pitch_deg"], 0.0])
    expected = paper_gimbal.inertia[0] * np.sin(q[1]) ** 2 / ref.mass_matrix(
        q, paper_gimbal.inertia)[2, 2]
    assert check.figures["max_ratio"] == pytest.approx(expected, rel=EXACT_RTOL)
    assert at["pitch_deg"] == pytest.approx(-10.0)


def test_assumption_3_fails_on_a_wide_pitch_range(paper_gimbal):
    check = v.check_assumption_3(paper_gimbal, v.Envelope(pitch_deg=(-60.0, 0.0)))
    assert check.status == v.FAILS
    assert check.figures["max_ratio"] > v.ASSUMPTION_3_TOLERANCE


# --- Assumption 4 ------------------------------------------------------------------------

def zyx_body_rates(angles, dangles):
    """Body rates of B = Rz(psi) Ry(theta) Rx(phi), in B, from Euler rates (by hand)."""
    phi, theta = angles[:, 0], angles[:, 1]
    dphi, dtheta, dpsi = dangles.T
    return np.column_stack([dphi - np.sin(theta) * dpsi,
                            np.cos(phi) * dtheta + np.sin(phi) * np.cos(theta) * dpsi,
                            -np.sin(phi) * dtheta + np.cos(phi) * np.cos(theta) * dpsi])


@dataclass
class SineAttitude:
    """Base Euler angles offset_i + amplitude_i sin(2 pi f_i t) [rad], for the tests."""

    offset: np.ndarray
    amplitude: np.ndarray
    frequency: np.ndarray

    def attitude(self, t):
        t = np.asarray(t, float)[:, None]
        return self.offset + self.amplitude * np.sin(2 * np.pi * self.frequency * t)

    def rates(self, t):
        t = np.asarray(t, float)[:, None]
        omega = 2 * np.pi * self.frequency
        dangles = self.amplitude * omega * np.cos(omega * t)
        # dw is not needed by the reference (dq_ref depends on q and w only).
        return zyx_body_rates(self.attitude(t[:, 0]), dangles), np.zeros((t.size, 3))


@dataclass
class RatesOnly:
    """A motion known by its rates only (like a gyro log): no attitude."""

    inner: SineAttitude

    def rates(self, t):
        return self.inner.rates(t)


def pitch_only(offset_deg: float, amplitude_deg: float) -> SineAttitude:
    return SineAttitude(np.deg2rad([0.0, offset_deg, 0.0]), np.deg2rad([0.0, amplitude_deg, 0.0]),
                        np.array([0.0, 0.15, 0.0]))


def test_reference_pitch_cancels_a_pure_base_pitch():
    motion = pitch_only(5.0, 3.0)
    t, q_ref = reference_trajectory(motion, 10.0, q0=initial_reference(motion))
    np.testing.assert_allclose(q_ref[:, 1], -motion.attitude(t)[:, 1], atol=REFERENCE_ATOL)
    np.testing.assert_allclose(q_ref[:, [0, 2]], 0.0, atol=REFERENCE_ATOL)


def test_reference_keeps_the_camera_inertially_still():
    """Three-axis base motion: base_R_camera(t) = R_IB(t)^T R_IC(0) for all t, with the
    rotations built by the NumPy model from the frame definitions."""
    motion = SineAttitude(np.deg2rad([2.0, 4.0, 10.0]), np.deg2rad([8.0, 3.0, 2.0]),
                          np.array([0.2, 0.15, 0.1]))

    def rot_zyx(angles_zyx_order):
        psi, theta, phi = angles_zyx_order
        return (ref.rotation(ref.E_Z, psi) @ ref.rotation(ref.E_Y, theta)
                @ ref.rotation(ref.E_X, phi))

    q0 = initial_reference(motion)
    t, q_ref = reference_trajectory(motion, 8.0, q0=q0)
    att = motion.attitude(t)
    cameras = [rot_zyx(a[::-1]) @ rot_zyx(q[::-1]) for a, q in zip(att[::500], q_ref[::500])]
    # Level at t = 0: the camera's z axis is the inertial z axis.
    np.testing.assert_allclose(cameras[0][2], [0, 0, 1], atol=1e-12)
    for camera in cameras[1:]:
        np.testing.assert_allclose(camera, cameras[0], atol=REFERENCE_ATOL)


def test_assumption_4_holds_for_a_bow_up_trim():
    motion = pitch_only(5.0, 3.0)
    _, q_ref = reference_trajectory(motion, 10.0, q0=initial_reference(motion))
    check = v.check_assumption_4(q_ref, "test")
    assert check.status == v.HOLDS
    assert check.figures["reference_pitch_min_deg"] == pytest.approx(-8.0, abs=1e-4)
    assert check.figures["reference_pitch_max_deg"] == pytest.approx(-2.0, abs=1e-4)
    assert check.margin == pytest.approx(2.0, abs=1e-4)


def test_assumption_4_fails_for_a_symmetric_sea():
    motion = pitch_only(0.0, 3.0)
    _, q_ref = reference_trajectory(motion, 10.0, q0=initial_reference(motion))
    check = v.check_assumption_4(q_ref, "test")
    assert check.status == v.FAILS
    assert check.margin == pytest.approx(-3.0, abs=1e-4)


def test_assumption_4_rates_only_motion_starts_from_zero():
    motion = RatesOnly(pitch_only(5.0, 3.0))
    np.testing.assert_array_equal(initial_reference(motion), np.zeros(3))
    _, q_ref = reference_trajectory(motion, 10.0)
    # Without an attitude the base is taken as level at t = 0: only the swing is seen.
    assert np.rad2deg(q_ref[:, 1]).max() == pytest.approx(3.0, abs=1e-4)


def test_assumption_4_says_how_to_check_the_models_where_the_motion_flies():
    motion = pitch_only(0.0, 3.0)
    _, q_ref = reference_trajectory(motion, 10.0, q0=initial_reference(motion))
    check = v.check_assumption_4(q_ref, "test", envelope=v.Envelope())
    assert any("--pitch-range -10 3" in note for note in check.notes)


def test_assumption_4_not_checked_without_a_motion():
    check = v.check_assumption_4(None)
    assert check.status == v.NOT_CHECKED and not check.failed


# --- Section 2-5 -------------------------------------------------------------------------

def test_control_coefficient_and_det_f_hold_for_the_paper(paper_gimbal):
    coefficient = v.check_control_coefficient(paper_gimbal, v.Envelope())
    det_f = v.check_det_f(paper_gimbal, v.Envelope())
    assert coefficient.status == det_f.status == v.HOLDS
    i_rx, i_ry, i_rz, _, i_py, i_pz, _, _, i_yz = paper_gimbal.inertia
    k = i_yz + i_pz + i_rz
    s2 = np.sin(np.deg2rad(-10.0)) ** 2
    # Eq. (23), in the form that is not garbled: (K - I_Rx s^2) / (I_Rx (I_Py + I_Ry) K^2).
    assert det_f.margin == pytest.approx((k - i_rx * s2) / (i_rx * (i_py + i_ry) * k ** 2),
                                         rel=EXACT_RTOL)
    # At theta = 0 the derived coefficient is I_Yz + I_Pz + I_Rz cos^2 + I_Ry sin^2 = K.
    assert coefficient.margin == pytest.approx(k, rel=1e-6)


def test_det_f_holds_for_a_large_gimbal_whose_det_f_is_small():
    """det F scales as inertia^-3: a gimbal 1000 times the paper's has det F ~ 0.1
    (kg m^2)^-3, still positive, and the check says so with the closed-form margin."""
    big = Gimbal(inertia=1000 * PAPER.inertia)
    check = v.check_det_f(big, v.Envelope())
    i_rx, i_ry, i_rz, _, i_py, i_pz, _, _, i_yz = big.inertia
    k = i_yz + i_pz + i_rz
    s2 = np.sin(np.deg2rad(-10.0)) ** 2
    expected = (k - i_rx * s2) / (i_rx * (i_py + i_ry) * k ** 2)
    assert 0 < expected < 1
    assert check.margin == pytest.approx(expected, rel=EXACT_RTOL)
    assert check.status == v.HOLDS


def test_check_grid_samples_every_whole_degree():
    """The deterministic grid has samples on every whole degree of the pitch range (its
    ends included) and of the roll range, so that a figure's angle reads as it is."""
    points, _ = grid.grid_terms(PAPER.inertia, v.Envelope())
    pitch = np.unique(np.rad2deg(points.theta))
    roll = np.unique(np.rad2deg(points.phi))
    for degree in range(-10, 1):
        assert np.isclose(pitch, degree, rtol=0, atol=1e-9).any(), degree
    for degree in range(-180, 1, 15):
        assert np.isclose(roll, degree, rtol=0, atol=1e-9).any(), degree
    assert pitch.min() == pytest.approx(-10.0) and pitch.max() == pytest.approx(0.0)


def test_det_f_model_error_is_the_norm_of_f_m_minus_identity():
    """det F's figure ||F M - I||_2, worst over the grid: reproduced at the reported point
    from Eq. (22) typed in here and the NumPy model's M, and no smaller than at other
    points of the grid."""
    check = v.check_det_f(UNEQUAL_ROLL, v.Envelope())

    def error(roll_deg, pitch_deg):
        q = np.deg2rad([roll_deg, pitch_deg, 0.0])
        f_m = eq22_by_hand(q[1], UNEQUAL_ROLL.inertia) @ ref.mass_matrix(q, UNEQUAL_ROLL.inertia)
        return np.linalg.norm(f_m - np.eye(3), 2)

    at = check.figures["ddq_worst_case_at"]
    worst = check.figures["ddq_worst_case_relative_error"]
    assert worst == pytest.approx(error(at["roll_deg"], at["pitch_deg"]), rel=EXACT_RTOL)
    assert 0 < worst < 1
    for roll in (-180.0, -135.0, -90.0, -45.0, -1.0):
        for pitch in (-10.0, -5.0, 0.0):
            assert error(roll, pitch) <= worst * (1 + EXACT_RTOL)


def test_det_f_fails_when_the_roll_inertia_outweighs_the_yaw_axis(paper_gimbal):
    """det F < 0 once I_Rx sin^2(theta) > K: a heavy roll gimbal on a wide pitch range."""
    # I_Ry + I_Rz just above I_Rx: the heaviest roll body about x that is still a rigid body.
    gimbal = paper_gimbal.with_inertia(I_Rx=0.02, I_Ry=0.0101, I_Rz=0.0101)
    check = v.check_det_f(gimbal, v.Envelope(pitch_deg=(-80.0, 0.0)))
    assert check.status == v.FAILS and check.margin < 0
    # The same gimbal 1000 times larger: det F 1e9 times smaller, |det F| < 1, still < 0.
    big = v.check_det_f(Gimbal(inertia=1000 * gimbal.inertia), v.Envelope(pitch_deg=(-80.0, 0.0)))
    assert -1 < big.margin < 0 and big.status == v.FAILS
    assert big.margin == pytest.approx(check.margin / 1e9, rel=EXACT_RTOL)


def _derived_coefficient(phi, theta, inertia):
    """A_Ypsi - I_Rx sin^2(theta) of the derivation, in closed form (Assumption 2's
    docstring): I_Yz + I_Px s^2 + c^2 (I_Pz + I_Ry sin^2(phi) + I_Rz cos^2(phi))."""
    i_rx, i_ry, i_rz, i_px, _, i_pz, _, _, i_yz = inertia
    s2, c2 = np.sin(theta) ** 2, np.cos(theta) ** 2
    return i_yz + i_px * s2 + c2 * (i_pz + i_ry * np.sin(phi) ** 2 + i_rz * np.cos(phi) ** 2)


def test_derived_control_coefficient_is_its_closed_form_on_random_gimbals(rng):
    """On random rigid gimbals over the widest pitch range, the check's margin is the
    smallest closed-form coefficient on its grid, found where it says, and positive.

    This replaces a test that only asserted the verdict HOLDS, which cannot fail for
    positive inertias (the coefficient is a sum of positive terms)."""
    envelope = v.Envelope(pitch_deg=(-89.0, 89.0))
    for _ in range(5):
        gimbal = Gimbal(inertia=random_rigid_inertia(rng, -5, -1))
        check = v.check_control_coefficient(gimbal, envelope)
        points, _ = grid.grid_terms(gimbal.inertia, envelope)
        values = _derived_coefficient(points.phi, points.theta, gimbal.inertia)
        assert check.margin == pytest.approx(values.min(), rel=EXACT_RTOL)
        at = check.figures["min_at"]
        assert _derived_coefficient(np.deg2rad(at["roll_deg"]), np.deg2rad(at["pitch_deg"]),
                                    gimbal.inertia) == pytest.approx(values.min(), rel=EXACT_RTOL)
        assert check.status == v.HOLDS and check.margin > 0


def test_paper_coefficient_is_eq13_with_the_printed_a_ypsi(rng):
    """The printed coefficient (App. A1 Eq. 9's A_Ypsi minus I_Rx sin^2) in closed form,
    I_Yz - I_Px s^2 + c^2 (I_Pz + I_Rz cos^2(phi) + I_Ry sin^2(phi)), at random angles
    and as the figure of Assumption 2 over the pitch range."""
    inertia = HEAVY_PITCH_X.inertia
    i_rx, i_ry, i_rz, i_px, _, i_pz, _, _, i_yz = inertia

    def printed(phi, theta):
        return (i_yz - i_px * np.sin(theta) ** 2 + np.cos(theta) ** 2
                * (i_pz + i_rz * np.cos(phi) ** 2 + i_ry * np.sin(phi) ** 2))

    phi, theta = rng.uniform(-np.pi, np.pi, 50), rng.uniform(-1.5, 1.5, 50)
    np.testing.assert_allclose(grid.paper_coefficient(phi, theta, inertia), printed(phi, theta),
                               rtol=EXACT_RTOL)
    check = v.check_assumption_2(HEAVY_PITCH_X, v.Envelope())
    points, _ = grid.grid_terms(inertia, v.Envelope())
    assert check.figures["paper_coefficient_min_pitch_range"] == pytest.approx(
        printed(points.phi, points.theta).min(), rel=EXACT_RTOL)


def test_control_coefficient_minimum_where_the_roll_term_matters():
    """A gimbal whose coefficient A_Ypsi - I_Rx sin^2(theta) is smallest at the wide end of
    the pitch range, where I_Rx sin^2(theta) is a tenth of it: the margin is reproduced by
    the NumPy model's [psi, psi] mass-matrix entry (A_Ypsi) on a grid of its own."""
    # Small I_Px: the coefficient I_Yz + I_Px s^2 + c^2 (I_Pz + ...) falls with s^2, so
    # its minimum is at theta = -40 deg, not at theta = 0 where the I_Rx term vanishes.
    # (I_Ry, I_Rz and I_Py raised so that both bodies stay rigid bodies)
    gimbal = PAPER.with_inertia(I_Rx=3.0e-3, I_Ry=1.515e-3, I_Rz=1.515e-3, I_Px=1.0e-3, I_Py=2.5e-3)
    envelope = v.Envelope(pitch_deg=(-40.0, 0.0))
    check = v.check_control_coefficient(gimbal, envelope)
    i_rx = gimbal.inertia[0]
    expected, at = np.inf, None
    for theta in np.deg2rad(np.linspace(-40.0, 0.0, 41)):
        for phi in np.deg2rad(np.arange(-180.0, 1.0, 15.0)):
            q = np.array([phi, theta, 0.0])
            value = ref.mass_matrix(q, gimbal.inertia)[2, 2] - i_rx * np.sin(theta) ** 2
            if value < expected:
                expected, at = value, np.rad2deg(theta)
    assert at == pytest.approx(-40.0)
    assert check.figures["min_at"]["pitch_deg"] == pytest.approx(-40.0)
    # The term the test is about moves the figure by far more than the tolerance.
    assert i_rx * np.sin(np.deg2rad(40.0)) ** 2 > 0.1 * expected
    assert check.margin == pytest.approx(expected, rel=EXACT_RTOL)
    assert check.status == v.HOLDS


# --- A check that cannot be computed -----------------------------------------------------

def test_a_check_whose_figure_is_not_finite_fails():
    check = v.Check(key="k", title="t", status=v.HOLDS, margin=float("nan"), margin_unit="-",
                    summary="s", value=float("nan"), limit="x > 0", notes=["its own note"])
    assert check.status == v.FAILS and check.failed
    assert check.notes[0].startswith("could not be computed: ")
    assert check.notes[1] == "its own note"
    for value, margin in ((None, 1.0), (1.0, float("inf")), ([0.0, float("nan")], 1.0)):
        check = v.Check(key="k", title="t", status=v.HOLDS, margin=margin, margin_unit="-",
                        summary="s", value=value)
        assert check.status == v.FAILS
    not_run = v.Check(key="k", title="t", status=v.NOT_CHECKED, margin=None, margin_unit="-",
                      summary="s")
    assert not_run.status == v.NOT_CHECKED and not not_run.notes


@pytest.fixture
def nan_at_one_grid_point(monkeypatch):
    """The generated A-terms and mass matrix come out NaN at one (roll, pitch) grid point,
    as a generated function evaluated where it breaks down would."""
    real = grid.grid_terms

    def broken(*args, **kwargs):
        points, terms = real(*args, **kwargs)  # copies: the cache stays clean
        for value in terms.values():
            value[points.n // 2] = np.nan
        return points, terms

    monkeypatch.setattr(grid, "grid_terms", broken)


def test_checks_that_cannot_be_computed_fail_the_report(nan_at_one_grid_point, paper_gimbal):
    report = v.verify(paper_gimbal, samples=200, seed=SEED)
    for key in ("assumption_1", "assumption_3", "control_coefficient"):
        check = report.check(key)
        assert check.status == v.FAILS, key
        assert check.notes[0].startswith("could not be computed: "), key
    # Assumption 2's figure is I_Yz - I_Px and det F's is the printed F: both still known.
    assert report.check("assumption_2").status == v.HOLDS
    assert report.check("det_f").status == v.HOLDS
    assert not report.all_hold and report.exit_status == 1
    data = json.loads(json.dumps(report.to_dict(), allow_nan=False))
    assert data["checks"]["assumption_1"]["value"] is None
    assert "could not be computed" in v.to_markdown(report)


def test_a_diverged_reference_fails_assumption_4():
    motion = pitch_only(5.0, 3.0)
    _, q_ref = reference_trajectory(motion, 10.0, q0=initial_reference(motion))
    q_ref[-1, 1] = np.nan
    check = v.check_assumption_4(q_ref, "test", envelope=v.Envelope())
    assert check.status == v.FAILS
    assert check.notes[0].startswith("could not be computed: ")


# --- Envelope sweep, reproduced independently --------------------------------------------

def eq22_by_hand(theta, inertia):
    """Eq. (22), typed again here so that the test does not reuse verify's transcription."""
    i_rx, i_ry, i_rz, _, i_py, i_pz, _, _, i_yz = inertia
    k = i_yz + i_pz + i_rz
    s = np.sin(theta)
    return np.array([[1 / i_rx, 0, s / k], [0, 1 / (i_py + i_ry), 0], [s / k, 0, 1 / k]])


def independent_errors(gimbal: Gimbal, states) -> dict[str, np.ndarray]:
    inertia_s = v.simplified_inertia(gimbal.inertia)
    out = {"ddq_simplified": [], "ddq_eq22": [], "inverse_mass_eq22": []}
    for q, dq, w, dw, tau in zip(*(states[k] for k in ("q", "dq", "w", "dw", "tau"))):
        rhs = ref.generalized_torques(q, dq, w, dw, tau, gimbal.inertia, gimbal.viscous,
                                      gimbal.coulomb)
        mass = ref.mass_matrix(q, gimbal.inertia)
        full = np.linalg.solve(mass, rhs)
        # Eq. (12) as the derivation defines it: M with I_Rz = I_Ry, MXR..MZY exact.
        simple = np.linalg.solve(ref.mass_matrix(q, inertia_s), rhs)
        f = eq22_by_hand(q[1], gimbal.inertia)
        inverse = np.linalg.inv(mass)
        out["ddq_simplified"].append(np.linalg.norm(simple - full) / np.linalg.norm(full))
        out["ddq_eq22"].append(np.linalg.norm(f @ rhs - full) / np.linalg.norm(full))
        out["inverse_mass_eq22"].append(np.linalg.norm(f - inverse) / np.linalg.norm(inverse))
    return {k: np.array(x) for k, x in out.items()}


@pytest.mark.parametrize("gimbal", [PAPER, UNEQUAL_ROLL], ids=["paper", "unequal_roll"])
def test_envelope_figures_reproduced_by_the_numpy_model(gimbal):
    envelope = v.Envelope()
    states = v.sample_envelope(envelope, N_SAMPLES, SEED)
    expected = independent_errors(gimbal, states)
    stats = v.envelope_errors(gimbal, envelope, N_SAMPLES, SEED)
    for key, values in expected.items():
        if key == "ddq_simplified" and gimbal is PAPER:
            # Both are rounding only: the same model written two ways.
            assert stats[key].max < ROUNDING and values.max() < ROUNDING
            continue
        p50, p95, p99 = np.percentile(values, v.PERCENTILES)
        got = stats[key]
        assert got.samples == N_SAMPLES
        # Relative errors of nearly equal accelerations lose digits to cancellation:
        # compare them to 1e-6 of their own size, still far below any figure reported.
        for a, b in ((got.max, values.max()), (got.p50, p50), (got.p95, p95), (got.p99, p99)):
            assert a == pytest.approx(b, rel=1e-6)


def test_sampling_is_seeded_and_in_the_envelope():
    envelope = v.Envelope(torque=0.2)
    a = v.sample_envelope(envelope, 100, 7)
    b = v.sample_envelope(envelope, 100, 7)
    for key in a:
        np.testing.assert_array_equal(a[key], b[key])
    pitch = np.rad2deg(a["q"][:, 1])
    assert pitch.min() >= -10 and pitch.max() <= 0
    assert np.abs(a["tau"]).max() <= 0.2


def test_generated_eq22_matches_the_test_transcription(paper_gimbal):
    theta = np.deg2rad([-10.0, -3.0, 0.0])
    f = v.eq22_f_matrix(theta, paper_gimbal.inertia)
    for k, th in enumerate(theta):
        np.testing.assert_allclose(f[k], eq22_by_hand(th, paper_gimbal.inertia),
                                   rtol=PRINTED_FORMULA_RTOL, atol=0)


# --- Closed loop -------------------------------------------------------------------------

@dataclass
class FakeRun:
    q: np.ndarray
    dq: np.ndarray
    w: np.ndarray
    dw: np.ndarray
    tau: np.ndarray
    e: np.ndarray


def test_closed_loop_comparison_on_given_runs(paper_gimbal):
    states = v.sample_envelope(v.Envelope(), 50, SEED)
    runs = {"full": FakeRun(e=np.full((50, 3), 1e-3), **states),
            "simplified": FakeRun(e=np.full((50, 3), 1.5e-3), **states)}
    out = v.closed_loop_comparison(lambda plant: runs[plant], paper_gimbal)
    assert out["mae"]["full"]["pitch"] == pytest.approx(1e-3)
    assert out["mae_difference"]["yaw"] == pytest.approx(5e-4)
    assert out["mae_difference_relative"]["roll"] == pytest.approx(0.5)
    assert out["errors_on_flown_states"]["ddq_simplified"]["max"] < ROUNDING


def test_closed_loop_with_the_simulator(paper_gimbal):
    """A short run of both plants: on the paper's gimbal they are the same model."""
    motion = pitch_only(5.0, 3.0)
    runner = v.simulation_runner("afsmc", motion, 0.5)
    report = v.verify(samples=200, seed=SEED, motion=motion, motion_name="test", duration=0.5,
                      closed_loop=runner, controller="afsmc")
    cl = report.closed_loop
    assert cl["controller"] == "afsmc"
    for axis in ("roll", "pitch", "yaw"):
        assert abs(cl["mae_difference"][axis]) <= ROUNDING + 1e-9 * cl["mae"]["full"][axis]
    assert cl["errors_on_flown_states"]["ddq_simplified"]["max"] < ROUNDING
    assert report.check("assumption_4").status == v.HOLDS


# --- The whole report and the command ----------------------------------------------------

def test_report_for_the_paper_holds_and_serializes(paper_gimbal):
    report = v.verify(paper_gimbal, samples=200, seed=SEED)
    assert report.all_hold and report.exit_status == 0
    data = json.loads(json.dumps(report.to_dict(), allow_nan=False))
    assert set(data["checks"]) == {"assumption_1", "assumption_2", "assumption_3",
                                   "assumption_4", "control_coefficient", "det_f"}
    assert data["checks"]["assumption_4"]["status"] == v.NOT_CHECKED
    assert set(data["envelope_errors"]) == {"ddq_simplified", "ddq_eq22", "inverse_mass_eq22"}
    assert set(data["envelope_errors"]["ddq_eq22"]) == {"samples", "max", "p50", "p95", "p99"}
    text = v.to_markdown(report)
    assert "Verdict: every check holds" in text and "| p50 | p95 | p99 | max |" in text


def test_cli_exit_0_for_the_paper(capsys):
    assert main(["verify", "--samples", "200"]) == 0
    assert "every check holds" in capsys.readouterr().out


def test_cli_exit_1_for_an_unequal_roll_gimbal(tmp_path, capsys):
    config = write_config(tmp_path, UNEQUAL_ROLL)
    assert main(["verify", "--config", config, "--samples", "200", "--json"]) == 1
    data = json.loads(capsys.readouterr().out)
    assert data["exit_status"] == 1
    assert data["checks"]["assumption_1"]["status"] == v.FAILS
    assert data["checks"]["assumption_2"]["status"] == v.HOLDS


def test_cli_exit_1_for_assumption_2_with_the_correct_model_statement(tmp_path, capsys):
    config = write_config(tmp_path, HEAVY_PITCH_X)
    assert main(["verify", "--config", config, "--samples", "200"]) == 1
    out = capsys.readouterr().out
    assert "Assumption 2: I_Yz > I_Px (Eq. 9): fails" in out
    assert "derived model stays positive-definite" in out


def test_cli_exit_1_when_the_motion_leaves_the_pitch_range(capsys):
    assert main(["verify", "--samples", "200", "--motion", "sine", "--duration", "5",
                 "--no-closed-loop", "--json"]) == 1
    data = json.loads(capsys.readouterr().out)
    assert data["checks"]["assumption_4"]["status"] == v.FAILS
    assert data["closed_loop"] is None


def test_cli_exit_1_on_a_wide_pitch_range(capsys):
    assert main(["verify", "--samples", "200", "--pitch-range", "-60", "0"]) == 1


@pytest.mark.parametrize("argv", [
    ["verify", "--samples", "0"],
    ["verify", "--pitch-range", "-95", "0"],
    ["verify", "--max-torque", "-1"],
    ["verify", "--max-torque", "nan"],
    ["verify", "--no-closed-loop"],
    ["verify", "--motion", "waves"],
    ["verify", "--config", "no/such/file.toml"],
    ["verify", "--pitch-range", "0", "-10"],
])
def test_cli_exit_2_on_bad_input(argv, capsys):
    try:
        status = main(argv)
    except SystemExit as exc:  # argparse's usage errors leave through SystemExit
        status = exc.code
    assert status == 2
    err = capsys.readouterr().err
    assert err.startswith("isp: error:") and len(err.strip().splitlines()) == 1


def test_cli_exit_2_on_a_nonphysical_config(tmp_path, capsys):
    path = tmp_path / "bad.toml"
    path.write_text("[gimbal]\ninertia = [-4e-4, 2.53e-4, 2.53e-4, 4.98e-3, 2.02e-3, 3.46e-3, "
                    "6.55e-3, 1.46e-3, 5.46e-3]\n")
    assert main(["verify", "--config", str(path)]) == 2
    assert capsys.readouterr().err.startswith("isp: error:")


#: The CLI's envelope figures and the NumPy model's on the same samples: cancellation in
#: nearly equal accelerations, as in test_envelope_figures_reproduced_by_the_numpy_model.
CLI_ENVELOPE_RTOL = 1e-6


def test_every_envelope_flag_and_the_seed_reach_the_sampled_figures(tmp_path, capsys):
    """`isp verify` with every envelope flag away from its default (asymmetric joint
    ranges, unequal limits) and --seed, --samples, on a gimbal where Eq. (12) differs from
    the full model: its envelope figures are those of the NumPy model on samples drawn
    here by hand, uniform in [low, high] for the angles and in [-limit, limit] for dq, w,
    dw and tau, in that order from the seed. Catches a flag parsed but not passed on
    (--roll-range, --yaw-range, --max-joint-rate, --max-base-rate, --max-base-accel and
    --seed had no test), two ranges exchanged, and a limit applied to another input."""
    config = tmp_path / "gimbal.toml"
    config.write_text("[gimbal]\ninertia = [" + ", ".join(repr(float(x))
                                                      for x in UNEQUAL_ROLL.inertia) + "]\n")
    samples, seed = 200, 11
    flags = {"--roll-range": (-30.0, 20.0), "--pitch-range": (-8.0, -2.0),
             "--yaw-range": (10.0, 60.0), "--max-joint-rate": (1.5,), "--max-base-rate": (0.7,),
             "--max-base-accel": (3.0,), "--max-torque": (0.3,)}
    argv = ["verify", "--json", "--config", str(config), "--samples", str(samples),
            "--seed", str(seed)]
    for flag, values in flags.items():
        argv += [flag, *map(str, values)]
    main(argv)
    figures = json.loads(capsys.readouterr().out)["envelope_errors"]
    rng = np.random.default_rng(seed)
    low = np.radians([flags["--roll-range"][0], flags["--pitch-range"][0], flags["--yaw-range"][0]])
    high = np.radians([flags["--roll-range"][1], flags["--pitch-range"][1],
                       flags["--yaw-range"][1]])
    states = {"q": rng.uniform(low, high, (samples, 3))}
    for name, flag in (("dq", "--max-joint-rate"), ("w", "--max-base-rate"),
                       ("dw", "--max-base-accel"), ("tau", "--max-torque")):
        limit = flags[flag][0]
        states[name] = rng.uniform(-limit, limit, (samples, 3))
    expected = independent_errors(UNEQUAL_ROLL, states)
    for key, values in expected.items():
        p50, p95, p99 = np.percentile(values, v.PERCENTILES)
        got = figures[key]
        assert got["samples"] == samples
        for a, b in ((got["max"], values.max()), (got["p50"], p50), (got["p95"], p95),
                     (got["p99"], p99)):
            assert a == pytest.approx(b, rel=CLI_ENVELOPE_RTOL), key


#: Figures of two verify runs on the same seeded angles: the torques are one product of
#: the same gains with a scalar, rounding only.
SAME_SAMPLES_RTOL = 1e-12


def test_max_tilt_and_max_linear_accel_set_the_imbalance_torques(tmp_path, capsys):
    """On the same seeded joint angles of an imbalanced gimbal, the largest torque of a
    linear acceleration up to A is A |G_k| (so 5 m/s^2 is 2.5 times 2 m/s^2), and gravity
    with the base tilted up to 90 deg reaches every direction, g |G_k| (g / A times the
    acceleration's); level (0 deg) it is at most that. The headroom is their sum over
    each joint's limit: the config's finite torque_limit, else --max-torque. Catches
    --max-tilt and --max-linear-accel ignored (no test changed them) and the limits
    taken in another joint order."""
    from isp_codegen.gimbal.gimbal_model import gimbal_model

    config = tmp_path / "limits.toml"
    config.write_text("[simulation]\ntorque_limit = [0.2, inf, 0.1]\n")
    common = ["verify", "--json", "--gimbal", "yaw-roll-pitch", "--samples", "300",
              "--seed", "4", "--config", str(config), "--max-torque", "0.4"]

    def torques(tilt, accel):
        main([*common, "--max-tilt", str(tilt), "--max-linear-accel", str(accel)])
        checks = json.loads(capsys.readouterr().out)["gimbal"]["checks"]
        return ({key: np.array(list(checks[key]["figures"]["torque"].values()))
                 for key in ("gravity_torque", "acceleration_torque")},
                np.array(list(checks["torque_headroom"]["figures"]["share"].values())))

    g = gimbal_model("yaw-roll-pitch").gravity
    tilted, tilted_share = torques(90.0, 2.0)
    level, level_share = torques(0.0, 5.0)
    np.testing.assert_allclose(level["acceleration_torque"], 2.5 * tilted["acceleration_torque"],
                               rtol=SAME_SAMPLES_RTOL)
    np.testing.assert_allclose(tilted["gravity_torque"], g / 2.0 * tilted["acceleration_torque"],
                               rtol=SAME_SAMPLES_RTOL)
    assert np.all(level["gravity_torque"] <= tilted["gravity_torque"] * (1 + SAME_SAMPLES_RTOL))
    assert np.any(level["gravity_torque"] < 0.99 * tilted["gravity_torque"])
    limit = np.array([0.2, 0.4, 0.1])   # joints in state order: pitch, roll, yaw
    for run, share in ((tilted, tilted_share), (level, level_share)):
        np.testing.assert_allclose(share, (run["gravity_torque"] + run["acceleration_torque"])
                                   / limit, rtol=SAME_SAMPLES_RTOL)


def test_closed_loop_flies_the_given_controller_and_duration_on_both_plants(tmp_path, capsys):
    """`isp verify --motion sine --duration 0.4 --controller pid`, on a config where Eq. (12)
    differs from the full plant: its closed-loop figures are the MAEs of PID flown 0.4 s on
    each plant by simulate() (from the motion's initial reference, the same q0), and their
    difference. Catches --controller or --duration ignored by the closed loop (no test
    gave either) and the two plants' runs exchanged."""
    from isp_codegen.config import load_config
    from isp_codegen.loop.simulate import simulate
    from isp_codegen.motion import motion_from_spec
    from isp_codegen.results.metrics import compute_metrics

    config = tmp_path / "gimbal.toml"
    config.write_text("[gimbal]\ninertia = [" + ", ".join(repr(float(x))
                                                      for x in UNEQUAL_ROLL.inertia) + "]\n")
    main(["verify", "--json", "--samples", "50", "--config", str(config), "--motion", "sine",
          "--duration", "0.4", "--controller", "pid"])
    closed = json.loads(capsys.readouterr().out)["closed_loop"]
    assert closed["controller"] == "pid" and closed["states"] == 401   # 1 kHz over 0.4 s
    cfg = load_config(config)
    motion = motion_from_spec("sine", cfg)
    q0 = initial_reference(motion)
    mae = {plant: compute_metrics(simulate("pid", motion, 0.4, cfg, plant=plant, q0=q0))["mae"]
           for plant in ("full", "simplified")}
    for plant in ("full", "simplified"):
        assert closed["mae"][plant] == pytest.approx(mae[plant], rel=1e-12)
    for axis in ("roll", "pitch", "yaw"):
        difference = mae["simplified"][axis] - mae["full"][axis]
        assert closed["mae_difference"][axis] == pytest.approx(difference, rel=1e-9, abs=1e-18)
    assert max(abs(d) for d in closed["mae_difference"].values()) > 0


# --- the gimbal checks' figures ----------------------------------------------------------

def _gimbal_figures(bodies_change: dict) -> dict:
    """check_gimbal's figures for the paper preset with some body parameters replaced."""
    from isp_codegen.gimbal.gimbal_model import gimbal_model
    from isp_codegen.verify.gimbal_checks import GimbalEnvelope, check_gimbal

    paper = gimbal_model("paper")
    bodies = {**paper.body_parameters(), **bodies_change}
    _, figures = check_gimbal(paper, bodies, v.Envelope(), GimbalEnvelope(),
                              np.full(paper.n, np.inf), samples=20, seed=SEED)
    return figures


def test_imbalanced_counts_a_centre_of_mass_off_o_only_on_a_body_with_mass():
    """The preset paper gimbal has massless bodies with their centres on O: the drawn
    bodies are imbalanced exactly when some body's mass times a component of its centre
    of mass, m_b c_b,i, is nonzero. Worked by hand: a 1 kg roll body centred on O is
    balanced, a massless body 1 cm off O is too, a 1 kg body 1 cm off O is not. Catches
    the product m c taken as another operation (m ** c is 1 for c = 0)."""
    zero_com = np.zeros(9)
    off_o = np.array([0.0, 0.0, 0.01, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0])   # roll body, z
    heavy_roll = np.array([1.0, 0.0, 0.0])
    assert _gimbal_figures({})["imbalanced"] is False
    assert _gimbal_figures({"mass": heavy_roll, "com": zero_com})["imbalanced"] is False
    assert _gimbal_figures({"mass": np.zeros(3), "com": off_o})["imbalanced"] is False
    assert _gimbal_figures({"mass": heavy_roll, "com": off_o})["imbalanced"] is True


#: The coupling by hand and the generated mass matrix on the same angle: rounding only.
COUPLING_RTOL = 1e-12


def test_coupling_margin_is_the_limit_minus_the_coupling_worked_by_hand(capsys):
    """With the pitch joint held at -10 deg, every sample of the paper's gimbal has the
    roll-yaw coupling I_Rx |sin(theta)| / sqrt(I_Rx M_33), M_33 = I_Yz + (I_Px + I_Rx)
    sin^2 + cos^2 (I_Pz + I_Rz) (it depends on theta only), and the reported margin is
    COUPLING_LIMIT minus it, about 0.064. Catches the margin computed as another
    combination of the two (their product is 0.0036)."""
    from isp_codegen.verify.gimbal_checks import COUPLING_LIMIT

    main(["verify", "--json", "--samples", "10", "--joint-range", "pitch", "-10", "-10"])
    coupling = json.loads(capsys.readouterr().out)["gimbal"]["checks"]["coupling"]
    i_rx, i_rz, i_px, i_pz, i_yz = 4e-4, 2.53e-4, 4.98e-3, 3.46e-3, 5.46e-3
    s, c = np.sin(np.radians(-10)), np.cos(np.radians(-10))
    m33 = i_yz + (i_px + i_rx) * s ** 2 + c ** 2 * (i_pz + i_rz)
    by_hand = i_rx * abs(s) / np.sqrt(i_rx * m33)
    assert coupling["value"] == pytest.approx(by_hand, rel=COUPLING_RTOL)
    assert coupling["margin"] == pytest.approx(COUPLING_LIMIT - by_hand, rel=COUPLING_RTOL)


def test_seed_0_is_a_seed(capsys):
    """--seed 0, the lowest seed NumPy takes, is accepted and draws the same samples as
    the default (seed 0): the same report, which another seed changes. Catches the
    lower bound of [0, 2^63) made exclusive."""
    from isp_codegen.commands.verify import DEFAULT_SEED

    assert DEFAULT_SEED == 0
    common = ["verify", "--json", "--samples", "50"]
    assert main([*common, "--seed", "0"]) == 0
    given = json.loads(capsys.readouterr().out)
    main(common)
    default = json.loads(capsys.readouterr().out)
    main([*common, "--seed", "1"])
    other = json.loads(capsys.readouterr().out)
    assert given["seed"] == 0 and given["gimbal"]["seed"] == 0
    assert given == default
    assert given["envelope_errors"] != other["envelope_errors"]
