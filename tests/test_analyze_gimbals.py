"""analyze, isolation, tune and sensitivity on gimbals the other tests do not contain, and the
paper preset's figures against those recorded on the paper's own functions.

The two gimbal files are written here: a two-joint one whose tilt turns about -y at the
base with the pan outside it (the preset pan-tilt's order reversed), and a three-joint one
in roll -> pitch -> yaw order from the base, its yaw about -z; every body has products of
inertia (the three-joint one) and a centre of mass off O, so gravity loads its joints.
"""
from __future__ import annotations

import json
import warnings
from pathlib import Path

import numpy as np
import pytest

from isp_codegen import cli
from isp_codegen.analysis.linearize import linearize_config
from isp_codegen.analysis.stability import StepWarning
from isp_codegen.config import default_config
from isp_codegen.errors import SimulationDiverged
from isp_codegen.gimbal.gimbal_model import gimbal_model
from isp_codegen.loop.simulate import simulate
from isp_codegen.motion import motion_from_spec

TILT_PAN = """name = "elev-azim"
description = "two axes, elevation about -y at the base, azimuth about z outside it"
stabilize = "direction"
los_axis = "x"
gravity = 9.81

[[joint]]
name = "elevation"
axis = "-y"
inertia = [9e-4, 7e-4, 8e-4, 0.0, 0.0, 0.0]
mass = 0.4
com = [0.002, 0.0, -0.003]
viscous = 3e-3
coulomb = 5e-3

[[joint]]
name = "azimuth"
axis = "z"
inertia = [2.5e-4, 3.5e-4, 3.0e-4, 0.0, 0.0, 0.0]
mass = 0.3
com = [1e-3, -5e-4, 8e-4]
viscous = 2e-3
coulomb = 4e-3
"""

ROLL_PITCH_YAW = """name = "rpy-ring"
description = "three axes, roll -> pitch -> yaw from the base, products of inertia, imbalance"
stabilize = "attitude"
los_axis = "x"
gravity = 9.81

[[joint]]
name = "outer_roll"
axis = "x"
inertia = [1.2e-3, 9e-4, 1.0e-3, 2e-5, -3e-5, 1e-5]
mass = 0.6
com = [0.0, 0.001, -0.002]
viscous = 4e-3
coulomb = 6e-3

[[joint]]
name = "mid_pitch"
axis = "y"
inertia = [6e-4, 7e-4, 5e-4, -1e-5, 2e-5, 0.0]
mass = 0.4
com = [0.001, 0.0, 0.0015]
viscous = 3e-3
coulomb = 5e-3

[[joint]]
name = "inner_yaw"
axis = "-z"
inertia = [2.4e-4, 3.1e-4, 2.8e-4, 1.5e-5, 0.0, -1e-5]
mass = 0.35
com = [5e-4, 4e-4, -6e-4]
viscous = 2e-3
coulomb = 4e-3
"""

#: The joints in state order (from the camera inward: the files' order reversed).
JOINTS = {"elev-azim": ("azimuth", "elevation"),
          "rpy-ring": ("inner_yaw", "mid_pitch", "outer_roll")}
#: The paper preset through the one model against the figures recorded on the paper's
#: own functions (tests/golden/analysis_paper.json): the issue's bound. Measured: 1e-13
#: (analyze), 5e-12 (isolation's ratios, through the compiled runs).
RECORDED_RTOL = 1e-9
#: A figure recorded as exactly 0 (a real pole's imaginary part) may come back as
#: rounding of the 1e4 rad/s poles around it.
RECORDED_ZERO_ATOL = 1e-12
#: Each side of the predicted RK4 limit is flown this far from it (the issue's test). The
#: files' Coulomb friction is a relay in the loop that can kick the fast mode a little
#: below the limit (see analysis.stability): 0.8 stays clear of it.
BELOW, ABOVE = 0.8, 1.3
#: Long enough for the fast mode at 1.3 times the limit (|R| > 3 a step) to blow up from
#: rounding, and for 0.8 times it to show it does not (tens of thousands of steps).
DIVERGE_DURATION = 2.0
#: Finite differences of the gimbal's own mass matrix and gravity load against the
#: loop's Jacobian: central differences of 1e-6 rad on terms smooth in q (error ~1e-12
#: relative) with rounding 1e-16 / 1e-6: 1e-7 is well clear of both.
STIFFNESS_RTOL = 1e-7
#: The compiled loop without Coulomb friction against the linear model at 0.01 rad/s of
#: base rate, on the imbalanced files: measured within 0.4 % (the slow modes' residue
#: after six time constants, RK4's error on the fast pole, and gravity's second-order
#: terms at these 1e-3 rad angles).
ISOLATION_RTOL = 1e-2
SMALL_AMPLITUDE = 0.01  # [rad/s]
#: A tuned config read back by `isp simulate` flies the loop the tuning flew: the same
#: figures, to the round trip of the gains through TOML (repr: exact) and JSON.
SAME_RUN_RTOL = 1e-9


@pytest.fixture(scope="module")
def gimbal_files(tmp_path_factory) -> dict[str, Path]:
    folder = tmp_path_factory.mktemp("gimbals")
    files = {}
    for name, text in (("elev-azim", TILT_PAN), ("rpy-ring", ROLL_PITCH_YAW)):
        files[name] = folder / f"{name}.toml"
        files[name].write_text(text)
    return files


def _json(capsys, *args) -> dict:
    assert cli.main([*args, "--json"]) == 0
    return json.loads(capsys.readouterr().out)


def _assert_recorded(recorded, got, where: str = "") -> None:
    """Every number of ``recorded`` (a JSON tree) equals ``got``'s to RECORDED_RTOL."""
    if isinstance(recorded, dict):
        for key, value in recorded.items():
            assert key in got, f"{where}/{key} missing"
            _assert_recorded(value, got[key], f"{where}/{key}")
    elif isinstance(recorded, list):
        assert isinstance(got, list) and len(got) == len(recorded), where
        for k, (a, b) in enumerate(zip(recorded, got)):
            _assert_recorded(a, b, f"{where}[{k}]")
    elif isinstance(recorded, (int, float)) and not isinstance(recorded, bool):
        if recorded == 0:
            assert abs(got) <= RECORDED_ZERO_ATOL, where
        else:
            assert got == pytest.approx(recorded, rel=RECORDED_RTOL, abs=0), where
    else:
        assert got == recorded, where


@pytest.fixture(scope="module")
def recorded() -> dict:
    return json.loads((Path(__file__).parent / "golden" / "analysis_paper.json").read_text())


@pytest.mark.parametrize("case, args", [("analyze", []), ("analyze_simplified",
                                                            ["--plant", "simplified"]),
                                        ("analyze_custom", ["--config"])])
def test_the_paper_preset_gives_the_analysis_recorded_on_the_papers_functions(
        case, args, recorded, tmp_path, capsys):
    """`isp analyze --json` on the paper preset (the one model) against what it printed
    when it linearized the paper's own functions: default settings, the simplified plant,
    and a config with other inertias and friction, smoothing, torque limits and a
    controller rate. Catches the preset's bodies, friction or plant taken otherwise."""
    if args == ["--config"]:
        path = tmp_path / "custom.toml"
        path.write_text(recorded["custom_config"])
        args = ["--config", str(path)]
    payload = _json(capsys, "analyze", *args)
    _assert_recorded(recorded[case], payload["controllers"])


@pytest.mark.slow
def test_the_paper_preset_gives_the_isolation_recorded_on_the_papers_functions(
        recorded, capsys):
    """`isp isolation --json --per-decade 1 --periods 1` (every controller, 0.05 to 50 Hz,
    nonlinear with and without Coulomb friction, linear) on the paper preset against the
    curves recorded on the paper's own functions."""
    payload = _json(capsys, "isolation", "--per-decade", "1", "--periods", "1")
    _assert_recorded(recorded["isolation"], payload)


def test_one_frequency_of_the_recorded_isolation(recorded):
    """The quick form of the test above: pid at the recorded 5 Hz, every joint, with and
    without Coulomb friction, through the library's payload."""
    from isp_codegen.analysis.isolation import isolation_payload
    from isp_codegen.config import Config

    iso = recorded["isolation"]
    k = 2
    frequency = iso["frequencies_hz"][k]
    assert frequency == pytest.approx(5.0)
    payload = isolation_payload(["pid"], Config(), np.array([frequency]),
                                amplitude=iso["base_rate_amplitude_rad_s"], periods=iso["periods"])
    for joint, curves in iso["controllers"]["pid"].items():
        _assert_recorded({name: [values[k]] for name, values in curves.items()},
                         payload["controllers"]["pid"][joint], joint)


@pytest.mark.parametrize("name", ["elev-azim", "rpy-ring"])
def test_analyze_keys_every_figure_by_the_files_joints(name, gimbal_files, capsys):
    """The contract's shape on a gimbal file: poles, the fastest pole, the largest stable
    RK4 step, and margins and equivalent gains per joint, keyed by the file's joint names
    in state order, for each controller; the text names the joints too."""
    payload = _json(capsys, "analyze", "--gimbal", str(gimbal_files[name]))
    joints = list(JOINTS[name])
    assert payload["joints"] == joints and payload["gimbal"]["name"] == name
    for controller, c in payload["controllers"].items():
        moduli = [abs(complex(*p)) for p in c["poles"]]
        assert c["fastest_pole_rad_s"] == pytest.approx(max(moduli))
        assert c["max_stable_rk4_step_s"] > 0
        assert list(c["margins"]) == joints
        for margins in c["margins"].values():
            assert {"gain_db", "phase_deg", "crossover_hz"} <= set(margins)
        if controller != "pid":
            assert list(c["equivalent_gains"]) == joints
    assert cli.main(["analyze", "--gimbal", str(gimbal_files[name])]) == 0
    text = capsys.readouterr().out
    assert all(f"    {joint} " in text for joint in joints)


@pytest.mark.parametrize("name, controller", [("elev-azim", "afsmc"), ("elev-azim", "pid"),
                                              ("rpy-ring", "afsmc"), ("rpy-ring", "smc")])
def test_the_predicted_rk4_step_separates_runs_from_divergence(name, controller, gimbal_files,
                                                                capsys):
    """`isp analyze --gimbal FILE`'s largest stable RK4 step, flown at 0.8 times it (the
    run is finite, no StepWarning) and at 1.3 times it (a StepWarning before, a
    divergence during); for smc, which flies sampled at 1/step, its largest stable
    sample period (``flown_limit_s``). Catches a limit from the paper's gimbal, from the
    file's bodies without gravity, or from another joint's inertia."""
    path = gimbal_files[name]
    analysis = _json(capsys, "analyze", "--gimbal", str(path), "--controller", controller)[
        "controllers"][controller]
    limit = analysis["max_stable_rk4_step_s"]
    if controller == "smc":
        assert analysis["flown_limit_s"] == analysis["max_stable_sample_period_s"] < limit
        limit = analysis["flown_limit_s"]
    model = gimbal_model(path)
    config = default_config(model)
    motion = motion_from_spec("sine", config)
    with warnings.catch_warnings():
        warnings.simplefilter("error", StepWarning)
        run = simulate(controller, motion, DIVERGE_DURATION, config, step=BELOW * limit,
                       log_every=50, gimbal=model)
    assert np.all(np.isfinite(run.q)) and run.joints == JOINTS[name]
    with pytest.warns(StepWarning, match="above the stable limit"):
        with pytest.raises(SimulationDiverged):
            simulate(controller, motion, DIVERGE_DURATION, config, step=ABOVE * limit,
                     log_every=50, gimbal=model)


@pytest.mark.parametrize("name", ["elev-azim", "rpy-ring"])
def test_gravity_at_the_operating_point_stiffens_the_plant_as_its_mass_matrix_says(
        name, gimbal_files):
    """At the operating point (a level base at rest, f = [0, 0, -g]) the plant with its
    torque held at 0 (the controller's torque there) has ddq(q) = -M(q)^-1 L(q), with L the
    torque that holds the imbalanced bodies still (``GimbalModel.load_torque``). Its
    Jacobian in q, by central differences of the gimbal's own functions, is the linear
    model's A_open = A - B_tau K block (ddq rows, q columns); B_tau is M(0)^-1. Catches
    the operating point's specific force left at zero (that block would be 0) or with its
    sign turned, and B_tau from another joint's inertia."""
    model = gimbal_model(gimbal_files[name])
    linear = linearize_config("pid", default_config(model), model)
    n = model.n
    names = linear.state_names
    rows = [names.index(f"dq[{j}]") for j in model.joints]
    cols = [names.index(f"q[{j}]") for j in model.joints]
    gravity = np.array([[0.0, 0.0, -model.gravity]])

    def ddq(q):
        return -np.linalg.solve(model.mass_matrix(q), model.load_torque(q, gravity)[0])

    delta = 1e-6
    stiffness = np.column_stack([(ddq(delta * e) - ddq(-delta * e)) / (2 * delta)
                                 for e in np.eye(n)])
    a_open = linear.A - linear.B_tau @ linear.K
    scale = np.max(np.abs(stiffness))
    assert scale > 1.0          # the imbalance is felt: rad/s^2 per rad
    np.testing.assert_allclose(a_open[np.ix_(rows, cols)], stiffness, rtol=0,
                               atol=STIFFNESS_RTOL * scale)
    np.testing.assert_allclose(linear.B_tau[rows], np.linalg.inv(model.mass_matrix(np.zeros(n))),
                               rtol=1e-12)


@pytest.mark.parametrize("name, controller", [("elev-azim", "pid"), ("rpy-ring", "afsmc")])
def test_isolation_nonlinear_agrees_with_linear_without_coulomb(name, controller,
                                                                 gimbal_files):
    """Without Coulomb friction and at a small base rate the compiled loop's isolation is
    the linear model's on the imbalanced files, joint by joint, at 0.5 and 5 Hz: the base
    turning about each joint's axis (-y counts as y), gravity tilting with it in B.
    Catches a ratio taken about another axis than the joint's, and the gravity torques of
    a tilting base left out of the linear model (25 % off at 0.5 Hz on elevation)."""
    from isp_codegen.analysis.isolation import sweep

    model = gimbal_model(gimbal_files[name])
    result = sweep(controller, default_config(model), np.array([0.5, 5.0]),
                   amplitude=SMALL_AMPLITUDE, gimbal=model, coulomb=False)
    assert np.all(result.linear > 0)
    np.testing.assert_allclose(result.nonlinear, result.linear, rtol=ISOLATION_RTOL)


def test_isolation_json_is_keyed_by_the_files_joints(gimbal_files, monkeypatch, capsys):
    """`isp isolation --gimbal FILE --json`: a curve per joint of the file, each named by
    it, and the axis of B the base turns about for each (elevation about -y: y)."""
    from isp_codegen.analysis import isolation

    monkeypatch.setattr(isolation, "default_frequencies", lambda per_decade, *band: np.array([20.0]))
    payload = _json(capsys, "isolation", "--gimbal", str(gimbal_files["elev-azim"]),
                    "--controller", "pid")
    assert payload["joints"] == ["azimuth", "elevation"]
    assert payload["excited_axes"] == {"azimuth": "z", "elevation": "y"}
    assert list(payload["friction"]["viscous"]) == ["azimuth", "elevation"]
    curves = payload["controllers"]["pid"]
    assert list(curves) == ["azimuth", "elevation"]
    for joint in curves.values():
        assert {"nonlinear", "linear", "nonlinear_viscous_only", "convergence"} == set(joint)
        assert all(0 < v < 1 for v in joint["linear"])
        assert len(joint["convergence"]) == len(joint["nonlinear"])  # one per frequency


def test_a_tuned_config_of_a_gimbal_file_flies_back_in_simulate(gimbal_files, tmp_path,
                                                               capsys):
    """`isp tune --gimbal FILE` (a small budget) writes a config that `isp simulate
    --gimbal FILE --config OUT.toml` reads: the tuned gains, per joint of the file, fly
    to the figures the tuning reported for them."""
    path, out = gimbal_files["elev-azim"], tmp_path / "tuned.toml"
    common = ["--gimbal", str(path), "--controller", "pid", "--motion", "sine",
              "--duration", "0.5"]
    tuned = _json(capsys, "tune", *common, "--budget", "4", "--out", str(out))
    assert tuned["best"]["score"] <= tuned["start"]["score"]
    assert list(tuned["best"]["figures"]["mae"]) == ["azimuth", "elevation"]
    from isp_codegen.config import load_config

    read = load_config(out, gimbal=gimbal_model(path)).pid
    for name in ("kp", "ki", "kd"):
        assert list(tuned["best"]["gains"][name]) == ["azimuth", "elevation"]
        assert list(tuned["best"]["gains"][name].values()) == getattr(read, name).tolist()
    flown = _json(capsys, "simulate", *common, "--config", str(out))
    for joint, mae in tuned["best"]["figures"]["mae"].items():
        assert flown["metrics"]["mae"][joint] == pytest.approx(mae, rel=SAME_RUN_RTOL)


def test_sensitivity_of_a_gimbal_file(gimbal_files, capsys):
    """`isp sensitivity --gimbal FILE --json`: MAEs per joint of the file, and the default
    variant's largest stable RK4 step is `isp analyze`'s for afsmc on that file; sigma0
    is scaled by each joint's inertia ratio as the file's default gains are."""
    path = str(gimbal_files["rpy-ring"])
    payload = _json(capsys, "sensitivity", "--gimbal", path, "--motion", "sine",
                    "--duration", "0.3")
    joints = list(JOINTS["rpy-ring"])
    assert payload["joints"] == joints and list(payload["pid_mae"]) == joints
    limit = _json(capsys, "analyze", "--gimbal", path, "--controller", "afsmc")[
        "controllers"]["afsmc"]["max_stable_rk4_step_s"]
    default = payload["variants"][0]
    assert default["max_stable_rk4_step_s"] == pytest.approx(limit, rel=1e-12)
    assert list(default["mae"]) == joints
    ratios = gimbal_model(path).inertia_ratios()
    sigma = next(v for v in payload["variants"] if v["sigma0"] == 1.0)
    assert list(sigma["sigma0_per_joint"].values()) == pytest.approx(ratios, rel=1e-12)


@pytest.mark.parametrize("args, words", [
    (["--gimbal", "no-such-gimbal"], "no-such-gimbal"),
    (["--gimbal", "pan-tilt", "--plant", "simplified"], "not pan-tilt"),
])
def test_bad_gimbal_input_is_one_line_and_exit_2(args, words, capsys):
    assert cli.main(["analyze", *args]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("isp: error:") and words in err[0]


def test_the_text_table_of_isolation_names_the_excited_axes():
    """The isolation table for people says which axis the base turns about per joint."""
    from isp_codegen.analysis.isolation import format_isolation

    payload = {"base_rate_amplitude_rad_s": 0.05, "frequencies_hz": [1.0],
               "gimbal": {"name": "elev-azim"},
               "excited_axes": {"azimuth": "z", "elevation": "y"},
               "controllers": {"pid": {j: {"nonlinear": [0.1], "linear": [0.2]}
                                       for j in ("azimuth", "elevation")}}}
    text = format_isolation(payload)
    assert "z for azimuth, y for elevation" in text
