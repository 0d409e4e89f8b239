"""The closed loop: logged laws, adaptation, backends, RK4's order, divergence, output files."""
from __future__ import annotations

import dataclasses
import json

import numpy as np
import pytest
import reference_controllers as ref
import reference_gimbal as ref_gimbal

from isp_codegen import cli
from isp_codegen.analysis.stability import StepWarning
from isp_codegen.config import Config
from isp_codegen.errors import SimulationDiverged, UserError
from isp_codegen.loop import compiled, loops
from isp_codegen.loop import simulate as sim_module
from isp_codegen.loop.simulate import simulate
from isp_codegen.model import load
from isp_codegen.params import AfsmcParams, Gimbal, PidGains

#: The logged torque and the law recomputed from the logged e, de and states are
#: the same double-precision arithmetic in another order.
LAW_RTOL = 1e-9
#: Compiled C and CasADi's virtual machine run the same expression graph;
#: after thousands of steps only rounding differs.
BACKEND_RTOL = 1e-12


class Sinusoid:
    """Base rates p, q, r = A_i 2 pi f_i cos(2 pi f_i t): smooth, for the loop tests."""

    name = "test-sinusoid"
    end_time = None

    def __init__(self, amplitude=(0.087, 0.05, 0.035), frequency=(0.2, 0.15, 0.1)):
        self.a, self.omega = np.array(amplitude), 2 * np.pi * np.array(frequency)

    def rates(self, t):
        phase = np.outer(t, self.omega)
        return self.a * self.omega * np.cos(phase), -self.a * self.omega ** 2 * np.sin(phase)

    def describe(self):
        return {"name": self.name}


def config(**changes) -> Config:
    return dataclasses.replace(Config(), **changes)


def _rk4_step(accel, q, dq, t, tau, h):
    """One RK4 step of q'' = accel(q, dq, t, tau), the torque held over the step."""
    k1q, k1v = dq, accel(q, dq, t, tau)
    k2q, k2v = dq + h / 2 * k1v, accel(q + h / 2 * k1q, dq + h / 2 * k1v, t + h / 2, tau)
    k3q, k3v = dq + h / 2 * k2v, accel(q + h / 2 * k2q, dq + h / 2 * k2v, t + h / 2, tau)
    k4q, k4v = dq + h * k3v, accel(q + h * k3q, dq + h * k3v, t + h, tau)
    return (q + h / 6 * (k1q + 2 * k2q + 2 * k3q + k4q),
            dq + h / 6 * (k1v + 2 * k2v + 2 * k3v + k4v))


@pytest.mark.parametrize("controller", ["afsmc", "smc", "pid"])
def test_logged_torque_is_the_law_of_the_logged_errors_and_states(controller):
    cfg = Config()
    result = simulate(controller, Sinusoid(), 1.0, cfg, log_every=7)
    params = getattr(cfg, controller)
    for k in range(0, len(result.t), 5):
        e, de = result.e[k], result.de[k]
        if controller == "pid":
            expected = ref.pid_torque(e, de, result.states["integral"][k], params)
        else:
            expected = ref.sliding_mode_torque(e, de, result.states["sigma"][k],
                                               result.states["f"][k], params,
                                               fuzzy=controller == "afsmc")
        scale = max(np.linalg.norm(expected), 1e-12)
        np.testing.assert_allclose(result.tau[k], expected, rtol=0, atol=LAW_RTOL * scale)


#: sigma is integrated by RK4 with s at the stages; the check integrates the logged
#: s^2 by the trapezoid rule on the step grid, whose error is O(h^2 s'') ~ 1e-6 here
#: once the start-up transient (time constant a/I_Rx ~ 0.4 ms, a few steps) is over.
SIGMA_RTOL = 1e-4
TRANSIENT_S = 0.05


def test_sigma_grows_by_eta_times_the_integral_of_s_squared():
    cfg = Config()
    result = simulate("afsmc", Sinusoid(), 0.5, cfg, log_every=1)
    after = result.t >= TRANSIENT_S
    t, s2 = result.t[after], result.extras["s"][after] ** 2
    integral = np.sum(0.5 * (s2[1:] + s2[:-1]) * np.diff(t)[:, None], axis=0)
    growth = result.states["sigma"][after][-1] - result.states["sigma"][after][0]
    assert np.all(integral > 0)
    np.testing.assert_allclose(growth, cfg.afsmc.eta * integral, rtol=SIGMA_RTOL)


def test_sigma_leakage_bounds_sigma():
    leaky = dataclasses.replace(AfsmcParams(), sigma_leak=np.full(3, 50.0))
    base = simulate("afsmc", Sinusoid(), 0.5, Config(), log_every=50)
    damped = simulate("afsmc", Sinusoid(), 0.5, config(afsmc=leaky), log_every=50)
    assert np.all(damped.states["sigma"][-1] < base.states["sigma"][-1])


@pytest.mark.parametrize("controller", ["afsmc", "pid"])
def test_compiled_c_and_casadi_agree(controller):
    fast = simulate(controller, Sinusoid(), 0.2, Config(), backend="compiled", log_every=20)
    slow = simulate(controller, Sinusoid(), 0.2, Config(), backend="casadi", log_every=20)
    assert fast.metadata["backend"] == "compiled" and slow.metadata["backend"] == "casadi"
    for name in ("q", "dq", "q_ref", "tau"):
        a, b = getattr(fast, name), getattr(slow, name)
        np.testing.assert_allclose(a, b, rtol=0, atol=BACKEND_RTOL * np.abs(b).max())


def test_a_controller_name_built_at_run_time_flies_the_same_loop():
    """A name from the command line is not the interned literal: the loop must compare
    names by value (a PID loop built from "".join(...) takes PID gains)."""
    from isp_codegen.loop.closed_loop import ClosedLoop
    from isp_codegen.loop.run_spec import LoopOptions

    name = "".join(["p", "i", "d"])
    loop = ClosedLoop(name)
    p = loop.parameter_vector(Gimbal(), PidGains(), LoopOptions())
    np.testing.assert_array_equal(loop.params.split(p)["kd"], PidGains().kd)
    state = loop.initial_state(np.array([0.1, 0.2, 0.3]), PidGains())
    np.testing.assert_array_equal(loop.state.split(state)["integral"], np.zeros(3))


@pytest.mark.parametrize("controller, log_every", [("afsmc", 7), ("smc", 10)])
def test_a_run_in_chunks_is_the_run_in_one(monkeypatch, controller, log_every):
    """Runs longer than a chunk (CHUNK_STEPS) are flown chunk by chunk: chunks of a few
    dozen steps give the same run, bit for bit (times, sampling and the torque
    statistics carry over from chunk to chunk)."""
    whole = simulate(controller, Sinusoid(), 0.05, Config(), log_every=log_every)
    monkeypatch.setattr(sim_module, "CHUNK_STEPS", 60)
    parts = simulate(controller, Sinusoid(), 0.05, Config(), log_every=log_every)
    for name in ("t", "q", "dq", "q_ref", "tau", "w", "dw"):
        np.testing.assert_array_equal(getattr(parts, name), getattr(whole, name), name)
    for name, value in whole.extras.items():
        np.testing.assert_array_equal(parts.extras[name], value, name)


def test_progress_reports_simulated_seconds_after_each_chunk(monkeypatch):
    monkeypatch.setattr(sim_module, "CHUNK_STEPS", 100)
    calls = []
    simulate("pid", Sinusoid(), 0.035, Config(), log_every=10,
             progress=lambda done, total: calls.append((done, total)))
    np.testing.assert_allclose(calls, [(0.01, 0.035), (0.02, 0.035), (0.03, 0.035),
                                       (0.035, 0.035)], rtol=1e-12)


def test_a_divergence_names_at_most_six_states():
    """PID at 2 ms blows up every state at once: the message names six of them."""
    with pytest.raises(SimulationDiverged) as info:
        simulate("pid", Sinusoid(), 1.0, Config(), step=2e-3)
    named = str(info.value).split(": ", 1)[1].split(" became non-finite")[0]
    assert len(named.split(", ")) == 6 and named.startswith("q[roll]"), named


def test_layout_pack_refuses_a_block_of_the_wrong_size():
    from isp_codegen.loop.closed_loop import Block, Layout

    layout = Layout([Block("a", 3), Block("b", 1)])
    np.testing.assert_array_equal(layout.pack({"a": [1, 2, 3], "b": 4}), [1, 2, 3, 4])
    for wrong in ([1, 2], [1, 2, 3, 4]):
        with pytest.raises(ValueError, match=f"a needs 3 values, got {len(wrong)}"):
            layout.pack({"a": wrong, "b": 4})


def test_rk4_error_shrinks_at_fourth_order_without_coulomb_friction():
    """Halving h divides the error by 2^4 = 16 on a smooth loop (PID, no Coulomb)."""
    smooth = config(gimbal=Gimbal(coulomb=np.zeros(3)))
    steps = (1e-4, 5e-5, 2.5e-5)
    finals = []
    for h in steps:
        r = simulate("pid", Sinusoid(), 0.1, smooth, step=h, log_every=int(round(1e-3 / h)))
        finals.append(np.concatenate([r.q[-1], r.dq[-1]]))
    ratio = np.linalg.norm(finals[0] - finals[1]) / np.linalg.norm(finals[1] - finals[2])
    assert 12 < ratio < 20, ratio


def test_line_of_sight_reference_keeps_the_camera_still():
    result = simulate("pid", Sinusoid(), 1.0, Config(), log_every=100)
    kin = load("kinematics")
    for k in range(len(result.t)):
        w_roll = np.array(kin(q=result.q_ref[k], dq=result.dq_ref[k], w=result.w[k])["w_roll"])
        assert np.linalg.norm(w_roll) < 1e-12


def test_too_large_a_step_stops_with_a_clear_error():
    with pytest.warns(StepWarning), \
            pytest.raises(SimulationDiverged, match=r"diverged at t = .* smaller one"):
        simulate("pid", Sinusoid(), 1.0, Config(), step=2e-3)


def test_cli_reports_divergence_in_one_line(capsys, tmp_path):
    out = tmp_path / "run.npz"
    status = cli.main(["simulate", "--controller", "pid", "--motion", "sine", "--duration", "1",
                       "--step", "2e-3", "--out", str(out)])
    err = capsys.readouterr().err.strip().splitlines()
    assert status == 2
    assert len(err) == 1 or all(not line.startswith("Traceback") for line in err)
    assert err[-1].startswith("isp: error: the simulation diverged")
    assert not out.exists()


def test_bad_numbers_are_user_errors():
    for kwargs in ({"step": 0.0}, {"step": -1e-4}, {"step": float("nan")}, {"log_every": 0}):
        with pytest.raises(UserError):
            simulate("pid", Sinusoid(), 0.1, Config(), **kwargs)
    with pytest.raises(UserError, match="controller"):
        simulate("lqr", Sinusoid(), 0.1)
    with pytest.raises(UserError, match="duration"):
        simulate("pid", Sinusoid(), -1.0)


@pytest.mark.parametrize("suffix", [".npz", ".csv"])
def test_results_are_written_with_every_array(tmp_path, suffix):
    result = simulate("afsmc", Sinusoid(), 0.05, Config(), log_every=10)
    path = result.save(tmp_path / f"run{suffix}")
    if suffix == ".npz":
        data = np.load(path)
        for name in ("t", "q", "dq", "q_ref", "dq_ref", "e", "de", "tau", "w", "dw", "sigma", "f"):
            assert data[name].shape[0] == len(result.t), name
        assert data["f"].shape[1:] == (3, 3)
        meta = json.loads(str(data["metadata"]))
        assert meta["controller"] == "afsmc" and meta["step_s"] == 1e-4
    else:
        lines = path.read_text().splitlines()
        header = lines[0].split(",")
        assert header[:2] == ["t_s", "joint_angle_roll_rad"] and "f_yaw_yaw" in header
        assert {"base_rate_p_rad_s", "torque_roll_Nm", "sigma_roll_Nms_rad"} <= set(header)
        data = np.loadtxt(path, delimiter=",", skiprows=1, ndmin=2)   # numbers only below it
        every = int(round(0.01 / (result.t[1] - result.t[0])))         # 100 rows a second
        np.testing.assert_allclose(data[:, 0], result.t[::every])
        np.testing.assert_allclose(data[:, header.index("joint_angle_pitch_rad")],
                                   result.q[::every, 1], rtol=1e-7, atol=1e-15)
        side = json.loads(sim_module.sidecar_path(path).read_text())
        assert side["metadata"]["controller"] == "afsmc" and side["rows"] == len(data)
        assert [c["name"] for c in side["columns"]] == header
    written = sorted(p.name for p in tmp_path.iterdir())   # no temporary left
    assert written == sorted([path.name] + ([path.name + ".json"] if suffix == ".csv" else []))


def test_second_build_comes_from_the_cache(tmp_path, monkeypatch):
    monkeypatch.setenv("ISP_CODEGEN_CACHE", str(tmp_path))
    loop = loops.closed_loop("pid", "simplified")
    first = compiled.build(loop)
    second = compiled.build(loop)
    assert first.compiled and not second.compiled
    assert first.path == second.path and first.path.parent == tmp_path


def test_without_a_compiler_it_falls_back_to_casadi(monkeypatch):
    monkeypatch.setenv("CC", "no-such-compiler-here")
    monkeypatch.setattr(loops, "_BACKENDS", {})
    with pytest.warns(RuntimeWarning, match="falling back to CasADi"):
        result = simulate("pid", Sinusoid(), 0.01, Config())
    assert result.metadata["backend"] == "casadi"


def _rk4_replay_error(result, motion, accel, h, every=9):
    """Largest gap between each logged state and one RK4 step, of ``accel(q, dq, w, dw,
    tau)``, from the row before with its logged torque held (a sampled law at the step
    rate holds it over the step): (error in dq [rad/s], error in q [rad], scale of dq)."""
    def f(q, dq, t, tau):
        w, dw = motion.rates(np.array([t]))
        return accel(q, dq, w[0], dw[0], tau)

    err_dq = err_q = scale = 0.0
    for k in range(0, len(result.t) - 1, every):
        t, q, dq, tau = result.t[k], result.q[k], result.dq[k], result.tau[k]
        q_next, dq_next = _rk4_step(f, q, dq, t, tau, h)
        err_dq = max(err_dq, np.abs(result.dq[k + 1] - dq_next).max())
        err_q = max(err_q, np.abs(result.q[k + 1] - q_next).max())
        scale = max(scale, np.abs(dq_next).max())
    return err_dq, err_q, scale


#: The NumPy Newton-Euler model (tests/reference_gimbal.py) and the generated CasADi
#: agree to rounding; one RK4 step of 1e-4 s moves dq by h ddq ~ 1e-2 rad/s here, so
#: a wrong model shows as an error ~1e-4 of that, rounding as ~1e-15.
REPLAY_ATOL = 1e-12   # [rad/s] and [rad]
#: A roll gimbal twice as stiff about z as about y (still a rigid body:
#: I_Rz <= I_Rx + I_Ry): here the simplified (Eq. 12) and full plants differ.
UNEQUAL_ROLL = Gimbal().with_inertia(I_Rz=2 * Gimbal().inertia_of("I_Ry"))


def _reference_simplified(gimbal: Gimbal):
    """Eq. (12) as derive/simplified.py defines it, in NumPy: the mass matrix at
    I_Rz -> I_Ry (Assumption 1), the generalized torques of the gimbal itself."""
    assumed = gimbal.inertia.copy()
    assumed[2] = assumed[1]

    def accel(q, dq, w, dw, tau):
        rhs = ref_gimbal.generalized_torques(q, dq, w, dw, tau, gimbal.inertia, gimbal.viscous,
                                             gimbal.coulomb)
        return np.linalg.solve(ref_gimbal.mass_matrix(q, assumed), rhs)
    return accel


def _reference_full(gimbal: Gimbal, coulomb=None):
    coulomb = gimbal.coulomb if coulomb is None else coulomb
    return lambda q, dq, w, dw, tau: ref_gimbal.dynamics_full(q, dq, w, dw, tau, gimbal.inertia,
                                                              gimbal.viscous, coulomb)


def test_simplified_plant_flies_eq12_where_it_differs_from_the_full_one():
    """plant = "simplified" integrates Eq. (12), checked step by step against the NumPy
    model, on a gimbal where I_Ry != I_Rz (on the paper's, both plants are one function).
    Replaces a test that only read the plant's name back from the metadata."""
    motion = Sinusoid()
    result = simulate("smc", motion, 0.01, config(gimbal=UNEQUAL_ROLL), plant="simplified",
                      log_every=1)
    assert result.metadata["plant"] == "simplified"
    err_dq, err_q, scale = _rk4_replay_error(result, motion, _reference_simplified(UNEQUAL_ROLL),
                                             1e-4)
    assert err_dq < REPLAY_ATOL * max(scale, 1.0) and err_q < REPLAY_ATOL
    # The full plant's step is far from the logged one: the check can tell them apart.
    wrong, _, _ = _rk4_replay_error(result, motion, _reference_full(UNEQUAL_ROLL), 1e-4)
    assert wrong > 1e3 * REPLAY_ATOL * max(scale, 1.0)


def test_sampled_pid_holds_the_torque_of_each_sample():
    """At 2.5 kHz (every 4 steps) tau is the law at the sample, then held."""
    gains = PidGains()
    result = simulate("pid", Sinusoid(), 0.05, Config(), log_every=1, controller_rate=2500)
    held = result.tau.reshape(-1, 4, 3)[:-1] if len(result.t) % 4 == 0 else \
        result.tau[:len(result.t) // 4 * 4].reshape(-1, 4, 3)
    np.testing.assert_array_equal(held, np.repeat(held[:, :1], 4, axis=1))
    sample_time = 4 * 1e-4
    for k in range(0, len(result.t), 4):
        e, de = result.e[k], result.de[k]
        # The logged integral is already advanced by forward Euler over the period.
        integral_before = result.states["integral"][k] - sample_time * e
        expected = ref.pid_torque(e, de, integral_before, gains)
        np.testing.assert_allclose(result.tau[k], expected, rtol=0,
                                   atol=LAW_RTOL * max(np.linalg.norm(expected), 1e-12))


#: A 10 kHz zero-order hold delays the torque by half a period (50 us); against
#: a base motion of 0.1-0.2 Hz that moves the tracking error by a few percent.
ZOH_10KHZ_SHARE = 0.05


def test_fast_sampling_approaches_the_continuous_controller():
    continuous = simulate("afsmc", Sinusoid(), 0.5, Config(), log_every=100)
    sampled = simulate("afsmc", Sinusoid(), 0.5, Config(), log_every=100, controller_rate=10000)
    scale = np.abs(continuous.e).max()
    np.testing.assert_allclose(sampled.e, continuous.e, rtol=0, atol=ZOH_10KHZ_SHARE * scale)


def test_too_slow_a_controller_is_reported_as_such():
    with pytest.warns(StepWarning), \
            pytest.raises(SimulationDiverged, match="raise the controller rate"):
        simulate("pid", Sinusoid(), 0.5, Config(), controller_rate=1000)
    with pytest.raises(UserError, match="whole number of steps"):
        simulate("pid", Sinusoid(), 0.1, Config(), controller_rate=3000)


def test_torque_limit_per_axis_from_the_config():
    """Every logged torque is the PID law of the logged errors clipped to its own axis's
    limit; limits differ per axis so that one applied in [yaw, pitch, roll] order shows."""
    limit = np.array([0.005, np.inf, 0.003])
    limited = dataclasses.replace(Config().simulation, torque_limit=limit)
    cfg = config(simulation=limited)
    result = simulate("pid", Sinusoid(), 0.3, cfg, log_every=10)
    peak = np.abs(result.tau).max(axis=0)
    assert peak[0] == pytest.approx(0.005) and peak[2] == pytest.approx(0.003)  # both saturate
    assert peak[1] > 0.005  # pitch left unlimited
    clipped = 0
    for k in range(len(result.t)):
        law = ref.pid_torque(result.e[k], result.de[k], result.states["integral"][k], cfg.pid)
        expected = np.clip(law, -limit, limit)
        clipped += int(np.any(expected != law))
        np.testing.assert_allclose(result.tau[k], expected, rtol=0,
                                   atol=LAW_RTOL * max(np.linalg.norm(law), 1e-12))
    assert clipped > len(result.t) // 4   # the limits act on much of the run


#: Smoothing speed of the friction test [rad/s]: of the order of the joint rates the
#: sinusoid leaves, so that tanh(dq / eps) is neither sign(dq) nor linear.
SMOOTHING = 0.02


def test_smooth_friction_is_f_tanh_of_dq_over_eps():
    """friction_smoothing = eps > 0 flies -F tanh(dq / eps) in place of -F sign(dq),
    checked step by step against the NumPy model with a Coulomb torque of each sign added
    by hand (different F per axis). Replaces a check of the setting in the metadata."""
    gimbal = dataclasses.replace(UNEQUAL_ROLL, coulomb=np.array([0.03, 0.01, 0.02]))
    smooth = dataclasses.replace(Config().simulation, friction_smoothing=SMOOTHING)
    motion = Sinusoid()
    result = simulate("smc", motion, 0.01, config(gimbal=gimbal, simulation=smooth), log_every=1)
    assert result.metadata["options"]["friction_smoothing"] == SMOOTHING
    full = _reference_full(gimbal, coulomb=np.zeros(3))

    def smoothed(sign):
        return lambda q, dq, w, dw, tau: full(
            q, dq, w, dw, tau + sign * gimbal.coulomb * np.tanh(dq / SMOOTHING))

    err_dq, err_q, scale = _rk4_replay_error(result, motion, smoothed(-1.0), 1e-4)
    assert err_dq < REPLAY_ATOL * max(scale, 1.0) and err_q < REPLAY_ATOL
    for wrong_model in (smoothed(+1.0), _reference_full(gimbal)):   # sign flipped; unsmoothed
        wrong, _, _ = _rk4_replay_error(result, motion, wrong_model, 1e-4)
        assert wrong > 1e3 * REPLAY_ATOL * max(scale, 1.0)


def test_smc_logged_torque_is_the_torque_the_plant_integrates():
    """smc is sampled (held over each step): one RK4 step of the generated plant with
    the logged torque held reproduces the next logged state."""
    motion, h = Sinusoid(), 1e-4
    result = simulate("smc", motion, 0.01, Config(), log_every=1)
    assert result.metadata["controller_rate_hz"] == pytest.approx(1 / h)
    dynamics, gimbal = load("dynamics_full"), Gimbal()

    def accel(q, dq, t, tau):
        w, dw = motion.rates(np.array([t]))
        return np.array(dynamics(q, dq, w[0], dw[0], tau, gimbal.inertia, gimbal.viscous,
                                 gimbal.coulomb)).ravel()

    for k in range(0, len(result.t) - 1, 9):
        t, q, dq, tau = result.t[k], result.q[k], result.dq[k], result.tau[k]
        q_next, dq_next = _rk4_step(accel, q, dq, t, tau, h)
        np.testing.assert_allclose(result.dq[k + 1], dq_next, rtol=0,
                                   atol=BACKEND_RTOL * max(np.abs(dq_next).max(), 1.0))
        np.testing.assert_allclose(result.q[k + 1], q_next, rtol=0, atol=1e-15)


def test_torque_statistics_cover_every_step_not_only_the_logged_ones():
    """smc chatters at the step rate: a log every 10th step would alias it; the
    per-interval statistics agree with the full-rate torque."""
    full = simulate("smc", Sinusoid(), 0.05, Config(), log_every=1)
    decimated = simulate("smc", Sinusoid(), 0.05, Config(), log_every=10)
    tau = full.tau[:-1]  # the torque held over each step
    np.testing.assert_allclose(full.extras["tau_step_mean"][:-1], tau, rtol=0, atol=1e-15)
    blocks = tau.reshape(-1, 10, 3)
    x = decimated.extras
    np.testing.assert_allclose(x["tau_step_mean"][:-1], blocks.mean(axis=1), atol=1e-14)
    np.testing.assert_allclose(x["tau_step_ms"][:-1], (blocks ** 2).mean(axis=1), rtol=1e-12)
    np.testing.assert_allclose(x["tau_step_peak"][:-1], np.abs(blocks).max(axis=1), atol=1e-15)
    np.testing.assert_allclose(np.nansum(x["tau_step_tv"], axis=0),
                               np.abs(np.diff(tau, axis=0)).sum(axis=0), rtol=1e-12)
    assert np.all(np.isnan(x["tau_step_mean"][-1]))


def test_torque_statistics_agree_between_backends():
    fast = simulate("afsmc", Sinusoid(), 0.05, Config(), backend="compiled", log_every=25)
    slow = simulate("afsmc", Sinusoid(), 0.05, Config(), backend="casadi", log_every=25)
    for name in ("tau_step_mean", "tau_step_ms", "tau_step_peak", "tau_step_tv"):
        a, b = fast.extras[name][:-1], slow.extras[name][:-1]
        np.testing.assert_allclose(a, b, rtol=0, atol=BACKEND_RTOL * np.abs(b).max())


# --- what a divergence and the re-logged statistics say ----------------------------------

def test_the_suggested_step_is_the_largest_1_2_5_at_or_below():
    """The advice rounds a stable step down to 1, 2 or 5 times a power of ten."""
    cases = {3.1e-4: 2e-4, 5e-4: 5e-4, 9.99e-5: 5e-5, 1e-3: 1e-3, 2.9e-2: 2e-2, 7.0: 5.0}
    for x, nice in cases.items():
        assert sim_module._nice_below(x) == pytest.approx(nice, rel=1e-12), x


def test_afsmcs_divergence_advice_counts_the_fuzzy_slope():
    """afsmc at 1 ms blows up in its first chunk, so the advice reads the initial state: the
    gain on s is a + sigma0 + f0_ii dPhi/ds, the fuzzy output's slope between its middle
    breakpoints (Table 3), and the time is the failing step's."""
    import re
    params = AfsmcParams()
    with pytest.warns(StepWarning), pytest.raises(SimulationDiverged) as info:
        simulate("afsmc", Sinusoid(), 1.0, Config(), step=1e-3)
    message = str(info.value)
    t, step = re.search(r"at t = (\S+) s \(step (\d+)\)", message).groups()
    assert float(t) == pytest.approx(int(step) * 1e-3, rel=1e-9)
    bp, out = np.asarray(params.breakpoints), np.asarray(params.outputs)
    gain = params.a + params.sigma0 + np.diag(params.f0) * (out[:, 3] - out[:, 2]) / (bp[:, 4] - bp[:, 3])
    inertia = np.array(load("mass_matrix")(q=np.zeros(3), inertia=Config().gimbal.inertia)["M"]).diagonal()
    k = int(np.argmax(gain / inertia))
    said = float(re.search(r"f dPhi/ds = (\S+) N m s/rad on (\w+)", message).group(1))
    assert said == pytest.approx(gain[k], rel=5e-3)   # printed to three digits
    assert f"on {('roll', 'pitch', 'yaw')[k]} over" in message
    assert gain[k] > params.a[k] + params.sigma0[k] + 1.0   # the slope is most of it


def test_relogged_torque_statistics_over_a_group_with_a_missing_row():
    """Re-aggregating every 3 rows: the last row of a run has no interval after it (NaN),
    and the last group is short; means average only the rows that have one."""
    stat = np.array([[1.0, -2.0], [3.0, 4.0], [5.0, 0.5], [7.0, 1.0], [np.nan, np.nan]])
    mean = sim_module._aggregate(stat, 3, "tau_step_mean")
    np.testing.assert_allclose(mean, [[3.0, 2.5 / 3], [7.0, 1.0]], rtol=1e-15)
    total_variation = sim_module._aggregate(stat, 3, "tau_step_tv")
    np.testing.assert_allclose(total_variation, [[9.0, 2.5], [7.0, 1.0]], rtol=1e-15)
    peak = sim_module._aggregate(stat, 3, "tau_step_peak")
    np.testing.assert_allclose(peak, [[5.0, 4.0], [7.0, 1.0]], rtol=1e-15)
    alone = sim_module._aggregate(stat[3:], 2, "tau_step_mean")
    np.testing.assert_allclose(alone, [[7.0, 1.0]])


def test_a_gimbal_starts_on_its_own_line_of_sight_rates():
    """Started on the reference, a gimbal other than the paper's takes its own los_rates at
    q0 and the base motion at t = 0 (its joint order is not the paper's)."""
    from isp_codegen.gimbal.gimbal_model import gimbal_model
    from isp_codegen.motion import SineMotion
    motion = SineMotion(dataclasses.replace(Config().motion.sine,
                                            phase_deg=np.array([30.0, 60.0, 90.0])))
    result = simulate("pid", motion, 0.01, gimbal="yaw-roll-pitch", log_every=1)
    w, dw = motion.rates(np.zeros(1))
    own = gimbal_model("yaw-roll-pitch").function("los_rates")
    expected = np.array(own(q=result.q[0], w=w[0], dw=dw[0])["dq"]).ravel()
    np.testing.assert_allclose(result.dq[0], expected, rtol=1e-12, atol=1e-15)
    papers = np.array(load("los_rates")(q=result.q[0], w=w[0], dw=dw[0])["dq"]).ravel()
    assert np.max(np.abs(papers - expected)) > 1e-3 * np.max(np.abs(expected))

#: The command line and the library fly the same loop with the same settings: the
#: figures printed as JSON (shortest round-trip repr) are the library's to rounding.
CLI_RTOL = 1e-12
#: Each flag below moves some joint's MAE by more than this share of the default run's
#: (the plant by the least, 7e-4 over 0.2 s): a flag read but left out of the run would
#: leave them equal to the last bit.
FLAG_EFFECT_SHARE = 1e-4
#: A gimbal file's worth of [gimbal] in which I_Ry != I_Rz, where Eq. (12) and the full
#: plant differ (on the paper's gimbal they are one function).
_UNEQUAL_TOML = ("[gimbal]\ninertia = [" + ", ".join(repr(float(v)) for v in UNEQUAL_ROLL.inertia)
                 + "]\n")


def _cli_figures(capsys, args: list[str]) -> dict:
    status = cli.main(["simulate", "--controller", "afsmc", "--motion", "sine", "--json", *args])
    assert status == 0
    return json.loads(capsys.readouterr().out)["metrics"]


def _library_figures(cfg: Config, skip: float = 0.0, **overrides) -> dict:
    from isp_codegen.motion import motion_from_spec
    from isp_codegen.results.metrics import compute_metrics

    result = simulate("afsmc", motion_from_spec("sine", cfg), 0.2, cfg, **overrides)
    return compute_metrics(result, skip=skip, hf_cutoff=cfg.metrics.hf_cutoff)


@pytest.mark.parametrize("flag, value, setting, toml", [
    ("--plant", "simplified", {"plant": "simplified"}, 'plant = "simplified"'),
    ("--controller-rate", "10000", {"controller_rate": 10000.0}, "controller_rate = 10000.0"),
    ("--step", "1.25e-4", {"step": 1.25e-4}, "step = 1.25e-4"),
    ("--log-every", "3", {"log_every": 3}, "log_every = 3"),
    ("--skip", "0.05", {"skip": 0.05}, None),
])
def test_each_simulate_flag_and_its_config_key_reach_the_run(flag, value, setting, toml,
                                                             tmp_path, capsys):
    """`isp simulate FLAG VALUE` and the config key it overrides give the figures of the
    library run with that setting, which differ from the default run's. Catches a flag
    parsed but not passed on (or passed to the wrong setting), and a key the command
    reads but the run ignores (the plant on a gimbal where the two plants differ)."""
    from isp_codegen.config import load_config

    base = tmp_path / "base.toml"
    base.write_text(_UNEQUAL_TOML)
    cfg = load_config(base)
    skip = setting.get("skip", 0.0)
    overrides = {k: v for k, v in setting.items() if k != "skip"}
    expected = _library_figures(cfg, skip=skip, **overrides)
    default = _library_figures(cfg)
    runs = [_cli_figures(capsys, ["--config", str(base), "--duration", "0.2", flag, value])]
    if toml is not None:
        keyed = tmp_path / "keyed.toml"
        keyed.write_text(_UNEQUAL_TOML + f"[simulation]\n{toml}\n")
        runs.append(_cli_figures(capsys, ["--config", str(keyed), "--duration", "0.2"]))
    for figures in runs:
        for name in ("mae", "max_abs", "torque_rms"):
            got = [figures[name][a] for a in ("roll", "pitch", "yaw")]
            want = [expected[name][a] for a in ("roll", "pitch", "yaw")]
            np.testing.assert_allclose(got, want, rtol=CLI_RTOL)
    moved = max(abs(expected["mae"][a] - default["mae"][a]) / default["mae"][a]
                for a in ("roll", "pitch", "yaw"))
    assert moved > FLAG_EFFECT_SHARE, f"{flag} does not change the run"


#: Every key of [pid], [afsmc] and [smc] away from its default, unequal per axis, gamma and
#: f0 not symmetric, breakpoints and outputs unlike the paper's: a key the loop ignores, a
#: per-axis vector flown in another axis order or a matrix transposed changes the run.
_LAW_TOML = """[pid]
kp = [5.0, 7.0, 9.0]
ki = [15.0, 4.0, 25.0]
kd = [1.5, 2.5, 2.2]

[afsmc]
c = [12.0, 25.0, 8.0]
a = [0.8, 2.5, 1.2]
gamma = [[8.0, 3.0, 1.0], [0.5, 12.0, 2.0], [4.0, 0.2, 9.0]]
eta = [14.0, 20.0, 11.0]
breakpoints = [[-0.4, -0.25, -0.1, 0.0, 0.12, 0.2, 0.6],
               [-1.2, -0.7, -0.4, 0.05, 0.5, 0.8, 1.1],
               [-6.0, -2.5, -1.2, 0.0, 0.9, 3.5, 8.0]]
outputs = [[-1.2, -0.4, 0.05, 0.6, 0.9], [-2.5, -1.0, 0.0, 1.2, 3.5],
           [-0.8, -0.6, -0.1, 0.4, 1.3]]
sigma_leak = [3.0, 1.0, 6.0]
f0 = [[1.1, 0.2, -0.1], [0.05, 0.9, 0.3], [-0.2, 0.1, 1.2]]
sigma0 = [0.02, 0.05, 0.01]

[smc]
c = [9.0, 28.0, 11.0]
a = [1.1, 2.8, 0.9]
gamma = [[2.0, 1.0, 0.0], [0.0, 3.0, 0.5], [1.5, 0.0, 2.5]]
eta = [5.0, 2.0, 8.0]
outputs = [[-1.0, -0.5, 0.0, 0.5, 0.7], [-3.0, -1.5, 0.0, 1.5, 2.2],
           [-1.0, -0.5, 0.0, 0.5, 1.4]]
sigma_leak = [0.5, 2.0, 1.0]
f0 = [[0.9, -0.1, 0.2], [0.1, 1.1, 0.0], [0.3, -0.2, 1.05]]
sigma0 = [0.03, 0.01, 0.04]
"""
#: The adaptive states' increments over the run against the trapezoid rule on the
#: logged s and u_f at every step (RK4 takes them at its stages): O(h^2) relative once
#: the start-up transient is over, as for SIGMA_RTOL.
ADAPTATION_RTOL = 1e-3


@pytest.mark.parametrize("controller", ["pid", "afsmc", "smc"])
def test_every_controller_key_of_the_config_file_reaches_the_loop(controller, tmp_path):
    """With every key of the controller's section changed (asymmetric gamma and f0,
    unequal per-axis values), read from a TOML file: the adaptive states start at f0 and
    sigma0, every logged torque is the law of the logged errors with those parameters,
    and f and sigma grow as df_ij/dt = gamma_ij s_i u_f,j and dsigma_i/dt = eta_i s_i^2 -
    sigma_leak_i sigma_i (afsmc: integrated over the run; smc, sampled at 1/step: one
    forward Euler step per row, undone to give the states its torque used). The paper's
    values, with symmetric gamma and f0 and smc's adaptation off, could not show a
    transposed gamma, a per-axis vector in another order or a key left at its default."""
    from isp_codegen.config import load_config

    path = tmp_path / "laws.toml"
    path.write_text(_LAW_TOML)
    cfg = load_config(path)
    params = getattr(cfg, controller)
    result = simulate(controller, Sinusoid(), 0.2, cfg, log_every=1)
    states = {name: value.copy() for name, value in result.states.items()}
    if controller == "smc":
        # smc is sampled at 1/step: its logged states are already advanced by forward
        # Euler over the step from those its torque used, with u_f = Phi_PB sign(s).
        h, s = result.metadata["step_s"], result.extras["s"]
        u = params.outputs[:, -1] * np.sign(s)
        np.testing.assert_array_equal(result.extras["u_f"], u)
        states["f"] -= h * params.gamma * s[:, :, None] * u[:, None, :]
        states["sigma"] = (states["sigma"] - h * params.eta * s ** 2) / (1 - h * params.sigma_leak)
    for k in range(0, len(result.t), 97):
        e, de = result.e[k], result.de[k]
        if controller == "pid":
            expected = ref.pid_torque(e, de, states["integral"][k], params)
        else:
            expected = ref.sliding_mode_torque(e, de, states["sigma"][k], states["f"][k],
                                               params, fuzzy=controller == "afsmc")
        np.testing.assert_allclose(result.tau[k], expected, rtol=0,
                                   atol=LAW_RTOL * max(np.linalg.norm(expected), 1e-12))
    if controller == "pid":
        return
    np.testing.assert_allclose(states["f"][0], params.f0, rtol=0, atol=1e-15)
    np.testing.assert_allclose(states["sigma"][0], params.sigma0, rtol=0, atol=1e-15)
    if controller == "smc":
        return
    after = result.t >= TRANSIENT_S
    t, s, u = result.t[after], result.extras["s"][after], result.extras["u_f"][after]
    sigma, f = result.states["sigma"][after], result.states["f"][after]
    dt = np.diff(t)

    def trapezoid(rate):
        return np.sum(0.5 * (rate[1:] + rate[:-1]) * dt.reshape(-1, *([1] * (rate.ndim - 1))),
                      axis=0)

    df = trapezoid(params.gamma * s[:, :, None] * u[:, None, :])
    np.testing.assert_allclose(f[-1] - f[0], df, rtol=ADAPTATION_RTOL,
                               atol=ADAPTATION_RTOL * np.abs(df).max())
    dsigma = trapezoid(params.eta * s ** 2 - params.sigma_leak * sigma)
    np.testing.assert_allclose(sigma[-1] - sigma[0], dsigma, rtol=ADAPTATION_RTOL,
                               atol=ADAPTATION_RTOL * np.abs(dsigma).max())


@pytest.mark.parametrize("start", ["reference", "rest"])
def test_start_puts_the_joint_rates_on_the_reference_or_at_rest(start, tmp_path):
    """[simulation] start (read from a file): "reference" starts the joints at the rates
    that hold the camera still, at q = 0 on this rates-only motion dq = -w(0) = -A 2 pi f
    per axis (unequal); "rest" at dq = 0, which leaves a start-up error rate de = w(0).
    Catches the key read but ignored (no test showed its effect) and the two cases
    exchanged."""
    from isp_codegen.config import load_config

    path = tmp_path / "start.toml"
    path.write_text(f'[simulation]\nstart = "{start}"\n')
    motion = Sinusoid()
    result = simulate("pid", motion, 0.01, load_config(path), log_every=1)
    w0 = motion.a * motion.omega                      # p, q, r at t = 0 [rad/s]
    np.testing.assert_array_equal(result.q[0], 0.0)
    np.testing.assert_allclose(result.dq_ref[0], -w0, rtol=1e-12)
    expected = -w0 if start == "reference" else np.zeros(3)
    np.testing.assert_allclose(result.dq[0], expected, rtol=1e-12, atol=0)
    np.testing.assert_allclose(result.de[0], expected + w0, rtol=1e-12, atol=1e-15)


def test_simulate_measures_with_the_configs_metrics_section(tmp_path, capsys):
    """`isp simulate` with [metrics] skip = 0.05 and hf_cutoff = 50 Hz in its config gives
    the figures compute_metrics gives with them (the HF share moves with the cutoff), and
    its health takes the same cutoff. Catches the section read by compare but ignored
    by simulate."""
    from isp_codegen.config import load_config
    from isp_codegen.motion import motion_from_spec
    from isp_codegen.results.metrics import compute_metrics

    path = tmp_path / "metrics.toml"
    path.write_text("[metrics]\nskip = 0.05\nhf_cutoff = 50.0\n")
    status = cli.main(["simulate", "--controller", "pid", "--motion", "sine", "--duration",
                       "0.3", "--config", str(path), "--json"])
    assert status == 0
    summary = json.loads(capsys.readouterr().out)
    from isp_codegen.gimbal.gimbal_model import gimbal_model

    cfg = load_config(path)
    paper = gimbal_model("paper")   # the preset simulate flies by default
    result = simulate("pid", motion_from_spec("sine", cfg), 0.3, cfg, gimbal=paper)
    expected = compute_metrics(result, skip=0.05, hf_cutoff=50.0, gimbal=paper)
    default = compute_metrics(result)
    for key in ("mae", "torque_hf_share"):
        for axis in ("roll", "pitch", "yaw"):
            assert summary["metrics"][key][axis] == pytest.approx(expected[key][axis],
                                                                  rel=CLI_RTOL)
    assert summary["metrics"]["torque_hf_share"]["roll"] != pytest.approx(
        default["torque_hf_share"]["roll"], rel=1e-3)
    assert summary["health"]["thresholds"]["hf_cutoff_hz"] == 50.0


@pytest.mark.parametrize("command", [["simulate", "--controller", "pid"], ["compare"]])
def test_without_duration_the_run_lasts_the_configs_duration(command, tmp_path, capsys):
    """[simulation] duration = 0.15 s is the run's length when --duration is not given:
    0.15 s of 1 kHz log from t = 0 is 151 samples. Catches the key ignored (60 s would
    run for minutes) or read by one command only."""
    path = tmp_path / "short.toml"
    path.write_text("[simulation]\nduration = 0.15\n")
    assert cli.main([*command, "--motion", "sine", "--config", str(path), "--json"]) == 0
    payload = json.loads(capsys.readouterr().out)
    assert payload["duration_s"] == 0.15
    figures = payload["metrics"] if command[0] == "simulate" else payload["controllers"]["pid"]
    assert figures["samples"] == 151


def test_the_carried_torque_must_be_a_float64_vector_the_driver_can_update():
    """tau_prev is written by the C driver in place: a copy would lose the last torque
    between chunks, and any other dtype, shape or stride would be read as garbage."""
    n = 3
    good = np.zeros(n)
    assert compiled._tau_prev(good, n) is good
    assert np.all(np.isnan(compiled._tau_prev(None, n))) and compiled._tau_prev(None, n).shape == (n,)
    bad = [np.zeros(n, dtype=np.float32), np.zeros(2 * n)[::2], np.zeros((1, n)), np.zeros(n + 1),
           [0.0, 0.0, 0.0]]
    for value in bad:
        with pytest.raises(TypeError, match="float64 array of shape"):
            compiled._tau_prev(value, n)


def test_the_text_table_pads_short_joint_names_to_five_columns(capsys):
    """`isp simulate` on the pan-tilt preset, whose joints tilt and pan are shorter than
    five letters: each joint's line is its name padded to five columns, two spaces, then
    the JSON's figures, as exactly these lines. Catches the five-column minimum width
    lowered to the names' length (the line would read ``tilt  MAE``)."""
    args = ["simulate", "--gimbal", "pan-tilt", "--controller", "pid", "--motion", "sine",
            "--duration", "0.05"]
    assert cli.main([*args, "--json"]) == 0
    figures = json.loads(capsys.readouterr().out)["metrics"]
    assert cli.main(args) == 0
    lines = capsys.readouterr().out.splitlines()

    def row(padded: str, joint: str) -> str:
        return (f"  {padded}  MAE {figures['mae'][joint]:.3e} rad   max |e| "
                f"{figures['max_abs'][joint]:.3e} rad   torque rms "
                f"{figures['torque_rms'][joint]:.3e} N m")

    assert lines[1:3] == [row("tilt ", "tilt"), row("pan  ", "pan")]


def test_the_compiled_driver_refuses_knots_whose_times_do_not_match_their_rows():
    """The C driver indexes the knots' times and rows together: a time vector one short of
    the rows, or rows of the wrong width, would be read past their end."""
    from isp_codegen.motion.knots import KNOT_SIZE, Knots
    runner = loops.backend_for("pid", "full", backend="compiled")
    x0 = np.zeros(runner.loop.state.size)
    p = np.zeros(runner.loop.params.size)
    good = np.zeros((4, KNOT_SIZE))
    cases = [Knots(np.arange(3) * 1e-3, good),                         # one time short
             Knots(np.arange(4) * 1e-3, np.zeros((4, KNOT_SIZE - 1))),  # a column short
             Knots(np.arange(1) * 1e-3, np.zeros((1, KNOT_SIZE)))]      # one knot only
    for knots in cases:
        with pytest.raises(ValueError, match="knots must be"):
            runner.run(x0, knots, 1e-4, p, 10, 1, 0)
