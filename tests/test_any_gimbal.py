"""The closed loop on any gimbal: the paper's route kept, imbalance by hand, default gains.

- The ``paper`` preset's loop is the loop of the paper's own functions, state by state.
- A nose-heavy camera on a tilted, still base: the logged joint torques hold the
  imbalance torque m c x (-f), worked by hand, on the right joints with the right sign.
- The default-gain rule is a similarity: a gimbal whose bodies and friction are the
  paper's times k flies the paper's error trajectory.
- Two joints: the three-axis laws applied to two joints are the two-axis laws.
"""
from __future__ import annotations

import dataclasses
import json
from pathlib import Path

import numpy as np
import pytest
import reference_controllers as ref

from isp_codegen.config import Config, SineSettings, default_config
from isp_codegen.errors import UserError
from isp_codegen.gimbal.gimbal_file import preset_names, read_preset
from isp_codegen.gimbal.gimbal_model import gimbal_model
from isp_codegen.gimbal.reference import leveling_angles
from isp_codegen.loop.run_spec import SettingError
from isp_codegen.loop.simulate import sidecar_path, simulate
from isp_codegen.motion import SineMotion, motion_from_spec

#: The paper preset's functions and the paper's own are the same derivation printed
#: two ways (a general chain with zero products and masses vs the three named
#: frames): their expressions differ in the order of operations, so they agree to
#: rounding (a few 1e-16 of the largest term; over a 1 s closed-loop run the two
#: routes stayed within 4e-14 of each array's largest value).
PAPER_ROUTE_RTOL = 1e-12
#: The hand-worked static torque against the run's final torque: the integral action
#: is still settling after 6 s (errors ~1e-6 rad, rates ~1e-6 rad/s, so M ddq and D dq
#: are ~1e-6 of the load; observed 8e-7); friction is viscous only (Coulomb friction
#: would hold an unknown part of the load at standstill).
STATIC_RTOL = 1e-4
#: Gains scaled by exact powers of two fly the same loop in scaled arithmetic;
#: what rounding differs is carried along the stable loop, as for the paper route.
SIMILARITY_RTOL = 1e-12


def _figures_close(a: dict, b: dict, rtol: float) -> None:
    for key, value in a.items():
        if isinstance(value, dict):
            _figures_close(value, b[key], rtol)
        elif isinstance(value, float):
            assert b[key] == pytest.approx(value, rel=rtol, abs=1e-300), key
        else:
            assert b[key] == value, key


@pytest.mark.parametrize("controller", ["afsmc", "pid", "smc"])
def test_the_paper_preset_loop_is_the_paper_functions_loop(controller):
    """The one loop on the ``paper`` preset against the loop composed by hand from the
    paper's own generated functions (``dynamics_full``, ``los_rates``, the law), at
    seeded random states: the safety net that replaced flying the paper's route.
    (The golden runs hold the preset's closed-loop figures to today's.)"""
    from isp_codegen import model
    from isp_codegen.loop.closed_loop import ClosedLoop
    from isp_codegen.loop.run_spec import LoopOptions

    rng = np.random.default_rng(7)
    config = Config()
    loop = ClosedLoop(controller, gimbal="paper")
    params = getattr(config, controller)
    p = loop.parameter_vector(config.gimbal, params, LoopOptions())
    dynamics, los_rates = model.load("dynamics_full"), model.load("los_rates")
    for _ in range(5):
        x = loop.initial_state(rng.uniform(-0.3, 0.3, 3), params, rng.normal(0, 0.5, 3))
        x[3:9] = x[3:9] + rng.normal(0, 0.1, 6)    # dq and q_ref off the start
        motion = np.concatenate([rng.normal(0, 0.3, 3), rng.normal(0, 1.0, 3), np.zeros(3)])
        rhs, outputs = (np.array(v).ravel() for v in loop.rhs(x, motion, p))
        xs, ps = loop.state.split(x), loop.params.split(p)
        los = los_rates(q=xs["q_ref"], w=motion[:3], dw=motion[3:6])
        dq_ref = np.array(los["dq"]).ravel()
        given = {"e": xs["q"] - xs["q_ref"], "de": xs["dq"] - dq_ref}
        law = loop.law(**{name: given[name] if name in given else
                          (xs[name] if name in xs else ps[name]) for name in loop.law.name_in()})
        tau = np.array(law["tau"]).ravel()
        ddq = np.array(dynamics(q=xs["q"], dq=xs["dq"], w=motion[:3], dw=motion[3:6], tau=tau,
                                inertia=config.gimbal.inertia, viscous=config.gimbal.viscous,
                                coulomb=config.gimbal.coulomb)["ddq"]).ravel()
        rates = [law["dintegral"]] if controller == "pid" else [law["dsigma"], law["df"]]
        by_hand = np.concatenate([xs["dq"], ddq, dq_ref, *(np.array(r).ravel() for r in rates)])
        np.testing.assert_allclose(rhs, by_hand, rtol=0,
                                   atol=PAPER_ROUTE_RTOL * np.abs(by_hand).max())
        np.testing.assert_allclose(outputs[:3], tau, rtol=0,
                                   atol=PAPER_ROUTE_RTOL * np.abs(tau).max())


def _paper_file(tmp_path: Path, name: str, roll_mass: float = 0.0,
                roll_com=(0.0, 0.0, 0.0), scale: float = 1.0, coulomb: float | None = None) -> Path:
    """The paper's gimbal as a user's file: optionally a massive camera off O, every
    inertia and friction times ``scale``, Coulomb friction replaced."""
    paper = read_preset("paper")
    lines = [f'name = "{name}"', 'stabilize = "attitude"', 'los_axis = "x"', "gravity = 9.81"]
    for joint in paper.joints:
        mass, com = (roll_mass, roll_com) if joint.name == "roll" else (0.0, (0.0, 0.0, 0.0))
        friction = joint.coulomb if coulomb is None else coulomb
        lines += ["", "[[joint]]", f'name = "{joint.name}"', f'axis = "{joint.axis}"',
                  f"inertia = {[scale * v for v in joint.inertia]}", f"mass = {mass}",
                  f"com = {list(com)}", f"viscous = {scale * joint.viscous}",
                  f"coulomb = {scale * friction}"]
    path = tmp_path / f"{name}.toml"
    path.write_text("\n".join(lines) + "\n")
    return path


def _still(attitude_deg) -> SineMotion:
    """A base at a fixed attitude: sinusoids of zero frequency at a quarter phase."""
    return SineMotion(SineSettings(amplitude_deg=np.array(attitude_deg, float),
                                   frequency=np.zeros(3), phase_deg=np.full(3, 90.0)))


@pytest.mark.parametrize("attitude_deg", [(10.0, 0.0, 0.0), (0.0, 8.0, 0.0)],
                         ids=["rolled", "pitched"])
def test_a_nose_heavy_camera_on_a_still_tilted_base_loads_pitch_and_yaw_by_hand(
        tmp_path, attitude_deg):
    """The camera (roll body), m = 0.8 kg, centre of mass d = 1 mm ahead of O along its
    line of sight. The base stands still at roll phi_b (or pitch theta_b); the camera
    is levelled (q_ref = [-phi_b, -theta_b, 0]). Gravity, down (B's z at level), pulls
    the nose down: about O, m d x_cam x (g z) = -m g d y_cam, and y_cam is level.
    The motors must give the opposite: on the roll axis x_cam nothing; on the pitch
    axis, B's y (cos phi_b of y_cam), +m g d cos(phi_b); on the yaw axis, B's z (y_cam
    in B is [0, cos phi_b, -sin phi_b]), -m g d sin(phi_b). A pitched base turns y_cam
    about itself: all of m g d on pitch, nothing on yaw or roll."""
    mass, d, g = 0.8, 1e-3, 9.81
    path = _paper_file(tmp_path, "nose-heavy", roll_mass=mass, roll_com=(d, 0.0, 0.0),
                       coulomb=0.0)
    motion = _still(attitude_deg)
    phi_b, theta_b = np.radians(attitude_deg[:2])
    result = simulate("pid", motion, 6.0, gimbal=str(path), log_every=100)
    np.testing.assert_allclose(result.q_ref[0], leveling_angles(np.radians(attitude_deg)),
                               atol=1e-15)
    mgd = mass * g * d
    by_hand = np.array([0.0, mgd * np.cos(phi_b), -mgd * np.sin(phi_b)])
    tau = result.tau[-1]
    np.testing.assert_allclose(tau, by_hand, rtol=0, atol=STATIC_RTOL * mgd)
    assert abs(tau[0]) < STATIC_RTOL * mgd                   # the roll joint carries nothing
    assert tau[1] > 0 and (tau[2] < 0 if phi_b > 0 else abs(tau[2]) < STATIC_RTOL * mgd)
    # The same as m c x (-f) at the angles flown, with f from the logged specific force.
    model = gimbal_model(path)
    camera = model.base_R_bodies(result.q[-1:])[0][0]
    torque_about_o = mass * np.cross(camera @ np.array([d, 0.0, 0.0]), -result.specific_force[-1])
    axes = model.joint_axes_in_base(result.q[-1])
    np.testing.assert_allclose(tau, -axes @ torque_about_o, rtol=0, atol=STATIC_RTOL * mgd)
    np.testing.assert_allclose(result.specific_force[-1],
                               -g * np.array([-np.sin(theta_b), np.sin(phi_b) * np.cos(theta_b),
                                              np.cos(phi_b) * np.cos(theta_b)]), atol=1e-12)


def test_default_gains_keep_the_papers_loop_on_a_gimbal_k_times_heavier(tmp_path):
    """Bodies and friction twice the paper's: every ratio r = 2, the rule's gains make the
    torque twice the paper's at every instant, so the errors are the paper's."""
    path = _paper_file(tmp_path, "paper-doubled", scale=2.0)
    model = gimbal_model(path)
    np.testing.assert_array_equal(model.inertia_ratios(), [2.0, 2.0, 2.0])
    motion = motion_from_spec("boat")
    for controller in ("afsmc", "pid"):
        paper = simulate(controller, motion, 1.0, gimbal="paper")
        doubled = simulate(controller, motion, 1.0, gimbal=model)
        np.testing.assert_allclose(doubled.e, paper.e, rtol=0,
                                   atol=SIMILARITY_RTOL * np.abs(paper.e).max())
        np.testing.assert_allclose(doubled.tau, 2 * paper.tau, rtol=0,
                                   atol=SIMILARITY_RTOL * np.abs(paper.tau).max())


def test_the_paper_preset_keeps_table_3_and_other_gimbals_scale_it():
    for name, params in gimbal_model("paper").law_defaults().items():
        default = getattr(Config(), name)
        for field in dataclasses.fields(default):
            np.testing.assert_array_equal(getattr(params, field.name), getattr(default, field.name))
    pan_tilt = gimbal_model("pan-tilt")
    assert pan_tilt.joints == ("tilt", "pan") and pan_tilt.paper_rows() == (1, 2)
    r = pan_tilt.inertia_ratios()
    paper_inertia = gimbal_model("paper").effective_inertia()
    np.testing.assert_allclose(r, pan_tilt.effective_inertia() / paper_inertia[[1, 2]])
    pid = pan_tilt.law_defaults()["pid"]
    np.testing.assert_allclose(pid.kp, r * Config().pid.kp[[1, 2]])
    afsmc = pan_tilt.law_defaults()["afsmc"]
    np.testing.assert_array_equal(afsmc.c, Config().afsmc.c[[1, 2]])
    np.testing.assert_allclose(afsmc.gamma, np.diag(Config().afsmc.gamma[[1, 2], [1, 2]] / r))
    assert default_config(pan_tilt).simulation.torque_limit.shape == (2,)


@pytest.mark.parametrize("controller", ["afsmc", "smc", "pid"])
def test_two_joints_fly_the_two_axis_laws(controller):
    """The logged torque of a pan-tilt run is the law of its logged errors and states on
    two axes: the three-axis law with an idle row adds nothing."""
    model = gimbal_model("pan-tilt")
    config = default_config(model)
    result = simulate(controller, motion_from_spec("boat"), 0.3, config, gimbal=model, log_every=7)
    assert result.joints == ("tilt", "pan") and result.q.shape[1] == 2
    params = getattr(config, controller)
    for k in range(0, len(result.t), 5):
        e, de = result.e[k], result.de[k]
        if controller == "pid":
            expected = ref.pid_torque(e, de, result.states["integral"][k], params)
        else:
            assert result.states["f"].shape[1:] == (2, 2)
            expected = ref.sliding_mode_torque(e, de, result.states["sigma"][k],
                                               result.states["f"][k], params,
                                               fuzzy=controller == "afsmc")
        # The same arithmetic in another order (see test_simulate's LAW_RTOL).
        np.testing.assert_allclose(result.tau[k], expected, rtol=0,
                                   atol=1e-9 * max(np.linalg.norm(expected), 1e-12))


@pytest.mark.parametrize("name", preset_names())
def test_every_preset_starts_with_its_camera_on_the_target(name):
    """q0 puts the camera level on the horizon along the base's heading: its attitude in
    B is Rx(-phi_b) Ry(-theta_b) (attitude), or its line of sight is (direction)."""
    model = gimbal_model(name)
    motion = motion_from_spec("boat")
    phi_b, theta_b, _ = motion.attitude(np.zeros(1))[0]
    c, s = np.cos, np.sin
    target = (np.array([[1, 0, 0], [0, c(phi_b), s(phi_b)], [0, -s(phi_b), c(phi_b)]])
              @ np.array([[c(theta_b), 0, -s(theta_b)], [0, 1, 0], [s(theta_b), 0, c(theta_b)]]))
    q0 = model.initial_reference(motion)
    camera = model.base_R_bodies(q0[None, :])[0][0]
    if model.description.stabilize == "attitude":
        np.testing.assert_allclose(camera, target, atol=1e-14)
    else:
        np.testing.assert_allclose(camera[:, 0], target[:, 0], atol=1e-14)
    if name == "paper":
        np.testing.assert_allclose(q0, leveling_angles(motion.attitude(np.zeros(1))[0]),
                                   atol=1e-15)


def test_a_two_joint_run_is_written_with_the_joints_names(tmp_path):
    result = simulate("afsmc", motion_from_spec("sine"), 0.05, gimbal="pan-tilt")
    path = result.save(tmp_path / "run.csv")
    header = path.read_text().splitlines()[0].split(",")
    for column in ("joint_angle_tilt_rad", "joint_angle_pan_rad", "torque_tilt_Nm",
                   "torque_pan_Nm", "base_rate_p_rad_s", "specific_force_z_m_s2", "f_pan_pan",
                   "sigma_pan_Nms_rad"):
        assert column in header, column
    side = json.loads(sidecar_path(path).read_text())
    assert side["metadata"]["joints"] == ["tilt", "pan"]
    data = np.load(result.save(tmp_path / "run.npz"))
    assert data["q"].shape[1:] == (2,) and data["f"].shape[1:] == (2, 2)


def test_settings_made_for_another_gimbal_are_refused():
    with pytest.raises(UserError, match="pan-tilt"):
        simulate("pid", motion_from_spec("sine"), 0.01, Config(), gimbal="pan-tilt")
    with pytest.raises(UserError, match="another gimbal"):
        simulate("pid", motion_from_spec("sine"), 0.01, default_config(gimbal_model("pan-tilt")))
    with pytest.raises(SettingError, match="Eq. 12"):
        simulate("pid", motion_from_spec("sine"), 0.01, gimbal="pan-tilt", plant="simplified")
    with pytest.raises(UserError, match="neither a gimbal preset"):
        simulate("pid", motion_from_spec("sine"), 0.01, gimbal="no-such-gimbal")


def test_compiled_c_and_casadi_agree_on_two_joints():
    """The driver's per-joint loops (NQ = 2) against CasADi's evaluation of the same steps."""
    motion = motion_from_spec("boat")
    fast = simulate("afsmc", motion, 0.05, gimbal="pan-tilt", backend="compiled", log_every=10)
    slow = simulate("afsmc", motion, 0.05, gimbal="pan-tilt", backend="casadi", log_every=10)
    assert fast.metadata["backend"] == "compiled" and slow.metadata["backend"] == "casadi"
    # The same expression graph; only rounding may differ (test_simulate's BACKEND_RTOL).
    for name in ("q", "dq", "q_ref", "tau"):
        a, b = getattr(fast, name), getattr(slow, name)
        np.testing.assert_allclose(a, b, rtol=0, atol=1e-12 * np.abs(b).max(), err_msg=name)
    for key in ("tau_step_mean", "tau_step_ms", "tau_step_peak", "tau_step_tv"):
        np.testing.assert_allclose(fast.extras[key], slow.extras[key], rtol=1e-12, equal_nan=True)
