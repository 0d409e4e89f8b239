"""Run health: the measures against closed forms, and the issue's two silent cases reported.

The issue's cases, shortened so that they run in seconds: with torque limits of
0.5 N m and afsmc sampled at 2 kHz, roll falls into a bang-bang limit cycle; on a
log flown that way, sigma grows without bound. Both used to exit 0 without a word.
"""
from __future__ import annotations

import json
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pytest

from isp_codegen import cli
from isp_codegen.config import HealthSettings, config_from_dict
from isp_codegen.loop.simulate import simulate
from isp_codegen.motion import BoatMotion, motion_from_spec
from isp_codegen.results.health import AT_LIMIT_RTOL, assess, gain_trend, switching_rate
from isp_codegen.results.metrics import compute_metrics

#: The issue's set-up: motor limits and a 2 kHz controller.
LIMIT_CYCLE = {"simulation": {"controller_rate": 2000.0, "torque_limit": [0.5, 0.5, 0.5]}}
#: Least-squares slopes of sampled closed forms agree with the exact trend to this
#: (a 1 kHz grid over seconds: the discretization error is far below it).
TREND_RTOL = 1e-3
#: A square wave sampled on a grid loses or gains a switch at the ends of the record
#: (1 of 800 here).
SQUARE_RTOL = 2e-3
#: A swing count from a logged sign sequence and from TV / (2 std) differ by the
#: samples that are not at the limit (a few percent of a limit cycle's).
SWING_RTOL = 0.05


def _write_toml(path: Path, text: str) -> Path:
    path.write_text(text)
    return path


# --- the measures, on signals with known answers -------------------------------------------

@pytest.mark.parametrize("law, share", [
    (lambda t: 3.0 * t, 0.25),                              # linear from 0: the last quarter
    (lambda t: 1.0 + 50.0 * t, 0.25 * 50 * 10 / 501),       # linear from 1
    (lambda t: np.cbrt(5.0 * t), None),                     # cube root: computed below
    (lambda t: 4.0 * (1.0 - np.exp(-t / 0.3)), 0.0),         # levels off
    (lambda t: 0.0 * t + 2.0, 0.0),                          # constant
])
def test_gain_trend_matches_the_closed_form(law, share):
    t = np.linspace(0.0, 10.0, 10001)
    g = law(t)
    trend = gain_trend(t, g, 0.25, scale=1e-9)   # a tiny scale: the share is of |g_end|
    if share is None:   # least-squares slope of the closed form over [7.5, 10], times 2.5
        tw = t[t >= 7.5]
        share = np.polyfit(tw, law(tw), 1)[0] * 2.5 / abs(law(10.0))
        assert 0.08 < share < 0.1   # a cube root keeps growing: about 9 % a last quarter
    assert trend["growth_share"] == pytest.approx(share, rel=TREND_RTOL, abs=1e-6)
    assert trend["end"] == pytest.approx(law(10.0)) and trend["window_s"] == pytest.approx(2.5)


def test_gain_trend_judges_growth_against_the_scale():
    t = np.linspace(0.0, 10.0, 1001)
    small = 1e-3 * t   # sigma grows, but by a few thousandths of the fixed gain a = 1
    assert gain_trend(t, small, 0.25, scale=1.0)["growth_share"] == pytest.approx(2.5e-3, rel=1e-6)
    negative = -2.0 * t   # a gain growing in magnitude below zero is growing
    assert gain_trend(t, negative, 0.25, scale=1.0)["growth_share"] == pytest.approx(0.25)


def _fake_run(tau: np.ndarray, t: np.ndarray, q_ref: np.ndarray | None = None, **meta):
    q_ref = np.zeros((t.size, 3)) if q_ref is None else q_ref
    return SimpleNamespace(t=t, tau=tau, e=np.zeros_like(tau), q=q_ref.copy(), q_ref=q_ref,
                           w=np.zeros_like(tau), dw=np.zeros_like(tau), states={}, extras={},
                           metadata={"controller": "test", **meta})


def test_a_square_wave_at_the_limit_is_a_limit_cycle():
    t = np.arange(20001) * 1e-4   # 2 s logged at 10 kHz
    switches = 400.0              # sign changes a second
    square = 0.5 * np.where(np.floor(t * switches) % 2 == 0, 1.0, -1.0)
    sea = 0.01 * np.sin(2 * np.pi * 4.0 * t)   # whole periods in the run and after its start-up
    tau = np.column_stack([square, sea, np.clip(sea * 40, -0.3, 0.3)])
    run = _fake_run(tau, t)
    figures = compute_metrics(run, hf_cutoff=20.0)
    assert switching_rate(figures["chattering"]["roll"], np.std(square)) == pytest.approx(
        switches, rel=SQUARE_RTOL)
    health = assess(run, HealthSettings(), figures=figures, torque_limit=[0.5, np.inf, 0.3])
    roll, pitch, yaw = (health["joints"][a] for a in ("roll", "pitch", "yaw"))
    assert roll["at_limit_share"] == 1.0 and roll["oscillation"] == "limit_cycle"
    assert roll["switching_rate_hz"] == pytest.approx(switches, rel=SQUARE_RTOL)
    # A sine of frequency f swings 2 sqrt(2) f times a second by this measure.
    assert pitch["switching_rate_hz"] == pytest.approx(2 * np.sqrt(2) * 4.0, rel=1e-3)
    assert pitch["oscillation"] is None and pitch["at_limit_share"] is None
    # yaw's clipped sine sits at its 0.3 N m limit for a share known in closed form:
    # |0.4 sin x| >= 0.3 for |sin x| >= 3/4.
    expected = 1 - 2 * np.arcsin(0.75) / np.pi
    assert yaw["at_limit_share"] == pytest.approx(expected, abs=2e-3)
    kinds = {p["kind"]: p["where"] for p in health["problems"]}
    assert kinds == {"torque_limit": ["roll", "yaw"], "limit_cycle": ["roll"]}


def test_chattering_inside_the_limits_and_angles_out_of_range():
    t = np.arange(10001) * 1e-4
    tau = np.column_stack([0.2 * np.sign(np.sin(2 * np.pi * 300 * t)), 0 * t, 0 * t])
    q_ref = np.column_stack([np.radians(60) * np.sin(t), 0 * t, 0 * t])  # past roll's 45 deg
    health = assess(_fake_run(tau, t, q_ref), HealthSettings())
    assert health["joints"]["roll"]["oscillation"] == "chattering"
    problems = {p["kind"]: p for p in health["problems"]}
    assert set(problems) == {"chattering", "reference_range", "angle_range"}
    assert problems["reference_range"]["where"] == ["roll"]
    assert "outside -45..45 deg" in problems["reference_range"]["message"]
    assert health["joints"]["roll"]["q_ref_max_rad"] == pytest.approx(np.radians(60) * np.sin(1.0))
    wider = HealthSettings(joint_range_deg={"roll": (-60.0, 60.0), "pitch": (-90.0, 45.0),
                                            "yaw": (-180.0, 180.0)})
    assert "reference_range" not in {p["kind"] for p in assess(_fake_run(tau, t, q_ref),
                                                               wider)["problems"]}


def test_a_default_boat_run_is_healthy():
    config = config_from_dict({})
    for name in ("afsmc", "pid"):
        result = simulate(name, BoatMotion(config.motion.boat), 3.0, config)
        health = assess(result, config.health)
        assert health["healthy"], health["problems"]
        if name == "afsmc":   # sigma grows, but by far less than the fixed gain a
            assert all(not g["growing"] for g in health["gains"].values())
            assert 0 < health["gains"]["sigma[roll]"]["end"] < 0.01


# --- the silent cases, now reported ---------------------------------------------

def test_limit_cycle_at_2khz_with_torque_limits_is_reported(tmp_path, capsys):
    config = config_from_dict(LIMIT_CYCLE)
    # Logged every 5 steps: every sample of the 2 kHz controller is in the log.
    result = simulate("afsmc", motion_from_spec("boat", config), 3.0, config, log_every=5)
    health = assess(result, config.health, torque_limit=config.simulation.torque_limit)
    roll = health["joints"]["roll"]
    # The share at the limit lies between the intervals wholly at it (their mean
    # torque is the limit) and those that touch it (their peak is).
    assert health["checked_from_s"] == config.health.startup   # the start-up left out
    checked = result.t >= config.health.startup
    mean = np.abs(result.extras["tau_step_mean"][checked][:-1, 0])
    peak = result.extras["tau_step_peak"][checked][:-1, 0]
    at = 0.5 * (1 - AT_LIMIT_RTOL)
    assert np.mean(mean >= at) - 1e-3 <= roll["at_limit_share"] <= np.mean(peak >= at) + 1e-3
    assert roll["at_limit_share"] > 0.9
    # Its swings a second against the sign changes of the held torque, sample by sample.
    changes = np.count_nonzero(np.diff(np.sign(result.tau[checked, 0])) != 0) / 2.5
    assert roll["switching_rate_hz"] == pytest.approx(changes, rel=SWING_RTOL)
    assert roll["oscillation"] == "limit_cycle"

    toml = _write_toml(tmp_path / "limits.toml", "[simulation]\ncontroller_rate = 2000.0\n"
                                                 "torque_limit = [0.5, 0.5, 0.5]\n")
    status = cli.main(["compare", "--motion", "boat", "--duration", "1", "--config", str(toml),
                       "--controllers", "afsmc", "--json"])
    captured = capsys.readouterr()
    assert status == 0   # the run completes: its problems are warnings
    warnings = [line for line in captured.err.splitlines() if line.startswith("isp: warning:")]
    assert any("afsmc: torque in a limit cycle" in w and "roll" in w for w in warnings)
    assert any("afsmc: torque saturates: roll" in w for w in warnings)
    payload = json.loads(captured.out)
    kinds = [p["kind"] for p in payload["controllers"]["afsmc"]["health"]["problems"]]
    assert {"torque_limit", "limit_cycle"} <= set(kinds)
    # Each health problem is one warning line; the one other warning is the linear
    # analysis's, that 2 kHz is slower than the sampled loop's stable limit.
    health = [w for w in warnings if "stable limit" not in w]
    assert len(payload["problems"]) == len(health) == len(warnings) - 1
    assert all(any(problem in w for w in health) for problem in payload["problems"])


def test_sigma_growing_without_bound_on_a_log_is_reported(tmp_path, capsys):
    # A log of the boat's rates at 200 Hz that ends one sample short of 6 s
    # (a 10-minute log in the issue lasted 599.995 s).
    t = np.arange(1200) * 0.005
    w, _ = BoatMotion().rates(t)
    log = tmp_path / "imu.csv"
    log.write_text("t,p,q,r\n" + "\n".join(f"{a:.3f},{b:.9e},{c:.9e},{d:.9e}"
                                            for a, (b, c, d) in zip(t, w)) + "\n")
    toml = _write_toml(tmp_path / "limits.toml", "[simulation]\ncontroller_rate = 2000.0\n"
                                                 "torque_limit = [0.5, 0.5, 0.5]\n")
    out = tmp_path / "run.csv"
    status = cli.main(["simulate", "--controller", "afsmc", "--motion", f"csv:{log}",
                       "--duration", "6", "--config", str(toml), "--out", str(out), "--json"])
    captured = capsys.readouterr()
    assert status == 0, captured.err
    summary = json.loads(captured.out)
    sigma = summary["health"]["gains"]["sigma[roll]"]
    assert sigma["growing"]
    # Independently: sigma's last quarter against its end, from the CSV written.
    data = np.loadtxt(out, delimiter=",", skiprows=1)
    header = out.read_text().splitlines()[0].split(",")
    tt, s = data[:, 0], data[:, header.index("sigma_roll_Nms_rad")]
    last = tt >= 4.5
    growth = np.polyfit(tt[last], s[last], 1)[0] * (tt[-1] - tt[last][0]) / (1.0 + s[-1])
    assert sigma["growth_share"] == pytest.approx(growth, rel=0.02)
    assert growth > 0.15   # near-linear growth: a quarter of itself in the last quarter
    assert any(line.startswith("isp: warning: afsmc: adaptive gains still growing")
               and "sigma[roll]" in line and "sigma_leak = 0" in line
               for line in captured.err.splitlines())
    assert summary["record"]["motion"]["extrapolated_s"] == pytest.approx(6.0 - 5.995)


def test_a_leak_bounds_sigma_and_the_warning_goes():
    config = config_from_dict({**LIMIT_CYCLE, "afsmc": {"sigma_leak": [50.0, 50.0, 50.0]}})
    result = simulate("afsmc", motion_from_spec("boat", config), 3.0, config)
    health = assess(result, config.health, torque_limit=config.simulation.torque_limit)
    assert not health["gains"]["sigma[roll]"]["growing"]


# --- each [health] threshold and window, at both sides of a hand-worked value -------------

#: The grid's 1e-4 s step against the closed forms: a window starts on the first sample
#: after its nominal start, and a sampled square wave loses a switch at the record's ends.
HAND_RTOL = 2e-3


def _two_tone_run():
    """2 s at 10 kHz. roll: held at its 0.5 N m limit for the first 0.3 s, then a small
    2 Hz sine; pitch: still; yaw: 0.1 sin(2 pi 4 t) plus a 0.1 N m square wave switching
    300 times a second (inside an unlimited yaw). Its yaw figures in closed form: the
    square's power (0.01 N^2 m^2) is all above 20 Hz, the sine's (0.005) below it, so the
    HF share is 2/3; TV per second 300 x 0.2 + 4 x 4 x 0.1 = 61.6 N m/s over 2 std =
    2 sqrt(0.015): 251.5 swings a second."""
    n = 20000
    t = np.arange(n) * 1e-4
    roll = np.where(np.arange(n) < 3000, 0.5, 0.01 * np.sin(2 * np.pi * 2.0 * t))
    square = 0.1 * np.where(np.floor(t * 300.0 + 0.5) % 2 == 0, 1.0, -1.0)
    yaw = 0.1 * np.sin(2 * np.pi * 4.0 * t) + square
    return _fake_run(np.column_stack([roll, 0 * t, yaw]), t), t


YAW_HF_SHARE = 2.0 / 3.0
YAW_SWINGS = 61.6 / (2 * np.sqrt(0.015))


def test_startup_and_at_limit_share_decide_the_saturation_warning():
    """health.startup leaves its seconds out of the torque checks: roll, held at its limit
    for the first 0.3 s, is at it for 0.1 / 1.8 of the samples from 0.2 s and never from
    0.5 s, and from 0 s when the run (2 s) is shorter than twice the start-up (1.5 s);
    health.at_limit_share = 5 % reports that share, 6 % does not. Catches startup read
    but not applied (or the skip applied in its place), the "twice" rule changed, and
    the share's comparison turned around."""
    run, _ = _two_tone_run()
    limits = [0.5, np.inf, np.inf]
    late = assess(run, HealthSettings(startup=0.5), torque_limit=limits)
    assert late["checked_from_s"] == 0.5 and late["joints"]["roll"]["at_limit_share"] == 0.0
    assert "torque_limit" not in {p["kind"] for p in late["problems"]}
    # A run shorter than twice the start-up is checked from its skip on: all of it here.
    short = assess(run, HealthSettings(startup=1.5), torque_limit=limits)
    assert short["checked_from_s"] == 0.0
    assert short["joints"]["roll"]["at_limit_share"] == pytest.approx(3000 / 20000, rel=HAND_RTOL)
    share = 1000 / 18000
    for threshold, reported in ((0.05, True), (0.06, False)):
        early = assess(run, HealthSettings(startup=0.2, at_limit_share=threshold),
                       torque_limit=limits)
        assert early["checked_from_s"] == 0.2
        assert early["joints"]["roll"]["at_limit_share"] == pytest.approx(share, rel=HAND_RTOL)
        kinds = {p["kind"]: p["where"] for p in early["problems"]}
        assert (kinds.get("torque_limit") == ["roll"]) is reported, kinds


@pytest.mark.parametrize("settings, chatters", [
    (HealthSettings(hf_share=0.6, switching_rate=240.0), True),
    (HealthSettings(hf_share=0.7, switching_rate=240.0), False),    # the share is 2/3
    (HealthSettings(hf_share=0.6, switching_rate=260.0), False),    # the rate is 251.5/s
])
def test_hf_share_and_switching_rate_both_decide_chattering(settings, chatters):
    """Yaw's torque has an HF share of 2/3 and 251.5 swings a second (closed forms in
    _two_tone_run): it chatters only when both thresholds lie below its figures. Catches
    either threshold ignored, 'and' taken for 'or', and a figure computed wrongly."""
    run, _ = _two_tone_run()
    health = assess(run, settings)
    yaw = health["joints"]["yaw"]
    assert yaw["torque_hf_share"] == pytest.approx(YAW_HF_SHARE, rel=HAND_RTOL)
    assert yaw["switching_rate_hz"] == pytest.approx(YAW_SWINGS, rel=HAND_RTOL)
    assert health["joints"]["pitch"]["switching_rate_hz"] == 0.0
    assert (yaw["oscillation"] == "chattering") is chatters
    assert ({p["kind"] for p in health["problems"]} == {"chattering"}) is chatters


def test_growth_window_and_share_judge_each_gain_against_its_own_axis():
    """sigma_i = c_i t^2 over 10 s: on an even grid the least-squares slope over the
    window is 2 x its mid time, so the growth share is 2 t_mid x span / (a_i + sigma_i(T)),
    with a = [1, 3, 2] and c = [0.01, 0.02, 0.03] unequal per axis; f[roll,pitch] =
    -0.02 t^2 grows below zero, judged against max(1, |f|). health.growth_window sets the
    window (a third here, not the default quarter) and growth_share = 0.25 splits the axes.
    Catches the window ignored, a's axes in another order, and the threshold's comparison
    turned around."""
    t = np.linspace(0.0, 10.0, 1001)
    c, a = np.array([0.01, 0.02, 0.03]), np.array([1.0, 3.0, 2.0])
    sigma = np.outer(t ** 2, c)
    f = np.tile(np.eye(3), (t.size, 1, 1))
    f[:, 0, 1] = -0.02 * t ** 2
    run = _fake_run(np.zeros((t.size, 3)), t, controller_params={"a": a.tolist(),
                                                                   "sigma_leak": [0.0] * 3})
    run.states = {"sigma": sigma, "f": f}
    window = 1.0 / 3.0
    gains = assess(run, HealthSettings(growth_window=window, growth_share=0.25))["gains"]
    tw = t[t >= 10.0 - window * 10.0]
    mid, span = (tw[0] + tw[-1]) / 2, tw[-1] - tw[0]
    expected = 2 * mid * span * c / (a + 100 * c)          # [0.277, 0.222, 0.333]
    for i, axis in enumerate(("roll", "pitch", "yaw")):
        gain = gains[f"sigma[{axis}]"]
        assert gain["growth_share"] == pytest.approx(expected[i], rel=1e-9)
        assert gain["window_s"] == pytest.approx(span, rel=1e-12)
        assert bool(gain["growing"]) is bool(expected[i] > 0.25)
    assert gains["f[roll,pitch]"]["growth_share"] == pytest.approx(
        2 * 0.02 * mid * span / 2.0, rel=1e-9)
    assert gains["f[roll,pitch]"]["growing"] and not gains["f[pitch,roll]"]["growing"]


@pytest.mark.parametrize("command", [["simulate", "--controller", "pid"],
                                     ["compare", "--controllers", "pid"]])
def test_both_commands_judge_the_run_by_the_configs_health_section(command, tmp_path, capsys):
    """A [health] section given to `isp simulate` or `isp compare` is the one the run is
    judged by: pitch's range narrowed to [-0.5, 45] deg, which the sine's pitch reference
    leaves (it reaches -0.85 deg in 0.3 s), is reported for pitch alone, with the range in
    the message. Catches a command that reads the config but judges with the defaults."""
    toml = _write_toml(tmp_path / "range.toml", "[health]\njoint_range_deg = "
                       "[[-45.0, 45.0], [-0.5, 45.0], [-180.0, 180.0]]\n")
    status = cli.main([*command, "--motion", "sine", "--duration", "0.3", "--config", str(toml),
                       "--json"])
    captured = capsys.readouterr()
    assert status == 0
    payload = json.loads(captured.out)
    health = payload["health"] if command[0] == "simulate" else \
        payload["controllers"]["pid"]["health"]
    reference = [p for p in health["problems"] if p["kind"] == "reference_range"]
    assert len(reference) == 1 and reference[0]["where"] == ["pitch"]
    assert "outside -0.5..45 deg" in reference[0]["message"]
    assert health["joints"]["pitch"]["range_rad"] == pytest.approx(np.radians([-0.5, 45.0]))
    assert any("the reference leaves the joint range: pitch" in line
               for line in captured.err.splitlines())


def test_smc_chattering_is_a_note_by_design_and_others_stay_problems():
    """smc's sign(s) law switches every sample: its chattering is one note saying so, not a
    problem; the same torque from another law is a problem, and smc bang-bang at its
    limit (a limit cycle) stays one."""
    t = np.arange(10001) * 1e-4
    tau = np.column_stack([0.2 * np.sign(np.sin(2 * np.pi * 300 * t)), 0 * t, 0 * t])
    smc = assess(_fake_run(tau, t, controller="smc"), HealthSettings())
    assert smc["healthy"] and smc["problems"] == []
    assert [n["message"].split(":")[0] for n in smc["notes"]] == [
        "smc chatters by design (sign(s) switches every sample)"]
    assert smc["notes"][0]["where"] == ["roll"] and "swings/s" in smc["notes"][0]["message"]
    other = assess(_fake_run(tau, t, controller="pid"), HealthSettings())
    assert [p["kind"] for p in other["problems"]] == ["chattering"] and other["notes"] == []
    at_limit = assess(_fake_run(tau, t, controller="smc"), HealthSettings(),
                      torque_limit=[0.2, np.inf, np.inf])
    assert {p["kind"] for p in at_limit["problems"]} == {"torque_limit", "limit_cycle"}
