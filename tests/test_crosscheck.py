"""The paper cross-check: transcriptions against hand values, pinned verdicts, the report.

Hand values use the gimbal I = [I_Rx .. I_Yz] = [1, 2, ..., 9] kg m^2 (``HAND_INERTIA``)
and angles where the formulas collapse (0 or 90 degrees), so that every expected
number below can be checked on paper.
"""
from __future__ import annotations

import json
import subprocess
import sys
from types import SimpleNamespace

import numpy as np
import pytest

sp = pytest.importorskip("sympy")
import reference_gimbal as ref  # noqa: E402
from conftest import random_inputs  # noqa: E402

from isp_codegen import crosscheck_report, model  # noqa: E402
from isp_codegen.crosscheck_contract import CROSSCHECK_IDS, RECORD_KEYS  # noqa: E402
from isp_codegen.derive import crosscheck, paper  # noqa: E402
from isp_codegen.derive.crosscheck import a_terms, eq23, torques  # noqa: E402
from isp_codegen.derive.crosscheck.findings import MATCH_RTOL, ROUNDOFF_RTOL, Finding, entry  # noqa: E402
from isp_codegen.derive.crosscheck.sampling import PAPER_INERTIA as CROSSCHECK_INERTIA  # noqa: E402
from isp_codegen.derive.crosscheck.symbolic import SymbolicResult, trig_normal_form  # noqa: E402
from isp_codegen.derive.functions import derive_all  # noqa: E402

#: Hand values are small rationals evaluated in double precision: only rounding.
HAND_TOL = 1e-12
#: The printed formulas against the NumPy reference model: both in double
#: precision, in different orders, on values of order 1e-2 N m.
REFERENCE_RTOL = 1e-9
#: A difference is a finding when it is this many times above REFERENCE_RTOL.
FINDING_RTOL = 1e-3
#: Eq. (22)'s F is an approximation; over the operating range the paper needs it
#: to be a close one. The measured worst cases are 1.3e-3 in the spectral norm and
#: 4.2e-3 entry by entry (crosscheck.md); 1 % leaves room for another seed.
F_APPROXIMATION_BOUND = 0.01

HAND_INERTIA = np.arange(1.0, 10.0)

#: What the cross-check finds. Recomputed from the derivation in the tests below: a
#: change in derive/ that flips any of them fails.
EXPECTED_VERDICTS = {
    "A_Rphi": "match", "A_Rpsi": "match", "A_Ptheta": "match", "A_Ppsi": "match",
    "A_Yphi": "match", "A_Ypsi": "mismatch", "A_Ytheta": "match",
    "MXR": "match", "MYP": "garbled", "MZY": "mismatch",
    "eq3_yaw_accel": "match", "eq7_phi": "match", "eq7_theta": "match", "eq7_psi": "match",
    "eq12a": "match", "eq12b": "match", "eq12c": "match",
    "eq22_F": "match", "eq23_detF": "garbled",
}


@pytest.fixture(scope="module")
def derivation():
    return derive_all()


@pytest.fixture(scope="module")
def syms(derivation):
    return derivation.chain.syms


@pytest.fixture(scope="module")
def check():
    return crosscheck.run_crosscheck()


def at(expr, syms, q=(0, 0, 0), dq=(0, 0, 0), ddq=(0, 0, 0), w=(0, 0, 0), dw=(0, 0, 0),
       tau=(0, 0, 0), inertia=HAND_INERTIA, viscous=(0, 0, 0), coulomb=(0, 0, 0)):
    """Evaluate an expression at one state, inputs named as in the contract."""
    subs = {}
    for symbols, values in ((syms.q, q), (syms.dq, dq), (syms.ddq, ddq), (syms.w, w),
                            (syms.dw, dw), (syms.tau, tau), (syms.inertia, inertia),
                            (syms.viscous, viscous), (syms.coulomb, coulomb)):
        subs.update({sym: sp.nsimplify(v) for sym, v in zip(symbols, values)})
    value = sp.sympify(expr).xreplace(subs)
    return np.array(value, dtype=float) if isinstance(value, sp.MatrixBase) else float(value)


def printed_torques(derivation, syms):
    k = derivation.kinematics
    return (paper.mxr(syms, k.w_roll), paper.myp(syms, k.w_pitch, k.w_roll),
            paper.mzy(syms, k.w_yaw, k.w_pitch, k.w_roll))


# --- Transcriptions against hand values ------------------------------------------------

def test_a_terms_level_gimbal_eq_a4_to_a10(syms):
    """App. A1 Eq. (4)-(10) at phi = theta = 0: M is diagonal, diag(I_Rx, I_Py + I_Ry, I_Yz + I_Pz + I_Rz)."""
    a = {name: at(expr, syms) for name, expr in paper.a_terms(syms).items()}
    assert a == pytest.approx({"A_Rphi": 1, "A_Rpsi": 0, "A_Ptheta": 5 + 2, "A_Ppsi": 0,
                               "A_Yphi": 0, "A_Ypsi": 9 + 6 + 3, "A_Ytheta": 0}, abs=HAND_TOL)


def test_a_terms_pitched_and_rolled_eq_a5_a7_a9(syms):
    """Eq. (A5), (A7), (A9), (A10) where sin and cos are simple."""
    a = paper.a_terms(syms)
    half_pi, quarter_pi = np.pi / 2, np.pi / 4
    assert at(a["A_Rpsi"], syms, q=(0, half_pi, 0)) == pytest.approx(-1, abs=HAND_TOL)
    # phi = 45 deg: s_phi c_phi = 1/2, so (I_Ry - I_Rz)/2 = -1/2.
    assert at(a["A_Ppsi"], syms, q=(quarter_pi, 0, 0)) == pytest.approx(-0.5, abs=HAND_TOL)
    assert at(a["A_Ytheta"], syms, q=(quarter_pi, 0, 0)) == pytest.approx(-0.5, abs=HAND_TOL)
    # theta = 90 deg, as printed: I_Yz - (I_Px - I_Rx) = 9 - 3 = 6 (the derivation has 9 + 4 + 1).
    assert at(a["A_Ypsi"], syms, q=(0, half_pi, 0)) == pytest.approx(6, abs=HAND_TOL)


def test_a_ypsi_printed_and_derived_at_theta_90(derivation, syms):
    """The derived A_Ypsi at theta = 90 deg: I_Yz + I_Px + I_Rx = 14, the paper's 6."""
    derived = at(derivation.dynamics.a_terms["A_Ypsi"], syms, q=(0, np.pi / 2, 0))
    assert derived == pytest.approx(14, abs=HAND_TOL)


def test_joint_torques_eq_a14_to_a16(syms):
    """M_i = -D_i dq_i - F_i sign(dq_i) + tau_i."""
    torques = at(paper.joint_torques(syms), syms, dq=(1, -2, 0), tau=(0.1, 0.2, 0.3),
                 viscous=(0.5, 0.5, 0.5), coulomb=(0.1, 0.1, 0.1)).ravel()
    np.testing.assert_allclose(torques, [-0.5, 1.3, 0.3], atol=HAND_TOL)


def test_eq3_yaw_acceleration_at_psi_0(syms):
    """Eq. (3) at psi = 0: [dp + q dpsi, dq - p dpsi, dr + ddpsi]."""
    value = at(paper.eq3_yaw_angular_acceleration(syms), syms, dq=(0, 0, 0.5), ddq=(0, 0, 7),
               w=(1, 2, 0), dw=(3, 4, 5)).ravel()
    np.testing.assert_allclose(value, [3 + 2 * 0.5, 4 - 0.5, 12], atol=HAND_TOL)


def test_mxr_base_acceleration_only_eq_a11(derivation, syms):
    """Eq. (A11), joints at rest, base angular acceleration only, theta = 30 deg:
    MXR = tau_R - I_Rx (dp cos(theta) - dr sin(theta))."""
    mxr = printed_torques(derivation, syms)[0]
    theta = np.pi / 6
    value = at(mxr, syms, q=(0, theta, 0), dw=(3, 0, 5), tau=(0.25, 0, 0))
    assert value == pytest.approx(0.25 - (3 * np.cos(theta) - 5 * np.sin(theta)), abs=HAND_TOL)


def test_myp_base_pitch_acceleration_eq_a12(derivation, syms):
    """Eq. (A12), level gimbal at rest, base dq only: MYP = tau_P - (I_Py + I_Ry) dq."""
    myp = printed_torques(derivation, syms)[1]
    assert at(myp, syms, dw=(0, 4, 0), tau=(0, 0.5, 0)) == pytest.approx(0.5 - 7 * 4, abs=HAND_TOL)


def test_mzy_base_yaw_acceleration_eq_a13(derivation, syms):
    """Eq. (A13), level gimbal at rest, base dr only: MZY = tau_Y - (I_Yz + I_Pz + I_Rz) dr."""
    mzy = printed_torques(derivation, syms)[2]
    assert at(mzy, syms, dw=(0, 0, 2), tau=(0, 0, 1)) == pytest.approx(1 - 18 * 2, abs=HAND_TOL)


def test_mzy_locked_joints_base_rates_eq_a13(derivation, syms):
    """Joints locked, level, base turning at w = (1, 1, 0): the assembly is one rigid body
    with inertia diag(1+4+7, 2+5+8, 3+6+9), and Euler's equation asks the yaw motor for
    (15 - 12) w_x w_y = 3 N m to keep it so. The derived MZY is tau_Y - 3; the printed one
    (wrong sign on the yaw gimbal's term, Eq. A13) gives tau_Y - 1."""
    printed = at(printed_torques(derivation, syms)[2], syms, w=(1, 1, 0))
    derived = at(derivation.dynamics.generalized_torques[2], syms, w=(1, 1, 0))
    assert derived == pytest.approx(-3, abs=HAND_TOL)
    assert printed == pytest.approx(-1, abs=HAND_TOL)


def test_eq7_diagonal_and_coupled():
    """Eq. (7) with hand A-terms: a diagonal M, then roll-yaw coupling [[1, -1/2], [-1/2, 1]]."""
    diag = {"A_Rphi": 2, "A_Rpsi": 0, "A_Ptheta": 3, "A_Ppsi": 0, "A_Yphi": 0,
            "A_Ytheta": 0, "A_Ypsi": 4}
    value = np.array(paper.eq7_accelerations(diag, 1, 1, 1), dtype=float).ravel()
    np.testing.assert_allclose(value, [1 / 2, 1 / 3, 1 / 4], atol=HAND_TOL)
    half = sp.Rational(1, 2)
    coupled = {"A_Rphi": 1, "A_Rpsi": -half, "A_Ptheta": 1, "A_Ppsi": 0, "A_Yphi": -half,
               "A_Ytheta": 0, "A_Ypsi": 1}
    value = np.array(paper.eq7_accelerations(coupled, 1, 0, 0), dtype=float).ravel()
    np.testing.assert_allclose(value, [4 / 3, 0, 2 / 3], atol=HAND_TOL)


def test_eq12_at_theta_0_and_minus_90(syms):
    """Eq. (12a-c): diagonal at theta = 0; at theta = -90 deg, I_Rx = 1, A_Ypsi = 3 it is
    the inverse of [[1, 1], [1, 3]] (A_Rpsi = -I_Rx sin(theta) = 1): [3/2, -1/2] for MXR = 1."""
    a_ypsi = sp.Symbol("A")
    ddq = paper.eq12_simplified_accelerations(syms, a_ypsi, 1, 1, 1)
    level = at(ddq.xreplace({a_ypsi: 4}), syms).ravel()
    np.testing.assert_allclose(level, [1 / 1, 1 / (5 + 2), 1 / 4], atol=HAND_TOL)
    ddq = paper.eq12_simplified_accelerations(syms, a_ypsi, 1, 0, 0)
    down = at(ddq.xreplace({a_ypsi: 3}), syms, q=(0, -np.pi / 2, 0)).ravel()
    np.testing.assert_allclose(down, [3 / 2, 0, -1 / 2], atol=HAND_TOL)


def test_eq22_and_eq23_hand_values(syms):
    """Eq. (22) at theta = 0: diag(1/I_Rx, 1/(I_Py + I_Ry), 1/K), K = 9 + 6 + 3 = 18;
    Eq. (23) at theta = 0: 1/(1 * 7 * 18); at theta = 90 deg: 1/126 - 1/(7 * 18^2);
    its second line as printed there: 1/126 * 1/(1 - 1/18)."""
    f = at(paper.eq22_matrix_f(syms), syms)
    np.testing.assert_allclose(f, np.diag([1, 1 / 7, 1 / 18]), atol=HAND_TOL)
    f_up = at(paper.eq22_matrix_f(syms), syms, q=(0, np.pi / 2, 0))
    assert f_up[0, 2] == pytest.approx(1 / 18, abs=HAND_TOL)
    assert at(paper.eq23_det_f(syms), syms) == pytest.approx(1 / 126, abs=HAND_TOL)
    up = {"q": (0, np.pi / 2, 0)}
    assert at(paper.eq23_det_f(syms), syms, **up) == pytest.approx(1 / 126 - 1 / (7 * 324), abs=HAND_TOL)
    assert at(paper.eq23_det_f_factored_plausible(syms), syms, **up) == pytest.approx(
        1 / 126 - 1 / (7 * 324), abs=HAND_TOL)
    assert at(paper.eq23_det_f_factored_as_printed(syms), syms, **up) == pytest.approx(
        1 / 126 * 18 / 17, abs=HAND_TOL)


# --- The printed formulas against the independent NumPy model ----------------------------

def _lambdified(syms, expr):
    args = [*syms.q, *syms.dq, *syms.w, *syms.dw, *syms.tau, *syms.inertia, *syms.viscous,
            *syms.coulomb]
    return sp.lambdify(args, expr, "numpy")


def _flat(x):
    return np.concatenate([x[k] for k in ("q", "dq", "w", "dw", "tau", "inertia", "viscous",
                                          "coulomb")])


def test_printed_mxr_myp_agree_and_mzy_disagrees_with_reference(derivation, syms, rng):
    """Eq. (A11), (A12) equal tests/reference_gimbal.py; Eq. (A13) does not."""
    functions = [_lambdified(syms, e) for e in printed_torques(derivation, syms)]
    worst = np.zeros(3)
    for _ in range(50):
        x = random_inputs(rng)
        expected = ref.generalized_torques(**x)
        got = np.array([f(*_flat(x)) for f in functions], dtype=float)
        worst = np.maximum(worst, np.abs(got - expected) / np.max(np.abs(expected)))
    assert worst[0] < REFERENCE_RTOL and worst[1] < REFERENCE_RTOL
    assert worst[2] > FINDING_RTOL


def test_printed_a_ypsi_disagrees_with_reference_mass_matrix(syms, rng):
    """Eq. (A9) against the reference model's M[2, 2]; the other A-terms agree."""
    a = paper.a_terms(syms)
    index = {"A_Rphi": (0, 0), "A_Rpsi": (0, 2), "A_Ptheta": (1, 1), "A_Ppsi": (1, 2),
             "A_Yphi": (2, 0), "A_Ypsi": (2, 2), "A_Ytheta": (2, 1)}
    worst = dict.fromkeys(index, 0.0)
    for _ in range(50):
        x = random_inputs(rng)
        m = ref.mass_matrix(x["q"], x["inertia"])
        for name, (i, j) in index.items():
            value = float(_lambdified(syms, a[name])(*_flat(x)))
            worst[name] = max(worst[name], abs(value - m[i, j]) / np.max(np.abs(m)))
    assert worst.pop("A_Ypsi") > FINDING_RTOL
    assert max(worst.values()) < REFERENCE_RTOL


# --- Verdicts, recomputed from the derivation -------------------------------------------

def test_verdicts_are_pinned(check):
    assert {r["id"]: r["verdict"] for r in check.records} == EXPECTED_VERDICTS


def test_a_ypsi_differs_by_twice_the_pitch_x_term(check, syms):
    """App. A1 Eq. (9): derived - printed is exactly 2 I_Px sin^2(theta)."""
    remainder = check.findings["A_Ypsi"].symbolic.remainder
    assert sp.expand(remainder - 2 * syms.inertia[3] * sp.sin(syms.q[1]) ** 2) == 0


def test_mzy_differs_in_exactly_three_signs(check):
    """App. A1 Eq. (13): the yaw gyroscopic sign, dr in the I_Px bracket, the roll x group."""
    facts = check.findings["MZY"].facts
    assert sorted(facts["differing_inertias"]) == sorted(
        ["I_Yx", "I_Yy", "I_Px", "I_Rx", "I_Ry", "I_Rz"])
    assert facts["remaining_after_each_correction"]["yaw_gyro"] == ["I_Rx", "I_Ry", "I_Rz", "I_Px"]
    assert facts["all_corrections_match"]


def test_energy_evidence(check):
    """Still base, no torque: the derived model conserves kinetic energy, the printed
    A_Ypsi and the printed MZY do not; the printed A_Ypsi makes M indefinite for a gimbal
    with I_Px > I_Yz."""
    ev = check.evidence
    assert ev["power_derived"] < ROUNDOFF_RTOL
    assert ev["power_mzy_roll_sign_fixed"] < ROUNDOFF_RTOL
    assert ev["power_printed_a_ypsi"] > FINDING_RTOL
    assert ev["power_printed_mzy"] > FINDING_RTOL
    assert ev["large_pitch_min_eig_printed"] < 0 < ev["large_pitch_min_eig_derived"]
    assert ev["reduced_is_sum_of_positives"]


def test_eq22_approximation_over_operating_range(check):
    """Eq. (22) over pitch -10..0 deg for Table 2: within 1 % of the exact inverse."""
    a = check.approximation
    assert a["F_vs_exact_inverse"]["max"] < F_APPROXIMATION_BOUND
    assert a["F_vs_simplified_inverse"]["max"] < F_APPROXIMATION_BOUND
    assert a["F_worst_entry"]["max"] < F_APPROXIMATION_BOUND
    assert check.findings["eq23_detF"].facts["det_f_min"] > 0


def test_verdicts_agree_with_their_numbers(check):
    for r in check.records:
        if r["verdict"] == "mismatch":
            assert r["max_rel_diff"] > MATCH_RTOL, r["id"]
            assert r["note"].startswith("Differs from the derivation"), r["id"]
        else:
            assert r["max_rel_diff"] <= MATCH_RTOL, r["id"]


def test_crosscheck_uses_the_papers_gimbal():
    from isp_codegen.params import PAPER_INERTIA
    assert CROSSCHECK_INERTIA == PAPER_INERTIA


def test_normal_form_decides_trig_identities():
    x, y = sp.symbols("x y", real=True)
    assert trig_normal_form(sp.sin(x) ** 2 + sp.cos(x) ** 2 - 1, (x, y)) == 0
    assert trig_normal_form(sp.cos(x) ** 4 - (1 - sp.sin(x) ** 2) ** 2, (x, y)) == 0
    assert trig_normal_form(sp.sin(2 * x) - 2 * sp.sin(x) * sp.cos(x), (x, y)) == 0
    assert trig_normal_form(sp.sin(x) * sp.cos(y) - sp.cos(x) * sp.sin(y), (x, y)) != 0


# --- The generated report --------------------------------------------------------------

def test_generated_crosscheck_json_has_every_contract_id():
    records = json.loads((model.generated_dir() / "crosscheck.json").read_text())
    assert [r["id"] for r in records] == list(CROSSCHECK_IDS)
    for r in records:
        assert tuple(r) == RECORD_KEYS
        assert r["verdict"] in ("match", "mismatch", "garbled")
        assert r["note"]


def test_generated_verdicts_are_the_recomputed_ones(check):
    records = crosscheck_report.load_crosscheck()
    assert records == check.records


def test_summary_reads_without_sympy():
    code = ("import sys; from isp_codegen.crosscheck_report import summary_lines; "
            "lines = summary_lines(); assert 'sympy' not in sys.modules, 'sympy imported'; "
            "print(lines[0])")
    out = subprocess.run([sys.executable, "-c", code], check=True, capture_output=True, text=True)
    assert "15 match, 2 mismatch, 2 garbled" in out.stdout


def test_summary_lines_quote_the_summary_field(tmp_path, monkeypatch):
    """isp verify's mismatch line is the record's summary, not a slice of its note."""
    records = crosscheck_report.load_crosscheck()
    for r in records:
        if r["id"] == "A_Ypsi":
            r["summary"] = "a summary that the note does not contain"
    (tmp_path / "crosscheck.json").write_text(json.dumps(records))
    monkeypatch.setenv("ISP_CODEGEN_GENERATED", str(tmp_path))
    line = next(x for x in crosscheck_report.summary_lines() if "mismatch A_Ypsi" in x)
    assert line.endswith(": a summary that the note does not contain.")


def test_a_record_without_its_summary_is_refused(tmp_path, monkeypatch):
    records = crosscheck_report.load_crosscheck()
    del records[3]["summary"]
    (tmp_path / "crosscheck.json").write_text(json.dumps(records))
    monkeypatch.setenv("ISP_CODEGEN_GENERATED", str(tmp_path))
    with pytest.raises(ValueError, match="lacks summary"):
        crosscheck_report.load_crosscheck()


# --- The seams of the cross-check package ------------------------------------------------

def test_every_contract_id_has_exactly_one_check():
    declared = [i for group in crosscheck.CHECKS for i in group.IDS]
    assert sorted(declared) == sorted(CROSSCHECK_IDS)
    assert len(declared) == len(set(declared))


def test_every_id_has_one_entry_whose_note_opens_with_its_summary(check):
    assert list(check.entries) == [i for group in crosscheck.CHECKS for i in group.IDS]
    for id_, e in check.entries.items():
        assert e.finding.id == id_
        assert e.summary and "\n" not in e.summary and ". " not in e.summary, id_
        if e.finding.verdict == "mismatch":
            opening = "Differs from the derivation: " + e.summary
        else:
            opening = e.summary[0].upper() + e.summary[1:]
        assert e.note.startswith(opening + "."), id_
    summaries = [check.entries[i].summary for i in CROSSCHECK_IDS]
    assert [r["summary"] for r in check.records] == summaries


def _fake_group(declared, decided):
    """A check module's stand-in: declares some ids, decides others."""
    return SimpleNamespace(__name__=f"fake_{'_'.join(declared)}", IDS=tuple(declared),
                           check=lambda ctx: [entry(Finding(i, True, None, 0.0, 0.0))
                                              for i in decided])


def test_run_checks_refuses_an_id_decided_twice(monkeypatch):
    one = ["A_Rphi"]
    monkeypatch.setattr(crosscheck, "CHECKS", (_fake_group(one, one), _fake_group(one, one)))
    with pytest.raises(AssertionError, match="again"):
        crosscheck.run_checks(None)


def test_run_checks_refuses_undeclared_and_missing_ids(monkeypatch):
    monkeypatch.setattr(crosscheck, "CHECKS", (_fake_group(["A_Rphi"], ["A_Rpsi"]),))
    with pytest.raises(AssertionError, match="declares"):
        crosscheck.run_checks(None)
    monkeypatch.setattr(crosscheck, "CHECKS", (_fake_group(["A_Rphi"], ["A_Rphi"]),))
    with pytest.raises(AssertionError, match="without a check"):
        crosscheck.run_checks(None)


def test_a_ypsi_explanation_needs_the_difference_it_explains(syms):
    """App. A1 Eq. (9): the why is written for derived - printed = 2 I_Px sin^2(theta) only;
    the evidence is not even read otherwise (an empty dict would raise)."""
    i_rx, i_px, theta = syms.inertia[0], syms.inertia[3], syms.q[1]
    ctx = SimpleNamespace(s=syms, evidence={})
    other = SymbolicResult(True, False, 2 * i_px * sp.sin(theta) ** 2 + i_rx)
    assert a_terms._a_ypsi_explanation(Finding("A_Ypsi", False, other, 1.0, 1.0), ctx) == ""


def test_mzy_why_only_when_the_three_signs_are_the_whole_difference():
    """App. A1 Eq. (13): with a difference the corrections leave, no 'derived signs right'."""
    facts = {"differing_inertias": ["I_Yx", "I_Yy"],
             "remaining_after_each_correction": {"yaw_gyro": ["I_Yy"]},
             "all_corrections_match": False, "corrections": {"yaw_gyro": "the sign of a term"},
             "friction_equal": True}
    f = Finding("MZY", False, SymbolicResult(True, False, sp.Symbol("x")), 1.0, 1.0, facts,
                reading="a reading")
    text = torques._mzy_explanation(f, {})
    assert "do not account for the whole difference" in text
    assert "derived signs are right" not in text
    assert "removes the difference in I_Yx." in text
    assert not torques._mzy_summary(f).startswith("exactly three printed signs")


def test_eq23_does_not_claim_a_positive_det_f_it_did_not_find():
    facts = {"det_f_min": -1.0, "literal_equal": False, "plausible_equal": False,
             "literal_rel": 2.0}
    text = eq23._explanation(Finding("eq23_detF", False, None, 1.0, 1.0, facts))
    assert "is not positive" in text and "as the paper says" not in text
    assert "it is not either." in text


def test_eq14_residual_is_the_one_a_grid_of_the_generated_mass_matrix_gives(check):
    """Eq. (14): (I_Yz + I_Pz + I_Rz) / (A_Ypsi - I_Rx sin^2 theta) - 1 over the operating
    range, A_Ypsi the yaw entry of the generated mass matrix on a grid of pitch and roll:
    the reported figures lie within the grid's range (0 at a level gimbal, where
    I_Ry = I_Rz makes A_Ypsi - I_Rx sin^2 theta the constant sum exactly)."""
    from isp_codegen.derive.crosscheck.sampling import PAPER_INERTIA
    inertia = np.array(PAPER_INERTIA)
    i_rx, i_rz, i_pz, i_yz = inertia[0], inertia[2], inertia[5], inertia[8]
    mass = model.load("mass_matrix")
    residuals = []
    for theta in np.radians(np.linspace(-10.0, 0.0, 21)):
        for phi in np.linspace(-np.pi, np.pi, 37):
            a_ypsi = float(np.array(mass(q=[phi, theta, 0.3], inertia=inertia)["M"])[2, 2])
            residuals.append(abs((i_yz + i_pz + i_rz) / (a_ypsi - i_rx * np.sin(theta) ** 2) - 1))
    figures = check.approximation["eq14"]
    assert 0 <= figures["p50"] <= figures["max"] <= max(residuals) * (1 + 1e-9)
    assert min(residuals) < 1e-12 and figures["max"] > 0.5 * max(residuals)
