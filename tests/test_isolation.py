"""Disturbance rejection: sine sweeps through the compiled loop beside the linear model."""
from __future__ import annotations

import json
from dataclasses import replace

import numpy as np
import pytest

from isp_codegen import cli
from isp_codegen.analysis.figures import plot_isolation
from isp_codegen.analysis.isolation import (
    default_frequencies,
    fundamental,
    isolation_payload,
    sweep,
)
from isp_codegen.config import Config
from isp_codegen.params import AXES

#: Nonlinear against linear, no Coulomb friction, base rate 0.01 rad/s. Measured
#: within 0.5%: the residue of the slowest mode after six time constants (0.25%)
#: and, at 20 Hz for afsmc, RK4's error on the fastest pole (h |lambda| = 1.5 at
#: h = 1e-4 s; it falls to 1e-4 at h = 2.5e-5 s).
ISOLATION_RTOL = 1e-2
#: A balanced gimbal without friction passes no base rotation about a joint's own
#: axis to the camera: what is left is the inertial cross-coupling of the
#: other axes at these 1e-3 rad angles, measured below 1e-7.
FRICTIONLESS_ATOL = 1e-6
SMALL_AMPLITUDE = 0.01  # [rad/s]


def test_fundamental_fit_recovers_a_known_sine(rng):
    t = np.linspace(0, 2.0, 2001)
    x = 0.3 * np.sin(2 * np.pi * 1.5 * t + 0.4) + 0.05 * np.sin(2 * np.pi * 4.5 * t) + 0.2
    assert fundamental(t, x[:, None], 1.5)[0] == pytest.approx(0.3, rel=1e-3)


def test_default_sweep_spans_0_05_to_50_hz():
    f = default_frequencies()
    assert f[0] == pytest.approx(0.05) and f[-1] == pytest.approx(50.0) and len(f) == 10


@pytest.mark.parametrize("controller", ["afsmc", "pid"])
def test_nonlinear_agrees_with_linear_without_coulomb_at_small_amplitude(controller):
    result = sweep(controller, Config(), np.array([0.5, 5.0, 20.0]), amplitude=SMALL_AMPLITUDE,
                   coulomb=False)
    assert np.all(result.linear > 0)
    np.testing.assert_allclose(result.nonlinear, result.linear, rtol=ISOLATION_RTOL)


def test_without_any_friction_the_camera_is_isolated():
    config = replace(Config(), gimbal=Config().gimbal.frictionless())
    result = sweep("afsmc", config, np.array([1.0]), amplitude=SMALL_AMPLITUDE)
    assert np.all(result.nonlinear < FRICTIONLESS_ATOL)
    assert np.all(result.linear < FRICTIONLESS_ATOL)


def test_coulomb_friction_passes_far_more_than_the_linear_model(tmp_path):
    payload = isolation_payload(["pid"], Config(), np.array([5.0, 50.0]),
                                amplitude=SMALL_AMPLITUDE)
    assert set(payload["controllers"]["pid"]) == set(AXES)
    for joint in AXES:
        curves = payload["controllers"]["pid"][joint]
        assert set(curves) == {"nonlinear", "linear", "nonlinear_viscous_only", "convergence"}
        # F = 0.01 N m of Coulomb friction against 0.01 rad/s of base rate: far above
        # the viscous 1e-4 N m the linear model has.
        assert all(n > 10 * lin for n, lin in zip(curves["nonlinear"], curves["linear"]))
    json.dumps(payload, allow_nan=False)
    path = plot_isolation(payload, tmp_path / "isolation.png")
    assert path.stat().st_size > 10_000


@pytest.mark.slow
def test_cli_writes_json_and_figure(tmp_path, capsys):
    status = cli.main(["isolation", "--controller", "afsmc", "--per-decade", "1", "--periods",
                       "1", "--json", "--out", str(tmp_path)])
    assert status == 0
    payload = json.loads(capsys.readouterr().out)
    assert len(payload["frequencies_hz"]) == 4
    assert len(payload["controllers"]["afsmc"]["roll"]["nonlinear"]) == 4
    assert (tmp_path / "isolation.png").exists() and (tmp_path / "isolation.json").exists()


@pytest.mark.parametrize("args", [["--per-decade", "0"], ["--amplitude", "-1"],
                                  ["--controller", "lqr"], ["--periods", "0"]])
def test_bad_input_is_exit_2(args, capsys):
    try:
        status = cli.main(["isolation", *args])
    except SystemExit as exc:
        status = exc.code
    assert status == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("isp: error:")


def test_out_must_be_a_folder(tmp_path, capsys):
    target = tmp_path / "file.txt"
    target.write_text("x")
    assert cli.main(["isolation", "--out", str(target)]) == 2
    assert capsys.readouterr().err.startswith("isp: error:")


#: The linear model's frequency response against the hand-written transfer function:
#: both double precision on well-conditioned polynomials.
TRANSFER_RTOL = 1e-8


def test_linear_isolation_is_each_axis_transfer_function_by_hand():
    """Base rotation about joint j's axis reaches the camera only through that joint's
    viscous friction D_j: with the camera's inertial angle c and PID on e = c (the
    reference holds the camera still), J_j s^2 c = -(kp + ki / s + kd s) c - D_j s (c - b),
    so the camera rate over the base rate is D_j s^2 / (J_j s^3 + (kd_j + D_j) s^2 +
    kp_j s + ki_j), J = I_Rx, I_Py + I_Ry, I_Yz + I_Pz + I_Rz at the operating point.
    Gains and friction unequal per axis. Catches the ratio computed from another joint's
    column, the viscous friction of another axis, and a gain left out of the model."""
    from isp_codegen.analysis.isolation import linear_isolation
    from isp_codegen.analysis.linearize import linearize_config
    from isp_codegen.params import Gimbal, PidGains

    gimbal = replace(Gimbal(), viscous=np.array([0.01, 0.03, 0.02]))
    gains = PidGains(kp=np.array([5.0, 7.0, 9.0]), ki=np.array([15.0, 4.0, 25.0]),
                     kd=np.array([1.5, 2.5, 2.2]))
    frequencies = np.array([0.1, 1.0, 7.0, 40.0])
    config = replace(Config(), gimbal=gimbal, pid=gains)
    got = linear_isolation(linearize_config("pid", config), frequencies)
    i_rx, i_ry, i_rz, _, i_py, i_pz, _, _, i_yz = gimbal.inertia
    inertia = np.array([i_rx, i_py + i_ry, i_yz + i_pz + i_rz])
    s = 2j * np.pi * frequencies[:, None]
    d = gimbal.viscous
    expected = np.abs(d * s ** 2 / (inertia * s ** 3 + (gains.kd + d) * s ** 2 + gains.kp * s
                                    + gains.ki))
    np.testing.assert_allclose(got, expected, rtol=TRANSFER_RTOL)


#: The command's sweep and the library's with the same settings: the same runs, the
#: ratios through JSON's shortest round-trip repr.
SAME_SWEEP_RTOL = 1e-12


def test_cli_flags_reach_the_sweep(monkeypatch, capsys):
    """`isp isolation --per-decade 2 --periods 3 --amplitude 0.2` asks for 2 frequencies a
    decade and flies the sweep with 3 periods and 0.2 rad/s: its ratios are the library
    sweep's with them, and not those at the default amplitude (Coulomb friction's share
    falls as the amplitude grows). The frequencies are cut to one, 20 Hz, to keep it fast.
    Catches any of the three flags parsed but not passed on (only a slow test ran them)."""
    from isp_codegen.analysis import isolation

    asked = []

    def one_frequency(per_decade=isolation.PER_DECADE, *band):
        asked.append(per_decade)
        return np.array([20.0])

    monkeypatch.setattr(isolation, "default_frequencies", one_frequency)
    assert cli.main(["isolation", "--controller", "pid", "--per-decade", "2", "--periods", "3",
                     "--amplitude", "0.2", "--json"]) == 0
    payload = json.loads(capsys.readouterr().out)
    assert asked == [2]
    assert payload["periods"] == 3 and payload["base_rate_amplitude_rad_s"] == 0.2
    expected = sweep("pid", Config(), np.array([20.0]), amplitude=0.2, periods=3)
    default = sweep("pid", Config(), np.array([20.0]))
    for k, joint in enumerate(AXES):
        got = payload["controllers"]["pid"][joint]["nonlinear"][0]
        assert got == pytest.approx(expected.nonlinear[0, k], rel=SAME_SWEEP_RTOL)
        assert got < 0.9 * default.nonlinear[0, k]


def test_the_figure_records_the_sweep_and_reruns_it(monkeypatch, tmp_path, capsys):
    """isolation.png and isolation.json carry the record; `isp isolation --from-record
    isolation.png` flies the same sweep (the same ratios) and says which sweep each
    progress line is in. One frequency, pid only, to keep it fast."""
    from PIL import Image

    from isp_codegen.analysis import isolation

    monkeypatch.setattr(isolation, "default_frequencies",
                        lambda per_decade=isolation.PER_DECADE, *band: np.array([20.0]))
    assert cli.main(["isolation", "--controller", "pid", "--periods", "1", "--amplitude", "0.1",
                     "--out", str(tmp_path), "--json"]) == 0
    first = capsys.readouterr()
    with Image.open(tmp_path / "isolation.png") as image:
        record = json.loads(image.text["isp-record"])
    assert record["command"] == "isolation"
    assert record["arguments"]["controller"] == ["pid"] and record["arguments"]["periods"] == 1
    assert json.loads((tmp_path / "isolation.json").read_text())["record"] == record
    # The progress lines tell the two sweeps apart.
    for words in ("pid roll (with friction) swept", "pid roll (without Coulomb friction) swept"):
        assert words in first.err
    assert cli.main(["isolation", "--from-record", str(tmp_path / "isolation.png"),
                     "--json"]) == 0
    again = json.loads(capsys.readouterr().out)
    assert again["controllers"] == json.loads(first.out)["controllers"]
    assert again["base_rate_amplitude_rad_s"] == 0.1
    # A run-defining flag beside the record is refused.
    assert cli.main(["isolation", "--from-record", str(tmp_path / "isolation.png"),
                     "--periods", "3"]) == 2


def test_the_table_explains_its_shorthand_once():
    from isp_codegen.analysis.isolation import format_isolation

    payload = {"base_rate_amplitude_rad_s": 0.05, "frequencies_hz": [1.0],
               "controllers": {name: {"roll": {"nonlinear": [0.1], "linear": [0.2],
                                               "nonlinear_viscous_only": [0.15]}}
                               for name in ("pid", "afsmc")}}
    text = format_isolation(payload)
    assert text.count("nl / no-C / lin: the nonlinear loop with the gimbal's friction / the "
                      "nonlinear loop without Coulomb friction / the linear model") == 1
    assert text.count("roll nl / no-C / lin") == 2


#: The issue's independent measurement: the relay's describing function gives the
#: Coulomb ratio 1 + 4 F / (pi A D) = 26.5 on the paper's roll axis below crossover; at
#: the default step 1e-4 s the tool's 0.05 Hz figure (36.8) is not converged.
DESCRIBING_FUNCTION_RATIO = 26.5


def test_the_friction_ratio_at_0_05_hz_is_flagged_not_converged_at_the_default_step():
    from isp_codegen.analysis.isolation import half_step

    frequencies = np.array([0.05])
    config = Config()
    checked = sweep("afsmc", config, frequencies, converge=True)
    fine = sweep("afsmc", half_step(config), frequencies)
    # The convergence figure is the change measured by an independent sweep at h/2.
    change = abs(fine.nonlinear[0, 0] - checked.nonlinear[0, 0]) / fine.nonlinear[0, 0]
    assert checked.convergence[0, 0] == pytest.approx(change, rel=1e-6)
    ratio = checked.nonlinear[0, 0] / checked.linear[0, 0]
    off = abs(ratio / DESCRIBING_FUNCTION_RATIO - 1)
    # Either within 5 % of the describing function, or flagged (the judged alternative).
    assert off <= 0.05 or checked.convergence[0, 0] > config.health.convergence_rtol
    # The halved step moves the ratio towards the describing function's.
    assert abs(fine.nonlinear[0, 0] / fine.linear[0, 0] - DESCRIBING_FUNCTION_RATIO) < \
        abs(ratio - DESCRIBING_FUNCTION_RATIO)


def test_the_payload_lists_each_unconverged_point_and_the_switch_turns_it_off():
    from isp_codegen.config import config_from_dict

    payload = isolation_payload(["afsmc"], Config(), np.array([0.05]), viscous_only=False)
    assert len(payload["controllers"]["afsmc"]["roll"]["convergence"]) == 1
    assert any("afsmc roll" in line and "not converged" in line for line in payload["problems"])
    off = isolation_payload(["pid"], config_from_dict({"health": {"step_convergence": False}}),
                            np.array([5.0]), viscous_only=False)
    assert "convergence" not in off["controllers"]["pid"]["roll"]
    assert off["problems"] == []
