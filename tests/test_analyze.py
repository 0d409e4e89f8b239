"""`isp analyze`: the linearized loop's poles predict RK4's divergence; margins, gains, bad input."""
from __future__ import annotations

import cmath
import json
import math
import warnings

import numpy as np
import pytest

from isp_codegen import cli
from isp_codegen.analysis.equivalent import equivalent_gains, fuzzy_linear_region
from isp_codegen.analysis.linearize import linearize, linearize_config, run_spec
from isp_codegen.analysis.margins import joint_margins
from isp_codegen.analysis.rk4 import (
    RK4_REAL_LIMIT,
    boundary_radius,
    max_stable_rk4_step,
    rk4_amplification,
)
from isp_codegen.analysis.stability import StepWarning
from isp_codegen.config import Config, config_from_dict
from isp_codegen.errors import SimulationDiverged
from isp_codegen.gimbal.gimbal_file import PRESET_DIR
from isp_codegen.gimbal.gimbal_model import gimbal_model
from isp_codegen.loop.simulate import simulate
from isp_codegen.motion import motion_from_spec
from isp_codegen.params import AXES

#: Each side of the predicted limit is flown this far from it (relative). Without
#: Coulomb friction the loop diverges within 1% above the limit and runs within
#: 1% below (measured); 3% keeps the test clear of rounding in the bisection.
SIDE = 0.03
#: Long enough for a mode with |R| = 1.03^4 - 1 per step to grow from rounding
#: (1e-16) to overflow: a few thousand steps.
DIVERGE_DURATION = 3.0
#: Margins from a frequency grid agree with python-control's to the grid's
#: resolution (2e4 points over 7 decades: 8e-4 relative per point).
GRID_RTOL = 2e-3
#: Jacobian entries against the gains worked by hand: rounding only.
GAIN_RTOL = 1e-12
#: afsmc against a PD with its equivalent gains, MAE per axis over 5 s of the sine
#: motion: the adaptation (sigma and f move by under 1%) is the difference;
#: measured 0.13% at most (yaw, where sigma grows most).
EQUIVALENT_PD_RTOL = 0.01


def _frequency_response(system, omega: np.ndarray) -> np.ndarray:
    """C (j omega - A)^-1 B + D of a SISO state-space model: one batched solve."""
    a, b, c, d = (np.asarray(m) for m in (system.A, system.B, system.C, system.D))
    shifted = 1j * omega[:, None, None] * np.eye(len(a)) - a
    x = np.linalg.solve(shifted, np.broadcast_to(b, (len(omega), *b.shape)))
    return (c @ x).reshape(len(omega)) + d.item()


def _analyze_json(capsys, *args) -> dict:
    assert cli.main(["analyze", "--json", *args]) == 0
    return json.loads(capsys.readouterr().out)


@pytest.fixture(scope="module")
def frictionless() -> Config:
    return config_from_dict({"gimbal": {"coulomb": [0.0, 0.0, 0.0]}})


def test_rk4_stability_boundary():
    assert boundary_radius(math.pi) == pytest.approx(RK4_REAL_LIMIT, rel=1e-12)
    assert abs(rk4_amplification(-RK4_REAL_LIMIT)) == pytest.approx(1.0, abs=1e-12)
    # On the imaginary axis the region reaches 2 sqrt(2).
    assert boundary_radius(math.pi / 2) == pytest.approx(2 * math.sqrt(2), rel=1e-9)
    for angle in (0.6 * math.pi, 0.75 * math.pi, 0.9 * math.pi):
        r = boundary_radius(angle)
        z = r * cmath.exp(1j * angle)
        assert abs(rk4_amplification(z)) == pytest.approx(1.0, abs=1e-10)
        assert abs(rk4_amplification(0.99 * z)) < 1.0
    step, pole = max_stable_rk4_step(np.array([-100.0, -1000.0, 0.0]))
    assert pole == -1000.0 and step == pytest.approx(RK4_REAL_LIMIT / 1000.0)


def test_analyze_json_has_the_contract_keys(capsys):
    payload = _analyze_json(capsys)
    assert set(payload["controllers"]) == {"afsmc", "pid", "smc"}
    for c in payload["controllers"].values():
        assert all(len(p) == 2 for p in c["poles"])
        moduli = [abs(complex(*p)) for p in c["poles"]]
        assert c["fastest_pole_rad_s"] == pytest.approx(max(moduli))
        assert c["max_stable_rk4_step_s"] > 0
        for joint in AXES:
            assert {"gain_db", "phase_deg", "crossover_hz"} <= set(c["margins"][joint])


@pytest.mark.parametrize("controller", ["afsmc", "pid", "smc"])
def test_the_predicted_limit_separates_stable_from_diverging_runs(controller, frictionless,
                                                                   tmp_path, capsys):
    """Fly just below and just above the limit `isp analyze` predicts (no Coulomb friction)."""
    path = tmp_path / "frictionless.toml"
    path.write_text("[gimbal]\ncoulomb = [0.0, 0.0, 0.0]\n")
    analysis = _analyze_json(capsys, "--controller", controller, "--config", str(path))
    limit = analysis["controllers"][controller]["flown_limit_s"]
    motion = motion_from_spec("sine", frictionless)
    with warnings.catch_warnings():
        warnings.simplefilter("error", StepWarning)  # below the limit: no warning either
        run = simulate(controller, motion, DIVERGE_DURATION, frictionless,
                       step=limit * (1 - SIDE), log_every=100)
    assert np.all(np.isfinite(run.q))
    with pytest.warns(StepWarning, match="above the stable limit"):
        with pytest.raises(SimulationDiverged):
            simulate(controller, motion, DIVERGE_DURATION, frictionless,
                     step=limit * (1 + SIDE), log_every=100)


def test_afsmc_limit_is_the_fuzzy_pd_on_the_roll_inertia():
    """The fastest pole is -(a + f k)/I_Rx (plus viscous): what explains 2e-4 s diverging."""
    config = Config()
    linear = linearize_config("afsmc", config)
    fastest = linear.poles[0]
    kd = 1.0 + 5.0 + 0.01            # a + slope of u_f (0.5 N m per 0.1 rad/s) + D_R
    assert fastest.real == pytest.approx(-kd / config.gimbal.inertia[0], rel=1e-2)
    step, _ = max_stable_rk4_step(linear.poles)
    assert 1e-4 < step < 2e-4


@pytest.mark.parametrize("controller", ["afsmc", "pid", "smc"])
def test_margins_are_python_controls_on_the_same_model(controller, capsys):
    import control

    config = Config()
    payload = _analyze_json(capsys, "--controller", controller)["controllers"][controller]
    linear = linearize_config(controller, config)
    omega = np.logspace(-2, 5, 20_000) * 2 * np.pi
    for k, joint in enumerate(linear.joints):
        loop = linear.loop_gain(k)
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", RuntimeWarning)
            gm, pm, _, _, wgc, _ = control.stability_margins(loop)
        ours = payload["margins"][joint]
        assert ours == joint_margins(linear, k)
        assert ours["phase_deg"] == pytest.approx(pm, rel=1e-12)
        assert ours["crossover_hz"] == pytest.approx(wgc / (2 * np.pi), rel=1e-12)
        if math.isfinite(gm):
            assert ours["gain_db"] == pytest.approx(20 * math.log10(gm), rel=1e-12)
        else:
            assert ours["gain_db"] is None
        # The same figures from the frequency response on a grid (independent of
        # python-control's polynomial method).
        response = _frequency_response(loop, omega)
        cross = int(np.argmin(np.abs(np.log(np.abs(response)))))
        assert omega[cross] / (2 * np.pi) == pytest.approx(ours["crossover_hz"], rel=GRID_RTOL)
        phase = 180 + np.degrees(np.angle(response[cross]))
        assert phase == pytest.approx(ours["phase_deg"], abs=0.05)
        # Closing the broken loop again gives back the closed loop's own poles.
        closed = np.sort_complex(control.feedback(loop, 1).poles())
        moving = linear.A[np.ix_(linear.moving(), linear.moving())]
        expected = np.sort_complex(np.linalg.eigvals(moving))
        assert np.allclose(closed, expected, rtol=1e-6, atol=1e-6)


def test_equivalent_gains_are_the_jacobian_of_the_law(capsys):
    config = Config()
    gains = _analyze_json(capsys, "--controller", "afsmc")["controllers"]["afsmc"][
        "equivalent_gains"]
    linear = linearize_config("afsmc", config)
    names = linear.state_names
    for i, joint in enumerate(AXES):
        dtau_dq = linear.K[i, names.index(f"q[{joint}]")]
        dtau_ddq = linear.K[i, names.index(f"dq[{joint}]")]
        assert -dtau_ddq == pytest.approx(gains[joint]["kd"], rel=GAIN_RTOL)
        assert -dtau_dq == pytest.approx(gains[joint]["kp"], rel=GAIN_RTOL)
    # Table 3: roll's outputs are evenly spaced over its peaks, so the whole of
    # [a2, a6] is linear; pitch and yaw change slope at a3 and a5.
    assert gains["roll"]["linear_region_s"] == [-0.2, 0.2]
    assert gains["pitch"]["linear_region_s"] == [-0.5, 0.5]
    assert gains["yaw"]["linear_region_s"] == [-1.0, 1.0]


def test_fuzzy_linear_region_at_a_kink_and_when_saturated():
    kink = fuzzy_linear_region(np.array([-3, -2, -1, 0, 2, 4, 6.0]), np.arange(-2, 3.0))
    assert kink["region"] == [0.0, 0.0] and kink["slope"] == pytest.approx(0.75)
    saturated = fuzzy_linear_region(np.array([1, 2, 3, 4, 5, 6, 7.0]), np.arange(5.0))
    assert saturated["region"] is None and saturated["slope"] == 0.0


def test_no_warning_at_the_default_step():
    with warnings.catch_warnings():
        warnings.simplefilter("error", StepWarning)
        for controller in ("afsmc", "pid", "smc"):
            simulate(controller, motion_from_spec("sine"), 0.05, Config())


def test_cli_names_the_predicted_limit_when_a_run_diverges(capsys, tmp_path):
    # Without the half-step rerun, which flies this run at 1e-4 s and says so
    # (tests/test_convergence.py): the divergence's own message is what is read.
    config = tmp_path / "c.toml"
    config.write_text("[health]\nstep_convergence = false\n")
    status = cli.main(["simulate", "--controller", "afsmc", "--motion", "sine", "--duration",
                       "1", "--step", "2e-4", "--config", str(config)])
    lines = capsys.readouterr().err.strip().splitlines()
    # A first compile (an empty cache) says so on a line of its own before the error.
    err = [line for line in lines if not line.startswith("compiling ")]
    assert status == 2
    assert len(err) == 1 and err[0].startswith("isp: error: the simulation diverged")
    assert "stable up to a step of 0.0001855 s" in err[0]


def test_cli_warns_after_a_run_past_the_limit_that_survives(capsys):
    """A run past the limit that does not blow up within its length: one warning line."""
    status = cli.main(["simulate", "--controller", "afsmc", "--motion", "sine", "--duration",
                       "0.05", "--step", "2e-4"])
    err = capsys.readouterr().err.strip().splitlines()
    assert status == 0
    assert [line for line in err if line.startswith("isp: warning: afsmc: the RK4 step")]


@pytest.mark.parametrize("args", [["--controller", "lqr"], ["--config", "/nonexistent.toml"],
                                  ["--plant", "rigid"]])
def test_bad_input_is_exit_2(args, capsys):
    with pytest.raises(SystemExit) as exc:
        status = cli.main(["analyze", *args])
        raise SystemExit(status)
    assert exc.value.code == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("isp: error:")


def test_afsmc_flies_as_its_equivalent_pd():
    """In the linear region the afsmc law is the PD `isp analyze` gives: same errors.

    The sine motion keeps |s| below 0.01 rad/s, far inside the linear region,
    and sigma and f move by under 1% in 5 s; what is left between the two runs
    is that adaptation.
    """
    from dataclasses import replace

    from isp_codegen.params import PidGains
    from isp_codegen.results.metrics import compute_metrics

    config = Config()
    gains = equivalent_gains("afsmc", config.afsmc)
    pd = PidGains(kp=np.array([gains[j]["kp"] for j in AXES]), ki=np.zeros(3),
                  kd=np.array([gains[j]["kd"] for j in AXES]))
    motion = motion_from_spec("sine")
    afsmc = compute_metrics(simulate("afsmc", motion, 5.0, config))["mae"]
    as_pd = compute_metrics(simulate("pid", motion, 5.0, replace(config, pid=pd)))["mae"]
    for joint in AXES:
        assert as_pd[joint] == pytest.approx(afsmc[joint], rel=EQUIVALENT_PD_RTOL)


#: Roots of the hand-written cubics against the eigenvalues of the linearized loop:
#: both are double-precision root finding of well-separated poles.
POLE_RTOL = 1e-7

_PID_TOML = """[gimbal]
inertia = [0.0004, 0.000253, 0.0005, 0.00498, 0.00202, 0.00346, 0.00655, 0.00146, 0.00546]
viscous = [0.01, 0.03, 0.02]
coulomb = [0.02, 0.01, 0.04]

[pid]
kp = [5.0, 7.0, 9.0]
ki = [15.0, 4.0, 25.0]
kd = [1.5, 2.5, 2.2]

[simulation]
friction_smoothing = 0.5
"""


@pytest.mark.parametrize("plant", ["full", "simplified"])
def test_pid_poles_are_the_roots_of_each_axis_cubic(plant, tmp_path, capsys):
    """At the operating point (q = 0, a still base) the paper's chain decouples: each
    joint is J_i s^3 + (kd_i + D_i + F_i / eps) s^2 + kp_i s + ki_i = 0 under PID, with
    J = I_Rx, I_Py + I_Ry, I_Yz + I_Pz + I_Rz, and the simplified plant's yaw takes I_Ry
    for I_Rz (Eq. 12). Every moving pole `isp analyze` reports is one of these roots
    (gains, friction, smoothing unequal per axis). Catches a gain, the viscous friction
    or the smoothing's slope F / eps left out or taken from another axis, and --plant
    ignored."""
    path = tmp_path / "pid.toml"
    path.write_text(_PID_TOML)
    result = _analyze_json(capsys, "--controller", "pid", "--plant", plant, "--config",
                           str(path))["controllers"]["pid"]
    assert result["plant"] == plant
    inertia = np.array([0.0004, 0.000253, 0.0005, 0.00498, 0.00202, 0.00346, 0.00655, 0.00146,
                        0.00546])
    i_rx, i_ry, i_rz, _, i_py, i_pz, _, _, i_yz = inertia
    yaw = i_yz + i_pz + (i_ry if plant == "simplified" else i_rz)
    j = np.array([i_rx, i_py + i_ry, yaw])
    damping = np.array([1.5, 2.5, 2.2]) + np.array([0.01, 0.03, 0.02]) + \
        np.array([0.02, 0.01, 0.04]) / 0.5
    expected = np.concatenate([np.roots([j[i], damping[i], [5.0, 7.0, 9.0][i],
                                         [15.0, 4.0, 25.0][i]]) for i in range(3)])
    poles = np.array([complex(*p) for p in result["poles"]])
    moving = poles[np.abs(poles) > 1e-6]
    assert moving.size == expected.size
    for z in expected:
        assert np.min(np.abs(moving - z)) <= POLE_RTOL * abs(z), z
    assert result["fastest_pole_rad_s"] == pytest.approx(np.max(np.abs(expected)), rel=POLE_RTOL)


def test_controller_rate_makes_the_flown_limit_the_sampled_one(tmp_path, capsys):
    """With [simulation] controller_rate > 0 the controller flies sampled, so the limit
    that applies is the zero-order hold's sample period, not the RK4 step; without it,
    the RK4 step (smc is sampled either way). Catches the key ignored by `isp analyze`."""
    path = tmp_path / "rate.toml"
    path.write_text("[simulation]\ncontroller_rate = 20000.0\n")
    sampled = _analyze_json(capsys, "--config", str(path))["controllers"]
    continuous = _analyze_json(capsys)["controllers"]
    for name in ("afsmc", "pid", "smc"):
        for run, key in ((sampled, "max_stable_sample_period_s"),
                         (continuous, "max_stable_sample_period_s" if name == "smc"
                          else "max_stable_rk4_step_s")):
            assert run[name]["flown_limit_s"] == run[name][key]
        assert sampled[name]["max_stable_rk4_step_s"] != sampled[name]["max_stable_sample_period_s"]


_SLIDING_TOML = """[afsmc]
c = [12.0, 25.0, 8.0]
a = [0.8, 2.5, 1.2]
sigma0 = [0.02, 0.05, 0.01]
f0 = [[1.1, 0.2, -0.1], [0.05, 0.9, 0.3], [-0.2, 0.1, 1.2]]
breakpoints = [[-0.5, -0.2, -0.1, 0.0, 0.1, 0.2, 0.5],
               [-1.0, -0.6, -0.5, 0.0, 0.5, 0.6, 1.0],
               [-7.0, -3.0, -1.0, 0.0, 1.0, 3.0, 7.0]]
outputs = [[-1.0, -0.5, 0.0, 0.5, 1.0], [-2.0, -1.0, 0.0, 1.0, 4.0],
           [-1.0, -0.5, 0.0, 0.5, 1.0]]

[smc]
c = [9.0, 28.0, 11.0]
a = [1.1, 2.8, 0.9]
sigma0 = [0.03, 0.01, 0.04]
f0 = [[0.9, -0.1, 0.2], [0.1, 1.1, 0.0], [0.3, -0.2, 1.05]]
outputs = [[-1.0, -0.5, 0.0, 0.5, 0.7], [-3.0, -1.5, 0.0, 1.5, 2.2],
           [-1.0, -0.5, 0.0, 0.5, 1.4]]
"""


def test_equivalent_gains_of_a_config_by_hand(tmp_path, capsys):
    """`isp analyze` with every sliding-mode key that enters the equivalent PD changed
    (unequal per axis, f0 not symmetric): afsmc's kd_i = a_i + sigma0_i + f0_ii k_i with
    the fuzzy slope k at s = 0 over the peaks a2..a6 (roll 5 on all of [-0.2, 0.2], pitch
    2 on [-0.5, 0.5] between steeper outer segments, yaw 0.5 on [-1, 1] between flatter
    ones), kp_i = c_i kd_i, cross terms f0_ij k_j, the linear
    region over c as an error at rest; smc's kd = a + sigma0 and its switch Phi_PB f0_ii.
    Catches f0 transposed or read off its diagonal, sigma0 or a of another axis, and the
    region's ends taken at the wrong peaks."""
    path = tmp_path / "sliding.toml"
    path.write_text(_SLIDING_TOML)
    gains = {name: _analyze_json(capsys, "--controller", name, "--config", str(path))[
        "controllers"][name]["equivalent_gains"] for name in ("afsmc", "smc")}
    c, a = np.array([12.0, 25.0, 8.0]), np.array([0.8, 2.5, 1.2])
    sigma0 = np.array([0.02, 0.05, 0.01])
    f0 = np.array([[1.1, 0.2, -0.1], [0.05, 0.9, 0.3], [-0.2, 0.1, 1.2]])
    k = np.array([0.5 / 0.1, 1.0 / 0.5, 0.5 / 1.0])
    regions = [[-0.2, 0.2], [-0.5, 0.5], [-1.0, 1.0]]
    for i, joint in enumerate(AXES):
        g = gains["afsmc"][joint]
        kd = a[i] + sigma0[i] + f0[i, i] * k[i]
        assert g["fuzzy_slope"] == pytest.approx(k[i], rel=1e-12)
        assert g["kd"] == pytest.approx(kd, rel=1e-12)
        assert g["kp"] == pytest.approx(c[i] * kd, rel=1e-12)
        assert g["linear_region_s"] == pytest.approx(regions[i], rel=1e-12)
        assert g["linear_region_e_rad"] == pytest.approx(np.array(regions[i]) / c[i], rel=1e-12)
        for j, other in enumerate(AXES):
            if j != i:
                assert g["cross_kd"][other] == pytest.approx(f0[i, j] * k[j], rel=1e-12)
    c, a = np.array([9.0, 28.0, 11.0]), np.array([1.1, 2.8, 0.9])
    sigma0 = np.array([0.03, 0.01, 0.04])
    f0 = np.array([[0.9, -0.1, 0.2], [0.1, 1.1, 0.0], [0.3, -0.2, 1.05]])
    for i, joint in enumerate(AXES):
        g = gains["smc"][joint]
        assert g["kd"] == pytest.approx(a[i] + sigma0[i], rel=1e-12)
        assert g["kp"] == pytest.approx(c[i] * (a[i] + sigma0[i]), rel=1e-12)
        assert g["switching_nm"] == pytest.approx([0.7, 2.2, 1.4][i] * f0[i, i], rel=1e-12)


def test_a_sampled_warning_quotes_the_sample_period_and_names_no_pole():
    """smc flies sampled at T = h: past the zero-order hold's limit its warning quotes
    that limit and names no pole (the pole that sets the RK4 step does not set the
    sampled loop's limit), while a continuous law's warning names the pole that sets
    its step, the fastest of the linearized loop (NumPy's eigenvalues). Catches the
    pole's clause added to the sampled warning."""
    from isp_codegen.analysis.stability import check_step, stability_limits
    from isp_codegen.loop.run_spec import RunSpec

    config = Config()
    q0 = np.zeros(3)
    period = (1 + SIDE) * stability_limits(linearize_config("smc", config)) \
        .max_stable_sample_period_s
    with pytest.warns(StepWarning) as sampled:
        limits = check_step(RunSpec.build("smc", config, step=period), q0)
    assert [str(w.message) for w in sampled] == [
        f"smc: the controller's sample period {period:g} s is above the stable limit "
        f"{limits.max_stable_sample_period_s:.4g} s of the linearized loop; the run will "
        "diverge: sample faster (controller_rate) or use a smaller --step (see `isp analyze`)"]

    linear = linearize_config("pid", config)
    keep = linear.moving()
    poles = np.linalg.eigvals(linear.A[np.ix_(keep, keep)])
    fastest = poles[np.argmax(np.abs(poles))]
    assert fastest.imag == 0.0      # a real pole: its limit is RK4's on the real axis
    step = (1 + SIDE) * RK4_REAL_LIMIT / abs(fastest)
    with pytest.warns(StepWarning) as continuous:
        check_step(RunSpec.build("pid", config, step=step), q0)
    assert [str(w.message) for w in continuous] == [
        f"pid: the RK4 step h = {step:g} s is above the stable limit "
        f"{RK4_REAL_LIMIT / abs(fastest):.4g} s of the linearized loop "
        f"(pole {fastest.real:.4g}+0j rad/s); the run will diverge: use a smaller --step "
        "(see `isp analyze`)"]


#: The zero-order hold's factor e^-T + (1 - e^-T) from expm of a 2x2 block: rounding only.
ZOH_FACTOR_ATOL = 1e-12


def test_a_loop_whose_poles_are_all_zero_is_stable_at_every_sample_period():
    """A first-order plant dx/dt = -x + tau under tau = x: the closed loop's only pole
    is 0, and sampled with zero-order hold its factor per period T is
    e^-T + (1 - e^-T) = 1 exactly, so no period makes it unstable: inf. Its search
    starts from the 1 s default guess; catches that guess taken as 1 / |fastest pole|
    when that pole is 0 (a division by zero, then a search from an infinite period)."""
    from isp_codegen.analysis.rk4 import max_stable_sample_period, sampled_spectral_radius

    a_open, b_tau, k = np.array([[-1.0]]), np.array([[1.0]]), np.array([[1.0]])
    for period in (1e-3, 1.0, 1e3):
        assert sampled_spectral_radius(a_open, b_tau, k, period) == pytest.approx(
            1.0, abs=ZOH_FACTOR_ATOL)
    with warnings.catch_warnings():
        warnings.simplefilter("error", RuntimeWarning)
        assert max_stable_sample_period(a_open, b_tau, k) == math.inf


def test_s_zero_above_every_peak_is_saturated():
    """Peaks a2..a6 all below zero: s = 0 lies beyond a6, where u_f holds Phi_PB, so
    its slope there is 0 and it has no linear region (the mirror of peaks all above
    zero). Catches the check that a6 > 0 weakened to a6 != 0."""
    breakpoints = np.array([-7, -6, -5, -4, -3, -2, -1.0])
    region = fuzzy_linear_region(breakpoints, np.arange(5.0))
    assert region == {"slope": 0.0, "region": None, "saturation": [-6.0, -2.0]}


#: The passive tilt body's pole against its closed form: the same linear equation, only
#: rounding differs.
INVERTED_POLE_RTOL = 1e-9


def test_a_loop_unstable_in_itself_is_not_blamed_on_the_step(tmp_path):
    """pan-tilt's tilt body with its centre of mass d = 2 mm above the axis, no torque
    (``none``): J s^2 + D s - m g d = 0, J = Iyy + m d^2, has a root in the right half
    plane, which no step makes stable; the warning names that pole and blames no step."""
    text = (PRESET_DIR / "pan-tilt.toml").read_text()
    text = text.replace("com = [5e-4, 0.0, 2e-4]", "com = [0.0, 0.0, -2e-3]")
    text = text.replace("inertia = [2.1e-4, 3.97e-4, 3.97e-4, 0.0, -4e-6, 0.0]",
                        "inertia = [2.1e-4, 3.97e-4, 3.97e-4, 0.0, 0.0, 0.0]")
    path = tmp_path / "top-heavy.toml"
    path.write_text(text)
    m, d, g, iyy, viscous = 0.35, 2e-3, 9.81, 3.97e-4, 2e-3
    assert "mass = 0.35" in text and "viscous = 2e-3" in text and "gravity = 9.81" in text
    inertia = iyy + m * d ** 2
    pole = (-viscous + math.sqrt(viscous ** 2 + 4 * inertia * m * g * d)) / (2 * inertia)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        simulate("none", motion_from_spec("sine"), 0.05, gimbal=str(path))
    messages = [str(w.message) for w in caught if issubclass(w.category, StepWarning)]
    assert len(messages) == 1 and "unstable at the start" in messages[0]
    assert "smaller --step" not in messages[0] and "not the step" in messages[0]
    reported = float(messages[0].split("(pole ")[1].split("+")[0])
    assert reported == pytest.approx(pole, rel=1e-3)   # printed to 4 digits
    model = gimbal_model(str(path))
    poles = linearize(run_spec("none", config_from_dict({}, gimbal=model), model)).poles
    assert max(p.real for p in poles) == pytest.approx(pole, rel=INVERTED_POLE_RTOL)
